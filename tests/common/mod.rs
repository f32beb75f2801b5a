//! Vehicle builders shared by the integration tests.
#![allow(dead_code)]

pub mod fem;
pub mod linear;
pub mod op2;
pub mod solver_blocks;

use flexmc::model::vehicle::*;
use flexmc::schema::vehicle::*;

pub fn diag(a: f64, b: f64, c: f64) -> [[f64; 3]; 3] {
    [[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]]
}

pub fn gridpoint(name: &str, pos: [f64; 3], phi: Vec<Vec<f64>>, psi: Vec<Vec<f64>>) -> Gridpoint {
    Gridpoint {
        name: name.into(),
        position_m: pos,
        phi,
        psi,
        mass_kg: 0.0,
        inertia_kg_m2: [[0.0; 3]; 3],
        station: None,
        fem_grid: None,
    }
}

pub fn nozzle(
    name: &str,
    gp: &str,
    hinge: [f64; 3],
    mass: f64,
    l_e: f64,
    i_cm: f64,
    thrust: f64,
) -> Effector {
    Effector {
        name: name.into(),
        kind: EffectorKind::Nozzle,
        gridpoint: gp.into(),
        hinge_m: Some(hinge),
        hinge_axes: vec![[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        hinge_names: vec!["pitch".into(), "yaw".into()],
        gimbal: None,
        mass_kg: mass,
        cm_offset_m: [-l_e, 0.0, 0.0],
        inertia_kg_m2: diag(0.3 * i_cm, i_cm, i_cm),
        hinge_stiffness_n_m_rad: vec![0.0, 0.0],
        hinge_damping_n_m_s_rad: vec![0.0, 0.0],
        thrust_n: Some(thrust),
        thrust_dir: Some([1.0, 0.0, 0.0]),
        effectiveness_m2_per_rad: vec![],
    }
}

pub fn condition(v: f64, q: f64, other: f64, aero: Option<Aero>) -> FlightCondition {
    FlightCondition {
        name: "c".into(),
        velocity_m_s: v,
        dynamic_pressure_pa: q,
        density_kg_m3: None,
        axial_force_other_n: other,
        aero,
    }
}

/// Rigid vehicle: base body plus one nozzle, no modes, no slosh, no aero.
pub fn rigid(
    m_v: f64,
    j_v: f64,
    l_c: f64,
    m_e: f64,
    l_e: f64,
    i_e: f64,
    thrust: f64,
) -> VehicleFile {
    VehicleFile {
        name: "rigid".into(),
        description: String::new(),
        base: BaseBody {
            mass_kg: m_v,
            cm_m: [0.0, 0.0, 0.0],
            inertia_kg_m2: diag(0.2 * j_v, j_v, j_v),
        },
        gridpoints: vec![gridpoint("g", [-l_c, 0.0, 0.0], vec![], vec![])],
        modes: vec![],
        elastic_matrices: None,
        effectors: vec![nozzle("n1", "g", [-l_c, 0.0, 0.0], m_e, l_e, i_e, thrust)],
        slosh: vec![],
        sensors: vec![Sensor {
            name: "rg".into(),
            kind: SensorKind::RateGyro,
            gridpoint: "g".into(),
            position_m: None,
        }],
        conditions: vec![condition(1000.0, 0.0, 0.0, None)],
        control: None,
        beam: None,
        modal: None,
        model: Default::default(),
    }
}

pub fn build(def: VehicleFile) -> Vehicle {
    Vehicle::new(def, "test-vehicle").expect("valid test vehicle")
}

/// A fresh scratch directory under the test target dir.
pub fn scratch(group: &str, name: &str) -> std::path::PathBuf {
    let d = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(group)
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `flexmc run ARGS` (SLURM variables cleared): (success, stdout, stderr).
pub fn flexmc_run(args: &[&str]) -> (bool, String, String) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .arg("run")
        .args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

/// Array data compared by value.
#[derive(Debug, PartialEq)]
pub struct Col(pub arrow_data::ArrayData);

/// Column data of the named tables of a dataset, in part order (metadata excluded:
/// it carries the creation time).
pub fn dataset_columns(dir: &std::path::Path, tables: &[&str]) -> Vec<(String, Vec<Col>)> {
    tables
        .iter()
        .map(|t| {
            let batches = flexmc::dataset::table::read_parts(&dir.join(t)).unwrap();
            let cols = batches
                .iter()
                .flat_map(|b| b.columns().iter().map(|c| Col(c.to_data())))
                .collect();
            (t.to_string(), cols)
        })
        .collect()
}

/// Peak resident memory (kB) that `flexmc run STUDY --samples N --out OUT` reports,
/// on one worker thread: with two, glibc's per-thread malloc arenas fragment
/// differently from run to run and moved the peak by up to ±2 MB of 18 MB — noise, not
/// growth with N (one thread: 16,944 vs 16,992 kB for 2,000 vs 20,000 samples).
pub fn run_peak_rss_kb(study: &std::path::Path, samples: &str, out: &std::path::Path) -> u64 {
    let (ok, stdout, err) = flexmc_run(&[
        study.to_str().unwrap(),
        "--samples",
        samples,
        "--threads",
        "1",
        "--verbose",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let _ = stdout;
    let line = err
        .lines()
        .find(|l| l.starts_with("peak RSS"))
        .expect("peak RSS line");
    line.split_whitespace().nth(2).unwrap().parse().unwrap()
}

/// Runs the study at two sample counts and asserts the larger run's peak RSS is within
/// 20 % of the smaller's; prints both.
pub fn assert_rss_flat(
    study: &std::path::Path,
    dir: &std::path::Path,
    small: (&str, &str),
    large: (&str, &str),
) {
    let a = run_peak_rss_kb(study, small.0, &dir.join(small.1));
    let b = run_peak_rss_kb(study, large.0, &dir.join(large.1));
    println!(
        "peak RSS: {} samples {a} kB, {} samples {b} kB ({:+.1} %)",
        small.0,
        large.0,
        100.0 * (b as f64 / a as f64 - 1.0)
    );
    assert!((b as f64) <= 1.2 * a as f64, "{b} kB vs {a} kB");
}

/// The shipped Greensite study with `samples`, its vehicle by absolute path, chunks of
/// 8 and a 300-point grid (fast, many chunks), written to `dir/study.toml`.
pub fn greensite_study(dir: &std::path::Path, samples: u64) -> std::path::PathBuf {
    let text = std::fs::read_to_string("dispersions/greensite-maxq.toml").unwrap();
    let vehicle = std::fs::canonicalize("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let text = text
        .replace("samples = 1000", &format!("samples = {samples}"))
        .replace(
            "vehicle = \"vehicles/greensite-maxq.toml\"",
            &format!("vehicle = {:?}", vehicle.display().to_string()),
        )
        .replace("chunk_samples = 64", "chunk_samples = 8")
        .replace("break_at = \"axes\"", "break_at = \"axes\"\nn_points = 300");
    let p = dir.join("study.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// `flexmc ARGS` (SLURM variables cleared): (exit code, stdout, stderr).
pub fn flexmc(args: &[&str]) -> (i32, String, String) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

/// A copy of the shipped whole-ascent study, its flight and every file the flight
/// reads (beams included) under `dir`, so files a tuning writes beside them land there.
pub fn copy_ascent(dir: &std::path::Path) {
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("dispersions");
    let copy_dir = |rel: &str| {
        std::fs::create_dir_all(dir.join(rel)).unwrap();
        for e in std::fs::read_dir(src.join(rel)).unwrap() {
            let p = e.unwrap().path();
            if p.is_file() {
                std::fs::copy(&p, dir.join(rel).join(p.file_name().unwrap())).unwrap();
            }
        }
    };
    std::fs::copy(
        src.join("heavy-lift-ascent.toml"),
        dir.join("heavy-lift-ascent.toml"),
    )
    .unwrap();
    copy_dir("vehicles/heavy-lift-ascent");
    copy_dir("vehicles/heavy-lift-ascent/beams");
}
