//! `flexmc linearize` end to end: the JSON layout, and bad input rejected with an
//! error naming the file, the field and the reason, leaving no output file.

use std::path::{Path, PathBuf};
use std::process::Command;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_flexmc")
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("cli_linearize")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn greensite_text() -> String {
    std::fs::read_to_string("dispersions/vehicles/greensite-maxq.toml").unwrap()
}

fn linearize(file: &Path, out: &Path) -> (bool, String) {
    let o = Command::new(exe())
        .args([
            "linearize",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn json_has_the_documented_layout() {
    let d = scratch("ok");
    let out = d.join("model.json");
    let (ok, err) = linearize(Path::new("dispersions/vehicles/greensite-maxq.toml"), &out);
    assert!(ok, "{err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let n = v["states"].as_array().unwrap().len();
    let m = v["inputs"].as_array().unwrap().len();
    let p = v["outputs"].as_array().unwrap().len();
    assert_eq!((n, m, p), (21, 2, 9));
    let dims = |k: &str| {
        let rows = v[k].as_array().unwrap();
        (rows.len(), rows[0].as_array().unwrap().len())
    };
    assert_eq!(dims("E"), (n, n));
    assert_eq!(dims("A"), (n, n));
    assert_eq!(dims("B"), (n, m));
    assert_eq!(dims("C"), (p, n));
    assert_eq!(dims("D"), (p, m));
    assert_eq!(v["state_units"].as_array().unwrap().len(), n);
    assert_eq!(v["states"][1], "pitch_rad");
    assert_eq!(v["inputs"][0], "engine_pitch_torque_n_m");
    assert_eq!(v["outputs"][1], "rg_y_rad_s");
    assert!(!d.join("model.tmp-flexmc").exists());
}

/// Each case: a text edit of the shipped vehicle, and what the message must name.
fn bad_cases() -> Vec<(&'static str, String, Vec<&'static str>)> {
    let g = greensite_text();
    vec![
        (
            "malformed",
            g.replace("mass_kg = 69800.0", "mass_kg = = 69800.0"),
            vec![":34:11:", "extra `=`"],
        ),
        (
            "zero-mass",
            g.replace("mass_kg = 69800.0", "mass_kg = 0.0"),
            vec!["base.mass_kg", "must be positive"],
        ),
        (
            "negative-mass",
            g.replace("mass_kg = 2500.0", "mass_kg = -2500.0"),
            vec!["slosh[fuel].mass_kg", "must be positive"],
        ),
        (
            "indefinite-inertia",
            g.replace(
                "inertia_kg_m2 = [[3.0e5, 0.0, 0.0]",
                "inertia_kg_m2 = [[-3.0e5, 0.0, 0.0]",
            ),
            vec!["base.inertia_kg_m2", "positive definite"],
        ),
        (
            "triangle",
            g.replace(
                "inertia_kg_m2 = [[600.0, 0.0, 0.0]",
                "inertia_kg_m2 = [[6000.0, 0.0, 0.0]",
            ),
            vec!["effectors[engine].inertia_kg_m2", "triangle inequality"],
        ),
        (
            "unknown-gridpoint",
            g.replace(
                "gridpoint = \"imu\"\n\n[[sensors]]\nname = \"ins\"",
                "gridpoint = \"imu2\"\n\n[[sensors]]\nname = \"ins\"",
            ),
            vec![
                "sensors[rg].gridpoint",
                "unknown gridpoint 'imu2'",
                "fuel_tank, gimbal, imu",
            ],
        ),
        (
            "short-mode-row",
            g.replace(
                "phi = [[0.0, 0.0], [0.0, 0.8], [0.8, 0.0]]",
                "phi = [[0.0, 0.0], [0.0], [0.8, 0.0]]",
            ),
            vec!["gridpoints[imu].phi[1]", "must have 2 entries"],
        ),
        (
            "nan",
            g.replace("thrust_n = 1.52e6", "thrust_n = nan"),
            vec!["effectors[engine].thrust_n", "finite"],
        ),
        (
            "duplicate",
            g.replace("name = \"ins\"", "name = \"rg\""),
            vec!["sensors[1].name", "duplicate name 'rg'"],
        ),
        (
            "unknown-field",
            g.replace("mass_kg = 69800.0", "mass_kg = 69800.0\nmas_kg = 1.0"),
            vec!["base", "unknown field `mas_kg`"],
        ),
        (
            "non-unit-axis",
            g.replace(
                "hinge_axes = [[0.0, 1.0, 0.0]",
                "hinge_axes = [[0.0, 2.0, 0.0]",
            ),
            vec!["effectors[engine].hinge_axes[0]", "unit vector"],
        ),
    ]
}

#[test]
fn bad_input_is_rejected_with_file_field_and_reason_and_no_output() {
    let d = scratch("bad");
    for (name, text, needles) in bad_cases() {
        let f = d.join(format!("{name}.toml"));
        std::fs::write(&f, &text).unwrap();
        let out = d.join(format!("{name}.json"));
        let (ok, err) = linearize(&f, &out);
        assert!(!ok, "{name}: accepted");
        assert!(
            err.contains(f.to_str().unwrap()),
            "{name}: message does not name the file: {err}"
        );
        for n in needles {
            assert!(err.contains(n), "{name}: message lacks '{n}': {err}");
        }
        assert!(!out.exists(), "{name}: output written");
        assert!(err.lines().count() <= 3, "{name}: long message: {err}");
    }
}

#[test]
fn json_vehicle_files_are_accepted_and_errors_carry_lines() {
    let d = scratch("json");
    let def = flexmc::model::vehicle::parse_toml(&greensite_text(), "g").unwrap();
    let f = d.join("v.json");
    std::fs::write(&f, serde_json::to_string_pretty(&def).unwrap()).unwrap();
    let (ok, err) = linearize(&f, &d.join("m.json"));
    assert!(ok, "{err}");
    let bad = serde_json::to_string_pretty(&def).unwrap().replacen(
        "\"mass_kg\": 69800.0",
        "\"mass_kg\": \"heavy\"",
        1,
    );
    std::fs::write(&f, bad).unwrap();
    let (ok, err) = linearize(&f, &d.join("m2.json"));
    assert!(
        !ok && err.contains("base.mass_kg") && err.contains("v.json:"),
        "{err}"
    );
    assert!(!d.join("m2.json").exists());
}

#[test]
fn unknown_condition_is_an_error() {
    let d = scratch("cond");
    let o = Command::new(exe())
        .args([
            "linearize",
            "dispersions/vehicles/greensite-maxq.toml",
            "--condition",
            "liftoff",
            "--out",
        ])
        .arg(d.join("m.json"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && err.contains("no flight condition named 'liftoff'")
            && err.contains("max-q"),
        "{err}"
    );
}

/// `flexmc margins … | head`: when stdout closes early the command stops printing
/// instead of panicking, finishes, exits 0 and still writes its Parquet file.
#[test]
fn closed_stdout_pipe_is_not_a_panic() {
    use std::process::Stdio;
    let dir = scratch("closed_pipe");
    let out = dir.join("margins.parquet");
    let mut child = Command::new(exe())
        .args([
            "margins",
            "dispersions/vehicles/greensite-maxq.toml",
            "--out",
            out.to_str().unwrap(),
        ])
        .env_remove("RUST_BACKTRACE")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the reading end before the table is printed.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "status {:?}: {stderr}", o.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(out.exists(), "no margins file");
}
