//! `scheme = "subset"`: subset simulation run as a study into a dataset. The claims:
//! the dataset's estimate (as `check` recomputes it from the rows) is the in-memory
//! subset simulation's (`flexmc rare-event`) at the same seed and N — both evaluated
//! through the ordinary sample path, so the dataset path adds no error; the files are
//! the same on one and two threads and after an interrupted run is resumed; bad
//! subset settings are refused naming the field. The estimator itself is checked
//! against closed forms and plain Monte Carlo in tests/subset.rs.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use flexmc::dataset::run::RunOptions;
use flexmc::reliability::{run_subset, subset_simulation, StudyLimit, SubsetSettings};

const PER_LEVEL: u64 = 200;

/// The shipped subset study at 200 points per level (chunks of 40: whole chains of 10)
/// on the 300-point grid, its vehicle by absolute path.
fn study(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string("dispersions/greensite-maxq-subset.toml").unwrap();
    let vehicle = std::fs::canonicalize("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let text = text
        .replace("samples = 1000", &format!("samples = {PER_LEVEL}"))
        .replace(
            "vehicle = \"vehicles/greensite-maxq.toml\"",
            &format!("vehicle = {:?}", vehicle.display().to_string()),
        )
        .replace("chunk_samples = 64", "chunk_samples = 45")
        .replace("break_at = \"axes\"", "break_at = \"axes\"\nn_points = 300");
    let p = dir.join("study.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn opts(out: std::path::PathBuf, threads: usize) -> RunOptions {
    RunOptions {
        out,
        threads: Some(threads),
        shard: (0, 1),
        resume: false,
        force: false,
        samples: None,
        seed: None,
        cancel: None,
        evaluated: None,
    }
}

#[test]
fn a_subset_dataset_gives_the_in_memory_subset_simulations_estimate_and_check_recomputes_it() {
    let d = common::scratch("subset-scheme", "estimate");
    let p = study(&d);
    let st = flexmc::study::Study::load(&p).unwrap();
    let run = run_subset(&st, &opts(d.join("ds"), 2), &mut |_| {}).unwrap();
    let est = run
        .estimate
        .clone()
        .expect("the run reached its last level");
    assert!(run.reached && run.levels.len() >= 2, "{:?}", run.levels);

    let limit = StudyLimit::new(&st, Some("rigid phase margin 30.5")).unwrap();
    let settings = SubsetSettings {
        per_level: PER_LEVEL as usize,
        max_levels: 8,
        seed: st.definition().seed,
        ..Default::default()
    };
    let mem = subset_simulation(limit.dims(), |x| limit.g(x), &settings).unwrap();
    assert_eq!(est.probability, mem.probability);
    assert_eq!(est.cov, mem.cov);
    assert_eq!(run.levels.len(), mem.levels.len());
    for (a, b) in run.levels.iter().zip(&mem.levels) {
        assert_eq!(a.threshold, b.threshold);
        assert_eq!(a.probability, b.probability);
        // Acceptance from the rows (a state that moved) is the chains' own count.
        assert!((a.acceptance - b.acceptance).abs() < 1e-12, "{a:?} {b:?}");
    }

    let ds = flexmc::dataset::integrity::Dataset::open(&d.join("ds"), false).unwrap();
    assert_eq!(
        ds.sample_counts(),
        (
            1 + PER_LEVEL * run.levels.len() as u64,
            1 + PER_LEVEL * run.levels.len() as u64
        )
    );
    let reqs = st.definition().requirements.clone();
    let v = flexmc::stats::check::check(&ds, &reqs).unwrap();
    assert_eq!(v.len(), 1, "only the subset requirement is judged");
    let s = v[0].subset.as_ref().unwrap();
    assert_eq!(s.probability, mem.probability);
    assert_eq!(s.cov, mem.cov);
    assert_eq!(s.interval, mem.interval);
    // The requirement's verdict rests on the one-sided bound at its confidence.
    let ub = flexmc::stats::subset::upper_bound(s.probability, s.cov, 0.9);
    assert_eq!(v[0].failure_upper_bound, ub);
    assert_eq!(v[0].pass, ub <= 1.0 - 0.9973);

    // A rerun of a chain state (its ξ from the samples table, not its id's stream)
    // gives its recorded value: here the last level's first point.
    let id = PER_LEVEL * (run.levels.len() as u64 - 1) + 1;
    let recorded = v[0].samples.iter().find(|s| s.0 == id).unwrap().1;
    let cases = flexmc::dataset::run::rerun(&d.join("ds"), None, &[id], false, false).unwrap();
    let pm = cases
        .iter()
        .flat_map(|c| c.outcome.as_ref().unwrap().0.as_ref().unwrap().loops.iter())
        .filter_map(|l| l.classical.pm_deg)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(pm, recorded, "sample {id}");

    // Every row has its level; the σ coordinates are not parameters.
    let samples = ds.read_table("samples").unwrap();
    let params = flexmc::stats::check::parameters_of(&samples).unwrap();
    assert!(params.iter().all(|(n, _)| !n.ends_with("#sigma")));
    assert_eq!(params.len(), limit.dims());
    let coords = flexmc::stats::check::coordinates_of(&samples).unwrap();
    assert_eq!(coords.len(), limit.dims());
    for b in &samples {
        let ids = b.column_by_name("sample_id").unwrap();
        let ids = ids
            .as_any()
            .downcast_ref::<arrow_array::UInt64Array>()
            .unwrap();
        let lv = b.column_by_name("level").unwrap();
        let lv = lv
            .as_any()
            .downcast_ref::<arrow_array::UInt64Array>()
            .unwrap();
        for i in 0..b.num_rows() {
            assert_eq!(lv.value(i), ids.value(i).saturating_sub(1) / PER_LEVEL);
        }
    }
}

#[test]
fn a_subset_dataset_is_identical_on_one_and_two_threads_and_after_an_interrupted_resume() {
    let d = common::scratch("subset-scheme", "determinism");
    let p = study(&d);
    let st = flexmc::study::Study::load(&p).unwrap();
    run_subset(&st, &opts(d.join("one"), 1), &mut |_| {}).unwrap();
    run_subset(&st, &opts(d.join("two"), 2), &mut |_| {}).unwrap();
    // Interrupted in level 1, then resumed.
    let cancel = Arc::new(AtomicBool::new(false));
    let mut o = opts(d.join("resumed"), 2);
    o.cancel = Some(cancel.clone());
    let mut calls = 0;
    let first = run_subset(&st, &o, &mut |_| {
        calls += 1;
        if calls == 7 {
            cancel.store(true, Ordering::SeqCst);
        }
    })
    .unwrap();
    assert!(first.summary.interrupted && first.estimate.is_none());
    assert!(flexmc::dataset::integrity::Dataset::open(&d.join("resumed"), false).is_err());
    let mut o = opts(d.join("resumed"), 2);
    o.resume = true;
    let second = run_subset(&st, &o, &mut |_| {}).unwrap();
    assert!(second.summary.chunks_skipped > 0 && second.estimate.is_some());
    let tables = ["samples", "margins", "modes"];
    let one = common::dataset_columns(&d.join("one"), &tables);
    assert_eq!(one, common::dataset_columns(&d.join("two"), &tables));
    assert_eq!(one, common::dataset_columns(&d.join("resumed"), &tables));
    for dir in ["one", "two", "resumed"] {
        assert_eq!(
            std::fs::read_to_string(d.join(dir).join("seals/levels.json")).unwrap(),
            std::fs::read_to_string(d.join("one/seals/levels.json")).unwrap()
        );
    }
}

#[test]
fn bad_subset_settings_are_refused_naming_the_field() {
    let d = common::scratch("subset-scheme", "refusals");
    let p = study(&d);
    let text = std::fs::read_to_string(&p).unwrap();
    let cases: [(&str, String, &str); 6] = [
        (
            "no [subset]",
            text.replace(
                "[subset]\nrequirement = \"rigid phase margin 30.5\"\np0 = 0.1\nmax_levels = 8\n",
                "",
            ),
            "scheme",
        ),
        (
            "[subset] without the scheme",
            text.replace("scheme = \"subset\"", "scheme = \"random\""),
            "subset",
        ),
        (
            "unknown requirement",
            text.replace(
                "requirement = \"rigid phase margin 30.5\"",
                "requirement = \"nope\"",
            ),
            "subset.requirement",
        ),
        (
            "p0 without whole chains",
            text.replace("p0 = 0.1", "p0 = 0.3"),
            "subset.p0",
        ),
        (
            "no levels",
            text.replace("max_levels = 8", "max_levels = 0"),
            "subset.max_levels",
        ),
        (
            "a simulation",
            format!("{text}\n[simulation]\nduration_s = 1.0\n"),
            "simulation",
        ),
    ];
    for (what, t, field) in cases {
        let q = d.join("bad.toml");
        std::fs::write(&q, t).unwrap();
        let e = flexmc::study::Study::load(&q).expect_err(what).to_string();
        assert!(e.contains(field) && e.contains("bad.toml"), "{what}: {e}");
    }
    // The plain runner refuses a subset study rather than sampling it as random.
    let st = flexmc::study::Study::load(&p).unwrap();
    let e = flexmc::dataset::run::run(&st, &opts(d.join("plain"), 1), &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("subset"), "{e}");
    assert!(!d.join("plain").exists());
}
