//! Nonlinear motion equations (44)–(48) in the Boltzmann–Hamel form (39), (41), (43),
//! with the sensor models (51) and (53).
//!
//! The generalized mass is the constant M of the momenta (12), (18), (20), (23), (29)
//! (the paper's small-displacement kinematics), projected once onto the reduced
//! coordinates and Cholesky-factored once per parameter set. With ν = [v, ω, ω_G..,
//! ρ̇.., η̇] and p = M ν, the equations integrated are
//!
//! - translation and rotation (quasi-velocities, eq. 41, Kirchhoff form):
//!   ṗ_v + ω×p_v = F,  ṗ_ω + ω×p_ω + v×p_v = τ;
//! - each effector (eq. 47): ṗ_G + ω×p_G = τ_hinge (the nozzle gyroscopic terms);
//! - each slosh mass (eq. 46): ṗ_s + ω×p_s + m_s ω×ρ̇ = −K_s ρ − D_s ρ̇ (centripetal
//!   and the paper's 2ω×ρ̇ Coriolis term);
//! - bending (eq. 43, holonomic): ṗ_η = Φ̄ Q.
//!
//! Everything is projected on the hinge axes and slosh planes like the linear model
//! (so roll of a nozzle about its own axis and axial slosh carry constraint forces).
//! The frame of reference is the trajectory frame of eq. (35): non-rotating,
//! accelerating with the nominal thrust acceleration a_B; that acceleration enters as
//! the uniform field −M[:, v] C_BT a_B on every coordinate, whose linearization is the
//! −M[:, v] a_B^× θ_B term of the linear model. Thrust follows the exact gimbal and
//! elastic rotation of the nozzle, C(Ψ_G η) C(θ_G) R u, which linearizes to (33);
//! aerodynamics are the stability-derivative form (36) with θ_B the attitude's
//! rotation vector and v_T the air-relative velocity (a gust is subtracted).
//!
//! At `exact` fidelity (`super::exact`) the effectors and slosh masses are bodies in
//! their true configuration instead: the generalized mass depends on the hinge angles
//! and slosh displacements, the velocity products are those of the exact multibody
//! system, and the field acts where each mass really is (docs/theory.md, the accelerating frame); the base body
//! and the elastic modes keep the form above.
//!
//! Attitude is a unit quaternion (body to trajectory frame), so any spin rate is
//! exact. The state is x = [r_T (3), q (4), δ, ξ, η, v_T, ω, δ̇, ξ̇, η̇]: the linear
//! model's state with θ_B replaced by the quaternion and the trajectory-relative
//! position added in front. The RHS allocates nothing.

use nalgebra::{DMatrix, DVector, Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

use super::linear::{aero_matrices, thrust_accel, Channel, LinearOptions, ModelError, Structure};
use crate::linalg::skew;
use crate::model::condition::Condition;
use crate::model::vehicle::{EffectorForce, SensorKind, SensorModel};

mod setup;
#[allow(unused_imports)]
use setup::{effector_models, exact_mass};

/// Which physics are active (all on by default; the switches exist for checks such
/// as conservation of momentum and energy).
#[derive(Debug, Clone)]
pub struct NonlinearOptions {
    /// Remove the hinge degrees of freedom; effectors are held at `locked_rad`.
    pub lock_effectors: bool,
    /// Locked hinge angles, one per hinge axis of every effector in file order
    /// (empty: all zero).
    pub locked_rad: Vec<f64>,
    /// Thrust forces and the trajectory-frame acceleration they produce.
    pub thrust: bool,
    /// Aerodynamic forces and moments (eq. 36).
    pub aero: bool,
    /// Hinge, slosh and structural damping.
    pub damping: bool,
}

impl Default for NonlinearOptions {
    fn default() -> Self {
        NonlinearOptions {
            lock_effectors: false,
            locked_rad: Vec::new(),
            thrust: true,
            aero: true,
            damping: true,
        }
    }
}

#[derive(Debug, Clone)]
enum Force {
    /// R u in body axes.
    Thrust(Vector3<f64>),
    /// q E Hᵀ: force per rad of the 3-vector hinge rotation.
    Aero(Matrix3<f64>),
}

#[derive(Debug, Clone)]
struct Eff {
    r_g: Vector3<f64>,
    /// Hinge axes of the free coordinates (empty when locked).
    axes: Vec<Vector3<f64>>,
    /// Offset of this effector's coordinates in the δ block.
    off: usize,
    /// The hinge's kinematics and the angles it holds when locked.
    hinge: super::gimbal::Hinge,
    force: Force,
    phi_g: DMatrix<f64>,
    psi_g: DMatrix<f64>,
    kh: Matrix3<f64>,
    dh: Matrix3<f64>,
}

#[derive(Debug, Clone)]
struct Sl {
    basis: [Vector3<f64>; 2],
    mass: f64,
    k: f64,
    d: f64,
}

/// The nonlinear plant of one vehicle at one flight condition.
#[derive(Debug, Clone)]
pub struct NonlinearPlant {
    /// Vehicle (source name).
    pub vehicle: String,
    /// Flight condition name.
    pub condition: String,
    st: Structure,
    /// Lower Cholesky factor of the reduced mass Tᵀ M T.
    /// M_r⁻¹ and M_r⁻¹ Tᵀ.
    minv: DMatrix<f64>,
    g: DMatrix<f64>,
    /// The rows of M before the elastic block (base, hinges, slosh), contiguous.
    m_top: DMatrix<f64>,
    effs: Vec<Eff>,
    slosh: Vec<Sl>,
    k_b: DMatrix<f64>,
    d_b: DMatrix<f64>,
    /// The diagonals of K_b and D_b when both are diagonal.
    kd_diag: Option<(Vec<f64>, Vec<f64>)>,
    aero: Option<[Matrix3<f64>; 6]>,
    /// Nominal airspeed V and dynamic pressure q̄ of a condition with aerodynamics (the
    /// flow angles of [`NonlinearPlant::air_angles`]), m/s and Pa.
    pub air: Option<(f64, f64)>,
    /// Air density of the condition, kg/m³ (q̄ α then from the air-relative speed).
    pub density_kg_m3: Option<f64>,
    /// Nominal thrust acceleration a_B (trajectory-frame acceleration), m/s².
    pub accel_b: Vector3<f64>,
    /// Exact fidelity: the configuration-dependent effector and slosh terms.
    ex: Option<super::exact::ExactMass>,
    f_other: Vector3<f64>,
    sensors: Vec<SensorModel>,
    /// Channels of the linear model's state (θ_B first), for names and initial values.
    pub linear_states: Vec<Channel>,
    /// Sensor output channels (three per sensor).
    pub sensor_outputs: Vec<Channel>,
    /// Hinge coordinate names (effector_hinge), in input order.
    pub hinge_names: Vec<String>,
    // Work buffers.
    nu: DVector<f64>,
    pm: DVector<f64>,
    qf: DVector<f64>,
    /// ẇ of the last evaluation.
    wd: DVector<f64>,
    /// Reduced generalized forces (exact fidelity).
    qr: DVector<f64>,
    /// Each effector's hinge rotation at the last evaluation (thrust and exact terms).
    rots: Vec<Rotation3<f64>>,
}

pub use super::state::{EvalError, Q0, QUAT};

fn v3(s: &[f64]) -> Vector3<f64> {
    Vector3::new(s[0], s[1], s[2])
}

/// m (3×p) times η.
fn mul3(m: &DMatrix<f64>, eta: &[f64]) -> Vector3<f64> {
    // Column-major 3 × p: walk the storage in order (no bounds checks per entry).
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    for (col, e) in m.as_slice().chunks_exact(3).zip(eta) {
        a += col[0] * e;
        b += col[1] * e;
        c += col[2] * e;
    }
    Vector3::new(a, b, c)
}

/// y = A x for a column-major A, as column axpys over contiguous slices (the compiler
/// vectorizes them; nalgebra's generic gemv was a third of the simulation time).
fn gemv_into(y: &mut [f64], a: &DMatrix<f64>, x: &[f64]) {
    let n = a.nrows();
    y.iter_mut().for_each(|v| *v = 0.0);
    for (col, xj) in a.as_slice().chunks_exact(n).zip(x) {
        if *xj != 0.0 {
            for (yi, ai) in y.iter_mut().zip(col) {
                *yi += ai * xj;
            }
        }
    }
}

/// mᵀ f added into out (p).
fn add_mul3_tr(out: &mut [f64], m: &DMatrix<f64>, f: &Vector3<f64>) {
    for (k, o) in out.iter_mut().enumerate() {
        *o += m[(0, k)] * f[0] + m[(1, k)] * f[1] + m[(2, k)] * f[2];
    }
}

fn add3(v: &mut DVector<f64>, at: usize, a: &Vector3<f64>) {
    v[at] += a[0];
    v[at + 1] += a[1];
    v[at + 2] += a[2];
}

fn get3(v: &DVector<f64>, at: usize) -> Vector3<f64> {
    Vector3::new(v[at], v[at + 1], v[at + 2])
}

/// Unit quaternion of x (normalized: integration drift must not scale rotations).
pub fn attitude(x: &[f64]) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(Quaternion::new(
        x[QUAT],
        x[QUAT + 1],
        x[QUAT + 2],
        x[QUAT + 3],
    ))
}

/// 3-2-1 (yaw, pitch, roll) Euler angles of the body relative to the trajectory frame,
/// returned as (roll, pitch, yaw), rad.
pub fn euler321(q: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    (roll, pitch, yaw)
}

/// Quaternion of 3-2-1 Euler angles (roll, pitch, yaw).
pub fn from_euler321(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll, pitch, yaw)
}

/// Rate of the rotation vector φ for body rate ω (exact kinematics).
pub fn rotvec_rate(phi: &Vector3<f64>, w: &Vector3<f64>) -> Vector3<f64> {
    let a = phi.norm();
    let c = if a < 1e-4 {
        1.0 / 12.0 + a * a / 720.0
    } else {
        (1.0 - 0.5 * a / (0.5 * a).tan()) / (a * a)
    };
    w + 0.5 * phi.cross(w) + c * phi.cross(&phi.cross(w))
}

impl NonlinearPlant {
    /// The plant of a vehicle at one flight condition (generalized mass factored once).
    pub fn new(c: &Condition, opt: &NonlinearOptions) -> Result<NonlinearPlant, ModelError> {
        let v = c.vehicle();
        let lin = LinearOptions {
            lock_effectors: opt.lock_effectors,
        };
        let st = Structure::new(v, lin);
        let lay = st.layout.clone();
        let mr = st.t.transpose() * &st.m * &st.t;
        let mr_paper = mr.clone();
        // M_r is constant (the paper's model): invert it once, and fold the projection
        // Tᵀ in, so each evaluation is one matrix–vector product instead of a
        // projection and two triangular solves.
        let minv = mr
            .cholesky()
            .ok_or_else(|| ModelError::SingularMass(v.source.clone()))?
            .inverse();
        let g = &minv * st.t.transpose();
        let (effs, hinge_names) = effector_models(c, &lay, opt)?;
        let slosh: Vec<Sl> = v
            .slosh
            .iter()
            .map(|s| Sl {
                basis: [
                    Vector3::new(s.basis[(0, 0)], s.basis[(1, 0)], s.basis[(2, 0)]),
                    Vector3::new(s.basis[(0, 1)], s.basis[(1, 1)], s.basis[(2, 1)]),
                ],
                mass: s.mass,
                k: s.mass * s.omega_rad_s * s.omega_rad_s,
                d: s.mass * 2.0 * s.zeta * s.omega_rad_s,
            })
            .collect();
        let ex = exact_mass(c, &effs, &slosh, &mr_paper, &lay)?;
        let model = super::linear::assemble(c, lin)?;
        let (nf, nv) = (st.nf, lay.nv);
        let mut plant = NonlinearPlant {
            vehicle: v.source.clone(),
            condition: c.name().to_string(),
            minv,
            g,
            m_top: st.m.rows(0, st.fe()).into_owned(),
            effs,
            slosh,
            k_b: v.k_b.clone(),
            d_b: v.d_b.clone(),
            kd_diag: None,
            aero: (opt.aero && c.aero().is_some()).then(|| aero_matrices(c)),
            air: c
                .aero()
                .is_some()
                .then_some((c.velocity_m_s(), c.dynamic_pressure_pa())),
            density_kg_m3: c.density_kg_m3(),
            accel_b: if opt.thrust {
                thrust_accel(c)
            } else {
                Vector3::zeros()
            },
            f_other: Vector3::new(c.axial_force_other_n(), 0.0, 0.0),
            ex,
            sensors: v.sensors.clone(),
            linear_states: model.states,
            sensor_outputs: model.outputs,
            hinge_names,
            nu: DVector::zeros(nf),
            pm: DVector::zeros(nf),
            qf: DVector::zeros(nf),
            wd: DVector::zeros(nv),
            qr: DVector::zeros(nv),
            rots: vec![Rotation3::identity(); v.effectors.len()],
            st,
        };
        for e in &mut plant.effs {
            match &mut e.force {
                Force::Thrust(f) if !opt.thrust => *f = Vector3::zeros(),
                Force::Aero(g) if !opt.aero => *g = Matrix3::zeros(),
                _ => {}
            }
        }
        if !opt.thrust {
            plant.f_other = Vector3::zeros();
        }
        if !opt.damping {
            plant.d_b.fill(0.0);
            plant.kd_diag = None;
            for e in &mut plant.effs {
                e.dh = Matrix3::zeros();
            }
            for s in &mut plant.slosh {
                s.d = 0.0;
            }
        }
        let diag = |m: &DMatrix<f64>| {
            (0..m.nrows()).all(|i| (0..m.ncols()).all(|j| i == j || m[(i, j)] == 0.0))
        };
        if diag(&plant.k_b) && diag(&plant.d_b) {
            plant.kd_diag = Some((
                plant.k_b.diagonal().iter().copied().collect(),
                plant.d_b.diagonal().iter().copied().collect(),
            ));
        }
        Ok(plant)
    }

    /// Total mass m_T (the v–v block of M), kg.
    pub fn mass_total(&self) -> f64 {
        self.st.m[(0, 0)]
    }

    /// Plant state size: 3 + 4 + (n_q − 3) + n_v.
    pub fn dim(&self) -> usize {
        4 + self.st.layout.nq + self.st.layout.nv
    }
    /// Number of hinge coordinates (the torque inputs).
    pub fn n_hinge(&self) -> usize {
        self.st.layout.n_hinge
    }
    /// The coordinate layout it shares with the linear model.
    pub fn layout(&self) -> &super::linear::Layout {
        &self.st.layout
    }
    /// Offset of the reduced velocities w = [v_T, ω, δ̇, ξ̇, η̇] in x.
    pub fn xw(&self) -> usize {
        4 + self.st.layout.nq
    }
    /// ẇ of the last call to [`NonlinearPlant::eval`].
    pub fn accel(&self) -> &[f64] {
        self.wd.as_slice()
    }

    /// The trim state: at the origin, level, at rest relative to the trajectory.
    pub fn trim(&self) -> Vec<f64> {
        let mut x = vec![0.0; self.dim()];
        x[QUAT] = 1.0;
        x
    }

    /// Flow angles at state `x` in the wind `wind_t` (trajectory frame, m/s):
    /// [α, β, α_total, q̄ α_total] in rad and Pa·rad, or `None` for a condition without
    /// aerodynamics. The air-relative velocity in body axes is C_BT (V x̂ − w) + v_T: the
    /// nominal airspeed along the trajectory x axis (the trim attitude's body x), the
    /// perturbation v_T, the wind. α = atan2(v_z, v_x), β = asin(v_y / |v|), α_total the
    /// angle between v and body x; q̄ is the condition's. To first order α = θ_y +
    /// v_Tz/V and β = −θ_z + v_Ty/V, the angles the aerodynamic model (36) is written in.
    pub fn air_angles(&self, x: &[f64], wind_t: &Vector3<f64>) -> Option<[f64; 4]> {
        let (vel, qbar) = self.air?;
        let c_bt = attitude(x).inverse();
        let xw = 4 + self.st.layout.nq;
        let va = c_bt * (Vector3::new(vel, 0.0, 0.0) - wind_t) + v3(&x[xw..]);
        let speed = va.norm();
        let alpha = va.z.atan2(va.x);
        let beta = (va.y / speed).asin();
        // atan2 of the cross-flow against the axial flow: accurate at small angles,
        // where acos(v_x/|v|) loses half the digits.
        let total = va.y.hypot(va.z).atan2(va.x);
        // q̄ of the air-relative speed where the density is known.
        let qbar = self.density_kg_m3.map_or(qbar, |r| 0.5 * r * speed * speed);
        Some([alpha, beta, total, qbar * total])
    }

    /// ẋ = f(t, x, τ) with τ the hinge torques and `gust_t` the wind velocity in the
    /// trajectory frame, m/s.
    pub fn eval(
        &mut self,
        x: &[f64],
        tau: &[f64],
        gust_t: &Vector3<f64>,
        dx: &mut [f64],
    ) -> Result<(), EvalError> {
        let lay = &self.st.layout;
        let (nq, p) = (lay.nq, lay.p);
        let xw = 4 + nq;
        let q = attitude(x);
        let c_bt = q.inverse();
        let vt = v3(&x[xw..]);
        let w = v3(&x[xw + 3..]);
        let eta = &x[Q0 + lay.eta() - 3..Q0 + lay.eta() - 3 + p];
        let eta_d = &x[xw + 6 + lay.n_hinge + 2 * lay.n_slosh..xw + lay.nv];

        // ν = T w (structured: T is identity on v, ω, η̇, axes on ω_G, basis on ρ̇); p = M ν.
        // Only the momenta of the base, hinges and slosh masses enter the gyroscopic
        // terms below; the elastic rows of p = M ν are not needed here.
        let fe = self.st.fe();
        // At exact fidelity the momenta come from the configuration (`exact`).
        let paper = self.ex.is_none();
        self.fill_nu(x, if paper { fe } else { 0 });
        let lay = &self.st.layout;

        // Generalized forces in full coordinates.
        let qf = &mut self.qf;
        qf.fill(0.0);
        // Trajectory-frame acceleration: uniform field −a on every mass (eq. 35); at
        // exact fidelity it acts on each body where it is (`exact`).
        let g_b = c_bt * self.accel_b;
        if paper {
            for r in 0..self.st.nf {
                qf[r] -= self.st.m[(r, 0)] * g_b[0]
                    + self.st.m[(r, 1)] * g_b[1]
                    + self.st.m[(r, 2)] * g_b[2];
            }
        }
        add3(qf, 0, &self.f_other);
        // Effectors (eqs. 32–34, 47, 48).
        for (i, e) in self.effs.iter().enumerate() {
            let angles = &x[Q0 + e.off..Q0 + e.off + e.axes.len()];
            let th = e.hinge.rotation_vector(angles);
            let tilt = mul3(&e.psi_g, eta);
            let rot = e.hinge.rotation(Some(angles));
            self.rots[i] = rot;
            let f = match &e.force {
                Force::Thrust(ru) => Rotation3::new(tilt) * (rot * ru),
                Force::Aero(g) => g * (th + tilt),
            };
            add3(qf, 0, &f);
            add3(qf, 3, &e.r_g.cross(&f));
            add_mul3_tr(&mut qf.as_mut_slice()[fe..], &e.phi_g, &f);
            let fg = self.st.fg(i);
            let wg = get3(&self.nu, fg);
            add3(qf, fg, &(-(e.kh * th) - e.dh * wg));
            if paper {
                add3(qf, fg, &(-w.cross(&get3(&self.pm, fg))));
            }
        }
        // Aerodynamics (eq. 36).
        if let Some([k_tr, c_tv, c_tw, k_rr, c_rv, c_rw]) = &self.aero {
            let th = q.scaled_axis();
            let va = vt - c_bt * gust_t;
            add3(qf, 0, &(-(k_tr * th + c_tv * va + c_tw * w)));
            add3(qf, 3, &(-(k_rr * th + c_rv * va + c_rw * w)));
        }
        // Slosh (eq. 46).
        let xi0 = Q0 + lay.n_hinge;
        for (j, s) in self.slosh.iter().enumerate() {
            let rho = s.basis[0] * x[xi0 + 2 * j] + s.basis[1] * x[xi0 + 2 * j + 1];
            let fs = self.st.fs(j);
            let rd = get3(&self.nu, fs);
            add3(qf, fs, &(-s.k * rho - s.d * rd));
            if paper {
                let ps = get3(&self.pm, fs);
                add3(qf, fs, &(-w.cross(&ps) - s.mass * w.cross(&rd)));
            }
        }
        // Bending (eq. 48); modal K_b, D_b are usually diagonal.
        if let Some((kd, dd)) = &self.kd_diag {
            for r in 0..p {
                qf[fe + r] -= kd[r] * eta[r] + dd[r] * eta_d[r];
            }
        } else {
            for r in 0..p {
                let mut acc = 0.0;
                for c in 0..p {
                    acc += self.k_b[(r, c)] * eta[c] + self.d_b[(r, c)] * eta_d[c];
                }
                qf[fe + r] -= acc;
            }
        }
        let n = lay.nv;
        if let Some(ex) = &mut self.ex {
            // Tᵀ q_f + B τ, then the configuration-dependent mass and inertia terms.
            let qr = self.qr.as_mut_slice();
            qr[..6].copy_from_slice(&qf.as_slice()[..6]);
            for (i, e) in self.effs.iter().enumerate() {
                let f = get3(qf, self.st.fg(i));
                for (c, a) in e.axes.iter().enumerate() {
                    qr[6 + e.off + c] = a.dot(&f);
                }
            }
            for (j, s) in self.slosh.iter().enumerate() {
                let f = get3(qf, self.st.fs(j));
                qr[6 + lay.n_hinge + 2 * j] = s.basis[0].dot(&f);
                qr[7 + lay.n_hinge + 2 * j] = s.basis[1].dot(&f);
            }
            qr[n - p..].copy_from_slice(&qf.as_slice()[fe..]);
            for (k, t) in tau.iter().enumerate() {
                qr[6 + k] += t;
            }
            ex.accel(x, xw, &g_b, &self.rots, qr, self.wd.as_mut_slice())?;
        } else {
            // Boltzmann–Hamel terms of the base body (eq. 41).
            let pv = get3(&self.pm, 0);
            let pw = get3(&self.pm, 3);
            add3(qf, 0, &(-w.cross(&pv)));
            add3(qf, 3, &(-w.cross(&pw) - vt.cross(&pv)));

            // ẇ = M_r⁻¹ (Tᵀ q_f + B τ): the hinge torques act on the hinge rows.
            let y = &mut self.wd;
            gemv_into(y.as_mut_slice(), &self.g, qf.as_slice());
            for (k, t) in tau.iter().enumerate() {
                if *t != 0.0 {
                    y.axpy(*t, &self.minv.column(6 + k), 1.0);
                }
            }
        }
        let y = &self.wd;

        // Kinematics.
        let r_dot = q * vt;
        dx[..3].copy_from_slice(r_dot.as_slice());
        let qd = 0.5 * q.quaternion() * Quaternion::new(0.0, w[0], w[1], w[2]);
        dx[QUAT] = qd.w;
        dx[QUAT + 1] = qd.i;
        dx[QUAT + 2] = qd.j;
        dx[QUAT + 3] = qd.k;
        dx[Q0..xw].copy_from_slice(&x[xw + 6..xw + lay.nv]);
        dx[xw..xw + n].copy_from_slice(y.as_slice());
        if dx.iter().any(|v| !v.is_finite()) {
            return Err(EvalError::NonFinite);
        }
        Ok(())
    }

    /// Sensor outputs (51), (53) in the order of the linear model's outputs.
    /// Accelerometers need ẇ: call after [`NonlinearPlant::eval`] at the same x.
    /// Accelerometers report the specific force (the trim value is a_B).
    pub fn sensors(&self, x: &[f64], with_accel: bool, y: &mut [f64]) {
        let lay = &self.st.layout;
        let p = lay.p;
        let xw = 4 + lay.nq;
        let q = attitude(x);
        let th = q.scaled_axis();
        let w = v3(&x[xw + 3..]);
        let vt = v3(&x[xw..]);
        let eta = &x[Q0 + lay.eta() - 3..Q0 + lay.eta() - 3 + p];
        let eta_d = &x[xw + 6 + lay.n_hinge + 2 * lay.n_slosh..xw + lay.nv];
        let wd = self.wd.as_slice();
        let eta_dd = &wd[6 + lay.n_hinge + 2 * lay.n_slosh..lay.nv];
        for (k, s) in self.sensors.iter().enumerate() {
            let out = match s.kind {
                SensorKind::RateGyro => w + mul3(&s.psi_y, eta_d),
                SensorKind::Attitude => th + mul3(&s.psi_y, eta),
                SensorKind::Accelerometer => {
                    if !with_accel {
                        Vector3::zeros()
                    } else {
                        // Specific force at the sensor, seen through its elastic tilt.
                        let vd = v3(&wd[..3]);
                        let wdot = v3(&wd[3..6]);
                        let g_b = q.inverse() * self.accel_b;
                        let a = vd
                            + w.cross(&vt)
                            + g_b
                            + wdot.cross(&s.r_y)
                            + w.cross(&w.cross(&s.r_y))
                            + mul3(&s.phi_y, eta_dd)
                            + 2.0 * w.cross(&mul3(&s.phi_y, eta_d));
                        a - skew(&mul3(&s.psi_y, eta)) * a
                    }
                }
            };
            y[3 * k..3 * k + 3].copy_from_slice(out.as_slice());
        }
    }

    /// ν from x, and the first `rows` momenta p = M ν.
    fn fill_nu(&mut self, x: &[f64], rows: usize) {
        let lay = &self.st.layout;
        let xw = 4 + lay.nq;
        self.nu.fill(0.0);
        self.nu.as_mut_slice()[..6].copy_from_slice(&x[xw..xw + 6]);
        for (i, e) in self.effs.iter().enumerate() {
            let mut wg = Vector3::zeros();
            for (c, a) in e.axes.iter().enumerate() {
                wg += a * x[xw + 6 + e.off + c];
            }
            let fg = self.st.fg(i);
            self.nu.as_mut_slice()[fg..fg + 3].copy_from_slice(wg.as_slice());
        }
        let xi_d0 = xw + 6 + lay.n_hinge;
        for (j, s) in self.slosh.iter().enumerate() {
            let rd = s.basis[0] * x[xi_d0 + 2 * j] + s.basis[1] * x[xi_d0 + 2 * j + 1];
            let fs = self.st.fs(j);
            self.nu.as_mut_slice()[fs..fs + 3].copy_from_slice(rd.as_slice());
        }
        let fe = self.st.fe();
        self.nu.as_mut_slice()[fe..]
            .copy_from_slice(&x[xw + 6 + lay.n_hinge + 2 * lay.n_slosh..xw + lay.nv]);
        let rows = rows.min(self.pm.len());
        if rows == self.m_top.nrows() {
            gemv_into(
                self.pm.as_mut_slice()[..rows].as_mut(),
                &self.m_top,
                self.nu.as_slice(),
            );
        } else if rows < self.m_top.nrows() {
            self.pm
                .rows_mut(0, rows)
                .gemv(1.0, &self.m_top.rows(0, rows), &self.nu, 0.0);
        } else {
            self.pm.gemv(1.0, &self.st.m, &self.nu, 0.0);
        }
    }

    /// Kinetic energy ½ νᵀ M ν and potential energy (eq. 31: bending, slosh and hinge
    /// springs), J — diagnostics for conservation checks.
    pub fn energy(&mut self, x: &[f64]) -> (f64, f64) {
        let t = if let Some(ex) = &self.ex {
            ex.kinetic_energy(x, self.xw())
        } else {
            self.fill_nu(x, usize::MAX);
            0.5 * self.nu.dot(&self.pm)
        };
        let lay = &self.st.layout;
        let p = lay.p;
        let eta = &x[Q0 + lay.eta() - 3..Q0 + lay.eta() - 3 + p];
        let mut v = 0.0;
        for r in 0..p {
            for c in 0..p {
                v += 0.5 * eta[r] * self.k_b[(r, c)] * eta[c];
            }
        }
        let xi0 = Q0 + lay.n_hinge;
        for (j, s) in self.slosh.iter().enumerate() {
            let rho = s.basis[0] * x[xi0 + 2 * j] + s.basis[1] * x[xi0 + 2 * j + 1];
            v += 0.5 * s.k * rho.norm_squared();
        }
        for e in &self.effs {
            let th = e
                .hinge
                .rotation_vector(&x[Q0 + e.off..Q0 + e.off + e.axes.len()]);
            v += 0.5 * th.dot(&(e.kh * th));
        }
        (t, v)
    }

    /// Total linear momentum and angular momentum about the trajectory-frame origin,
    /// in trajectory axes: P = C p_v, H = C p_ω + r × C p_v.
    pub fn momentum(&mut self, x: &[f64]) -> (Vector3<f64>, Vector3<f64>) {
        let (pv, pw) = if let Some(ex) = &self.ex {
            ex.base_momenta(x, self.xw())
        } else {
            self.fill_nu(x, 6);
            (get3(&self.pm, 0), get3(&self.pm, 3))
        };
        let q = attitude(x);
        let pv = q * pv;
        let pw = q * pw;
        (pv, pw + v3(x).cross(&pv))
    }

    /// The linear model's state → plant state (θ_B as a rotation vector, position 0).
    pub fn from_linear(&self, xl: &[f64]) -> Vec<f64> {
        let mut x = vec![0.0; self.dim()];
        let q = UnitQuaternion::from_scaled_axis(v3(xl));
        x[QUAT] = q.w;
        x[QUAT + 1] = q.i;
        x[QUAT + 2] = q.j;
        x[QUAT + 3] = q.k;
        x[Q0..].copy_from_slice(&xl[3..]);
        x
    }

    /// The plant's rate written in the linear model's coordinates: θ̇_B from the exact
    /// rotation-vector kinematics, the rest as is.
    pub fn rate_to_linear(&self, x: &[f64], dx: &[f64]) -> Vec<f64> {
        let xw = self.xw();
        let th = attitude(x).scaled_axis();
        let w = v3(&x[xw + 3..]);
        let mut out = vec![0.0; self.dim() - 4];
        out[..3].copy_from_slice(rotvec_rate(&th, &w).as_slice());
        out[3..].copy_from_slice(&dx[Q0..]);
        out
    }
}
