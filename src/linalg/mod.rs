//! Dense linear-algebra kernels (crate-private): real Schur form and block swaps
//! (`realschur`, LAPACK `dlahqr`/`dlaexc` ports), the Schur frequency-response kernel
//! (`kernel`), block diagonalization into residue form (`blockdiag`), state-space
//! blocks and diagrams with balancing (`lti`), strongly connected components, the
//! SIMD-dispatched dot products, and the small 3×3 helpers the dynamics use.
//!
//! Nothing here knows about vehicles or loops; the layers above pass matrices in.

pub mod blockdiag;
pub mod kernel;
pub mod lti;
pub mod realschur;

use nalgebra::{Complex, DMatrix, Matrix3, Vector3};

/// The complex scalar of every frequency response.
pub type C64 = Complex<f64>;

/// (Σ a_i b_i, Σ a_i c_i) in four partial sums of fused multiply-adds each, `a` loaded
/// once for both (exact fma: the same bits with or without FMA hardware).
#[inline(always)]
pub fn dot4_pair(a: &[f64], b: &[f64], c: &[f64]) -> (f64, f64) {
    dot4_pair_with::<true>(a, b, c)
}

/// s + x·y, one rounding when `F` (fused), two otherwise.
#[inline(always)]
fn madd<const F: bool>(x: f64, y: f64, s: f64) -> f64 {
    if F {
        x.mul_add(y, s)
    } else {
        s + x * y
    }
}

#[inline(always)]
fn dot4_pair_with<const F: bool>(a: &[f64], b: &[f64], c: &[f64]) -> (f64, f64) {
    let (mut sb, mut sc) = ([0.0f64; 4], [0.0f64; 4]);
    let n = a.len() / 4 * 4;
    for o in (0..n).step_by(4) {
        let (x, y, z) = (&a[o..o + 4], &b[o..o + 4], &c[o..o + 4]);
        for l in 0..4 {
            sb[l] = madd::<F>(x[l], y[l], sb[l]);
            sc[l] = madd::<F>(x[l], z[l], sc[l]);
        }
    }
    let (mut tb, mut tc) = (0.0, 0.0);
    for i in n..a.len() {
        tb = madd::<F>(a[i], b[i], tb);
        tc = madd::<F>(a[i], c[i], tc);
    }
    (
        (sb[0] + sb[1]) + (sb[2] + sb[3]) + tb,
        (sc[0] + sc[1]) + (sc[2] + sc[3]) + tc,
    )
}

/// √(a² + b²): the plain formula where squaring can neither overflow nor underflow
/// (libm's `hypot` costs several times more; the QR sweep and the Jacobi rotations of
/// σ̄ call this per step).
#[inline(always)]
pub fn norm2(a: f64, b: f64) -> f64 {
    let m = a.abs().max(b.abs());
    if m > 1e-150 && m < 1e150 {
        (a * a + b * b).sqrt()
    } else {
        a.hypot(b)
    }
}

/// Σ a_i b_i in four partial sums (vectorizes; a fixed order, so reproducible).
#[inline]
pub fn dot4(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// (`dot4(a, b)`, `dot4(a, c)`) in one pass over `a`, bit for bit the two calls.
#[inline(always)]
pub fn dot4_two(a: &[f64], b: &[f64], c: &[f64]) -> (f64, f64) {
    dot4_pair_with::<false>(a, b, c)
}

/// |z| == 0 without the square root (libm's `hypot` is most of a 3×3 loop
/// reduction's cost): exactly when both parts are zero, as `z.norm() == 0.0`.
#[inline(always)]
pub fn is_zero(z: nalgebra::Complex<f64>) -> bool {
    z.re == 0.0 && z.im == 0.0
}

/// Skew-symmetric matrix a^× with a^× b = a × b (the paper's notation).
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Add a fixed 3×3 block into a dynamic matrix at (r, c).
pub fn add_block3(m: &mut DMatrix<f64>, r: usize, c: usize, b: &Matrix3<f64>) {
    for i in 0..3 {
        for j in 0..3 {
            m[(r + i, c + j)] += b[(i, j)];
        }
    }
}

/// Add an arbitrary block into a dynamic matrix at (r, c).
pub fn add_block(m: &mut DMatrix<f64>, r: usize, c: usize, b: &DMatrix<f64>) {
    for i in 0..b.nrows() {
        for j in 0..b.ncols() {
            m[(r + i, c + j)] += b[(i, j)];
        }
    }
}

/// Solves A x = b in place for a symmetric positive definite A (n × n, column-major,
/// lower triangle read; overwritten by its Cholesky factor L): no allocation, for the
/// per-evaluation mass matrices of the nonlinear model. False when A is not positive
/// definite.
pub fn cholesky_solve_in_place(a: &mut [f64], n: usize, b: &mut [f64]) -> bool {
    debug_assert!(a.len() >= n * n && b.len() >= n);
    // Column by column (left-looking): every inner loop runs down a column, which is
    // contiguous in column-major storage; four earlier columns per pass over this one.
    for j in 0..n {
        let (done, rest) = a.split_at_mut(j * n);
        let m = n - j;
        let col = &mut rest[j..n];
        let mut k = 0;
        while k + 4 <= j {
            let c0 = &done[k * n + j..k * n + n];
            let c1 = &done[(k + 1) * n + j..(k + 1) * n + n];
            let c2 = &done[(k + 2) * n + j..(k + 2) * n + n];
            let c3 = &done[(k + 3) * n + j..(k + 3) * n + n];
            let (l0, l1, l2, l3) = (c0[0], c1[0], c2[0], c3[0]);
            let (c0, c1, c2, c3, out) = (&c0[..m], &c1[..m], &c2[..m], &c3[..m], &mut col[..m]);
            for i in 0..m {
                out[i] -= (c0[i] * l0 + c1[i] * l1) + (c2[i] * l2 + c3[i] * l3);
            }
            k += 4;
        }
        for k in k..j {
            let ck = &done[k * n + j..k * n + n];
            let l = ck[0];
            for (c, x) in col.iter_mut().zip(ck) {
                *c -= x * l;
            }
        }
        let d = col[0];
        if !(d > 0.0) {
            return false;
        }
        let d = d.sqrt();
        col[0] = d;
        let inv = 1.0 / d;
        for c in &mut col[1..] {
            *c *= inv;
        }
    }
    // L y = b, then Lᵀ x = y.
    for j in 0..n {
        let col = &a[j * n..(j + 1) * n];
        b[j] /= col[j];
        let bj = b[j];
        if bj != 0.0 {
            for (bi, l) in b[j + 1..n].iter_mut().zip(&col[j + 1..]) {
                *bi -= l * bj;
            }
        }
    }
    for i in (0..n).rev() {
        let col = &a[i * n..(i + 1) * n];
        let s = dot4(&col[i + 1..n], &b[i + 1..n]);
        b[i] = (b[i] - s) / col[i];
    }
    true
}

/// Copy a fixed 3×3 matrix into a dynamic one.
pub fn dyn3(b: &Matrix3<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(3, 3, |i, j| b[(i, j)])
}

/// Row-major nested Vec of a matrix (for JSON export).
pub fn to_rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// Row indices of the off-diagonal nonzeros of a square matrix, column by column in
/// ascending order: column j's are `rows[start[j]..start[j + 1]]`. Each column
/// (contiguous in storage) is read 64 entries at a time into a nonzero bit mask — no
/// branch per entry, as the pattern of a vehicle's matrices is irregular — whose set
/// bits are the rows.
pub fn off_diagonal_pattern(a: &DMatrix<f64>) -> (Vec<usize>, Vec<u32>) {
    let n = a.nrows();
    let data = a.as_slice();
    let mut start = Vec::with_capacity(n + 1);
    let mut rows: Vec<u32> = Vec::new();
    start.push(0);
    for j in 0..n {
        for (c, chunk) in data[j * n..(j + 1) * n].chunks(64).enumerate() {
            let mut mask = chunk
                .iter()
                .enumerate()
                .fold(0u64, |m, (b, x)| m | (((*x != 0.0) as u64) << b));
            if j / 64 == c {
                mask &= !(1u64 << (j % 64));
            }
            while mask != 0 {
                rows.push((c * 64) as u32 + mask.trailing_zeros());
                mask &= mask - 1;
            }
        }
        start.push(rows.len());
    }
    (start, rows)
}

/// Strongly connected components of the state graph of A (an edge j → i wherever
/// a_ij ≠ 0: state j drives state i), downstream components first, so that permuting
/// the states component by component, in this order, makes A block upper triangular
/// (Tarjan's algorithm, iterative).
pub fn strong_components(a: &DMatrix<f64>) -> Vec<Vec<usize>> {
    let n = a.nrows();
    // Successors of j, the states it drives: column j's off-diagonal nonzeros.
    let (start, succ) = off_diagonal_pattern(a);
    const UNSEEN: usize = usize::MAX;
    let mut index = vec![UNSEEN; n];
    let mut low = vec![0usize; n];
    // index[w] while w is on the stack, usize::MAX otherwise: the low-link update of
    // an edge to a visited state is then one min, no branch on "on the stack".
    let mut open_index = vec![usize::MAX; n];
    let mut stack = Vec::new();
    let mut out = Vec::new();
    let mut next = 0usize;
    // (state, next successor position) frames instead of recursion.
    let mut frames: Vec<(usize, usize)> = Vec::new();
    for root in 0..n {
        if index[root] != UNSEEN {
            continue;
        }
        let mut descend = Some(root);
        loop {
            if let Some(w) = descend.take() {
                index[w] = next;
                low[w] = next;
                open_index[w] = next;
                next += 1;
                stack.push(w);
                frames.push((w, start[w]));
            }
            let Some(&mut (v, ref mut pos)) = frames.last_mut() else {
                break;
            };
            let end = start[v + 1];
            let mut low_v = low[v];
            while *pos < end {
                let w = succ[*pos] as usize;
                *pos += 1;
                if index[w] == UNSEEN {
                    descend = Some(w);
                    break;
                }
                low_v = low_v.min(open_index[w]);
            }
            low[v] = low_v;
            if descend.is_some() {
                continue;
            }
            frames.pop();
            if let Some(&(u, _)) = frames.last() {
                low[u] = low[u].min(low_v);
            }
            if low_v == index[v] {
                let mut comp = Vec::new();
                while let Some(w) = stack.pop() {
                    open_index[w] = usize::MAX;
                    comp.push(w);
                    if w == v {
                        break;
                    }
                }
                comp.sort_unstable();
                out.push(comp);
            }
        }
    }
    out
}

/// Eigenvalues of a real square matrix: of each diagonal block of its block
/// triangular form ([`strong_components`]) — exact zeros of the structure stay exact
/// and the dense work shrinks to the largest coupled block — by Hessenberg reduction
/// and double-shift QR with a bounded iteration count
/// ([`crate::linalg::realschur::eigenvalues_dense`]; 5.3 ms for the 220-state
/// heavy-lift closed-loop block where faer's multishift QR takes 8.5 ms). `None` when
/// the iteration does not converge.
pub fn eigenvalues(a: &DMatrix<f64>) -> Option<Vec<nalgebra::Complex<f64>>> {
    if a.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let mut out = Vec::with_capacity(a.nrows());
    for comp in strong_components(a) {
        let k = comp.len();
        if k == 1 {
            out.push(nalgebra::Complex::new(a[(comp[0], comp[0])], 0.0));
            continue;
        }
        let m = DMatrix::from_fn(k, k, |i, j| a[(comp[i], comp[j])]);
        out.extend(crate::linalg::realschur::eigenvalues_dense_owned(m)?);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot4_two_is_two_dot4_calls_bit_for_bit() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for n in [0usize, 1, 3, 4, 5, 8, 13, 64, 211] {
            let mut v = || -> Vec<f64> { (0..n).map(|_| rng.random_range(-1e3..1e3)).collect() };
            let (a, b, c) = (v(), v(), v());
            let (x, y) = dot4_two(&a, &b, &c);
            assert_eq!(x.to_bits(), dot4(&b, &a).to_bits(), "n = {n}");
            assert_eq!(y.to_bits(), dot4(&c, &a).to_bits(), "n = {n}");
        }
    }

    /// Seeded size sweep: the in-place solve against nalgebra's Cholesky, and a
    /// matrix with a negative pivot refused.
    #[test]
    fn cholesky_solve_in_place_matches_nalgebra_on_random_spd_matrices() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        for n in [1usize, 2, 3, 7, 24, 40] {
            let g = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
            let a = &g * g.transpose() + DMatrix::identity(n, n) * 0.1;
            let b: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let want = a
                .clone()
                .cholesky()
                .unwrap()
                .solve(&nalgebra::DVector::from_column_slice(&b));
            let (mut f, mut x) = (a.as_slice().to_vec(), b.clone());
            assert!(cholesky_solve_in_place(&mut f, n, &mut x));
            let err = (0..n).map(|i| (x[i] - want[i]).abs()).fold(0.0, f64::max);
            assert!(err < 1e-10 * want.amax().max(1.0), "n = {n}: {err:e}");
        }
        let mut f = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_solve_in_place(&mut f, 2, &mut [1.0, 1.0]));
    }
}
