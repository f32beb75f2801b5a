//! Beam mode generator against Euler–Bernoulli and bar/shaft theory, orthonormality,
//! rigid-body removal, and use in a vehicle file.

use flexmc::model::beam::*;
use std::f64::consts::PI;

const L: f64 = 40.0;
const MPL: f64 = 1000.0; // kg/m
const EI: f64 = 2.0e9;
const GJ: f64 = 1.0e9;
const EA: f64 = 2.0e9;
const IPL: f64 = 800.0; // polar inertia per length, kg m²/m

fn uniform(n_el: usize) -> BeamFile {
    let h = L / n_el as f64;
    BeamFile {
        name: "uniform".into(),
        stations: (0..=n_el)
            .map(|i| {
                let share = if i == 0 || i == n_el { 0.5 } else { 1.0 };
                Station {
                    name: Some(format!("n{i}")),
                    x_m: i as f64 * h,
                    mass_kg: MPL * h * share,
                    inertia_kg_m2: [IPL * h * share, 0.0, 0.0],
                    ei_n_m2: (i < n_el).then_some([EI, EI]),
                    gj_n_m2: (i < n_el).then_some(GJ),
                    ea_n: (i < n_el).then_some(EA),
                }
            })
            .collect(),
    }
}

#[test]
fn free_free_uniform_beam_matches_euler_bernoulli() {
    let b = solve(&uniform(150), 30, "uniform").unwrap();
    assert_eq!(b.rigid_removed, 6, "three translations and three rotations");
    let bl = [4.7300, 7.8532, 10.9956];
    for plane in ["bend_pitch", "bend_yaw"] {
        for (k, b_l) in bl.iter().enumerate() {
            let exact = b_l * b_l * (EI / (MPL * L.powi(4))).sqrt() / (2.0 * PI);
            let m = b
                .modes
                .iter()
                .find(|m| m.name == format!("{plane}{}", k + 1))
                .unwrap();
            let err = (m.freq_hz - exact).abs() / exact;
            println!(
                "{plane}{}: {:.5} Hz vs Euler–Bernoulli {exact:.5} Hz ({:.3} %)",
                k + 1,
                m.freq_hz,
                100.0 * err
            );
            assert!(err < 0.005);
        }
    }
    // Torsion and axial: ω_n = nπ/L √(GJ/i_p), √(EA/m').
    let t1 = b.modes.iter().find(|m| m.name == "torsion1").unwrap();
    let t_exact = PI / L * (GJ / IPL).sqrt() / (2.0 * PI);
    assert!(
        (t1.freq_hz - t_exact).abs() / t_exact < 0.005,
        "{} vs {t_exact}",
        t1.freq_hz
    );
    let a1 = b.modes.iter().find(|m| m.name == "axial1").unwrap();
    let a_exact = PI / L * (EA / MPL).sqrt() / (2.0 * PI);
    assert!(
        (a1.freq_hz - a_exact).abs() / a_exact < 0.005,
        "{} vs {a_exact}",
        a1.freq_hz
    );
}

#[test]
fn modes_are_mass_orthonormal_and_satisfy_the_eigenproblem() {
    let b = solve(&uniform(60), 10, "uniform").unwrap();
    let phi = &b.shapes;
    let m = nalgebra::DMatrix::from_diagonal(&b.mass);
    let g = phi.transpose() * &m * phi;
    let dev = (g - nalgebra::DMatrix::<f64>::identity(10, 10)).abs().max();
    println!("max |ΦᵀMΦ − I| = {dev:.2e}");
    assert!(dev < 1e-10);
    // Stiffness is diagonalized by the same shapes: ΦᵀKΦ = diag(ω²).
    let kk = phi.transpose() * &b.stiffness * phi;
    for (i, md) in b.modes.iter().enumerate() {
        let w2 = (2.0 * PI * md.freq_hz).powi(2);
        assert!((kk[(i, i)] - w2).abs() < 1e-8 * w2);
        for j in 0..10 {
            if j != i {
                assert!(kk[(i, j)].abs() < 1e-8 * w2);
            }
        }
    }
    // Orthogonal to the rigid-body modes: no linear or angular momentum (eq. 11).
    for md in &b.modes {
        let mut lin = [0.0; 3];
        let mut ang_z = 0.0;
        let mut ang_y = 0.0;
        for (i, x) in b.x_m.iter().enumerate() {
            for d in 0..3 {
                lin[d] += b.masses[i] * md.phi[(d, i)];
            }
            ang_z += b.masses[i] * x * md.phi[(1, i)];
            ang_y += -b.masses[i] * x * md.phi[(2, i)];
        }
        let scale = (b.masses.iter().sum::<f64>()).sqrt();
        assert!(
            lin.iter().all(|l| l.abs() < 1e-9 * scale),
            "{} {:?}",
            md.name,
            lin
        );
        assert!(ang_z.abs() < 1e-9 * scale * L && ang_y.abs() < 1e-9 * scale * L);
    }
}

#[test]
fn generated_modes_make_a_consistent_vehicle() {
    let b = solve(&uniform(40), 6, "uniform").unwrap();
    let modes = to_toml(&b, 0.005);
    let text = format!(
        "name = \"beam-vehicle\"\n[base]\nmass_kg = {}\ncm_m = [{}, 0.0, 0.0]\ninertia_kg_m2 = [[{}, 0.0, 0.0], [0.0, {}, 0.0], [0.0, 0.0, {}]]\n\n{modes}\n[[conditions]]\nname = \"c\"\nvelocity_m_s = 100.0\ndynamic_pressure_pa = 0.0\n",
        MPL * L,
        L / 2.0,
        IPL * L,
        MPL * L.powi(3) / 12.0 * (1.0 + 2.0 / (40.0 * 40.0)),
        MPL * L.powi(3) / 12.0 * (1.0 + 2.0 / (40.0 * 40.0)),
    );
    let def = flexmc::model::vehicle::parse_toml(&text, "beam-vehicle").unwrap();
    let v = flexmc::model::vehicle::Vehicle::new(def, "beam-vehicle").unwrap();
    // No eq. (11) or eq. (27) warnings: the shapes are orthogonal and mass-normalized.
    assert!(
        v.warnings.iter().all(|w| !w.contains("eq.")),
        "{:?}",
        v.warnings
    );
    let mu27 = v.mu_eq27.clone().unwrap();
    assert!(
        (mu27 - nalgebra::DMatrix::<f64>::identity(6, 6))
            .abs()
            .max()
            < 1e-9
    );
}

#[test]
fn bad_beam_input_is_rejected() {
    let mut b = uniform(4);
    b.stations[2].x_m = b.stations[1].x_m;
    let e = solve(&b, 2, "b.toml").unwrap_err().to_string();
    assert!(
        e.contains("stations[2].x_m") && e.contains("increasing"),
        "{e}"
    );
    let mut b = uniform(4);
    b.stations[1].ei_n_m2 = None;
    let e = solve(&b, 2, "b.toml").unwrap_err().to_string();
    assert!(e.contains("stations[1].ei_n_m2"), "{e}");
    let mut b = uniform(4);
    b.stations[3].mass_kg = -1.0;
    let e = solve(&b, 2, "b.toml").unwrap_err().to_string();
    assert!(
        e.contains("stations[3].mass_kg") && e.contains("positive"),
        "{e}"
    );
    let e = solve(&uniform(4), 100, "b.toml").unwrap_err().to_string();
    assert!(e.contains("only"), "{e}");
}

#[test]
fn beam_cli_writes_modes_toml() {
    let d = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("beam_cli");
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let f = d.join("beam.toml");
    std::fs::write(&f, toml::to_string(&uniform(30)).unwrap()).unwrap();
    let out = d.join("modes.toml");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args([
            "beam",
            f.to_str().unwrap(),
            "--modes",
            "4",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    assert_eq!(v["modes"].as_array().unwrap().len(), 4);
    assert_eq!(v["gridpoints"].as_array().unwrap().len(), 31);
    assert_eq!(v["gridpoints"][0]["phi"].as_array().unwrap().len(), 3);
    // Bad input: no file written.
    std::fs::write(&f, "name = \"x\"\nstations = []\n").unwrap();
    let bad = d.join("bad.toml");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args([
            "beam",
            f.to_str().unwrap(),
            "--modes",
            "4",
            "--out",
            bad.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!o.status.success() && !bad.exists());
    assert!(String::from_utf8_lossy(&o.stderr).contains("at least two stations"));
}

/// `Keep::PerKind` keeps the lowest modes of each kind — the same modes, names,
/// frequencies and shapes as a long lowest-first list filtered by kind — and the
/// bending ones are the Euler–Bernoulli free-free modes (β L = 4.7300, 7.8532, 10.9956).
#[test]
fn per_kind_selection_is_the_lowest_of_each_kind() {
    let b = uniform(150);
    let all = solve(&b, 60, "uniform").unwrap();
    let want = [1, 3, 2, 2]; // axial, bend_yaw, bend_pitch, torsion
    let sel = solve_keep(&b, Keep::PerKind(want), "uniform").unwrap();
    assert_eq!(sel.modes.len(), 8);
    let expected: Vec<&BeamMode> = all
        .modes
        .iter()
        .filter(|m| {
            let (kind, rank) = m
                .name
                .split_at(m.name.find(|c: char| c.is_ascii_digit()).unwrap());
            let k = KINDS.iter().position(|x| *x == kind).unwrap();
            rank.parse::<usize>().unwrap() <= want[k]
        })
        .collect();
    assert_eq!(expected.len(), 8, "the long list holds all of them");
    for (a, b) in sel.modes.iter().zip(&expected) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.freq_hz, b.freq_hz);
        assert_eq!(a.phi, b.phi);
        assert_eq!(a.psi, b.psi);
    }
    for (k, b_l) in [4.7300f64, 7.8532, 10.9956].iter().enumerate() {
        let exact = b_l * b_l * (EI / (MPL * L.powi(4))).sqrt() / (2.0 * PI);
        let m = sel
            .modes
            .iter()
            .find(|m| m.name == format!("bend_yaw{}", k + 1))
            .unwrap();
        assert!(
            (m.freq_hz - exact).abs() / exact < 0.005,
            "{} vs {exact}",
            m.freq_hz
        );
    }
    let e = solve_keep(&uniform(4), Keep::PerKind([0, 9, 0, 0]), "b.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("bend_yaw") && e.contains("of 9"), "{e}");
}
