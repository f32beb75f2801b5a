//! Per sample and loop: the vehicle modes' nearest poles and couplings (once per
//! sample), one loop's margins on the grid with its crossings refined, and the mode
//! peaks with their stabilization class.

use super::super::source::LoopSource;
use super::{
    assign_mode_poles, db, mode_peak_tol, peak_grid_between, peak_window, phase_deg, pm_of,
    refine_peak_tol, siso_disk_margin_with, siso_margins, summarize, unwrapped_phase_deg, BreakAt,
    ControlSystem, Criteria, DMatrix, LoopError, LoopMargins, LoopResponse, ModeClass, ModeKind,
    ModeMargin, SisoMargins, C64, COUPLED_REL, COUPLING_FLOOR, MIN_PEAK_SAMPLES, TWO_PI,
};

/// A vehicle mode as the margins analysis sees it: its nearest lightly damped pole of
/// the loop system, whether each loop drives its coordinates, and the loop matrices on
/// its local peak grid (when any loop is coupled).
pub(super) struct ModeInfo {
    name: String,
    kind: ModeKind,
    pole: C64,
    coupled: Vec<bool>,
    local: Option<(Vec<f64>, Vec<DMatrix<C64>>)>,
}

/// Each vehicle mode's nearest lightly damped pole and, per loop, whether the loop
/// drives the mode's coordinates — once per sample, not once per loop.
pub(super) fn mode_setup(
    vmodes: &[(String, ModeKind, f64)],
    sys: &dyn LoopSource,
    at: BreakAt,
    grid: &[f64],
    lmats: &[DMatrix<C64>],
) -> Result<Vec<ModeInfo>, LoopError> {
    let poles = sys.open_loop_poles()?;
    let mut mode_info = Vec::new();
    let mode_poles = assign_mode_poles(&poles, vmodes);
    let couplings_all: Vec<Option<Vec<f64>>> = mode_poles
        .iter()
        .enumerate()
        .map(|(mi, p)| p.map(|p| sys.mode_coupling(p.im, at, mi)).transpose())
        .collect::<Result<_, _>>()?;
    // Round-off floor: the largest coupling of any mode into any loop of this sample.
    let c_all = couplings_all
        .iter()
        .flatten()
        .flatten()
        .cloned()
        .fold(0.0, f64::max);
    for (mi, (mname, kind, _)) in vmodes.iter().cloned().enumerate() {
        let (Some(p), Some(couplings)) = (mode_poles[mi], &couplings_all[mi]) else {
            continue;
        };
        let (lo_b, hi_b) = search_bounds(&mode_poles, p);
        let cmax = couplings.iter().cloned().fold(0.0, f64::max);
        let coupled: Vec<bool> = couplings
            .iter()
            .map(|c| *c > COUPLED_REL * cmax && *c > COUPLING_FLOOR * c_all)
            .collect();
        // Loop matrices on the mode's local peak grid, shared by every loop's search:
        // the analysis grid's own points in the window when it has enough of them (it
        // holds 0, ±¼, ±½, ±1, ±2, ±4 ζω_n around every lightly damped pole, already
        // evaluated), else a dedicated 25-point grid.
        let local = if coupled.iter().any(|c| *c) {
            let (lo, hi) = peak_window(p, lo_b, hi_b);
            let first = grid.partition_point(|&w| w < lo);
            let last = grid.partition_point(|&w| w <= hi);
            if last - first >= MIN_PEAK_SAMPLES {
                // The window's ends too: where |L| has no interior peak its maximum
                // over the window is at an end.
                let mut ws = vec![lo];
                let mut ls = vec![sys.loop_matrix(lo, at)?];
                ws.extend_from_slice(&grid[first..last]);
                ls.extend_from_slice(&lmats[first..last]);
                ws.push(hi);
                ls.push(sys.loop_matrix(hi, at)?);
                Some((ws, ls))
            } else {
                let ws = peak_grid_between(p, lo_b, hi_b);
                let ls = ws
                    .iter()
                    .map(|&w| sys.loop_matrix(w, at))
                    .collect::<Result<Vec<_>, _>>()?;
                Some((ws, ls))
            }
        } else {
            None
        };
        mode_info.push(ModeInfo {
            name: mname,
            kind,
            pole: p,
            coupled,
            local,
        });
    }
    Ok(mode_info)
}

/// A mode's peak-search bounds: halfway to the nearest other mode's pole on either
/// side (twins at the same frequency — pitch and yaw — are a different axis).
fn search_bounds(mode_poles: &[Option<C64>], p: C64) -> (f64, f64) {
    let (mut lo_b, mut hi_b) = (0.0, f64::INFINITY);
    for q in mode_poles.iter().flatten() {
        if (q.im - p.im).abs() > 1e-6 * p.im {
            let mid = 0.5 * (q.im + p.im);
            if q.im < p.im {
                lo_b = f64::max(lo_b, mid);
            } else {
                hi_b = f64::min(hi_b, mid);
            }
        }
    }
    (lo_b, hi_b)
}

/// Every frequency [`mode_setup`] and the mode tables ask for outside the analysis
/// grid when the vehicle modes take their poles from `poles`: each mode's damped
/// frequency, its peak window's ends and its dedicated peak grid. A plant cache holds
/// the blend there, so a re-evaluation whose law adds no mode pole finds them.
pub(crate) fn mode_frequencies(poles: &[C64], vmodes: &[(String, ModeKind, f64)]) -> Vec<f64> {
    let mode_poles = assign_mode_poles(poles, vmodes);
    let mut out = Vec::new();
    for p in mode_poles.iter().flatten() {
        let (lo_b, hi_b) = search_bounds(&mode_poles, *p);
        out.push(p.im);
        out.extend(peak_grid_between(*p, lo_b, hi_b));
    }
    out
}

/// Loop k broken alone: its classical margins (crossings outside the coupled mode
/// windows), disk margin, response on the grid, and its mode table.
#[allow(clippy::too_many_arguments)]
pub(super) fn analyze_loop(
    sys: &dyn LoopSource,
    at: BreakAt,
    k: usize,
    names: &[String],
    grid: &[f64],
    lmats: &[DMatrix<C64>],
    dc: f64,
    mode_info: &[ModeInfo],
    ctrl: &ControlSystem,
    keep_response: bool,
) -> Result<(LoopMargins, LoopResponse, Vec<ModeMargin>), LoopError> {
    let on_grid: Vec<C64> = lmats
        .iter()
        .map(|l| {
            crate::frequency::loops::single_loop(l, k)
                .ok_or_else(|| LoopError::Singular(sys.name().to_string(), 0.0))
        })
        .collect::<Result<_, _>>()?;
    let mut idx = 0usize;
    let grid_ref = grid;
    let eval = |w: f64| -> Result<C64, LoopError> {
        // Reuse grid values where the request is a grid point.
        while idx < grid_ref.len() && grid_ref[idx] < w {
            idx += 1;
        }
        if idx < grid_ref.len() && grid_ref[idx] == w {
            return Ok(on_grid[idx]);
        }
        sys.loop_response(w, at, k)
    };
    let all = siso_margins(eval, grid, dc)?;
    let disk = siso_disk_margin_with(|w| sys.loop_response(w, at, k), grid, Some(&on_grid))?;
    // Modes: the nearest lightly damped pole of the loop system to each vehicle
    // mode, kept where this loop actually drives the mode's coordinates.
    let (modes, windows) =
        loop_mode_margins(sys, at, k, &names[k], mode_info, &all, &ctrl.criteria)?;
    // Rigid-body margins: crossings outside the coupled mode windows.
    let classical = summarize(all.gain_crossings, all.phase_crossings, &windows);
    // The response on the grid, for Nichols plots (left empty when nobody keeps it:
    // three transcendental functions per point and loop).
    let response = if keep_response {
        LoopResponse {
            loop_name: names[k].clone(),
            freq_hz: grid.iter().map(|w| w / TWO_PI).collect(),
            gain_db: on_grid.iter().map(|z| db(*z)).collect(),
            phase_deg: unwrapped_phase_deg(&on_grid),
        }
    } else {
        LoopResponse {
            loop_name: names[k].clone(),
            freq_hz: Vec::new(),
            gain_db: Vec::new(),
            phase_deg: Vec::new(),
        }
    };
    let margins = LoopMargins {
        loop_name: names[k].clone(),
        classical,
        disk,
    };
    Ok((margins, response, modes))
}

/// The modes of loop k: the nearest lightly damped pole of the loop system to each
/// vehicle mode, its peak gain and phase where this loop drives the mode's
/// coordinates, and its class; with the frequency windows the classical margins
/// leave to the modes.
pub(super) fn loop_mode_margins(
    sys: &dyn LoopSource,
    at: BreakAt,
    k: usize,
    loop_name: &str,
    mode_info: &[ModeInfo],
    all: &SisoMargins,
    crit: &Criteria,
) -> Result<(Vec<ModeMargin>, Vec<(f64, f64)>), LoopError> {
    let mut modes = Vec::new();
    let mut windows = Vec::new();
    for m in mode_info {
        let (mname, kind, p) = (m.name.clone(), m.kind, m.pole);
        let (wd, zw) = (p.im, (-p.re).max(1e-6 * p.norm()));
        let coupled = m.coupled[k];
        // ±12 ζω_n (+2 %) around a lightly damped mode, at most ±25 % of ω: a
        // moderately damped pole (ζ ≈ 0.08) would otherwise claim the whole
        // rigid band and hide every rigid crossing.
        let window = (12.0 * zw).min(0.25 * wd) + 0.02 * wd;
        if !coupled {
            let l = sys.loop_response(wd, at, k)?;
            modes.push(ModeMargin {
                loop_name: loop_name.to_string(),
                mode: mname,
                kind,
                freq_hz: wd / TWO_PI,
                peak_gain_db: db(l),
                phase_deg: phase_deg(l),
                class: ModeClass::NotCoupled,
                pm_deg: None,
            });
            continue;
        }
        windows.push((wd - window, wd + window));
        let (ws, ls) = m.local.as_ref().expect("coupled modes have a local grid");
        let vals = ls
            .iter()
            .map(|l| {
                crate::frequency::loops::single_loop(l, k)
                    .map(|z| z.norm())
                    .ok_or_else(|| LoopError::Singular(sys.name().to_string(), wd))
            })
            .collect::<Result<Vec<f64>, _>>()?;
        let (wp, _) = refine_peak_tol(
            |w| Ok(sys.loop_response(w, at, k)?.norm()),
            ws,
            &vals,
            mode_peak_tol(zw / p.norm()),
        )?;
        let lp = sys.loop_response(wp, at, k)?;
        let peak_db = db(lp);
        // Phase margin of the mode: at its 0 dB crossings when it has any, else
        // the distance of the peak's phase from the nearest −180° (mod 360°).
        let pm = all
            .gain_crossings
            .iter()
            .filter(|c| (c.freq_rad_s - wd).abs() <= window)
            .map(pm_of)
            .reduce(f64::min)
            .or_else(|| {
                let p = phase_deg(lp).rem_euclid(360.0); // [0, 360)
                Some((p - 180.0).abs())
            });
        let class = if peak_db <= crit.gain_stabilized_db {
            ModeClass::GainStabilized
        } else if pm.is_some_and(|p| p >= crit.phase_stabilized_deg) {
            ModeClass::PhaseStabilized
        } else {
            ModeClass::Unstabilized
        };
        modes.push(ModeMargin {
            loop_name: loop_name.to_string(),
            mode: mname,
            kind,
            freq_hz: wp / TWO_PI,
            peak_gain_db: peak_db,
            phase_deg: phase_deg(lp),
            class,
            pm_deg: pm,
        });
    }
    Ok((modes, windows))
}
