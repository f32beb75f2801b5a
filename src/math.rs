//! Small dense-algebra helpers shared by the dynamics and analysis code.

use nalgebra::{DMatrix, Matrix3, Vector3};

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

/// Eigenvalues of a real square matrix (faer's Hessenberg QR, which bounds its
/// iterations; nalgebra's `complex_eigenvalues` can iterate forever). `None` when the
/// iteration does not converge.
pub fn eigenvalues(a: &DMatrix<f64>) -> Option<Vec<nalgebra::Complex<f64>>> {
    let n = a.nrows();
    if n == 0 {
        return Some(Vec::new());
    }
    let m = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
    let ev = m.eigenvalues().ok()?;
    Some(
        ev.iter()
            .map(|z| nalgebra::Complex::new(z.re, z.im))
            .collect(),
    )
}
