//! The loop system as a cascade of a cached plant and a control law: the margins
//! analysis of every sample runs on it, and a controller-only re-evaluation (tuning,
//! gain sweeps) reuses the plant part and recomputes only the controller, the loop
//! algebra and the margins — the same arithmetic, so the same numbers.
//!
//! The open system O of [`super::loops`] is the actuated plant P (servos closed
//! around the hinges: actuator commands → sensor outputs y and the mode monitors)
//! followed by the law. The law reads y only through each loop's two sensor blends
//! (attitude, rate): b = W y, W with 2·n_loops rows; loop l's command is
//! c_l = a_l(s) b_att,l + r_l(s) b_rate,l with a_l = −F_cmd (k_p + k_i/s) F_att and
//! r_l = −F_cmd k_d F_rate. So the loop matrix at the axes is
//! L = −Δ_c K(jω) (W P_y Δ_a M)(jω) and at the actuators L = −M Δ_c K (W P_y) Δ_a,
//! with K(jω) two scalars per loop. [`PlantCache`] keeps P's Schur kernel and residue
//! form and the product in parentheses (the *blend*) on every frequency that does not depend on
//! the filters and gains: the log grid, the points around the plant's lightly damped
//! poles, the Nyquist contour's low band and tail, and the vehicle modes' damped
//! frequencies and peak grids. Changing gains or filters then
//! costs a few complex products per frequency; changing the blend weights, the
//! mixer or an actuator delay costs one refold of the blend.
//!
//! Closed-loop stability of a re-evaluation comes from the generalized Nyquist
//! criterion ([`super::nyquist`]) instead of the closed-loop eigenvalues (an O(n³)
//! decomposition per controller); the full analysis still reports the eigenvalues.

use nalgebra::DMatrix;
use serde::Serialize;
use std::cell::RefCell;
use std::collections::HashMap;

mod blend;
use blend::{delay_factor, Blend, BlendKey, Delays};

use super::loops::{
    actuated_plant, apply_delays, monitor_outputs, BreakAt, DelayModel, LoopError, ModeKind, C64,
};
use super::loops::{coupling_from_rows, coupling_through_loops};
use super::margins::{
    grid_with_poles, mode_frequencies, open_loop_margins, pole_points, sort_dedup, EigenSummary,
    GridOptions, MarginReport, OpenLoop,
};
use super::nyquist::{contour_bands, nyquist_verdict, NyquistVerdict};
use super::source::LoopSource;
use crate::dynamics::linear::{LinearModel, StateSpace};
use crate::linalg::blockdiag::BlockDiag;
use crate::linalg::kernel::Kernel;
use crate::linalg::lti::{Diagram, Signal};
use crate::model::condition::Condition;
use crate::model::control::{sections_at, sections_poles, Actuator, ControlSystem};

pub(super) fn cz(x: f64) -> C64 {
    C64::new(x, 0.0)
}

/// Check frequencies of a residue form: a log sweep over 0.01–100 Hz and the damped
/// frequencies of the four most lightly damped poles.
fn check_frequencies(poles: &[C64]) -> Vec<f64> {
    let mut ws: Vec<f64> = (0..12)
        .map(|i| super::TWO_PI * 10f64.powf(-2.0 + 4.0 * i as f64 / 11.0))
        .collect();
    let mut light: Vec<C64> = poles
        .iter()
        .copied()
        .filter(|p| p.im >= ws[0] && (0.0..0.2).contains(&(-p.re / p.norm())))
        .collect();
    light.sort_by(|a, b| (-a.re / a.norm()).total_cmp(&(-b.re / b.norm())));
    ws.extend(light.iter().take(4).map(|p| p.im));
    ws
}

/// The actuated plant: its Schur kernel, residue form and poles.
#[derive(Debug, Clone)]
struct Plant {
    name: String,
    ny: usize,
    kernel: Kernel,
    bd: Option<BlockDiag>,
    poles: Vec<C64>,
    check: Vec<f64>,
}

/// The actuated plant of one vehicle at one flight condition, broken at one set, with
/// its blend on every frequency that does not depend on the filters and gains.
#[derive(Debug, Clone)]
pub struct PlantCache {
    plant: Plant,
    vehicle: String,
    condition: String,
    /// The vehicle's modes: name, kind, natural frequency (rad/s).
    modes: Vec<(String, ModeKind, f64)>,
    actuators: Vec<Actuator>,
    /// Per vehicle mode: name, kind, rows of P (after the sensor rows).
    monitors: Vec<(String, ModeKind, Vec<usize>)>,
    grid_opt: GridOptions,
    at: BreakAt,
    /// The controller-independent frequencies, ascending.
    cached_w: Vec<f64>,
    /// The analysis grid's plant part: the log grid and the points around the plant's
    /// lightly damped poles.
    plant_grid: Vec<f64>,
    low: Vec<f64>,
    tail: Vec<f64>,
    blend: Blend,
    plant_states: usize,
}

impl PlantCache {
    /// The plant of condition `c` with the servos of its control system, broken at
    /// `at`, and its blend for that control system on the grid's log points, around
    /// its lightly damped poles, on the Nyquist contour's bands and where the mode
    /// tables look (each mode's damped frequency and peak grid).
    pub fn new(c: &Condition, grid: &GridOptions, at: BreakAt) -> Result<PlantCache, LoopError> {
        let (plant, ss) = crate::dynamics::linear::assemble_standard(c, Default::default())?;
        Self::from_plant(c, &plant, &ss, grid, at)
    }

    /// [`PlantCache::new`] from an already assembled plant and its standard form.
    pub fn from_plant(
        c: &Condition,
        plant: &LinearModel,
        ss: &StateSpace,
        grid: &GridOptions,
        at: BreakAt,
    ) -> Result<PlantCache, LoopError> {
        Self::build(c, plant, ss, grid, at, true)
    }

    /// The cache of one full analysis: the same, but the blend is not formed ahead on
    /// the Nyquist contour's bands, which only a re-evaluation's verdict reads, nor on
    /// the mode peak grids, which only coupled modes read (both are evaluated on demand
    /// instead, to the same bits).
    pub(crate) fn for_full_analysis(
        c: &Condition,
        plant: &LinearModel,
        ss: &StateSpace,
        grid: &GridOptions,
        at: BreakAt,
    ) -> Result<PlantCache, LoopError> {
        Self::build(c, plant, ss, grid, at, false)
    }

    fn build(
        c: &Condition,
        plant: &LinearModel,
        ss: &StateSpace,
        grid: &GridOptions,
        at: BreakAt,
        contour: bool,
    ) -> Result<PlantCache, LoopError> {
        let v = c.vehicle();
        let ctrl = super::loops::control_of(c)?;
        let ny = plant.outputs.len();
        let mut dg = Diagram::new();
        let (_, pout) = actuated_plant(&mut dg, plant, ss, &ctrl.actuators, true, 0);
        let mut outputs: Vec<Vec<(Signal, f64)>> = (0..ny).map(|i| vec![(pout[i], 1.0)]).collect();
        let monitors = monitor_outputs(v, &pout, ny + 2 * plant.inputs.len(), &mut outputs);
        let name = format!("{} / {}", v.name(), c.name());
        let p = dg
            .build(&outputs)
            .ok_or_else(|| LoopError::AlgebraicLoop(v.source.clone()))?
            .balanced();
        let kernel = Kernel::new(&p).ok_or_else(|| LoopError::Schur(name.clone()))?;
        let poles = kernel.poles();
        let bd = BlockDiag::new(&kernel);
        let check = check_frequencies(&poles);
        let plant_part = Plant {
            name,
            ny,
            kernel,
            bd,
            poles,
            check,
        };
        let mut cached_w =
            crate::frequency::response::log_grid_rad_s(grid.f_min_hz, grid.f_max_hz, grid.n_points);
        let (low, tail) = contour_bands(cached_w[0], cached_w[cached_w.len() - 1]);
        cached_w.extend(pole_points(&plant_part.poles, grid));
        let modes = super::peaks::vehicle_modes(v);
        if contour {
            cached_w.extend(low.iter().chain(&tail).copied());
            cached_w.push(2.0 * low[0]);
            cached_w.extend(mode_frequencies(&plant_part.poles, &modes));
        }
        sort_dedup(&mut cached_w);
        let blend = Blend::new(&plant_part, BlendKey::of(ctrl, ny), at, &cached_w)?;
        let plant_grid = grid_with_poles(&plant_part.poles, grid);
        Ok(PlantCache {
            plant: plant_part,
            vehicle: v.name().to_string(),
            condition: c.name().to_string(),
            modes,
            actuators: ctrl.actuators.clone(),
            monitors,
            grid_opt: grid.clone(),
            at,
            cached_w,
            plant_grid,
            low,
            tail,
            blend,
            plant_states: plant.n_states(),
        })
    }

    /// States of the actuated plant.
    pub fn n_states(&self) -> usize {
        self.plant.kernel.t.nrows()
    }

    /// States of the vehicle's linear model alone.
    pub fn plant_states(&self) -> usize {
        self.plant_states
    }

    /// Whether the blend is evaluated by residue sums (else by the Schur kernel).
    pub fn residue_form(&self) -> bool {
        self.blend.fast.is_some()
    }

    /// The open-loop part of the margins analysis under `ctrl` (exact delays): every
    /// loop's margins, response and mode table and the multi-loop disk margin, with
    /// the grid and loop matrices they were found on.
    pub(crate) fn open_loop(
        &self,
        ctrl: &ControlSystem,
        keep_responses: bool,
    ) -> Result<(Reevaluation<'_>, Vec<f64>, OpenLoop), LoopError> {
        let re = Reevaluation::new(self, ctrl, DelayModel::Exact)?;
        let grid = re.grid();
        let ol = open_loop_margins(&re, &self.modes, ctrl, self.at, &grid, keep_responses)?;
        Ok((re, grid, ol))
    }

    /// The margins of the plant under `ctrl` with exact delays: everything the full
    /// analysis reports but the closed-loop eigenvalues, whose place the Nyquist
    /// verdict takes.
    pub fn evaluate(&self, ctrl: &ControlSystem) -> Result<Reevaluated, LoopError> {
        self.evaluate_with(ctrl, true)
    }

    /// [`PlantCache::evaluate`], keeping the loops' responses on the grid or not (their
    /// gains and phases cost three transcendental functions per point and loop).
    pub fn evaluate_with(
        &self,
        ctrl: &ControlSystem,
        keep_responses: bool,
    ) -> Result<Reevaluated, LoopError> {
        let (re, grid, ol) = self.open_loop(ctrl, keep_responses)?;
        let poles = re.open_loop_poles()?;
        let nyquist = nyquist_verdict(
            &re, &poles, self.at, &grid, &ol.lmats, &self.low, &self.tail,
        )?;
        let eigen = EigenSummary::not_computed(nyquist.stable, self.n_states() + re.law_states());
        Ok(Reevaluated {
            report: self.report(ol, eigen),
            nyquist,
        })
    }

    /// The margins of the plant under `ctrl` (exact delays) without a closed-loop
    /// verdict: the report's eigenvalue summary is NaN and unstable until the caller
    /// fills it (from the closed-loop eigenvalues, say).
    pub fn margins(
        &self,
        ctrl: &ControlSystem,
        keep_responses: bool,
    ) -> Result<MarginReport, LoopError> {
        let (re, _, ol) = self.open_loop(ctrl, keep_responses)?;
        let eigen = EigenSummary::not_computed(false, self.n_states() + re.law_states());
        Ok(self.report(ol, eigen))
    }

    /// The Nyquist verdict of the plant under `ctrl` with every delay as its Padé
    /// approximant of `order`: the frequency-domain twin of the closed-loop
    /// eigenvalues the full analysis reports (same system, same count).
    pub fn nyquist_pade(
        &self,
        ctrl: &ControlSystem,
        order: usize,
    ) -> Result<NyquistVerdict, LoopError> {
        let re = Reevaluation::new(self, ctrl, DelayModel::Pade(order))?;
        let grid = re.grid();
        let lmats: Vec<DMatrix<C64>> = grid
            .iter()
            .map(|&w| re.loop_matrix(w, self.at))
            .collect::<Result<_, _>>()?;
        let poles = re.open_loop_poles()?;
        nyquist_verdict(&re, &poles, self.at, &grid, &lmats, &self.low, &self.tail)
    }

    /// The report of an open-loop result with a closed-loop summary.
    pub(crate) fn report(&self, ol: OpenLoop, eigen: EigenSummary) -> MarginReport {
        MarginReport {
            vehicle: self.vehicle.clone(),
            condition: self.condition.clone(),
            break_at: self.at,
            loops: ol.loops,
            multiloop_disk: ol.multiloop_disk,
            modes: ol.modes,
            eigen,
            responses: ol.responses,
        }
    }

    fn cached(&self, w: f64) -> Option<&[C64]> {
        let size = self.blend.key.w.nrows() * self.blend.cols;
        self.cached_w
            .binary_search_by(|x| x.total_cmp(&w))
            .ok()
            .map(|i| &self.blend.values[i * size..(i + 1) * size])
    }
}

/// A controller-only result: the margins report (its eigenvalue numbers NaN: not
/// computed, the stability verdict from the Nyquist criterion) and the verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Reevaluated {
    /// Margins, modes, disk margins and responses, the numbers of a full analysis;
    /// `eigen.stable` is the Nyquist verdict, `eigen.max_real` and the damping NaN.
    pub report: MarginReport,
    /// The generalized Nyquist count.
    pub nyquist: NyquistVerdict,
}

/// One loop's law per frequency: its gains and filter sections.
#[derive(Debug, Clone)]
struct LoopLaw {
    kp: f64,
    ki: f64,
    kd: f64,
    attitude: Vec<(Vec<f64>, Vec<f64>)>,
    rate: Vec<(Vec<f64>, Vec<f64>)>,
    command: Vec<(Vec<f64>, Vec<f64>)>,
}

impl LoopLaw {
    /// (a, r) at jω: the command per unit attitude blend and per unit rate blend,
    /// a = −F_cmd (k_p + k_i/(jω)) F_att, r = −F_cmd k_d F_rate.
    fn at(&self, w: f64) -> (C64, C64) {
        let s = C64::new(0.0, w);
        let fc = -sections_at(&self.command, s);
        let mut a = cz(0.0);
        if self.kp != 0.0 || self.ki != 0.0 {
            let fa = sections_at(&self.attitude, s);
            if self.kp != 0.0 {
                a += fa * self.kp;
            }
            if self.ki != 0.0 {
                a += fa * self.ki / s;
            }
        }
        let r = if self.kd != 0.0 {
            sections_at(&self.rate, s) * self.kd
        } else {
            cz(0.0)
        };
        (fc * a, fc * r)
    }
}

/// One control law on a cached plant: a [`LoopSource`] for the margins analysis.
pub struct Reevaluation<'c> {
    cache: &'c PlantCache,
    /// The blend for this law when its weights, mixer or actuator delays differ from
    /// the cache's (else the cache's own is used).
    own_blend: Option<Blend>,
    laws: Vec<LoopLaw>,
    law_poles: Vec<C64>,
    law_states: usize,
    loop_names: Vec<String>,
    actuator_names: Vec<String>,
    loop_delays_s: Vec<f64>,
    actuator_delays_s: Vec<f64>,
    delays: Delays,
    mixing: DMatrix<f64>,
    /// Loop matrices already formed at frequencies the cache does not hold, by the
    /// bits of ω (the same bits give the same matrix).
    memo: RefCell<HashMap<u64, DMatrix<C64>>>,
}

impl<'c> Reevaluation<'c> {
    /// `ctrl` on the cached plant; refused when its actuators differ from the cached
    /// ones (the servos are part of the plant response).
    pub fn new(
        cache: &'c PlantCache,
        ctrl: &ControlSystem,
        delays: DelayModel,
    ) -> Result<Reevaluation<'c>, LoopError> {
        let changed = |why: String| LoopError::PlantChanged(cache.plant.name.clone(), why);
        if ctrl.actuators.len() != cache.actuators.len() {
            return Err(changed(format!(
                "{} actuators, the cache has {}",
                ctrl.actuators.len(),
                cache.actuators.len()
            )));
        }
        for (a, b) in ctrl.actuators.iter().zip(&cache.actuators) {
            let same = a.name == b.name
                && a.hinge_index == b.hinge_index
                && a.k_a == b.k_a
                && a.c_a == b.c_a
                && a.lag_s == b.lag_s;
            if !same {
                return Err(changed(format!(
                    "actuator '{}' differs from the cached one (servo stiffness, damping, lag or hinge)",
                    a.name
                )));
            }
        }
        let key = BlendKey::of(ctrl, cache.plant.ny);
        let own_blend = if key == cache.blend.key {
            None
        } else {
            Some(Blend::new(&cache.plant, key, cache.at, &[])?)
        };
        let mut law_poles = Vec::new();
        let mut law_states = 0;
        let mut laws = Vec::new();
        for l in &ctrl.loops {
            let sec = &l.sections;
            let order = |s: &[(Vec<f64>, Vec<f64>)]| {
                s.iter()
                    .map(|(_, d)| {
                        d.iter()
                            .skip_while(|x| **x == 0.0)
                            .count()
                            .saturating_sub(1)
                    })
                    .sum::<usize>()
            };
            // The poles the law's state-space form has (the blocks it builds).
            let mut p = Vec::new();
            if !l.attitude.is_empty() {
                p.extend(sections_poles(&sec.attitude));
                law_states += order(&sec.attitude);
                if l.ki != 0.0 {
                    p.push(cz(0.0));
                    law_states += 1;
                }
            }
            if !l.rate.is_empty() && l.kd != 0.0 {
                p.extend(sections_poles(&sec.rate));
                law_states += order(&sec.rate);
            }
            p.extend(sections_poles(&sec.command));
            law_states += order(&sec.command);
            law_poles.extend(p);
            laws.push(LoopLaw {
                kp: l.kp,
                ki: l.ki,
                kd: l.kd,
                attitude: sec.attitude.clone(),
                rate: sec.rate.clone(),
                command: sec.command.clone(),
            });
        }
        Ok(Reevaluation {
            cache,
            own_blend,
            laws,
            law_poles,
            law_states,
            loop_names: ctrl.loop_names(),
            actuator_names: ctrl.actuator_names(),
            loop_delays_s: ctrl.loops.iter().map(|l| l.delay_s).collect(),
            actuator_delays_s: ctrl.actuators.iter().map(|a| a.delay_s).collect(),
            delays: match delays {
                DelayModel::Exact => Delays::Exact,
                DelayModel::Pade(n) => Delays::Pade(n),
            },
            mixing: ctrl.mixing.clone(),
            memo: RefCell::new(HashMap::new()),
        })
    }

    /// States of the control law's state-space form.
    pub fn law_states(&self) -> usize {
        self.law_states
    }

    /// The analysis grid: the log grid and the points around the lightly damped poles
    /// of the plant and of the control law.
    pub fn grid(&self) -> Vec<f64> {
        let mut grid = self.cache.plant_grid.clone();
        let law = pole_points(&self.law_poles, &self.cache.grid_opt);
        if !law.is_empty() {
            grid.extend(law);
            sort_dedup(&mut grid);
        }
        grid
    }

    fn blend(&self) -> &Blend {
        self.own_blend.as_ref().unwrap_or(&self.cache.blend)
    }

    /// The cache's blend at ω when this law reads it (its own weights, mixer and
    /// delays, exact delays) and ω is a cached frequency.
    fn cached_blend(&self, w: f64) -> Option<&[C64]> {
        if self.own_blend.is_none() && self.delays == Delays::Exact {
            self.cache.cached(w)
        } else {
            None
        }
    }

    /// The blend at ω: cached where ω is a cached frequency (exact delays, the
    /// cache's own blend), else evaluated.
    fn blend_at(&self, w: f64) -> Result<std::borrow::Cow<'_, [C64]>, LoopError> {
        if let Some(v) = self.cached_blend(w) {
            return Ok(std::borrow::Cow::Borrowed(v));
        }
        Ok(std::borrow::Cow::Owned(self.blend().eval(
            &self.cache.plant,
            w,
            self.delays,
        )?))
    }

    /// H_c = K W P_y at the actuators (undelayed), n_l × n_a, from a blend of that set.
    fn h_actuators(&self, w: f64, b: &[C64]) -> DMatrix<C64> {
        let na = self.actuator_names.len();
        let mut h = DMatrix::zeros(self.laws.len(), na);
        for (l, law) in self.laws.iter().enumerate() {
            let (a, r) = law.at(w);
            for j in 0..na {
                h[(l, j)] = a * b[2 * l * na + j] + r * b[(2 * l + 1) * na + j];
            }
        }
        h
    }

    fn delay(&self, tau: f64, w: f64) -> C64 {
        delay_factor(self.delays, tau, w)
    }
}

impl LoopSource for Reevaluation<'_> {
    fn name(&self) -> &str {
        &self.cache.plant.name
    }
    fn loop_names(&self) -> &[String] {
        &self.loop_names
    }
    fn actuator_names(&self) -> &[String] {
        &self.actuator_names
    }
    fn open_loop_poles(&self) -> Result<Vec<C64>, LoopError> {
        Ok(self
            .cache
            .plant
            .poles
            .iter()
            .chain(&self.law_poles)
            .copied()
            .collect())
    }
    fn loop_matrix(&self, w: f64, at: BreakAt) -> Result<DMatrix<C64>, LoopError> {
        // Cached frequencies are cheap; elsewhere the blend is a residue sum over the
        // plant's modes, and the refinements ask for the same frequency again (a mode's
        // pole frequency once per loop, a peak search's optimum once more).
        let memo = at == self.cache.at && self.cached_blend(w).is_none();
        if memo {
            if let Some(l) = self.memo.borrow().get(&w.to_bits()) {
                return Ok(l.clone());
            }
        }
        let l = self.compute_loop_matrix(w, at)?;
        if memo {
            self.memo.borrow_mut().insert(w.to_bits(), l.clone());
        }
        Ok(l)
    }
    fn mode_coupling(&self, w: f64, at: BreakAt, monitor: usize) -> Result<Vec<f64>, LoopError> {
        let singular = || LoopError::Singular(self.cache.plant.name.clone(), w);
        let nl = self.laws.len();
        let rows: Vec<usize> = self.cache.monitors[monitor]
            .2
            .iter()
            .map(|r| r - self.cache.plant.ny)
            .collect();
        let blend = self.blend();
        match (at, &blend.monitors) {
            // Mode rates for an injection e_k at the axes: P_mon Δ_a M (I + L)⁻¹ e_k.
            (BreakAt::Axes, Some(mon)) => {
                coupling_through_loops(self.loop_matrix(w, at)?, mon, &rows, w, self.name())
            }
            // At the actuators: the rows of H_c (the blend) and of P_mon (folded).
            (BreakAt::Actuators, Some(mon)) => {
                let na = self.actuator_names.len();
                let b = self.blend_at(w)?;
                let hc = self.h_actuators(w, &b);
                let mut acc = vec![cz(0.0); rows.len() * na];
                if !mon[0].1.add_rows_into(w, cz(1.0), &rows, &mut acc) {
                    return Err(singular());
                }
                let mut h = DMatrix::<C64>::zeros(nl + rows.len(), na);
                h.view_mut((0, 0), (nl, na)).copy_from(&hc);
                for (r, chunk) in acc.chunks(na).enumerate() {
                    for (j, z) in chunk.iter().enumerate() {
                        h[(nl + r, j)] = *z;
                    }
                }
                self.couplings(&h, w, at)
            }
            // Without residue forms: the rows of H and P_mon by the Schur kernel.
            _ => {
                let na = self.actuator_names.len();
                let ny = self.cache.plant.ny;
                let all: Vec<usize> = (0..ny).chain(rows.iter().map(|r| r + ny)).collect();
                let p = self
                    .cache
                    .plant
                    .kernel
                    .eval_rows(w, &all)
                    .ok_or_else(singular)?;
                let wp = blend.key.w.map(cz) * p.rows(0, ny);
                let h_c = match at {
                    BreakAt::Actuators => {
                        let b: Vec<C64> = (0..wp.nrows())
                            .flat_map(|i| (0..na).map(move |j| (i, j)))
                            .map(|(i, j)| wp[(i, j)])
                            .collect();
                        self.h_actuators(w, &b)
                    }
                    BreakAt::Axes => {
                        let mut hc = DMatrix::zeros(nl, na);
                        for (l, law) in self.laws.iter().enumerate() {
                            let (a, r) = law.at(w);
                            for j in 0..na {
                                hc[(l, j)] = a * wp[(2 * l, j)] + r * wp[(2 * l + 1, j)];
                            }
                        }
                        hc
                    }
                };
                let mut h = DMatrix::<C64>::zeros(nl + rows.len(), na);
                h.view_mut((0, 0), (nl, na)).copy_from(&h_c);
                h.view_mut((nl, 0), (rows.len(), na))
                    .copy_from(&p.rows(ny, rows.len()));
                self.couplings(&h, w, at)
            }
        }
    }
}

impl Reevaluation<'_> {
    /// L(jω) at the cache's break set (see [`LoopSource::loop_matrix`]), not remembered.
    fn compute_loop_matrix(&self, w: f64, at: BreakAt) -> Result<DMatrix<C64>, LoopError> {
        if at != self.cache.at {
            return Err(LoopError::PlantChanged(
                self.cache.plant.name.clone(),
                format!(
                    "the cache is broken at the {}, not the {}",
                    self.cache.at.as_str(),
                    at.as_str()
                ),
            ));
        }
        let b = self.blend_at(w)?;
        let nl = self.laws.len();
        Ok(match at {
            BreakAt::Axes => {
                // L = −Δ_c K B with B = W P_y Δ_a M.
                let mut l = DMatrix::zeros(nl, nl);
                // Loops usually share a delay: one sin/cos per run of equal delays.
                let mut last: Option<(f64, C64)> = None;
                for (i, law) in self.laws.iter().enumerate() {
                    let (mut a, mut r) = law.at(w);
                    let t = self.loop_delays_s[i];
                    if t > 0.0 {
                        let e = match last {
                            Some((lt, e)) if lt == t => e,
                            _ => {
                                let e = self.delay(t, w);
                                last = Some((t, e));
                                e
                            }
                        };
                        (a, r) = (a * e, r * e);
                    }
                    for m in 0..nl {
                        l[(i, m)] = -(a * b[2 * i * nl + m] + r * b[(2 * i + 1) * nl + m]);
                    }
                }
                l
            }
            BreakAt::Actuators => {
                // L = −M Δ_c H_c Δ_a.
                let mut h = self.h_actuators(w, &b);
                match self.delays {
                    Delays::Exact => {
                        apply_delays(&mut h, w, &self.loop_delays_s, &self.actuator_delays_s)
                    }
                    Delays::Pade(_) => {
                        for (i, &t) in self.loop_delays_s.iter().enumerate() {
                            if t > 0.0 {
                                let e = self.delay(t, w);
                                h.row_mut(i).iter_mut().for_each(|z| *z *= e);
                            }
                        }
                        for (j, &t) in self.actuator_delays_s.iter().enumerate() {
                            if t > 0.0 {
                                let e = self.delay(t, w);
                                h.column_mut(j).iter_mut().for_each(|z| *z *= e);
                            }
                        }
                    }
                }
                -(self.mixing.map(cz) * h)
            }
        })
    }

    /// The couplings from the rows of H (loop rows, then the mode's monitor rows).
    fn couplings(&self, h: &DMatrix<C64>, w: f64, at: BreakAt) -> Result<Vec<f64>, LoopError> {
        // Exact factors in either delay model: the couplings only classify modes.
        coupling_from_rows(
            h,
            self.laws.len(),
            &self.loop_delays_s,
            &self.actuator_delays_s,
            &self.mixing,
            at,
            &self.cache.plant.name,
            w,
        )
    }
}
