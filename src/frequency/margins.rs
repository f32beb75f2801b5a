//! Stability margins from loop frequency responses: classical gain, phase and delay
//! margins with every crossing refined by root finding, flex/slosh mode peaks and
//! their stabilization class, disk margins (loop at a time and multi-loop), and
//! closed-loop eigenvalue summaries.
//!
//! Convention: L is the loop transfer function in negative feedback, the closed loop
//! is stable-critical at L = −1. Phase is reported in degrees in (−360, 0].

use nalgebra::DMatrix;
use serde::Serialize;

use super::loops::{BreakAt, DelayModel, LoopError, LoopSystem, C64};
use crate::model::control::{ControlSystem, Criteria};
use crate::model::vehicle::Vehicle;

const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

/// Frequency grid options.
#[derive(Debug, Clone)]
pub struct GridOptions {
    pub f_min_hz: f64,
    pub f_max_hz: f64,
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
    pub freq_rad_s: f64,
    pub gain_db: f64,
    pub phase_deg: f64,
}

/// Classical margins of one SISO loop.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SisoMargins {
    /// Gain-reduction (low-frequency, aero) margin, dB (positive = margin).
    pub gm_low_db: Option<f64>,
    pub gm_low_freq_hz: Option<f64>,
    /// Gain-increase (high-frequency, rigid) margin, dB.
    pub gm_high_db: Option<f64>,
    pub gm_high_freq_hz: Option<f64>,
    /// Smallest phase margin over all gain crossovers, deg.
    pub pm_deg: Option<f64>,
    pub pm_freq_hz: Option<f64>,
    /// Smallest PM/ω_c over crossovers with positive PM, s.
    pub delay_margin_s: Option<f64>,
    /// Smallest gain margin in either direction over every −180° crossing, the flex
    /// and slosh windows included (|gain| at the crossing), dB: the rigid columns
    /// skip crossings inside coupled mode windows, this one does not.
    pub gm_any_db: Option<f64>,
    pub gm_any_freq_hz: Option<f64>,
    pub gain_crossings: Vec<Crossing>,
    pub phase_crossings: Vec<Crossing>,
}

/// Disk margin (symmetric, σ = 0).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct DiskMargin {
    pub alpha: f64,
    pub gain_db: f64,
    pub phase_deg: f64,
    pub freq_hz: f64,
}

impl DiskMargin {
    fn from_alpha(alpha: f64, w: f64) -> DiskMargin {
        let gain_db = if alpha < 2.0 {
            20.0 * ((2.0 + alpha) / (2.0 - alpha)).log10()
        } else {
            f64::INFINITY
        };
        DiskMargin {
            alpha,
            gain_db,
            phase_deg: 2.0 * (alpha / 2.0).atan().to_degrees(),
            freq_hz: w / TWO_PI,
        }
    }
}

pub fn phase_deg(z: C64) -> f64 {
    let p = z.arg().to_degrees();
    if p > 0.0 {
        p - 360.0
    } else {
        p
    }
}

fn db(z: C64) -> f64 {
    20.0 * z.norm().log10()
}

/// Illinois (modified regula falsi) root of f on [a, b] with f(a) f(b) < 0.
fn refine<F: FnMut(f64) -> Option<f64>>(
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
pub fn siso_margins<F>(mut eval: F, grid: &[f64], dc_rad_s: f64) -> Result<SisoMargins, LoopError>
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
    if let Some(z0) = f(dc_rad_s) {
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

/// Brent's method (parabolic steps with golden-section safeguards) for the maximum of
/// g on [a, b], starting from an interior x0 with g(x0) = g0 ≥ g(a), g(b). Stops at
/// `tol`·|x|: near a smooth maximum g is flat to second order, so tolerances below
/// √ε add evaluations without changing g.
fn brent_max<F: FnMut(f64) -> Option<f64>>(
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
const PEAK_TOL: f64 = 3e-8;

/// Relative frequency tolerance of the peak search of a mode with damping ratio ζ.
/// Near the peak the gain falls by ≈ 4.34 (δ/ζω)² dB at a frequency error δ, so
/// δ ≤ 0.02 ζω (Brent's bracket ends within 2 tol) keeps it below 2e-3 dB; capped at
/// 1e-6 of ω, floored at [`PEAK_TOL`].
fn mode_peak_tol(zeta: f64) -> f64 {
    (0.01 * zeta).clamp(PEAK_TOL, 1e-6)
}

/// Maximum of a function sampled on a grid, refined between the neighbours of the
/// best sample.
fn peak_over_grid<F: FnMut(f64) -> Result<f64, LoopError>>(
    mut g: F,
    grid: &[f64],
) -> Result<(f64, f64), LoopError> {
    let vals: Vec<f64> = grid.iter().map(|&w| g(w)).collect::<Result<_, _>>()?;
    refine_peak(g, grid, &vals)
}

/// Refines the best of `vals` (g sampled on `grid`) between its neighbours: Brent's
/// method from the best sample, golden section when that sample is an end point.
fn refine_peak<F: FnMut(f64) -> Result<f64, LoopError>>(
    g: F,
    grid: &[f64],
    vals: &[f64],
) -> Result<(f64, f64), LoopError> {
    refine_peak_tol(g, grid, vals, PEAK_TOL)
}

/// [`refine_peak`] to a relative frequency tolerance `tol`.
fn refine_peak_tol<F: FnMut(f64) -> Result<f64, LoopError>>(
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

/// Symmetric disk margin of a SISO loop: α = 1 / max_ω |S − 1/2|, S = 1/(1 + L)
/// (Seiler, Packard & Gahinet 2020). Valid for a stable nominal closed loop.
pub fn siso_disk_margin<F>(eval: F, grid: &[f64]) -> Result<DiskMargin, LoopError>
where
    F: FnMut(f64) -> Result<C64, LoopError>,
{
    siso_disk_margin_with(eval, grid, None)
}

fn balanced_s(l: C64) -> f64 {
    (C64::new(1.0, 0.0) / (C64::new(1.0, 0.0) + l) - C64::new(0.5, 0.0)).norm()
}

/// As [`siso_disk_margin`], reusing L already evaluated on the grid.
pub fn siso_disk_margin_with<F>(
    mut eval: F,
    grid: &[f64],
    on_grid: Option<&[C64]>,
) -> Result<DiskMargin, LoopError>
where
    F: FnMut(f64) -> Result<C64, LoopError>,
{
    let vals: Vec<f64> = match on_grid {
        Some(v) => v.iter().map(|l| balanced_s(*l)).collect(),
        None => grid
            .iter()
            .map(|&w| eval(w).map(balanced_s))
            .collect::<Result<_, _>>()?,
    };
    let (w, peak) = refine_peak(|w| eval(w).map(balanced_s), grid, &vals)?;
    Ok(DiskMargin::from_alpha(1.0 / peak, w))
}

/// Upper bound of the structured singular value of M for diagonal complex scalar
/// perturbations: min over positive diagonal D of σ̄(D M D⁻¹) (exact for up to three
/// blocks). Coordinate search on log D.
pub fn mu_upper(m: &DMatrix<C64>) -> f64 {
    let n = m.nrows();
    // One scratch matrix for the whole search (σ̄ runs ~100 times per μ).
    let mut s = m.clone();
    let mut sigma = |d: &[f64]| -> f64 {
        for j in 0..n {
            for i in 0..n {
                s[(i, j)] = m[(i, j)] * (d[i] - d[j]).exp();
            }
        }
        sigma_max(&s)
    };
    if n == 1 {
        return m[(0, 0)].norm();
    }
    let mut d = vec![0.0; n];
    let mut best = sigma(&d);
    let mut step = 1.0;
    while step > 1e-7 {
        let mut improved = false;
        for i in 1..n {
            for s in [step, -step] {
                d[i] += s;
                let v = sigma(&d);
                if v < best - 1e-15 * best {
                    best = v;
                    improved = true;
                } else {
                    d[i] -= s;
                }
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    best
}

/// Largest singular value of a complex matrix: √λ_max(MᴴM), the eigenvalue by cyclic
/// Jacobi rotations of the Hermitian MᴴM until its off-diagonal part is below ε of its
/// trace (exact to rounding and allocation-light — the multi-loop disk margin needs it
/// at every grid point and inside the D-scaling search).
pub fn sigma_max(m: &DMatrix<C64>) -> f64 {
    let n = m.ncols();
    if n == 0 || m.nrows() == 0 {
        return 0.0;
    }
    if n == 1 {
        return m.column(0).iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
    }
    // G = MᴴM column-major; on the stack for the usual three loops.
    let gram = |g: &mut [C64]| {
        for q in 0..n {
            for p in 0..n {
                g[p + n * q] = m.column(p).dotc(&m.column(q));
            }
        }
    };
    if n <= 3 {
        let mut g = [C64::new(0.0, 0.0); 9];
        gram(&mut g[..n * n]);
        hermitian_max_eig(&mut g[..n * n], n)
    } else {
        let mut g = vec![C64::new(0.0, 0.0); n * n];
        gram(&mut g);
        hermitian_max_eig(&mut g, n)
    }
    .max(0.0)
    .sqrt()
}

/// Largest eigenvalue of a Hermitian n × n matrix g (column-major, overwritten) by
/// cyclic Jacobi rotations until its off-diagonal part is below ε of its trace.
fn hermitian_max_eig(g: &mut [C64], n: usize) -> f64 {
    let ix = |i: usize, j: usize| i + n * j;
    let trace: f64 = (0..n).map(|i| g[ix(i, i)].re).sum();
    for _sweep in 0..30 {
        let mut off = 0.0;
        for p in 0..n {
            for q in p + 1..n {
                off += g[ix(p, q)].norm_sqr();
            }
        }
        if off.sqrt() <= f64::EPSILON * trace {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let c = g[ix(p, q)];
                let h = crate::linalg::norm2(c.re, c.im);
                if h == 0.0 {
                    continue;
                }
                // Phase e^{iφ} = c/|c| makes the pair real: [[a, h], [h, b]], then the
                // symmetric Jacobi rotation (Golub & Van Loan, sym.schur2).
                let ph = c / h;
                let (a, b) = (g[ix(p, p)].re, g[ix(q, q)].re);
                let tau = (b - a) / (2.0 * h);
                let t = if tau >= 0.0 {
                    1.0 / (tau + (1.0 + tau * tau).sqrt())
                } else {
                    -1.0 / (-tau + (1.0 + tau * tau).sqrt())
                };
                let cs = 1.0 / (1.0 + t * t).sqrt();
                let sn = t * cs;
                // V = diag(1, ē^{iφ}) R on columns (p, q): G ← Vᴴ G V.
                let (v_qp, v_qq) = (-sn * ph.conj(), cs * ph.conj());
                for r in 0..n {
                    let (x, y) = (g[ix(r, p)], g[ix(r, q)]);
                    g[ix(r, p)] = x * cs + y * v_qp;
                    g[ix(r, q)] = x * sn + y * v_qq;
                }
                for r in 0..n {
                    let (x, y) = (g[ix(p, r)], g[ix(q, r)]);
                    g[ix(p, r)] = x * cs + y * v_qp.conj();
                    g[ix(q, r)] = x * sn + y * v_qq.conj();
                }
                g[ix(p, q)] = C64::new(0.0, 0.0);
                g[ix(q, p)] = C64::new(0.0, 0.0);
            }
        }
    }
    (0..n).map(|i| g[ix(i, i)].re).fold(0.0, f64::max)
}

/// Multi-loop symmetric disk margin: all loops of the break set perturbed at once,
/// α = 1 / max_ω μ(S − I/2), S = (I + L)⁻¹.
pub fn multiloop_disk_margin<F>(eval: F, grid: &[f64]) -> Result<DiskMargin, LoopError>
where
    F: FnMut(f64) -> Result<DMatrix<C64>, LoopError>,
{
    multiloop_disk_margin_with(eval, grid, None)
}

/// S − I/2 with S = (I + L)⁻¹, in place in one copy of L (this runs at every grid
/// point).
fn balanced_m(l: &DMatrix<C64>, w: f64) -> Result<DMatrix<C64>, LoopError> {
    let mut m = l.clone();
    for i in 0..m.nrows() {
        m[(i, i)] += C64::new(1.0, 0.0);
    }
    if !m.try_inverse_mut() {
        return Err(LoopError::Singular("multi-loop".into(), w));
    }
    for i in 0..m.nrows() {
        m[(i, i)] -= C64::new(0.5, 0.0);
    }
    Ok(m)
}

/// As [`multiloop_disk_margin`], reusing loop matrices already evaluated on the grid.
/// μ ≤ σ̄, so μ is computed only where σ̄ exceeds the best μ so far (branch and bound).
pub fn multiloop_disk_margin_with<F>(
    mut eval: F,
    grid: &[f64],
    on_grid: Option<&[DMatrix<C64>]>,
) -> Result<DiskMargin, LoopError>
where
    F: FnMut(f64) -> Result<DMatrix<C64>, LoopError>,
{
    let mats: Vec<DMatrix<C64>> = match on_grid {
        Some(v) => v
            .iter()
            .zip(grid)
            .map(|(l, &w)| balanced_m(l, w))
            .collect::<Result<_, _>>()?,
        None => grid
            .iter()
            .map(|&w| balanced_m(&eval(w)?, w))
            .collect::<Result<_, _>>()?,
    };
    // Branch and bound on μ ≤ σ̄ ≤ ‖·‖_F, computing σ̄ only where needed: (a) σ̄ in
    // decreasing Frobenius norm until the norm falls below the largest σ̄ found (that
    // set holds the σ̄ maximum); (b) μ over that set in decreasing σ̄ until σ̄ falls
    // below the best μ; (c) the other points whose norm still exceeds the best μ.
    // Every point with σ̄ above the final best gets its μ, so the maximum and argmax
    // are those of the exhaustive search.
    let frob: Vec<f64> = mats
        .iter()
        .map(|m| m.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt())
        .collect();
    let mut order: Vec<usize> = (0..grid.len()).collect();
    order.sort_by(|&a, &b| frob[b].total_cmp(&frob[a]));
    let mut sig = vec![f64::NAN; grid.len()];
    let mut sig_best: f64 = 0.0;
    let mut head = 0;
    while head < order.len() && frob[order[head]] > sig_best {
        let i = order[head];
        sig[i] = sigma_max(&mats[i]);
        sig_best = sig_best.max(sig[i]);
        head += 1;
    }
    let mut first: Vec<usize> = order[..head].to_vec();
    first.sort_by(|&a, &b| sig[b].total_cmp(&sig[a]));
    let mut mu = vec![0.0; grid.len()];
    let mut best: f64 = 0.0;
    for &i in &first {
        if sig[i] <= best {
            break;
        }
        mu[i] = mu_upper(&mats[i]);
        best = best.max(mu[i]);
    }
    for &i in &order[head..] {
        if frob[i] <= best {
            break;
        }
        if sigma_max(&mats[i]) > best {
            mu[i] = mu_upper(&mats[i]);
            best = best.max(mu[i]);
        }
    }
    let (w, peak) = refine_peak(|w| Ok(mu_upper(&balanced_m(&eval(w)?, w)?)), grid, &mu)?;
    Ok(DiskMargin::from_alpha(1.0 / peak, w))
}

/// Closed-loop eigenvalue summary.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct EigenSummary {
    /// No closed-loop pole with real part above 1e-6 s⁻¹. Rigid drift modes are
    /// Jordan blocks at zero, which floating-point eigensolvers return split by about
    /// √ε·‖A‖ (1e-8…1e-7 here); growth at 1e-6 s⁻¹ takes 11 days to e-fold.
    pub stable: bool,
    pub max_real: f64,
    pub min_damping: f64,
    pub min_damping_freq_hz: f64,
    pub n_states: usize,
}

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
    pub loop_name: String,
    pub mode: String,
    /// "elastic" or "slosh".
    pub kind: String,
    pub freq_hz: f64,
    pub peak_gain_db: f64,
    pub phase_deg: f64,
    /// "gain_stabilized", "phase_stabilized" or "unstabilized".
    pub class: String,
    /// Phase margin of the mode, deg: the smallest PM at its 0 dB crossings when the
    /// peak exceeds 0 dB, else the distance of the peak's phase from −180° (mod 360°).
    pub pm_deg: Option<f64>,
}

/// Margins of one loop.
#[derive(Debug, Clone, Serialize)]
pub struct LoopMargins {
    pub loop_name: String,
    pub classical: SisoMargins,
    pub disk: DiskMargin,
}

/// Open-loop response of one loop for Nichols plots.
#[derive(Debug, Clone, Serialize)]
pub struct LoopResponse {
    pub loop_name: String,
    pub freq_hz: Vec<f64>,
    pub gain_db: Vec<f64>,
    pub phase_deg: Vec<f64>,
}

/// Everything the margins analysis reports for one vehicle and condition.
#[derive(Debug, Clone, Serialize)]
pub struct MarginReport {
    pub vehicle: String,
    pub condition: String,
    pub break_at: String,
    pub loops: Vec<LoopMargins>,
    pub multiloop_disk: DiskMargin,
    pub modes: Vec<ModeMargin>,
    pub eigen: EigenSummary,
    pub responses: Vec<LoopResponse>,
}

/// Offsets, in units of ζω_n, of the analysis-grid points at and around every lightly
/// damped pole's damped frequency.
const POLE_OFFSETS: [f64; 13] = [
    -8.0, -4.0, -2.0, -1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0,
];

/// Log grid plus points at and around every lightly damped pole of the loop system.
pub fn analysis_grid(sys: &LoopSystem, g: &GridOptions) -> Result<Vec<f64>, LoopError> {
    let (w0, w1) = (TWO_PI * g.f_min_hz, TWO_PI * g.f_max_hz);
    let mut grid = crate::frequency::response::log_grid_rad_s(g.f_min_hz, g.f_max_hz, g.n_points);
    for p in sys.kernel()?.poles() {
        let wn = p.norm();
        if p.im <= 0.0 || wn == 0.0 {
            continue;
        }
        let zeta = (-p.re / wn).abs();
        if zeta < 0.1 {
            for k in POLE_OFFSETS {
                let w = p.im + k * zeta.max(1e-4) * wn;
                if w > w0 && w < w1 {
                    grid.push(w);
                }
            }
        }
    }
    grid.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    grid.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * *b);
    Ok(grid)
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
fn assign_mode_poles(poles: &[C64], modes: &[(String, String, f64)]) -> Vec<Option<C64>> {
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
        if modes[i].1 == "slosh" {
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
fn peak_grid(pole: C64) -> Vec<f64> {
    peak_grid_between(pole, 0.0, f64::INFINITY)
}

/// [`peak_grid`] kept inside (lo, hi) rad/s: closely spaced modes (four slosh tanks
/// within 0.07 Hz) would otherwise all find the strongest one's peak. The window's ends
/// plus the analysis grid's pole offsets inside it (0, ±¼, ±½, ±1, ±2, ±4 ζω_n): the
/// same samples an in-band mode gets from the analysis grid.
fn peak_grid_between(pole: C64, lo_bound: f64, hi_bound: f64) -> Vec<f64> {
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
fn peak_window(pole: C64, lo_bound: f64, hi_bound: f64) -> (f64, f64) {
    let (wd, zw) = (pole.im, (-pole.re).max(1e-6 * pole.norm()));
    let lo = (wd - 6.0 * zw).max(0.5 * wd).max(lo_bound);
    let hi = (wd + 6.0 * zw).min(hi_bound);
    (lo, hi)
}

/// Analysis-grid samples a mode window needs before they replace its own local grid
/// (the pole's points alone give 11 inside ±6 ζω_n).
const MIN_PEAK_SAMPLES: usize = 9;

/// A loop drives a mode when its coupling (the mode's coordinate-rate response to an
/// injection at the loop's break point) exceeds this fraction of the mode's largest
/// coupling over the loops...
const COUPLED_REL: f64 = 1e-3;

/// ...and this fraction of the largest coupling of any mode into any loop of the
/// sample. Below it the number is round-off, not physics: the heavy-lift axial modes
/// couple into the lateral loops at 1e-12…1e-24 where bending modes reach 1e4…1e5, and
/// without the floor their noise-level ratios decided the classification.
const COUPLING_FLOOR: f64 = 1e-9;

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

/// Nominal mode list of a vehicle: (name, kind, ω rad/s).
fn vehicle_modes(v: &Vehicle) -> Vec<(String, String, f64)> {
    let mut out = Vec::new();
    for (k, n) in v.mode_names.iter().enumerate() {
        out.push((
            n.clone(),
            "elastic".to_string(),
            (v.k_b[(k, k)] / v.mu[(k, k)]).abs().sqrt(),
        ));
    }
    for s in &v.slosh {
        out.push((s.name.clone(), "slosh".to_string(), s.omega_rad_s));
    }
    out
}

/// Full margins analysis of one vehicle and flight condition.
pub fn analyze(
    v: &Vehicle,
    cond: usize,
    ctrl: &ControlSystem,
    at: BreakAt,
    grid_opt: &GridOptions,
) -> Result<MarginReport, LoopError> {
    let (plant, ss) = crate::dynamics::linear::assemble_standard(v, cond, Default::default())?;
    let sys = LoopSystem::build_from(v, cond, ctrl, DelayModel::Exact, &plant, &ss)?;
    let grid = analysis_grid(&sys, grid_opt)?;
    let dc = 1e-4 * grid[0];
    let n_break = match at {
        BreakAt::Axes => sys.n_loops(),
        BreakAt::Actuators => sys.n_actuators(),
    };
    let names = match at {
        BreakAt::Axes => sys.loop_names.clone(),
        BreakAt::Actuators => sys.actuator_names.clone(),
    };
    // One pass over the grid gives every loop's response.
    let lmats: Vec<DMatrix<C64>> = grid
        .iter()
        .map(|&w| sys.loop_matrix(w, at))
        .collect::<Result<_, _>>()?;
    let mut loops = Vec::new();
    let mut responses = Vec::new();
    let mut modes = Vec::new();
    let poles = sys.kernel()?.poles();
    // Each vehicle mode's nearest lightly damped pole and, per loop, whether the loop
    // drives the mode's coordinates — once per sample, not once per loop.
    let mut mode_info = Vec::new();
    let vmodes = vehicle_modes(v);
    let mode_poles = assign_mode_poles(&poles, &vmodes);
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
    for (mi, (mname, kind, _)) in vmodes.into_iter().enumerate() {
        let (Some(p), Some(couplings)) = (mode_poles[mi], &couplings_all[mi]) else {
            continue;
        };
        // Search bounds: halfway to the nearest other mode's pole on either side
        // (twins at the same frequency — pitch and yaw — are a different axis).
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
        mode_info.push((mname, kind, p, coupled, local));
    }
    for k in 0..n_break {
        let on_grid: Vec<C64> = lmats
            .iter()
            .map(|l| {
                super::loops::single_loop(l, k).ok_or(LoopError::Singular(sys.name.clone(), 0.0))
            })
            .collect::<Result<_, _>>()?;
        let mut idx = 0usize;
        let grid_ref = &grid;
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
        let all = siso_margins(eval, &grid, dc)?;
        let disk = siso_disk_margin_with(|w| sys.loop_response(w, at, k), &grid, Some(&on_grid))?;
        // Modes: the nearest lightly damped pole of the loop system to each vehicle
        // mode, kept where this loop actually drives the mode's coordinates.
        let mut windows = Vec::new();
        for (mname, kind, p, coupled, local) in &mode_info {
            let (mname, kind, p) = (mname.clone(), kind.clone(), *p);
            let (wd, zw) = (p.im, (-p.re).max(1e-6 * p.norm()));
            let coupled = coupled[k];
            // ±12 ζω_n (+2 %) around a lightly damped mode, at most ±25 % of ω: a
            // moderately damped pole (ζ ≈ 0.08) would otherwise claim the whole
            // rigid band and hide every rigid crossing.
            let window = (12.0 * zw).min(0.25 * wd) + 0.02 * wd;
            if !coupled {
                let l = sys.loop_response(wd, at, k)?;
                modes.push(ModeMargin {
                    loop_name: names[k].clone(),
                    mode: mname,
                    kind,
                    freq_hz: wd / TWO_PI,
                    peak_gain_db: db(l),
                    phase_deg: phase_deg(l),
                    class: "not_coupled".to_string(),
                    pm_deg: None,
                });
                continue;
            }
            windows.push((wd - window, wd + window));
            let (ws, ls) = local.as_ref().expect("coupled modes have a local grid");
            let vals = ls
                .iter()
                .map(|l| {
                    super::loops::single_loop(l, k)
                        .map(|z| z.norm())
                        .ok_or(LoopError::Singular(sys.name.clone(), wd))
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
            let crit: &Criteria = &ctrl.criteria;
            let class = if peak_db <= crit.gain_stabilized_db {
                "gain_stabilized"
            } else if pm.is_some_and(|p| p >= crit.phase_stabilized_deg) {
                "phase_stabilized"
            } else {
                "unstabilized"
            };
            modes.push(ModeMargin {
                loop_name: names[k].clone(),
                mode: mname,
                kind,
                freq_hz: wp / TWO_PI,
                peak_gain_db: peak_db,
                phase_deg: phase_deg(lp),
                class: class.to_string(),
                pm_deg: pm,
            });
        }
        // Rigid-body margins: crossings outside the coupled mode windows.
        let classical = summarize(all.gain_crossings, all.phase_crossings, &windows);
        let mut phase_unwrapped = Vec::with_capacity(grid.len());
        let mut prev: Option<f64> = None;
        for z in &on_grid {
            let mut p = phase_deg(*z);
            if let Some(q) = prev {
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
        responses.push(LoopResponse {
            loop_name: names[k].clone(),
            freq_hz: grid.iter().map(|w| w / TWO_PI).collect(),
            gain_db: on_grid.iter().map(|z| db(*z)).collect(),
            phase_deg: phase_unwrapped,
        });
        loops.push(LoopMargins {
            loop_name: names[k].clone(),
            classical,
            disk,
        });
    }
    let multiloop_disk =
        multiloop_disk_margin_with(|w| sys.loop_matrix(w, at), &grid, Some(&lmats))?;
    // Closed loop with the delays in Padé form, from the exact system plus the Padé
    // blocks (the eigenvalues of a Padé-mode build: those of the matrix plus the Padé
    // poles its delay grouping leaves out).
    let (acl, mut cl_poles) = sys
        .closed_loop_pade_real(ctrl.pade_order)
        .ok_or_else(|| LoopError::AlgebraicLoop(sys.name.clone()))?;
    cl_poles.extend(
        crate::linalg::eigenvalues(&acl)
            .ok_or_else(|| LoopError::Schur(format!("{} (closed-loop eigenvalues)", sys.name)))?,
    );
    Ok(MarginReport {
        vehicle: v.def.name.clone(),
        condition: v.def.conditions[cond].name.clone(),
        break_at: match at {
            BreakAt::Axes => "axes".into(),
            BreakAt::Actuators => "actuators".into(),
        },
        loops,
        multiloop_disk,
        modes,
        eigen: eigen_summary(&cl_poles),
        responses,
    })
}
