//! Operations on a real Schur form T = Qᵀ A Q kept together with the transformed
//! inputs Bᵗ = Qᵀ B and outputs Cᵗ = C Q: standardizing 2×2 blocks (LAPACK `dlanv2`)
//! and swapping adjacent diagonal blocks by orthogonal similarity (LAPACK `dlaexc`).
//! Q itself is never formed: every rotation or reflection is applied to T, to the rows
//! of Bᵗ and to the columns of Cᵗ.

use nalgebra::DMatrix;

/// A real Schur form with its transformed inputs and outputs.
pub struct SchurParts<'a> {
    pub t: &'a mut DMatrix<f64>,
    pub bt: &'a mut DMatrix<f64>,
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
        let n = self.n();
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
        match (n1, n2) {
            (1, 2) => {
                // Reflector taking (1, x11, x12) to a multiple of e3.
                let (u, tau) = householder_last([1.0, x[0][0], x[0][1]]);
                let t11 = self.t[(j1, j1)];
                apply_left(&mut dm, 0, &u, tau);
                apply_right(&mut dm, 0, &u, tau);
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
                apply_left(&mut dm, 0, &u, tau);
                apply_right(&mut dm, 0, &u, tau);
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
                apply_left(&mut dm, 0, &u1, tau1);
                apply_right(&mut dm, 0, &u1, tau1);
                apply_left(&mut dm, 1, &u2, tau2);
                apply_right(&mut dm, 1, &u2, tau2);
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
        let _ = n;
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
        if !(best > f64::EPSILON * scale * 1e-3) {
            return None;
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
