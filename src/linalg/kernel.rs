//! Frequency-response kernel of a state-space system via its real Schur form: A is
//! reduced once to A = Q T Qᵀ, block by block of its strongly connected components
//! ([`super::realschur::schur`]); each frequency is then a quasi-triangular
//! back-substitution, O(n²) per input channel, exact for defective matrices
//! (rigid-body double integrators).

use nalgebra::DMatrix;

use super::lti::Lti;
use super::C64;

/// Frequency-response kernel of a state-space system via real Schur form.
#[derive(Debug, Clone)]
pub struct Kernel {
    pub(crate) t: DMatrix<f64>,
    pub(crate) bt: DMatrix<f64>,
    pub(crate) ct: DMatrix<f64>,
    pub(crate) d: DMatrix<f64>,
    /// Start index of each diagonal block and its size (1 or 2).
    pub(crate) blocks: Vec<(usize, usize)>,
}

impl Kernel {
    /// The kernel of `sys`; `None` if the Schur iteration does not converge or the data are not finite.
    pub fn new(sys: &Lti) -> Option<Kernel> {
        let n = sys.n_states();
        let (t, bt, ct) = super::realschur::schur(&sys.a, &sys.b, &sys.c)?;
        let mut blocks = Vec::new();
        let mut i = 0;
        while i < n {
            if i + 1 < n && t[(i + 1, i)] != 0.0 {
                if i + 2 < n && t[(i + 2, i + 1)] != 0.0 {
                    return None; // not quasi-triangular
                }
                blocks.push((i, 2));
                i += 2;
            } else {
                blocks.push((i, 1));
                i += 1;
            }
        }
        Some(Kernel {
            bt,
            ct,
            t,
            d: sys.d.clone(),
            blocks,
        })
    }

    /// The kernel of the same system with outputs `left`·y and inputs u = `right`·v:
    /// C → left C, B → B right, D → left D right (the Schur form is shared).
    pub fn with_io(&self, left: &DMatrix<f64>, right: &DMatrix<f64>) -> Kernel {
        Kernel {
            t: self.t.clone(),
            bt: &self.bt * right,
            ct: left * &self.ct,
            d: left * &self.d * right,
            blocks: self.blocks.clone(),
        }
    }

    /// Eigenvalues from the diagonal blocks of T.
    pub fn poles(&self) -> Vec<C64> {
        let mut out = Vec::new();
        for &(i, s) in &self.blocks {
            if s == 1 {
                out.push(C64::new(self.t[(i, i)], 0.0));
            } else {
                let (a, b, c, d) = (
                    self.t[(i, i)],
                    self.t[(i, i + 1)],
                    self.t[(i + 1, i)],
                    self.t[(i + 1, i + 1)],
                );
                let tr = 0.5 * (a + d);
                let det = a * d - b * c;
                let disc = C64::new(tr * tr - det, 0.0).sqrt();
                out.push(tr + disc);
                out.push(tr - disc);
            }
        }
        out
    }

    /// Rows `rows` of H(jω), by the transposed (row) solve Y (jωI − T) = C̃_rows:
    /// O(n² · rows) instead of O(n² · inputs).
    pub fn eval_rows(&self, w: f64, rows: &[usize]) -> Option<DMatrix<C64>> {
        if rows.len() >= self.bt.ncols() {
            let h = self.eval(w)?;
            return Some(DMatrix::from_fn(rows.len(), self.bt.ncols(), |i, j| {
                h[(rows[i], j)]
            }));
        }
        self.eval_by_rows(w, rows)
    }

    /// [`Kernel::eval_rows`] by the transposed (row) solve whatever the row count: its
    /// dot products are vectorized, which beats the column solve for a few more rows
    /// than inputs.
    pub fn eval_by_rows(&self, w: f64, rows: &[usize]) -> Option<DMatrix<C64>> {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                return unsafe { self.eval_rows_fma(w, rows) };
            }
        }
        self.eval_rows_impl(w, rows)
    }

    /// [`Kernel::eval_rows`] compiled for AVX2 + FMA (the same bits: the dot products
    /// are explicit fused multiply-adds either way).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn eval_rows_fma(&self, w: f64, rows: &[usize]) -> Option<DMatrix<C64>> {
        self.eval_rows_impl(w, rows)
    }

    #[inline(always)]
    fn eval_rows_impl(&self, w: f64, rows: &[usize]) -> Option<DMatrix<C64>> {
        let n = self.t.nrows();
        let m = self.bt.ncols();
        let p = rows.len();
        let jw = C64::new(0.0, w);
        // Y by rows, real and imaginary parts apart (yr[r·n + i]): the sum over T's
        // column above each block is then two dot products of contiguous slices.
        let ts = self.t.as_slice();
        let mut yr = vec![0.0; n * p];
        let mut yi = vec![0.0; n * p];
        for &(j, s) in &self.blocks {
            for jj in j..j + s {
                let tcol = &ts[jj * n..jj * n + j];
                for (r, &row) in rows.iter().enumerate() {
                    let o = r * n;
                    let (sr, si) = crate::linalg::dot4_pair(tcol, &yr[o..o + j], &yi[o..o + j]);
                    yr[o + jj] = self.ct[(row, jj)] + sr;
                    yi[o + jj] = si;
                }
            }
            let y = |yr: &[f64], yi: &[f64], i: usize| C64::new(yr[i], yi[i]);
            if s == 1 {
                let piv = jw - self.t[(j, j)];
                if crate::linalg::is_zero(piv) {
                    return None;
                }
                let inv = piv.inv();
                for r in 0..p {
                    let z = y(&yr, &yi, r * n + j) * inv;
                    (yr[r * n + j], yi[r * n + j]) = (z.re, z.im);
                }
            } else {
                // [y0 y1] [[jw − a, −b], [−c, jw − d]] = [r0 r1]
                let (a, b, c, d) = (
                    self.t[(j, j)],
                    self.t[(j, j + 1)],
                    self.t[(j + 1, j)],
                    self.t[(j + 1, j + 1)],
                );
                let (m00, m01, m10, m11) = (jw - a, C64::new(-b, 0.0), C64::new(-c, 0.0), jw - d);
                let det = m00 * m11 - m01 * m10;
                if crate::linalg::is_zero(det) {
                    return None;
                }
                let inv = det.inv();
                for r in 0..p {
                    let (i0, i1) = (r * n + j, r * n + j + 1);
                    let (r0, r1) = (y(&yr, &yi, i0), y(&yr, &yi, i1));
                    let z0 = (r0 * m11 - r1 * m10) * inv;
                    let z1 = (r1 * m00 - r0 * m01) * inv;
                    (yr[i0], yi[i0]) = (z0.re, z0.im);
                    (yr[i1], yi[i1]) = (z1.re, z1.im);
                }
            }
        }
        let mut h = DMatrix::from_fn(p, m, |r, c| C64::new(self.d[(rows[r], c)], 0.0));
        for k in 0..n {
            for c in 0..m {
                let b = self.bt[(k, c)];
                if b != 0.0 {
                    for r in 0..p {
                        h[(r, c)] += C64::new(yr[r * n + k], yi[r * n + k]) * b;
                    }
                }
            }
        }
        Some(h)
    }

    /// H(jω) = C (jωI − A)⁻¹ B + D.
    pub fn eval(&self, w: f64) -> Option<DMatrix<C64>> {
        let n = self.t.nrows();
        let m = self.bt.ncols();
        let jw = C64::new(0.0, w);
        // X row-major n × m.
        let mut x = vec![C64::new(0.0, 0.0); n * m];
        for &(i, s) in self.blocks.iter().rev() {
            // rhs_r = bt[r] + Σ_{k ≥ i+s} T[r,k] X[k]
            let mut r0 = vec![C64::new(0.0, 0.0); m];
            let mut r1 = vec![C64::new(0.0, 0.0); m];
            for c in 0..m {
                r0[c] = C64::new(self.bt[(i, c)], 0.0);
                if s == 2 {
                    r1[c] = C64::new(self.bt[(i + 1, c)], 0.0);
                }
            }
            for k in (i + s)..n {
                let t0 = self.t[(i, k)];
                let t1 = if s == 2 { self.t[(i + 1, k)] } else { 0.0 };
                let xk = &x[k * m..(k + 1) * m];
                for c in 0..m {
                    r0[c] += xk[c] * t0;
                    if s == 2 {
                        r1[c] += xk[c] * t1;
                    }
                }
            }
            if s == 1 {
                let piv = jw - self.t[(i, i)];
                if crate::linalg::is_zero(piv) {
                    return None;
                }
                let inv = piv.inv();
                for c in 0..m {
                    x[i * m + c] = r0[c] * inv;
                }
            } else {
                // [jw − a, −b; −c, jw − d] [x0; x1] = [r0; r1]
                let (a, b, cc, d) = (
                    self.t[(i, i)],
                    self.t[(i, i + 1)],
                    self.t[(i + 1, i)],
                    self.t[(i + 1, i + 1)],
                );
                let m00 = jw - a;
                let m01 = C64::new(-b, 0.0);
                let m10 = C64::new(-cc, 0.0);
                let m11 = jw - d;
                let det = m00 * m11 - m01 * m10;
                if crate::linalg::is_zero(det) {
                    return None;
                }
                let inv = det.inv();
                for c in 0..m {
                    x[i * m + c] = (m11 * r0[c] - m01 * r1[c]) * inv;
                    x[(i + 1) * m + c] = (m00 * r1[c] - m10 * r0[c]) * inv;
                }
            }
        }
        let p = self.ct.nrows();
        let mut h = DMatrix::from_fn(p, m, |r, c| C64::new(self.d[(r, c)], 0.0));
        for r in 0..p {
            for k in 0..n {
                let ck = self.ct[(r, k)];
                if ck != 0.0 {
                    let xk = &x[k * m..(k + 1) * m];
                    for c in 0..m {
                        h[(r, c)] += xk[c] * ck;
                    }
                }
            }
        }
        Some(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 + FMA build of the Schur kernel's row solve and the portable one give
    /// the same bits (explicit fused multiply-adds either way).
    #[test]
    fn simd_and_portable_row_solves_agree_bit_for_bit() {
        let sys = Lti::random_for_tests(11, 37, 6, 4, true);
        let k = Kernel::new(&sys).unwrap();
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            for w in [0.01, 0.9, 7.0, 60.0] {
                let portable = k.eval_rows_impl(w, &[3, 0, 2]).unwrap();
                // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                let simd = unsafe { k.eval_rows_fma(w, &[3, 0, 2]) }.unwrap();
                for (x, y) in simd.iter().zip(portable.iter()) {
                    assert_eq!(
                        (x.re.to_bits(), x.im.to_bits()),
                        (y.re.to_bits(), y.im.to_bits())
                    );
                }
            }
        }
    }
}
