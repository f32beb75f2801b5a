//! Flex and slosh mode peaks: each vehicle mode's nearest lightly damped closed-loop
//! pole, the local grid around it, and the refined peak of the loop gain there.

pub use super::loops::ModeKind;
use super::loops::{LoopError, C64};

/// Offsets, in units of ζω_n, of the analysis-grid points at and around every lightly
/// damped pole's damped frequency.
pub(crate) const POLE_OFFSETS: [f64; 13] = [
    -8.0, -4.0, -2.0, -1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0,
];
use crate::model::vehicle::Vehicle;

/// Brent's method (parabolic steps with golden-section safeguards) for the maximum of
/// g on [a, b], starting from an interior x0 with g(x0) = g0 ≥ g(a), g(b). Stops at
/// `tol`·|x|: near a smooth maximum g is flat to second order, so tolerances below
/// √ε add evaluations without changing g.
pub(crate) fn brent_max<F: FnMut(f64) -> Option<f64>>(
    mut g: F,
    mut a: f64,
    x0: f64,
    mut b: f64,
    g0: f64,
    tol: f64,
) -> Option<(f64, f64)> {
    const CGOLD: f64 = 0.381_966_011_250_105;
    let (mut x, mut w, mut v) = (x0, x0, x0);
    let (mut fx, mut fw, mut fv) = (-g0, -g0, -g0);
    let (mut d, mut e): (f64, f64) = (0.0, 0.0);
    for _ in 0..100 {
        let xm = 0.5 * (a + b);
        let tol1 = tol * x.abs() + 1e-300;
        let tol2 = 2.0 * tol1;
        if (x - xm).abs() <= tol2 - 0.5 * (b - a) {
            break;
        }
        let mut golden = true;
        if e.abs() > tol1 {
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let etemp = e;
            e = d;
            if !(p.abs() >= (0.5 * q * etemp).abs() || p <= q * (a - x) || p >= q * (b - x)) {
                d = p / q;
                let u = x + d;
                if u - a < tol2 || b - u < tol2 {
                    d = tol1.copysign(xm - x);
                }
                golden = false;
            }
        }
        if golden {
            e = if x >= xm { a - x } else { b - x };
            d = CGOLD * e;
        }
        let u = if d.abs() >= tol1 {
            x + d
        } else {
            x + tol1.copysign(d)
        };
        let fu = -g(u)?;
        if fu <= fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            (v, fv, w, fw, x, fx) = (w, fw, x, fx, u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                (v, fv, w, fw) = (w, fw, u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    Some((x, -fx))
}

/// Relative frequency tolerance of peak searches (≈ 2√ε) where the damping is not
/// known.
pub(crate) const PEAK_TOL: f64 = 3e-8;

/// Relative frequency tolerance of the peak search of a mode with damping ratio ζ.
/// Near the peak the gain falls by ≈ 4.34 (δ/ζω)² dB at a frequency error δ, so
/// δ ≤ 0.02 ζω (Brent's bracket ends within 2 tol) keeps it below 2e-3 dB; capped at
/// 1e-6 of ω, floored at [`PEAK_TOL`].
pub(crate) fn mode_peak_tol(zeta: f64) -> f64 {
    (0.01 * zeta).clamp(PEAK_TOL, 1e-6)
}

/// Maximum of a function sampled on a grid, refined between the neighbours of the
/// best sample.
pub(crate) fn peak_over_grid<F: FnMut(f64) -> Result<f64, LoopError>>(
    mut g: F,
    grid: &[f64],
) -> Result<(f64, f64), LoopError> {
    let vals: Vec<f64> = grid.iter().map(|&w| g(w)).collect::<Result<_, _>>()?;
    refine_peak(g, grid, &vals)
}

/// Refines the best of `vals` (g sampled on `grid`) between its neighbours: Brent's
/// method from the best sample, golden section when that sample is an end point.
pub(crate) fn refine_peak<F: FnMut(f64) -> Result<f64, LoopError>>(
    g: F,
    grid: &[f64],
    vals: &[f64],
) -> Result<(f64, f64), LoopError> {
    refine_peak_tol(g, grid, vals, PEAK_TOL)
}

/// [`refine_peak`] to a relative frequency tolerance `tol`.
pub(crate) fn refine_peak_tol<F: FnMut(f64) -> Result<f64, LoopError>>(
    mut g: F,
    grid: &[f64],
    vals: &[f64],
    tol: f64,
) -> Result<(f64, f64), LoopError> {
    let (mut best, mut bv) = (0, f64::NEG_INFINITY);
    for (i, v) in vals.iter().enumerate() {
        if *v > bv {
            best = i;
            bv = *v;
        }
    }
    let a = grid[best.saturating_sub(1)];
    let b = grid[(best + 1).min(grid.len() - 1)];
    let mut err = None;
    let gv = |w: f64| match g(w) {
        Ok(v) => Some(v),
        Err(e) => {
            err = Some(e);
            None
        }
    };
    let r = if best > 0 && best + 1 < grid.len() {
        brent_max(gv, a, grid[best], b, bv, tol)
    } else if a < b {
        // The best sample is an end point. g just inside it tells: if g rises inward,
        // the end interval holds an interior maximum (its other end is lower) and
        // Brent starts from there; else the end sample is the maximum (a maximum
        // within 1e-3 of the interval from the end would differ from it only to
        // second order).
        let end = grid[best];
        let inner = end + 1e-3 * (a + b - 2.0 * end);
        let mut gv = gv;
        match gv(inner) {
            Some(gi) if gi > bv => brent_max(gv, a, inner, b, gi, tol),
            _ => None,
        }
    } else {
        None
    };
    if let Some(e) = err {
        return Err(e);
    }
    Ok(match r {
        Some((w, v)) if v > bv => (w, v),
        _ => (grid[best], bv),
    })
}

/// The lightly damped (ζ < 0.2) pole with |λ| nearest to ω_n.
pub fn nearest_mode_pole(poles: &[C64], wn: f64) -> Option<C64> {
    poles
        .iter()
        .filter(|p| p.im > 0.0 && (-p.re / p.norm()) < 0.2)
        .min_by(|a, b| {
            (a.norm() - wn)
                .abs()
                .partial_cmp(&(b.norm() - wn).abs())
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .copied()
}

/// Each vehicle mode's lightly damped pole (ζ < 0.2) of the loop system, distinct
/// poles for distinct modes: the (mode, pole) pairs are taken in order of relative
/// distance |λ| vs ω_n. A slosh tank (one entry, two directions) takes a pole and its
/// twin (same frequency, other axis); an elastic mode takes one pole. Nearest-only
/// matching gave two tanks 0.02 Hz apart the same pole.
pub(crate) fn assign_mode_poles(
    poles: &[C64],
    modes: &[(String, ModeKind, f64)],
) -> Vec<Option<C64>> {
    let cand: Vec<C64> = poles
        .iter()
        .filter(|p| p.im > 0.0 && (-p.re / p.norm()) < 0.2)
        .copied()
        .collect();
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, (_, _, wn)) in modes.iter().enumerate() {
        for (j, p) in cand.iter().enumerate() {
            let d = (p.norm() - wn).abs() / wn.max(1e-300);
            // A mode whose own pole is gone (taken, or damped beyond ζ = 0.2) is not
            // matched to an unrelated pole far away.
            if d <= 0.5 {
                pairs.push((d, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut out = vec![None; modes.len()];
    let mut used = vec![false; cand.len()];
    for (_, i, j) in pairs {
        if out[i].is_some() || used[j] {
            continue;
        }
        out[i] = Some(cand[j]);
        used[j] = true;
        if modes[i].1 == ModeKind::Slosh {
            let twin = (0..cand.len())
                .find(|&k| !used[k] && (cand[k] - cand[j]).norm() <= 1e-6 * cand[j].norm());
            if let Some(k) = twin {
                used[k] = true;
            }
        }
    }
    out
}

/// Peak of |L| around a lightly damped pole: a local grid of ±6 ζω_n then golden
/// section. Returns (ω_peak rad/s, peak gain dB).
pub fn peak_near<F: FnMut(f64) -> Result<C64, LoopError>>(
    mut eval: F,
    pole: C64,
) -> Result<(f64, f64), LoopError> {
    let local = peak_grid(pole);
    let (w, mag) = peak_over_grid(|w| Ok(eval(w)?.norm()), &local)?;
    Ok((w, 20.0 * mag.log10()))
}

/// The local grid of [`peak_near`]: ±6 ζω_n around the pole's damped frequency.
pub(crate) fn peak_grid(pole: C64) -> Vec<f64> {
    peak_grid_between(pole, 0.0, f64::INFINITY)
}

/// [`peak_grid`] kept inside (lo, hi) rad/s: closely spaced modes (four slosh tanks
/// within 0.07 Hz) would otherwise all find the strongest one's peak. The window's ends
/// plus the analysis grid's pole offsets inside it (0, ±¼, ±½, ±1, ±2, ±4 ζω_n): the
/// same samples an in-band mode gets from the analysis grid.
pub(crate) fn peak_grid_between(pole: C64, lo_bound: f64, hi_bound: f64) -> Vec<f64> {
    let (lo, hi) = peak_window(pole, lo_bound, hi_bound);
    let (wd, zw) = (pole.im, (-pole.re).max(1e-6 * pole.norm()));
    let mut ws = vec![lo];
    ws.extend(
        POLE_OFFSETS
            .iter()
            .map(|k| wd + k * zw)
            .filter(|&w| w > lo && w < hi),
    );
    ws.push(hi);
    ws
}

/// The peak search window around a lightly damped pole: ±6 ζω_n (at least half the
/// damped frequency away from 0) inside (lo_bound, hi_bound) rad/s.
pub(crate) fn peak_window(pole: C64, lo_bound: f64, hi_bound: f64) -> (f64, f64) {
    let (wd, zw) = (pole.im, (-pole.re).max(1e-6 * pole.norm()));
    let lo = (wd - 6.0 * zw).max(0.5 * wd).max(lo_bound);
    let hi = (wd + 6.0 * zw).min(hi_bound);
    (lo, hi)
}

/// Analysis-grid samples a mode window needs before they replace its own local grid
/// (the pole's points alone give 11 inside ±6 ζω_n).
pub(crate) const MIN_PEAK_SAMPLES: usize = 9;

/// A loop drives a mode when its coupling (the mode's coordinate-rate response to an
/// injection at the loop's break point) exceeds this fraction of the mode's largest
/// coupling over the loops...
pub(crate) const COUPLED_REL: f64 = 1e-3;

/// ...and this fraction of the largest coupling of any mode into any loop of the
/// sample. Below it the number is round-off, not physics: the heavy-lift axial modes
/// couple into the lateral loops at 1e-12…1e-24 where bending modes reach 1e4…1e5, and
/// without the floor their noise-level ratios decided the classification.
pub(crate) const COUPLING_FLOOR: f64 = 1e-9;

/// Peak of |L| near the vehicle mode of nominal frequency ω_n (rad/s).
pub fn mode_peak<F: FnMut(f64) -> Result<C64, LoopError>>(
    eval: F,
    poles: &[C64],
    wn: f64,
) -> Result<(f64, f64), LoopError> {
    let p = nearest_mode_pole(poles, wn).ok_or(LoopError::Singular(
        "no lightly damped pole near the mode".into(),
        wn,
    ))?;
    peak_near(eval, p)
}

/// How a loop stabilizes a mode (the criteria of `[control.criteria]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeClass {
    /// The loop does not drive the mode's coordinates.
    NotCoupled,
    /// The peak stays below the gain-stabilization level.
    GainStabilized,
    /// The peak exceeds it, with a phase margin at least the phase-stabilization one.
    PhaseStabilized,
    /// Neither.
    Unstabilized,
}

impl ModeClass {
    /// The name tables and reports use.
    pub fn as_str(self) -> &'static str {
        match self {
            ModeClass::NotCoupled => "not_coupled",
            ModeClass::GainStabilized => "gain_stabilized",
            ModeClass::PhaseStabilized => "phase_stabilized",
            ModeClass::Unstabilized => "unstabilized",
        }
    }
}

impl std::fmt::Display for ModeClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

/// Nominal mode list of a vehicle: (name, kind, ω rad/s).
pub(crate) fn vehicle_modes(v: &Vehicle) -> Vec<(String, ModeKind, f64)> {
    let mut out = Vec::new();
    for (k, n) in v.mode_names.iter().enumerate() {
        out.push((
            n.clone(),
            ModeKind::Elastic,
            (v.k_b[(k, k)] / v.mu[(k, k)]).abs().sqrt(),
        ));
    }
    for s in &v.slosh {
        out.push((s.name.clone(), ModeKind::Slosh, s.omega_rad_s));
    }
    out
}
