//! The flight-control loop system of one vehicle at one flight condition, and its
//! frequency response at the loop-breaking points.
//!
//! Everything but the mixer (plant, actuators, sensor blending, filters, gains) is
//! interconnected into one *open* system O from the actuator commands to the
//! control-law outputs. The loops close through the static mixer; exact delays are
//! diagonal factors e^{−jωτ} on those channels in frequency response, Padé blocks
//! inside O for eigenvalues.
//!
//! Kernel: O's A matrix is reduced once to real Schur form A = Q T Qᵀ, block by block
//! of its strongly connected components (`linalg::realschur::schur`); each frequency
//! is a quasi-triangular back-substitution, O(n²) per input channel, exact for
//! defective matrices (rigid-body double integrators) and checked against a dense
//! complex solve. The block-diagonal fast path (`linalg::blockdiag`) is built on it.

use std::sync::OnceLock;

use nalgebra::DMatrix;

use crate::linalg::blockdiag::{BlockDiag, Folded};
use crate::linalg::kernel::Kernel;

mod plant;
pub(crate) use plant::{actuated_plant, close_servos, monitor_outputs, plant_block};

use crate::dynamics::linear::{
    assemble_standard, LinearModel, LinearOptions, ModelError, StateSpace,
};
use crate::linalg::lti::{Diagram, Lti, Signal};
use crate::model::condition::Condition;
use crate::model::control::ControlSystem;

pub use crate::linalg::C64;

#[derive(Debug, thiserror::Error)]
/// Why a loop system could not be built or evaluated.
pub enum LoopError {
    #[error(transparent)]
    /// The plant's linear model could not be assembled.
    Model(#[from] ModelError),
    #[error("{0}: the loop interconnection has a singular algebraic loop")]
    /// A feed-through loop that cannot be solved (singular I − D M).
    AlgebraicLoop(String),
    #[error("{0}: real Schur decomposition did not converge")]
    /// The real Schur iteration did not converge.
    Schur(String),
    #[error("{0}: closing the loops is singular at ω = {1} rad/s")]
    /// Closing the loops is singular at this frequency (rad/s).
    Singular(String, f64),
    #[error("{0}: no control system to close the loops with (the vehicle has no [control])")]
    /// The condition carries no control system.
    NoControl(String),
    #[error("{0}: the Nyquist criterion cannot be applied: {1}")]
    /// The generalized Nyquist count is undefined or could not be resolved.
    Nyquist(String, String),
    #[error("{0}: controller-only re-evaluation needs the plant it was cached for: {1}")]
    /// A controller-only re-evaluation was given a control system whose actuators (part
    /// of the cached plant) differ from the cached ones.
    PlantChanged(String, String),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
/// How loop and actuator delays are represented.
pub enum DelayModel {
    /// e^{−jωτ} in frequency response (delays as channels closed per frequency).
    Exact,
    /// Padé approximation of the given order inside the state-space system.
    Pade(usize),
}

pub use crate::schema::study::BreakAt;

/// What a vehicle mode is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeKind {
    /// An elastic (bending) mode.
    Elastic,
    /// A slosh mass (one per tank, each axis).
    Slosh,
}

impl ModeKind {
    /// The name tables and reports use.
    pub fn as_str(self) -> &'static str {
        match self {
            ModeKind::Elastic => "elastic",
            ModeKind::Slosh => "slosh",
        }
    }
}

/// The control system a condition carries, or [`LoopError::NoControl`].
pub(crate) fn control_of<'a>(c: &Condition<'a>) -> Result<&'a ControlSystem, LoopError> {
    c.control()
        .ok_or_else(|| LoopError::NoControl(c.vehicle().source.clone()))
}

/// The loop system: O, its kernel, and the channel bookkeeping.
///
/// O maps the actuator commands a_in to the control-law outputs c_pre (before the
/// loop delays), plus monitor rows. The mixer (c_in → a_out = M c_in) is static and
/// every exact delay sits on a channel — loop delays on c_pre, actuator delays on a_in
/// — so at each frequency the break-channel matrix is
/// `G = [[0, Δ_c H Δ_a], [M, 0]]` for `[c_in; a_in] → [c_out; a_out]`, with no extra
/// channels in the kernel.
#[derive(Debug, Clone)]
pub struct LoopSystem {
    /// Vehicle and condition, for messages.
    pub name: String,
    /// Loop (axis) names, in control-system order.
    pub loop_names: Vec<String>,
    /// Actuator names (effector_hinge), in control-system order.
    pub actuator_names: Vec<String>,
    /// How the delays are represented.
    pub delay_model: DelayModel,
    /// Exact-mode loop and actuator delays (zero in Padé mode, where they are blocks).
    pub loop_delays_s: Vec<f64>,
    /// Exact-mode actuator delays, s (zero in Padé mode).
    pub actuator_delays_s: Vec<f64>,
    /// Mixing matrix (actuators × loops).
    pub mixing: DMatrix<f64>,
    /// The open system O from the actuator commands to the control-law outputs and monitor rows.
    pub open: Lti,
    /// Schur kernel of `open`, formed on first use (closed-loop eigenvalue work on the
    /// Padé system never needs it).
    kernel: OnceLock<Option<Kernel>>,
    bd: OnceLock<Option<BlockDiag>>,
    /// Block-diagonal fast path per break set, formed on first use and kept only if it
    /// reproduces the Schur kernel (see [`LoopSystem::fast_loop`]).
    fast: [OnceLock<Option<FastLoop>>; 2],
    /// States of the plant inside O.
    pub plant_states: usize,
    /// Monitor outputs after the loop rows: for each vehicle mode (name, kind, output
    /// rows of its coordinate rates) — used to tell which loop a mode couples into.
    pub monitors: Vec<(String, ModeKind, Vec<usize>)>,
}

pub(crate) fn c(x: f64) -> C64 {
    C64::new(x, 0.0)
}

impl LoopSystem {
    /// Builds the loop system of a vehicle at one flight condition with the
    /// condition's control system.
    pub fn build(c: &Condition, delay: DelayModel) -> Result<LoopSystem, LoopError> {
        let (plant, ss) = assemble_standard(c, LinearOptions::default())?;
        Self::build_from(c, delay, &plant, &ss)
    }

    /// [`LoopSystem::build`] from an already assembled plant and its standard form,
    /// so the exact-delay and Padé systems of one sample share the assembly.
    pub fn build_from(
        c: &Condition,
        delay: DelayModel,
        plant: &LinearModel,
        ss: &StateSpace,
    ) -> Result<LoopSystem, LoopError> {
        let v = c.vehicle();
        let ctrl = control_of(c)?;
        let ny = plant.outputs.len();
        let nx = plant.n_states();
        let exact = delay == DelayModel::Exact;
        let pade_order = match delay {
            DelayModel::Pade(n) => n,
            DelayModel::Exact => 0,
        };
        let mut dg = Diagram::new();
        let (a_in, pid, pout) = plant_block(&mut dg, plant, ss, ctrl.actuators.len());
        // Control law, then the loop delays (Padé blocks in state-space mode), then the
        // servos (this order is the exported system's state order).
        let law_in: Vec<Vec<(Signal, f64)>> = (0..ny).map(|i| vec![(pout[i], 1.0)]).collect();
        let law = dg.block(ctrl.law(ny), law_in);
        let mut outputs: Vec<Vec<(Signal, f64)>> = Vec::new();
        for (l, cmd) in ctrl.loops.iter().zip(law) {
            if l.delay_s > 0.0 && !exact {
                let p = dg.block(Lti::pade(l.delay_s, pade_order), vec![vec![(cmd, 1.0)]])[0];
                outputs.push(vec![(p, 1.0)]);
            } else {
                outputs.push(vec![(cmd, 1.0)]);
            }
        }
        close_servos(
            &mut dg,
            plant,
            &ctrl.actuators,
            &a_in,
            pid,
            &pout,
            exact,
            pade_order,
        );
        let monitors = monitor_outputs(v, &pout, ny + 2 * plant.inputs.len(), &mut outputs);
        let open = dg
            .build(&outputs)
            .ok_or_else(|| LoopError::AlgebraicLoop(v.source.clone()))?
            .balanced();
        let pick = |d: f64| if exact { d } else { 0.0 };
        Ok(LoopSystem {
            name: format!("{} / {}", v.name(), c.name()),
            loop_names: ctrl.loop_names(),
            actuator_names: ctrl.actuator_names(),
            delay_model: delay,
            loop_delays_s: ctrl.loops.iter().map(|l| pick(l.delay_s)).collect(),
            actuator_delays_s: ctrl.actuators.iter().map(|a| pick(a.delay_s)).collect(),
            mixing: ctrl.mixing.clone(),
            open,
            kernel: OnceLock::new(),
            bd: OnceLock::new(),
            fast: [OnceLock::new(), OnceLock::new()],
            plant_states: nx,
            monitors,
        })
    }

    /// The broken-loop transfer matrix L as one state-space system (delays must be in
    /// Padé form): at the axes L = −H·M, at the actuators L = −M·H, with H the open
    /// system's loop rows. For exporting to other tools.
    pub fn broken_loop_lti(&self, at: BreakAt) -> Lti {
        let nl = self.n_loops();
        let (c, d) = (self.open.c.rows(0, nl), self.open.d.rows(0, nl));
        let m = &self.mixing;
        match at {
            BreakAt::Axes => Lti {
                a: self.open.a.clone(),
                b: &self.open.b * m,
                c: -c.into_owned(),
                d: -(d * m),
            },
            BreakAt::Actuators => Lti {
                a: self.open.a.clone(),
                b: self.open.b.clone(),
                c: -(m * c),
                d: -(m * d),
            },
        }
    }

    /// Number of loops (axes).
    pub fn n_loops(&self) -> usize {
        self.loop_names.len()
    }
    /// Number of actuators.
    pub fn n_actuators(&self) -> usize {
        self.actuator_names.len()
    }
    /// States of the open system O.
    pub fn n_states(&self) -> usize {
        self.open.n_states()
    }

    fn loop_rows(&self) -> Vec<usize> {
        (0..self.n_loops()).collect()
    }

    /// The Schur kernel of the open system (formed on first use).
    pub fn kernel(&self) -> Result<&Kernel, LoopError> {
        self.kernel
            .get_or_init(|| Kernel::new(&self.open))
            .as_ref()
            .ok_or_else(|| LoopError::Schur(self.name.clone()))
    }

    fn block_diag(&self) -> Option<&BlockDiag> {
        self.bd
            .get_or_init(|| self.kernel().ok().and_then(BlockDiag::new))
            .as_ref()
    }

    /// The block-diagonal fast path for a break set, if it reproduces the Schur kernel
    /// to [`FAST_TOL`] at the check frequencies (otherwise every evaluation uses the
    /// Schur kernel — slower, equally exact).
    pub fn fast_loop(&self, at: BreakAt) -> Option<&FastLoop> {
        let i = match at {
            BreakAt::Axes => 0,
            BreakAt::Actuators => 1,
        };
        self.fast[i].get_or_init(|| self.make_fast(at)).as_ref()
    }

    fn make_fast(&self, at: BreakAt) -> Option<FastLoop> {
        let bd = self.block_diag()?;
        let (nl, na) = (self.n_loops(), self.n_actuators());
        let p = self.open.c.nrows();
        let sel = DMatrix::from_fn(nl, p, |i, j| if i == j { 1.0 } else { 0.0 });
        // Group channels with equal delays so each group's delay is one scalar factor.
        let m = &self.mixing;
        let mut monitor_terms = Vec::new();
        let (terms, row_delays, col_delays) = match at {
            // L = −Δ_c H Δ_a M = −Δ_c Σ_g e^{−jωτ_g} H M_g.
            BreakAt::Axes => {
                let (loops, mon): (Vec<usize>, Vec<usize>) = ((0..nl).collect(), (nl..p).collect());
                let mut terms = Vec::new();
                for (tau, idx) in delay_groups(&self.actuator_delays_s) {
                    let mg = masked(m, |i, _| idx.contains(&i));
                    terms.push((tau, bd.fold_rows(&loops, &mg)));
                    monitor_terms.push((tau, bd.fold_rows(&mon, &mg)));
                }
                (terms, self.loop_delays_s.clone(), vec![0.0; nl])
            }
            // L = −M Δ_c H Δ_a = −Σ_g e^{−jωτ_g} M_g H Δ_a.
            BreakAt::Actuators => {
                let id = DMatrix::<f64>::identity(na, na);
                let terms = delay_groups(&self.loop_delays_s)
                    .into_iter()
                    .map(|(tau, idx)| {
                        let mg = masked(m, |_, j| idx.contains(&j));
                        (tau, bd.fold(&(mg * &sel), &id))
                    })
                    .collect();
                (terms, vec![0.0; na], self.actuator_delays_s.clone())
            }
        };
        let mut fast = FastLoop {
            terms,
            monitor_terms,
            row_delays,
            col_delays,
            check_error: 0.0,
            clusters: bd.cluster_sizes(),
            max_transform: bd.max_transform,
        };
        // Check against the Schur kernel: a log sweep over 0.01–100 Hz and the damped
        // frequencies of the most lightly damped poles.
        let mut ws: Vec<f64> = (0..12)
            .map(|i| 2.0 * std::f64::consts::PI * 10f64.powf(-2.0 + 4.0 * i as f64 / 11.0))
            .collect();
        let mut light: Vec<C64> = self
            .kernel()
            .ok()?
            .poles()
            .into_iter()
            // Lightly damped oscillatory poles in the checked band (not the aero-unstable
            // real pole that round-off gives a 1e-9 imaginary part).
            .filter(|p| p.im >= ws[0] && (0.0..0.2).contains(&(-p.re / p.norm())))
            .collect();
        light.sort_by(|a, b| {
            (-a.re / a.norm())
                .partial_cmp(&(-b.re / b.norm()))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        ws.extend(light.iter().take(4).map(|p| p.im));
        for w in ws {
            let reference = self.loop_matrix_schur(w, at).ok()?;
            let got = fast.eval(w)?;
            let scale = reference.iter().map(|z| z.norm()).fold(0.0, f64::max);
            let err = (got - &reference)
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max);
            let rel = if scale > 0.0 { err / scale } else { err };
            if !(rel <= FAST_TOL) {
                return None;
            }
            fast.check_error = fast.check_error.max(rel);
        }
        Some(fast)
    }

    /// Δ_c H Δ_a: actuator commands → delayed control-law outputs (Schur kernel).
    fn h_delayed(&self, w: f64) -> Result<DMatrix<C64>, LoopError> {
        let mut h = self
            .kernel()?
            .eval_rows(w, &self.loop_rows())
            .ok_or_else(|| LoopError::Singular(self.name.clone(), w))?;
        apply_delays(&mut h, w, &self.loop_delays_s, &self.actuator_delays_s);
        Ok(h)
    }

    /// G(jω): [c_in; a_in] → [c_out; a_out] with the delays closed exactly.
    pub fn g(&self, w: f64) -> Result<DMatrix<C64>, LoopError> {
        let (nl, na) = (self.n_loops(), self.n_actuators());
        let h = self.h_delayed(w)?;
        let mut g = DMatrix::<C64>::zeros(nl + na, nl + na);
        g.view_mut((0, nl), (nl, na)).copy_from(&h);
        g.view_mut((nl, 0), (na, nl)).copy_from(&self.mixing.map(c));
        Ok(g)
    }

    /// The MIMO loop transfer matrix L(jω) at the break set, negative-feedback
    /// convention (closed loop: (I + L)⁻¹), with the other set closed:
    /// at the axes L = −Δ_c H Δ_a M, at the actuators L = −M Δ_c H Δ_a.
    pub fn loop_matrix(&self, w: f64, at: BreakAt) -> Result<DMatrix<C64>, LoopError> {
        match self.fast_loop(at) {
            Some(f) => f
                .eval(w)
                .ok_or_else(|| LoopError::Singular(self.name.clone(), w)),
            None => self.loop_matrix_schur(w, at),
        }
    }

    /// [`LoopSystem::loop_matrix`] by the Schur kernel alone.
    pub fn loop_matrix_schur(&self, w: f64, at: BreakAt) -> Result<DMatrix<C64>, LoopError> {
        let h = self.h_delayed(w)?;
        let m = self.mixing.map(c);
        Ok(match at {
            BreakAt::Axes => -(h * m),
            BreakAt::Actuators => -(m * h),
        })
    }

    /// Loop-at-a-time L_k(jω): loop k of the break set broken, every other loop closed.
    pub fn loop_response(&self, w: f64, at: BreakAt, k: usize) -> Result<C64, LoopError> {
        let l = self.loop_matrix(w, at)?;
        single_loop(&l, k).ok_or_else(|| LoopError::Singular(self.name.clone(), w))
    }

    /// [`LoopSystem::mode_coupling`] at the axes from the fast kernel: the actuator
    /// commands for an injection e_k are a = (I − M Δ_c H Δ_a)⁻¹ M e_k
    /// = M (I + L)⁻¹ e_k (push-through, with L = −Δ_c H Δ_a M the 3×3 loop matrix),
    /// so the mode's rates are H_mon Δ_a M (I + L)⁻¹ e_k — the monitor rows folded
    /// with the mixing, a few residue sums instead of every row of H.
    fn mode_coupling_fast(
        &self,
        f: &FastLoop,
        w: f64,
        mon: &[usize],
    ) -> Result<Vec<f64>, LoopError> {
        let nl = self.n_loops();
        let l = f
            .eval(w)
            .ok_or_else(|| LoopError::Singular(self.name.clone(), w))?;
        let rows: Vec<usize> = mon.iter().map(|r| r - nl).collect();
        coupling_through_loops(l, &f.monitor_terms, &rows, w, &self.name)
    }

    /// Magnitude of a vehicle mode's coordinate-rate response to a signal injected at
    /// each break channel with every loop closed (delays exact): how strongly each
    /// loop drives the mode.
    pub fn mode_coupling(
        &self,
        w: f64,
        at: BreakAt,
        monitor: usize,
    ) -> Result<Vec<f64>, LoopError> {
        let nl = self.n_loops();
        let mon = &self.monitors[monitor].2;
        if let (BreakAt::Axes, Some(f)) = (at, self.fast_loop(at)) {
            if !f.monitor_terms.is_empty() {
                return self.mode_coupling_fast(f, w, mon);
            }
        }
        let rows: Vec<usize> = (0..nl).chain(mon.iter().copied()).collect();
        // Only the loop rows and this mode's monitor rows are needed.
        let h = match (self.fast_loop(at), self.block_diag()) {
            (Some(_), Some(bd)) => bd.eval_rows(w, &rows),
            _ => self.kernel()?.eval_rows(w, &rows),
        }
        .ok_or_else(|| LoopError::Singular(self.name.clone(), w))?;
        coupling_from_rows(
            &h,
            nl,
            &self.loop_delays_s,
            &self.actuator_delays_s,
            &self.mixing,
            at,
            &self.name,
            w,
        )
    }
}

/// The mode coupling from the rows of H (loop rows first, then one mode's monitor
/// rows) at ω: the actuator commands for an injection at break channel k solve
/// (I − M Δ_c H_c Δ_a) a = M e_k (axes) or e_k (actuators), and the mode's rates are
/// H_mon Δ_a a. Shared by both loop sources so they couple modes alike.
#[allow(clippy::too_many_arguments)]
pub(crate) fn coupling_from_rows(
    h: &DMatrix<C64>,
    nl: usize,
    loop_delays_s: &[f64],
    actuator_delays_s: &[f64],
    mixing: &DMatrix<f64>,
    at: BreakAt,
    name: &str,
    w: f64,
) -> Result<Vec<f64>, LoopError> {
    let na = mixing.nrows();
    let dc: Vec<C64> = loop_delays_s
        .iter()
        .map(|t| C64::from_polar(1.0, -w * t))
        .collect();
    let da: Vec<C64> = actuator_delays_s
        .iter()
        .map(|t| C64::from_polar(1.0, -w * t))
        .collect();
    let m = mixing.map(|x| C64::new(x, 0.0));
    // Loop gain around the actuator commands: M Δ_c H_c Δ_a.
    let hc = DMatrix::from_fn(nl, na, |i, j| dc[i] * h[(i, j)] * da[j]);
    let lhs = DMatrix::<C64>::identity(na, na) - &m * hc;
    let lu = lhs.lu();
    let n_break = match at {
        BreakAt::Axes => nl,
        BreakAt::Actuators => na,
    };
    let singular = || LoopError::Singular(name.to_string(), w);
    let mut out = Vec::with_capacity(n_break);
    for k in 0..n_break {
        let mut e = DMatrix::<C64>::zeros(na, 1);
        match at {
            BreakAt::Axes => e.copy_from(&m.column(k)),
            BreakAt::Actuators => e[(k, 0)] = C64::new(1.0, 0.0),
        }
        let a = lu.solve(&e).ok_or_else(singular)?;
        let mut mag: f64 = 0.0;
        for r in nl..h.nrows() {
            let mut acc = C64::new(0.0, 0.0);
            for j in 0..na {
                acc += h[(r, j)] * da[j] * a[(j, 0)];
            }
            mag = mag.max(acc.norm());
        }
        out.push(mag);
    }
    Ok(out)
}

/// The mode couplings at the axes from the loop matrix `l` and the monitor rows folded
/// with the mixer per actuator-delay group (`monitor_terms`: H_mon Δ_a M = Σ_g
/// e^{−jωτ_g} H_mon M_g): the actuator commands for an injection e_k are
/// M (I + L)⁻¹ e_k (push-through), so the mode's rates are H_mon Δ_a M (I + L)⁻¹ e_k;
/// per loop the largest over the mode's rows `rows` (of the folded terms).
pub(crate) fn coupling_through_loops(
    l: DMatrix<C64>,
    monitor_terms: &[(f64, Folded)],
    rows: &[usize],
    w: f64,
    name: &str,
) -> Result<Vec<f64>, LoopError> {
    let nl = l.nrows();
    let singular = || LoopError::Singular(name.to_string(), w);
    let s_inv = (DMatrix::<C64>::identity(nl, nl) + l)
        .try_inverse()
        .ok_or_else(singular)?;
    let mut acc = vec![c(0.0); rows.len() * nl];
    for (tau, fm) in monitor_terms {
        let factor = if *tau > 0.0 {
            C64::from_polar(1.0, -w * tau)
        } else {
            c(1.0)
        };
        if !fm.add_rows_into(w, factor, rows, &mut acc) {
            return Err(singular());
        }
    }
    let y = DMatrix::from_row_slice(rows.len(), nl, &acc) * s_inv;
    Ok((0..nl)
        .map(|k| y.column(k).iter().map(|z| z.norm()).fold(0.0, f64::max))
        .collect())
}

/// Channels grouped by equal delay, in order of first appearance: (delay, channels).
pub(crate) fn delay_groups(delays: &[f64]) -> Vec<(f64, Vec<usize>)> {
    let mut g: Vec<(f64, Vec<usize>)> = Vec::new();
    for (i, &d) in delays.iter().enumerate() {
        match g.iter_mut().find(|(t, _)| *t == d) {
            Some((_, v)) => v.push(i),
            None => g.push((d, vec![i])),
        }
    }
    g
}

/// `m` with the entries where `keep(i, j)` is false set to zero (one delay group's
/// share of the mixing matrix).
pub(crate) fn masked(m: &DMatrix<f64>, keep: impl Fn(usize, usize) -> bool) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| {
        if keep(i, j) {
            m[(i, j)]
        } else {
            0.0
        }
    })
}

/// Exact delays as channel factors: row i times e^{−jωτ_rᵢ}, column j times e^{−jωτ_cⱼ}.
pub(crate) fn apply_delays(m: &mut DMatrix<C64>, w: f64, rows: &[f64], cols: &[f64]) {
    // Channels usually share a delay: one sin/cos per run of equal delays.
    let mut last: Option<(f64, C64)> = None;
    let mut factor = |t: f64| match last {
        Some((lt, e)) if lt == t => e,
        _ => {
            let e = C64::from_polar(1.0, -w * t);
            last = Some((t, e));
            e
        }
    };
    for (i, &t) in rows.iter().enumerate() {
        if t > 0.0 {
            let e = factor(t);
            m.row_mut(i).iter_mut().for_each(|z| *z *= e);
        }
    }
    for (j, &t) in cols.iter().enumerate() {
        if t > 0.0 {
            let e = factor(t);
            m.column_mut(j).iter_mut().for_each(|z| *z *= e);
        }
    }
}

/// Largest relative difference (to the largest entry) between the block-diagonal
/// and the Schur loop matrix at which the fast path is still used.
pub const FAST_TOL: f64 = 1e-9;

/// The loop matrix of one break set from residue sums: L = −Δ_r (Σ_t e^{−jωτ_t} F_t) Δ_c.
#[derive(Debug, Clone)]
pub struct FastLoop {
    terms: Vec<(f64, Folded)>,
    /// Axes break: the monitor rows of H times each delay group's mixing share,
    /// Σ_g e^{−jωτ_g} H_mon M_g = H_mon Δ_a M (for [`LoopSystem::mode_coupling`]).
    monitor_terms: Vec<(f64, Folded)>,
    row_delays: Vec<f64>,
    col_delays: Vec<f64>,
    /// Largest relative difference from the Schur kernel at the check frequencies.
    pub check_error: f64,
    /// Sizes of the eigenvalue clusters kept as triangular blocks.
    pub clusters: Vec<usize>,
    /// Largest decoupling transformation entry.
    pub max_transform: f64,
}

impl FastLoop {
    /// The broken-loop matrix at ω (rad/s) from the block-diagonal kernel; `None` if it is singular there.
    pub fn eval(&self, w: f64) -> Option<DMatrix<C64>> {
        let (q, r) = self.terms.first()?.1.dims();
        // On the stack for up to three loops (this runs thousands of times a sample).
        let mut small = [C64::new(0.0, 0.0); 9];
        let mut large = Vec::new();
        let acc: &mut [C64] = if q * r <= small.len() {
            &mut small[..q * r]
        } else {
            large.resize(q * r, C64::new(0.0, 0.0));
            &mut large
        };
        for (tau, f) in &self.terms {
            let factor = if *tau > 0.0 {
                C64::from_polar(1.0, -w * tau)
            } else {
                C64::new(1.0, 0.0)
            };
            if !f.add_into(w, factor, acc) {
                return None;
            }
        }
        let mut l = DMatrix::from_fn(q, r, |a, b| -acc[a * r + b]);
        apply_delays(&mut l, w, &self.row_delays, &self.col_delays);
        Some(l)
    }
}

/// L_k with the other loops of L (negative-feedback convention) closed:
/// with G = −L, g_k = G_kk + G_ko (I − G_oo)⁻¹ G_ok and L_k = −g_k. Up to three loops
/// by closed-form 1×1 / 2×2 solves (no allocation: this runs for every loop at every
/// frequency), larger sets by LU.
pub fn single_loop(l: &DMatrix<C64>, k: usize) -> Option<C64> {
    let n = l.nrows();
    let one = C64::new(1.0, 0.0);
    match n {
        1 => Some(l[(0, 0)]),
        2 => {
            let o = 1 - k;
            // I − G_oo = 1 + L_oo.
            let den = one + l[(o, o)];
            if crate::linalg::is_zero(den) {
                return None;
            }
            Some(l[(k, k)] - l[(k, o)] * l[(o, k)] / den)
        }
        3 => {
            let (a, b) = match k {
                0 => (1, 2),
                1 => (0, 2),
                _ => (0, 1),
            };
            // In L terms: L_k = L_kk − L_ko (I + L_oo)⁻¹ L_ok.
            let (m00, m01, m10, m11) = (one + l[(a, a)], l[(a, b)], l[(b, a)], one + l[(b, b)]);
            let det = m00 * m11 - m01 * m10;
            if crate::linalg::is_zero(det) {
                return None;
            }
            let (r0, r1) = (l[(a, k)], l[(b, k)]);
            let x0 = (m11 * r0 - m01 * r1) / det;
            let x1 = (m00 * r1 - m10 * r0) / det;
            Some(l[(k, k)] - (l[(k, a)] * x0 + l[(k, b)] * x1))
        }
        _ => {
            let o: Vec<usize> = (0..n).filter(|&i| i != k).collect();
            let m = DMatrix::from_fn(o.len(), o.len(), |i, j| {
                l[(o[i], o[j])] + if i == j { one } else { C64::new(0.0, 0.0) }
            });
            let lok = DMatrix::from_fn(o.len(), 1, |i, _| l[(o[i], k)]);
            let sol = m.lu().solve(&lok)?;
            let corr: C64 = (0..o.len()).map(|j| l[(k, o[j])] * sol[(j, 0)]).sum();
            Some(l[(k, k)] - corr)
        }
    }
}
