//! Time integration: fixed-step classical Runge–Kutta 4 and adaptive Dormand–Prince
//! 5(4) with error control, both reporting on a requested time grid (steps are cut to
//! land on every output time). Work buffers are allocated once per run; the inner loop
//! allocates nothing.

/// Why a right-hand side could not be evaluated.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RhsError {
    /// The nonlinear plant's evaluation failed.
    #[error(transparent)]
    Plant(#[from] crate::dynamics::nonlinear::EvalError),
    /// The system of a time-varying run's knot could not be built (the run's own error
    /// says why).
    #[error("the system at the knot at flight time {t_s} s could not be built")]
    Knot {
        /// The knot's flight time, s.
        t_s: f64,
    },
}

/// A right-hand side ẋ = f(t, x).
pub trait Rhs {
    /// Dimension of the state.
    fn dim(&self) -> usize;
    /// Writes f(t, x) into `dx`. An error stops the integration (e.g. a singular mass
    /// matrix or a non-physical state).
    fn eval(&mut self, t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), RhsError>;
    /// Called with the initial state and after every accepted step, in time order
    /// (delay lines record their history here; rejected trial stages never reach it).
    fn accepted(&mut self, _t: f64, _x: &[f64]) {}
}

/// Most steps one integration takes: a run that needs more is stiff or mis-set, and is
/// stopped with an error rather than left to run for days.
pub const MAX_STEPS: u64 = 100_000_000;

#[derive(Debug, thiserror::Error)]
/// Why an integration stopped.
pub enum IntegrateError {
    #[error("invalid integration setting: {0}")]
    /// A bad setting (step, tolerance, grid).
    Setting(String),
    /// The right-hand side failed.
    #[error("right-hand side failed at t = {t} s: {why}")]
    Rhs {
        /// Time of the failing evaluation, s.
        t: f64,
        /// Why.
        why: RhsError,
    },
    #[error("state became non-finite at t = {0} s")]
    /// The state became NaN or infinite at this time (s).
    NonFinite(f64),
    #[error("more than {MAX_STEPS} steps (accepted and rejected) by t = {0} s: the dynamics are too stiff for this integrator and duration")]
    /// The adaptive integrator exceeded [`MAX_STEPS`] by this time (s).
    TooManySteps(f64),
    #[error("step size underflow at t = {0} s (stiff or singular dynamics)")]
    /// The adaptive step fell below its floor at this time (s).
    StepUnderflow(f64),
}

/// Statistics of a run.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stats {
    /// Accepted steps.
    pub steps: usize,
    /// Rejected steps (adaptive only).
    pub rejected: usize,
    /// Right-hand-side evaluations.
    pub evaluations: usize,
}

fn check_grid(grid: &[f64]) -> Result<(), IntegrateError> {
    if grid.is_empty() {
        return Err(IntegrateError::Setting("the output grid is empty".into()));
    }
    if grid.iter().any(|t| !t.is_finite()) {
        return Err(IntegrateError::Setting(
            "output times must be finite".into(),
        ));
    }
    if grid.windows(2).any(|w| w[1] <= w[0]) {
        return Err(IntegrateError::Setting(
            "output times must increase strictly".into(),
        ));
    }
    Ok(())
}

fn call<R: Rhs>(
    rhs: &mut R,
    t: f64,
    x: &[f64],
    dx: &mut [f64],
    st: &mut Stats,
) -> Result<(), IntegrateError> {
    st.evaluations += 1;
    rhs.eval(t, x, dx)
        .map_err(|why| IntegrateError::Rhs { t, why })
}

/// Classical RK4 with steps of at most `dt`, cut to land on every grid time.
/// `out(t, x)` is called at each grid time (the first is the initial state).
pub fn rk4<R: Rhs, F: FnMut(f64, &[f64])>(
    rhs: &mut R,
    x0: &[f64],
    grid: &[f64],
    dt: f64,
    mut out: F,
) -> Result<Stats, IntegrateError> {
    check_grid(grid)?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(IntegrateError::Setting(format!(
            "dt must be positive and finite, got {dt}"
        )));
    }
    let n = rhs.dim();
    let mut x = x0.to_vec();
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) = (
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
    );
    let mut st = Stats::default();
    let mut t = grid[0];
    rhs.accepted(t, &x);
    out(t, &x);
    for &t_out in &grid[1..] {
        while t < t_out {
            let h = dt.min(t_out - t);
            // A sliver left by rounding joins this step (no near-zero steps).
            let h = if t_out - (t + h) < 1e-7 * dt {
                t_out - t
            } else {
                h
            };
            call(rhs, t, &x, &mut k1, &mut st)?;
            for i in 0..n {
                tmp[i] = x[i] + 0.5 * h * k1[i];
            }
            call(rhs, t + 0.5 * h, &tmp, &mut k2, &mut st)?;
            for i in 0..n {
                tmp[i] = x[i] + 0.5 * h * k2[i];
            }
            call(rhs, t + 0.5 * h, &tmp, &mut k3, &mut st)?;
            for i in 0..n {
                tmp[i] = x[i] + h * k3[i];
            }
            call(rhs, t + h, &tmp, &mut k4, &mut st)?;
            for i in 0..n {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            if x.iter().any(|v| !v.is_finite()) {
                return Err(IntegrateError::NonFinite(t + h));
            }
            t = if (t_out - (t + h)).abs() < 1e-7 * dt {
                t_out
            } else {
                t + h
            };
            st.steps += 1;
            rhs.accepted(t, &x);
        }
        out(t_out, &x);
    }
    Ok(st)
}

/// Tolerances and limits of the adaptive integrator.
#[derive(Debug, Clone, Copy)]
pub struct Tolerance {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Initial step (0: chosen automatically).
    pub h0: f64,
    /// Largest step (0: unlimited).
    pub h_max: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance {
            rtol: 1e-8,
            atol: 1e-10,
            h0: 0.0,
            h_max: 0.0,
        }
    }
}

// Dormand–Prince 5(4) coefficients.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Error coefficients: fifth- minus fourth-order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Adaptive Dormand–Prince 5(4) (FSAL, local extrapolation) with the error norm
/// ‖e_i / (atol + rtol·max(|x_i|, |x_new,i|))‖_rms ≤ 1; steps are cut to land on
/// every grid time.
pub fn dopri5<R: Rhs, F: FnMut(f64, &[f64])>(
    rhs: &mut R,
    x0: &[f64],
    grid: &[f64],
    tol: Tolerance,
    mut out: F,
) -> Result<Stats, IntegrateError> {
    check_grid(grid)?;
    if !(tol.rtol > 0.0 && tol.atol > 0.0 && tol.rtol.is_finite() && tol.atol.is_finite()) {
        return Err(IntegrateError::Setting(
            "rtol and atol must be positive".into(),
        ));
    }
    let n = rhs.dim();
    let mut x = x0.to_vec();
    let mut k: Vec<Vec<f64>> = (0..7).map(|_| vec![0.0; n]).collect();
    let mut tmp = vec![0.0; n];
    let mut xn = vec![0.0; n];
    let mut st = Stats::default();
    let mut t = grid[0];
    rhs.accepted(t, &x);
    out(t, &x);
    let span = grid[grid.len() - 1] - grid[0];
    call(rhs, t, &x, &mut k[0], &mut st)?;
    let mut h = if tol.h0 > 0.0 {
        tol.h0
    } else {
        // Hairer's starting step estimate (simplified).
        let sc = |i: usize, v: &[f64]| tol.atol + tol.rtol * v[i].abs();
        let d0 = ((0..n).map(|i| (x[i] / sc(i, &x)).powi(2)).sum::<f64>() / n.max(1) as f64).sqrt();
        let d1 =
            ((0..n).map(|i| (k[0][i] / sc(i, &x)).powi(2)).sum::<f64>() / n.max(1) as f64).sqrt();
        if d0 < 1e-5 || d1 < 1e-5 {
            1e-6 * span.max(1e-300)
        } else {
            0.01 * d0 / d1
        }
    };
    if tol.h_max > 0.0 {
        h = h.min(tol.h_max);
    }
    for &t_out in &grid[1..] {
        while t < t_out {
            let mut last = false;
            let mut hh = h;
            // Merge a sliver left by rounding into this step rather than taking it alone.
            if t + hh * (1.0 + 1e-7) >= t_out {
                hh = t_out - t;
                last = true;
            }
            if hh <= 1e-14 * t.abs().max(span) {
                return Err(IntegrateError::StepUnderflow(t));
            }
            if (st.steps + st.rejected) as u64 >= MAX_STEPS {
                return Err(IntegrateError::TooManySteps(t));
            }
            let stage = |x: &[f64], k: &[Vec<f64>], coef: &[(usize, f64)], tmp: &mut [f64]| {
                for i in 0..n {
                    let mut s = x[i];
                    for (j, a) in coef {
                        s += hh * a * k[*j][i];
                    }
                    tmp[i] = s;
                }
            };
            stage(&x, &k, &[(0, A21)], &mut tmp);
            call(rhs, t + C2 * hh, &tmp, &mut k[1], &mut st)?;
            stage(&x, &k, &[(0, A31), (1, A32)], &mut tmp);
            call(rhs, t + C3 * hh, &tmp, &mut k[2], &mut st)?;
            stage(&x, &k, &[(0, A41), (1, A42), (2, A43)], &mut tmp);
            call(rhs, t + C4 * hh, &tmp, &mut k[3], &mut st)?;
            stage(&x, &k, &[(0, A51), (1, A52), (2, A53), (3, A54)], &mut tmp);
            call(rhs, t + C5 * hh, &tmp, &mut k[4], &mut st)?;
            stage(
                &x,
                &k,
                &[(0, A61), (1, A62), (2, A63), (3, A64), (4, A65)],
                &mut tmp,
            );
            call(rhs, t + hh, &tmp, &mut k[5], &mut st)?;
            stage(
                &x,
                &k,
                &[(0, B1), (2, B3), (3, B4), (4, B5), (5, B6)],
                &mut xn,
            );
            call(rhs, t + hh, &xn, &mut k[6], &mut st)?;
            let mut err = 0.0;
            for i in 0..n {
                let e = hh
                    * (E1 * k[0][i]
                        + E3 * k[2][i]
                        + E4 * k[3][i]
                        + E5 * k[4][i]
                        + E6 * k[5][i]
                        + E7 * k[6][i]);
                let sc = tol.atol + tol.rtol * x[i].abs().max(xn[i].abs());
                err += (e / sc).powi(2);
            }
            let err = (err / n.max(1) as f64).sqrt();
            if !err.is_finite() {
                return Err(IntegrateError::NonFinite(t + hh));
            }
            let fac = (0.9 * err.max(1e-10).powf(-0.2)).clamp(0.2, 5.0);
            if err <= 1.0 {
                t = if last { t_out } else { t + hh };
                x.copy_from_slice(&xn);
                let (a, b) = k.split_at_mut(6);
                a[0].copy_from_slice(&b[0]); // FSAL
                st.steps += 1;
                rhs.accepted(t, &x);
                if !last {
                    h = hh * fac;
                }
            } else {
                st.rejected += 1;
                h = hh * fac.min(1.0);
            }
            if tol.h_max > 0.0 {
                h = h.min(tol.h_max);
            }
        }
        out(t_out, &x);
    }
    Ok(st)
}
