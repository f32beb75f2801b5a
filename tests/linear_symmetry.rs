//! Symmetry, axis coupling and derived-quantity checks against hand calculations.

mod common;

use common::*;
use flexmc::dynamics::linear::{assemble, LinearOptions};
use flexmc::frequency::response::{response, state_response};
use flexmc::model::vehicle::*;
use flexmc::schema::vehicle::*;
use nalgebra::{Complex, Matrix3, Vector3};

type C = Complex<f64>;

fn greensite() -> VehicleFile {
    let text = std::fs::read_to_string("dispersions/vehicles/greensite-maxq.toml").unwrap();
    parse_toml(&text, "greensite").unwrap()
}

#[test]
fn axisymmetric_vehicle_has_identical_pitch_and_yaw() {
    let v = build(greensite());
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let (up, uy) = (
        m.input_index("engine_pitch_torque_n_m").unwrap(),
        m.input_index("engine_yaw_torque_n_m").unwrap(),
    );
    let pairs = [("rg_y_rad_s", "rg_z_rad_s"), ("ins_y_rad", "ins_z_rad")];
    for w in flexmc::frequency::response::log_grid_rad_s(0.01, 50.0, 120) {
        let g = response(&m, w).unwrap();
        for (py, yy) in pairs {
            let (a, b) = (
                g[(m.output_index(py).unwrap(), up)],
                g[(m.output_index(yy).unwrap(), uy)],
            );
            assert!(
                (a - b).norm() <= 1e-10 * a.norm(),
                "{py} vs {yy} at {w}: {a} {b}"
            );
            // No cross-coupling between the planes.
            let cross = g[(m.output_index(yy).unwrap(), up)];
            assert!(cross.norm() <= 1e-12 * a.norm());
        }
        // The lateral accelerometers mirror with the rotation y → z, z → −y.
        let (ay, az) = (
            m.output_index("acc_y_m_s2").unwrap(),
            m.output_index("acc_z_m_s2").unwrap(),
        );
        assert!((g[(az, up)] + g[(ay, uy)]).norm() <= 1e-10 * g[(az, up)].norm());
    }
}

/// A nozzle offset laterally by d (gimbal at (−l, 0, d)) and canted by κ in the x–z
/// plane: a tilt deflection δ about its tilt axis a₂ = u × ŷ gives the force R δ ŷ
/// (independent of κ) and the moment r_G × f = R δ (−d, 0, −l): roll and yaw. Hand
/// result with a negligible nozzle mass: θ_x/δ = −R d/(J_xx s²), θ_z/δ = −R l/(J_zz s²).
#[test]
fn offset_canted_nozzle_couples_roll_with_hand_calculated_sign_and_size() {
    let (r, l, d, kappa) = (1.0e6, 10.0, 1.5, 6f64.to_radians());
    let mut def = rigid(60_000.0, 3.0e6, l, 1e-6, 0.5, 1e-6, r);
    let u = [kappa.cos(), 0.0, -kappa.sin()];
    let a2 = Vector3::new(u[0], u[1], u[2]).cross(&Vector3::y());
    def.base.inertia_kg_m2 = diag(4.0e5, 3.0e6, 3.2e6);
    let e = &mut def.effectors[0];
    e.hinge_m = Some([-l, 0.0, d]);
    e.thrust_dir = Some(u);
    e.hinge_axes = vec![[0.0, 1.0, 0.0], [a2.x, a2.y, a2.z]];
    e.hinge_names = vec!["rock".into(), "tilt".into()];
    let v = build(def);
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let (sx, sz, st) = (
        m.state_index("roll_rad").unwrap(),
        m.state_index("yaw_rad").unwrap(),
        m.state_index("n1_tilt_rad").unwrap(),
    );
    let ui = m.input_index("n1_tilt_torque_n_m").unwrap();
    let (jxx, jzz) = (v.j_total[(0, 0)], v.j_total[(2, 2)]);
    let (lg, dg) = (-v.effectors[0].r_g.x, v.effectors[0].r_g.z);
    for w in [0.2, 2.0, 20.0] {
        let g = state_response(&m, &[sx, sz, st], w).unwrap();
        let s = C::new(0.0, w);
        let roll = g[(0, ui)] / g[(2, ui)];
        let yaw = g[(1, ui)] / g[(2, ui)];
        let roll_hand = -r * dg / (jxx * s * s);
        let yaw_hand = -r * lg / (jzz * s * s);
        assert!(
            (roll - roll_hand).norm() < 1e-6 * roll_hand.norm(),
            "roll {roll} vs {roll_hand}"
        );
        assert!(
            (yaw - yaw_hand).norm() < 1e-6 * yaw_hand.norm(),
            "yaw {yaw} vs {yaw_hand}"
        );
    }
    // Roll response is positive for a negative gimbal tilt at d > 0: −R d δ.
    assert!(dg > 0.0);
}

fn small_vehicle(offset: [f64; 3]) -> VehicleFile {
    let o = |p: [f64; 3]| [p[0] + offset[0], p[1] + offset[1], p[2] + offset[2]];
    VehicleFile {
        name: "hand".into(),
        description: String::new(),
        base: BaseBody {
            mass_kg: 1000.0,
            cm_m: o([2.0, 0.0, 0.0]),
            inertia_kg_m2: [[300.0, 10.0, 0.0], [10.0, 4000.0, 0.0], [0.0, 0.0, 4100.0]],
        },
        gridpoints: vec![
            gridpoint(
                "g",
                o([-1.0, 0.0, 0.0]),
                vec![vec![0.0], vec![0.2], vec![1.0]],
                vec![vec![0.0], vec![-0.3], vec![0.1]],
            ),
            gridpoint(
                "t",
                o([4.0, 0.5, 0.0]),
                vec![vec![0.0], vec![0.0], vec![-0.5]],
                vec![vec![0.0], vec![0.0], vec![0.0]],
            ),
            gridpoint(
                "imu",
                o([5.0, 0.0, 0.0]),
                vec![vec![0.0], vec![0.1], vec![0.7]],
                vec![vec![0.0], vec![0.2], vec![0.05]],
            ),
        ],
        modes: vec![Mode {
            name: "m1".into(),
            freq_hz: 4.0,
            damping: 0.01,
            gen_mass: 200.0,
        }],
        elastic_matrices: None,
        effectors: vec![{
            let mut n = nozzle("n", "g", o([-1.0, 0.0, 0.0]), 100.0, 0.5, 8.0, 5.0e4);
            n.hinge_stiffness_n_m_rad = vec![1.0e4, 1.0e4];
            n
        }],
        slosh: vec![Slosh {
            name: "s".into(),
            gridpoints: vec!["t".into()],
            position_m: o([4.0, 0.5, 0.0]),
            mass_kg: 50.0,
            inertia_kg_m2: diag(1.0, 2.0, 2.0),
            freq_hz: 1.0,
            damping: 0.02,
            axis: [1.0, 0.0, 0.0],
        }],
        sensors: vec![
            Sensor {
                name: "rg".into(),
                kind: SensorKind::RateGyro,
                gridpoint: "imu".into(),
                position_m: None,
            },
            Sensor {
                name: "acc".into(),
                kind: SensorKind::Accelerometer,
                gridpoint: "imu".into(),
                position_m: None,
            },
        ],
        conditions: vec![FlightCondition {
            name: "c".into(),
            velocity_m_s: 300.0,
            dynamic_pressure_pa: 2.0e4,
            density_kg_m3: None,
            axial_force_other_n: 1.0e3,
            aero: Some(Aero {
                cn_alpha: Some(2.0),
                ref_area_m2: Some(0.5),
                cp_m: Some(o([3.5, 0.0, 0.0])),
                ..Default::default()
            }),
        }],
        control: None,
        beam: None,
        modal: None,
        model: Default::default(),
    }
}

#[test]
fn derived_quantities_match_hand_calculation() {
    let v = build(small_vehicle([0.0; 3]));
    // CM: (1000·2 + 100·(−1.5) + 50·4, 50·0.5, 0) / 1150.
    let m_t = 1150.0;
    let cm = Vector3::new((2000.0 - 150.0 + 200.0) / m_t, 25.0 / m_t, 0.0);
    assert!((v.m_total - m_t).abs() < 1e-12);
    assert!((v.cm_struct - cm).norm() < 1e-12);
    // J_T: each inertia plus m(|r|²I − r rᵀ) about the integrated CM.
    let pa = |m: f64, r: Vector3<f64>| m * (Matrix3::identity() * r.dot(&r) - r * r.transpose());
    let jt = Matrix3::new(300.0, 10.0, 0.0, 10.0, 4000.0, 0.0, 0.0, 0.0, 4100.0)
        + pa(1000.0, Vector3::new(2.0, 0.0, 0.0) - cm)
        + Matrix3::from_diagonal(&Vector3::new(2.4, 8.0, 8.0))
        + pa(100.0, Vector3::new(-1.5, 0.0, 0.0) - cm)
        + Matrix3::from_diagonal(&Vector3::new(1.0, 2.0, 2.0))
        + pa(50.0, Vector3::new(4.0, 0.5, 0.0) - cm);
    assert!(
        (v.j_total - jt).abs().max() < 1e-9,
        "{} vs {}",
        v.j_total,
        jt
    );
    // A hand value of one entry: J_xy gets −m x y from the off-axis slosh mass.
    let jxy = 10.0
        - 1000.0 * (2.0 - cm.x) * (0.0 - cm.y)
        - 100.0 * (-1.5 - cm.x) * (0.0 - cm.y)
        - 50.0 * (4.0 - cm.x) * (0.5 - cm.y);
    assert!((v.j_total[(0, 1)] - jxy).abs() < 1e-9);
    // Γ (eq. 25) = Φ_G − r_e^× Ψ_G with r_e = (−0.5, 0, 0):
    // r_e × Ψ = (−0.5,0,0) × (0,−0.3,0.1) = (0, 0.05, 0.15) → Γ = (0, 0.15, 0.85).
    let g = &v.effectors[0].gamma;
    assert!(
        (g[(0, 0)]).abs() < 1e-15
            && (g[(1, 0)] - 0.15).abs() < 1e-15
            && (g[(2, 0)] - 0.85).abs() < 1e-15
    );
    // Eq. (27) attached part: m_e ΓᵀΓ + Ψᵀ J_cm Ψ + m_s Φ_sᵀΦ_s.
    let mu_att =
        100.0 * (0.15f64.powi(2) + 0.85f64.powi(2)) + (8.0 * 0.09 + 8.0 * 0.01) + 50.0 * 0.25;
    assert!((v.mu_attached[(0, 0)] - mu_att).abs() < 1e-12);
    assert!((v.mu[(0, 0)] - 200.0).abs() < 1e-12);
    // μ (eq. 27) total 200 exceeds the attached 86.1: no consistency warning; the
    // 100 kg nozzle is 8.7 % of the vehicle, beyond the paper's "small effector".
    assert!(
        !v.warnings.iter().any(|w| w.contains("eq. (27)")),
        "{:?}",
        v.warnings
    );
    assert!(
        v.warnings.iter().any(|w| w.contains("8.7 %")),
        "{:?}",
        v.warnings
    );
    // Positions relative to the CM.
    assert!((v.sensors[0].r_y - (Vector3::new(5.0, 0.0, 0.0) - cm)).norm() < 1e-12);
    assert!((v.slosh[0].r_s - (Vector3::new(4.0, 0.5, 0.0) - cm)).norm() < 1e-12);
}

#[test]
fn inconsistent_generalized_mass_is_reported() {
    let mut def = small_vehicle([0.0; 3]);
    def.modes[0].gen_mass = 50.0; // below the 86.1 the nozzle and slosh alone carry
    let v = build(def);
    assert!(
        v.warnings.iter().any(|w| w.contains("eq. (27)")),
        "{:?}",
        v.warnings
    );
}

#[test]
fn moving_the_structural_origin_changes_nothing() {
    let a = assemble(
        &build(small_vehicle([0.0; 3])).condition(0).unwrap(),
        LinearOptions::default(),
    )
    .unwrap();
    let b = assemble(
        &build(small_vehicle([7.0, -2.0, 3.5])).condition(0).unwrap(),
        LinearOptions::default(),
    )
    .unwrap();
    for (x, y) in [
        (&a.e, &b.e),
        (&a.a, &b.a),
        (&a.b, &b.b),
        (&a.c, &b.c),
        (&a.d, &b.d),
    ] {
        let scale = x.abs().max().max(1.0);
        assert!((x - y).abs().max() <= 1e-12 * scale);
    }
}

#[test]
fn generalized_mass_is_symmetric_positive_definite() {
    for def in [small_vehicle([0.0; 3]), greensite()] {
        let m = assemble(&build(def).condition(0).unwrap(), LinearOptions::default()).unwrap();
        // The momenta (12), (18), (20), (23), (29) give a symmetric matrix.
        assert!((&m.e - m.e.transpose()).abs().max() <= 1e-12 * m.e.abs().max());
        assert!(m.mass.clone().cholesky().is_some());
        // Every state, input and output carries a name and a unit.
        assert_eq!(m.states.len(), m.n_states());
        assert!(m
            .states
            .iter()
            .chain(&m.inputs)
            .chain(&m.outputs)
            .all(|c| !c.name.is_empty() && !c.unit.is_empty()));
        // Standard form agrees with the descriptor form.
        let ss = m.standard().unwrap();
        assert!((&m.e * &ss.a - &m.a).abs().max() <= 1e-9 * m.a.abs().max());
        assert!((&m.e * &ss.b - &m.b).abs().max() <= 1e-9);
    }
}

/// An accelerometer at the CM of a rigid vehicle with a negligible nozzle reads the
/// thrust side force over the mass, f/m_T = −R δ ẑ / m_T, and no "gravity-like" a θ
/// term: the trajectory transformation cancels it (v̇_B = v̇_T + a_B^× θ).
#[test]
fn cm_accelerometer_reads_side_force_over_mass() {
    let r = 1.0e6;
    let def = rigid(60_000.0, 3.0e6, 10.0, 1e-6, 0.5, 1e-6, r);
    let cm = build(def.clone()).cm_struct;
    let mut def = def;
    def.sensors.push(Sensor {
        name: "acc".into(),
        kind: SensorKind::Accelerometer,
        gridpoint: "g".into(),
        position_m: Some([cm.x, cm.y, cm.z]),
    });
    let v = build(def);
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let (az, ax) = (
        m.output_index("acc_z_m_s2").unwrap(),
        m.output_index("acc_x_m_s2").unwrap(),
    );
    let u = m.input_index("n1_pitch_torque_n_m").unwrap();
    let sd = m.state_index("n1_pitch_rad").unwrap();
    for w in [0.1, 1.0, 10.0] {
        let g = response(&m, w).unwrap();
        let delta = state_response(&m, &[sd], w).unwrap()[(0, u)];
        let ratio = g[(az, u)] / delta;
        assert!(
            (ratio - C::new(-r / v.m_total, 0.0)).norm() < 1e-6 * r / v.m_total,
            "{ratio}"
        );
        assert!(g[(ax, u)].norm() < 1e-12 * g[(az, u)].norm());
    }
}

/// A sensor tilted nose-up by ε = ψ η about y: its z axis is (sin ε, 0, cos ε) in
/// body axes, so it reads v̇_B,z + a ε from the axial specific force a x̂.
#[test]
fn tilted_accelerometer_sees_axial_acceleration_through_the_local_rotation() {
    let mut def = small_vehicle([0.0; 3]);
    let cm = build(def.clone()).cm_struct;
    let psi_y = 0.2;
    def.gridpoints.push(gridpoint(
        "tilt",
        [cm.x, cm.y, cm.z],
        vec![vec![0.0], vec![0.0], vec![0.0]],
        vec![vec![0.0], vec![psi_y], vec![0.0]],
    ));
    def.sensors.push(Sensor {
        name: "acc0".into(),
        kind: SensorKind::Accelerometer,
        gridpoint: "tilt".into(),
        position_m: None,
    });
    let v = build(def);
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let a = m.accel_b.x;
    assert!(a > 0.0);
    let y = m.output_index("acc0_z_m_s2").unwrap();
    let (svz, sth, seta) = (
        m.state_index("vt_z_m_s").unwrap(),
        m.state_index("pitch_rad").unwrap(),
        m.state_index("m1_eta").unwrap(),
    );
    let u = m.input_index("n_pitch_torque_n_m").unwrap();
    for w in [0.5, 5.0, 25.0] {
        let g = response(&m, w).unwrap()[(y, u)];
        let st = state_response(&m, &[svz, sth, seta], w).unwrap();
        let vb_dot_z = C::new(0.0, w) * st[(0, u)] + a * st[(1, u)];
        let expect = vb_dot_z + a * psi_y * st[(2, u)];
        assert!(
            (g - expect).norm() < 1e-9 * expect.norm(),
            "{g} vs {expect}"
        );
    }
}

/// The margins path's single-factorization assembly gives the same model and
/// standard form, bit for bit, as assembling and then forming the standard form —
/// with accelerometer outputs (whose ẋ terms need the standard form during assembly)
/// and without.
#[test]
fn assemble_standard_is_assemble_then_standard() {
    use flexmc::dynamics::linear::assemble_standard;
    let mut with_accelerometers = 0;
    for file in [
        "dispersions/vehicles/greensite-maxq.toml",
        "dispersions/vehicles/fin-missile.toml",
        "dispersions/vehicles/heavy-lift-maxq.toml",
    ] {
        let v = flexmc::model::vehicle::load(file).unwrap();
        let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
        let ss = m.standard().unwrap();
        let (m2, ss2) =
            assemble_standard(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
        for (x, y) in [
            (&m.e, &m2.e),
            (&m.a, &m2.a),
            (&m.b, &m2.b),
            (&m.c, &m2.c),
            (&m.d, &m2.d),
            (&ss.a, &ss2.a),
            (&ss.b, &ss2.b),
            (&ss.c, &ss2.c),
            (&ss.d, &ss2.d),
        ] {
            assert_eq!(x, y, "{file}");
        }
        if v.sensors
            .iter()
            .any(|s| s.kind == SensorKind::Accelerometer)
        {
            with_accelerometers += 1;
        }
    }
    assert!(
        with_accelerometers > 0,
        "no shipped vehicle has accelerometers"
    );
}
