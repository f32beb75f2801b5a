//! Stability margins from loop frequency responses: classical gain, phase and delay
//! margins with every crossing refined by root finding, flex/slosh mode peaks and
//! their stabilization class, disk margins (loop at a time and multi-loop), and
//! closed-loop eigenvalue summaries.
//!
//! Convention: L is the loop transfer function in negative feedback, the closed loop
//! is stable-critical at L = −1. Phase is reported in degrees in (−360, 0].

use nalgebra::DMatrix;
use serde::Serialize;

use super::loops::{BreakAt, LoopError, LoopSystem, C64};
use super::source::LoopSource;
use crate::model::control::{ControlSystem, Criteria};

mod per_loop;
pub use super::disk::{
    mu_upper, multiloop_disk_margin, multiloop_disk_margin_with, multiloop_skewed_margin,
    sigma_max, siso_disk_margin, siso_disk_margin_with, siso_skewed_margin, DiskMargin, SkewedDisk,
};
pub(crate) use super::peaks::{
    assign_mode_poles, mode_peak_tol, peak_grid_between, peak_window, refine_peak_tol, COUPLED_REL,
    COUPLING_FLOOR, MIN_PEAK_SAMPLES, POLE_OFFSETS,
};
pub use super::peaks::{mode_peak, nearest_mode_pole, peak_near, ModeClass, ModeKind};
pub(crate) use per_loop::mode_frequencies;
use per_loop::{analyze_loop, mode_setup};

pub(crate) use super::TWO_PI;

/// Frequency grid options.
#[derive(Debug, Clone)]
pub struct GridOptions {
    /// Lowest grid frequency, Hz.
    pub f_min_hz: f64,
    /// Highest grid frequency, Hz.
    pub f_max_hz: f64,
    /// Log-spaced points between them (the grid also gets points around every lightly damped pole).
    pub n_points: usize,
}

impl Default for GridOptions {
    fn default() -> Self {
        GridOptions {
            f_min_hz: 0.01,
            f_max_hz: 50.0,
            n_points: 2000,
        }
    }
}

/// One refined crossing.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Crossing {
    /// Crossing frequency, rad/s.
    pub freq_rad_s: f64,
    /// |L| there, dB.
    pub gain_db: f64,
    /// Phase of L there, degrees.
    pub phase_deg: f64,
}

/// Classical margins of one SISO loop. A margin is +∞ when the loop has no crossing
/// of its kind at all (mode windows included), and None when every such crossing lies
/// in a coupled mode window (the mode table reports those).
#[derive(Debug, Clone, Default, Serialize)]
pub struct SisoMargins {
    /// Gain-reduction (low-frequency, aero) margin, dB (positive = margin).
    pub gm_low_db: Option<f64>,
    /// Frequency of `gm_low_db`, Hz.
    pub gm_low_freq_hz: Option<f64>,
    /// Gain-increase (high-frequency, rigid) margin, dB.
    pub gm_high_db: Option<f64>,
    /// Frequency of `gm_high_db`, Hz.
    pub gm_high_freq_hz: Option<f64>,
    /// Smallest phase margin over all gain crossovers, deg.
    pub pm_deg: Option<f64>,
    /// Frequency of `pm_deg`, Hz.
    pub pm_freq_hz: Option<f64>,
    /// Smallest PM/ω_c over crossovers with positive PM, s.
    pub delay_margin_s: Option<f64>,
    /// Smallest gain margin in either direction over every −180° crossing, the flex
    /// and slosh windows included (|gain| at the crossing), dB: the rigid columns
    /// skip crossings inside coupled mode windows, this one does not.
    pub gm_any_db: Option<f64>,
    /// Frequency of `gm_any_db`, Hz.
    pub gm_any_freq_hz: Option<f64>,
    /// Gain-reduction margin over every −180° crossing with |L| > 1, mode windows
    /// included, dB (+∞ when there is none): what `gm_low_db` would be without the
    /// windows.
    pub gm_low_all_db: Option<f64>,
    /// Frequency of `gm_low_all_db`, Hz.
    pub gm_low_all_freq_hz: Option<f64>,
    /// Gain-increase margin over every −180° crossing with |L| ≤ 1, mode windows
    /// included, dB (+∞ when there is none): the margin that sees a rigid crossing
    /// pulled into a slosh or bending window.
    pub gm_high_all_db: Option<f64>,
    /// Frequency of `gm_high_all_db`, Hz.
    pub gm_high_all_freq_hz: Option<f64>,
    /// Every 0 dB crossing, in frequency order.
    pub gain_crossings: Vec<Crossing>,
    /// Every −180° (mod 360°) crossing, in frequency order.
    pub phase_crossings: Vec<Crossing>,
}

/// Phase of z in degrees, in (−360°, 0] (lags negative, as on a Nichols chart).
pub fn phase_deg(z: C64) -> f64 {
    let p = z.arg().to_degrees();
    if p > 0.0 {
        p - 360.0
    } else {
        p
    }
}

pub(crate) fn db(z: C64) -> f64 {
    20.0 * z.norm().log10()
}

/// Illinois (modified regula falsi) root of f on [a, b] with f(a) f(b) < 0.
pub(crate) fn refine<F: FnMut(f64) -> Option<f64>>(
    mut f: F,
    mut a: f64,
    mut b: f64,
    mut fa: f64,
    mut fb: f64,
) -> Option<f64> {
    let mut side = 0;
    for _ in 0..100 {
        let x = (a * fb - b * fa) / (fb - fa);
        let x = if x.is_finite() && x > a.min(b) && x < a.max(b) {
            x
        } else {
            0.5 * (a + b)
        };
        let fx = f(x)?;
        if fx == 0.0 || (b - a).abs() <= 1e-13 * x.abs() {
            return Some(x);
        }
        if fx * fb < 0.0 {
            a = b;
            fa = fb;
            b = x;
            fb = fx;
            side = 0;
        } else {
            b = x;
            fb = fx;
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        }
        if (b - a).abs() <= 1e-13 * b.abs() {
            return Some(b);
        }
    }
    Some(b)
}

/// Margins of a SISO loop given an evaluator of L(jω) and a sorted grid (rad/s).
/// `dc_rad_s` is a frequency far below the grid where L(0) is read: a negative real
/// L(0) (PD control of an aero-unstable vehicle) is a phase crossing at ω = 0 that no
/// grid search finds.
pub fn siso_margins<F>(eval: F, grid: &[f64], dc_rad_s: f64) -> Result<SisoMargins, LoopError>
where
    F: FnMut(f64) -> Result<C64, LoopError>,
{
    siso_margins_dc(eval, grid, Some(dc_rad_s))
}

/// As [`siso_margins`]; without `dc_rad_s` (a measured response, which says nothing
/// below its first frequency) no ω = 0 crossing is looked for.
pub(crate) fn siso_margins_dc<F>(
    mut eval: F,
    grid: &[f64],
    dc_rad_s: Option<f64>,
) -> Result<SisoMargins, LoopError>
where
    F: FnMut(f64) -> Result<C64, LoopError>,
{
    let vals: Vec<C64> = grid.iter().map(|&w| eval(w)).collect::<Result<_, _>>()?;
    let mut out = SisoMargins::default();
    let mut err = None;
    let mut f = |w: f64| -> Option<C64> {
        match eval(w) {
            Ok(z) => Some(z),
            Err(e) => {
                err = Some(e);
                None
            }
        }
    };
    // ω → 0. A loop with poles at the origin (type 2: a rigid axis under PD) also
    // starts on the negative real axis, but at infinite gain — no gain reduction
    // reaches it, so that is no margin: |L| growing as ω falls tells the two apart.
    if let Some((dc_rad_s, z0)) = dc_rad_s.and_then(|w| Some((w, f(w)?))) {
        let finite_dc = f(10.0 * dc_rad_s).is_some_and(|z1| z0.norm() < 5.0 * z1.norm());
        if z0.re < 0.0 && z0.im.abs() <= 1e-4 * z0.norm() && finite_dc {
            out.phase_crossings.push(Crossing {
                freq_rad_s: 0.0,
                gain_db: db(z0),
                phase_deg: -180.0,
            });
        }
    }
    let ln_gain: Vec<f64> = vals.iter().map(|z| z.norm().ln()).collect();
    for i in 0..grid.len().saturating_sub(1) {
        let (w0, w1) = (grid[i], grid[i + 1]);
        let (z0, z1) = (vals[i], vals[i + 1]);
        // Gain crossover: ln|L| changes sign.
        let (g0, g1) = (ln_gain[i], ln_gain[i + 1]);
        if g0 * g1 < 0.0 || g1 == 0.0 {
            let root = if g1 == 0.0 {
                Some(w1)
            } else {
                refine(|w| f(w).map(|z| z.norm().ln()), w0, w1, g0, g1)
            };
            if let Some(w) = root {
                if let Some(z) = f(w) {
                    out.gain_crossings.push(Crossing {
                        freq_rad_s: w,
                        gain_db: db(z),
                        phase_deg: phase_deg(z),
                    });
                }
            }
        }
        // Phase crossover: Im L changes sign on the negative real side.
        if z0.im * z1.im < 0.0 && (z0.re < 0.0 || z1.re < 0.0) {
            if let Some(w) = refine(|w| f(w).map(|z| z.im), w0, w1, z0.im, z1.im) {
                if let Some(z) = f(w) {
                    if z.re < 0.0 {
                        out.phase_crossings.push(Crossing {
                            freq_rad_s: w,
                            gain_db: db(z),
                            phase_deg: -180.0,
                        });
                    }
                }
            }
        }
    }
    if let Some(e) = err {
        return Err(e);
    }
    Ok(summarize(out.gain_crossings, out.phase_crossings, &[]))
}

/// Margins from crossing lists, ignoring crossings inside the `exclude` frequency
/// bands (rad/s) — the flex and slosh mode windows, whose crossings the mode table
/// reports instead.
pub fn summarize(gain: Vec<Crossing>, phase: Vec<Crossing>, exclude: &[(f64, f64)]) -> SisoMargins {
    let keep = |c: &&Crossing| {
        !exclude
            .iter()
            .any(|(lo, hi)| c.freq_rad_s >= *lo && c.freq_rad_s <= *hi)
    };
    let mut out = SisoMargins::default();
    // No crossing of a kind at all, windows included: that margin is infinite.
    // Crossings that all lie in mode windows leave it None — not known from the rigid
    // crossings; a requirement then fails unless it says `missing = "pass"` (the mode
    // table judges those crossings).
    let (mut any_low, mut any_high) = (false, false);
    for c in &phase {
        any_low |= c.gain_db > 0.0;
        any_high |= c.gain_db <= 0.0;
    }
    if !any_low {
        out.gm_low_db = Some(f64::INFINITY);
        out.gm_low_all_db = Some(f64::INFINITY);
    }
    if !any_high {
        out.gm_high_db = Some(f64::INFINITY);
        out.gm_high_all_db = Some(f64::INFINITY);
    }
    for c in &phase {
        let f = Some(c.freq_rad_s / TWO_PI);
        if c.gain_db > 0.0 {
            if out.gm_low_all_db.is_none_or(|g| c.gain_db < g) {
                (out.gm_low_all_db, out.gm_low_all_freq_hz) = (Some(c.gain_db), f);
            }
        } else if out.gm_high_all_db.is_none_or(|g| -c.gain_db < g) {
            (out.gm_high_all_db, out.gm_high_all_freq_hz) = (Some(-c.gain_db), f);
        }
    }
    if gain.is_empty() {
        out.pm_deg = Some(f64::INFINITY);
        out.delay_margin_s = Some(f64::INFINITY);
    }
    if phase.is_empty() {
        out.gm_any_db = Some(f64::INFINITY);
    }
    for c in phase.iter().filter(keep) {
        if c.gain_db > 0.0 {
            if out.gm_low_db.is_none_or(|g| c.gain_db < g) {
                out.gm_low_db = Some(c.gain_db);
                out.gm_low_freq_hz = Some(c.freq_rad_s / TWO_PI);
            }
        } else if out.gm_high_db.is_none_or(|g| -c.gain_db < g) {
            out.gm_high_db = Some(-c.gain_db);
            out.gm_high_freq_hz = Some(c.freq_rad_s / TWO_PI);
        }
    }
    for c in gain.iter().filter(keep) {
        let pm = pm_of(c);
        if out.pm_deg.is_none_or(|p| pm < p) {
            out.pm_deg = Some(pm);
            out.pm_freq_hz = Some(c.freq_rad_s / TWO_PI);
        }
        if pm > 0.0 {
            let dm = pm.to_radians() / c.freq_rad_s;
            if out.delay_margin_s.is_none_or(|d| dm < d) {
                out.delay_margin_s = Some(dm);
            }
        }
    }
    for c in &phase {
        let g = c.gain_db.abs();
        if out.gm_any_db.is_none_or(|x| g < x) {
            out.gm_any_db = Some(g);
            out.gm_any_freq_hz = Some(c.freq_rad_s / TWO_PI);
        }
    }
    out.gain_crossings = gain;
    out.phase_crossings = phase;
    out
}

/// Phase margin at a gain crossing, deg in (−180, 180].
pub fn pm_of(c: &Crossing) -> f64 {
    let mut pm = c.phase_deg + 180.0;
    if pm > 180.0 {
        pm -= 360.0;
    }
    pm
}

/// Closed-loop eigenvalue summary.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct EigenSummary {
    /// No closed-loop pole with real part above 1e-6 s⁻¹. Rigid drift modes are
    /// Jordan blocks at zero, which floating-point eigensolvers return split by about
    /// √ε·‖A‖ (1e-8…1e-7 here); growth at 1e-6 s⁻¹ takes 11 days to e-fold.
    pub stable: bool,
    /// Largest real part of the closed-loop eigenvalues, 1/s.
    pub max_real: f64,
    /// Smallest damping ratio of the oscillatory eigenvalues.
    pub min_damping: f64,
    /// Frequency of that eigenvalue, Hz.
    pub min_damping_freq_hz: f64,
    /// Number of closed-loop eigenvalues (states of the Padé closed loop).
    pub n_states: usize,
}

impl EigenSummary {
    /// A summary whose eigenvalue numbers were not computed (NaN), with a stability
    /// verdict from elsewhere (the Nyquist criterion) and the closed loop's order.
    pub fn not_computed(stable: bool, n_states: usize) -> EigenSummary {
        EigenSummary {
            stable,
            max_real: f64::NAN,
            min_damping: f64::NAN,
            min_damping_freq_hz: f64::NAN,
            n_states,
        }
    }
}

/// Summary of closed-loop eigenvalues: stability (max Re ≤ 1e-6 1/s), largest real part, least-damped pair.
pub fn eigen_summary(poles: &[C64]) -> EigenSummary {
    let max_real = poles.iter().map(|p| p.re).fold(f64::NEG_INFINITY, f64::max);
    let mut min_damping = f64::INFINITY;
    let mut freq = f64::NAN;
    for p in poles.iter().filter(|p| p.im > 1e-6) {
        let z = -p.re / p.norm();
        if z < min_damping {
            min_damping = z;
            freq = p.norm() / TWO_PI;
        }
    }
    EigenSummary {
        stable: max_real <= 1e-6,
        max_real,
        min_damping,
        min_damping_freq_hz: freq,
        n_states: poles.len(),
    }
}

/// A flex or slosh mode seen in one loop.
#[derive(Debug, Clone, Serialize)]
pub struct ModeMargin {
    /// The loop broken.
    pub loop_name: String,
    /// The vehicle mode (a bending mode or a slosh tank).
    pub mode: String,
    /// Elastic or slosh.
    pub kind: ModeKind,
    /// Frequency of the peak (or of the pole, when not coupled), Hz.
    pub freq_hz: f64,
    /// |L| at the peak, dB.
    pub peak_gain_db: f64,
    /// Phase of L at the peak, degrees.
    pub phase_deg: f64,
    /// How the loop stabilizes it.
    pub class: ModeClass,
    /// Phase margin of the mode, deg: the smallest PM at its 0 dB crossings when the
    /// peak exceeds 0 dB, else the distance of the peak's phase from −180° (mod 360°).
    pub pm_deg: Option<f64>,
}

/// Margins of one loop.
#[derive(Debug, Clone, Serialize)]
pub struct LoopMargins {
    /// The loop broken.
    pub loop_name: String,
    /// Classical margins (crossings outside the coupled mode windows).
    pub classical: SisoMargins,
    /// Balanced disk margin of this loop alone.
    pub disk: DiskMargin,
}

/// Open-loop response of one loop for Nichols plots.
#[derive(Debug, Clone, Serialize)]
pub struct LoopResponse {
    /// The loop broken.
    pub loop_name: String,
    /// Analysis grid, Hz.
    pub freq_hz: Vec<f64>,
    /// |L| on the grid, dB.
    pub gain_db: Vec<f64>,
    /// Phase of L on the grid, degrees, unwrapped.
    pub phase_deg: Vec<f64>,
}

/// Everything the margins analysis reports for one vehicle and condition.
#[derive(Debug, Clone, Serialize)]
pub struct MarginReport {
    /// Vehicle name.
    pub vehicle: String,
    /// Flight condition name.
    pub condition: String,
    /// Where the loops are broken.
    pub break_at: BreakAt,
    /// Per loop, broken one at a time.
    pub loops: Vec<LoopMargins>,
    /// Multi-loop disk margin (all loops perturbed at once).
    pub multiloop_disk: DiskMargin,
    /// Per (loop, vehicle mode).
    pub modes: Vec<ModeMargin>,
    /// Closed-loop eigenvalues (Padé delays).
    pub eigen: EigenSummary,
    /// Per loop, the open-loop response on the grid.
    pub responses: Vec<LoopResponse>,
}

/// Log grid plus points at and around every lightly damped pole of the loop system.
pub fn analysis_grid(sys: &LoopSystem, g: &GridOptions) -> Result<Vec<f64>, LoopError> {
    Ok(grid_with_poles(&sys.kernel()?.poles(), g))
}

/// The log grid of `g` plus points at and around every lightly damped pole in `poles`.
pub(crate) fn grid_with_poles(poles: &[C64], g: &GridOptions) -> Vec<f64> {
    let mut grid = crate::frequency::response::log_grid_rad_s(g.f_min_hz, g.f_max_hz, g.n_points);
    grid.extend(pole_points(poles, g));
    sort_dedup(&mut grid);
    grid
}

/// The analysis-grid points at and around the lightly damped poles in `poles`
/// (0, ±¼, ±½, ±1, ±2, ±4 ζω_n about each damped frequency inside the band).
pub(crate) fn pole_points(poles: &[C64], g: &GridOptions) -> Vec<f64> {
    let (w0, w1) = (TWO_PI * g.f_min_hz, TWO_PI * g.f_max_hz);
    let mut out = Vec::new();
    for p in poles {
        let wn = p.norm();
        if p.im <= 0.0 || wn == 0.0 {
            continue;
        }
        let zeta = (-p.re / wn).abs();
        if zeta < 0.1 {
            for k in POLE_OFFSETS {
                let w = p.im + k * zeta.max(1e-4) * wn;
                if w > w0 && w < w1 {
                    out.push(w);
                }
            }
        }
    }
    out
}

/// Sorts a frequency list and merges points closer than 1e-12 relative.
pub(crate) fn sort_dedup(grid: &mut Vec<f64>) {
    grid.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    grid.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * *b);
}

/// What the open loop gives on the grid: every loop's margins, response and mode
/// table, the multi-loop disk margin, and the loop matrices on the grid.
pub(crate) struct OpenLoop {
    pub(crate) loops: Vec<LoopMargins>,
    pub(crate) multiloop_disk: DiskMargin,
    pub(crate) modes: Vec<ModeMargin>,
    pub(crate) responses: Vec<LoopResponse>,
    pub(crate) lmats: Vec<DMatrix<C64>>,
}

/// The open-loop part of the analysis on any loop source: loop-at-a-time margins with
/// refined crossings, mode peaks, disk margins (loop at a time and multi-loop).
pub(crate) fn open_loop_margins(
    sys: &dyn LoopSource,
    vmodes: &[(String, ModeKind, f64)],
    ctrl: &ControlSystem,
    at: BreakAt,
    grid: &[f64],
    keep_responses: bool,
) -> Result<OpenLoop, LoopError> {
    let dc = 1e-4 * grid[0];
    let names = sys.break_names(at).to_vec();
    // One pass over the grid gives every loop's response.
    let lmats: Vec<DMatrix<C64>> = grid
        .iter()
        .map(|&w| sys.loop_matrix(w, at))
        .collect::<Result<_, _>>()?;
    let mode_info = mode_setup(vmodes, sys, at, grid, &lmats)?;
    let mut loops = Vec::new();
    let mut responses = Vec::new();
    let mut modes = Vec::new();
    for k in 0..names.len() {
        let (margins, response, loop_modes) = analyze_loop(
            sys,
            at,
            k,
            &names,
            grid,
            &lmats,
            dc,
            &mode_info,
            ctrl,
            keep_responses,
        )?;
        loops.push(margins);
        responses.push(response);
        modes.extend(loop_modes);
    }
    let multiloop_disk =
        multiloop_disk_margin_with(|w| sys.loop_matrix(w, at), grid, Some(&lmats))?;
    Ok(OpenLoop {
        loops,
        multiloop_disk,
        modes,
        responses,
        lmats,
    })
}

/// The phase of each response in degrees, unwrapped along the grid.
pub(crate) fn unwrapped_phase_deg(on_grid: &[C64]) -> Vec<f64> {
    let mut phase_unwrapped = Vec::with_capacity(on_grid.len());
    let mut prev: Option<f64> = None;
    for z in on_grid {
        let mut p = phase_deg(*z);
        // Non-finite phases are left alone: 360° steps would never reach them.
        if let Some(q) = prev.filter(|q| q.is_finite() && p.is_finite()) {
            while p - q > 180.0 {
                p -= 360.0;
            }
            while p - q < -180.0 {
                p += 360.0;
            }
        }
        prev = Some(p);
        phase_unwrapped.push(p);
    }
    phase_unwrapped
}
