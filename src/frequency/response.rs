//! Frequency response of a descriptor model, G(jω) = C (jωE − A)⁻¹ B + D, by a direct
//! complex LU solve per frequency. This is the reference kernel; faster kernels are
//! checked against it.

use nalgebra::{Complex, DMatrix};

use crate::dynamics::linear::LinearModel;

/// The complex scalar of a frequency response.
pub type C64 = Complex<f64>;

/// Errors of the frequency-domain analyses.
#[derive(Debug, thiserror::Error)]
pub enum FreqError {
    #[error("jωE − A is singular at ω = {0} rad/s (a pole on the imaginary axis)")]
    /// The descriptor matrix jωE − A is singular at this frequency (rad/s).
    Singular(f64),
    #[error("eigenvalue computation failed to converge")]
    /// The eigenvalue iteration did not converge.
    Eigen,
}

fn to_c(m: &DMatrix<f64>) -> DMatrix<C64> {
    m.map(|x| C64::new(x, 0.0))
}

/// G(jω) for arbitrary output rows `c`, `d` (ny × n, ny × m) of a descriptor triple.
pub fn descriptor_response(
    e: &DMatrix<f64>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
    omega_rad_s: f64,
) -> Result<DMatrix<C64>, FreqError> {
    let jw = C64::new(0.0, omega_rad_s);
    let lhs = to_c(e) * jw - to_c(a);
    let x = lhs
        .lu()
        .solve(&to_c(b))
        .ok_or(FreqError::Singular(omega_rad_s))?;
    Ok(to_c(c) * x + to_c(d))
}

/// G(jω) of the model's sensor outputs.
pub fn response(m: &LinearModel, omega_rad_s: f64) -> Result<DMatrix<C64>, FreqError> {
    descriptor_response(&m.e, &m.a, &m.b, &m.c, &m.d, omega_rad_s)
}

/// Response of chosen states (by index) to all inputs.
pub fn state_response(
    m: &LinearModel,
    states: &[usize],
    omega_rad_s: f64,
) -> Result<DMatrix<C64>, FreqError> {
    let n = m.n_states();
    let c = DMatrix::from_fn(
        states.len(),
        n,
        |i, j| if states[i] == j { 1.0 } else { 0.0 },
    );
    let d = DMatrix::zeros(states.len(), m.b.ncols());
    descriptor_response(&m.e, &m.a, &m.b, &c, &d, omega_rad_s)
}

/// Eigenvalues (poles) of the model, from the standard form E⁻¹A.
pub fn poles(m: &LinearModel) -> Result<Vec<C64>, crate::dynamics::linear::ModelError> {
    let ss = m.standard()?;
    let mut v: Vec<C64> = crate::linalg::eigenvalues(&ss.a)
        .ok_or_else(|| crate::dynamics::linear::ModelError::Eigen(m.vehicle.clone()))?;
    v.sort_by(|x, y| y.re.partial_cmp(&x.re).unwrap_or(std::cmp::Ordering::Equal));
    Ok(v)
}

/// Log-spaced grid of n points from f0 to f1 in Hz, returned in rad/s.
pub fn log_grid_rad_s(f0_hz: f64, f1_hz: f64, n: usize) -> Vec<f64> {
    let (l0, l1) = (f0_hz.ln(), f1_hz.ln());
    (0..n)
        .map(|i| {
            let t = if n > 1 {
                i as f64 / (n - 1) as f64
            } else {
                0.0
            };
            2.0 * std::f64::consts::PI * (l0 + t * (l1 - l0)).exp()
        })
        .collect()
}

/// What `flexmc show` prints about a vehicle at a flight condition: mass properties
/// about the integrated CM, thrust acceleration, warnings, the linear model's
/// channels and its open-loop poles.
pub struct PlantReport<'a> {
    /// The vehicle.
    pub vehicle: &'a crate::model::vehicle::Vehicle,
    /// The flight condition's name.
    pub condition: String,
    /// Thrust acceleration a_B at the condition, m/s² (body axes).
    pub thrust_accel_m_s2: nalgebra::Vector3<f64>,
    /// Its linear model.
    pub model: LinearModel,
    /// The model's poles, rad/s.
    pub poles: Vec<C64>,
}

/// The plant report of a vehicle at one flight condition.
pub fn plant_report<'a>(
    c: &crate::model::condition::Condition<'a>,
    opt: crate::dynamics::linear::LinearOptions,
) -> Result<PlantReport<'a>, crate::dynamics::linear::ModelError> {
    let model = crate::dynamics::linear::assemble(c, opt)?;
    let poles = poles(&model)?;
    Ok(PlantReport {
        vehicle: c.vehicle(),
        condition: c.name().to_string(),
        thrust_accel_m_s2: crate::dynamics::linear::thrust_accel(c),
        model,
        poles,
    })
}

impl std::fmt::Display for PlantReport<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.vehicle;
        writeln!(f, "vehicle  {}  ({})", v.name(), v.source)?;
        writeln!(f, "condition {}", self.condition)?;
        writeln!(f, "m_T      {:.6e} kg", v.m_total)?;
        let c = v.cm_struct;
        writeln!(
            f,
            "CM       [{:.6}, {:.6}, {:.6}] m (structural frame)",
            c.x, c.y, c.z
        )?;
        let j = v.j_total;
        writeln!(
            f,
            "J_T      diag [{:.6e}, {:.6e}, {:.6e}] kg m^2",
            j[(0, 0)],
            j[(1, 1)],
            j[(2, 2)]
        )?;
        let a = self.thrust_accel_m_s2;
        writeln!(f, "a_B      [{:.4}, {:.4}, {:.4}] m/s^2", a.x, a.y, a.z)?;
        for w in &v.warnings {
            writeln!(f, "warning: {w}")?;
        }
        let m = &self.model;
        writeln!(
            f,
            "linear model: {} states, {} inputs, {} outputs",
            m.n_states(),
            m.inputs.len(),
            m.outputs.len()
        )?;
        writeln!(
            f,
            "states:  {}",
            m.states
                .iter()
                .map(|s| s.name.as_str())
                .collect::<Vec<_>>()
                .join(" ")
        )?;
        writeln!(
            f,
            "inputs:  {}",
            m.inputs
                .iter()
                .map(|s| s.name.as_str())
                .collect::<Vec<_>>()
                .join(" ")
        )?;
        writeln!(
            f,
            "outputs: {}",
            m.outputs
                .iter()
                .map(|s| s.name.as_str())
                .collect::<Vec<_>>()
                .join(" ")
        )?;
        write!(f, "open-loop poles (rad/s):")?;
        for p in &self.poles {
            if p.im >= 0.0 {
                let wn = p.norm();
                let zeta = if wn > 0.0 { -p.re / wn } else { 0.0 };
                write!(
                    f,
                    "\n  {:>12.5} {:+12.5}j   |s| = {:9.4}  zeta = {:8.5}",
                    p.re, p.im, wn, zeta
                )?;
            }
        }
        Ok(())
    }
}
