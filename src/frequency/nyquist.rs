//! Closed-loop stability from the generalized Nyquist criterion: the number of
//! closed-loop poles in the right half-plane is Z = P + N, with P the open-loop poles
//! there and N the clockwise encirclements of the origin by det(I + L(s)) along the
//! Nyquist contour (Desoer & Wang's MIMO form; det(I + L) = det(sI − A_cl) /
//! det(sI − A_ol) for the loops broken at either set, by Sylvester's identity).
//!
//! The contour runs up the imaginary axis, around the poles at the origin (rigid-body
//! attitude, integrators) on a small semicircle of radius ρ to the right, and closes
//! at infinity where L → 0 (every loop of the vehicle is strictly proper: servo
//! dynamics sit between command and hinge). By conjugate symmetry only ω > 0 is
//! evaluated: the arg change along the contour is 2Φ + kπ, with Φ the change of
//! arg det(I + L(jω)) from ω = ρ to ∞ and det(I + L(s)) ≈ c s^k on the semicircle
//! (k = closed- minus open-loop poles inside it; c real). Between samples the phase
//! is refined by bisection until every step is below 30°, so the unwrapping cannot
//! skip a turn.

use nalgebra::DMatrix;
use serde::Serialize;

use super::loops::{BreakAt, LoopError, C64};
use super::source::LoopSource;

/// Largest phase step of det(I + L) between neighbouring samples before the interval
/// is bisected, rad.
pub const MAX_STEP_RAD: f64 = std::f64::consts::PI / 6.0;

/// Most extra evaluations the bisection may spend on one contour.
pub const MAX_REFINEMENTS: usize = 20_000;

/// Largest ‖L‖_F at the top of the contour's frequency list: above it det(I + L) stays
/// within nl·asin(0.2) of arg 0 and cannot encircle the origin.
pub const TAIL_NORM: f64 = 0.2;

/// The verdict of the generalized Nyquist criterion.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct NyquistVerdict {
    /// No closed-loop pole in the right half-plane outside the disc of radius ρ.
    pub stable: bool,
    /// Closed-loop poles in the right half-plane, Z = P + N.
    pub unstable_poles: usize,
    /// Open-loop poles in the right half-plane (outside the disc), P.
    pub open_loop_unstable: usize,
    /// Open-loop poles inside the disc |s| < ρ (rigid body, integrators).
    pub origin_poles: usize,
    /// Clockwise encirclements of the origin by det(I + L), N.
    pub encirclements: i64,
    /// Radius of the indentation around the origin, rad/s.
    pub rho_rad_s: f64,
    /// Points of det(I + L) evaluated along ω > 0 (grid, low band, tail, refinements).
    pub points: usize,
}

/// det(I + L).
fn det_i_plus(l: &DMatrix<C64>) -> C64 {
    let n = l.nrows();
    let one = C64::new(1.0, 0.0);
    match n {
        1 => one + l[(0, 0)],
        2 => (one + l[(0, 0)]) * (one + l[(1, 1)]) - l[(0, 1)] * l[(1, 0)],
        3 => {
            let m = |i: usize, j: usize| if i == j { one + l[(i, j)] } else { l[(i, j)] };
            m(0, 0) * (m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1))
                - m(0, 1) * (m(1, 0) * m(2, 2) - m(1, 2) * m(2, 0))
                + m(0, 2) * (m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0))
        }
        _ => (DMatrix::<C64>::identity(n, n) + l).lu().determinant(),
    }
}

/// arg(b / a) in (−π, π].
fn step(a: C64, b: C64) -> f64 {
    (b * a.conj()).arg()
}

/// The Nyquist verdict of `sys` broken at `at`, from its open-loop poles, the loop
/// matrices `lmats` already formed on `grid`, and the extra frequencies below the grid
/// (`low`, from ρ = `low[0]` upward) and above it (`tail`, ending where L has rolled
/// off); `low` and `tail` sorted ascending.
pub fn nyquist_verdict(
    sys: &dyn LoopSource,
    poles: &[C64],
    at: BreakAt,
    grid: &[f64],
    lmats: &[DMatrix<C64>],
    low: &[f64],
    tail: &[f64],
) -> Result<NyquistVerdict, LoopError> {
    let name = sys.name();
    let fail = |why: String| LoopError::Nyquist(name.to_string(), why);
    let rho = *low
        .first()
        .ok_or_else(|| fail("no frequencies below the grid".into()))?;
    let mut unstable = 0usize;
    for p in poles {
        let r = p.norm();
        if r < rho {
            continue;
        } else if p.re.abs() <= 1e-10 * r {
            return Err(fail(format!(
                "an open-loop pole lies on the imaginary axis at {:.6} rad/s: the contour passes through it",
                p.im
            )));
        } else if p.re > 0.0 {
            unstable += 1;
        }
    }
    let f_at = |w: f64| -> Result<C64, LoopError> {
        let f = det_i_plus(&sys.loop_matrix(w, at)?);
        if f.norm() == 0.0 || !f.re.is_finite() || !f.im.is_finite() {
            return Err(fail(format!("det(I + L) is {f} at {w} rad/s")));
        }
        Ok(f)
    };
    // Low-frequency asymptote: det(I + L(s)) ≈ c s^k with c real, so |F| ∝ ω^k and
    // arg F(jρ) ≡ kπ/2 (mod π). Where a pole or zero of the closed or open loop lies
    // within a decade or two of ρ (slow drift late in flight) the asymptote starts
    // lower: ρ shrinks by decades, the path gaining ten points per decade.
    let mut start: Option<(f64, f64, Vec<f64>)> = None;
    let mut last = String::new();
    for shrink in [1.0, 1e-1, 1e-2, 1e-3] {
        let r = rho * shrink;
        let (f0, f1) = (f_at(r)?, f_at(2.0 * r)?);
        let k_est = (f1.norm() / f0.norm()).ln() / 2f64.ln();
        let k = k_est.round();
        let off = (f0.arg() - k * std::f64::consts::FRAC_PI_2).rem_euclid(std::f64::consts::PI);
        let off = off.min(std::f64::consts::PI - off);
        if (k_est - k).abs() <= 0.05 && off <= 0.05 {
            let decades = -shrink.log10();
            let extra: Vec<f64> = (0..(10.0 * decades).round() as usize)
                .map(|i| r * 10f64.powf(i as f64 / 10.0))
                .collect();
            start = Some((r, k, extra));
            break;
        }
        last = format!("at ρ = {r:.3e} rad/s slope {k_est:.3}, phase off by {off:.3} rad");
    }
    let Some((rho, k, extra)) = start else {
        return Err(fail(format!(
            "det(I + L) does not reach its low-frequency asymptote c·s^k down to 1e-3 of the grid's zero-frequency limit ({last}): a pole or zero at the origin's scale"
        )));
    };
    // Open-loop poles inside the (possibly smaller) indentation.
    let origin = poles.iter().filter(|p| p.norm() < rho).count();
    let unstable = unstable
        + poles
            .iter()
            .filter(|p| p.norm() < low[0] && p.norm() >= rho && p.re > 0.0)
            .count();
    // The samples in ascending ω: the extra low decades, the low band, the grid
    // (matrices already formed), the tail.
    let mut ws: Vec<f64> = Vec::with_capacity(extra.len() + low.len() + grid.len() + tail.len());
    let mut fs: Vec<C64> = Vec::with_capacity(ws.capacity());
    for &w in extra.iter().chain(low.iter().filter(|&&w| w < grid[0])) {
        ws.push(w);
        fs.push(f_at(w)?);
    }
    for (w, l) in grid.iter().zip(lmats) {
        ws.push(*w);
        fs.push(det_i_plus(l));
    }
    for &w in tail.iter().filter(|&&w| w > grid[grid.len() - 1]) {
        ws.push(w);
        fs.push(f_at(w)?);
    }
    let (mut phi, refinements) = unwrapped_change(&ws, &fs, &f_at, &fail)?;
    // Close at infinity: L has rolled off, F → 1 (arg 0).
    let top = *ws.last().expect("the grid is not empty");
    let l_top = sys.loop_matrix(top, at)?;
    let norm = l_top.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
    if !(norm <= TAIL_NORM) {
        return Err(fail(format!(
            "the loop has not rolled off at {:.1} Hz (‖L‖ = {norm:.3}): the contour cannot be closed",
            top / super::TWO_PI
        )));
    }
    phi -= fs[fs.len() - 1].arg();
    // Arg change along the clockwise contour, and N = −(that)/2π.
    let total = 2.0 * phi + k * std::f64::consts::PI;
    let turns = total / std::f64::consts::TAU;
    let n = turns.round();
    if (turns - n).abs() > 0.05 {
        return Err(fail(format!(
            "the arg change of det(I + L) around the contour is {turns:.3} turns, not a whole number"
        )));
    }
    let encirclements = -(n as i64);
    let z = unstable as i64 + encirclements;
    if z < 0 {
        return Err(fail(format!(
            "{} open-loop unstable poles and {encirclements} encirclements give a negative count",
            unstable
        )));
    }
    Ok(NyquistVerdict {
        stable: z == 0,
        unstable_poles: z as usize,
        open_loop_unstable: unstable,
        origin_poles: origin,
        encirclements,
        rho_rad_s: rho,
        points: ws.len() + refinements + 1,
    })
}

/// The frequencies the contour adds below a grid starting at `w_min` (from
/// ρ = 1e-4·w_min, the margins' zero-frequency limit, ten per decade) and above one
/// ending at `w_max` (to 1000·w_max, ten per decade), rad/s.
pub fn contour_bands(w_min: f64, w_max: f64) -> (Vec<f64>, Vec<f64>) {
    let low = (0..40)
        .map(|i| 1e-4 * w_min * 10f64.powf(i as f64 / 10.0))
        .collect();
    let tail = (1..=30)
        .map(|i| w_max * 10f64.powf(i as f64 / 10.0))
        .collect();
    (low, tail)
}

/// The change of arg F along the samples `ws` (ascending, F = `fs`), every step below
/// [`MAX_STEP_RAD`] by bisection in log ω; and the refinements it took.
fn unwrapped_change(
    ws: &[f64],
    fs: &[C64],
    f_at: &dyn Fn(f64) -> Result<C64, LoopError>,
    fail: &dyn Fn(String) -> LoopError,
) -> Result<(f64, usize), LoopError> {
    let mut phi = 0.0;
    let mut refinements = 0usize;
    for i in 1..ws.len() {
        let mut stack = vec![(ws[i - 1], fs[i - 1], ws[i], fs[i], 0u32)];
        while let Some((wa, fa, wb, fb, depth)) = stack.pop() {
            let d = step(fa, fb);
            if d.abs() <= MAX_STEP_RAD || depth >= 60 || wb - wa <= 1e-13 * wb {
                if d.abs() > MAX_STEP_RAD {
                    return Err(fail(format!(
                        "det(I + L) turns by {:.1}° within {wa:.9e}…{wb:.9e} rad/s: a closed-loop pole on the imaginary axis",
                        d.to_degrees()
                    )));
                }
                phi += d;
                continue;
            }
            refinements += 1;
            if refinements > MAX_REFINEMENTS {
                return Err(fail(format!(
                    "more than {MAX_REFINEMENTS} refinements of the phase of det(I + L)"
                )));
            }
            let wm = (wa * wb).sqrt();
            let fm = f_at(wm)?;
            // Right half first off the stack: push it last.
            stack.push((wm, fm, wb, fb, depth + 1));
            stack.push((wa, fa, wm, fm, depth + 1));
        }
    }
    Ok((phi, refinements))
}
