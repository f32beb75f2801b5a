//! Analytic linear descriptor model E ẋ = A x + B u, y = C x + D u (paper eq. 49).
//!
//! Assembly works in two coordinate sets:
//! - the paper's *full* velocities ν = [v_B, ω_B, ω_G1..r, ρ̇_s1..n, η̇] (3-vectors for
//!   every effector and slosh mass), in which the generalized mass follows the momenta
//!   (12), (18), (20), (23), (29) block by block;
//! - the *reduced* coordinates used as states: each effector keeps only its hinge
//!   axes (ω_G = H δ̇; roll of a nozzle about its own axis is locked, not a free or
//!   arbitrarily stiff state) and each slosh mass only its two in-plane directions
//!   (ρ = P ξ, nothing along the thrust axis). With ν = T w the reduced equations are
//!   the Galerkin projection Tᵀ(M T ẇ − Q) = 0, which keeps the mass matrix symmetric.
//!
//! The translational velocity state is the trajectory-relative v_T (eq. 35):
//! v̇_B = v̇_T + a_B^× θ_B, so every row of M that multiplies v̇_B contributes
//! −M[:, v_B] a_B^× to the stiffness on θ_B (in the translation row this is the
//! m_T θ_B^× a_B term of eq. 44).
//!
//! At `exact` fidelity (the default; `[model] fidelity` in the vehicle file) the
//! accelerating frame also acts on displaced masses: −m_e a_B^× r_e^× on each hinge
//! and the ω rows per hinge rotation, and m_s a_B^× on the ω rows per slosh
//! displacement (see `generalized_forces`); `paper` is the paper's model exactly.
//!
//! State order (eq. 50, reduced): x = [θ_B, δ_1..r, ξ_1..n, η, v_T, ω_B, δ̇_1..r, ξ̇_1..n, η̇].

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::Serialize;

use crate::linalg::{add_block, add_block3, dyn3, skew, to_rows};
use crate::model::condition::Condition;
use crate::model::vehicle::{EffectorForce, Fidelity, SensorKind, Vehicle, VehicleError};

mod forces;
mod outputs;
use forces::generalized_forces;
use outputs::{channel_names, sensor_rows};

/// Errors of model assembly.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    /// The vehicle could not be built.
    Vehicle(#[from] VehicleError),
    #[error(
        "{0}: generalized mass matrix is not positive definite (check effector and slosh data)"
    )]
    /// The generalized mass matrix is not positive definite (names the vehicle).
    SingularMass(String),
    #[error("unknown channel '{name}' (known: {known})")]
    /// A channel name that the model does not have.
    UnknownChannel {
        /// The name asked for.
        name: String,
        /// The names there are, comma-separated.
        known: String,
    },
    #[error("{0}: the eigenvalue iteration did not converge")]
    /// The eigenvalue iteration did not converge (names the model).
    Eigen(String),
}

/// Options for assembling the linear model.
#[derive(Debug, Clone, Copy, Default)]
pub struct LinearOptions {
    /// Remove every hinge degree of freedom (effectors rigidly attached at zero
    /// deflection): the plant as seen with the servos holding.
    pub lock_effectors: bool,
}

/// A named signal with its unit.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Channel {
    /// Channel name, with its unit in the name where it is not obvious (`q_rad_s`).
    pub name: String,
    /// Unit.
    pub unit: String,
}

fn ch(name: impl Into<String>, unit: &str) -> Channel {
    Channel {
        name: name.into(),
        unit: unit.into(),
    }
}

/// Index bookkeeping for the reduced coordinates.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Offset of each effector's hinge coordinates within the δ block, and count.
    pub eff: Vec<(usize, usize)>,
    /// Total hinge coordinates K.
    pub n_hinge: usize,
    /// Slosh masses n (two in-plane coordinates each).
    pub n_slosh: usize,
    /// Elastic modes p.
    pub p: usize,
    /// Number of position coordinates n_q = 3 + K + 2n + p.
    pub nq: usize,
    /// Number of velocity coordinates n_v = n_q + 3.
    pub nv: usize,
}

impl Layout {
    /// Offset of the attitude θ_B (three coordinates) in q.
    pub fn theta(&self) -> usize {
        0
    }
    /// Offset of effector i's hinge angles δ_i in q.
    pub fn delta(&self, i: usize) -> usize {
        3 + self.eff[i].0
    }
    /// Offset of slosh mass j's two displacements ξ_j in q.
    pub fn xi(&self, j: usize) -> usize {
        3 + self.n_hinge + 2 * j
    }
    /// Offset of the modal coordinates η in q.
    pub fn eta(&self) -> usize {
        3 + self.n_hinge + 2 * self.n_slosh
    }
    /// Offset of the velocity block in x.
    pub fn vel(&self) -> usize {
        self.nq
    }
    /// v_T in x.
    pub fn v_t(&self) -> usize {
        self.nq
    }
    /// ω_B in x.
    pub fn omega(&self) -> usize {
        self.nq + 3
    }
    /// Rate of position coordinate k (as indexed in q) within x.
    pub fn rate_of(&self, k: usize) -> usize {
        self.nq + 3 + k
    }
    /// States n_q + n_v of x = [q, w].
    pub fn n_states(&self) -> usize {
        self.nq + self.nv
    }
}

/// The linear descriptor model of one vehicle at one flight condition.
#[derive(Debug, Clone)]
pub struct LinearModel {
    /// Vehicle (source name).
    pub vehicle: String,
    /// Flight condition name.
    pub condition: String,
    /// Index bookkeeping of the coordinates.
    pub layout: Layout,
    /// State names: q (attitude, hinge angles, slosh displacements, η), then w (v_T, ω_B, and the rates of q after θ).
    pub states: Vec<Channel>,
    /// Input names: the hinge torques.
    pub inputs: Vec<Channel>,
    /// Output names: three channels per sensor.
    pub outputs: Vec<Channel>,
    /// Descriptor matrix E of E ẋ = A x + B u.
    pub e: DMatrix<f64>,
    /// State matrix A.
    pub a: DMatrix<f64>,
    /// Input matrix B.
    pub b: DMatrix<f64>,
    /// Output matrix C of y = C x + D u.
    pub c: DMatrix<f64>,
    /// Feed-through matrix D.
    pub d: DMatrix<f64>,
    /// Reduced generalized mass M (lower-right block of E).
    pub mass: DMatrix<f64>,
    /// Thrust acceleration a_B used in the trajectory transformation, m/s².
    pub accel_b: Vector3<f64>,
}

/// The standard state-space form ẋ = A x + B u, y = C x + D u.
#[derive(Debug, Clone)]
pub struct StateSpace {
    /// State matrix.
    pub a: DMatrix<f64>,
    /// Input matrix.
    pub b: DMatrix<f64>,
    /// Output matrix.
    pub c: DMatrix<f64>,
    /// Feed-through matrix.
    pub d: DMatrix<f64>,
}

/// JSON export layout of `flexmc linearize`.
#[derive(Debug, Serialize)]
pub struct ModelJson<'a> {
    /// Vehicle.
    pub vehicle: &'a str,
    /// Flight condition.
    pub condition: &'a str,
    /// State names.
    pub states: Vec<&'a str>,
    /// State units.
    pub state_units: Vec<&'a str>,
    /// Input names.
    pub inputs: Vec<&'a str>,
    /// Input units.
    pub input_units: Vec<&'a str>,
    /// Output names.
    pub outputs: Vec<&'a str>,
    /// Output units.
    pub output_units: Vec<&'a str>,
    #[serde(rename = "E")]
    /// E, row-major.
    pub e: Vec<Vec<f64>>,
    #[serde(rename = "A")]
    /// A, row-major.
    pub a: Vec<Vec<f64>>,
    #[serde(rename = "B")]
    /// B, row-major.
    pub b: Vec<Vec<f64>>,
    #[serde(rename = "C")]
    /// C, row-major.
    pub c: Vec<Vec<f64>>,
    #[serde(rename = "D")]
    /// D, row-major.
    pub d: Vec<Vec<f64>>,
}

fn names(v: &[Channel]) -> Vec<&str> {
    v.iter().map(|c| c.name.as_str()).collect()
}

fn units(v: &[Channel]) -> Vec<&str> {
    v.iter().map(|c| c.unit.as_str()).collect()
}

impl LinearModel {
    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.states.len()
    }

    /// E⁻¹ applied blockwise (E = diag(I, M)).
    pub fn standard(&self) -> Result<StateSpace, ModelError> {
        use faer::linalg::solvers::SolveCore;
        let (nq, nv) = (self.layout.nq, self.layout.nv);
        // M⁻¹ [A_v B_v] by faer's blocked Cholesky solve (nalgebra's column-by-column
        // triangular solves took ~1 ms for the heavy-lift model).
        let m = faer::Mat::<f64>::from_fn(nv, nv, |i, j| self.mass[(i, j)]);
        let chol = m
            .llt(faer::Side::Lower)
            .map_err(|_| ModelError::SingularMass(self.vehicle.clone()))?;
        let (na, nb) = (self.a.ncols(), self.b.ncols());
        let mut rhs = faer::Mat::<f64>::from_fn(nv, na + nb, |i, j| {
            if j < na {
                self.a[(nq + i, j)]
            } else {
                self.b[(nq + i, j - na)]
            }
        });
        chol.solve_in_place_with_conj(faer::Conj::No, rhs.as_mut());
        let mut a = self.a.clone();
        let mut b = self.b.clone();
        for i in 0..nv {
            for j in 0..na {
                a[(nq + i, j)] = rhs[(i, j)];
            }
            for j in 0..nb {
                b[(nq + i, j)] = rhs[(i, na + j)];
            }
        }
        Ok(StateSpace {
            a,
            b,
            c: self.c.clone(),
            d: self.d.clone(),
        })
    }

    /// The JSON form `flexmc linearize` writes.
    pub fn to_json(&self) -> ModelJson<'_> {
        ModelJson {
            vehicle: &self.vehicle,
            condition: &self.condition,
            states: names(&self.states),
            state_units: units(&self.states),
            inputs: names(&self.inputs),
            input_units: units(&self.inputs),
            outputs: names(&self.outputs),
            output_units: units(&self.outputs),
            e: to_rows(&self.e),
            a: to_rows(&self.a),
            b: to_rows(&self.b),
            c: to_rows(&self.c),
            d: to_rows(&self.d),
        }
    }

    /// Index of a state by name (an error lists the known ones).
    pub fn state_index(&self, name: &str) -> Result<usize, ModelError> {
        find(&self.states, name)
    }
    /// Index of an input by name.
    pub fn input_index(&self, name: &str) -> Result<usize, ModelError> {
        find(&self.inputs, name)
    }
    /// Index of an output by name.
    pub fn output_index(&self, name: &str) -> Result<usize, ModelError> {
        find(&self.outputs, name)
    }
}

fn find(list: &[Channel], name: &str) -> Result<usize, ModelError> {
    list.iter()
        .position(|c| c.name == name)
        .ok_or_else(|| ModelError::UnknownChannel {
            name: name.into(),
            known: list
                .iter()
                .map(|c| c.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// Thrust acceleration a_B in body axes: effector thrust plus the other axial force,
/// over the total mass.
pub fn thrust_accel(c: &Condition) -> Vector3<f64> {
    let v = c.vehicle();
    let mut f = Vector3::new(c.axial_force_other_n(), 0.0, 0.0);
    for e in &v.effectors {
        if let EffectorForce::Nozzle { thrust_n, dir } = &e.force {
            f += *thrust_n * dir;
        }
    }
    f / v.m_total
}

/// Aero matrices about the integrated CM at a flight condition, as
/// (K_tr, C_tv, C_tω, K_rr, C_rv, C_rω) in f = −(K_tr θ + C_tv v_T + C_tω ω) etc.
pub fn aero_matrices(c: &Condition) -> [Matrix3<f64>; 6] {
    let v = c.vehicle();
    let mut out = [Matrix3::zeros(); 6];
    let Some(a) = c.aero() else { return out };
    let m3 = |m: &Option<[[f64; 3]; 3]>| {
        m.map_or(Matrix3::zeros(), |m| Matrix3::from_fn(|i, j| m[i][j]))
    };
    let (k_tr, c_tv, c_tw) = (m3(&a.k_tr), m3(&a.c_tv), m3(&a.c_tw));
    let (mut k_rr, mut c_rv, mut c_rw) = (m3(&a.k_rr), m3(&a.c_rv), m3(&a.c_rw));
    if let Some(r) = a.moment_ref_m {
        // τ_cm = τ_ref + (r_ref − r_cm) × f.
        let d = skew(&(Vector3::new(r[0], r[1], r[2]) - v.cm_struct));
        k_rr += d * k_tr;
        c_rv += d * c_tv;
        c_rw += d * c_tw;
    }
    let mut res = [k_tr, c_tv, c_tw, k_rr, c_rv, c_rw];
    if let (Some(cn), Some(s), Some(cp)) = (a.cn_alpha, a.ref_area_m2, a.cp_m) {
        // α = θ_y + v_Tz/V, β = −θ_z + v_Ty/V; normal force Z = −N_α α, side force
        // Y = −N_β β, both at the centre of pressure.
        let q = c.dynamic_pressure_pa();
        let vel = c.velocity_m_s();
        let n_a = q * s * cn;
        let n_b = q * s * a.cy_beta.unwrap_or(cn);
        let mut kf = Matrix3::zeros();
        let mut cf = Matrix3::zeros();
        kf[(2, 1)] = n_a;
        cf[(2, 2)] = n_a / vel;
        kf[(1, 2)] = -n_b;
        cf[(1, 1)] = n_b / vel;
        let l = skew(&(Vector3::new(cp[0], cp[1], cp[2]) - v.cm_struct));
        res[0] += kf;
        res[1] += cf;
        res[3] += l * kf;
        res[4] += l * cf;
    }
    out = res;
    out
}

/// The full-coordinate skeleton shared by the linear and nonlinear models: offsets of
/// ν = [v_B, ω_B, ω_G1..r, ρ̇_1..n, η̇], the constant generalized mass M (momenta (12),
/// (18), (20), (23), (29)), and T with ν = T w for the reduced velocities w.
#[derive(Debug, Clone)]
pub struct Structure {
    /// Index bookkeeping of the reduced coordinates.
    pub layout: Layout,
    /// Size of ν.
    pub nf: usize,
    /// nf × nv.
    pub t: DMatrix<f64>,
    /// nf × nf, symmetric.
    pub m: DMatrix<f64>,
}

impl Structure {
    /// Offset of v_B in ν.
    pub fn fv(&self) -> usize {
        0
    }
    /// Offset of ω_B in ν.
    pub fn fw(&self) -> usize {
        3
    }
    /// Offset of effector i's ω_G in ν.
    pub fn fg(&self, i: usize) -> usize {
        6 + 3 * i
    }
    /// Offset of slosh mass j's ρ̇ in ν.
    pub fn fs(&self, j: usize) -> usize {
        6 + 3 * self.n_eff() + 3 * j
    }
    /// Offset of η̇ in ν.
    pub fn fe(&self) -> usize {
        self.nf - self.layout.p
    }
    /// Number of effectors.
    pub fn n_eff(&self) -> usize {
        self.layout.eff.len()
    }

    /// The skeleton of `v` (hinges removed when `opt.lock_effectors`).
    pub fn new(v: &Vehicle, opt: LinearOptions) -> Structure {
        let p = v.n_modes();
        let r = v.effectors.len();
        let n = v.slosh.len();
        let fv = 0;
        let fw = 3;
        let fg = |i: usize| 6 + 3 * i;
        let fs = |j: usize| 6 + 3 * r + 3 * j;
        let fe = 6 + 3 * r + 3 * n;
        let nf = fe + p;

        let mut eff = Vec::new();
        let mut off = 0;
        for e in &v.effectors {
            let k = if opt.lock_effectors {
                0
            } else {
                e.axes.ncols()
            };
            eff.push((off, k));
            off += k;
        }
        let lay = Layout {
            eff: eff.clone(),
            n_hinge: off,
            n_slosh: n,
            p,
            nq: 3 + off + 2 * n + p,
            nv: 6 + off + 2 * n + p,
        };
        let nv = lay.nv;

        let mut t = DMatrix::zeros(nf, nv);
        for i in 0..6 {
            t[(i, i)] = 1.0;
        }
        for (i, e) in v.effectors.iter().enumerate() {
            let (o, k) = eff[i];
            for c in 0..k {
                for row in 0..3 {
                    t[(fg(i) + row, 6 + o + c)] = e.axes[(row, c)];
                }
            }
        }
        for (j, s) in v.slosh.iter().enumerate() {
            for c in 0..2 {
                for row in 0..3 {
                    t[(fs(j) + row, 6 + lay.n_hinge + 2 * j + c)] = s.basis[(row, c)];
                }
            }
        }
        for k in 0..p {
            t[(fe + k, 6 + lay.n_hinge + 2 * n + k)] = 1.0;
        }

        let mut m = DMatrix::zeros(nf, nf);
        add_block3(&mut m, fv, fv, &(Matrix3::identity() * v.m_total));
        add_block3(&mut m, fw, fw, &v.j_total);
        if p > 0 {
            add_block(&mut m, fe, fe, &v.mu);
        }
        for (i, e) in v.effectors.iter().enumerate() {
            let rex = skew(&e.r_e);
            let rgx = skew(&e.r_g);
            let vb_wg = -e.mass * rex; // eq. (12)
            let wb_wg = e.j_hinge - e.mass * rgx * rex; // eq. (18)
            add_block3(&mut m, fv, fg(i), &vb_wg);
            add_block3(&mut m, fg(i), fv, &vb_wg.transpose());
            add_block3(&mut m, fw, fg(i), &wb_wg);
            add_block3(&mut m, fg(i), fw, &wb_wg.transpose());
            add_block3(&mut m, fg(i), fg(i), &e.j_hinge);
            if p > 0 {
                // eq. (23): m r_e^× Φ_G + J_e Ψ_G; eq. (29) is its transpose.
                let wg_eta = dyn3(&(e.mass * rex)) * &e.phi_g + dyn3(&e.j_hinge) * &e.psi_g;
                add_block(&mut m, fg(i), fe, &wg_eta);
                add_block(&mut m, fe, fg(i), &wg_eta.transpose());
            }
        }
        for (j, s) in v.slosh.iter().enumerate() {
            let rsx = skew(&s.r_s);
            add_block3(&mut m, fv, fs(j), &(Matrix3::identity() * s.mass));
            add_block3(&mut m, fs(j), fv, &(Matrix3::identity() * s.mass));
            add_block3(&mut m, fw, fs(j), &(s.mass * rsx)); // eq. (18)
            add_block3(&mut m, fs(j), fw, &(-s.mass * rsx)); // eq. (20)
            add_block3(&mut m, fs(j), fs(j), &(Matrix3::identity() * s.mass));
            if p > 0 {
                let rho_eta = &s.phi_s * s.mass; // eq. (20)
                add_block(&mut m, fs(j), fe, &rho_eta);
                add_block(&mut m, fe, fs(j), &rho_eta.transpose());
            }
        }
        Structure {
            layout: lay,
            nf,
            t,
            m,
        }
    }
}

/// Assembles the analytic linear model (eqs. 44–48, 51, 53) of a vehicle at one
/// flight condition.
pub fn assemble(c: &Condition, opt: LinearOptions) -> Result<LinearModel, ModelError> {
    Ok(assemble_impl(c, opt, false)?.0)
}

/// [`assemble`] and the model's [`LinearModel::standard`] form, with the mass matrix
/// factored once (accelerometer outputs need the standard form during assembly).
pub fn assemble_standard(
    c: &Condition,
    opt: LinearOptions,
) -> Result<(LinearModel, StateSpace), ModelError> {
    let (model, ss) = assemble_impl(c, opt, true)?;
    let ss = match ss {
        Some(ss) => ss,
        None => model.standard()?,
    };
    Ok((model, ss))
}

fn assemble_impl(
    c: &Condition,
    opt: LinearOptions,
    want_standard: bool,
) -> Result<(LinearModel, Option<StateSpace>), ModelError> {
    let v = c.vehicle();
    let a_b = thrust_accel(c);

    let st = Structure::new(v, opt);
    let nf = st.nf;
    let lay = st.layout.clone();
    let eff = lay.eff.clone();
    let nv = lay.nv;
    let nq = lay.nq;
    let t = &st.t;
    let m = &st.m;
    // Tp: π = Tp q — the same map without the v_B row/column (π index = ν index − 3).
    let tp = t.view((3, 3), (nf - 3, nq)).into_owned();

    let (kp, kv) = generalized_forces(c, &st);

    // Project to reduced coordinates.
    let tt = t.transpose();
    // Not symmetrized: the momenta blocks are transposes of each other, and a test
    // checks the projection stays symmetric.
    let mr = &tt * m * t;
    let kpr = &tt * &kp * &tp;
    let kvr = &tt * &kv * t;

    // Inputs: hinge torques about each hinge axis; generalized force H τ in the ω_G
    // rows reduces to the identity on the δ̇ rows.
    let nu = lay.n_hinge;
    let mut br = DMatrix::zeros(nv, nu);
    for k in 0..nu {
        br[(6 + k, k)] = 1.0;
    }

    let nx = nq + nv;
    let mut e_mat = DMatrix::zeros(nx, nx);
    let mut a_mat = DMatrix::zeros(nx, nx);
    let mut b_mat = DMatrix::zeros(nx, nu);
    for k in 0..nq {
        e_mat[(k, k)] = 1.0;
        a_mat[(k, nq + 3 + k)] = 1.0; // q̇ = w[3..]
    }
    e_mat.view_mut((nq, nq), (nv, nv)).copy_from(&mr);
    a_mat.view_mut((nq, 0), (nv, nq)).copy_from(&kpr);
    a_mat.view_mut((nq, nq), (nv, nv)).copy_from(&kvr);
    b_mat.view_mut((nq, 0), (nv, nu)).copy_from(&br);

    let (states, inputs) = channel_names(v, &eff);

    let (outputs, cx_rows, cd_rows) = sensor_rows(v, &lay, a_b, nx);
    let ny = outputs.len();
    let cd = DMatrix::from_fn(ny, nx, |i, j| cd_rows[i][j]);
    let accelerometers = cd.abs().max() > 0.0;
    let mut model = LinearModel {
        vehicle: v.source.clone(),
        condition: c.name().to_string(),
        layout: lay,
        states,
        inputs,
        outputs,
        e: e_mat,
        a: a_mat,
        b: b_mat,
        c: DMatrix::from_fn(ny, nx, |i, j| cx_rows[i][j]),
        d: DMatrix::zeros(ny, nu),
        mass: mr,
        accel_b: a_b,
    };
    if !(accelerometers || want_standard) {
        if model.mass.clone().cholesky().is_none() {
            return Err(ModelError::SingularMass(v.source.clone()));
        }
        return Ok((model, None));
    }
    // The standard form's A and B do not depend on C and D: one factorization of M
    // (which also rejects a singular one) serves the ẋ-dependent outputs and the caller.
    let ss = model.standard()?;
    if accelerometers {
        model.c += &cd * &ss.a;
        model.d += &cd * &ss.b;
    }
    let ss = StateSpace {
        c: model.c.clone(),
        d: model.d.clone(),
        ..ss
    };
    Ok((model, Some(ss)))
}
