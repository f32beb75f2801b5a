//! An exact multibody reference, coded here apart from `src/` — Kane's
//! equations for two rigid bodies (a free base and a two-axis gimballed nozzle driven
//! by a linear servo, thrust along the turned nozzle axis at the hinge, no gravity, no
//! aero) in an inertial frame, the velocity-product terms taken by central
//! differences of the exact kinematics — against flexmc's nonlinear model, which runs
//! in its trajectory frame accelerating at the nominal a_B.
//!
//! Case (a) of the issue: a 0.5° pitch-gimbal wavelet at 1 Hz, ~36 m/s², a 600 kg
//! nozzle with its CM 0.8 m aft of the hinge, 8 Hz servos; (b) the same rolling at
//! 0.5 rad/s; (c) two nozzles canted 5°. flexmc `exact` follows the reference to 1e-4
//! of every channel's peak (6.3e-10 at most, ~1e-12 on most channels: the same equations, reached
//! separately); `paper` (constant generalized mass, no field on the turned nozzle
//! CM) is off by about a percent, 30 % on case (b)'s uncommanded yaw gimbal.

mod common;

use flexmc::dynamics::nonlinear::{NonlinearOptions, NonlinearPlant};
use flexmc::schema::vehicle::{Fidelity, Gimbal};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, UnitQuaternion, Vector3};

// Base: mass, transverse inertia (roll 0.2 of it), hinge 10 m aft of the base CM.
const M_B: f64 = 30_000.0;
const J_B: f64 = 4.0e5;
const L_C: f64 = 10.0;
// Nozzle: mass, CM offset aft of the hinge, transverse inertia about its CM (axial 0.3
// of it, as `common::nozzle` makes it).
const M_N: f64 = 600.0;
const L_E: f64 = 0.8;
const J_N: f64 = 300.0;
const ACCEL: f64 = 36.0;
const SERVO_HZ: f64 = 8.0;
const SERVO_ZETA: f64 = 0.7;

fn thrust() -> f64 {
    ACCEL * (M_B + M_N)
}

/// Hinge inertia about the transverse hinge axes.
fn j_hinge() -> f64 {
    J_N + M_N * L_E * L_E
}

/// The commanded gimbal wavelet: one 1-Hz sine cycle under a raised-cosine window
/// (0 ≤ t ≤ 2 s), `amp_deg` peak.
fn wavelet(t: f64, amp_deg: f64) -> f64 {
    let a = amp_deg.to_radians();
    let w = std::f64::consts::TAU;
    if t < 2.0 {
        a * (w * t).sin() * 0.5 * (1.0 - (w * t / 2.0).cos())
    } else {
        0.0
    }
}

/// The servo stiffness k = J_hinge ω² and damping 2ζω J_hinge.
fn servo_gains() -> (f64, f64) {
    let w = std::f64::consts::TAU * SERVO_HZ;
    (j_hinge() * w * w, 2.0 * SERVO_ZETA * w * j_hinge())
}

/// Linear servo: τ = k (δ_c − δ) − c δ̇ on each hinge coordinate, δ_c the command.
fn servo(dc: [f64; 2], d: [f64; 2], dd: [f64; 2]) -> [f64; 2] {
    let (k, c) = servo_gains();
    [
        k * (dc[0] - d[0]) - c * dd[0],
        k * (dc[1] - d[1]) - c * dd[1],
    ]
}

// ---------- the reference: Kane's equations, inertial frame ----------

/// One gimballed nozzle of the reference, in base axes at zero gimbal angles.
struct RefNozzle {
    axes: [Vector3<f64>; 2],
    hinge: Vector3<f64>,
    /// CM offset from the hinge.
    c_n: Vector3<f64>,
    /// Thrust direction.
    dir: Vector3<f64>,
    /// Inertia about its CM.
    j_n: Matrix3<f64>,
    /// The wavelet's share on each hinge axis.
    drive: [f64; 2],
}

/// q = [r (3, base CM, inertial), quaternion (4: w, i, j, k, base to inertial),
/// δ (2 per nozzle)]; u = [v (3, base CM velocity, inertial), ω (3, base rate, base
/// axes), δ̇ (2 per nozzle)].
struct Reference {
    j_b: Matrix3<f64>,
    nozzles: Vec<RefNozzle>,
    wavelet: bool,
    amp_deg: f64,
    /// Ring gimbals (else the exponential map).
    ring: bool,
}

/// Partial velocities (3 × n_u) of one body: CM velocity and angular velocity,
/// inertial axes, and its orientation.
struct Body {
    v: DMatrix<f64>,
    w: DMatrix<f64>,
    rot: Rotation3<f64>,
}

/// The base, the nozzles, and each hinge point's partial velocities.
struct Kinematics {
    bodies: Vec<Body>,
    hinges: Vec<DMatrix<f64>>,
}

/// The nozzle's rotation relative to the base and its angular velocity, base axes.
/// A ring: exp([a₁]× δ₁) exp([a₂]× δ₂), the second axis carried by the ring turned
/// about the first, angular velocity a₁δ̇₁ + exp([a₁]× δ₁) a₂ δ̇₂. The exponential
/// map: exp([θ]×) and J_l(θ) θ̇ (left Jacobian), θ = a₁δ₁ + a₂δ₂.
fn relative(
    axes: &[Vector3<f64>; 2],
    d: [f64; 2],
    dd: [f64; 2],
    ring: bool,
) -> (Rotation3<f64>, Vector3<f64>) {
    if ring {
        let outer = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axes[0]), d[0]);
        let inner = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axes[1]), d[1]);
        return (outer * inner, axes[0] * dd[0] + outer * axes[1] * dd[1]);
    }
    let th = axes[0] * d[0] + axes[1] * d[1];
    let thd = axes[0] * dd[0] + axes[1] * dd[1];
    let a = th.norm();
    let k = Matrix3::new(0.0, -th.z, th.y, th.z, 0.0, -th.x, -th.y, th.x, 0.0);
    let jl = if a < 1e-8 {
        Matrix3::identity() + 0.5 * k
    } else {
        Matrix3::identity() + (1.0 - a.cos()) / (a * a) * k + (a - a.sin()) / (a * a * a) * k * k
    };
    (Rotation3::new(th), jl * thd)
}

impl Reference {
    fn n_u(&self) -> usize {
        6 + 2 * self.nozzles.len()
    }

    /// Velocities as linear maps of u at configuration q (each column: u = e_k).
    fn kinematics(&self, q: &[f64]) -> Kinematics {
        let n_u = self.n_u();
        let rb = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[4], q[5], q[6]))
            .to_rotation_matrix();
        let mut bodies = vec![Body {
            v: DMatrix::zeros(3, n_u),
            w: DMatrix::zeros(3, n_u),
            rot: rb,
        }];
        let mut hinges = Vec::new();
        for (i, n) in self.nozzles.iter().enumerate() {
            let d = [q[7 + 2 * i], q[8 + 2 * i]];
            let (rrel, _) = relative(&n.axes, d, [0.0, 0.0], self.ring);
            bodies.push(Body {
                v: DMatrix::zeros(3, n_u),
                w: DMatrix::zeros(3, n_u),
                rot: rb * rrel,
            });
            hinges.push(DMatrix::zeros(3, n_u));
        }
        for k in 0..n_u {
            let mut u = vec![0.0; n_u];
            u[k] = 1.0;
            let v = Vector3::new(u[0], u[1], u[2]);
            let w = Vector3::new(u[3], u[4], u[5]);
            bodies[0].v.set_column(k, &v);
            bodies[0].w.set_column(k, &(rb * w));
            for (i, n) in self.nozzles.iter().enumerate() {
                let d = [q[7 + 2 * i], q[8 + 2 * i]];
                let (rrel, wrel) = relative(&n.axes, d, [u[6 + 2 * i], u[7 + 2 * i]], self.ring);
                let cm = rrel * n.c_n;
                let vn = v + rb * (w.cross(&(n.hinge + cm)) + wrel.cross(&cm));
                bodies[1 + i].v.set_column(k, &vn);
                bodies[1 + i].w.set_column(k, &(rb * (w + wrel)));
                hinges[i].set_column(k, &(v + rb * w.cross(&n.hinge)));
            }
        }
        Kinematics { bodies, hinges }
    }

    /// q̇ from (q, u).
    fn qdot(q: &[f64], u: &[f64]) -> Vec<f64> {
        let quat = nalgebra::Quaternion::new(q[3], q[4], q[5], q[6]);
        let qd = quat * nalgebra::Quaternion::new(0.0, u[3], u[4], u[5]) * 0.5;
        let mut out = vec![u[0], u[1], u[2], qd.w, qd.i, qd.j, qd.k];
        out.extend_from_slice(&u[6..]);
        out
    }

    /// ẋ for x = [q, u].
    fn rhs(&self, t: f64, x: &[f64]) -> Vec<f64> {
        let (n_u, nq) = (self.n_u(), self.n_u() + 1);
        let (q, u) = (&x[..nq], &x[nq..]);
        let uv = DVector::from_column_slice(u);
        let kin = self.kinematics(q);
        let qd = Self::qdot(q, u);
        // Velocity-product terms: (d/dt of each partial-velocity map) u, by central
        // differences along q̇ (the maps are smooth; h = 1e-6 s).
        let h = 1e-6;
        let shifted = |s: f64| {
            let qs: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a + s * b).collect();
            self.kinematics(&qs)
        };
        let (kp, km) = (shifted(h), shifted(-h));
        let v3 = |d: DVector<f64>| Vector3::new(d[0], d[1], d[2]);
        let tvec = |v: Vector3<f64>| DVector::from_column_slice(v.as_slice());
        // Kane: Σ Vᵀ m (V u̇ + V̇u) + Wᵀ (I (W u̇ + Ẇu) + ω × I ω) = Σ Vₕᵀ F + Q_servo.
        let mut mass = DMatrix::zeros(n_u, n_u);
        let mut f = DVector::zeros(n_u);
        for (b, body) in kin.bodies.iter().enumerate() {
            let (m, j) = if b == 0 {
                (M_B, self.j_b)
            } else {
                (M_N, self.nozzles[b - 1].j_n)
            };
            let a_rest = v3((&kp.bodies[b].v - &km.bodies[b].v) / (2.0 * h) * &uv);
            let al_rest = v3((&kp.bodies[b].w - &km.bodies[b].w) / (2.0 * h) * &uv);
            let w = v3(&body.w * &uv);
            let i_w = body.rot.matrix() * j * body.rot.matrix().transpose();
            let i_dyn = DMatrix::from_column_slice(3, 3, i_w.as_slice());
            mass += body.v.transpose() * &body.v * m + body.w.transpose() * &i_dyn * &body.w;
            f -= body.v.transpose() * tvec(a_rest * m);
            f -= body.w.transpose() * tvec(i_w * al_rest + w.cross(&(i_w * w)));
        }
        for (i, n) in self.nozzles.iter().enumerate() {
            let rn = kin.bodies[1 + i].rot;
            // The thrust turns with the nozzle: its base-axes direction at zero gimbal
            // angles, carried by the nozzle's rotation relative to that state.
            let dir = rn * n.dir;
            f += kin.hinges[i].transpose() * tvec(dir * thrust() / self.nozzles.len() as f64);
            let w = if self.wavelet {
                wavelet(t, self.amp_deg)
            } else {
                0.0
            };
            let tau = servo(
                [n.drive[0] * w, n.drive[1] * w],
                [q[7 + 2 * i], q[8 + 2 * i]],
                [u[6 + 2 * i], u[7 + 2 * i]],
            );
            f[6 + 2 * i] += tau[0];
            f[7 + 2 * i] += tau[1];
        }
        let ud = mass.lu().solve(&f).expect("mass matrix nonsingular");
        let mut out = qd;
        out.extend(ud.iter());
        out
    }
}

/// Classical RK4 with a fixed step.
fn rk4(f: &mut dyn FnMut(f64, &[f64]) -> Vec<f64>, x: &mut [f64], t: f64, dt: f64) {
    let k1 = f(t, x);
    let x2: Vec<f64> = x.iter().zip(&k1).map(|(a, b)| a + 0.5 * dt * b).collect();
    let k2 = f(t + 0.5 * dt, &x2);
    let x3: Vec<f64> = x.iter().zip(&k2).map(|(a, b)| a + 0.5 * dt * b).collect();
    let k3 = f(t + 0.5 * dt, &x3);
    let x4: Vec<f64> = x.iter().zip(&k3).map(|(a, b)| a + dt * b).collect();
    let k4 = f(t + dt, &x4);
    for i in 0..x.len() {
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

/// Channels: pitch angle (rotation vector y), pitch and yaw rates, roll rate, gimbal
/// angles and rates, and the velocity of the base-fixed point at the undeflected
/// system CM relative to the accelerating frame, in base axes.
const CHANNELS: [&str; 10] = [
    "pitch_rad",
    "yaw_rad",
    "p_rad_s",
    "q_rad_s",
    "r_rad_s",
    "delta_pitch_rad",
    "delta_yaw_rad",
    "delta_pitch_rad_s",
    "vx_m_s",
    "vz_m_s",
];

/// A test case: nozzles at (lateral y of the hinge, cant about z), initial roll rate.
struct Case {
    nozzles: Vec<(f64, f64)>,
    roll0: f64,
    /// Command the wavelet (else hold zero).
    wavelet: bool,
    /// Its peak, degrees.
    amp_deg: f64,
    /// The wavelet's share on each nozzle's (pitch, yaw) axes; empty: pitch on all.
    drive: Vec<[f64; 2]>,
    gimbal: Gimbal,
}

impl Default for Case {
    /// One nozzle on the axis, the 0.5° pitch wavelet, ring gimbals (the default).
    fn default() -> Case {
        Case {
            nozzles: vec![(0.0, 0.0)],
            roll0: 0.0,
            wavelet: true,
            amp_deg: 0.5,
            drive: Vec::new(),
            gimbal: Gimbal::Ring,
        }
    }
}

impl Case {
    fn drive(&self, k: usize) -> [f64; 2] {
        self.drive.get(k).copied().unwrap_or([1.0, 0.0])
    }

    /// Each nozzle's servo command at t.
    fn commands(&self, t: f64) -> Vec<[f64; 2]> {
        let w = if self.wavelet {
            wavelet(t, self.amp_deg)
        } else {
            0.0
        };
        (0..self.nozzles.len())
            .map(|k| [self.drive(k)[0] * w, self.drive(k)[1] * w])
            .collect()
    }

    /// Per nozzle, in base axes: hinge, hinge axes, thrust direction, CM offset and
    /// inertia about the CM, canted by `cant` about z (the nozzle's own frame has the
    /// thrust along x, the CM L_E aft, inertia diag(0.3 J_N, J_N, J_N)).
    fn geometry(
        &self,
    ) -> Vec<(
        Vector3<f64>,
        [Vector3<f64>; 2],
        Vector3<f64>,
        Vector3<f64>,
        Matrix3<f64>,
    )> {
        self.nozzles
            .iter()
            .map(|&(y, cant)| {
                let r0 = Rotation3::from_axis_angle(&Vector3::z_axis(), cant);
                let jn = Matrix3::from_diagonal(&Vector3::new(0.3 * J_N, J_N, J_N));
                (
                    Vector3::new(-L_C, y, 0.0),
                    [r0 * Vector3::y(), Vector3::z()],
                    r0 * Vector3::x(),
                    r0 * Vector3::new(-L_E, 0.0, 0.0),
                    r0.matrix() * jn * r0.matrix().transpose(),
                )
            })
            .collect()
    }

    fn reference(&self) -> Reference {
        Reference {
            j_b: Matrix3::from_diagonal(&Vector3::new(0.2 * J_B, J_B, J_B)),
            nozzles: self
                .geometry()
                .into_iter()
                .enumerate()
                .map(|(k, (hinge, axes, dir, c_n, j_n))| RefNozzle {
                    axes,
                    hinge,
                    c_n,
                    dir,
                    j_n,
                    drive: self.drive(k),
                })
                .collect(),
            wavelet: self.wavelet,
            amp_deg: self.amp_deg,
            ring: self.gimbal == Gimbal::Ring,
        }
    }

    fn vehicle(&self, fidelity: Fidelity) -> flexmc::model::vehicle::VehicleFile {
        let mut def = common::rigid(M_B, J_B, L_C, M_N, L_E, J_N, thrust());
        let template = def.effectors[0].clone();
        let t = thrust() / self.nozzles.len() as f64;
        let a = |v: Vector3<f64>| [v.x, v.y, v.z];
        def.effectors = self
            .geometry()
            .into_iter()
            .enumerate()
            .map(|(k, (hinge, axes, dir, c_n, j_n))| {
                let mut e = template.clone();
                e.name = format!("n{k}");
                e.hinge_m = Some(a(hinge));
                e.hinge_axes = vec![a(axes[0]), a(axes[1])];
                e.thrust_dir = Some(a(dir));
                e.thrust_n = Some(t);
                e.cm_offset_m = a(c_n);
                e.inertia_kg_m2 = [0, 1, 2].map(|r| [0, 1, 2].map(|c| j_n[(r, c)]));
                // Ring is the default: say so only for the exponential map.
                e.gimbal = (self.gimbal == Gimbal::Exp).then_some(Gimbal::Exp);
                e
            })
            .collect();
        def.model.fidelity = fidelity;
        def
    }
}

fn reference_run(case: &Case, dt: f64, t_end: f64, every: usize) -> Vec<[f64; 10]> {
    let r = case.reference();
    let nq = r.n_u() + 1;
    let mut x = vec![0.0; nq + r.n_u()];
    x[3] = 1.0;
    x[nq + 3] = case.roll0;
    // The base-fixed point at the undeflected system CM.
    let m_t = M_B + M_N * case.nozzles.len() as f64;
    let c0 = r
        .nozzles
        .iter()
        .fold(Vector3::zeros(), |acc, n| acc + (n.hinge + n.c_n) * M_N)
        / m_t;
    // The frame flexmc integrates in accelerates at the nominal thrust acceleration:
    // every nozzle's thrust along its undeflected direction, over the total mass.
    let a_frame = r.nozzles.iter().fold(Vector3::zeros(), |acc, n| {
        acc + n.dir * (thrust() / r.nozzles.len() as f64)
    }) / m_t;
    let mut out = Vec::new();
    let steps = (t_end / dt).round() as usize;
    for s in 0..=steps {
        let t = s as f64 * dt;
        if s % every == 0 {
            let rb =
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(x[3], x[4], x[5], x[6]));
            let th = rb.scaled_axis();
            let w = Vector3::new(x[nq + 3], x[nq + 4], x[nq + 5]);
            let v = Vector3::new(x[nq], x[nq + 1], x[nq + 2]) + rb * w.cross(&c0) - a_frame * t;
            let vb = rb.inverse() * v;
            out.push([th.y, th.z, w.x, w.y, w.z, x[7], x[8], x[nq + 6], vb.x, vb.z]);
        }
        if s < steps {
            rk4(&mut |t, x| r.rhs(t, x), &mut x, t, dt);
        }
    }
    out
}

fn flexmc_run(
    case: &Case,
    fidelity: Fidelity,
    dt: f64,
    t_end: f64,
    every: usize,
) -> Vec<[f64; 10]> {
    let v = common::build(case.vehicle(fidelity));
    let mut p =
        NonlinearPlant::new(&v.condition(0).unwrap(), &NonlinearOptions::default()).unwrap();
    let mut x = p.trim();
    let xw = p.xw();
    let nh = p.n_hinge();
    x[xw + 3] = case.roll0;
    let n = x.len();
    let mut out = Vec::new();
    let steps = (t_end / dt).round() as usize;
    for s in 0..=steps {
        let t = s as f64 * dt;
        if s % every == 0 {
            let q = flexmc::dynamics::nonlinear::attitude(&x);
            let th = q.scaled_axis();
            out.push([
                th.y,
                th.z,
                x[xw + 3],
                x[xw + 4],
                x[xw + 5],
                x[7],
                x[8],
                x[xw + 6],
                x[xw],
                x[xw + 2],
            ]);
        }
        if s < steps {
            let mut f = |t: f64, y: &[f64]| {
                let mut tau = Vec::with_capacity(nh);
                let cmd = case.commands(t);
                for (k, dc) in cmd.iter().enumerate().take(nh / 2) {
                    let (d, dd) = (
                        [y[7 + 2 * k], y[8 + 2 * k]],
                        [y[xw + 6 + 2 * k], y[xw + 7 + 2 * k]],
                    );
                    tau.extend(servo(*dc, d, dd));
                }
                let mut dx = vec![0.0; n];
                p.eval(y, &tau, &Vector3::zeros(), &mut dx).unwrap();
                dx
            };
            rk4(&mut f, &mut x, t, dt);
        }
    }
    out
}

/// Largest difference per channel relative to the channel's peak in the reference.
fn errors(a: &[[f64; 10]], reference: &[[f64; 10]]) -> Vec<(f64, f64)> {
    (0..10)
        .map(|c| {
            let peak = reference.iter().map(|r| r[c].abs()).fold(0.0, f64::max);
            let diff = a
                .iter()
                .zip(reference)
                .map(|(x, r)| (x[c] - r[c]).abs())
                .fold(0.0, f64::max);
            (diff, peak)
        })
        .collect()
}

#[test]
fn exact_fidelity_follows_the_multibody_reference_in_case_a() {
    let (dt, t_end, every) = (2e-4, 3.0, 10);
    let case = Case::default();
    let reference = reference_run(&case, dt, t_end, every);
    // The reference's own integration error: half the step.
    let fine = reference_run(&case, dt / 2.0, t_end, 2 * every);
    let exact = flexmc_run(&case, Fidelity::Exact, dt, t_end, every);
    let paper = flexmc_run(&case, Fidelity::Paper, dt, t_end, every);
    let (e_ref, e_exact, e_paper) = (
        errors(&fine, &reference),
        errors(&exact, &reference),
        errors(&paper, &reference),
    );
    println!(
        "channel                 peak        ref dt/2   exact      paper   (relative to peak)"
    );
    let mut worst = (0.0f64, 0.0f64);
    for c in 0..10 {
        let peak = e_ref[c].1;
        let rel = |e: (f64, f64)| if peak > 0.0 { e.0 / peak } else { 0.0 };
        println!(
            "{:<20} {:>10.3e} {:>10.1e} {:>10.1e} {:>10.1e}",
            CHANNELS[c],
            peak,
            rel(e_ref[c]),
            rel(e_exact[c]),
            rel(e_paper[c])
        );
        // The velocity is one channel, a vector (its axial part alone is a
        // second-order 3e-3 m/s; see below); channels that stay zero are exact.
        if peak > 1e-9 && !CHANNELS[c].starts_with('v') {
            worst.0 = worst.0.max(rel(e_exact[c]));
            if [
                "pitch_rad",
                "q_rad_s",
                "delta_pitch_rad",
                "delta_pitch_rad_s",
            ]
            .contains(&CHANNELS[c])
            {
                worst.1 = worst.1.max(rel(e_paper[c]));
            }
            assert!(
                rel(e_ref[c]) < 1e-7,
                "{}: reference not converged",
                CHANNELS[c]
            );
        }
    }
    // Velocity of the reference point as a vector: |Δv| against the peak |v|.
    let vel = |a: &[[f64; 10]]| -> Vec<Vector3<f64>> {
        a.iter().map(|r| Vector3::new(r[8], 0.0, r[9])).collect()
    };
    let (vr, vf, ve, vp) = (vel(&reference), vel(&fine), vel(&exact), vel(&paper));
    let vpeak = vr.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let vdiff = |a: &[Vector3<f64>]| {
        a.iter()
            .zip(&vr)
            .map(|(x, r)| (x - r).norm())
            .fold(0.0, f64::max)
            / vpeak
    };
    println!(
        "{:<20} {:>10.3e} {:>10.1e} {:>10.1e} {:>10.1e}",
        "velocity (vector)",
        vpeak,
        vdiff(&vf),
        vdiff(&ve),
        vdiff(&vp)
    );
    assert!(vdiff(&vf) < 1e-7);
    worst.0 = worst.0.max(vdiff(&ve));
    println!(
        "exact: worst {:.2e} of peak; paper: worst {:.2e} on the pitch channels",
        worst.0, worst.1
    );
    assert!(
        worst.0 < 1e-4,
        "exact fidelity vs the multibody reference: {:e}",
        worst.0
    );
    assert!(
        worst.1 > 1e-3,
        "the paper's model should miss the field on the turned nozzle"
    );
}

/// Each channel's (largest difference, reference peak) at `exact` and at `paper`
/// fidelity, the table printed under `title`; and the reference and `exact` runs.
type Runs = Vec<[f64; 10]>;
fn compare_fidelities(case: &Case, title: &str) -> (Vec<(f64, f64)>, Vec<(f64, f64)>, Runs, Runs) {
    let (dt, t_end, every) = (2e-4, 3.0, 10);
    let reference = reference_run(case, dt, t_end, every);
    let exact = flexmc_run(case, Fidelity::Exact, dt, t_end, every);
    let paper = flexmc_run(case, Fidelity::Paper, dt, t_end, every);
    let (e_exact, e_paper) = (errors(&exact, &reference), errors(&paper, &reference));
    println!("{title}: channel, peak, exact, paper (relative to peak)");
    for c in 0..10 {
        let peak = e_exact[c].1;
        let rel = |e: (f64, f64)| if peak > 0.0 { e.0 / peak } else { 0.0 };
        println!(
            "{:<20} {:>10.3e} {:>10.1e} {:>10.1e}",
            CHANNELS[c],
            peak,
            rel(e_exact[c]),
            rel(e_paper[c])
        );
    }
    (e_exact, e_paper, reference, exact)
}

/// Case (b): the same wavelet with a 0.5 rad/s initial roll rate. The rolling nozzle's
/// hinge inertia (684 vs axial 90 kg m² here) makes a gyroscopic hinge moment
/// (J_hinge − J_axial) p δ̇ that drives the *uncommanded* yaw gimbal; it comes from the
/// configuration-dependent generalized mass, which `exact` models and `paper` freezes.
/// Exact follows every channel to 1e-4 of its peak; paper is a percent off on the
/// commanded channels and ~30 % on the uncommanded yaw gimbal.
#[test]
fn case_b_rolling_vehicle_every_channel_and_the_gyroscopic_yaw_gimbal() {
    let case = Case {
        roll0: 0.5,
        ..Case::default()
    };
    let (e_exact, e_paper, _, _) = compare_fidelities(&case, "case (b), roll rate 0.5 rad/s");
    for c in 0..10 {
        let peak = e_exact[c].1;
        let (ex, pa) = (e_exact[c].0 / peak, e_paper[c].0 / peak);
        assert!(ex < 1e-4, "{}: exact {ex:e} of peak", CHANNELS[c]);
        if CHANNELS[c] != "p_rad_s" {
            assert!(pa > 1e-3, "{}: paper {pa:e}", CHANNELS[c]);
        }
    }
    let yaw = CHANNELS.iter().position(|c| *c == "delta_yaw_rad").unwrap();
    assert!(
        e_paper[yaw].0 / e_paper[yaw].1 > 0.1,
        "the paper's yaw gimbal"
    );
}

/// Case (c): two nozzles at y = ±2 m canted ±5°, the pitch wavelet on both. The canted
/// CMs hang in the thrust field, so the yaw gimbals sag from the first instant; flexmc
/// `exact` follows the reference on every channel (the sag included), `paper` keeps
/// the field moment at its undeflected value. Held without a command, the sag settles
/// at the closed-form equilibrium k δ = −m_e a l_e sin(c + δ) of a pendulum in the
/// field a = T cos(c + δ) / m_T (the thrust that remains axial).
#[test]
fn case_c_canted_nozzles_and_their_sag_in_the_thrust_field() {
    let (dt, every) = (2e-4, 10);
    let c = 5f64.to_radians();
    let case = Case {
        nozzles: vec![(2.0, c), (-2.0, -c)],
        ..Case::default()
    };
    let (e_exact, e_paper, reference, exact) =
        compare_fidelities(&case, "case (c), two nozzles canted 5°");
    for k in [0, 3, 5, 6, 7] {
        let (ex, pa) = (e_exact[k].0 / e_exact[k].1, e_paper[k].0 / e_paper[k].1);
        assert!(ex < 1e-4, "{}: exact {ex:e} of peak", CHANNELS[k]);
        assert!(pa > 1e-3, "{}: paper {pa:e}", CHANNELS[k]);
    }
    // The lateral and roll channels stay zero by symmetry (1e-17 here) in all three.
    for k in [1, 2, 4] {
        assert!(
            e_exact[k].1 < 1e-12 && e_exact[k].0 < 1e-12,
            "{}",
            CHANNELS[k]
        );
    }
    let vel = |a: &[[f64; 10]]| -> Vec<Vector3<f64>> {
        a.iter().map(|r| Vector3::new(r[8], 0.0, r[9])).collect()
    };
    let (vr, ve) = (vel(&reference), vel(&exact));
    let vpeak = vr.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let vdiff = ve
        .iter()
        .zip(&vr)
        .map(|(x, r)| (x - r).norm())
        .fold(0.0, f64::max)
        / vpeak;
    println!("velocity (vector): exact {vdiff:.1e} of its peak {vpeak:.3e} m/s");
    assert!(vdiff < 1e-4);
    // The sag, held without a command: the reference's settled yaw gimbal against the
    // closed form, and flexmc's.
    let held = Case {
        wavelet: false,
        ..case
    };
    let settle = |run: &[[f64; 10]]| run[run.len() - 1][6];
    let (r_ref, r_exact, r_paper) = (
        settle(&reference_run(&held, dt, 1.0, every)),
        settle(&flexmc_run(&held, Fidelity::Exact, dt, 1.0, every)),
        settle(&flexmc_run(&held, Fidelity::Paper, dt, 1.0, every)),
    );
    let (k, _) = servo_gains();
    let m_t = M_B + 2.0 * M_N;
    let mut sag = 0.0f64;
    for _ in 0..50 {
        let a = thrust() * (c + sag).cos() / m_t;
        sag = -M_N * a * L_E * (c + sag).sin() / k;
    }
    println!(
        "sag of nozzle 0: closed form {sag:.10e} rad, reference {r_ref:.10e}, exact {r_exact:.10e} (rel {:.1e}), paper {r_paper:.6e}",
        (r_exact - r_ref).abs() / sag.abs()
    );
    assert!(
        (r_ref - sag).abs() < 1e-3 * sag.abs(),
        "reference vs closed form"
    );
    assert!(
        (r_exact - r_ref).abs() < 1e-6 * sag.abs(),
        "exact fidelity sag"
    );
}

/// Largest channel difference relative to the channel's peak in `reference`, over
/// the channels that move (peak above 1e-9), the velocity taken as a vector.
fn worst_rel(a: &[[f64; 10]], reference: &[[f64; 10]]) -> f64 {
    let mut worst = errors(a, reference)
        .iter()
        .enumerate()
        .filter(|(c, (_, peak))| *peak > 1e-9 && !CHANNELS[*c].starts_with('v'))
        .map(|(_, (d, peak))| d / peak)
        .fold(0.0, f64::max);
    let vel = |a: &[[f64; 10]]| -> Vec<Vector3<f64>> {
        a.iter().map(|r| Vector3::new(r[8], 0.0, r[9])).collect()
    };
    let (va, vr) = (vel(a), vel(reference));
    let vpeak = vr.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let vdiff = va
        .iter()
        .zip(&vr)
        .map(|(x, r)| (x - r).norm())
        .fold(0.0, f64::max);
    worst = worst.max(vdiff / vpeak);
    worst
}

/// Case (d): ring gimbals. Two nozzles canted 5°, nozzle 0 driven by the wavelet in
/// pitch and nozzle 1 in yaw, so the vehicle pitches and yaws at once and each
/// nozzle's other gimbal follows the base (and sags in the thrust field): both ring
/// axes of each nozzle move. flexmc `exact` with `gimbal = "ring"` (the default)
/// follows the reference's ring (outer axis fixed in the base, the inner carried by
/// it) on every channel to 1e-4 of its peak at 0.5° and 1°, and with `exp` follows
/// the reference's exponential map; the exponential map against the ring is the
/// second-order difference of the two kinematics, relative to the peaks growing with
/// the amplitude.
#[test]
fn case_d_ring_gimbals_follow_the_multibody_ring_and_differ_from_exp_at_second_order() {
    let (dt, t_end, every) = (2e-4, 3.0, 10);
    let c = 5f64.to_radians();
    let mut exp_vs_ring = Vec::new();
    let mut agreement = 0.0f64;
    for amp_deg in [0.5, 1.0] {
        let case = |gimbal| Case {
            nozzles: vec![(2.0, c), (-2.0, -c)],
            drive: vec![[1.0, 0.0], [0.0, 1.0]],
            amp_deg,
            gimbal,
            ..Case::default()
        };
        let (ring, exp) = (case(Gimbal::Ring), case(Gimbal::Exp));
        let ring_ref = reference_run(&ring, dt, t_end, every);
        let exp_ref = reference_run(&exp, dt, t_end, every);
        let ring_fx = flexmc_run(&ring, Fidelity::Exact, dt, t_end, every);
        let exp_fx = flexmc_run(&exp, Fidelity::Exact, dt, t_end, every);
        let e = errors(&ring_fx, &ring_ref);
        println!("{amp_deg}°: channel, peak, ring vs ring reference, exp vs ring reference (relative to peak)");
        let e_exp = errors(&exp_fx, &ring_ref);
        for k in 0..10 {
            let rel = |x: (f64, f64)| if x.1 > 0.0 { x.0 / x.1 } else { 0.0 };
            println!(
                "{:<20} {:>10.3e} {:>10.1e} {:>10.1e}",
                CHANNELS[k],
                e[k].1,
                rel(e[k]),
                rel(e_exp[k])
            );
        }
        let (w_ring, w_exp, w_cross, w_refs) = (
            worst_rel(&ring_fx, &ring_ref),
            worst_rel(&exp_fx, &exp_ref),
            worst_rel(&exp_fx, &ring_ref),
            worst_rel(&exp_ref, &ring_ref),
        );
        println!(
            "{amp_deg}°: ring {w_ring:.1e}, exp {w_exp:.1e} of peak against their references; \
             exp against the ring reference {w_cross:.2e} (the references' own difference {w_refs:.2e})"
        );
        assert!(w_ring < 1e-4, "ring at {amp_deg}°: {w_ring:e}");
        assert!(w_exp < 1e-4, "exp at {amp_deg}°: {w_exp:e}");
        exp_vs_ring.push(w_cross);
        agreement = agreement.max(w_ring).max(w_exp);
    }
    // Second order: the difference, relative to first-order peaks, grows with the
    // amplitude, and it is well above the models' agreement with their references.
    let ratio = exp_vs_ring[1] / exp_vs_ring[0];
    println!(
        "exp against ring: {:.2e} at 0.5°, {:.2e} at 1°, ratio {ratio:.2}",
        exp_vs_ring[0], exp_vs_ring[1]
    );
    // Here 2.9e-5 at 0.5° and 6.0e-5 at 1° (ratio 2.05), against the 1e-12 to
    // which each model follows its reference.
    assert!(
        exp_vs_ring[0] > 1e4 * agreement,
        "the kinematics should differ well above the models' agreement"
    );
    assert!((1.8..2.3).contains(&ratio), "second order: ratio {ratio}");
}
