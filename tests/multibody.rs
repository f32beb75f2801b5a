//! Issue 17: an exact multibody reference, coded here apart from `src/` — Kane's
//! equations for two rigid bodies (a free base and a two-axis gimballed nozzle driven
//! by a linear servo, thrust along the turned nozzle axis at the hinge, no gravity, no
//! aero) in an inertial frame, the velocity-product terms taken by central
//! differences of the exact kinematics — against flexmc's nonlinear model, which runs
//! in its trajectory frame accelerating at the nominal a_B.
//!
//! Case (a) of the issue: a 0.5° pitch-gimbal wavelet at 1 Hz, ~36 m/s², a 600 kg
//! nozzle with its CM 0.8 m aft of the hinge, 8 Hz servos. flexmc `exact` follows the
//! reference to 1e-4 of every channel's peak; `paper` (no field on the turned nozzle
//! CM) is off by a few tenths of a percent.

mod common;

use flexmc::dynamics::nonlinear::{NonlinearOptions, NonlinearPlant};
use flexmc::schema::vehicle::Fidelity;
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

/// The commanded pitch gimbal angle: one 1-Hz sine cycle under a raised-cosine window
/// (0 ≤ t ≤ 2 s), 0.5° peak.
fn command(t: f64) -> [f64; 2] {
    let a = 0.5f64.to_radians();
    let w = std::f64::consts::TAU;
    let c = if t < 2.0 {
        a * (w * t).sin() * 0.5 * (1.0 - (w * t / 2.0).cos())
    } else {
        0.0
    };
    [c, 0.0]
}

/// Linear servo: τ = k (δ_c − δ) − c δ̇ on each hinge coordinate.
fn servo(t: f64, d: [f64; 2], dd: [f64; 2]) -> [f64; 2] {
    let w = std::f64::consts::TAU * SERVO_HZ;
    let (k, c) = (j_hinge() * w * w, 2.0 * SERVO_ZETA * w * j_hinge());
    let dc = command(t);
    [
        k * (dc[0] - d[0]) - c * dd[0],
        k * (dc[1] - d[1]) - c * dd[1],
    ]
}

// ---------- the reference: Kane's equations, inertial frame ----------

/// q = [r (3, base CM, inertial), quaternion (4: w, i, j, k, base to inertial),
/// δ (2)]; u = [v (3, base CM velocity, inertial), ω (3, base rate, base axes),
/// δ̇ (2)].
struct Reference {
    axes: [Vector3<f64>; 2],
    hinge: Vector3<f64>,
    c_n: Vector3<f64>,
    j_b: Matrix3<f64>,
    j_n: Matrix3<f64>,
}

struct Kinematics {
    /// Partial velocities (3×8) and angular velocities (3×8), inertial axes.
    v_b: DMatrix<f64>,
    w_b: DMatrix<f64>,
    v_n: DMatrix<f64>,
    w_n: DMatrix<f64>,
    v_h: DMatrix<f64>,
    r_b: Rotation3<f64>,
    r_n: Rotation3<f64>,
}

impl Reference {
    fn new() -> Reference {
        Reference {
            axes: [Vector3::y(), Vector3::z()],
            hinge: Vector3::new(-L_C, 0.0, 0.0),
            c_n: Vector3::new(-L_E, 0.0, 0.0),
            j_b: Matrix3::from_diagonal(&Vector3::new(0.2 * J_B, J_B, J_B)),
            j_n: Matrix3::from_diagonal(&Vector3::new(0.3 * J_N, J_N, J_N)),
        }
    }

    /// The nozzle's rotation relative to the base, exp([θ]×) with θ = a₁δ₁ + a₂δ₂, and
    /// its rate as an angular velocity in base axes: J_l(θ) θ̇ (left Jacobian of the
    /// exponential map).
    fn relative(&self, d: [f64; 2], dd: [f64; 2]) -> (Rotation3<f64>, Vector3<f64>) {
        let th = self.axes[0] * d[0] + self.axes[1] * d[1];
        let thd = self.axes[0] * dd[0] + self.axes[1] * dd[1];
        let a = th.norm();
        let k = nalgebra::Matrix3::new(0.0, -th.z, th.y, th.z, 0.0, -th.x, -th.y, th.x, 0.0);
        let jl = if a < 1e-8 {
            Matrix3::identity() + 0.5 * k
        } else {
            Matrix3::identity()
                + (1.0 - a.cos()) / (a * a) * k
                + (a - a.sin()) / (a * a * a) * k * k
        };
        (Rotation3::new(th), jl * thd)
    }

    /// Velocities as linear maps of u at configuration q (each column: u = e_k).
    fn kinematics(&self, q: &[f64]) -> Kinematics {
        let rb = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[4], q[5], q[6]))
            .to_rotation_matrix();
        let d = [q[7], q[8]];
        let (rrel, _) = self.relative(d, [0.0, 0.0]);
        let rn = rb * rrel;
        let (mut v_b, mut w_b, mut v_n, mut w_n, mut v_h) = (
            DMatrix::zeros(3, 8),
            DMatrix::zeros(3, 8),
            DMatrix::zeros(3, 8),
            DMatrix::zeros(3, 8),
            DMatrix::zeros(3, 8),
        );
        for k in 0..8 {
            let mut u = [0.0; 8];
            u[k] = 1.0;
            let v = Vector3::new(u[0], u[1], u[2]);
            let w = Vector3::new(u[3], u[4], u[5]);
            let (_, wrel) = self.relative(d, [u[6], u[7]]);
            let arm = self.hinge + rrel * self.c_n;
            let vb = v;
            let wb = rb * w;
            let vn = v + rb * (w.cross(&arm) + wrel.cross(&(rrel * self.c_n)));
            let wn = rb * (w + wrel);
            let vh = v + rb * w.cross(&self.hinge);
            for (m, x) in [
                (&mut v_b, vb),
                (&mut w_b, wb),
                (&mut v_n, vn),
                (&mut w_n, wn),
                (&mut v_h, vh),
            ] {
                m.set_column(k, &x);
            }
        }
        Kinematics {
            v_b,
            w_b,
            v_n,
            w_n,
            v_h,
            r_b: rb,
            r_n: rn,
        }
    }

    /// q̇ from (q, u).
    fn qdot(q: &[f64], u: &[f64]) -> Vec<f64> {
        let quat = nalgebra::Quaternion::new(q[3], q[4], q[5], q[6]);
        let qd = quat * nalgebra::Quaternion::new(0.0, u[3], u[4], u[5]) * 0.5;
        vec![u[0], u[1], u[2], qd.w, qd.i, qd.j, qd.k, u[6], u[7]]
    }

    /// ẋ for x = [q (9), u (8)].
    fn rhs(&self, t: f64, x: &[f64]) -> Vec<f64> {
        let (q, u) = (&x[..9], &x[9..]);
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
        let dot = |a: &DMatrix<f64>, b: &DMatrix<f64>| (a - b) / (2.0 * h) * &uv;
        let ab_rest = dot(&kp.v_b, &km.v_b);
        let an_rest = dot(&kp.v_n, &km.v_n);
        let alb_rest = dot(&kp.w_b, &km.w_b);
        let aln_rest = dot(&kp.w_n, &km.w_n);
        let wb = &kin.w_b * &uv;
        let wn = &kin.w_n * &uv;
        let ib = kin.r_b.matrix() * self.j_b * kin.r_b.matrix().transpose();
        let inn = kin.r_n.matrix() * self.j_n * kin.r_n.matrix().transpose();
        let (wb, wn) = (
            Vector3::new(wb[0], wb[1], wb[2]),
            Vector3::new(wn[0], wn[1], wn[2]),
        );
        let v3 = |d: DVector<f64>| Vector3::new(d[0], d[1], d[2]);
        // Kane: Σ Vᵀ m (V u̇ + V̇u) + Wᵀ (I (W u̇ + Ẇu) + ω × I ω) = Vₕᵀ F + Q_servo.
        let mut mass = DMatrix::zeros(8, 8);
        mass += kin.v_b.transpose() * &kin.v_b * M_B;
        mass += kin.v_n.transpose() * &kin.v_n * M_N;
        mass += kin.w_b.transpose() * DMatrix::from_column_slice(3, 3, ib.as_slice()) * &kin.w_b;
        mass += kin.w_n.transpose() * DMatrix::from_column_slice(3, 3, inn.as_slice()) * &kin.w_n;
        let tvec = |v: Vector3<f64>| DVector::from_column_slice(v.as_slice());
        let mut f = DVector::zeros(8);
        f -= kin.v_b.transpose() * tvec(v3(ab_rest) * M_B);
        f -= kin.v_n.transpose() * tvec(v3(an_rest) * M_N);
        f -= kin.w_b.transpose() * tvec(ib * v3(alb_rest) + wb.cross(&(ib * wb)));
        f -= kin.w_n.transpose() * tvec(inn * v3(aln_rest) + wn.cross(&(inn * wn)));
        let thrust_dir = kin.r_n * Vector3::x();
        f += kin.v_h.transpose() * tvec(thrust_dir * thrust());
        let tau = servo(t, [q[7], q[8]], [u[6], u[7]]);
        f[6] += tau[0];
        f[7] += tau[1];
        let ud = mass.lu().solve(&f).expect("mass matrix nonsingular");
        let mut out = qd;
        out.extend(ud.iter());
        out
    }
}

/// Classical RK4 with a fixed step.
fn rk4(f: &mut dyn FnMut(f64, &[f64]) -> Vec<f64>, x: &mut Vec<f64>, t: f64, dt: f64) {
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

fn reference_run(dt: f64, t_end: f64, every: usize, roll0: f64) -> Vec<[f64; 10]> {
    let r = Reference::new();
    let mut x = vec![0.0; 17];
    x[3] = 1.0;
    x[12] = roll0;
    let c0 = Vector3::new(-M_N * (L_C + L_E) / (M_B + M_N), 0.0, 0.0);
    let mut out = Vec::new();
    let steps = (t_end / dt).round() as usize;
    let a_frame = Vector3::new(thrust() / (M_B + M_N), 0.0, 0.0);
    for s in 0..=steps {
        let t = s as f64 * dt;
        if s % every == 0 {
            let rb =
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(x[3], x[4], x[5], x[6]));
            let th = rb.scaled_axis();
            let w = Vector3::new(x[12], x[13], x[14]);
            let v = Vector3::new(x[9], x[10], x[11]) + rb * w.cross(&c0) - a_frame * t;
            let vb = rb.inverse() * v;
            out.push([th.y, th.z, w.x, w.y, w.z, x[7], x[8], x[15], vb.x, vb.z]);
        }
        if s < steps {
            rk4(&mut |t, x| r.rhs(t, x), &mut x, t, dt);
        }
    }
    out
}

fn flexmc_run(fidelity: Fidelity, dt: f64, t_end: f64, every: usize, roll0: f64) -> Vec<[f64; 10]> {
    let mut def = common::rigid(M_B, J_B, L_C, M_N, L_E, J_N, thrust());
    def.model.fidelity = fidelity;
    let v = common::build(def);
    let mut p = NonlinearPlant::new(&v, 0, &NonlinearOptions::default()).unwrap();
    let mut x = p.trim();
    let xw = p.xw();
    x[xw + 3] = roll0;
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
                let tau = servo(t, [y[7], y[8]], [y[xw + 6], y[xw + 7]]);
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
    let reference = reference_run(dt, t_end, every, 0.0);
    // The reference's own integration error: half the step.
    let fine = reference_run(dt / 2.0, t_end, 2 * every, 0.0);
    let exact = flexmc_run(Fidelity::Exact, dt, t_end, every, 0.0);
    let paper = flexmc_run(Fidelity::Paper, dt, t_end, every, 0.0);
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

/// Case (b): the same wavelet with a 0.5 rad/s initial roll rate. The rolling nozzle's
/// hinge inertia (J_hinge 684 vs axial 90 kg m² here) makes a gyroscopic hinge moment
/// (J_hinge − J_axial) p δ̇ that drives the *uncommanded* yaw gimbal; it comes from the
/// configuration-dependent generalized mass, which flexmc does not model yet (issue
/// 17), so neither fidelity reaches 1e-4 on that channel. This test states what holds
/// today — the commanded pitch channels follow the reference at exact fidelity far
/// better than at paper — and prints every channel's figure.
#[test]
fn case_b_rolling_vehicle_commanded_channels_and_the_known_gyroscopic_gap() {
    let (dt, t_end, every) = (2e-4, 3.0, 10);
    let reference = reference_run(dt, t_end, every, 0.5);
    let exact = flexmc_run(Fidelity::Exact, dt, t_end, every, 0.5);
    let paper = flexmc_run(Fidelity::Paper, dt, t_end, every, 0.5);
    let (e_exact, e_paper) = (errors(&exact, &reference), errors(&paper, &reference));
    println!("case (b), roll rate 0.5 rad/s: channel, peak, exact, paper (relative to peak)");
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
    for c in [0, 3, 5, 7] {
        let (ex, pa) = (e_exact[c].0 / e_exact[c].1, e_paper[c].0 / e_paper[c].1);
        assert!(
            ex < 0.1 * pa,
            "{}: exact {ex:e} vs paper {pa:e}",
            CHANNELS[c]
        );
    }
}
