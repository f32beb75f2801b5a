//! Operations on a real Schur form T = Qᵀ A Q kept together with the transformed
//! inputs Bᵗ = Qᵀ B and outputs Cᵗ = C Q: standardizing 2×2 blocks (LAPACK `dlanv2`)
//! and swapping adjacent diagonal blocks by orthogonal similarity (LAPACK `dlaexc`).
//! Q itself is never formed: every rotation or reflection is applied to T, to the rows
//! of Bᵗ and to the columns of Cᵗ.

use nalgebra::DMatrix;

use super::C64;

/// A real Schur form with its transformed inputs and outputs.
pub struct SchurParts<'a> {
    /// The quasi-triangular T.
    pub t: &'a mut DMatrix<f64>,
    /// Qᵀ B, updated with every reordering.
    pub bt: &'a mut DMatrix<f64>,
    /// C Q, updated with every reordering.
    pub ct: &'a mut DMatrix<f64>,
}

/// Sizes (1 or 2) of the diagonal blocks of a quasi-triangular T, top to bottom.
pub fn block_sizes(t: &DMatrix<f64>) -> Vec<usize> {
    let n = t.nrows();
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        if i + 1 < n && t[(i + 1, i)] != 0.0 {
            out.push(2);
            i += 2;
        } else {
            out.push(1);
            i += 1;
        }
    }
    out
}

/// Schur factorization of a real 2×2 matrix in standard form (LAPACK `dlanv2`):
/// [[a, b], [c, d]] = G [[aa, bb], [cc, dd]] Gᵀ with G = [[cs, −sn], [sn, cs]], where
/// either cc = 0 (real eigenvalues aa, dd) or aa = dd and bb·cc < 0 (a complex pair
/// aa ± i√(−bb·cc)). Returns (aa, bb, cc, dd, cs, sn).
pub fn lanv2(a: f64, b: f64, c: f64, d: f64) -> (f64, f64, f64, f64, f64, f64) {
    let eps = f64::EPSILON;
    let (mut a, mut b, mut c, mut d) = (a, b, c, d);
    let (mut cs, mut sn);
    if c == 0.0 {
        cs = 1.0;
        sn = 0.0;
    } else if b == 0.0 {
        // Swap rows and columns.
        cs = 0.0;
        sn = 1.0;
        std::mem::swap(&mut a, &mut d);
        b = -c;
        c = 0.0;
    } else if a - d == 0.0 && b.signum() != c.signum() {
        cs = 1.0;
        sn = 0.0;
    } else {
        let temp = a - d;
        let p = 0.5 * temp;
        let bcmax = b.abs().max(c.abs());
        let bcmis = b.abs().min(c.abs()) * b.signum() * c.signum();
        let scale = p.abs().max(bcmax);
        let z = (p / scale) * p + (bcmax / scale) * bcmis;
        if z >= 4.0 * eps {
            // Real eigenvalues.
            let z = p + (scale.sqrt() * z.sqrt()).copysign(p);
            a = d + z;
            d -= (bcmax / z) * bcmis;
            let tau = c.hypot(z);
            cs = z / tau;
            sn = c / tau;
            b -= c;
            c = 0.0;
        } else {
            // Complex or almost equal real eigenvalues: make the diagonal equal.
            let sigma = b + c;
            let tau = sigma.hypot(temp);
            cs = (0.5 * (1.0 + sigma.abs() / tau)).sqrt();
            sn = -(p / (tau * cs)) * if sigma >= 0.0 { 1.0 } else { -1.0 };
            let aa = a * cs + b * sn;
            let bb = -a * sn + b * cs;
            let cc = c * cs + d * sn;
            let dd = -c * sn + d * cs;
            a = aa * cs + cc * sn;
            b = bb * cs + dd * sn;
            c = -aa * sn + cc * cs;
            d = -bb * sn + dd * cs;
            let temp = 0.5 * (a + d);
            a = temp;
            d = temp;
            if c != 0.0 {
                if b != 0.0 {
                    if b.signum() == c.signum() {
                        // Real eigenvalues after all: upper triangular.
                        let sab = b.abs().sqrt();
                        let sac = c.abs().sqrt();
                        let p = (sab * sac).copysign(c);
                        let tau = 1.0 / (b + c).abs().sqrt();
                        a = temp + p;
                        d = temp - p;
                        b -= c;
                        c = 0.0;
                        let cs1 = sab * tau;
                        let sn1 = sac * tau;
                        let t = cs * cs1 - sn * sn1;
                        sn = cs * sn1 + sn * cs1;
                        cs = t;
                    }
                } else {
                    b = -c;
                    c = 0.0;
                    let t = cs;
                    cs = -sn;
                    sn = t;
                }
            }
        }
    }
    (a, b, c, d, cs, sn)
}

impl SchurParts<'_> {
    fn n(&self) -> usize {
        self.t.nrows()
    }

    /// Rotation G = [[cs, −sn], [sn, cs]] on indices (i, j): rows i, j of T from
    /// column `from` on, columns i, j of T above row `above`, rows of Bᵗ, columns of Cᵗ.
    fn rotate(&mut self, i: usize, j: usize, cs: f64, sn: f64, from: usize, above: usize) {
        let n = self.n();
        for k in from..n {
            let (x, y) = (self.t[(i, k)], self.t[(j, k)]);
            self.t[(i, k)] = cs * x + sn * y;
            self.t[(j, k)] = cs * y - sn * x;
        }
        for k in 0..above {
            let (x, y) = (self.t[(k, i)], self.t[(k, j)]);
            self.t[(k, i)] = cs * x + sn * y;
            self.t[(k, j)] = cs * y - sn * x;
        }
        for k in 0..self.bt.ncols() {
            let (x, y) = (self.bt[(i, k)], self.bt[(j, k)]);
            self.bt[(i, k)] = cs * x + sn * y;
            self.bt[(j, k)] = cs * y - sn * x;
        }
        for k in 0..self.ct.nrows() {
            let (x, y) = (self.ct[(k, i)], self.ct[(k, j)]);
            self.ct[(k, i)] = cs * x + sn * y;
            self.ct[(k, j)] = cs * y - sn * x;
        }
    }

    /// Reflector H = I − τ u uᵀ (u of length 3) on indices j..j+3: rows of T from
    /// column `from`, columns of T above row `above`, rows of Bᵗ, columns of Cᵗ.
    fn reflect3(&mut self, j: usize, u: [f64; 3], tau: f64, from: usize, above: usize) {
        if tau == 0.0 {
            return;
        }
        let n = self.n();
        let left = |m: &mut DMatrix<f64>, cols: std::ops::Range<usize>| {
            for k in cols {
                let s = u[0] * m[(j, k)] + u[1] * m[(j + 1, k)] + u[2] * m[(j + 2, k)];
                for (h, uh) in u.iter().enumerate() {
                    m[(j + h, k)] -= tau * s * uh;
                }
            }
        };
        let right = |m: &mut DMatrix<f64>, rows: std::ops::Range<usize>| {
            for k in rows {
                let s = u[0] * m[(k, j)] + u[1] * m[(k, j + 1)] + u[2] * m[(k, j + 2)];
                for (h, uh) in u.iter().enumerate() {
                    m[(k, j + h)] -= tau * s * uh;
                }
            }
        };
        left(self.t, from..n);
        right(self.t, 0..above);
        let nb = self.bt.ncols();
        left(self.bt, 0..nb);
        let nc = self.ct.nrows();
        right(self.ct, 0..nc);
    }

    /// Puts the 2×2 block at j in standard form ([`lanv2`]); it splits into two 1×1
    /// blocks when its eigenvalues are real.
    pub fn standardize(&mut self, j: usize) {
        let (a, b, c, d) = (
            self.t[(j, j)],
            self.t[(j, j + 1)],
            self.t[(j + 1, j)],
            self.t[(j + 1, j + 1)],
        );
        let (a, b, c, d, cs, sn) = lanv2(a, b, c, d);
        self.rotate(j, j + 1, cs, sn, j + 2, j);
        self.t[(j, j)] = a;
        self.t[(j, j + 1)] = b;
        self.t[(j + 1, j)] = c;
        self.t[(j + 1, j + 1)] = d;
    }

    /// Swaps the adjacent diagonal blocks of sizes n1 and n2 starting at j1 (LAPACK
    /// `dlaexc`, Bai & Demmel 1993). `false`, with nothing changed, when the swap
    /// would not be backward stable (blocks with nearly equal eigenvalues).
    pub fn swap(&mut self, j1: usize, n1: usize, n2: usize) -> bool {
        let (j2, j3) = (j1 + 1, j1 + 2);
        if n1 == 1 && n2 == 1 {
            let (t11, t22) = (self.t[(j1, j1)], self.t[(j2, j2)]);
            let (f, g) = (self.t[(j1, j2)], t22 - t11);
            let r = f.hypot(g);
            if r == 0.0 {
                return true; // equal and uncoupled: nothing to do
            }
            let (cs, sn) = (f / r, g / r);
            self.rotate(j1, j2, cs, sn, j3, j1);
            self.t[(j1, j1)] = t22;
            self.t[(j2, j2)] = t11;
            return true;
        }
        let m = n1 + n2;
        let mut dm = [[0.0f64; 4]; 4];
        let mut dnorm: f64 = 0.0;
        for (i, row) in dm.iter_mut().enumerate().take(m) {
            for (k, v) in row.iter_mut().enumerate().take(m) {
                *v = self.t[(j1 + i, j1 + k)];
                dnorm = dnorm.max(v.abs());
            }
        }
        let thresh = (10.0 * f64::EPSILON * dnorm).max(f64::MIN_POSITIVE / f64::EPSILON);
        // T11 X − X T22 = T12.
        let Some(x) = small_sylvester(&dm, n1, n2) else {
            return false;
        };
        let apply_left = |dm: &mut [[f64; 4]; 4], r0: usize, u: &[f64; 3], tau: f64| {
            for k in 0..m {
                let s: f64 = (0..3).map(|h| u[h] * dm[r0 + h][k]).sum();
                for h in 0..3 {
                    dm[r0 + h][k] -= tau * s * u[h];
                }
            }
        };
        let apply_right = |dm: &mut [[f64; 4]; 4], c0: usize, u: &[f64; 3], tau: f64| {
            for row in dm.iter_mut().take(m) {
                let s: f64 = (0..3).map(|h| u[h] * row[c0 + h]).sum();
                for h in 0..3 {
                    row[c0 + h] -= tau * s * u[h];
                }
            }
        };
        // Similarity by one reflector on the local block (rows and columns off..off+3).
        let reflect_both = |dm: &mut [[f64; 4]; 4], off: usize, u: &[f64; 3], tau: f64| {
            apply_left(dm, off, u, tau);
            apply_right(dm, off, u, tau);
        };
        match (n1, n2) {
            (1, 2) => {
                // Reflector taking (1, x11, x12) to a multiple of e3.
                let (u, tau) = householder_last([1.0, x[0][0], x[0][1]]);
                let t11 = self.t[(j1, j1)];
                reflect_both(&mut dm, 0, &u, tau);
                let err = dm[2][0]
                    .abs()
                    .max(dm[2][1].abs())
                    .max((dm[2][2] - t11).abs());
                if err > thresh {
                    return false;
                }
                self.reflect3(j1, u, tau, j1, j3);
                self.t[(j3, j1)] = 0.0;
                self.t[(j3, j2)] = 0.0;
                self.t[(j3, j3)] = t11;
            }
            (2, 1) => {
                // Reflector taking (−x11, −x21, 1) to a multiple of e1.
                let (u, tau) = householder_first([-x[0][0], -x[1][0], 1.0]);
                let t33 = self.t[(j3, j3)];
                reflect_both(&mut dm, 0, &u, tau);
                let err = dm[1][0]
                    .abs()
                    .max(dm[2][0].abs())
                    .max((dm[0][0] - t33).abs());
                if err > thresh {
                    return false;
                }
                self.reflect3(j1, u, tau, j1, j3 + 1);
                self.t[(j1, j1)] = t33;
                self.t[(j2, j1)] = 0.0;
                self.t[(j3, j1)] = 0.0;
            }
            _ => {
                // Two reflectors taking [−X; I] to upper triangular.
                let (u1, tau1) = householder_first([-x[0][0], -x[1][0], 1.0]);
                let temp = -tau1 * (x[0][1] + u1[1] * x[1][1]);
                let (u2, tau2) = householder_first([-temp * u1[1] - x[1][1], -temp * u1[2], 1.0]);
                reflect_both(&mut dm, 0, &u1, tau1);
                reflect_both(&mut dm, 1, &u2, tau2);
                let err = dm[2][0]
                    .abs()
                    .max(dm[2][1].abs())
                    .max(dm[3][0].abs())
                    .max(dm[3][1].abs());
                if err > thresh {
                    return false;
                }
                self.reflect3(j1, u1, tau1, j1, j1 + 4);
                self.reflect3(j2, u2, tau2, j1, j1 + 4);
                for (i, k) in [(j3, j1), (j3, j2), (j3 + 1, j1), (j3 + 1, j2)] {
                    self.t[(i, k)] = 0.0;
                }
            }
        }
        if n2 == 2 {
            self.standardize(j1);
        }
        if n1 == 2 {
            self.standardize(j1 + n2);
        }
        true
    }
}

/// Householder reflector (u with u[2] = 1, τ) with (I − τ u uᵀ) v = (0, 0, β).
fn householder_last(v: [f64; 3]) -> ([f64; 3], f64) {
    let (u, tau) = householder_first([v[2], v[1], v[0]]);
    ([u[2], u[1], u[0]], tau)
}

/// Householder reflector (u with u[0] = 1, τ) with (I − τ u uᵀ) v = (β, 0, 0)
/// (LAPACK `dlarfg`).
fn householder_first(v: [f64; 3]) -> ([f64; 3], f64) {
    let alpha = v[0];
    let xnorm = v[1].hypot(v[2]);
    if xnorm == 0.0 {
        return ([1.0, 0.0, 0.0], 0.0);
    }
    let beta = -alpha.hypot(xnorm).copysign(alpha);
    let tau = (beta - alpha) / beta;
    let s = 1.0 / (alpha - beta);
    ([1.0, v[1] * s, v[2] * s], tau)
}

/// Solves T11 X − X T22 = T12 for the blocks of an (n1 + n2)-square matrix d (n1, n2
/// ∈ {1, 2}) by Gaussian elimination with complete pivoting on the Kronecker form.
/// `None` if it is singular to working precision. X is n1 × n2, x[i][k].
fn small_sylvester(d: &[[f64; 4]; 4], n1: usize, n2: usize) -> Option<[[f64; 2]; 2]> {
    let m = n1 * n2;
    // Unknown (i, k) at index i + n1·k.
    let mut a = [[0.0f64; 5]; 4];
    for k in 0..n2 {
        for i in 0..n1 {
            let row = i + n1 * k;
            for g in 0..n1 {
                a[row][g + n1 * k] += d[i][g];
            }
            for c in 0..n2 {
                a[row][i + n1 * c] -= d[n1 + c][n1 + k];
            }
            a[row][4] = d[i][n1 + k];
        }
    }
    let mut perm = [0usize, 1, 2, 3];
    let scale = a
        .iter()
        .take(m)
        .flat_map(|r| r[..m].iter())
        .fold(0.0f64, |s, v| s.max(v.abs()));
    for col in 0..m {
        // Complete pivoting.
        let (mut pr, mut pc, mut best) = (col, col, 0.0);
        for (r, row) in a.iter().enumerate().take(m).skip(col) {
            for (c, v) in row.iter().enumerate().take(m).skip(col) {
                if v.abs() > best {
                    (pr, pc, best) = (r, c, v.abs());
                }
            }
        }
        if !best.is_finite() {
            return None;
        }
        // A pivot below ε·scale is raised to it (LAPACK dlasy2): equal, uncoupled
        // blocks (T12 = 0) then swap as a permutation; otherwise the stability test
        // of the swap decides.
        let smin = (f64::EPSILON * scale).max(f64::MIN_POSITIVE);
        if best < smin {
            a[pr][pc] = smin.copysign(a[pr][pc]);
        }
        a.swap(col, pr);
        for row in a.iter_mut() {
            row.swap(col, pc);
        }
        perm.swap(col, pc);
        for r in col + 1..m {
            let f = a[r][col] / a[col][col];
            for c in col..5 {
                if c < m || c == 4 {
                    a[r][c] -= f * a[col][c];
                }
            }
        }
    }
    let mut y = [0.0f64; 4];
    for r in (0..m).rev() {
        let mut s = a[r][4];
        for c in r + 1..m {
            s -= a[r][c] * y[c];
        }
        y[r] = s / a[r][r];
    }
    let mut x = [[0.0f64; 2]; 2];
    for (slot, &p) in perm.iter().enumerate().take(m) {
        x[p % n1][p / n1] = y[slot];
    }
    if x.iter().flatten().all(|v| v.is_finite()) {
        Some(x)
    } else {
        None
    }
}

/// Real Schur form of A carried onto B and C: (T, Qᵀ B, C Q) with A = Q T Qᵀ (Q
/// orthogonal, including a permutation of the states), T quasi-triangular with
/// standard 2×2 blocks (complex pairs only). `None` if an iteration does not converge
/// or the data are not finite.
///
/// The states are first permuted by the strongly connected components of A's graph
/// ([`crate::linalg::strong_components`]), which makes A block upper triangular: the
/// open loop system is a chain (actuators and vehicle → sensors → filters and control
/// law) whose controller states, integrators and most filters are components of their
/// own. Each diagonal block is reduced separately (`schur_dense_finite`) with the couplings
/// carried along, so the dense work is that of the largest component (142 of the
/// 211 heavy-lift states), and eigenvalues that the structure makes exact (an
/// integrator's 0) are not perturbed by transformations of the other blocks.
pub fn schur(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Option<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    let n = a.nrows();
    if !all_finite(&[a, b, c]) {
        return None;
    }
    let (m, p) = (b.ncols(), c.nrows());
    let comps = crate::linalg::strong_components(a);
    let perm: Vec<usize> = comps.concat();
    let mut w = DMatrix::from_fn(n, n, |i, j| a[(perm[i], perm[j])]);
    let mut bt = DMatrix::from_fn(n, m, |i, j| b[(perm[i], j)]);
    let mut ct = DMatrix::from_fn(p, n, |i, j| c[(i, perm[j])]);
    let mut s = 0;
    for size in comps.iter().map(|c| c.len()) {
        if size > 1 {
            // Block k with its inputs and the couplings to later blocks as "B", its
            // outputs and the couplings from earlier blocks as "C".
            let after = n - s - size;
            let akk = w.view((s, s), (size, size)).into_owned();
            let mut bx = DMatrix::zeros(size, m + after);
            bx.columns_mut(0, m).copy_from(&bt.rows(s, size));
            bx.columns_mut(m, after)
                .copy_from(&w.view((s, s + size), (size, after)));
            let mut cx = DMatrix::zeros(p + s, size);
            cx.rows_mut(0, p).copy_from(&ct.columns(s, size));
            cx.rows_mut(p, s).copy_from(&w.view((0, s), (s, size)));
            // Only their nonzero columns and rows are carried through the reflectors
            // (a zero row stays zero under the block's rotations; the heavy-lift
            // vehicle block reads none of the inputs and half of the earlier states).
            let bc: Vec<usize> = (0..bx.ncols())
                .filter(|&j| bx.column(j).iter().any(|x| *x != 0.0))
                .collect();
            let cr: Vec<usize> = (0..cx.nrows())
                .filter(|&r| cx.row(r).iter().any(|x| *x != 0.0))
                .collect();
            let (tk, bxt, cxt) =
                schur_dense_finite(&akk, &bx.select_columns(&bc), &cx.select_rows(&cr))?;
            for (k, &j) in bc.iter().enumerate() {
                bx.set_column(j, &bxt.column(k));
            }
            for (k, &r) in cr.iter().enumerate() {
                cx.set_row(r, &cxt.row(k));
            }
            w.view_mut((s, s), (size, size)).copy_from(&tk);
            bt.rows_mut(s, size).copy_from(&bx.columns(0, m));
            w.view_mut((s, s + size), (size, after))
                .copy_from(&bx.columns(m, after));
            ct.columns_mut(s, size).copy_from(&cx.rows(0, p));
            w.view_mut((0, s), (s, size)).copy_from(&cx.rows(p, s));
        }
        s += size;
    }
    Some((w, bt, ct))
}

fn all_finite(ms: &[&DMatrix<f64>]) -> bool {
    ms.iter().all(|m| m.iter().all(|x| x.is_finite()))
}

/// [`schur`] of a dense A (already checked finite) without the permutation:
/// Hessenberg reduction by faer's blocked Householder code, then LAPACK's double-shift
/// QR (`dlahqr`, with the Ahues–Kressner deflation test), every reflector applied to
/// the rows of Qᵀ B and the columns of C Q instead of accumulating Q: for m inputs and
/// p outputs that is m + p updates per reflector instead of n.
fn schur_dense_finite(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Option<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    let n = a.nrows();
    let mut h = a.clone();
    let mut bt = b.clone();
    let mut ct = c.clone();
    if n > 2 {
        hessenberg(&mut h, &mut bt, &mut ct);
    }
    if !hqr(&mut h, &mut bt, &mut ct, true, &mut Vec::new()) {
        return None;
    }
    Some((h, bt, ct))
}

/// Eigenvalues of a dense real matrix: Hessenberg reduction, then double-shift QR on
/// the active block only (`dlahqr` without T). `None` if it does not converge or the
/// data are not finite.
pub fn eigenvalues_dense(a: &DMatrix<f64>) -> Option<Vec<C64>> {
    eigenvalues_dense_owned(a.clone())
}

/// [`eigenvalues_dense`] of a matrix the caller no longer needs (no copy).
pub fn eigenvalues_dense_owned(mut h: DMatrix<f64>) -> Option<Vec<C64>> {
    let n = h.nrows();
    if h.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let mut b = DMatrix::zeros(n, 0);
    let mut c = DMatrix::zeros(0, n);
    if n > 2 {
        hessenberg(&mut h, &mut b, &mut c);
    }
    let mut eig = Vec::with_capacity(n);
    hqr(&mut h, &mut b, &mut c, false, &mut eig).then_some(eig)
}

/// A ← Qᵀ A Q upper Hessenberg, B ← Qᵀ B, C ← C Q (faer's blocked reduction).
fn hessenberg(a: &mut DMatrix<f64>, b: &mut DMatrix<f64>, c: &mut DMatrix<f64>) {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::{evd::hessenberg as fh, householder as hh};
    let n = a.nrows();
    let (m, p) = (b.ncols(), c.nrows());
    let par = faer::Par::Seq;
    let bs = faer::linalg::qr::no_pivoting::factor::recommended_block_size::<f64>(n - 1, n - 1);
    let mut fa = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
    let mut fb = faer::Mat::<f64>::from_fn(n, m, |i, j| b[(i, j)]);
    let mut fc = faer::Mat::<f64>::from_fn(p, n, |i, j| c[(i, j)]);
    let mut factor = faer::Mat::<f64>::zeros(bs, n - 1);
    let req = fh::hessenberg_in_place_scratch::<f64>(n, bs, par, Default::default())
        .or(
            hh::apply_block_householder_sequence_transpose_on_the_left_in_place_scratch::<f64>(
                n - 1,
                bs,
                m,
            ),
        )
        .or(
            hh::apply_block_householder_sequence_on_the_right_in_place_scratch::<f64>(n - 1, bs, p),
        );
    let mut buf = MemBuffer::new(req);
    let stack = MemStack::new(&mut buf);
    fh::hessenberg_in_place(fa.as_mut(), factor.as_mut(), par, stack, Default::default());
    // A = Q H Qᵀ with Q = diag(1, Q̃), Q̃ the reflectors stored below the subdiagonal.
    let basis = fa.as_ref().submatrix(1, 0, n - 1, n - 1);
    hh::apply_block_householder_sequence_transpose_on_the_left_in_place_with_conj(
        basis,
        factor.as_ref(),
        faer::Conj::No,
        fb.as_mut().submatrix_mut(1, 0, n - 1, m),
        par,
        stack,
    );
    hh::apply_block_householder_sequence_on_the_right_in_place_with_conj(
        basis,
        factor.as_ref(),
        faer::Conj::No,
        fc.as_mut().submatrix_mut(0, 1, p, n - 1),
        par,
        stack,
    );
    for j in 0..n {
        for i in 0..n {
            a[(i, j)] = if i > j + 1 { 0.0 } else { fa[(i, j)] };
        }
    }
    for j in 0..m {
        for i in 0..n {
            b[(i, j)] = fb[(i, j)];
        }
    }
    for j in 0..n {
        for i in 0..p {
            c[(i, j)] = fc[(i, j)];
        }
    }
}

/// Householder reflector of order 2 or 3 (LAPACK `dlarfg`): returns (β, v, τ) with
/// (I − τ [1; v][1; v]ᵀ) x = β e₁.
fn larfg(x: &[f64]) -> (f64, [f64; 2], f64) {
    let alpha = x[0];
    let xnorm = if x.len() == 3 {
        crate::linalg::norm2(x[1], x[2])
    } else {
        x[1].abs()
    };
    if xnorm == 0.0 {
        return (alpha, [0.0, 0.0], 0.0);
    }
    let beta = -crate::linalg::norm2(alpha, xnorm).copysign(alpha);
    let tau = (beta - alpha) / beta;
    let s = 1.0 / (alpha - beta);
    let v2 = if x.len() == 3 { x[2] * s } else { 0.0 };
    (beta, [x[1] * s, v2], tau)
}

/// Double-shift QR on an upper Hessenberg H (LAPACK `dlahqr`, wantt): H ← Zᵀ H Z
/// quasi-triangular with standard 2×2 blocks, B ← Zᵀ B, C ← C Z. `false` if it does
/// not converge.
fn hqr(
    h: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
    c: &mut DMatrix<f64>,
    want_t: bool,
    eig: &mut Vec<C64>,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { hqr_avx2(h, b, c, want_t, eig) };
    }
    hqr_impl::<false>(h, b, c, want_t, eig)
}

/// [`hqr`] compiled for AVX2, its reflector updates written out four wide
/// (`left3_avx2`, `right3_avx2`) — wider vectors for the same arithmetic (no fused
/// operations), so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn hqr_avx2(
    h: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
    c: &mut DMatrix<f64>,
    want_t: bool,
    eig: &mut Vec<C64>,
) -> bool {
    hqr_impl::<true>(h, b, c, want_t, eig)
}

/// The left update of a three-element reflector, x ← x − (x₀ + v₂x₁ + v₃x₂)·t on rows
/// k..k+3 of the columns c0.. of a column-major slice with leading dimension `ld`, four
/// columns at a time: each column's rows k..k+4 loaded as one vector, a 4×4 transpose
/// puts the columns in the lanes, the arithmetic is the scalar loop's lane by lane
/// (the same operations in the same order, no fused ones: the same bits), and row k+3
/// goes back as it was read. Returns the first column it left to the scalar loop.
///
/// # Safety
/// The CPU must support AVX2. Needs k + 4 ≤ ld (checked).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn left3_avx2(
    s: &mut [f64],
    ld: usize,
    c0: usize,
    k: usize,
    v: [f64; 2],
    t: [f64; 3],
) -> usize {
    use std::arch::x86_64::*;
    assert!(k + 4 <= ld && s.len().is_multiple_of(ld));
    let ncols = s.len() / ld;
    let (v2, v3) = (_mm256_set1_pd(v[0]), _mm256_set1_pd(v[1]));
    let (t1, t2, t3) = (
        _mm256_set1_pd(t[0]),
        _mm256_set1_pd(t[1]),
        _mm256_set1_pd(t[2]),
    );
    let mut j = c0;
    while j + 4 <= ncols {
        // SAFETY: columns j..j+4 exist and rows k..k+4 lie inside each column (k + 4 ≤
        // ld), so every load and store is in bounds; AVX2 is the caller's promise.
        unsafe {
            let base = s.as_mut_ptr().add(j * ld + k);
            let (p0, p1, p2, p3) = (base, base.add(ld), base.add(2 * ld), base.add(3 * ld));
            let (a, b, c, d) = (
                _mm256_loadu_pd(p0),
                _mm256_loadu_pd(p1),
                _mm256_loadu_pd(p2),
                _mm256_loadu_pd(p3),
            );
            // Transpose: rows of the 4×4 block (row r = element k+r of columns j..j+4).
            let ab_lo = _mm256_unpacklo_pd(a, b);
            let ab_hi = _mm256_unpackhi_pd(a, b);
            let cd_lo = _mm256_unpacklo_pd(c, d);
            let cd_hi = _mm256_unpackhi_pd(c, d);
            let x0 = _mm256_permute2f128_pd(ab_lo, cd_lo, 0x20);
            let x1 = _mm256_permute2f128_pd(ab_hi, cd_hi, 0x20);
            let x2 = _mm256_permute2f128_pd(ab_lo, cd_lo, 0x31);
            let x3 = _mm256_permute2f128_pd(ab_hi, cd_hi, 0x31);
            let sum = _mm256_add_pd(
                _mm256_add_pd(x0, _mm256_mul_pd(v2, x1)),
                _mm256_mul_pd(v3, x2),
            );
            let x0 = _mm256_sub_pd(x0, _mm256_mul_pd(sum, t1));
            let x1 = _mm256_sub_pd(x1, _mm256_mul_pd(sum, t2));
            let x2 = _mm256_sub_pd(x2, _mm256_mul_pd(sum, t3));
            // Back: column c = (x0[c], x1[c], x2[c], x3[c]).
            let lo01 = _mm256_unpacklo_pd(x0, x1);
            let hi01 = _mm256_unpackhi_pd(x0, x1);
            let lo23 = _mm256_unpacklo_pd(x2, x3);
            let hi23 = _mm256_unpackhi_pd(x2, x3);
            _mm256_storeu_pd(p0, _mm256_permute2f128_pd(lo01, lo23, 0x20));
            _mm256_storeu_pd(p1, _mm256_permute2f128_pd(hi01, hi23, 0x20));
            _mm256_storeu_pd(p2, _mm256_permute2f128_pd(lo01, lo23, 0x31));
            _mm256_storeu_pd(p3, _mm256_permute2f128_pd(hi01, hi23, 0x31));
        }
        j += 4;
    }
    j
}

/// The right update of a three-element reflector on three columns,
/// s = x₀ + v₂x₁ + v₃x₂ and xᵢ ← xᵢ − s·tᵢ row by row, four rows at a time (the scalar
/// loop's operations in its order, no fused ones: the same bits). Returns the rows
/// done; the scalar loop does the rest.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn right3_avx2(c: [&mut [f64]; 3], v: [f64; 2], t: [f64; 3]) -> usize {
    use std::arch::x86_64::*;
    let [c0, c1, c2] = c;
    let len = c0.len().min(c1.len()).min(c2.len());
    let (v2, v3) = (_mm256_set1_pd(v[0]), _mm256_set1_pd(v[1]));
    let (t1, t2, t3) = (
        _mm256_set1_pd(t[0]),
        _mm256_set1_pd(t[1]),
        _mm256_set1_pd(t[2]),
    );
    let mut i = 0;
    while i + 4 <= len {
        // SAFETY: rows i..i+4 lie inside all three columns (len is the shortest).
        unsafe {
            let (p0, p1, p2) = (
                c0.as_mut_ptr().add(i),
                c1.as_mut_ptr().add(i),
                c2.as_mut_ptr().add(i),
            );
            let (x0, x1, x2) = (
                _mm256_loadu_pd(p0),
                _mm256_loadu_pd(p1),
                _mm256_loadu_pd(p2),
            );
            let sum = _mm256_add_pd(
                _mm256_add_pd(x0, _mm256_mul_pd(v2, x1)),
                _mm256_mul_pd(v3, x2),
            );
            _mm256_storeu_pd(p0, _mm256_sub_pd(x0, _mm256_mul_pd(sum, t1)));
            _mm256_storeu_pd(p1, _mm256_sub_pd(x1, _mm256_mul_pd(sum, t2)));
            _mm256_storeu_pd(p2, _mm256_sub_pd(x2, _mm256_mul_pd(sum, t3)));
        }
        i += 4;
    }
    i
}

/// The body of `hqr`: LAPACK's `dlahqr` (Francis double-shift QR with the
/// Ahues–Kressner deflation test) ported step for step, the reflectors applied to the
/// rows of Qᵀ B and the columns of C Q instead of accumulating Q. It stays one long
/// function, as in LAPACK, so that it can be read against the reference routine.
#[inline(always)]
fn hqr_impl<const AVX2: bool>(
    h: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
    c: &mut DMatrix<f64>,
    want_t: bool,
    eig: &mut Vec<C64>,
) -> bool {
    let n = h.nrows();
    if n == 0 {
        return true;
    }
    let (m, p) = (b.ncols(), c.nrows());
    let ulp = f64::EPSILON;
    let smlnum = f64::MIN_POSITIVE * (n as f64 / ulp);
    let itmax = 30 * n.max(10);
    let mut kdefl = 0usize;
    let hs = h.as_mut_slice();
    let bs = b.as_mut_slice();
    let cs = c.as_mut_slice();
    let idx = |i: usize, j: usize| i + j * n;
    // Rows k..k+nr of H from column `from` to n, columns k..k+nr of H in rows
    // 0..=last, rows of B, columns of C.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn reflect<const AVX2: bool>(
        hs: &mut [f64],
        bs: &mut [f64],
        cs: &mut [f64],
        (n, m, p): (usize, usize, usize),
        k: usize,
        v: [f64; 2],
        tau: f64,
        three: bool,
        (from, to): (usize, usize),
        (first, last): (usize, usize),
    ) {
        let (v2, v3) = (v[0], v[1]);
        let (t1, t2, t3) = (tau, tau * v2, tau * v3);
        // Left: rows k, k+1, (k+2) of H, columns from..n; rows of B.
        let left = |s: &mut [f64], ld: usize, ncols: usize, c0: usize| {
            let mut c0 = c0;
            #[cfg(target_arch = "x86_64")]
            if AVX2 && three && k + 4 <= ld && ncols > c0 {
                // SAFETY: AVX2 is present (AVX2 is set only by `hqr_avx2`, which runs
                // after the feature check); the bounds are checked inside.
                c0 = unsafe { left3_avx2(&mut s[..ncols * ld], ld, c0, k, [v2, v3], [t1, t2, t3]) };
            }
            for col in s[c0 * ld..ncols * ld].chunks_exact_mut(ld) {
                if three {
                    let x = &mut col[k..k + 3];
                    let sum = x[0] + v2 * x[1] + v3 * x[2];
                    x[0] -= sum * t1;
                    x[1] -= sum * t2;
                    x[2] -= sum * t3;
                } else {
                    let x = &mut col[k..k + 2];
                    let sum = x[0] + v2 * x[1];
                    x[0] -= sum * t1;
                    x[1] -= sum * t2;
                }
            }
        };
        left(hs, n, to, from);
        left(bs, n, m, 0);
        // Right: columns k, k+1, (k+2) of H rows 0..=last; columns of C.
        let right = |s: &mut [f64], ld: usize, r0: usize, nrows: usize| {
            let (c0, rest) = s[k * ld..].split_at_mut(ld);
            let (c1, rest) = rest.split_at_mut(ld);
            let (c0, c1) = (&mut c0[r0..nrows], &mut c1[r0..nrows]);
            if three {
                let c2 = &mut rest[r0..nrows];
                let mut done = 0;
                #[cfg(target_arch = "x86_64")]
                if AVX2 {
                    // SAFETY: AVX2 is present (as for the left update); the three
                    // columns are equally long and disjoint.
                    done = unsafe {
                        right3_avx2([&mut *c0, &mut *c1, &mut *c2], [v2, v3], [t1, t2, t3])
                    };
                }
                let (c0, c1, c2) = (&mut c0[done..], &mut c1[done..], &mut c2[done..]);
                for ((x0, x1), x2) in c0.iter_mut().zip(c1.iter_mut()).zip(c2.iter_mut()) {
                    let sum = *x0 + v2 * *x1 + v3 * *x2;
                    *x0 -= sum * t1;
                    *x1 -= sum * t2;
                    *x2 -= sum * t3;
                }
            } else {
                for (x0, x1) in c0.iter_mut().zip(c1.iter_mut()) {
                    let sum = *x0 + v2 * *x1;
                    *x0 -= sum * t1;
                    *x1 -= sum * t2;
                }
            }
        };
        right(hs, n, first, last + 1);
        right(cs, p, 0, p);
    }
    // Rotation on rows/columns (i, i+1) after a 2×2 block is standardized.
    let rot = |hs: &mut [f64], bs: &mut [f64], cs: &mut [f64], i: usize, cc: f64, sn: f64| {
        for j in i + 2..n {
            let (x, y) = (hs[idx(i, j)], hs[idx(i + 1, j)]);
            hs[idx(i, j)] = cc * x + sn * y;
            hs[idx(i + 1, j)] = cc * y - sn * x;
        }
        for r in 0..i {
            let (x, y) = (hs[idx(r, i)], hs[idx(r, i + 1)]);
            hs[idx(r, i)] = cc * x + sn * y;
            hs[idx(r, i + 1)] = cc * y - sn * x;
        }
        for j in 0..m {
            let (x, y) = (bs[i + j * n], bs[i + 1 + j * n]);
            bs[i + j * n] = cc * x + sn * y;
            bs[i + 1 + j * n] = cc * y - sn * x;
        }
        for r in 0..p {
            let (x, y) = (cs[r + i * p], cs[r + (i + 1) * p]);
            cs[r + i * p] = cc * x + sn * y;
            cs[r + (i + 1) * p] = cc * y - sn * x;
        }
    };
    for j in 0..n.saturating_sub(3) {
        hs[idx(j + 2, j)] = 0.0;
        hs[idx(j + 3, j)] = 0.0;
    }
    if n >= 3 {
        hs[idx(n - 1, n - 3)] = 0.0;
    }
    // Active block rows/columns l..=i (0-based).
    let mut i = n as isize - 1;
    while i >= 0 {
        let iu = i as usize;
        let mut l = 0usize;
        let mut converged = false;
        for _its in 0..=itmax {
            // A single small subdiagonal element.
            let mut k = iu;
            while k > l {
                let hkk1 = hs[idx(k, k - 1)].abs();
                if hkk1 <= smlnum {
                    break;
                }
                let mut tst = hs[idx(k - 1, k - 1)].abs() + hs[idx(k, k)].abs();
                if tst == 0.0 {
                    if k >= 2 {
                        tst += hs[idx(k - 1, k - 2)].abs();
                    }
                    if k + 1 < n {
                        tst += hs[idx(k + 1, k)].abs();
                    }
                }
                if hkk1 <= ulp * tst {
                    let hk1k = hs[idx(k - 1, k)].abs();
                    let ab = hkk1.max(hk1k);
                    let ba = hkk1.min(hk1k);
                    let dkk = (hs[idx(k - 1, k - 1)] - hs[idx(k, k)]).abs();
                    let aa = hs[idx(k, k)].abs().max(dkk);
                    let bb = hs[idx(k, k)].abs().min(dkk);
                    let s = aa + ab;
                    if ba * (ab / s) <= smlnum.max(ulp * (bb * (aa / s))) {
                        break;
                    }
                }
                k -= 1;
            }
            l = k;
            if l > 0 {
                hs[idx(l, l - 1)] = 0.0;
            }
            if l + 1 >= iu {
                converged = true;
                break;
            }
            kdefl += 1;
            // Shifts.
            let (mut h11, mut h12, mut h21, mut h22);
            if kdefl.is_multiple_of(20) {
                let s = hs[idx(iu, iu - 1)].abs() + hs[idx(iu - 1, iu - 2)].abs();
                h11 = 0.75 * s + hs[idx(iu, iu)];
                h12 = -0.4375 * s;
                h21 = s;
                h22 = h11;
            } else if kdefl.is_multiple_of(10) {
                let s = hs[idx(l + 1, l)].abs() + hs[idx(l + 2, l + 1)].abs();
                h11 = 0.75 * s + hs[idx(l, l)];
                h12 = -0.4375 * s;
                h21 = s;
                h22 = h11;
            } else {
                h11 = hs[idx(iu - 1, iu - 1)];
                h21 = hs[idx(iu, iu - 1)];
                h12 = hs[idx(iu - 1, iu)];
                h22 = hs[idx(iu, iu)];
            }
            let s = h11.abs() + h12.abs() + h21.abs() + h22.abs();
            let (rt1r, rt1i, rt2r, rt2i);
            if s == 0.0 {
                (rt1r, rt1i, rt2r, rt2i) = (0.0, 0.0, 0.0, 0.0);
            } else {
                h11 /= s;
                h21 /= s;
                h12 /= s;
                h22 /= s;
                let tr = 0.5 * (h11 + h22);
                let det = (h11 - tr) * (h22 - tr) - h12 * h21;
                let rtdisc = det.abs().sqrt();
                if det >= 0.0 {
                    rt1r = tr * s;
                    rt2r = rt1r;
                    rt1i = rtdisc * s;
                    rt2i = -rt1i;
                } else {
                    let (a1, a2) = (tr + rtdisc, tr - rtdisc);
                    let r = if (a1 - h22).abs() <= (a2 - h22).abs() {
                        a1 * s
                    } else {
                        a2 * s
                    };
                    rt1r = r;
                    rt2r = r;
                    rt1i = 0.0;
                    rt2i = 0.0;
                }
            }
            // Two consecutive small subdiagonal elements.
            let mut mm = iu - 2;
            let mut v = [0.0f64; 3];
            loop {
                let h21s0 = hs[idx(mm + 1, mm)];
                let hmm = hs[idx(mm, mm)];
                let s = (hmm - rt2r).abs() + rt2i.abs() + h21s0.abs();
                let h21s = h21s0 / s;
                v[0] = h21s * hs[idx(mm, mm + 1)] + (hmm - rt1r) * ((hmm - rt2r) / s)
                    - rt1i * (rt2i / s);
                v[1] = h21s * (hmm + hs[idx(mm + 1, mm + 1)] - rt1r - rt2r);
                v[2] = h21s * hs[idx(mm + 2, mm + 1)];
                let s = v[0].abs() + v[1].abs() + v[2].abs();
                v[0] /= s;
                v[1] /= s;
                v[2] /= s;
                if mm == l {
                    break;
                }
                let h00 = hs[idx(mm, mm - 1)].abs() * (v[1].abs() + v[2].abs());
                let h01 = ulp
                    * v[0].abs()
                    * (hs[idx(mm - 1, mm - 1)].abs() + hmm.abs() + hs[idx(mm + 1, mm + 1)].abs());
                if h00 <= h01 {
                    break;
                }
                mm -= 1;
            }
            // Double-shift QR step: bulge chase from mm to iu.
            for k in mm..iu {
                let nr = (iu - k + 1).min(3);
                let x: [f64; 3] = if k > mm {
                    [
                        hs[idx(k, k - 1)],
                        hs[idx(k + 1, k - 1)],
                        if nr == 3 { hs[idx(k + 2, k - 1)] } else { 0.0 },
                    ]
                } else {
                    v
                };
                let (beta, vv, t1) = larfg(&x[..nr]);
                if k > mm {
                    hs[idx(k, k - 1)] = beta;
                    hs[idx(k + 1, k - 1)] = 0.0;
                    if k + 2 <= iu {
                        hs[idx(k + 2, k - 1)] = 0.0;
                    }
                } else if mm > l {
                    hs[idx(k, k - 1)] *= 1.0 - t1;
                }
                let last = (k + 3).min(iu);
                // With T wanted, whole rows and columns; else the active block only.
                let (cols, rows) = if want_t {
                    ((k, n), (0, last))
                } else {
                    ((k, iu + 1), (l, last))
                };
                reflect::<AVX2>(hs, bs, cs, (n, m, p), k, vv, t1, nr == 3, cols, rows);
            }
        }
        if !converged {
            return false;
        }
        if l == iu {
            eig.push(C64::new(hs[idx(iu, iu)], 0.0));
        }
        if l + 1 == iu {
            // A 2×2 block has split off: standard form.
            let (a, b2, c2, d) = (
                hs[idx(iu - 1, iu - 1)],
                hs[idx(iu - 1, iu)],
                hs[idx(iu, iu - 1)],
                hs[idx(iu, iu)],
            );
            let (a, b2, c2, d, cc, sn) = lanv2(a, b2, c2, d);
            hs[idx(iu - 1, iu - 1)] = a;
            hs[idx(iu - 1, iu)] = b2;
            hs[idx(iu, iu - 1)] = c2;
            hs[idx(iu, iu)] = d;
            if c2 == 0.0 {
                eig.push(C64::new(a, 0.0));
                eig.push(C64::new(d, 0.0));
            } else {
                let im = b2.abs().sqrt() * c2.abs().sqrt();
                eig.push(C64::new(a, im));
                eig.push(C64::new(d, -im));
            }
            if want_t {
                rot(hs, bs, cs, iu - 1, cc, sn);
            }
        }
        kdefl = 0;
        i = l as isize - 1;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 build of the QR sweep (its reflector updates four columns or rows at
    /// a time) and the portable one give the same bits (no fused operations in
    /// either), with the Schur form and carries and without; sizes where the column
    /// count is and is not a multiple of four, B with fewer and with more than four
    /// columns.
    #[test]
    fn simd_and_portable_qr_sweeps_agree_bit_for_bit() {
        for (seed, n, m, p) in [
            (17, 40, 3, 4),
            (18, 97, 9, 2),
            (19, 5, 1, 1),
            (20, 143, 6, 7),
        ] {
            simd_and_portable_agree(seed, n, m, p);
        }
    }

    fn simd_and_portable_agree(seed: u64, n: usize, m: usize, p: usize) {
        let sys = crate::linalg::lti::Lti::random_for_tests(seed, n, m, p, false);
        let (mut h, mut b, mut c) = (sys.a.clone(), sys.b.clone(), sys.c.clone());
        hessenberg(&mut h, &mut b, &mut c);
        let bits = |m: &DMatrix<f64>| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for want_t in [true, false] {
            let run = |simd: bool| {
                let (mut h, mut b, mut c) = (h.clone(), b.clone(), c.clone());
                let mut eig = Vec::new();
                let ok = if simd {
                    // SAFETY: only called after the feature check below.
                    unsafe { hqr_avx2(&mut h, &mut b, &mut c, want_t, &mut eig) }
                } else {
                    hqr_impl::<false>(&mut h, &mut b, &mut c, want_t, &mut eig)
                };
                assert!(ok);
                (bits(&h), bits(&b), bits(&c), eig)
            };
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                let (p, s) = (run(false), run(true));
                assert_eq!(
                    (&p.0, &p.1, &p.2),
                    (&s.0, &s.1, &s.2),
                    "n = {n}, want_t = {want_t}"
                );
                let eb = |e: &[C64]| {
                    e.iter()
                        .map(|z| (z.re.to_bits(), z.im.to_bits()))
                        .collect::<Vec<_>>()
                };
                assert_eq!(eb(&p.3), eb(&s.3), "want_t = {want_t}");
            }
        }
    }
}
