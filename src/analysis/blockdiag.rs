//! Block-diagonal frequency-response kernel: H(jω) as a sum of pole residues.
//!
//! The real Schur form of the [`Kernel`] is turned into a complex upper-triangular
//! one (a unitary 2×2 rotation per complex pair), then split into diagonal blocks by
//! Sylvester solves (Bavely–Stewart, as MATLAB's `bdschur`): T = Y D Y⁻¹ with D block
//! diagonal. A block stays 1×1 — a pole with a residue matrix — unless decoupling it
//! needs a transformation larger than [`MAX_TRANSFORM`]; then the nearest eigenvalue
//! is moved next to it (unitary swaps) and the two are kept together. Defective
//! clusters (rigid-body double integrators at s = 0) therefore end up as small
//! triangular blocks solved exactly per frequency, while the hundreds of separated
//! elastic, slosh, actuator and filter poles cost one complex division each.
//!
//! Per frequency this is O(n·q·r) for q outputs and r inputs instead of the Schur
//! back-substitution's O(n²·q). Accuracy is bounded by the transformation size; the
//! loop system checks every kernel against the Schur kernel before using it.

use nalgebra::DMatrix;

use super::loops::{Kernel, C64};

/// Largest entry of a decoupling transformation X accepted before two blocks are
/// merged (bdschur's condition bound): errors grow at most by about this factor.
pub const MAX_TRANSFORM: f64 = 1e4;

/// Eigenvalues this close to s = 0 (rad/s) form one block whatever the transformation
/// size: rigid-body chains (attitude, rate, integrator) are Jordan blocks at 0 that
/// round-off splits into ε^{1/k} stars, and decoupling two such stars from each other
/// is ill-conditioned at low frequency even when X stays small.
pub const RIGID_RAD_S: f64 = 1e-3;

/// H(s) = C Y (sI − D)⁻¹ Y⁻¹ B + D with D block-diagonal upper triangular.
#[derive(Debug, Clone)]
pub struct BlockDiag {
    /// (start, size) of every diagonal block.
    blocks: Vec<(usize, usize)>,
    /// Upper-triangular diagonal blocks (entries outside them are zero).
    t: DMatrix<C64>,
    ct: DMatrix<C64>,
    bt: DMatrix<C64>,
    d: DMatrix<f64>,
    /// Largest |X| of the decoupling transformations.
    pub max_transform: f64,
}

fn cz(x: f64) -> C64 {
    C64::new(x, 0.0)
}

/// Rotation G = [[v0, −v̄1], [v1, v̄0]] (unitary for |v| = 1) applied as T ← Gᴴ T G on
/// indices (i, i+1), with Cᵗ ← Cᵗ G and Bᵗ ← Gᴴ Bᵗ.
fn rotate(
    t: &mut DMatrix<C64>,
    ct: &mut DMatrix<C64>,
    bt: &mut DMatrix<C64>,
    i: usize,
    v0: C64,
    v1: C64,
) {
    let n = t.nrows();
    let (c0, c1) = (v0.conj(), v1.conj());
    let rows = |m: &mut DMatrix<C64>, from: usize| {
        for j in from..m.ncols() {
            let (r0, r1) = (m[(i, j)], m[(i + 1, j)]);
            m[(i, j)] = c0 * r0 + c1 * r1;
            m[(i + 1, j)] = -v1 * r0 + v0 * r1;
        }
    };
    let cols = |m: &mut DMatrix<C64>, to: usize| {
        for r in 0..to {
            let (a0, a1) = (m[(r, i)], m[(r, i + 1)]);
            m[(r, i)] = a0 * v0 + a1 * v1;
            m[(r, i + 1)] = -a0 * c1 + a1 * c0;
        }
    };
    rows(t, i);
    cols(t, (i + 2).min(n));
    cols(ct, ct.nrows());
    rows(bt, 0);
    t[(i + 1, i)] = cz(0.0);
}

impl BlockDiag {
    /// From the real Schur kernel. `None` if a block cannot be formed (non-finite data).
    pub fn new(k: &Kernel) -> Option<BlockDiag> {
        let n = k.t.nrows();
        let mut t = k.t.map(cz);
        let mut ct = k.ct.map(cz);
        let mut bt = k.bt.map(cz);
        // Real Schur 2×2 blocks → complex triangular.
        for &(i, s) in &k.blocks {
            if s != 2 {
                continue;
            }
            let (a, b, c, d) = (
                k.t[(i, i)],
                k.t[(i, i + 1)],
                k.t[(i + 1, i)],
                k.t[(i + 1, i + 1)],
            );
            let half = 0.5 * (a - d);
            let disc = half * half + b * c; // < 0 for a complex pair
            let lam = C64::new(0.5 * (a + d), (-disc).max(0.0).sqrt());
            // Eigenvector (b, λ − a) of the block: b·c < 0 so b ≠ 0.
            let (v0, v1) = (cz(b), lam - a);
            let nv = (v0.norm_sqr() + v1.norm_sqr()).sqrt();
            if !(nv > 0.0 && nv.is_finite()) {
                return None;
            }
            rotate(&mut t, &mut ct, &mut bt, i, v0 / nv, v1 / nv);
        }
        let mut blocks = Vec::new();
        let mut max_transform: f64 = 0.0;
        let mut s = 0;
        while s < n {
            let mut e = s + 1;
            if t[(s, s)].norm() <= RIGID_RAD_S {
                let mut j = e;
                while j < n {
                    if t[(j, j)].norm() <= RIGID_RAD_S {
                        bubble(&mut t, &mut ct, &mut bt, e, j);
                        e += 1;
                    }
                    j += 1;
                }
            }
            loop {
                if e == n {
                    blocks.push((s, e - s));
                    break;
                }
                if let Some(x) = sylvester(&t, s, e) {
                    let xmax = x.iter().map(|z| z.norm()).fold(0.0, f64::max);
                    if xmax <= MAX_TRANSFORM {
                        max_transform = max_transform.max(xmax);
                        // Y = [I X; 0 I]: Cᵗ ← Cᵗ Y, Bᵗ ← Y⁻¹ Bᵗ, T's (head, rest) block → 0.
                        let k = e - s;
                        for r in 0..ct.nrows() {
                            for c in 0..n - e {
                                let mut acc = cz(0.0);
                                for h in 0..k {
                                    acc += ct[(r, s + h)] * x[(h, c)];
                                }
                                ct[(r, e + c)] += acc;
                            }
                        }
                        for h in 0..k {
                            for c in 0..bt.ncols() {
                                let mut acc = cz(0.0);
                                for l in 0..n - e {
                                    acc += x[(h, l)] * bt[(e + l, c)];
                                }
                                bt[(s + h, c)] -= acc;
                            }
                            for l in e..n {
                                t[(s + h, l)] = cz(0.0);
                            }
                        }
                        blocks.push((s, k));
                        break;
                    }
                }
                // Merge: bring the remaining eigenvalue nearest the head's to index e.
                let mut best = (e, f64::INFINITY);
                for j in e..n {
                    let dist = (s..e)
                        .map(|h| (t[(j, j)] - t[(h, h)]).norm())
                        .fold(f64::INFINITY, f64::min);
                    if dist < best.1 {
                        best = (j, dist);
                    }
                }
                bubble(&mut t, &mut ct, &mut bt, e, best.0);
                e += 1;
            }
            s = e;
        }
        if t.iter()
            .chain(ct.iter())
            .chain(bt.iter())
            .any(|z| !z.is_finite())
        {
            return None;
        }
        Some(BlockDiag {
            blocks,
            t,
            ct,
            bt,
            d: k.d.clone(),
            max_transform,
        })
    }

    pub fn n_states(&self) -> usize {
        self.t.nrows()
    }

    /// Sizes of the diagonal blocks larger than 1×1.
    pub fn cluster_sizes(&self) -> Vec<usize> {
        self.blocks
            .iter()
            .filter(|b| b.1 > 1)
            .map(|b| b.1)
            .collect()
    }

    /// Rows `rows` of H(jω) (every input column).
    pub fn eval_rows(&self, w: f64, rows: &[usize]) -> Option<DMatrix<C64>> {
        let m = self.bt.ncols();
        let jw = C64::new(0.0, w);
        let mut h = DMatrix::from_fn(rows.len(), m, |r, c| cz(self.d[(rows[r], c)]));
        for &(s, k) in &self.blocks {
            if k == 1 {
                let piv = jw - self.t[(s, s)];
                if piv.norm() == 0.0 {
                    return None;
                }
                let z = piv.inv();
                for (r, &row) in rows.iter().enumerate() {
                    let cz = self.ct[(row, s)] * z;
                    for c in 0..m {
                        h[(r, c)] += cz * self.bt[(s, c)];
                    }
                }
            } else {
                let x = tri_solve(&self.t, s, k, jw, |i, c| self.bt[(s + i, c)], m)?;
                for (r, &row) in rows.iter().enumerate() {
                    for c in 0..m {
                        let mut acc = cz(0.0);
                        for i in 0..k {
                            acc += self.ct[(row, s + i)] * x[i * m + c];
                        }
                        h[(r, c)] += acc;
                    }
                }
            }
        }
        Some(h)
    }

    /// L · H(s) · R precomputed as residues, for a fixed left (q × p) and right
    /// (m × r) real matrix.
    pub fn fold(&self, left: &DMatrix<f64>, right: &DMatrix<f64>) -> Folded {
        let (q, r) = (left.nrows(), right.ncols());
        let lc = left.map(cz) * &self.ct; // q × n
        let br = &self.bt * right.map(cz); // n × r
        let singles: Vec<usize> = self
            .blocks
            .iter()
            .filter(|b| b.1 == 1)
            .map(|b| b.0)
            .collect();
        let np = singles.len();
        let padded = np.div_ceil(LANES) * LANES;
        let mut res_re = vec![0.0; q * r * padded];
        let mut res_im = vec![0.0; q * r * padded];
        for (k, &s) in singles.iter().enumerate() {
            for i in 0..q {
                for j in 0..r {
                    let z = lc[(i, s)] * br[(s, j)];
                    res_re[(i * r + j) * padded + k] = z.re;
                    res_im[(i * r + j) * padded + k] = z.im;
                }
            }
        }
        let mut big = Vec::new();
        for &(s, k) in &self.blocks {
            if k == 1 {
                continue;
            } else {
                big.push((
                    self.t.view((s, s), (k, k)).into_owned(),
                    lc.columns(s, k).into_owned(),
                    br.rows(s, k).into_owned(),
                ));
            }
        }
        Folded {
            q,
            r,
            poles_re: singles.iter().map(|&s| self.t[(s, s)].re).collect(),
            poles_im: singles.iter().map(|&s| self.t[(s, s)].im).collect(),
            res_re,
            res_im,
            big,
            d: left * &self.d * right,
        }
    }
}

/// Solve T_h X − X T_r = −T_hr for the head block [s, e) against the rest [e, n)
/// (both upper triangular), column by column. `None` on an exact zero pivot.
fn sylvester(t: &DMatrix<C64>, s: usize, e: usize) -> Option<DMatrix<C64>> {
    let n = t.nrows();
    let k = e - s;
    let mut x = DMatrix::<C64>::zeros(k, n - e);
    let mut rhs = vec![cz(0.0); k];
    for c in 0..n - e {
        let rc = t[(e + c, e + c)];
        for h in 0..k {
            let mut acc = -t[(s + h, e + c)];
            for l in 0..c {
                acc += x[(h, l)] * t[(e + l, e + c)];
            }
            rhs[h] = acc;
        }
        for h in (0..k).rev() {
            let mut acc = rhs[h];
            for g in h + 1..k {
                acc -= t[(s + h, s + g)] * x[(g, c)];
            }
            let piv = t[(s + h, s + h)] - rc;
            if piv.norm() == 0.0 {
                return None;
            }
            x[(h, c)] = acc / piv;
        }
        // Stop early once the transformation is already too large.
        if (0..k).any(|h| !(x[(h, c)].norm() <= MAX_TRANSFORM)) {
            return None;
        }
    }
    Some(x)
}

/// Move the diagonal entry at j up to index e ≤ j by adjacent unitary swaps.
fn bubble(t: &mut DMatrix<C64>, ct: &mut DMatrix<C64>, bt: &mut DMatrix<C64>, e: usize, j: usize) {
    for q in (e..j).rev() {
        let (a, b, c) = (t[(q, q)], t[(q + 1, q + 1)], t[(q, q + 1)]);
        let (v0, v1) = (c, b - a);
        let nv = (v0.norm_sqr() + v1.norm_sqr()).sqrt();
        if nv > 0.0 {
            rotate(t, ct, bt, q, v0 / nv, v1 / nv);
        } else {
            // Equal eigenvalues, already uncoupled: a plain exchange.
            swap_plain(t, ct, bt, q);
        }
    }
}

/// Exchange two equal, uncoupled diagonal entries (a permutation, unitary).
fn swap_plain(t: &mut DMatrix<C64>, ct: &mut DMatrix<C64>, bt: &mut DMatrix<C64>, i: usize) {
    t.swap_rows(i, i + 1);
    t.swap_columns(i, i + 1);
    ct.swap_columns(i, i + 1);
    bt.swap_rows(i, i + 1);
    t[(i + 1, i)] = cz(0.0);
}

/// (jωI − T_b)⁻¹ B_b for the upper-triangular k×k block at s: X row-major k × m.
fn tri_solve<F: Fn(usize, usize) -> C64>(
    t: &DMatrix<C64>,
    s: usize,
    k: usize,
    jw: C64,
    b: F,
    m: usize,
) -> Option<Vec<C64>> {
    let mut x = vec![cz(0.0); k * m];
    for i in (0..k).rev() {
        let piv = jw - t[(s + i, s + i)];
        if piv.norm() == 0.0 {
            return None;
        }
        let inv = piv.inv();
        for c in 0..m {
            let mut acc = b(i, c);
            for g in i + 1..k {
                acc += t[(s + i, s + g)] * x[g * m + c];
            }
            x[i * m + c] = acc * inv;
        }
    }
    Some(x)
}

/// L·H(jω)·R as residue sums over the 1×1 blocks plus exact solves of the clusters.
#[derive(Debug, Clone)]
pub struct Folded {
    q: usize,
    r: usize,
    poles_re: Vec<f64>,
    poles_im: Vec<f64>,
    /// Residues, element-major and padded to a multiple of LANES with zeros:
    /// res[(a·r + b)·n_padded + i].
    res_re: Vec<f64>,
    res_im: Vec<f64>,
    /// Clusters: (T_b, (L C Y)_b, (Y⁻¹ B R)_b).
    big: Vec<(DMatrix<C64>, DMatrix<C64>, DMatrix<C64>)>,
    d: DMatrix<f64>,
}

/// Lanes of the residue sums: independent partial sums the compiler maps onto SIMD
/// registers. The summation order is fixed, so every instruction set gives the same
/// bits (Rust never fuses a·b + c on its own).
const LANES: usize = 8;

/// z_i = 1/(jω − p_i) into (zr, zi), padded with zeros to a multiple of LANES.
/// `false` at an exact pole.
#[inline(always)]
fn reciprocals(w: f64, pr: &[f64], pi: &[f64], zr: &mut [f64], zi: &mut [f64]) -> bool {
    let mut ok = true;
    for i in 0..pr.len() {
        let (a, b) = (-pr[i], w - pi[i]);
        let den = a * a + b * b;
        ok &= den != 0.0;
        zr[i] = a / den;
        zi[i] = -b / den;
    }
    ok
}

/// Σ_i res_i z_i in LANES partial sums.
#[inline(always)]
fn residue_sum(rr: &[f64], ri: &[f64], zr: &[f64], zi: &[f64]) -> (f64, f64) {
    let mut sr = [0.0; LANES];
    let mut si = [0.0; LANES];
    for (((a, b), c), d) in rr
        .chunks_exact(LANES)
        .zip(ri.chunks_exact(LANES))
        .zip(zr.chunks_exact(LANES))
        .zip(zi.chunks_exact(LANES))
    {
        for l in 0..LANES {
            sr[l] += a[l] * c[l] - b[l] * d[l];
            si[l] += a[l] * d[l] + b[l] * c[l];
        }
    }
    (sr.iter().sum(), si.iter().sum())
}

#[inline(always)]
fn sums_generic(f: &Folded, w: f64, acc: &mut [C64]) -> bool {
    let np = f.poles_re.len();
    let padded = f.res_re.len() / f.q.max(1) / f.r.max(1);
    let mut zr = vec![0.0; padded];
    let mut zi = vec![0.0; padded];
    if !reciprocals(w, &f.poles_re, &f.poles_im, &mut zr[..np], &mut zi[..np]) {
        return false;
    }
    for (e, a) in acc.iter_mut().enumerate() {
        let rr = &f.res_re[e * padded..(e + 1) * padded];
        let ri = &f.res_im[e * padded..(e + 1) * padded];
        let (x, y) = residue_sum(rr, ri, &zr, &zi);
        *a = C64::new(x, y);
    }
    true
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sums_avx2(f: &Folded, w: f64, acc: &mut [C64]) -> bool {
    sums_generic(f, w, acc)
}

impl Folded {
    /// Residue sums over the 1×1 blocks (AVX2 where the CPU has it — same bits).
    fn sums(&self, w: f64, acc: &mut [C64]) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                return unsafe { sums_avx2(self, w, acc) };
            }
        }
        sums_generic(self, w, acc)
    }

    /// The q × r matrix at s = jω; `None` at an exact pole.
    pub fn eval(&self, w: f64) -> Option<DMatrix<C64>> {
        let (q, r) = (self.q, self.r);
        let jw = C64::new(0.0, w);
        let mut acc = vec![cz(0.0); q * r];
        if !self.sums(w, &mut acc) {
            return None;
        }
        for (tb, cb, bb) in &self.big {
            let k = tb.nrows();
            let x = tri_solve(tb, 0, k, jw, |i, c| bb[(i, c)], r)?;
            for a in 0..q {
                for b in 0..r {
                    let mut s = cz(0.0);
                    for i in 0..k {
                        s += cb[(a, i)] * x[i * r + b];
                    }
                    acc[a * r + b] += s;
                }
            }
        }
        Some(DMatrix::from_fn(q, r, |a, b| {
            acc[a * r + b] + self.d[(a, b)]
        }))
    }
}
