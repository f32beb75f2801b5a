//! The dispersion runner: identical tables for any thread count, shard split and
//! after a kill and resume; dataset protection; sample traceability.

use std::path::{Path, PathBuf};
use std::process::Command;

use arrow_array::Array;

mod common;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_flexmc")
}

fn scratch(name: &str) -> PathBuf {
    common::scratch("runner", name)
}

/// The shipped study, shrunk for tests: fewer samples, small chunks, coarser grid.
fn test_study(dir: &Path, samples: u64) -> PathBuf {
    common::greensite_study(dir, samples)
}

fn run(args: &[&str]) -> (bool, String, String) {
    common::flexmc_run(args)
}

fn tables(dir: &Path) -> Vec<(String, Vec<common::Col>)> {
    common::dataset_columns(dir, &["samples", "margins", "modes"])
}

/// The stored value of a margins column for (sample, loop), if that row exists.
fn stored(
    margins: &[arrow_array::RecordBatch],
    id: u64,
    loop_name: &str,
    column: &str,
) -> Option<f64> {
    use arrow_array::{Float64Array, StringArray, UInt64Array};
    for b in margins {
        let get = |c: &str| b.column_by_name(c).unwrap().clone();
        let (ids, loops, vals) = (get("sample_id"), get("loop"), get(column));
        let ids = ids.as_any().downcast_ref::<UInt64Array>().unwrap();
        let loops = loops.as_any().downcast_ref::<StringArray>().unwrap();
        let vals = vals.as_any().downcast_ref::<Float64Array>().unwrap();
        if let Some(i) =
            (0..b.num_rows()).find(|&i| ids.value(i) == id && loops.value(i) == loop_name)
        {
            return Some(vals.value(i));
        }
    }
    None
}

#[test]
fn thread_count_and_shards_do_not_change_the_tables() {
    let d = scratch("threads");
    let study = test_study(&d, 40);
    let s = study.to_str().unwrap();
    let one = d.join("one");
    let two = d.join("two");
    assert!(run(&[s, "--threads", "1", "--out", one.to_str().unwrap()]).0);
    assert!(run(&[s, "--threads", "2", "--out", two.to_str().unwrap()]).0);
    let t1 = tables(&one);
    assert_eq!(t1, tables(&two));
    // Three shards into one directory equal the single run.
    let sh = d.join("shards");
    for k in 1..=3 {
        let (ok, _, err) = run(&[
            s,
            "--shard",
            &format!("{k}/3"),
            "--out",
            sh.to_str().unwrap(),
            "--resume",
        ]
        .iter()
        .copied()
        .filter(|a| k > 1 || *a != "--resume")
        .collect::<Vec<_>>());
        assert!(ok, "shard {k}: {err}");
    }
    assert_eq!(t1, tables(&sh));
    // The samples table: nominal sample 0 plus 40, one column per dispersed target.
    let b = flexmc::dataset::table::read_parts(&one.join("samples")).unwrap();
    let rows: usize = b.iter().map(|x| x.num_rows()).sum();
    assert_eq!(rows, 41);
    let schema = b[0].schema();
    assert!(schema.field_with_name("modes[*].freq_hz#draw").is_ok());
    assert!(schema
        .field_with_name("conditions[*].aero.cn_alpha")
        .is_ok());
    let first =
        std::fs::File::open(one.join("samples").join("part-000000000-000000007.parquet")).unwrap();
    let builder =
        parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(first).unwrap();
    let md = builder.schema().metadata().clone();
    assert_eq!(md.get("master_seed").map(String::as_str), Some("20261214"));
    assert!(md.get("study_text").unwrap().contains("greensite"));
    assert!(
        md.contains_key("study_hash")
            && md.contains_key("flexmc_version")
            && md.contains_key("created_unix_s")
    );
    assert_eq!(md.get("sample_range").map(String::as_str), Some("0-7"));
}

#[test]
fn killed_run_resumes_to_the_uninterrupted_dataset() {
    let d = scratch("resume");
    let study = test_study(&d, 60);
    let s = study.to_str().unwrap();
    let full = d.join("full");
    assert!(run(&[s, "--threads", "2", "--out", full.to_str().unwrap()]).0);
    let part = d.join("part");
    let mut child = Command::new(exe())
        .args(["run", s, "--threads", "1", "--out", part.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    loop {
        let n = std::fs::read_dir(part.join("samples"))
            .map(|r| r.count())
            .unwrap_or(0);
        if n >= 2 || t0.elapsed().as_secs() > 60 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let done = std::fs::read_dir(part.join("samples")).unwrap().count();
    assert!(
        done < 8,
        "the run finished before it was killed ({done} parts)"
    );
    // The same command line joins the dataset and completes it (no
    // --resume needed); --resume on the complete dataset finds nothing to do.
    let (ok, out, err) = run(&[s, "--out", part.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("skipped as complete"), "{out}");
    let (ok, out, err) = run(&[s, "--out", part.to_str().unwrap(), "--resume"]);
    assert!(ok, "{err}");
    assert!(out.contains("0 samples run"), "{out}");
    assert_eq!(tables(&full), tables(&part));
    // No temporary files are left behind.
    for t in ["samples", "margins", "modes"] {
        assert!(std::fs::read_dir(part.join(t)).unwrap().all(|e| e
            .unwrap()
            .path()
            .extension()
            .unwrap()
            == "parquet"));
    }
}

#[test]
fn another_studys_dataset_is_never_overwritten() {
    let d = scratch("protect");
    let study = test_study(&d, 8);
    let s = study.to_str().unwrap();
    let out = d.join("ds");
    assert!(run(&[s, "--out", out.to_str().unwrap()]).0);
    let before = std::fs::read_to_string(out.join("dataset.json")).unwrap();
    // The refusal names what differs.
    let (ok, _, err) = run(&[s, "--out", out.to_str().unwrap(), "--seed", "7"]);
    assert!(
        !ok && err.contains("this study with seed 20261214 (this run: 7)"),
        "{err}"
    );
    let (ok, _, err) = run(&[s, "--out", out.to_str().unwrap(), "--seed", "7", "--resume"]);
    assert!(
        !ok && err.contains("this study with seed 20261214 (this run: 7)"),
        "{err}"
    );
    assert_eq!(
        before,
        std::fs::read_to_string(out.join("dataset.json")).unwrap()
    );
    assert!(run(&[s, "--out", out.to_str().unwrap(), "--seed", "7", "--force"]).0);
    // A directory that is not a dataset is refused too.
    let other = d.join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    let (ok, _, err) = run(&[s, "--out", other.to_str().unwrap()]);
    assert!(!ok && err.contains("not a flexmc dataset"), "{err}");
    // The command line's own hint, added to the library's facts.
    assert!(
        err.contains("refusing to write into it (use another --out, or --force)"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(other.join("notes.txt")).unwrap(),
        "mine"
    );
    // Bad study input: N = 0 and an unknown target.
    let (ok, _, err) = run(&[s, "--out", d.join("n0").to_str().unwrap(), "--samples", "0"]);
    assert!(!ok && err.contains("at least 1"), "{err}");
    let bad = std::fs::read_to_string(&study)
        .unwrap()
        .replace("target = \"base.mass_kg\"", "target = \"base.mas_kg\"");
    let bp = d.join("bad.toml");
    std::fs::write(&bp, bad).unwrap();
    let (ok, _, err) = run(&[
        bp.to_str().unwrap(),
        "--out",
        d.join("bad").to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("base.mass_kg") && err.contains("dispersions[0].target"),
        "{err}"
    );
    assert!(!d.join("bad").exists());
}

/// Re-applying a sample's recorded values to the nominal vehicle and re-running the
/// analysis reproduces its stored margins bit for bit.
#[test]
fn recorded_sample_values_reproduce_margins_exactly() {
    use arrow_array::{Float64Array, UInt64Array};
    let d = scratch("trace");
    let study_path = test_study(&d, 16);
    let out = d.join("ds");
    assert!(run(&[study_path.to_str().unwrap(), "--out", out.to_str().unwrap()]).0);
    let st = flexmc::study::Study::load(&study_path).unwrap();
    let sc = &st.vehicles[0];
    let (vpath, vdef, cond) = (&sc.path, &sc.nominal, &sc.cond);
    let sampler = flexmc::study::dispersion::Sampler::new(
        &st.path,
        vdef,
        &st.definition().dispersions,
        &st.definition().correlations,
        16,
        st.definition().seed,
        st.definition().scheme,
    )
    .unwrap();
    let samples = flexmc::dataset::table::read_parts(&out.join("samples")).unwrap();
    let margins = flexmc::dataset::table::read_parts(&out.join("margins")).unwrap();
    let cols = sampler.columns();
    let grid = flexmc::frequency::margins::GridOptions {
        f_min_hz: 0.01,
        f_max_hz: 50.0,
        n_points: 300,
    };
    let mut checked = 0;
    for b in &samples {
        let ids = b
            .column_by_name("sample_id")
            .unwrap()
            .as_any()
            .downcast_ref::<UInt64Array>()
            .unwrap();
        for r in 0..b.num_rows() {
            let values: Vec<f64> = cols
                .iter()
                .map(|c| {
                    b.column_by_name(c)
                        .unwrap()
                        .as_any()
                        .downcast_ref::<Float64Array>()
                        .unwrap()
                        .value(r)
                })
                .collect();
            let v = sampler.apply_values(vdef, vpath, &values).unwrap();
            let ctrl = v.control().unwrap().clone();
            let rep = flexmc::frequency::analysis::analyze(
                &v.condition(*cond).unwrap().with_control(&ctrl),
                flexmc::frequency::loops::BreakAt::Axes,
                &grid,
            )
            .unwrap();
            let id = ids.value(r);
            // The stored pitch row of this sample.
            let pm = stored(&margins, id, "pitch", "pm_deg").expect("stored row");
            let gl = stored(&margins, id, "pitch", "gm_low_db").expect("stored row");
            assert_eq!(
                pm.to_bits(),
                rep.loops[0].classical.pm_deg.unwrap().to_bits(),
                "sample {id}"
            );
            assert_eq!(
                gl.to_bits(),
                rep.loops[0].classical.gm_low_db.unwrap().to_bits(),
                "sample {id}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 17);
}

#[test]
fn rerun_reproduces_stored_margins_exactly() {
    let d = scratch("rerun");
    let study = test_study(&d, 12);
    let out = d.join("ds");
    assert!(run(&[study.to_str().unwrap(), "--out", out.to_str().unwrap()]).0);
    let again = flexmc::dataset::run::rerun(&out, None, &[3, 7], true, false).unwrap();
    let margins = flexmc::dataset::table::read_parts(&out.join("margins")).unwrap();
    for case in again {
        let id = case.id;
        let (rep, history) = case.outcome.unwrap();
        assert!(history.is_none(), "no [simulation] in this study");
        let rep = rep.expect("margins");
        for l in &rep.loops {
            let pm = stored(&margins, id, &l.loop_name, "pm_deg").expect("stored row");
            let da = stored(&margins, id, &l.loop_name, "disk_alpha").expect("stored row");
            assert_eq!(pm.to_bits(), l.classical.pm_deg.unwrap().to_bits());
            assert_eq!(da.to_bits(), l.disk.alpha.to_bits());
        }
        assert!(rep.responses[0].freq_hz.len() > 300, "full responses");
    }
    // The CLI writes each sample's tables.
    let o = Command::new(exe())
        .args([
            "rerun",
            out.to_str().unwrap(),
            "--samples",
            "3",
            "--out",
            d.join("rr").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(d
        .join("rr")
        .join("sample-3-max-q-response.parquet")
        .exists());
    let o = Command::new(exe())
        .args(["rerun", out.to_str().unwrap(), "--samples", "99"])
        .output()
        .unwrap();
    assert!(
        !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("not in the dataset")
    );
}

/// Peak RSS of a 20,000-sample margins run stays within 20 % of a 2,000-sample run:
/// results stream out chunk by chunk (coarse grid to keep the test short).
#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn memory_stays_flat_as_the_sample_count_grows() {
    let d = scratch("memory");
    let text = std::fs::read_to_string(test_study(&d, 2000))
        .unwrap()
        .replace("n_points = 300", "n_points = 100")
        .replace("chunk_samples = 8", "chunk_samples = 256");
    let study = d.join("mem.toml");
    std::fs::write(&study, text).unwrap();
    common::assert_rss_flat(&study, &d, ("2000", "small"), ("20000", "large"));
    let rows: usize = flexmc::dataset::table::read_parts(&d.join("large").join("samples"))
        .unwrap()
        .iter()
        .map(|b| b.num_rows())
        .sum();
    assert_eq!(rows, 20_001);
}

/// The in-memory pipeline: `run_in_memory` (the runner into a `MemorySink`)
/// gives the same results as the Parquet dataset of `flexmc run` — statuses, draws and
/// every margins value — and `evaluate_sample` of one id equals that sample's result.
#[test]
fn in_memory_results_equal_the_dataset() {
    use arrow_array::{Float64Array, StringArray, UInt64Array};
    let d = scratch("memory");
    let study_path = test_study(&d, 20);
    let out = d.join("dataset");
    let (ok, _, err) = run(&[study_path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let study = flexmc::study::Study::load(&study_path).unwrap();
    let opts = flexmc::dataset::run::RunOptions {
        out: out.clone(),
        threads: Some(2),
        shard: (0, 1),
        resume: false,
        force: false,
        samples: None,
        seed: None,
        cancel: None,
        evaluated: None,
    };
    let results = flexmc::dataset::run::run_in_memory(&study, &opts).unwrap();
    assert_eq!(results.len(), 21);
    let samples = flexmc::dataset::table::read_parts(&out.join("samples")).unwrap();
    let margins = flexmc::dataset::table::read_parts(&out.join("margins")).unwrap();
    let mut row = 0;
    for b in &samples {
        let ids = b.column_by_name("sample_id").unwrap();
        let ids = ids.as_any().downcast_ref::<UInt64Array>().unwrap();
        let st = b.column_by_name("status").unwrap();
        let st = st.as_any().downcast_ref::<StringArray>().unwrap();
        for i in 0..b.num_rows() {
            let r = &results[row];
            assert_eq!(r.id, ids.value(i));
            assert_eq!(r.status.as_str(), st.value(i));
            for (j, name) in b.schema().fields().iter().enumerate().skip(3) {
                let col = b.column(j);
                let col = col.as_any().downcast_ref::<Float64Array>().unwrap();
                assert_eq!(
                    r.values[j - 3].to_bits(),
                    col.value(i).to_bits(),
                    "{}",
                    name.name()
                );
            }
            row += 1;
        }
    }
    let mut compared = 0;
    for r in &results {
        for c in &r.conditions {
            let rep = c.margins.as_ref().unwrap();
            for l in &rep.loops {
                for (col, v) in [
                    ("pm_deg", l.classical.pm_deg),
                    ("gm_high_db", l.classical.gm_high_db),
                    ("disk_alpha", Some(l.disk.alpha)),
                ] {
                    let s = stored(&margins, r.id, &l.loop_name, col);
                    assert_eq!(
                        s.map(f64::to_bits),
                        v.map(f64::to_bits),
                        "{} {} {col}",
                        r.id,
                        l.loop_name
                    );
                    compared += 1;
                }
            }
        }
    }
    assert!(compared >= 21 * 2 * 3, "{compared}");
    let one = flexmc::study::evaluate_sample(&study, 7).unwrap();
    let pm = |r: &flexmc::study::SampleResult| {
        r.conditions[0].margins.as_ref().unwrap().loops[0]
            .classical
            .pm_deg
            .map(f64::to_bits)
    };
    assert_eq!(one.values, results[7].values);
    assert_eq!(pm(&one), pm(&results[7]));
}
