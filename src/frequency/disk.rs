//! Disk margins: the balanced (σ = 0) loop-at-a-time disk margin of one loop, and
//! the multi-loop disk margin from an upper bound of μ (D-scaled σ̄ of S − I/2).

use nalgebra::DMatrix;
use serde::Serialize;

use super::loops::{LoopError, C64};
use super::peaks::refine_peak;
use super::TWO_PI;

/// Disk margin (symmetric, σ = 0).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct DiskMargin {
    /// Disk size α: the loop tolerates simultaneous gain and phase changes inside the disk of radius α (balanced, σ = 0).
    pub alpha: f64,
    /// The gain margin α implies, ± dB.
    pub gain_db: f64,
    /// The phase margin α implies, ± degrees.
    pub phase_deg: f64,
    /// Frequency of the smallest disk, Hz.
    pub freq_hz: f64,
}

impl DiskMargin {
    pub(crate) fn from_alpha(alpha: f64, w: f64) -> DiskMargin {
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

/// Symmetric disk margin of a SISO loop: α = 1 / max_ω |S − 1/2|, S = 1/(1 + L)
/// (Seiler, Packard & Gahinet 2020). Valid for a stable nominal closed loop.
pub fn siso_disk_margin<F>(eval: F, grid: &[f64]) -> Result<DiskMargin, LoopError>
where
    F: FnMut(f64) -> Result<C64, LoopError>,
{
    siso_disk_margin_with(eval, grid, None)
}

pub(crate) fn balanced_s(l: C64) -> f64 {
    skewed_s(l, 0.0)
}

/// |S + (σ − 1)/2|, S = 1/(1 + L): the SISO disk margin with skew σ is its inverse
/// peak (Seiler, Packard & Gahinet 2020, eq. 13); σ = 0 gives S − 1/2.
pub(crate) fn skewed_s(l: C64, sigma: f64) -> f64 {
    (C64::new(1.0, 0.0) / (C64::new(1.0, 0.0) + l) + C64::new(0.5 * (sigma - 1.0), 0.0)).norm()
}

/// A disk margin with skew σ: the loop tolerates every simultaneous gain and phase
/// change f = (1 + (1 − σ)/2 δ) / (1 − (1 + σ)/2 δ), |δ| < α (Seiler, Packard &
/// Gahinet 2020, eq. 8). σ = 0 is the balanced disk, σ = 1 the disk of S (α is the
/// distance of the Nyquist curve from −1), σ = −1 the disk of T.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SkewedDisk {
    /// Skew σ.
    pub sigma: f64,
    /// Disk size α.
    pub alpha: f64,
    /// Smallest tolerated gain factor (the disk's left real-axis intercept; ≤ 0: any
    /// gain reduction).
    pub gain_low: f64,
    /// Largest tolerated gain factor (+∞: any increase).
    pub gain_high: f64,
    /// `gain_low` in dB (−∞ when it is ≤ 0).
    pub gain_low_db: f64,
    /// `gain_high` in dB.
    pub gain_high_db: f64,
    /// Tolerated phase change at unit gain, ± degrees (180 when the disk holds the
    /// whole unit circle).
    pub phase_deg: f64,
    /// Frequency of the smallest disk, Hz (NaN when α is 0 for an unstable closed loop).
    pub freq_hz: f64,
}

impl SkewedDisk {
    /// The gain and phase ranges of the disk of size α and skew σ at ω (rad/s).
    pub fn from_alpha(alpha: f64, sigma: f64, w: f64) -> SkewedDisk {
        let (a, b) = (0.5 * (1.0 - sigma), 0.5 * (1.0 + sigma));
        let gain_low = (1.0 - a * alpha) / (1.0 + b * alpha);
        let gain_high = if b * alpha < 1.0 {
            (1.0 + a * alpha) / (1.0 - b * alpha)
        } else {
            f64::INFINITY
        };
        // e^{jφ} is in the disk iff |e^{jφ} − 1| ≤ α |a + b e^{jφ}|; with a + b = 1
        // that is 4 sin²(φ/2) ≤ α² (1 − 4ab sin²(φ/2)).
        let s2 = alpha * alpha / (4.0 * (1.0 + a * b * alpha * alpha));
        let phase_deg = if !(0.0..1.0).contains(&s2) {
            180.0
        } else {
            2.0 * s2.sqrt().asin().to_degrees()
        };
        let db = |g: f64| {
            if g > 0.0 {
                20.0 * g.log10()
            } else {
                f64::NEG_INFINITY
            }
        };
        SkewedDisk {
            sigma,
            alpha,
            gain_low,
            gain_high,
            gain_low_db: db(gain_low),
            gain_high_db: db(gain_high),
            phase_deg,
            freq_hz: w / TWO_PI,
        }
    }
}

/// SISO disk margin with skew σ: α = 1 / max_ω |S + (σ − 1)/2| over the grid, the
/// peak refined (`on_grid`: L already evaluated there). Valid for a stable nominal
/// closed loop.
pub fn siso_skewed_margin<F>(
    mut eval: F,
    grid: &[f64],
    on_grid: &[C64],
    sigma: f64,
) -> Result<SkewedDisk, LoopError>
where
    F: FnMut(f64) -> Result<C64, LoopError>,
{
    let vals: Vec<f64> = on_grid.iter().map(|l| skewed_s(*l, sigma)).collect();
    let (w, peak) = refine_peak(|w| eval(w).map(|l| skewed_s(l, sigma)), grid, &vals)?;
    Ok(SkewedDisk::from_alpha(1.0 / peak, sigma, w))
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
/// blocks). σ̄(e^d M e^−d) is convex in d (Sezginer & Overton 1990) but not smooth
/// where the largest singular value is repeated — at the optimum, typically — so the
/// search is a pattern search on log D over the coordinate directions and, for each
/// pair, their sum and difference (a coordinate-only search crawls along the ridge of
/// a repeated σ̄: tens of thousands of steps on weakly coupled loops). A move must
/// improve σ̄ by 1e-12 relative; the step halves to 1e-7.
pub fn mu_upper(m: &DMatrix<C64>) -> f64 {
    let n = m.nrows();
    // One scratch matrix for the whole search.
    let mut s = m.clone();
    let mut e = vec![0.0; n];
    let mut sigma = |d: &[f64]| -> f64 {
        for (e, d) in e.iter_mut().zip(d) {
            *e = d.exp();
        }
        for j in 0..n {
            for i in 0..n {
                s[(i, j)] = m[(i, j)] * (e[i] / e[j]);
            }
        }
        sigma_max(&s)
    };
    if n == 1 {
        return m[(0, 0)].norm();
    }
    // Directions on the free coordinates 1..n (d_0 = 0 fixes the scale).
    let mut dirs: Vec<Vec<(usize, f64)>> = (1..n).map(|i| vec![(i, 1.0)]).collect();
    for i in 1..n {
        for j in i + 1..n {
            dirs.push(vec![(i, 1.0), (j, 1.0)]);
            dirs.push(vec![(i, 1.0), (j, -1.0)]);
        }
    }
    let mut d = vec![0.0; n];
    let mut best = sigma(&d);
    let mut step = 1.0;
    let mut trial = vec![0.0; n];
    while step > 1e-7 {
        let mut improved = false;
        for dir in &dirs {
            for sg in [step, -step] {
                trial.copy_from_slice(&d);
                for &(i, c) in dir {
                    trial[i] += sg * c;
                }
                let v = sigma(&trial);
                if v < best * (1.0 - 1e-12) {
                    best = v;
                    d.copy_from_slice(&trial);
                    improved = true;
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
/// cyclic Jacobi rotations until its off-diagonal part is below ε of its trace. The
/// usual two and three loops get the same sweeps with their size a constant (loops
/// unrolled, no bounds checks; the same operations in the same order, so the same bits).
pub(crate) fn hermitian_max_eig(g: &mut [C64], n: usize) -> f64 {
    match n {
        2 => jacobi_max::<2>(g),
        3 => jacobi_max::<3>(g),
        _ => jacobi_sweeps(g, n),
    }
}

fn jacobi_max<const N: usize>(g: &mut [C64]) -> f64 {
    jacobi_sweeps(&mut g[..N * N], N)
}

#[inline(always)]
fn jacobi_sweeps(g: &mut [C64], n: usize) -> f64 {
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

/// S + (σ − 1)/2 I with S = (I + L)⁻¹ (σ = 0: S − I/2), in place in one copy of L
/// (this runs at every grid point).
pub(crate) fn skewed_m(l: &DMatrix<C64>, w: f64, sigma: f64) -> Result<DMatrix<C64>, LoopError> {
    let mut m = l.clone();
    for i in 0..m.nrows() {
        m[(i, i)] += C64::new(1.0, 0.0);
    }
    if !m.try_inverse_mut() {
        return Err(LoopError::Singular("multi-loop".into(), w));
    }
    for i in 0..m.nrows() {
        m[(i, i)] += C64::new(0.5 * (sigma - 1.0), 0.0);
    }
    Ok(m)
}

/// As [`multiloop_disk_margin`], reusing loop matrices already evaluated on the grid.
/// μ ≤ σ̄, so μ is computed only where σ̄ exceeds the best μ so far (branch and bound).
pub fn multiloop_disk_margin_with<F>(
    eval: F,
    grid: &[f64],
    on_grid: Option<&[DMatrix<C64>]>,
) -> Result<DiskMargin, LoopError>
where
    F: FnMut(f64) -> Result<DMatrix<C64>, LoopError>,
{
    let (w, peak) = multiloop_peak(eval, grid, on_grid, 0.0)?;
    Ok(DiskMargin::from_alpha(1.0 / peak, w))
}

/// Multi-loop disk margin with skew σ: α = 1 / max_ω μ(S + (σ − 1)/2 I).
pub fn multiloop_skewed_margin<F>(
    eval: F,
    grid: &[f64],
    on_grid: &[DMatrix<C64>],
    sigma: f64,
) -> Result<SkewedDisk, LoopError>
where
    F: FnMut(f64) -> Result<DMatrix<C64>, LoopError>,
{
    let (w, peak) = multiloop_peak(eval, grid, Some(on_grid), sigma)?;
    Ok(SkewedDisk::from_alpha(1.0 / peak, sigma, w))
}

/// The frequency and value of max_ω μ(S + (σ − 1)/2 I).
fn multiloop_peak<F>(
    mut eval: F,
    grid: &[f64],
    on_grid: Option<&[DMatrix<C64>]>,
    sigma: f64,
) -> Result<(f64, f64), LoopError>
where
    F: FnMut(f64) -> Result<DMatrix<C64>, LoopError>,
{
    let mats: Vec<DMatrix<C64>> = match on_grid {
        Some(v) => v
            .iter()
            .zip(grid)
            .map(|(l, &w)| skewed_m(l, w, sigma))
            .collect::<Result<_, _>>()?,
        None => grid
            .iter()
            .map(|&w| skewed_m(&eval(w)?, w, sigma))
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
    refine_peak(|w| Ok(mu_upper(&skewed_m(&eval(w)?, w, sigma)?)), grid, &mu)
}
