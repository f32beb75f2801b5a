//! `flexmc tune` over a flight: control values tuned per mass state and a filter
//! section added to every state, written back as the flight's own mass-state files and
//! read through the flight's interpolation; the refusals of per-state declarations.

mod common;

use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("tune-flight-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    common::copy_ascent(&d);
    d
}

/// A slosh notch appended to the pitch and yaw command filters of every state, its
/// frequency tuned per state (yaw tied to pitch).
const NOTCH: &str = "study = \"heavy-lift-ascent.toml\"\n\
[[structure]]\npath = \"control.loops[pitch].command_filter\"\nappend = { type = \"notch\", freq_hz = 0.5, damping_num = 0.15, damping_den = 0.5 }\n\
[[structure]]\npath = \"control.loops[yaw].command_filter\"\nappend = { type = \"notch\", freq_hz = 0.5, damping_num = 0.15, damping_den = 0.5 }\n";

fn tuning(dir: &Path, body: &str) -> PathBuf {
    let p = dir.join("tune.toml");
    std::fs::write(&p, body).unwrap();
    p
}

fn notch_hz(st: &flexmc::study::Study, t_s: f64, axis: usize) -> f64 {
    let sc = st.vehicles.iter().find(|sc| sc.t_s == Some(t_s)).unwrap();
    let c = sc.nominal.control.as_ref().unwrap();
    match c.loops[axis].command_filter[3] {
        flexmc::schema::control::Filter::Notch { freq_hz, .. } => freq_hz,
        ref f => panic!("not the appended notch: {f:?}"),
    }
}

/// The tuned per-state notch frequencies are the mass states' own values in the tuned
/// flight (bit for bit at each state's time, pitch and yaw alike), and at every second
/// between states the tuned study reads the linear interpolation of the two states'
/// values, computed here by hand from the state times; the baseline's own filters are
/// untouched.
#[test]
fn per_state_values_are_the_tuned_flights_mass_states_and_interpolate_between_them() {
    let dir = scratch("notch");
    let body = format!(
        "{NOTCH}[[per_state]]\npath = \"control.loops[pitch].command_filter[3].freq_hz\"\n\
         also = [\"control.loops[yaw].command_filter[3].freq_hz\"]\nlower = 0.3\nupper = 0.8\nlog = true\n\
         [[schedule]]\npath = \"control.loops[pitch].kd\"\nalso = [\"control.loops[yaw].kd\"]\n\
         knots_s = [0.0, 80.0, 160.0]\nlower = 0.1\nupper = 3.0\nlog = true\n\
         [design]\nsamples = 1\nseed = 7\ntimes_s = \"0:20:160\"\n\
         [optimizer]\nmax_evaluations = 20\nstarts = 1\n"
    );
    let t = flexmc::tune::Tuning::load(&tuning(&dir, &body)).unwrap();
    let states = [
        0.0, 20.0, 40.0, 60.0, 80.0, 100.0, 110.0, 120.0, 130.0, 140.0, 150.0, 160.0,
    ];
    // The schedule's 3 knots come first, then one parameter per mass state.
    assert_eq!(t.params.len(), 3 + states.len());
    assert!(t.params[3..].iter().all(|p| p.initial == 0.5));
    let (r, _) = flexmc::tune::tune(&t, &Default::default(), &mut |_| {}).unwrap();
    let (knot, state) = r.tuned.split_at(3);
    assert!(
        state.iter().zip(&r.initial[3..]).any(|(a, b)| a != b),
        "the search moved no state's value"
    );
    let files = flexmc::tune::write_tuned(&t, &r.tuned).unwrap();
    let tuned = flexmc::study::Study::load(&files.study).unwrap();
    let base = flexmc::study::Study::load(&dir.join("heavy-lift-ascent.toml")).unwrap();
    for (k, &ts) in states.iter().enumerate() {
        for axis in [0, 1] {
            assert_eq!(notch_hz(&tuned, ts, axis).to_bits(), state[k].to_bits());
        }
    }
    for s in 0..=160 {
        let ts = s as f64;
        let k = states
            .iter()
            .rposition(|&x| x <= ts)
            .unwrap()
            .min(states.len() - 2);
        let w = (ts - states[k]) / (states[k + 1] - states[k]);
        let want = (1.0 - w) * state[k] + w * state[k + 1];
        for axis in [0, 1] {
            let got = notch_hz(&tuned, ts, axis);
            assert!(
                (got - want).abs() <= 1e-12 * want,
                "{ts} s: {got} vs {want}"
            );
        }
        // The kd knots set pitch and yaw alike; roll keeps its own schedule.
        let kd = |st: &flexmc::study::Study, axis: usize| {
            let sc = st.vehicles.iter().find(|sc| sc.t_s == Some(ts)).unwrap();
            sc.nominal.control.as_ref().unwrap().loops[axis].kd
        };
        let knots = [0.0, 80.0, 160.0];
        let j = if ts < 80.0 { 0 } else { 1 };
        let w = (ts - knots[j]) / 80.0;
        let want = (1.0 - w) * knot[j] + w * knot[j + 1];
        assert!((kd(&tuned, 0) - want).abs() <= 1e-12 * want, "{ts} s kd");
        assert_eq!(kd(&tuned, 0).to_bits(), kd(&tuned, 1).to_bits());
        assert_eq!(kd(&tuned, 2).to_bits(), kd(&base, 2).to_bits());
        let bend = |st: &flexmc::study::Study| {
            let sc = st.vehicles.iter().find(|sc| sc.t_s == Some(ts)).unwrap();
            format!(
                "{:?}",
                &sc.nominal.control.as_ref().unwrap().loops[0].command_filter[..3]
            )
        };
        assert_eq!(
            bend(&tuned),
            bend(&base),
            "{ts} s: the flight's own filters"
        );
    }
    // The original mass-state files are untouched.
    let orig = std::fs::read_to_string(dir.join("vehicles/heavy-lift-ascent/t080.toml")).unwrap();
    let shipped = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("dispersions/vehicles/heavy-lift-ascent/t080.toml"),
    )
    .unwrap();
    assert_eq!(orig, shipped);
}

fn load_err(name: &str, body: &str) -> String {
    let dir = scratch(name);
    flexmc::tune::Tuning::load(&tuning(&dir, body))
        .unwrap_err()
        .to_string()
}

/// Refusals naming the field: a per-state path outside `control`, one the flight's gain
/// schedule sets, a state whose value is outside the bounds, per-state values on a
/// study without a flight; a structural change with both or neither of `value` and
/// `append`, and an `append` to something that is not a list.
#[test]
fn bad_per_state_and_structure_declarations_are_refused_naming_the_field() {
    let ps = |path: &str, lo: f64, hi: f64| {
        format!("[[per_state]]\npath = \"{path}\"\nlower = {lo}\nupper = {hi}\n")
    };
    let e = load_err(
        "outside-control",
        &format!("{NOTCH}{}", ps("base.mass_kg", 1.0, 2.0)),
    );
    assert!(
        e.contains("per_state[0].path") && e.contains("not under `control`"),
        "{e}"
    );
    let e = load_err(
        "scheduled",
        &format!("{NOTCH}{}", ps("control.loops[pitch].kp", 0.01, 2.0)),
    );
    assert!(
        e.contains("per_state[0].path")
            && e.contains("gain schedule")
            && e.contains("[[schedule]]"),
        "{e}"
    );
    let e = load_err(
        "bounds",
        &format!(
            "{NOTCH}{}",
            ps("control.loops[pitch].command_filter[3].freq_hz", 0.6, 0.8)
        ),
    );
    assert!(
        e.contains("per_state[0].lower") && e.contains("0 s") && e.contains("0.5"),
        "{e}"
    );
    let e = load_err(
        "both",
        "study = \"heavy-lift-ascent.toml\"\n[[structure]]\npath = \"control.loops[pitch].command_filter\"\n\
         value = []\nappend = { type = \"lag\", tau_s = 0.01 }\n\
         [[schedule]]\npath = \"control.loops[pitch].kp\"\nknots_s = [0.0, 160.0]\nlower = 0.01\nupper = 2.0\n",
    );
    assert!(
        e.contains("structure[0].value") && e.contains("exactly one"),
        "{e}"
    );
    let e = load_err(
        "not-a-list",
        "study = \"heavy-lift-ascent.toml\"\n[[structure]]\npath = \"control.loops[pitch].kp\"\n\
         append = 1.0\n\
         [[schedule]]\npath = \"control.loops[pitch].kp\"\nknots_s = [0.0, 160.0]\nlower = 0.01\nupper = 2.0\n",
    );
    assert!(
        e.contains("structure[0].append") && e.contains("not a list"),
        "{e}"
    );
    // The Greensite study analyses one vehicle condition, no flight.
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("tune-flight-vehicle");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("vehicles")).unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("dispersions");
    for f in ["greensite-maxq.toml", "vehicles/greensite-maxq.toml"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    let e = flexmc::tune::Tuning::load(&tuning(
        &dir,
        &format!(
            "study = \"greensite-maxq.toml\"\n{}",
            ps("control.loops[pitch].kd", 0.01, 5.0)
        ),
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("per_state") && e.contains("no flight"), "{e}");
}
