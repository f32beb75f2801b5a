//! Block-diagonal frequency-response kernel: H(jω) as a sum of real pole residues.
//!
//! The real Schur form of the [`Kernel`] is split into diagonal blocks by Sylvester
//! solves, in real arithmetic (Bavely–Stewart, as MATLAB's `bdschur`): T = Y D Y⁻¹
//! with D block diagonal. A block stays a single real pole (1×1) or a single complex
//! pair (standard 2×2) unless decoupling it needs a transformation larger than
//! [`MAX_TRANSFORM`]; then the block with the nearest eigenvalues is moved next to it
//! (orthogonal swaps, LAPACK `dlaexc`) and the two are kept together. Defective
//! clusters (rigid-body double integrators at s = 0) therefore end up as small
//! quasi-triangular blocks solved exactly per frequency, while the hundreds of
//! separated elastic, slosh, actuator and filter poles cost one real pole term or one
//! conjugate-pair term (α s + β)/(s² − τ s + δ) each — a pair stays one real 2×2
//! block, so its two complex residues never have to be matched up.
//!
//! Per frequency this is O(n·q·r) for q outputs and r inputs instead of the Schur
//! back-substitution's O(n²·q). Accuracy is bounded by the transformation size; the
//! loop system checks every kernel against the Schur kernel before using it.

use nalgebra::DMatrix;

use super::kernel::Kernel;
use super::realschur::{block_sizes, SchurParts};
use super::C64;

/// Largest entry of a decoupling transformation X accepted before two blocks are
/// merged (bdschur's condition bound): errors grow at most by about this factor.
pub const MAX_TRANSFORM: f64 = 1e4;

/// Eigenvalues this close to s = 0 (rad/s) form one block whatever the transformation
/// size: rigid-body chains (attitude, rate, integrator) are Jordan blocks at 0 that
/// round-off splits into ε^{1/k} stars, and decoupling two such stars from each other
/// is ill-conditioned at low frequency even when X stays small.
pub const RIGID_RAD_S: f64 = 1e-3;

/// H(s) = C Y (sI − D)⁻¹ Y⁻¹ B + D with D block-diagonal quasi-triangular.
#[derive(Debug, Clone)]
pub struct BlockDiag {
    /// (start, size) of every diagonal block.
    blocks: Vec<(usize, usize)>,
    /// Quasi-triangular diagonal blocks (entries outside them are zero).
    t: DMatrix<f64>,
    ct: DMatrix<f64>,
    bt: DMatrix<f64>,
    d: DMatrix<f64>,
    /// Largest |X| of the decoupling transformations.
    pub max_transform: f64,
}

fn cz(x: f64) -> C64 {
    C64::new(x, 0.0)
}

/// Eigenvalue (upper half plane) of the standard 1×1 or 2×2 block at j.
fn block_eig(t: &DMatrix<f64>, j: usize, size: usize) -> C64 {
    if size == 1 {
        cz(t[(j, j)])
    } else {
        let bc = (t[(j, j + 1)] * t[(j + 1, j)]).abs();
        C64::new(0.5 * (t[(j, j)] + t[(j + 1, j + 1)]), bc.sqrt())
    }
}

/// Distance between the eigenvalue sets of two standard blocks (each pair given by
/// its upper-half-plane member).
fn eig_distance(a: C64, b: C64) -> f64 {
    (a - b).norm()
}

impl BlockDiag {
    /// From the real Schur kernel. `None` if a block cannot be formed (non-finite data,
    /// or a reordering swap that would not be backward stable).
    pub fn new(k: &Kernel) -> Option<BlockDiag> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { Self::new_avx2(k) };
        }
        Self::new_impl(k)
    }

    /// [`BlockDiag::new`] compiled for AVX2 — wider vectors for the same arithmetic
    /// (no fused operations), so the same bits.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn new_avx2(k: &Kernel) -> Option<BlockDiag> {
        Self::new_impl(k)
    }

    #[inline(always)]
    fn new_impl(k: &Kernel) -> Option<BlockDiag> {
        let n = k.t.nrows();
        let mut t = k.t.clone();
        let mut ct = k.ct.clone();
        let mut bt = k.bt.clone();
        {
            let mut parts = SchurParts {
                t: &mut t,
                bt: &mut bt,
                ct: &mut ct,
            };
            // Standard 2×2 blocks: complex pairs with equal diagonal; real pairs split.
            let mut j = 0;
            while j < n {
                if j + 1 < n && parts.t[(j + 1, j)] != 0.0 {
                    parts.standardize(j);
                    j += 2;
                } else {
                    j += 1;
                }
            }
        }
        // Block sizes in order; positions follow from the sizes.
        let mut sizes = block_sizes(&t);
        // Near-zero blocks are moved together once, up front, the fewer swaps way (every
        // swap costs round-off, and the rigid chain's response is the most sensitive to
        // it): typically one stray rigid eigenvalue deflated at the top joins the rest
        // at the bottom.
        {
            let mut members = Vec::new();
            let mut j = 0;
            for (b, &size) in sizes.iter().enumerate() {
                if block_eig(&t, j, size).norm() <= RIGID_RAD_S {
                    members.push(b);
                }
                j += size;
            }
            if members.len() > 1 {
                let m = members.len();
                let (first, last) = (members[0], members[m - 1]);
                // Others between member i and the far end, summed, for either end.
                let cost_end: usize = members
                    .iter()
                    .enumerate()
                    .map(|(i, &b)| (last - b) - (m - 1 - i))
                    .sum();
                let cost_start: usize = members
                    .iter()
                    .enumerate()
                    .map(|(i, &b)| (b - first) - i)
                    .sum();
                if cost_end <= cost_start {
                    // From the second-to-last member up: each moves down to sit just
                    // above the gathered run.
                    let mut target = last;
                    for &b in members[..m - 1].iter().rev() {
                        target -= 1;
                        move_block(&mut t, &mut bt, &mut ct, &mut sizes, b, target)?;
                    }
                } else {
                    let mut target = first;
                    for &b in &members[1..] {
                        target += 1;
                        move_block(&mut t, &mut bt, &mut ct, &mut sizes, b, target)?;
                    }
                }
            }
        }
        let mut blocks = Vec::new();
        let mut max_transform: f64 = 0.0;
        let (mut s, mut sb) = (0usize, 0usize); // head start (state, block index)
        while s < n {
            let mut e = s + sizes[sb];
            let mut eb = sb + 1;
            let near_zero = |t: &DMatrix<f64>, j: usize, size: usize| {
                block_eig(t, j, size).norm() <= RIGID_RAD_S
            };
            if near_zero(&t, s, sizes[sb]) {
                // Gather every other near-zero block right after the head.
                let (mut j, mut jb) = (e, eb);
                while jb < sizes.len() {
                    let size = sizes[jb];
                    if near_zero(&t, j, size) {
                        move_block(&mut t, &mut bt, &mut ct, &mut sizes, jb, eb)?;
                        e += size;
                        eb += 1;
                    }
                    j += size;
                    jb += 1;
                }
            }
            loop {
                if e == n {
                    blocks.push((s, e - s));
                    break;
                }
                if let Some((x, xmax)) = sylvester(&t, &sizes[eb..], s, e) {
                    max_transform = max_transform.max(xmax);
                    decouple(&mut t, &mut bt, &mut ct, &x, s, e);
                    blocks.push((s, e - s));
                    break;
                }
                // Merge: bring the remaining block nearest the head's eigenvalues to e.
                let head: Vec<C64> = {
                    let mut v = Vec::new();
                    let mut j = s;
                    for &size in &sizes[sb..eb] {
                        v.push(block_eig(&t, j, size));
                        j += size;
                    }
                    v
                };
                let (mut best, mut best_d) = ((e, eb), f64::INFINITY);
                let mut j = e;
                for (jb, &size) in sizes.iter().enumerate().skip(eb) {
                    let lam = block_eig(&t, j, size);
                    let dist = head
                        .iter()
                        .map(|h| eig_distance(*h, lam))
                        .fold(f64::INFINITY, f64::min);
                    if dist < best_d {
                        best = (j, jb);
                        best_d = dist;
                    }
                    j += size;
                }
                let size = sizes[best.1];
                move_block(&mut t, &mut bt, &mut ct, &mut sizes, best.1, eb)?;
                e += size;
                eb += 1;
            }
            s = e;
            sb = eb;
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

    /// States of the system.
    pub fn n_states(&self) -> usize {
        self.t.nrows()
    }

    /// Sizes of the diagonal blocks that are neither one real pole nor one complex
    /// pair (clusters kept together).
    pub fn cluster_sizes(&self) -> Vec<usize> {
        self.blocks
            .iter()
            .filter(|&&(s, k)| k > 2 || (k == 2 && self.t[(s + 1, s)] == 0.0))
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
                // One real pole: (jω − p)⁻¹ c_s b_s.
                let piv = jw - self.t[(s, s)];
                if crate::linalg::is_zero(piv) {
                    return None;
                }
                let z = piv.inv();
                for (r, &row) in rows.iter().enumerate() {
                    let cz = z * self.ct[(row, s)];
                    for c in 0..m {
                        h[(r, c)] += cz * self.bt[(s, c)];
                    }
                }
                continue;
            }
            let x = quasi_tri_solve(&self.t, s, k, jw, |i, c| self.bt[(s + i, c)], m)?;
            for (r, &row) in rows.iter().enumerate() {
                for c in 0..m {
                    let mut acc = cz(0.0);
                    for i in 0..k {
                        acc += x[i * m + c] * self.ct[(row, s + i)];
                    }
                    h[(r, c)] += acc;
                }
            }
        }
        Some(h)
    }

    /// L · H(s) · R precomputed as residues, for a fixed left (q × p) and right
    /// (m × r) real matrix.
    pub fn fold(&self, left: &DMatrix<f64>, right: &DMatrix<f64>) -> Folded {
        self.fold_lc(left * &self.ct, left * &self.d, right)
    }

    /// [`BlockDiag::fold`] with L the selection of output rows `rows` (no product).
    pub fn fold_rows(&self, rows: &[usize], right: &DMatrix<f64>) -> Folded {
        let (n, m) = (self.t.nrows(), self.bt.ncols());
        let lc = DMatrix::from_fn(rows.len(), n, |i, j| self.ct[(rows[i], j)]);
        let ld = DMatrix::from_fn(rows.len(), m, |i, j| self.d[(rows[i], j)]);
        self.fold_lc(lc, ld, right)
    }

    /// The residues for (L C Y) = `lc` (q × n), L D = `ld` and R.
    fn fold_lc(&self, lc: DMatrix<f64>, ld: DMatrix<f64>, right: &DMatrix<f64>) -> Folded {
        let (q, r) = (lc.nrows(), right.ncols());
        let br = &self.bt * right; // n × r
        let mut real = Vec::new();
        let mut pairs = Vec::new();
        let mut big = Vec::new();
        for &(s, k) in &self.blocks {
            if k == 1 {
                real.push(s);
            } else if k == 2 && self.t[(s + 1, s)] != 0.0 {
                pairs.push(s);
            } else {
                big.push((
                    self.t.view((s, s), (k, k)).into_owned(),
                    lc.columns(s, k).into_owned(),
                    br.rows(s, k).into_owned(),
                ));
            }
        }
        let nr = real.len().div_ceil(LANES) * LANES;
        let np = pairs.len().div_ceil(LANES) * LANES;
        let mut real_res = vec![0.0; q * r * nr];
        let mut alpha = vec![0.0; q * r * np];
        let mut beta = vec![0.0; q * r * np];
        for (i, &s) in real.iter().enumerate() {
            for a in 0..q {
                for b in 0..r {
                    real_res[(a * r + b) * nr + i] = lc[(a, s)] * br[(s, b)];
                }
            }
        }
        let mut pair_tr = Vec::with_capacity(pairs.len());
        let mut pair_det = Vec::with_capacity(pairs.len());
        for (i, &s) in pairs.iter().enumerate() {
            // C_b (sI − T_b)⁻¹ B_b = (s C_b B_b + C_b (T_b − τ I) B_b) / (s² − τ s + δ)
            // for a 2×2 T_b with trace τ and determinant δ (its adjugate is τ I − T_b).
            let (ta, tb, tc, td) = (
                self.t[(s, s)],
                self.t[(s, s + 1)],
                self.t[(s + 1, s)],
                self.t[(s + 1, s + 1)],
            );
            let tr = ta + td;
            pair_tr.push(tr);
            pair_det.push(ta * td - tb * tc);
            for a in 0..q {
                let (c0, c1) = (lc[(a, s)], lc[(a, s + 1)]);
                // (C_b (T_b − τI)) = [c0 (ta − τ) + c1 tc, c0 tb + c1 (td − τ)].
                let (m0, m1) = (c0 * (ta - tr) + c1 * tc, c0 * tb + c1 * (td - tr));
                for b in 0..r {
                    let (b0, b1) = (br[(s, b)], br[(s + 1, b)]);
                    let e = (a * r + b) * np + i;
                    alpha[e] = c0 * b0 + c1 * b1;
                    beta[e] = m0 * b0 + m1 * b1;
                }
            }
        }
        Folded {
            q,
            r,
            real_poles: real.iter().map(|&s| self.t[(s, s)]).collect(),
            real_res,
            pair_tr,
            pair_det,
            alpha,
            beta,
            big,
            d: ld * right,
        }
    }
}

/// Moves block `from` to block index `to` (either direction) by adjacent orthogonal
/// swaps, keeping `sizes` in step. `None` if a swap is refused.
fn move_block(
    t: &mut DMatrix<f64>,
    bt: &mut DMatrix<f64>,
    ct: &mut DMatrix<f64>,
    sizes: &mut [usize],
    from: usize,
    to: usize,
) -> Option<()> {
    let mut parts = SchurParts { t, bt, ct };
    let mut pos: usize = sizes[..from].iter().sum();
    let mut b = from;
    while b < to {
        let (moving, below) = (sizes[b], sizes[b + 1]);
        if !parts.swap(pos, moving, below) {
            return None;
        }
        sizes.swap(b, b + 1);
        pos += below;
        b += 1;
    }
    while b > to {
        let (above, moving) = (sizes[b - 1], sizes[b]);
        pos -= above;
        if !parts.swap(pos, above, moving) {
            return None;
        }
        sizes.swap(b - 1, b);
        b -= 1;
    }
    Some(())
}

/// Solves T_h X − X T_r = −T_hr for the head block [s, e) against the rest [e, n)
/// (quasi-triangular, block sizes `rest`), one block column at a time. `None` on a
/// singular block equation or once an entry exceeds [`MAX_TRANSFORM`]. Returns X
/// row-major (k rows of n − e: entry (h, l) at h·(n − e) + l) and its largest entry.
#[inline(always)]
fn sylvester(t: &DMatrix<f64>, rest: &[usize], s: usize, e: usize) -> Option<(Vec<f64>, f64)> {
    let n = t.nrows();
    let k = e - s;
    let ne = n - e;
    // Each head row of X contiguous, so the sums below are dot products of
    // contiguous slices.
    let mut xt = vec![0.0f64; ne * k];
    let ts = t.as_slice();
    let mut xmax: f64 = 0.0;
    let mut c0 = 0;
    // Scratch for one block column (the rest's blocks are 1×1 or 2×2).
    let mut rhs = vec![0.0; 2 * k];
    let mut a = vec![0.0; 4 * k * k];
    for &m in rest {
        // rhs = −T_h,J + Σ_{I<J} X_I T_IJ  (k × m, column-major).
        for c in 0..m {
            let col = e + c0 + c;
            let tcol = &ts[col * n + e..col * n + e + c0];
            if k == 2 {
                let (d0, d1) = crate::linalg::dot4_two(tcol, &xt[..c0], &xt[ne..ne + c0]);
                rhs[2 * c] = -t[(s, col)] + d0;
                rhs[1 + 2 * c] = -t[(s + 1, col)] + d1;
                continue;
            }
            for h in 0..k {
                let xrow = &xt[h * ne..h * ne + c0];
                let dot = crate::linalg::dot4(xrow, tcol);
                rhs[h + k * c] = -t[(s + h, col)] + dot;
            }
        }
        // T_h X_J − X_J T_JJ = rhs. Pivots below SMIN_REL of the blocks' scale are
        // raised to it (as LAPACK's dlasy2): blocks with equal eigenvalues and no
        // coupling (the same notch on pitch and yaw) then decouple with X_J = 0, while
        // a coupled defective pair gets a huge X_J and is merged.
        let smin = SMIN_REL
            * (0..k)
                .map(|h| t[(s + h, s + h)].abs())
                .chain((0..m).map(|c| t[(e + c0 + c, e + c0 + c)].abs()))
                .fold(f64::MIN_POSITIVE, f64::max);
        let dim = k * m;
        if rhs[..dim].iter().all(|&r| r == 0.0) {
            // No coupling into this block (another component of the state graph, or
            // decoupled already): X_J = 0 solves it exactly.
            rhs[..dim].fill(0.0);
        } else if k == 1 && m == 1 {
            let piv = t[(s, s)] - t[(e + c0, e + c0)];
            let piv = if piv.abs() < smin { smin } else { piv };
            rhs[0] /= piv;
        } else {
            // The Kronecker form, column-major dim × dim.
            let a = &mut a[..dim * dim];
            a.fill(0.0);
            for c in 0..m {
                for h in 0..k {
                    let row = h + k * c;
                    for g in 0..k {
                        a[row + dim * (g + k * c)] += t[(s + h, s + g)];
                    }
                    for cc in 0..m {
                        a[row + dim * (h + k * cc)] -= t[(e + c0 + cc, e + c0 + c)];
                    }
                }
            }
            solve_perturbed(a, &mut rhs[..dim], smin);
        }
        for c in 0..m {
            for h in 0..k {
                let v = rhs[h + k * c];
                if !(v.abs() <= MAX_TRANSFORM) {
                    return None;
                }
                xmax = xmax.max(v.abs());
                xt[h * ne + c0 + c] = v;
            }
        }
        c0 += m;
    }
    Some((xt, xmax))
}

/// Relative size (to the diagonal entries) below which a Sylvester pivot is raised.
const SMIN_REL: f64 = 1e-14;

/// Solves a x = b in place (a column-major n × n, b → x) by Gaussian elimination with
/// partial pivoting, pivots below `smin` in magnitude raised to it.
fn solve_perturbed(a: &mut [f64], b: &mut [f64], smin: f64) {
    let n = b.len();
    for col in 0..n {
        let piv_row = (col..n)
            .max_by(|&i, &j| a[i + n * col].abs().total_cmp(&a[j + n * col].abs()))
            .unwrap_or(col);
        if piv_row != col {
            for c in 0..n {
                a.swap(col + n * c, piv_row + n * c);
            }
            b.swap(col, piv_row);
        }
        if a[col + n * col].abs() < smin {
            a[col + n * col] = smin.copysign(a[col + n * col]);
        }
        for r in col + 1..n {
            let f = a[r + n * col] / a[col + n * col];
            if f != 0.0 {
                for c in col..n {
                    a[r + n * c] -= f * a[col + n * c];
                }
                b[r] -= f * b[col];
            }
        }
    }
    for r in (0..n).rev() {
        let mut acc = b[r];
        for c in r + 1..n {
            acc -= a[r + n * c] * b[c];
        }
        b[r] = acc / a[r + n * r];
    }
}

/// Applies Y = [I X; 0 I] for the head [s, e) (X row-major as [`sylvester`] returns
/// it): Cᵗ ← Cᵗ Y, Bᵗ ← Y⁻¹ Bᵗ, T's (head, rest) block → 0. In place, column by
/// column (this runs once per block, and Cᵗ has a row per monitored output).
#[inline(always)]
fn decouple(
    t: &mut DMatrix<f64>,
    bt: &mut DMatrix<f64>,
    ct: &mut DMatrix<f64>,
    xt: &[f64],
    s: usize,
    e: usize,
) {
    let n = t.nrows();
    let k = e - s;
    let ne = n - e;
    let p = ct.nrows();
    // Cᵗ's rest columns += Cᵗ's head columns · X.
    let (head, rest) = ct.as_mut_slice().split_at_mut(e * p);
    let head = &head[s * p..];
    for (l, col) in rest.chunks_exact_mut(p).enumerate() {
        if k == 2 && xt[l] != 0.0 && xt[ne + l] != 0.0 {
            // Both head rows in one pass over the column: the same sums in the same
            // order, y + x₀c₀ then + x₁c₁, with half the loads and stores of y.
            let (x0, x1) = (xt[l], xt[ne + l]);
            let (c0, c1) = head[..2 * p].split_at(p);
            for ((y, a), b) in col.iter_mut().zip(c0).zip(c1) {
                *y = (*y + x0 * a) + x1 * b;
            }
            continue;
        }
        for h in 0..k {
            let x = xt[h * ne + l];
            if x != 0.0 {
                for (y, c) in col.iter_mut().zip(&head[h * p..(h + 1) * p]) {
                    *y += x * c;
                }
            }
        }
    }
    // Bᵗ's head rows −= X · Bᵗ's rest rows.
    for c in 0..bt.ncols() {
        let col = &mut bt.as_mut_slice()[c * n..(c + 1) * n];
        for h in 0..k {
            let d = crate::linalg::dot4(&xt[h * ne..(h + 1) * ne], &col[e..]);
            col[s + h] -= d;
        }
    }
    t.view_mut((s, e), (k, ne)).fill(0.0);
}

/// (jωI − T_b)⁻¹ B_b for the quasi-triangular k×k block of `t` at s (its 1×1 and
/// standard 2×2 sub-blocks back-substituted): X row-major k × m. `None` at an exact
/// pole.
fn quasi_tri_solve<F: Fn(usize, usize) -> f64>(
    t: &DMatrix<f64>,
    s: usize,
    k: usize,
    jw: C64,
    b: F,
    m: usize,
) -> Option<Vec<C64>> {
    let mut x = vec![cz(0.0); k * m];
    let mut i = k;
    while i > 0 {
        // The sub-block ending at i − 1: 2×2 when the entry left of its last diagonal
        // is nonzero.
        let two = i >= 2 && t[(s + i - 1, s + i - 2)] != 0.0;
        let top = if two { i - 2 } else { i - 1 };
        let rhs = |r: usize, c: usize, x: &[C64]| {
            let mut acc = cz(b(r, c));
            for g in i..k {
                acc += x[g * m + c] * t[(s + r, s + g)];
            }
            acc
        };
        if two {
            // [[jω − a, −b], [−c, jω − d]] [x0; x1] = [r0; r1]
            let (a, bb, c, d) = (
                t[(s + top, s + top)],
                t[(s + top, s + top + 1)],
                t[(s + top + 1, s + top)],
                t[(s + top + 1, s + top + 1)],
            );
            let (m00, m01, m10, m11) = (jw - a, cz(-bb), cz(-c), jw - d);
            let det = m00 * m11 - m01 * m10;
            if crate::linalg::is_zero(det) {
                return None;
            }
            let inv = det.inv();
            for cc in 0..m {
                let (r0, r1) = (rhs(top, cc, &x), rhs(top + 1, cc, &x));
                x[top * m + cc] = (r0 * m11 - r1 * m01) * inv;
                x[(top + 1) * m + cc] = (r1 * m00 - r0 * m10) * inv;
            }
        } else {
            let piv = jw - t[(s + top, s + top)];
            if crate::linalg::is_zero(piv) {
                return None;
            }
            let inv = piv.inv();
            for cc in 0..m {
                x[top * m + cc] = rhs(top, cc, &x) * inv;
            }
        }
        i = top;
    }
    Some(x)
}

/// L·H(jω)·R as residue sums over real poles and conjugate pairs plus exact solves of
/// the clusters.
#[derive(Debug, Clone)]
pub struct Folded {
    q: usize,
    r: usize,
    real_poles: Vec<f64>,
    /// Residues of the real poles, element-major and padded to a multiple of LANES
    /// with zeros: res[(a·r + b)·n_padded + i].
    real_res: Vec<f64>,
    /// Trace τ and determinant δ of each pair's 2×2 block.
    pair_tr: Vec<f64>,
    pair_det: Vec<f64>,
    /// Pair numerators α s + β, laid out as `real_res`.
    alpha: Vec<f64>,
    beta: Vec<f64>,
    /// Clusters: (T_b, (L C Y)_b, (Y⁻¹ B R)_b).
    big: Vec<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)>,
    d: DMatrix<f64>,
}

/// Lanes of the residue sums: independent partial sums the compiler maps onto SIMD
/// registers. The summation order is fixed and every product-sum is an explicit fused
/// multiply-add, so every instruction set gives the same bits.
const LANES: usize = 8;

/// Per-frequency factors of the pole terms, padded with zeros to a multiple of LANES,
/// into `buf` = [zr | zi | u | v | ωu | ωv]: real poles z = 1/(jω − p); pairs
/// 1/((jω)² − τ jω + δ) = u + jv. `false` at an exact pole.
#[inline(always)]
fn factors(f: &Folded, w: f64, nr: usize, np: usize, buf: &mut [f64]) -> bool {
    let (zr, rest) = buf.split_at_mut(nr);
    let (zi, rest) = rest.split_at_mut(nr);
    let (u, rest) = rest.split_at_mut(np);
    let (v, rest) = rest.split_at_mut(np);
    let (wu, wv) = rest.split_at_mut(np);
    let mut ok = true;
    for (i, &p) in f.real_poles.iter().enumerate() {
        let den = p * p + w * w;
        ok &= den != 0.0;
        let inv = 1.0 / den;
        zr[i] = -p * inv;
        zi[i] = -w * inv;
    }
    for i in 0..f.pair_tr.len() {
        let (dr, di) = (f.pair_det[i] - w * w, -f.pair_tr[i] * w);
        let den = dr * dr + di * di;
        ok &= den != 0.0;
        let inv = 1.0 / den;
        let (a, b) = (dr * inv, -di * inv);
        u[i] = a;
        v[i] = b;
        wu[i] = w * a;
        wv[i] = w * b;
    }
    ok
}

/// Σ_i res_i (zr_i + j zi_i) in LANES partial sums, each term one fused multiply-add
/// (hardware FMA in the AVX2 + FMA build, the same bits by libm's exact `fma`
/// elsewhere).
#[inline(always)]
fn real_sum(res: &[f64], zr: &[f64], zi: &[f64]) -> (f64, f64) {
    let mut sr = [0.0; LANES];
    let mut si = [0.0; LANES];
    for ((a, c), d) in res
        .chunks_exact(LANES)
        .zip(zr.chunks_exact(LANES))
        .zip(zi.chunks_exact(LANES))
    {
        for l in 0..LANES {
            sr[l] = a[l].mul_add(c[l], sr[l]);
            si[l] = a[l].mul_add(d[l], si[l]);
        }
    }
    (sr.iter().sum(), si.iter().sum())
}

/// Σ_i (β_i + jω α_i)(u_i + j v_i) for E entries at once (the factors u, v, ωu, ωv
/// loaded once for all), each in LANES partial sums of fused multiply-adds.
#[inline(always)]
fn pair_sums<const E: usize>(al: [&[f64]; E], be: [&[f64]; E], uv: [&[f64]; 4]) -> [(f64, f64); E] {
    let [u, v, wu, wv] = uv;
    let mut sr = [[0.0; LANES]; E];
    let mut si = [[0.0; LANES]; E];
    for c in 0..u.len() / LANES {
        let o = c * LANES;
        let (u, v) = (&u[o..o + LANES], &v[o..o + LANES]);
        let (wu, wv) = (&wu[o..o + LANES], &wv[o..o + LANES]);
        for e in 0..E {
            let (a, b) = (&al[e][o..o + LANES], &be[e][o..o + LANES]);
            for l in 0..LANES {
                sr[e][l] = (-a[l]).mul_add(wv[l], b[l].mul_add(u[l], sr[e][l]));
                si[e][l] = a[l].mul_add(wu[l], b[l].mul_add(v[l], si[e][l]));
            }
        }
    }
    std::array::from_fn(|e| (sr[e].iter().sum(), si[e].iter().sum()))
}

/// acc[slot] += factor · (residue sums of entry a·r + b) for the rows a of `rows`
/// (slot = i·r + b for a = rows[i]); every row when `rows` is `None`.
#[inline(always)]
fn sums_generic(
    f: &Folded,
    w: f64,
    factor: C64,
    acc: &mut [C64],
    buf: &mut [f64],
    rows: Option<&[usize]>,
) -> bool {
    let ne = (f.q * f.r).max(1);
    let nr = f.real_res.len() / ne;
    let np = f.alpha.len() / ne;
    if !factors(f, w, nr, np, buf) {
        return false;
    }
    let (zr, rest) = buf.split_at(nr);
    let (zi, rest) = rest.split_at(nr);
    let (u, rest) = rest.split_at(np);
    let (v, rest) = rest.split_at(np);
    let (wu, rest) = rest.split_at(np);
    let wv = &rest[..np];
    let entry = |slot: usize| match rows {
        Some(rows) => rows[slot / f.r] * f.r + slot % f.r,
        None => slot,
    };
    // Three entries per pass share the loads of the per-frequency factors.
    let mut slot = 0;
    while slot < acc.len() {
        let k = (acc.len() - slot).min(3);
        let mut e = [0usize; 3];
        for (i, ei) in e.iter_mut().enumerate().take(k) {
            *ei = entry(slot + i);
        }
        let al = |i: usize| &f.alpha[e[i] * np..(e[i] + 1) * np];
        let be = |i: usize| &f.beta[e[i] * np..(e[i] + 1) * np];
        let sums: [(f64, f64); 3] = match k {
            3 => pair_sums([al(0), al(1), al(2)], [be(0), be(1), be(2)], [u, v, wu, wv]),
            2 => {
                let [a, b] = pair_sums([al(0), al(1)], [be(0), be(1)], [u, v, wu, wv]);
                [a, b, (0.0, 0.0)]
            }
            _ => {
                let [a] = pair_sums([al(0)], [be(0)], [u, v, wu, wv]);
                [a, (0.0, 0.0), (0.0, 0.0)]
            }
        };
        for i in 0..k {
            let (x0, y0) = real_sum(&f.real_res[e[i] * nr..(e[i] + 1) * nr], zr, zi);
            let (x1, y1) = sums[i];
            acc[slot + i] += factor * C64::new(x0 + x1, y0 + y1);
        }
        slot += k;
    }
    true
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn sums_avx2(
    f: &Folded,
    w: f64,
    factor: C64,
    acc: &mut [C64],
    buf: &mut [f64],
    rows: Option<&[usize]>,
) -> bool {
    sums_generic(f, w, factor, acc, buf, rows)
}

thread_local! {
    /// Per-thread scratch for the per-frequency factors (evaluations run by the
    /// thousand per sample; the rayon workers each keep one buffer).
    static FACTORS: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl Folded {
    /// Output and input counts (q, r).
    pub fn dims(&self) -> (usize, usize) {
        (self.q, self.r)
    }

    /// acc += factor · L·H(jω)·R, row-major (entry a·r + b); `false` at an exact
    /// pole. Residue sums over the real poles and pairs use AVX2 and FMA where the CPU has them
    /// (same bits).
    pub fn add_into(&self, w: f64, factor: C64, acc: &mut [C64]) -> bool {
        debug_assert_eq!(acc.len(), self.q * self.r);
        self.add_rows_impl(w, factor, None, acc)
    }

    /// [`Folded::add_into`] for the rows `rows` of L·H·R only: acc is
    /// rows.len() × r, row-major.
    pub fn add_rows_into(&self, w: f64, factor: C64, rows: &[usize], acc: &mut [C64]) -> bool {
        debug_assert_eq!(acc.len(), rows.len() * self.r);
        self.add_rows_impl(w, factor, Some(rows), acc)
    }

    fn add_rows_impl(&self, w: f64, factor: C64, rows: Option<&[usize]>, acc: &mut [C64]) -> bool {
        let (q, r) = (self.q, self.r);
        let ne = (q * r).max(1);
        let need = 2 * (self.real_res.len() / ne) + 4 * (self.alpha.len() / ne);
        let ok = FACTORS.with(|cell| {
            let mut buf = cell.borrow_mut();
            if buf.len() < need {
                buf.resize(need, 0.0);
            }
            let buf = &mut buf[..need];
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                    return unsafe { sums_avx2(self, w, factor, acc, buf, rows) };
                }
            }
            sums_generic(self, w, factor, acc, buf, rows)
        });
        if !ok {
            return false;
        }
        let row_of = |i: usize| rows.map_or(i, |rs| rs[i]);
        let nrows = acc.len() / r.max(1);
        let jw = C64::new(0.0, w);
        for (tb, cb, bb) in &self.big {
            let k = tb.nrows();
            let Some(x) = quasi_tri_solve(tb, 0, k, jw, |i, c| bb[(i, c)], r) else {
                return false;
            };
            for i in 0..nrows {
                let a = row_of(i);
                for b in 0..r {
                    let mut s = cz(0.0);
                    for g in 0..k {
                        s += x[g * r + b] * cb[(a, g)];
                    }
                    acc[i * r + b] += factor * s;
                }
            }
        }
        for i in 0..nrows {
            let a = row_of(i);
            for b in 0..r {
                acc[i * r + b] += factor * self.d[(a, b)];
            }
        }
        true
    }

    /// The q × r matrix at s = jω; `None` at an exact pole.
    pub fn eval(&self, w: f64) -> Option<DMatrix<C64>> {
        let (q, r) = (self.q, self.r);
        let mut acc = vec![cz(0.0); q * r];
        if !self.add_into(w, cz(1.0), &mut acc) {
            return None;
        }
        Some(DMatrix::from_fn(q, r, |a, b| acc[a * r + b]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::lti::Lti;

    /// The AVX2 build of the block diagonalization and the portable one give the same
    /// bits (no fused operations in either).
    #[test]
    fn simd_and_portable_block_diagonalizations_agree_bit_for_bit() {
        let sys = Lti::random_for_tests(13, 45, 4, 5, false);
        let k = Kernel::new(&sys).unwrap();
        let portable = BlockDiag::new_impl(&k).unwrap();
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            let simd = unsafe { BlockDiag::new_avx2(&k) }.unwrap();
            assert_eq!(simd.blocks, portable.blocks);
            for (x, y) in [
                (&simd.t, &portable.t),
                (&simd.bt, &portable.bt),
                (&simd.ct, &portable.ct),
            ] {
                assert!(x
                    .iter()
                    .zip(y.iter())
                    .all(|(a, b)| a.to_bits() == b.to_bits()));
            }
        }
    }

    /// The AVX2 + FMA residue sums and the portable ones give the same bits (the
    /// fused multiply-adds are exact either way), for every row subset too.
    #[test]
    fn simd_and_portable_residue_sums_agree_bit_for_bit() {
        let sys = Lti::random_for_tests(7, 41, 4, 5, false);
        let k = Kernel::new(&sys).unwrap();
        let bd = BlockDiag::new(&k).unwrap();
        let f = bd.fold(&DMatrix::identity(5, 5), &DMatrix::identity(4, 4));
        let ne = f.q * f.r;
        let need = 2 * (f.real_res.len() / ne) + 4 * (f.alpha.len() / ne);
        for w in [0.01, 0.7, 3.0, 40.0] {
            for rows in [None, Some(&[4usize, 0, 2][..])] {
                let len = rows.map_or(ne, |r| r.len() * f.r);
                let factor = C64::new(0.3, -1.1);
                let mut portable = vec![cz(0.25); len];
                let mut buf = vec![0.0; need];
                assert!(sums_generic(&f, w, factor, &mut portable, &mut buf, rows));
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    let mut simd = vec![cz(0.25); len];
                    // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                    assert!(unsafe { sums_avx2(&f, w, factor, &mut simd, &mut buf, rows) });
                    for (x, y) in simd.iter().zip(&portable) {
                        assert_eq!(x.re.to_bits(), y.re.to_bits());
                        assert_eq!(x.im.to_bits(), y.im.to_bits());
                    }
                }
            }
        }
    }
}
