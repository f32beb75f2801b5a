//! The shipped reference vehicles. Heavy-lift: its vehicle files agree with their beam
//! files (the base body plus engines and slosh masses is the beam's mass
//! distribution), the beam reference is validated, and the nominal closed loop is
//! stable at every condition with pitch = yaw margins (the vehicle is symmetric).
//! Fin-missile: the aerosurfaces steer it (stable, symmetric, every bending mode
//! gain-stabilized). Every shipped study loads and runs a sample.
use std::path::Path;

use flexmc::frequency::loops::BreakAt;
use flexmc::frequency::{
    analysis::analyze,
    margins::{GridOptions, ModeClass},
};
use flexmc::model::beam;
use flexmc::model::vehicle::load;

const CONDITIONS: [&str; 3] = ["liftoff", "maxq", "prestaging"];

fn path(c: &str) -> String {
    format!("dispersions/vehicles/heavy-lift-{c}.toml")
}

/// Mass and CM of the vehicle (base + engines + slosh) against the beam's own station
/// lumps, read straight from the beam file.
#[test]
fn vehicle_mass_distribution_is_the_beams() {
    for c in CONDITIONS {
        let v = load(path(c)).expect("loads");
        assert!(v.warnings.is_empty(), "{c}: {:?}", v.warnings);
        assert!(v.n_modes() >= 30, "{c}: {} modes", v.n_modes());
        let text =
            std::fs::read_to_string(format!("dispersions/vehicles/beams/heavy-lift-{c}.toml"))
                .unwrap();
        let b: beam::BeamFile = flexmc::model::vehicle::parse_toml_as(&text, c).unwrap();
        let m: f64 = b.stations.iter().map(|s| s.mass_kg).sum();
        let xm: f64 = b.stations.iter().map(|s| s.mass_kg * s.x_m).sum::<f64>() / m;
        assert!(
            (v.m_total - m).abs() <= 1e-9 * m,
            "{c}: m_T {} vs beam {m}",
            v.m_total
        );
        assert!(
            (v.cm_struct.x - xm).abs() <= 1e-9 * xm.abs(),
            "{c}: CM {} vs beam {xm}",
            v.cm_struct.x
        );
        assert!(v.cm_struct.y.abs() < 1e-12 && v.cm_struct.z.abs() < 1e-12);
    }
}

#[test]
fn nominal_closed_loop_is_stable_and_pitch_equals_yaw() {
    for c in CONDITIONS {
        let v = load(path(c)).unwrap();
        let ctrl = v.control().unwrap().clone();
        let r = analyze(
            &v.condition(0).unwrap().with_control(&ctrl),
            BreakAt::Axes,
            &GridOptions::default(),
        )
        .unwrap();
        eprintln!(
            "{c}: {} closed-loop states, max Re {:.3e}, pitch PM {:.2} deg",
            r.eigen.n_states,
            r.eigen.max_real,
            r.loops[0].classical.pm_deg.unwrap_or(f64::NAN)
        );
        assert!(
            r.eigen.stable,
            "{c}: closed loop unstable (max Re {:e})",
            r.eigen.max_real
        );
        assert!(
            (240..=300).contains(&r.eigen.n_states),
            "{c}: {} states",
            r.eigen.n_states
        );
        let (p, y) = (&r.loops[0], &r.loops[1]);
        assert_eq!(
            (p.loop_name.as_str(), y.loop_name.as_str()),
            ("pitch", "yaw")
        );
        // Every loop has its rigid phase margin (a mode window must never swallow the
        // crossover: a moderately damped pole once hid every rigid crossing, and a
        // missing metric counts as passing in `check`), and the heritage 30° holds.
        for l in &r.loops {
            let pm = l
                .classical
                .pm_deg
                .unwrap_or_else(|| panic!("{c} {}: no PM", l.loop_name));
            assert!(pm >= 30.0, "{c} {}: PM {pm}", l.loop_name);
            assert!(
                l.classical.gm_any_db.is_some(),
                "{c} {}: no -180 crossing",
                l.loop_name
            );
        }
        if c == "maxq" {
            // Aero-unstable at max-q: the low-frequency gain margin exists.
            let gl = p.classical.gm_low_db.expect("max-q pitch GM low");
            assert!(gl > 3.0, "max-q GM low {gl}");
            // gm_any: the loop really sits on −180° there with that gain.
            let (ga, fa) = (
                p.classical.gm_any_db.unwrap(),
                p.classical.gm_any_freq_hz.unwrap(),
            );
            assert!(ga <= gl && p.classical.gm_high_db.is_none_or(|g| ga <= g));
            let sys = flexmc::frequency::loops::LoopSystem::build(
                &v.condition(0).unwrap().with_control(&ctrl),
                flexmc::frequency::loops::DelayModel::Exact,
            )
            .unwrap();
            let l = sys
                .loop_response(2.0 * std::f64::consts::PI * fa, BreakAt::Axes, 0)
                .unwrap();
            let ph = l.arg().to_degrees().rem_euclid(360.0);
            assert!((ph - 180.0).abs() < 1e-6, "phase {ph}");
            assert!(((20.0 * l.norm().log10()).abs() - ga).abs() < 1e-9);
            eprintln!("max-q pitch: smallest GM over all -180 crossings {ga:.3} dB at {fa:.3} Hz");
        }
        let same = |a: Option<f64>, b: Option<f64>, what: &str| match (a, b) {
            (Some(a), Some(b)) => {
                eprintln!("{c} {what}: pitch {a} yaw {b} (diff {:.2e})", a - b);
                assert!(
                    a == b || (a - b).abs() <= 1e-7 * a.abs().max(1.0),
                    "{c} {what}: {a} vs {b}"
                )
            }
            (None, None) => {}
            _ => panic!("{c} {what}: {a:?} vs {b:?}"),
        };
        let (rp, ry) = (&r.responses[0], &r.responses[1]);
        let worst = rp
            .gain_db
            .iter()
            .zip(&ry.gain_db)
            .zip(rp.phase_deg.iter().zip(&ry.phase_deg))
            .fold(0.0f64, |m, ((a, b), (c, d))| {
                m.max((a - b).abs()).max((c - d).abs())
            });
        eprintln!(
            "{c}: pitch vs yaw open-loop response on {} points: worst {worst:.2e} dB/deg",
            rp.gain_db.len()
        );
        assert!(
            worst < 1e-4,
            "{c}: pitch and yaw responses differ by {worst:e}"
        );
        same(p.classical.pm_deg, y.classical.pm_deg, "PM");
        same(p.classical.gm_low_db, y.classical.gm_low_db, "GM low");
        same(p.classical.gm_high_db, y.classical.gm_high_db, "GM high");
        same(Some(p.disk.alpha), Some(y.disk.alpha), "disk alpha");
    }
}

#[test]
fn beam_reference_errors_name_the_field() {
    let d = std::env::temp_dir().join(format!("flexmc-beamref-{}", std::process::id()));
    std::fs::create_dir_all(d.join("beams")).unwrap();
    let text = std::fs::read_to_string(path("maxq")).unwrap();
    std::fs::copy(
        "dispersions/vehicles/beams/heavy-lift-maxq.toml",
        d.join("beams/heavy-lift-maxq.toml"),
    )
    .unwrap();
    for (from, to, want) in [
        (
            "station = \"x0850\"",
            "station = \"x9999\"",
            "unknown beam station 'x9999'",
        ),
        ("modes = 71", "modes = 701", "elastic modes; asked for 70"),
        (
            "modes = 71",
            "modes = 70",
            "splits the degenerate pair 'bend_yaw16' / 'bend_pitch16'",
        ),
        ("damping = 0.005\n", "damping = -0.1\n", "beam.damping"),
        (
            "[beam]",
            "[[modes]]\nname = \"m\"\nfreq_hz = 1.0\ndamping = 0.01\n\n[beam]",
            "give either [beam] or [[modes]]",
        ),
    ] {
        assert!(text.contains(from), "{from}");
        let p = d.join("v.toml");
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
        let e = load(&p)
            .err()
            .unwrap_or_else(|| panic!("{to}: accepted"))
            .to_string();
        assert!(e.contains(want), "{to}: {e}");
    }
}

#[test]
fn fin_missile_is_steered_by_its_aerosurfaces() {
    let v = load("dispersions/vehicles/fin-missile.toml").unwrap();
    assert!(v.warnings.is_empty(), "{:?}", v.warnings);
    let ctrl = v.control().unwrap().clone();
    assert_eq!(ctrl.actuators.len(), 4);
    let r = analyze(
        &v.condition(0).unwrap().with_control(&ctrl),
        BreakAt::Axes,
        &GridOptions::default(),
    )
    .unwrap();
    assert!(r.eigen.stable, "{:?}", r.eigen);
    let (p, y, roll) = (
        &r.loops[0].classical,
        &r.loops[1].classical,
        &r.loops[2].classical,
    );
    eprintln!("fin-missile: pitch {p:?}\nroll {roll:?}");
    let (pp, yp) = (p.pm_deg.unwrap(), y.pm_deg.unwrap());
    assert!((pp - yp).abs() < 1e-7 * pp, "pitch PM {pp} vs yaw {yp}");
    assert!(pp > 30.0 && roll.pm_deg.unwrap() > 30.0);
    assert!(p.gm_high_db.unwrap() > 6.0);
    for m in r.modes.iter().filter(|m| m.class != ModeClass::NotCoupled) {
        assert_eq!(
            m.class,
            ModeClass::GainStabilized,
            "{} in {}",
            m.mode,
            m.loop_name
        );
    }
}

/// Every shipped study loads (targets resolve at every condition) and runs a sample.
/// `flexmc run <study> --out <out> [extra]` outside any SLURM array; panics with
/// stderr on failure.
fn run_study(study: &Path, out: &Path, extra: &[&str]) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args([
            "run",
            study.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(extra)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}: {}",
        study.display(),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn every_shipped_study_runs() {
    let d = std::env::temp_dir().join(format!("flexmc-studies-{}", std::process::id()));
    for entry in std::fs::read_dir("dispersions").unwrap() {
        let p = entry.unwrap().path();
        if p.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        // A subset study's samples are per level, whole chains of 1/p0 = 10.
        let subset = std::fs::read_to_string(&p)
            .unwrap()
            .contains("scheme = \"subset\"");
        let n = if subset { "10" } else { "1" };
        run_study(&p, &d.join(p.file_stem().unwrap()), &["--samples", n]);
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// The full shipped studies, run as docs/studies.md says, and `flexmc
/// check` on their output: fin-missile passes every requirement it ships with;
/// Greensite fails by design, on closed-loop stability only (its published-style
/// notch is not robust to the dispersions — see docs/reference-vehicles.md); heavy-lift fails on its
/// high-frequency gain margin only, since the requirement uses the margin
/// that sees every crossing (`gm_high_all_db`): the max-q pitch crossing near 0.5 Hz
/// lies inside the slosh windows, which `gm_high_db` skipped, and leaves less than
/// 6 dB in a few percent of the samples.
#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn shipped_studies_pass_their_requirements_or_fail_as_documented() {
    let d = std::env::temp_dir().join(format!("flexmc-full-studies-{}", std::process::id()));
    for (study, failing_want) in [
        ("heavy-lift", Some("high-frequency gain margin")),
        ("fin-missile", None),
        ("greensite-maxq", Some("closed loop stable")),
        // The design `flexmc tune dispersions/tune/greensite-maxq.toml` wrote: two
        // staggered notches and retuned PD gains pass every requirement.
        ("greensite-maxq-tuned", None),
        // Subset simulation of P(PM < 30.5 deg): about 1e-3, below the 2.7e-3 allowed.
        ("greensite-maxq-subset", None),
    ] {
        let (code, table) = run_and_check(study, &d, &[]);
        assert_eq!(
            code,
            Some(if failing_want.is_none() { 0 } else { 1 }),
            "{study}:\n{table}"
        );
        if let Some(want) = failing_want {
            let failing: Vec<&str> = table.lines().filter(|l| l.ends_with("FAIL")).collect();
            assert_eq!(failing.len(), 1, "{table}");
            assert!(failing[0].starts_with(want), "{table}");
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// The whole ascent before and after `flexmc tune dispersions/tune/heavy-lift-ascent.toml`
/// (a per-state slosh notch and the retuned kp/kd schedule), on the first 100 samples of
/// the study's own seed at all 161 flight times: the baseline fails its high-frequency
/// gain margin (the slosh crossings near 0.5 Hz), the tuned design passes every
/// requirement. (The tuner's own verification ran all 2,000 samples on a fresh seed;
/// docs/tuning.md has its table.)
#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn the_tuned_ascent_passes_where_the_baseline_fails_its_high_frequency_gain_margin() {
    let d = std::env::temp_dir().join(format!("flexmc-ascent-tuned-{}", std::process::id()));
    for (study, failing_want) in [
        ("heavy-lift-ascent", Some("high-frequency gain margin")),
        ("heavy-lift-ascent-tuned", None),
    ] {
        let (code, table) = run_and_check(study, &d, &["--samples", "100"]);
        let failing: Vec<&str> = table.lines().filter(|l| l.ends_with("FAIL")).collect();
        match failing_want {
            None => assert_eq!(code, Some(0), "{study}:\n{table}"),
            Some(want) => {
                assert_eq!(code, Some(1), "{study}:\n{table}");
                assert!(failing.iter().any(|l| l.starts_with(want)), "{table}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Runs `dispersions/<study>.toml` into `dir/<study>` with `args`, then `flexmc check`
/// on it: (check's exit code, its table, also printed).
fn run_and_check(study: &str, dir: &Path, args: &[&str]) -> (Option<i32>, String) {
    let out = dir.join(study);
    run_study(Path::new(&format!("dispersions/{study}.toml")), &out, args);
    let c = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args(["check", out.to_str().unwrap()])
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&c.stdout).to_string();
    println!("{study}:\n{table}");
    (c.status.code(), table)
}
