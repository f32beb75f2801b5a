//! What the margins analysis needs of a loop system: its open-loop poles, the broken-
//! loop matrix at any frequency, and how strongly each loop drives a vehicle mode.
//!
//! Two systems provide it: [`super::loops::LoopSystem`] (the whole interconnection,
//! one Schur kernel) and [`super::reeval::Reevaluation`] (a cached plant response
//! and a new controller), so a controller change re-runs only the loop algebra and
//! the margins on the same code.

use nalgebra::DMatrix;

use super::loops::{single_loop, BreakAt, LoopError, LoopSystem, C64};

/// A loop system the margins analysis can break and evaluate.
pub trait LoopSource {
    /// Vehicle and condition, for messages.
    fn name(&self) -> &str;
    /// Loop (axis) names, in control-system order.
    fn loop_names(&self) -> &[String];
    /// Actuator names, in control-system order.
    fn actuator_names(&self) -> &[String];
    /// Poles of the open system (plant, actuators, control law; the delays exact).
    fn open_loop_poles(&self) -> Result<Vec<C64>, LoopError>;
    /// The MIMO loop transfer matrix L(jω) at the break set, negative-feedback
    /// convention (closed loop: (I + L)⁻¹).
    fn loop_matrix(&self, w: f64, at: BreakAt) -> Result<DMatrix<C64>, LoopError>;
    /// Magnitude of vehicle mode `monitor`'s coordinate-rate response to a signal at
    /// each break channel with every loop closed.
    fn mode_coupling(&self, w: f64, at: BreakAt, monitor: usize) -> Result<Vec<f64>, LoopError>;

    /// Loop-at-a-time L_k(jω): loop k broken, every other loop closed.
    fn loop_response(&self, w: f64, at: BreakAt, k: usize) -> Result<C64, LoopError> {
        let l = self.loop_matrix(w, at)?;
        single_loop(&l, k).ok_or_else(|| LoopError::Singular(self.name().to_string(), w))
    }

    /// The names of the break channels.
    fn break_names(&self, at: BreakAt) -> &[String] {
        match at {
            BreakAt::Axes => self.loop_names(),
            BreakAt::Actuators => self.actuator_names(),
        }
    }
}

impl LoopSource for LoopSystem {
    fn name(&self) -> &str {
        &self.name
    }
    fn loop_names(&self) -> &[String] {
        &self.loop_names
    }
    fn actuator_names(&self) -> &[String] {
        &self.actuator_names
    }
    fn open_loop_poles(&self) -> Result<Vec<C64>, LoopError> {
        Ok(self.kernel()?.poles())
    }
    fn loop_matrix(&self, w: f64, at: BreakAt) -> Result<DMatrix<C64>, LoopError> {
        LoopSystem::loop_matrix(self, w, at)
    }
    fn mode_coupling(&self, w: f64, at: BreakAt, monitor: usize) -> Result<Vec<f64>, LoopError> {
        LoopSystem::mode_coupling(self, w, at, monitor)
    }
    fn loop_response(&self, w: f64, at: BreakAt, k: usize) -> Result<C64, LoopError> {
        LoopSystem::loop_response(self, w, at, k)
    }
}
