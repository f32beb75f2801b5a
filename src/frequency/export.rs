//! The broken-loop system L as JSON, for other tools: what `flexmc linearize --loops`
//! writes and Python's `Vehicle.loops()` reads. All loops open, the delays as Padé
//! blocks of the given order, L = −H·M at the axes (−M·H at the actuators), so the
//! loops close through I + L; A, B, C, D row-major, the loop names, where they break,
//! and flexmc's analysis grid (Hz, from the exact-delay system's poles).

use super::loops::{BreakAt, DelayModel, LoopError, LoopSystem};
use super::margins::{analysis_grid, GridOptions};
use crate::model::condition::Condition;

/// What the export holds, for the caller's one-line summary.
#[derive(Debug, Clone, Copy)]
pub struct ExportSize {
    /// States of L.
    pub states: usize,
    /// Loops (inputs = outputs).
    pub loops: usize,
    /// Points of the analysis grid.
    pub grid_points: usize,
}

/// L of `c`'s control system broken at `at`, with Padé delays of `pade_order`.
pub fn broken_loop_json(
    c: &Condition,
    pade_order: usize,
    at: BreakAt,
) -> Result<(serde_json::Value, ExportSize), LoopError> {
    let pade = LoopSystem::build(c, DelayModel::Pade(pade_order))?;
    let exact = LoopSystem::build(c, DelayModel::Exact)?;
    let grid = analysis_grid(&exact, &GridOptions::default())?;
    let l = pade.broken_loop_lti(at);
    let rows = |m: &nalgebra::DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|i| m.row(i).iter().copied().collect())
            .collect()
    };
    let names = match at {
        BreakAt::Actuators => pade.actuator_names.clone(),
        BreakAt::Axes => pade.loop_names.clone(),
    };
    let size = ExportSize {
        states: l.n_states(),
        loops: names.len(),
        grid_points: grid.len(),
    };
    let json = serde_json::json!({
        "vehicle": c.vehicle().name(),
        "condition": c.name(),
        "break_at": match at { BreakAt::Actuators => "actuators", BreakAt::Axes => "axes" },
        "loops": names,
        "delay_model": format!("pade {pade_order}"),
        "A": rows(&l.a), "B": rows(&l.b), "C": rows(&l.c), "D": rows(&l.d),
        "freq_hz": grid.iter().map(|w| w / super::TWO_PI).collect::<Vec<_>>(),
    });
    Ok((json, size))
}
