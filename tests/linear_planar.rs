//! Paper Figure 4 check: a 3-axis vehicle with a planar parameterization against an
//! independently coded pitch-plane model derived here from the planar Lagrangian of
//! the slides (vehicle, slosh and nozzle kinetic energies, plus rotary inertias), with
//! the same generalized forces (thrust at the gimbal rotated by the gimbal angle and
//! the local mode slope, aero normal force at the centre of pressure, hinge torque)
//! and the same trajectory transformation z̈_B = z̈_T − aφ.
//!
//! Planar conventions: z up (= −z_body), φ pitch nose-up (= θ_y), β gimbal rotation
//! about +y, ξ slosh displacement up, ψ modal displacement up (= −Φ_z), ψ' modal
//! rotation about +y (= Ψ_y). Stations l are measured from the CM, forward positive.

mod common;

use common::*;
use flexmc::dynamics::linear::{assemble, LinearOptions};
use flexmc::model::vehicle::*;
use flexmc::schema::vehicle::*;
use nalgebra::{Complex, DMatrix, DVector};

type C = Complex<f64>;

struct Planar {
    m_v: f64,
    i_v: f64,
    m_n: f64,
    i_n: f64,
    l_g: f64,
    l_n: f64,
    m_s: f64,
    l_s: f64,
    w_s: f64,
    z_s: f64,
    k_beta: f64,
    d_beta: f64,
    thrust: f64,
    other: f64,
    n_alpha: f64,
    l_alpha: f64,
    vel: f64,
    // per mode
    psi_g: [f64; 2],
    dpsi_g: [f64; 2],
    psi_s: [f64; 2],
    dpsi_rg: [f64; 2],
    w_b: [f64; 2],
    z_b: [f64; 2],
    l_rg: f64,
}

fn data() -> Planar {
    Planar {
        m_v: 50_000.0,
        i_v: 2.0e6,
        m_n: 1200.0,
        i_n: 900.0,
        l_g: 12.0,
        l_n: 1.0,
        m_s: 3000.0,
        l_s: 6.0,
        w_s: 2.0 * std::f64::consts::PI * 0.9,
        z_s: 0.01,
        k_beta: 2.0e5,
        d_beta: 1.0e3,
        thrust: 1.0e6,
        other: 2.0e5,
        n_alpha: 40_000.0 * 8.0 * 2.5,
        l_alpha: 4.0,
        vel: 600.0,
        psi_g: [1.0, 0.8],
        dpsi_g: [0.05, -0.12],
        psi_s: [-0.4, 0.3],
        dpsi_rg: [-0.15, 0.25],
        w_b: [
            2.0 * std::f64::consts::PI * 2.5,
            2.0 * std::f64::consts::PI * 6.0,
        ],
        z_b: [0.005, 0.01],
        l_rg: 15.0,
    }
}

/// The base body is a flexible structure: four lumped masses with rotary inertia.
/// Three carry freely chosen modal participations; the fourth's station makes the
/// origin the CM (eq. 10) and its participations make the modes carry no linear or
/// angular momentum (eq. 11).
struct Derived {
    /// (mass, inertia, station, [ψ per mode], [ψ' per mode])
    base: Vec<(f64, f64, f64, [f64; 2], [f64; 2])>,
    mu: [[f64; 2]; 2],
}

impl Derived {
    fn base_mass(&self) -> f64 {
        self.base.iter().map(|b| b.0).sum()
    }
    fn base_cm(&self) -> f64 {
        self.base.iter().map(|b| b.0 * b.2).sum::<f64>() / self.base_mass()
    }
    /// Base-body pitch inertia about its own CM.
    fn base_inertia(&self) -> f64 {
        let c = self.base_cm();
        self.base
            .iter()
            .map(|b| b.1 + b.0 * (b.2 - c).powi(2))
            .sum()
    }
}

fn derive(p: &Planar) -> Derived {
    let share = p.m_v / 4.0;
    let i_k = p.i_v / 8.0;
    let mut base = vec![
        (share, i_k, -9.0, [0.9, -0.7], [0.04, 0.10]),
        (share, i_k, -3.0, [-0.5, 0.6], [0.08, -0.05]),
        (share, i_k, 5.0, [-0.6, -0.2], [-0.02, 0.09]),
    ];
    let first: f64 =
        base.iter().map(|b| b.0 * b.2).sum::<f64>() + p.m_s * p.l_s - p.m_n * (p.l_g + p.l_n);
    let l4 = -first / share;
    let mut psi4 = [0.0; 2];
    let mut dpsi4 = [0.0; 2];
    for k in 0..2 {
        let gam = p.psi_g[k] - p.l_n * p.dpsi_g[k];
        let lin: f64 =
            base.iter().map(|b| b.0 * b.3[k]).sum::<f64>() + p.m_s * p.psi_s[k] + p.m_n * gam;
        psi4[k] = -lin / share;
        // φ̇–η̇ coupling of the Lagrangian set to zero.
        let ang: f64 = base
            .iter()
            .map(|b| b.0 * b.2 * b.3[k] + b.1 * b.4[k])
            .sum::<f64>()
            + share * l4 * psi4[k]
            + p.m_s * p.l_s * p.psi_s[k]
            - p.m_n * (p.l_g + p.l_n) * gam
            + p.i_n * p.dpsi_g[k];
        dpsi4[k] = -ang / i_k;
    }
    base.push((share, i_k, l4, psi4, dpsi4));
    let mut mu = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            let gi = p.psi_g[i] - p.l_n * p.dpsi_g[i];
            let gj = p.psi_g[j] - p.l_n * p.dpsi_g[j];
            mu[i][j] = base
                .iter()
                .map(|b| b.0 * b.3[i] * b.3[j] + b.1 * b.4[i] * b.4[j])
                .sum::<f64>()
                + p.m_s * p.psi_s[i] * p.psi_s[j]
                + p.m_n * gi * gj
                + p.i_n * p.dpsi_g[i] * p.dpsi_g[j];
        }
    }
    Derived { base, mu }
}

/// The planar model as E ẋ = A x + B τ, y = C x, states
/// [φ, β, ξ, η1, η2, w_T, φ̇, β̇, ξ̇, η̇1, η̇2]. `extra_slosh_moment` adds the classical
/// textbook term a·m_s·ξ to the pitch equation (docs/theory.md, planar equations); `nozzle_pendulum` the
/// accelerating frame's potential on the gimbal-turned nozzle CM (docs/theory.md, the accelerating frame).
fn planar_model(
    p: &Planar,
    accel: f64,
    extra_slosh_moment: bool,
    nozzle_pendulum: bool,
) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>, DVector<f64>) {
    let d = derive(p);
    // Velocity-influence rows over q̇ = (ż_B, φ̇, β̇, ξ̇, η̇1, η̇2).
    let vel_s = [1.0, p.l_s, 0.0, 1.0, p.psi_s[0], p.psi_s[1]];
    let g0 = p.psi_g[0] - p.l_n * p.dpsi_g[0];
    let g1 = p.psi_g[1] - p.l_n * p.dpsi_g[1];
    let vel_n = [1.0, -(p.l_g + p.l_n), -p.l_n, 0.0, g0, g1];
    let rot_n = [0.0, 1.0, 1.0, 0.0, p.dpsi_g[0], p.dpsi_g[1]];
    let mut m = DMatrix::<f64>::zeros(6, 6);
    for (mk, ik, lk, psi, dpsi) in &d.base {
        let vel = [1.0, *lk, 0.0, 0.0, psi[0], psi[1]];
        let rot = [0.0, 1.0, 0.0, 0.0, dpsi[0], dpsi[1]];
        for i in 0..6 {
            for j in 0..6 {
                m[(i, j)] += mk * vel[i] * vel[j] + ik * rot[i] * rot[j];
            }
        }
    }
    for i in 0..6 {
        for j in 0..6 {
            m[(i, j)] += p.m_s * vel_s[i] * vel_s[j]
                + p.m_n * vel_n[i] * vel_n[j]
                + p.i_n * rot_n[i] * rot_n[j];
        }
    }
    // Positions q = (φ, β, ξ, η1, η2) → force rows over 6 equations; velocity
    // columns (w_T, φ̇, β̇, ξ̇, η̇1, η̇2).
    let mut kq = DMatrix::<f64>::zeros(6, 5);
    let mut kv = DMatrix::<f64>::zeros(6, 6);
    // Springs and dampers.
    kq[(2, 1)] -= p.k_beta;
    kv[(2, 2)] -= p.d_beta;
    kq[(3, 2)] -= p.m_s * p.w_s * p.w_s;
    kv[(3, 3)] -= p.m_s * 2.0 * p.z_s * p.w_s;
    for k in 0..2 {
        kq[(4 + k, 3 + k)] -= d.mu[k][k] * p.w_b[k] * p.w_b[k];
        kv[(4 + k, 4 + k)] -= 2.0 * p.z_b[k] * p.w_b[k] * d.mu[k][k];
    }
    // Thrust: lateral force T(β + ψ'_g η) at the gimbal, virtual displacement
    // δz − l_g δφ + ψ_g δη.
    let at_gimbal = [1.0, -p.l_g, 0.0, 0.0, p.psi_g[0], p.psi_g[1]];
    let thrust_on_q = [
        0.0,
        p.thrust,
        0.0,
        p.thrust * p.dpsi_g[0],
        p.thrust * p.dpsi_g[1],
    ];
    for i in 0..6 {
        for j in 0..5 {
            kq[(i, j)] += at_gimbal[i] * thrust_on_q[j];
        }
    }
    // Aero: N_α(φ − w_T/V) up, at l_α.
    let at_cp = [1.0, p.l_alpha, 0.0, 0.0, 0.0, 0.0];
    for i in 0..6 {
        kq[(i, 0)] += at_cp[i] * p.n_alpha;
        kv[(i, 0)] -= at_cp[i] * p.n_alpha / p.vel;
    }
    // Trajectory: M[:, z](z̈_T − aφ) → +M[:, z] a φ on the right.
    for i in 0..6 {
        kq[(i, 0)] += m[(i, 0)] * accel;
    }
    if extra_slosh_moment {
        kq[(1, 2)] += accel * p.m_s;
    }
    // The field −m a (aft) on the nozzle CM, l_n aft of the gimbal along the nozzle
    // axis, turned by φ + β: its axial station is −l_g − l_n cos(φ + β) (the φ part
    // reaches it through the trajectory term above), so the potential V = m_n a X
    // gains ½ a m_n l_n β² + a m_n l_n φ β beyond the paper's: −a m_n l_n β on the
    // gimbal and the pitch equations (symmetric, like every potential's stiffness;
    // restoring for an aft CM: the nozzle hangs like a pendulum).
    if nozzle_pendulum {
        kq[(1, 1)] -= accel * p.m_n * p.l_n;
        kq[(2, 1)] -= accel * p.m_n * p.l_n;
    }
    let mut e = DMatrix::<f64>::identity(11, 11);
    e.view_mut((5, 5), (6, 6)).copy_from(&m);
    let mut a = DMatrix::<f64>::zeros(11, 11);
    for k in 0..5 {
        a[(k, 6 + k)] = 1.0;
    }
    a.view_mut((5, 0), (6, 5)).copy_from(&kq);
    a.view_mut((5, 5), (6, 6)).copy_from(&kv);
    let mut b = DVector::<f64>::zeros(11);
    b[5 + 2] = 1.0;
    let mut c = DVector::<f64>::zeros(11);
    c[6] = 1.0;
    c[9] = p.dpsi_rg[0];
    c[10] = p.dpsi_rg[1];
    (e, a, b, c)
}

fn siso(e: &DMatrix<f64>, a: &DMatrix<f64>, b: &DVector<f64>, c: &DVector<f64>, w: f64) -> C {
    let lhs = e.map(|x| C::new(0.0, w * x)) - a.map(|x| C::new(x, 0.0));
    let x = lhs
        .lu()
        .solve(&b.map(|x| C::new(x, 0.0)))
        .expect("nonsingular");
    c.map(|x| C::new(x, 0.0)).dot(&x)
}

/// The same vehicle as a 3-axis flexmc vehicle file, with the structural origin
/// placed `x0` behind the CM so the CM computation is exercised.
fn vehicle3d(p: &Planar, x0: f64) -> VehicleFile {
    let d = derive(p);
    let st = |l: f64| [l + x0, 0.0, 0.0];
    let zero2 = || vec![0.0, 0.0];
    VehicleFile {
        name: "planar".into(),
        description: String::new(),
        base: BaseBody {
            mass_kg: d.base_mass(),
            cm_m: st(d.base_cm()),
            inertia_kg_m2: diag(0.5e6, d.base_inertia(), d.base_inertia()),
        },
        gridpoints: vec![
            gridpoint(
                "gimbal",
                st(-p.l_g),
                vec![zero2(), zero2(), vec![-p.psi_g[0], -p.psi_g[1]]],
                vec![zero2(), vec![p.dpsi_g[0], p.dpsi_g[1]], zero2()],
            ),
            gridpoint(
                "tank",
                st(p.l_s),
                vec![zero2(), zero2(), vec![-p.psi_s[0], -p.psi_s[1]]],
                vec![zero2(), zero2(), zero2()],
            ),
            gridpoint(
                "imu",
                st(p.l_rg),
                vec![zero2(), zero2(), zero2()],
                vec![zero2(), vec![p.dpsi_rg[0], p.dpsi_rg[1]], zero2()],
            ),
        ],
        modes: vec![],
        elastic_matrices: Some(ElasticMatrices {
            names: vec!["b1".into(), "b2".into()],
            mass: vec![d.mu[0].to_vec(), d.mu[1].to_vec()],
            stiffness: vec![
                vec![d.mu[0][0] * p.w_b[0] * p.w_b[0], 0.0],
                vec![0.0, d.mu[1][1] * p.w_b[1] * p.w_b[1]],
            ],
            damping: vec![
                vec![2.0 * p.z_b[0] * p.w_b[0] * d.mu[0][0], 0.0],
                vec![0.0, 2.0 * p.z_b[1] * p.w_b[1] * d.mu[1][1]],
            ],
        }),
        effectors: vec![Effector {
            name: "n1".into(),
            kind: EffectorKind::Nozzle,
            gridpoint: "gimbal".into(),
            hinge_m: None,
            hinge_axes: vec![[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            hinge_names: vec![],
            gimbal: None,
            mass_kg: p.m_n,
            cm_offset_m: [-p.l_n, 0.0, 0.0],
            inertia_kg_m2: diag(300.0, p.i_n, p.i_n),
            hinge_stiffness_n_m_rad: vec![p.k_beta, p.k_beta],
            hinge_damping_n_m_s_rad: vec![p.d_beta, p.d_beta],
            thrust_n: Some(p.thrust),
            thrust_dir: Some([1.0, 0.0, 0.0]),
            effectiveness_m2_per_rad: vec![],
        }],
        slosh: vec![Slosh {
            name: "s1".into(),
            gridpoints: vec!["tank".into()],
            position_m: st(p.l_s),
            mass_kg: p.m_s,
            inertia_kg_m2: [[0.0; 3]; 3],
            freq_hz: p.w_s / (2.0 * std::f64::consts::PI),
            damping: p.z_s,
            axis: [1.0, 0.0, 0.0],
        }],
        sensors: vec![Sensor {
            name: "rg".into(),
            kind: SensorKind::RateGyro,
            gridpoint: "imu".into(),
            position_m: None,
        }],
        conditions: vec![FlightCondition {
            name: "c".into(),
            velocity_m_s: p.vel,
            dynamic_pressure_pa: 40_000.0,
            density_kg_m3: None,
            axial_force_other_n: p.other,
            aero: Some(Aero {
                cn_alpha: Some(2.5),
                ref_area_m2: Some(8.0),
                cp_m: Some(st(p.l_alpha)),
                ..Default::default()
            }),
        }],
        control: None,
        beam: None,
        modal: None,
        // The paper-verification checks run the paper's model; the exact-fidelity
        // check sets Exact.
        model: flexmc::schema::vehicle::ModelSettings {
            fidelity: flexmc::schema::vehicle::Fidelity::Paper,
        },
    }
}

fn grid() -> Vec<f64> {
    flexmc::frequency::response::log_grid_rad_s(0.01, 50.0, 240)
}

fn flexmc_response(def: VehicleFile) -> Vec<C> {
    let v = build(def);
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let out = m.output_index("rg_y_rad_s").unwrap();
    let inp = m.input_index("n1_pitch_torque_n_m").unwrap();
    grid()
        .iter()
        .map(|&w| flexmc::frequency::response::response(&m, w).unwrap()[(out, inp)])
        .collect()
}

fn planar_response(p: &Planar, accel: f64, classical: bool) -> Vec<C> {
    planar_response_with(p, accel, classical, false)
}

fn planar_response_with(p: &Planar, accel: f64, classical: bool, pendulum: bool) -> Vec<C> {
    let (e, a, b, c) = planar_model(p, accel, classical, pendulum);
    grid().iter().map(|&w| siso(&e, &a, &b, &c, w)).collect()
}

fn max_rel(a: &[C], b: &[C]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).norm() / y.norm())
        .fold(0.0, f64::max)
}

#[test]
fn planar_lagrangian_matches_3axis_model() {
    let p = data();
    let m_t = derive(&p).base_mass() + p.m_n + p.m_s;
    let accel = (p.thrust + p.other) / m_t;
    let reference = planar_response(&p, accel, false);
    for x0 in [0.0, 37.5] {
        let ours = flexmc_response(vehicle3d(&p, x0));
        let err = max_rel(&ours, &reference);
        println!("structural origin offset {x0} m: max relative difference {err:.3e} over {} frequencies", reference.len());
        assert!(
            err <= 1e-8,
            "3-axis model differs from the planar Lagrangian by {err:e}"
        );
    }
}

#[test]
fn yaw_channel_is_decoupled_for_planar_parameterization() {
    let p = data();
    let v = build(vehicle3d(&p, 0.0));
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let inp = m.input_index("n1_pitch_torque_n_m").unwrap();
    let yaw = m.output_index("rg_z_rad_s").unwrap();
    let roll = m.output_index("rg_x_rad_s").unwrap();
    for w in [0.3, 3.0, 30.0] {
        let g = flexmc::frequency::response::response(&m, w).unwrap();
        assert!(g[(yaw, inp)].norm() < 1e-14 && g[(roll, inp)].norm() < 1e-14);
    }
}

/// Comparison with the classical textbook planar form (docs/theory.md, planar equations). The one term
/// the textbook form has and the paper's model lacks is the axial-acceleration
/// moment of a displaced slosh mass, a·Σ m_s ξ_s in the pitch equation (the paper's
/// energy has no potential of the accelerating frame; its trajectory transformation
/// (35) acts on the CM only). Conversely the paper keeps terms the short textbook form
/// lists only as "…": the thrust follower T ψ'_g η, the nozzle rotary inertia about
/// the hinge in the bending equation, and slosh–bending coupling; those are in the
/// planar Lagrangian above too, so they are not a difference here.
#[test]
fn classical_textbook_form_differs_only_by_axial_acceleration_moment() {
    let p = data();
    let m_t = derive(&p).base_mass() + p.m_n + p.m_s;
    let accel = (p.thrust + p.other) / m_t;
    let ours = flexmc_response(vehicle3d(&p, 0.0));
    let classical = planar_response(&p, accel, true);
    let w = grid();
    let bands = [(0.01, 0.1), (0.1, 1.0), (1.0, 10.0), (10.0, 50.01)];
    println!("|flexmc − classical| / |classical| of rate-gyro/gimbal-torque, a = {accel:.3} m/s²:");
    let mut per_band = Vec::new();
    for (lo, hi) in bands {
        let mut worst: f64 = 0.0;
        for (k, wk) in w.iter().enumerate() {
            let f = wk / (2.0 * std::f64::consts::PI);
            if f >= lo && f < hi {
                worst = worst.max((ours[k] - classical[k]).norm() / classical[k].norm());
            }
        }
        println!("  {lo:>5} – {hi:>5} Hz: {worst:.3e}");
        per_band.push(worst);
    }
    // The term is a stiffness on ξ in the pitch equation: it changes the rigid-body
    // and slosh response by a few percent below 10 Hz (measured here: 2.0e-2, 1.4e-2,
    // 1.5e-2 in the three lower bands) and fades above (1.5e-6 in 10–50 Hz), where
    // inertia dominates.
    assert!(
        per_band[..3].iter().all(|d| *d > 1e-3),
        "expected a visible low-frequency difference"
    );
    assert!(
        per_band[3] < 1e-4,
        "expected the difference to fade at high frequency"
    );
    // With no axial acceleration the term vanishes and the models coincide.
    let p0 = Planar {
        thrust: 0.0,
        other: 0.0,
        ..data()
    };
    let ours0 = flexmc_response(vehicle3d(&p0, 0.0));
    let classical0 = planar_response(&p0, 0.0, true);
    let err0 = max_rel(&ours0, &classical0);
    println!("  with a = 0: {err0:.3e}");
    assert!(err0 <= 1e-8);
}

/// With the base body's four lumped masses on gridpoints, the vehicle file itself
/// shows the planar modes satisfy eq. (11) and μ equals eq. (27); breaking one
/// participation is reported.
#[test]
fn lumped_base_masses_check_eq11_and_eq27() {
    let p = data();
    let d = derive(&p);
    let with_masses = |scale_first: f64| {
        let mut def = vehicle3d(&p, 3.0);
        for (k, (mk, ik, lk, psi, dpsi)) in d.base.iter().enumerate() {
            let f = if k == 0 { scale_first } else { 1.0 };
            let mut g = gridpoint(
                &format!("b{k}"),
                [lk + 3.0, 0.0, 0.0],
                vec![
                    vec![0.0, 0.0],
                    vec![0.0, 0.0],
                    vec![-psi[0] * f, -psi[1] * f],
                ],
                vec![vec![0.0, 0.0], vec![dpsi[0], dpsi[1]], vec![0.0, 0.0]],
            );
            g.mass_kg = *mk;
            g.inertia_kg_m2 = diag(0.0, *ik, *ik);
            def.gridpoints.push(g);
        }
        build(def)
    };
    let v = with_masses(1.0);
    assert!(v.warnings.is_empty(), "{:?}", v.warnings);
    let mu27 = v.mu_eq27.as_ref().unwrap();
    for i in 0..2 {
        for j in 0..2 {
            assert!((mu27[(i, j)] - d.mu[i][j]).abs() < 1e-9 * d.mu[0][0]);
        }
    }
    let bad = with_masses(1.2);
    assert!(
        bad.warnings.iter().any(|w| w.contains("eq. 11")),
        "{:?}",
        bad.warnings
    );
    assert!(
        bad.warnings.iter().any(|w| w.contains("eq. (27)")),
        "{:?}",
        bad.warnings
    );
}

/// At `exact` fidelity flexmc is the planar Lagrangian with the
/// accelerating frame's potential on every displaced mass — the classical textbook
/// slosh moment a·m_s·ξ and the nozzle pendulum −a m_n l_n β on the gimbal and pitch
/// equations, both derived in `planar_model` — to 1e-8 at a ≠ 0, wherever the
/// structural origin is; the paper's model differs from it at the percent level.
#[test]
fn exact_fidelity_equals_the_planar_lagrangian_with_the_accelerating_frame_potential() {
    let p = data();
    let m_t = derive(&p).base_mass() + p.m_n + p.m_s;
    let accel = (p.thrust + p.other) / m_t;
    let reference = planar_response_with(&p, accel, true, true);
    for x0 in [0.0, 37.5] {
        let mut def = vehicle3d(&p, x0);
        def.model.fidelity = flexmc::schema::vehicle::Fidelity::Exact;
        let err = max_rel(&flexmc_response(def), &reference);
        println!("exact fidelity, origin offset {x0} m: max relative difference {err:.3e}");
        assert!(err <= 1e-8, "exact model vs planar Lagrangian: {err:e}");
    }
    let paper = max_rel(&flexmc_response(vehicle3d(&p, 0.0)), &reference);
    println!("paper fidelity vs the same reference: {paper:.3e}");
    assert!(paper > 1e-3, "the terms are visible: {paper:e}");
}
