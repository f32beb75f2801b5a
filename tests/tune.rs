//! `flexmc tune`: the max–min search against problems solved in closed form, the
//! tuning file's refusals, and determinism of a real tuning whatever the thread count.

mod common;

use std::path::{Path, PathBuf};

use flexmc::tune::optimize::{maximize_min, score, Settings};

fn settings(max_evaluations: usize, starts: usize) -> Settings {
    Settings {
        max_evaluations,
        starts,
        seed: 3,
        step: 0.2,
        tolerance: 1e-7,
    }
}

/// max over the unit square of min(u0, 1 − u0 − u1/2, u1 − 0.2): the linear program's
/// optimum has all three equal, t = u0 = 0.36, u1 = 0.56 (0.9 = 2.5 t); found from
/// the given start and from random ones to 1e-3 relative.
#[test]
fn max_min_of_three_linear_slacks_is_the_point_where_they_are_equal() {
    let slacks =
        |u: &[f64]| -> Result<Vec<f64>, ()> { Ok(vec![u[0], 1.0 - u[0] - 0.5 * u[1], u[1] - 0.2]) };
    for u0 in [[0.9, 0.1], [0.05, 0.95], [0.5, 0.5]] {
        let out = maximize_min(&u0, &[false; 3], &settings(400, 3), slacks, |_| true).unwrap();
        let s = score(&out.best.slacks, &[false; 3]);
        assert!(
            (s.margin - 0.36).abs() < 0.36e-3,
            "{u0:?}: t = {}",
            s.margin
        );
        assert!((out.best.u[0] - 0.36).abs() < 1e-3 && (out.best.u[1] - 0.56).abs() < 1e-3);
    }
}

/// A nonlinear max–min: min(sin(π u0), 1 − u1², u1 − u0/2) on [0,1]². On the
/// optimum all three are equal: with u1 = u0/2 + t, 1 − u1² = t and sin(π u0) = t;
/// solved here by bisection on t, independently of the tuner.
#[test]
fn nonlinear_max_min_matches_the_equal_slack_point_found_by_bisection() {
    let f = |u: &[f64]| -> Result<Vec<f64>, ()> {
        Ok(vec![
            (std::f64::consts::PI * u[0]).sin(),
            1.0 - u[1] * u[1],
            u[1] - 0.5 * u[0],
        ])
    };
    // For t, u0 = asin(t)/π (the smaller root), u1 = u0/2 + t; residual 1 − u1² − t.
    let resid = |t: f64| {
        let u0 = t.asin() / std::f64::consts::PI;
        let u1 = 0.5 * u0 + t;
        1.0 - u1 * u1 - t
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if resid(m) > 0.0 {
            lo = m
        } else {
            hi = m
        }
    }
    let t_star = 0.5 * (lo + hi);
    let out = maximize_min(&[0.8, 0.9], &[false; 3], &settings(600, 4), f, |_| true).unwrap();
    let s = score(&out.best.slacks, &[false; 3]);
    assert!(
        (s.margin - t_star).abs() < 1e-3 * t_star,
        "t = {} vs {t_star}",
        s.margin
    );
}

/// The same linear problem with a feasibility constraint u0 ≤ 0.3: the optimum moves
/// to t = 0.3 on the constraint (u1 anywhere in [0.5, 0.8]), reported as binding, and
/// the constraint holds to the search's accuracy.
#[test]
fn a_feasibility_constraint_that_binds_is_met_and_bounds_the_margin() {
    let f = |u: &[f64]| -> Result<Vec<f64>, ()> {
        Ok(vec![u[0], 1.0 - u[0] - 0.5 * u[1], u[1] - 0.2, 0.3 - u[0]])
    };
    let hard = [false, false, false, true];
    let out = maximize_min(&[0.9, 0.1], &hard, &settings(400, 2), f, |_| true).unwrap();
    let s = score(&out.best.slacks, &hard);
    assert!(s.violation >= -1e-6, "violation {}", s.violation);
    assert!((s.margin - 0.3).abs() < 1e-3, "t = {}", s.margin);
    assert!(
        out.best.slacks[3].abs() < 1e-3,
        "u0 ≤ 0.3 is active: {:?}",
        out.best.slacks
    );
    assert!((0.5 - 1e-3..=0.8 + 1e-3).contains(&out.best.u[1]));
}

/// An infeasible problem (u0 ≥ 0.6 and u0 ≤ 0.4) is reported as such: the best point
/// has the smallest violation, 0.1 at u0 = 0.5.
#[test]
fn an_infeasible_problem_ends_at_the_least_violation() {
    let f = |u: &[f64]| -> Result<Vec<f64>, ()> { Ok(vec![u[1], u[0] - 0.6, 0.4 - u[0]]) };
    let hard = [false, true, true];
    let out = maximize_min(&[0.1, 0.5], &hard, &settings(300, 2), f, |_| true).unwrap();
    let s = score(&out.best.slacks, &hard);
    assert!(
        (s.violation + 0.1).abs() < 2e-3,
        "violation {}",
        s.violation
    );
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("tune-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A copy of the Greensite study and vehicle in `dir`, and a tuning file there with
/// `body` after the study line.
fn tuning_in(dir: &Path, body: &str) -> PathBuf {
    std::fs::create_dir_all(dir.join("vehicles")).unwrap();
    std::fs::copy(
        root().join("dispersions/greensite-maxq.toml"),
        dir.join("greensite-maxq.toml"),
    )
    .unwrap();
    std::fs::copy(
        root().join("dispersions/vehicles/greensite-maxq.toml"),
        dir.join("vehicles/greensite-maxq.toml"),
    )
    .unwrap();
    let p = dir.join("tune.toml");
    std::fs::write(&p, format!("study = \"greensite-maxq.toml\"\n{body}")).unwrap();
    p
}

fn load_err(name: &str, body: &str) -> String {
    let p = tuning_in(&scratch(name), body);
    flexmc::tune::Tuning::load(&p).unwrap_err().to_string()
}

/// Each refusal names the field: a path that selects nothing, inverted bounds, a start
/// outside the bounds, a log parameter with a non-positive bound, a list where one
/// number is needed, and the study's own seed as the design seed.
#[test]
fn bad_tuning_files_are_refused_naming_the_field() {
    let p = |path: &str, lo: f64, hi: f64, extra: &str| {
        format!("[[parameters]]\npath = \"{path}\"\nlower = {lo}\nupper = {hi}\n{extra}\n")
    };
    let e = load_err("nothing", &p("control.loops[*].kq", 0.1, 2.0, ""));
    assert!(e.contains("parameters[0].path") && e.contains("kq"), "{e}");
    let e = load_err("inverted", &p("control.loops[*].kp", 2.0, 1.0, ""));
    assert!(
        e.contains("parameters[0].upper") && e.contains("above lower"),
        "{e}"
    );
    let e = load_err("outside", &p("control.loops[*].kp", 2.0, 3.0, ""));
    assert!(
        e.contains("parameters[0].initial") && e.contains("1.5"),
        "{e}"
    );
    let e = load_err("log", &p("control.loops[*].kp", 0.0, 3.0, "log = true"));
    assert!(
        e.contains("parameters[0].lower") && e.contains("positive"),
        "{e}"
    );
    let e = load_err("list", &p("base.cm_m", 0.0, 30.0, ""));
    assert!(
        e.contains("parameters[0].path") && e.contains("one number"),
        "{e}"
    );
    let ok = p("control.loops[*].kp", 1.0, 3.0, "");
    let t = flexmc::tune::Tuning::load(&tuning_in(
        &scratch("seed"),
        &format!("{ok}[design]\nsamples = 4\nseed = 20261214\n"),
    ))
    .unwrap();
    let e = match flexmc::tune::tune(&t, &Default::default(), &mut |_| {}) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("the study's own seed was accepted as the design seed"),
    };
    assert!(
        e.contains("design.seed") && e.contains("study's own seed"),
        "{e}"
    );
    // A goal named like a requirement of the study would be merged with it.
    let t = flexmc::tune::Tuning::load(&tuning_in(&scratch("goal-name"), &format!(
        "{ok}[design]\nsamples = 2\nseed = 5\n[[goals]]\nname = \"rigid phase margin\"\nmetric = \"pm_freq_hz\"\ncomparator = \">=\"\nlimit = 0.3\n"
    )))
    .unwrap();
    let e = match flexmc::tune::tune(&t, &Default::default(), &mut |_| {}) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("a goal named like a requirement was accepted"),
    };
    assert!(
        e.contains("goals[0].name") && e.contains("already names"),
        "{e}"
    );
}

/// A small real tuning (PD gains of the Greensite autopilot, 8 design plants, 30
/// evaluations) gives the same tuned values bit for bit on one and on two threads,
/// improves the smallest slack over the baseline, and writes tuned files that load as
/// a study whose vehicle carries the tuned gains.
#[test]
fn a_tuning_is_the_same_on_one_and_two_threads_and_its_files_run() {
    let body = "[[parameters]]\npath = \"control.loops[*].kp\"\nlower = 0.8\nupper = 4.0\nlog = true\n\
                [[parameters]]\npath = \"control.loops[*].kd\"\nlower = 0.2\nupper = 2.0\nlog = true\n\
                [design]\nsamples = 8\nseed = 5\n\
                [optimizer]\nmax_evaluations = 30\nstarts = 1\n";
    let dir = scratch("threads");
    let t = flexmc::tune::Tuning::load(&tuning_in(&dir, body)).unwrap();
    let run = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| {
                flexmc::tune::tune(&t, &Default::default(), &mut |_| {})
                    .unwrap()
                    .0
            })
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(
        a.tuned.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        b.tuned.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(a.history.len(), b.history.len());
    let (s0, s1) = (a.score(&a.slacks_initial), a.score(&a.slacks_tuned));
    assert!(
        !s0.better_than(&s1),
        "the tuned design scores below the baseline: {s0:?} vs {s1:?}"
    );
    let files = flexmc::tune::write_tuned(&t, &a.tuned).unwrap();
    let st = flexmc::study::Study::load(&files.study).unwrap();
    let v = flexmc::model::vehicle::Vehicle::new(st.vehicles[0].nominal.clone(), "tuned").unwrap();
    let kp = v.definition().control.as_ref().unwrap().loops[0].kp;
    assert_eq!(kp.to_bits(), a.tuned[0].to_bits());
    assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
        .unwrap()
        .path()
        .to_string_lossy()
        .ends_with(".tmp")));
}

/// The hat functions of the knots sum to one at every time and interpolate linearly
/// between knots, holding beyond the ends.
#[test]
fn knot_hat_functions_are_a_partition_of_unity_that_interpolates_linearly() {
    use flexmc::tune::params::hat;
    let k = [0.0, 40.0, 80.0, 160.0];
    let v = [1.0, 3.0, 2.0, 6.0];
    for i in 0..=400 {
        let t = -20.0 + 0.5 * i as f64;
        let s: f64 = (0..k.len()).map(|j| hat(&k, j, t)).sum();
        assert!((s - 1.0).abs() < 1e-15, "t = {t}: {s}");
        let x: f64 = (0..k.len()).map(|j| hat(&k, j, t) * v[j]).sum();
        let want = if t <= 0.0 {
            1.0
        } else if t <= 40.0 {
            1.0 + 2.0 * t / 40.0
        } else if t <= 80.0 {
            3.0 - (t - 40.0) / 40.0
        } else if t <= 160.0 {
            2.0 + 4.0 * (t - 80.0) / 80.0
        } else {
            6.0
        };
        assert!((x - want).abs() < 1e-12, "t = {t}: {x} vs {want}");
    }
}

/// A gain schedule tuned by knots over the heavy-lift ascent (a few evaluations): the
/// written schedule table holds the knot values at the knots and linear blends between,
/// the tuned flight names it, and the tuned study's vehicle at a flight time between
/// knots carries the interpolated gain.
#[test]
fn a_schedule_tuned_by_knots_is_written_back_as_the_flights_gain_schedule() {
    let dir = scratch("schedule");
    // The shipped ascent study and its flight, copied so the tuned files land here.
    common::copy_ascent(&dir);
    let tf = dir.join("tune.toml");
    std::fs::write(
        &tf,
        "study = \"heavy-lift-ascent.toml\"\n\
         [[schedule]]\npath = \"control.loops[pitch].kp\"\nknots_s = [0.0, 80.0, 160.0]\nlower = 0.05\nupper = 1.5\nlog = true\n\
         [design]\nsamples = 1\nseed = 7\ntimes_s = \"0:80:160\"\n\
         [optimizer]\nmax_evaluations = 8\nstarts = 1\n",
    )
    .unwrap();
    let t = flexmc::tune::Tuning::load(&tf).unwrap();
    assert_eq!(t.study.vehicles.len(), 3, "the design's three flight times");
    assert_eq!(t.params.len(), 3, "one parameter per knot");
    let (r, _) = flexmc::tune::tune(&t, &Default::default(), &mut |_| {}).unwrap();
    let files = flexmc::tune::write_tuned(&t, &r.tuned).unwrap();
    let st = flexmc::study::Study::load(&files.study).unwrap();
    let kp_at = |t_s: f64| {
        let sc = st.vehicles.iter().find(|sc| sc.t_s == Some(t_s)).unwrap();
        sc.nominal.control.as_ref().unwrap().loops[0].kp
    };
    assert_eq!(kp_at(80.0).to_bits(), r.tuned[1].to_bits());
    assert_eq!(kp_at(160.0).to_bits(), r.tuned[2].to_bits());
    let mid = r.tuned[0] + (r.tuned[1] - r.tuned[0]) * 30.0 / 80.0;
    assert!(
        (kp_at(30.0) - mid).abs() < 1e-12 * mid,
        "{} vs {mid}",
        kp_at(30.0)
    );
    // The other columns of the schedule are unchanged (yaw kp at 30 s).
    let base = flexmc::study::Study::load(&dir.join("heavy-lift-ascent.toml")).unwrap();
    let yaw = |s: &flexmc::study::Study| {
        let sc = s.vehicles.iter().find(|sc| sc.t_s == Some(30.0)).unwrap();
        sc.nominal.control.as_ref().unwrap().loops[1].kp
    };
    assert!((yaw(&st) - yaw(&base)).abs() < 1e-12 * yaw(&base));
}

/// A search stopped after 12 evaluations and resumed from its checkpoint ends exactly
/// where the uninterrupted search ends: the same tuned values bit for bit and the same
/// evaluation history; a checkpoint of another tuning problem is refused.
#[test]
fn an_interrupted_tuning_resumed_from_its_checkpoint_equals_the_uninterrupted_one() {
    use std::sync::atomic::{AtomicBool, Ordering};
    let body = "[[parameters]]\npath = \"control.loops[*].kp\"\nlower = 0.8\nupper = 4.0\nlog = true\n\
                [[parameters]]\npath = \"control.loops[*].kd\"\nlower = 0.2\nupper = 2.0\nlog = true\n\
                [design]\nsamples = 4\nseed = 5\n\
                [optimizer]\nmax_evaluations = 30\nstarts = 2\n";
    let dir = scratch("resume");
    let t = flexmc::tune::Tuning::load(&tuning_in(&dir, body)).unwrap();
    let whole = flexmc::tune::tune(&t, &Default::default(), &mut |_| {})
        .unwrap()
        .0;
    let ck = dir.join("checkpoint.jsonl");
    let stop = AtomicBool::new(false);
    let first = flexmc::tune::RunControl {
        cancel: Some(&stop),
        checkpoint: Some(ck.clone()),
        resume: false,
    };
    let cut = flexmc::tune::tune(&t, &first, &mut |p| {
        if p.evaluations == 12 {
            stop.store(true, Ordering::SeqCst);
        }
    })
    .unwrap()
    .0;
    assert!(
        cut.history.len() < whole.history.len(),
        "the stop had no effect"
    );
    let again = flexmc::tune::RunControl {
        cancel: None,
        checkpoint: Some(ck.clone()),
        resume: true,
    };
    let resumed = flexmc::tune::tune(&t, &again, &mut |_| {}).unwrap().0;
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&resumed.tuned), bits(&whole.tuned));
    assert_eq!(resumed.history.len(), whole.history.len());
    for (a, b) in resumed.history.iter().zip(&whole.history) {
        assert_eq!(bits(&a.u), bits(&b.u));
        assert_eq!(bits(&a.slacks), bits(&b.slacks));
    }
    // Another problem (one more design plant) refuses this checkpoint.
    let other = flexmc::tune::Tuning::load(&tuning_in(
        &scratch("resume-other"),
        &body.replace("samples = 4", "samples = 5"),
    ))
    .unwrap();
    let e = match flexmc::tune::tune(&other, &again, &mut |_| {}) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("a checkpoint of another problem was replayed"),
    };
    assert!(e.contains("checkpoint of another tuning problem"), "{e}");
}

/// The worst samples of an existing dataset of the study join the design set with
/// their own draws: at the starting design their slacks are exactly those of the
/// dataset's own values (as `flexmc check` reads them), and a dataset of another study
/// text is refused.
#[test]
fn the_worst_samples_of_a_dataset_join_the_design_set_with_their_own_values() {
    let dir = scratch("from-dataset");
    let body =
        "[[parameters]]\npath = \"control.loops[*].kp\"\nlower = 0.8\nupper = 4.0\nlog = true\n\
                [design]\nsamples = 2\nseed = 5\nfrom_dataset = \"ds\"\nworst = 2\n\
                [optimizer]\nmax_evaluations = 4\nstarts = 1\n";
    let tf = tuning_in(&dir, body);
    let study = flexmc::study::Study::load(&dir.join("greensite-maxq.toml")).unwrap();
    let opts = flexmc::dataset::run::RunOptions {
        out: dir.join("ds"),
        shard: (0, 1),
        samples: Some(40),
        ..Default::default()
    };
    flexmc::dataset::run::run(&study, &opts, &mut |_| {}).unwrap();
    let t = flexmc::tune::Tuning::load(&tf).unwrap();
    let (r, _) = flexmc::tune::tune(&t, &Default::default(), &mut |_| {}).unwrap();
    assert!(!r.dataset_plants.is_empty() && r.dataset_plants.len() <= 6);
    let ds = flexmc::dataset::integrity::Dataset::open(&dir.join("ds"), false).unwrap();
    let reqs = &study.definition().requirements;
    let verdicts = flexmc::stats::check::check(&ds, reqs).unwrap();
    let mut seen = 0;
    for (c, s) in r.constraints.iter().zip(&r.slacks_initial) {
        let Some(id) = c.plant_name.strip_prefix("dataset sample ") else {
            continue;
        };
        let id: u64 = id.parse().unwrap();
        let v = verdicts.iter().find(|v| v.name == c.name).unwrap();
        let value = v.samples.iter().find(|p| p.0 == id).map(|p| p.1).unwrap();
        let want = match c.comparator {
            flexmc::schema::study::Comparator::AtLeast => (value - c.bound) / c.scale,
            flexmc::schema::study::Comparator::AtMost => (c.bound - value) / c.scale,
        }
        .clamp(-1e3, 10.0);
        assert_eq!(s.to_bits(), want.to_bits(), "{} on sample {id}", c.name);
        seen += 1;
    }
    assert!(seen >= 3, "{seen} dataset slacks compared");
    // The same dataset is refused for a study whose text differs.
    let other = scratch("from-dataset-other");
    let tf2 = tuning_in(
        &other,
        &body.replace("\"ds\"", "\"../tune-from-dataset/ds\""),
    );
    let mut text = std::fs::read_to_string(other.join("greensite-maxq.toml")).unwrap();
    text.push_str("\n# another study text\n");
    std::fs::write(other.join("greensite-maxq.toml"), text).unwrap();
    let t2 = flexmc::tune::Tuning::load(&tf2).unwrap();
    let e = match flexmc::tune::tune(&t2, &Default::default(), &mut |_| {}) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("a dataset of another study text was used"),
    };
    assert!(
        e.contains("design.from_dataset") && e.contains("another study"),
        "{e}"
    );
}

/// A rigid body J θ̈ = u under a PD law u = −(kp + kd s) e^{−sτ} θ: with |L| = 1 at the
/// crossover ω_c, kp² + kd² ω_c² = J² ω_c⁴ and PM = atan2(kd ω_c, kp) − ω_c τ =
/// acos(kp / (J ω_c²)) − ω_c τ. PM falls with kp, so kp sits on its lower bound; in
/// ω_c it is largest where d/dω [acos(x) − ωτ] = 0, x = kp/(Jω²), i.e. 2x / (ω √(1 − x²))
/// = τ (solved here by bisection). With the crossover floor ω_min above that ω* the
/// floor is active: ω_c = ω_min. The tuner's search on flexmc's own margins of the loop
/// (PM as the soft slack, the crossover floor hard) finds both optima to 1e-3 relative
/// in kp, kd and PM from four starts, and reports the floor as binding (slack ≈ 0).
#[test]
fn tuner_finds_the_closed_form_pm_optimal_pd_gains_of_a_rigid_body_with_delay() {
    use flexmc::frequency::anyloop::{margins_of, LoopOptions};
    use flexmc::model::loops::{LoopInput, Rational};
    let (j, tau) = (1.0e5_f64, 0.04_f64);
    let (kp_lo, kp_hi, kd_lo, kd_hi) = (1.0e5_f64, 2.0e6_f64, 1.0e4_f64, 1.0e6_f64);
    let gains = |u: &[f64]| {
        (
            kp_lo * (kp_hi / kp_lo).powf(u[0]),
            kd_lo * (kd_hi / kd_lo).powf(u[1]),
        )
    };
    let margins = |kp: f64, kd: f64| {
        let input = LoopInput::transfer(
            vec!["pitch".into()],
            vec![vec![Rational::Poly {
                num: vec![kd, kp],
                den: vec![j, 0.0, 0.0],
            }]],
            vec![tau],
            "rigid-pd",
        )
        .unwrap();
        let r = margins_of(&input, &LoopOptions::default()).unwrap();
        let c = &r.loops[0].classical;
        (
            c.pm_deg.unwrap_or(f64::NAN),
            c.pm_freq_hz.unwrap_or(f64::NAN) * std::f64::consts::TAU,
        )
    };
    // ω* of kp_lo by bisection of 2x/(ω√(1−x²)) − τ (decreasing in ω).
    let g = |w: f64| {
        let x = kp_lo / (j * w * w);
        2.0 * x / (w * (1.0 - x * x).sqrt()) - tau
    };
    let (mut lo, mut hi) = (((kp_lo / j).sqrt()) * 1.0001, 100.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if g(mid) > 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    let w_star = 0.5 * (lo + hi);
    for (case, w_min) in [
        ("floor inactive", 0.2 * w_star),
        ("floor active", 1.7 * w_star),
    ] {
        let wc = w_min.max(w_star);
        let kd_want = ((j * wc * wc).powi(2) - kp_lo * kp_lo).sqrt() / wc;
        let pm_want = ((kp_lo / (j * wc * wc)).acos() - wc * tau).to_degrees();
        let slacks = |u: &[f64]| -> Result<Vec<f64>, ()> {
            let (kp, kd) = gains(u);
            let (pm, w) = margins(kp, kd);
            Ok(vec![pm / 90.0, (w - w_min) / w_min])
        };
        let hard = [false, true];
        for u0 in [[0.5, 0.5], [0.9, 0.1], [0.2, 0.9]] {
            let out = maximize_min(&u0, &hard, &settings(800, 4), slacks, |_| true).unwrap();
            let (kp, kd) = gains(&out.best.u);
            let (pm, w) = margins(kp, kd);
            println!("{case} from {u0:?}: kp {kp:.6e} (want {kp_lo:.6e}), kd {kd:.6e} (want {kd_want:.6e}), PM {pm:.6} (want {pm_want:.6}) deg, ω_c {w:.6} (ω* {w_star:.6}, floor {w_min:.6})");
            assert!((kp - kp_lo).abs() <= 1e-3 * kp_lo, "{case} {u0:?}: kp {kp}");
            assert!(
                (kd - kd_want).abs() <= 1e-3 * kd_want,
                "{case} {u0:?}: kd {kd} vs {kd_want}"
            );
            assert!(
                (pm - pm_want).abs() <= 1e-3 * pm_want,
                "{case} {u0:?}: PM {pm} vs {pm_want}"
            );
            let floor_slack = out.best.slacks[1];
            if case == "floor active" {
                assert!(
                    floor_slack.abs() < 1e-3,
                    "the floor binds: slack {floor_slack}"
                );
            } else {
                assert!(floor_slack > 0.5, "the floor is slack: {floor_slack}");
            }
        }
    }
}

/// `flexmc tune` writes its history and both verification datasets; `flexmc report`
/// on the tuned one with `--tuning` and `--baseline` adds the tuning section: the
/// parameters before and after as the history has them, the progress chart, and each
/// requirement's failures before and after equal to `flexmc check` on each dataset.
#[test]
fn the_report_has_a_tuning_section_with_the_history_and_the_verdicts_before_and_after() {
    let body =
        "[[parameters]]\npath = \"control.loops[*].kp\"\nlower = 0.8\nupper = 4.0\nlog = true\n\
                [design]\nsamples = 6\nseed = 5\n\
                [optimizer]\nmax_evaluations = 12\nstarts = 1\n\
                [verify]\nsamples = 24\n";
    let dir = scratch("report");
    let tf = tuning_in(&dir, body);
    let out = dir.join("out");
    let exe = env!("CARGO_BIN_EXE_flexmc");
    let o = std::process::Command::new(exe)
        .args(["tune", tf.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        o.status.code().is_some(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (hist, tuned, base) = (
        out.join("history.parquet"),
        out.join("verify-tuned"),
        out.join("verify-baseline"),
    );
    let page = dir.join("report.html");
    let r = std::process::Command::new(exe)
        .args([
            "report",
            tuned.to_str().unwrap(),
            "--tuning",
            hist.to_str().unwrap(),
            "--baseline",
            base.to_str().unwrap(),
            "--out",
            page.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains("<h2 id=\"tuning\">Tuning</h2>") && html.contains("tuning-progress"));
    // The parameter row: initial = the history's first row, tuned = its best row.
    let batches = flexmc::dataset::table::read_file(&hist).unwrap();
    use arrow_array::cast::AsArray;
    let col = |name: &str| -> Vec<f64> {
        batches
            .iter()
            .flat_map(|b| {
                b.column_by_name(name)
                    .unwrap()
                    .as_primitive::<arrow_array::types::Float64Type>()
                    .values()
                    .to_vec()
            })
            .collect()
    };
    let (kp, slack, viol) = (
        col("control.loops[*].kp"),
        col("min_slack"),
        col("violation"),
    );
    let best = (0..kp.len())
        .max_by(|&a, &b| {
            (viol[a], slack[a])
                .partial_cmp(&(viol[b], slack[b]))
                .unwrap()
        })
        .unwrap();
    let row = format!(
        "<td class=\"l\">control.loops[*].kp</td><td>{:.6}</td><td>{:.6}</td>",
        kp[0], kp[best]
    );
    assert!(html.contains(&row), "no row {row}");
    // Before/after equal to check on each dataset.
    let check = |d: &Path| {
        let ds = flexmc::dataset::integrity::Dataset::open(d, false).unwrap();
        let st = flexmc::study::Study::load(&dir.join("greensite-maxq.toml")).unwrap();
        flexmc::stats::check::check(&ds, &st.definition().requirements).unwrap()
    };
    let (b, t) = (check(&base), check(&tuned));
    for (vb, vt) in b.iter().zip(&t) {
        let cells = format!(
            "<td class=\"l\">{}</td><td>{}/{}</td><td class=\"{}\">{}</td>",
            vt.name,
            vb.failures,
            vb.n,
            match vb.status {
                flexmc::stats::check::Status::Pass => "pass",
                flexmc::stats::check::Status::Fail => "fail",
                flexmc::stats::check::Status::NotDemonstrated => "notdem",
            },
            vb.status
        );
        assert!(html.contains(&cells), "no before/after row for {}", vt.name);
        assert!(html.contains(&format!("<td>{}/{}</td>", vt.failures, vt.n)));
    }
}
