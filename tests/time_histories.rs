//! Time histories in dispersion runs: `time_histories` identical for any thread count,
//! shard split and resume; `envelopes` equal to in-memory order statistics (the same
//! definition as `flexmc summary`) whatever the search tuning, with ties and missing
//! values; memory flat in the sample count; bad simulation settings in a study.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, UInt64Type};
use arrow_array::{Array, RecordBatch};
use flexmc::dataset::envelope::{envelopes, EnvelopeOptions};
use flexmc::dataset::table::{Table, Values};
use flexmc::stats::{summarize, PERCENTILES};

mod common;

/// The shipped gust study with absolute vehicle path, `samples` and small chunks.
fn gust_study(dir: &Path, samples: u64, extra: &[(&str, &str)]) -> PathBuf {
    let text = std::fs::read_to_string("dispersions/greensite-maxq-gust.toml").unwrap();
    let vehicle = std::fs::canonicalize("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let mut text = text
        .replace("samples = 200", &format!("samples = {samples}"))
        .replace(
            "vehicle = \"vehicles/greensite-maxq.toml\"",
            &format!("vehicle = {:?}", vehicle.display().to_string()),
        )
        .replace("chunk_samples = 32", "chunk_samples = 8")
        .replace("break_at = \"axes\"", "break_at = \"axes\"\nn_points = 200");
    for (a, b) in extra {
        assert!(text.contains(a), "study text lacks {a}");
        text = text.replace(a, b);
    }
    let p = dir.join("study.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn batches(dir: &Path) -> Vec<RecordBatch> {
    flexmc::dataset::table::read_parts(dir).unwrap()
}

fn f64s(b: &RecordBatch, name: &str) -> Vec<Option<f64>> {
    let a = b.column_by_name(name).unwrap();
    let a = a.as_primitive::<Float64Type>();
    (0..a.len())
        .map(|i| (!a.is_null(i)).then(|| a.value(i)))
        .collect()
}

fn strs(b: &RecordBatch, name: &str) -> Vec<String> {
    let a = b.column_by_name(name).unwrap();
    let a = a.as_string::<i32>();
    (0..a.len()).map(|i| a.value(i).to_string()).collect()
}

/// Every envelope row against `summarize` of the cell's values gathered in memory.
fn check_envelope(th_dir: &Path, env: &Table) -> usize {
    // (condition, channel, t bits) → [(sample, value)]
    let mut cells: BTreeMap<(String, String, u64), Vec<(u64, f64)>> = BTreeMap::new();
    for b in batches(th_dir) {
        let ids = b.column_by_name("sample_id").unwrap();
        let ids = ids.as_primitive::<UInt64Type>();
        let cond = strs(&b, "condition");
        let t = f64s(&b, "t");
        for f in b.schema().fields() {
            let n = f.name();
            if ["sample_id", "condition", "t"].contains(&n.as_str()) {
                continue;
            }
            for (r, v) in f64s(&b, n).into_iter().enumerate() {
                let e = cells
                    .entry((cond[r].clone(), n.clone(), t[r].unwrap().to_bits()))
                    .or_default();
                if let Some(v) = v {
                    e.push((ids.value(r), v));
                }
            }
        }
    }
    let col = |n: &str| {
        env.columns
            .iter()
            .find(|c| c.0 == n)
            .unwrap_or_else(|| panic!("envelope column {n}"))
            .2
            .clone()
    };
    let (Values::Str(cond), Values::Str(chan), Values::F64(t), Values::U64(count)) =
        (col("condition"), col("channel"), col("t"), col("count"))
    else {
        panic!("envelope column types")
    };
    let get = |n: &str| match col(n) {
        Values::F64(v) => v,
        _ => panic!("{n} type"),
    };
    let (mean, std, min, max) = (get("mean"), get("std"), get("min"), get("max"));
    let pct: Vec<Vec<Option<f64>>> = ["p0_135", "p2_275", "p50", "p97_725", "p99_865"]
        .iter()
        .map(|n| get(n))
        .collect();
    assert_eq!(cond.len(), cells.len(), "one envelope row per cell");
    for r in 0..cond.len() {
        let key = (cond[r].clone(), chan[r].clone(), t[r].unwrap().to_bits());
        let vals = &cells[&key];
        assert_eq!(count[r] as usize, vals.len());
        let Some(s) = summarize(vals, 0) else {
            assert!(mean[r].is_none());
            continue;
        };
        let scale = s.max.abs().max(s.min.abs()).max(1e-300);
        assert_eq!(min[r], Some(s.min), "{key:?} min");
        assert_eq!(max[r], Some(s.max), "{key:?} max");
        for j in 0..PERCENTILES.len() {
            assert_eq!(
                pct[j][r],
                Some(s.percentiles[j]),
                "{key:?} p{}",
                PERCENTILES[j]
            );
        }
        assert!(
            (mean[r].unwrap() - s.mean).abs() <= 1e-13 * scale,
            "{key:?} mean"
        );
        assert!(
            (std[r].unwrap() - s.std).abs() <= 1e-12 * scale,
            "{key:?} std"
        );
    }
    cond.len()
}

fn same_values(a: &Table, b: &Table) {
    assert_eq!(a.columns.len(), b.columns.len());
    for (x, y) in a.columns.iter().zip(&b.columns) {
        assert_eq!(x.0, y.0);
        assert_eq!(format!("{:?}", x.2), format!("{:?}", y.2), "column {}", x.0);
    }
}

#[test]
fn envelopes_equal_in_memory_order_statistics() {
    let d = common::scratch("time_histories", "exact");
    let study = gust_study(&d, 40, &[]);
    let out = d.join("ds");
    let (ok, _, err) =
        common::flexmc_run(&[study.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let th = out.join("time_histories");
    let stored =
        flexmc::dataset::table::read_file(&out.join("envelopes").join("envelopes.parquet"))
            .unwrap();
    assert_eq!(stored.iter().map(|b| b.num_rows()).sum::<usize>(), 7 * 401);
    let env = envelopes(&th, EnvelopeOptions::default()).unwrap();
    let rows = check_envelope(&th, &env);
    assert_eq!(rows, 7 * 401);
    // The search tuning changes the number of passes, never the result.
    let tiny = envelopes(
        &th,
        EnvelopeOptions {
            bins: 2,
            collect_cap: 1,
        },
    )
    .unwrap();
    same_values(&env, &tiny);
    eprintln!(
        "passes: default {}, bins 2 / cap 1 {}",
        env.metadata["envelope_passes"], tiny.metadata["envelope_passes"]
    );
}

/// Hand-made time histories with heavy ties, a constant channel, missing values and
/// two conditions with different grids.
#[test]
fn envelopes_handle_ties_constants_and_missing_values() {
    let d = common::scratch("time_histories", "synthetic");
    let th = d.join("time_histories");
    std::fs::create_dir_all(&th).unwrap();
    for (part, chunk) in (0..5u64).enumerate() {
        let mut t = Table::new();
        let (mut id, mut cond, mut time, mut ties, mut spread, mut holes, mut flat) =
            (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
        for s in chunk * 100..(chunk + 1) * 100 {
            for (c, n_t) in [("liftoff", 3), ("max-q", 5)] {
                for k in 0..n_t {
                    id.push(s);
                    cond.push(c.to_string());
                    time.push(Some(k as f64 * 0.1));
                    ties.push(Some(((s * 31 + k) % 7) as f64));
                    spread.push(Some((((s * 7919 + 13 * k) % 1009) as f64 - 500.0) * 1e-3));
                    holes.push(if (s + k) % 3 == 0 {
                        None
                    } else {
                        Some(s as f64)
                    });
                    flat.push(Some(2.5));
                }
            }
        }
        t.col("sample_id", "", Values::U64(id))
            .col("condition", "", Values::Str(cond))
            .col("t", "s", Values::F64(time))
            .col("ties", "m", Values::F64(ties))
            .col("spread", "rad", Values::F64(spread))
            .col("holes", "", Values::F64(holes))
            .col("flat", "", Values::F64(flat));
        t.write(&th.join(format!("part-{part:03}.parquet")))
            .unwrap();
    }
    for opt in [
        EnvelopeOptions::default(),
        EnvelopeOptions {
            bins: 2,
            collect_cap: 1,
        },
        EnvelopeOptions {
            bins: 7,
            collect_cap: 3,
        },
    ] {
        let env = envelopes(&th, opt).unwrap();
        assert_eq!(check_envelope(&th, &env), 4 * (3 + 5));
    }
}

#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn time_histories_identical_for_threads_shards_and_resume() {
    let d = common::scratch("time_histories", "determinism");
    let study = gust_study(&d, 30, &[]);
    let s = study.to_str().unwrap();
    let tables = ["samples", "margins", "time_histories", "envelopes"];
    let run_to = |name: &str, extra: &[&str]| {
        let out = d.join(name);
        let mut args = vec![s, "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let (ok, _, err) = common::flexmc_run(&args);
        assert!(ok, "{name}: {err}");
        out
    };
    let one = run_to("one", &["--threads", "1"]);
    let reference = common::dataset_columns(&one, &tables);
    let two = run_to("two", &["--threads", "2"]);
    assert_eq!(reference, common::dataset_columns(&two, &tables));
    let sh = d.join("shards");
    for k in 1..=3 {
        let spec = format!("{k}/3");
        let mut args = vec![s, "--shard", spec.as_str(), "--out", sh.to_str().unwrap()];
        if k > 1 {
            args.push("--resume");
        }
        let (ok, _, err) = common::flexmc_run(&args);
        assert!(ok, "shard {k}: {err}");
    }
    assert_eq!(reference, common::dataset_columns(&sh, &tables));
    // What a kill leaves: chunks missing (their samples part absent) and no envelopes.
    for t in ["samples", "time_histories"] {
        std::fs::remove_file(two.join(t).join("part-000000008-000000015.parquet")).unwrap();
    }
    std::fs::remove_file(two.join("envelopes").join("envelopes.parquet")).unwrap();
    let (ok, _, err) = common::flexmc_run(&[s, "--out", two.to_str().unwrap(), "--resume"]);
    assert!(ok, "{err}");
    assert_eq!(reference, common::dataset_columns(&two, &tables));
}

/// Peak RSS of a 10,000-sample time-history run (no margins) stays within 20 % of a
/// 1,000-sample run: histories stream out per chunk and the envelope passes keep
/// per-cell state only.
#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn time_history_memory_stays_flat() {
    let d = common::scratch("time_histories", "memory");
    let study = gust_study(
        &d,
        1000,
        &[
            ("margins = true", "margins = false"),
            ("chunk_samples = 8", "chunk_samples = 256"),
            ("duration_s = 4.0", "duration_s = 1.0"),
            ("dt_s = 0.001", "dt_s = 0.002"),
        ],
    );
    common::assert_rss_flat(&study, &d, ("1000", "small"), ("10000", "large"));
    let rows: usize = batches(&d.join("large").join("time_histories"))
        .iter()
        .map(|b| b.num_rows())
        .sum();
    let ok: usize = batches(&d.join("large").join("samples"))
        .iter()
        .map(|b| strs(b, "status").iter().filter(|s| *s == "ok").count())
        .sum();
    assert!(ok > 9_900, "{ok} samples ok");
    assert_eq!(rows, ok * 101, "one history per ok sample");
}

/// A requirement on the peak |q̄ α| of each sample's time history.
const QA_REQ: &str = "[[requirements]]\nname = \"q-alpha\"\nchannel = \"q_alpha_pa_rad\"\nmetric = \"max_abs\"\ncomparator = \"<=\"\nlimit = 1e9\nprobability = 0.9\nconfidence = 0.9\n";

#[test]
fn bad_simulation_settings_in_a_study() {
    let d = common::scratch("time_histories", "bad");
    for (from, to, want) in [
        (
            "keep = [\"pitch_rad\"",
            "keep = [\"pitch_deg\"",
            "simulation.keep[0]: unknown channel 'pitch_deg'",
        ),
        (
            "duration_s = 4.0",
            "duration_s = -1.0",
            "simulation.duration_s: must be positive",
        ),
        (
            "[simulation]",
            "[simulation]\ninputs = [{ type = \"step\", actuator = \"vernier\", amp_rad = 0.01 }]",
            "simulation.inputs[0].actuator: unknown actuator 'vernier'",
        ),
        ("dt_s = 0.001", "dt_s = 0.05", "simulation.integrator.dt_s"),
        (
            "[simulation]",
            &format!("{QA_REQ}\n[simulation]"),
            "requirements[0].channel: 'q_alpha_pa_rad' is not a channel the time histories of condition 'max-q' hold",
        ),
        (
            "[simulation]",
            &format!("{}\n[simulation]", QA_REQ.replace("max_abs", "peak")),
            "requirements[0].metric: 'peak' is not a statistic of a time-history channel (known: max_abs, max, min, mean)",
        ),
        (
            "[simulation]",
            &format!("{QA_REQ}loop = \"pitch\"\n[simulation]"),
            "requirements[0].loop: a requirement on a time-history channel has no loop or mode",
        ),
    ] {
        let study = gust_study(&d, 5, &[(from, to)]);
        let out = d.join("ds");
        let (ok, _, err) =
            common::flexmc_run(&[study.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(!ok, "{to}: accepted");
        assert!(err.contains(want), "{to}: stderr lacks '{want}': {err}");
        assert!(!out.exists(), "{to}: left a dataset");
    }
}

/// `flexmc rerun` of a time-history study re-simulates the samples with exactly their
/// draws: every stored time-history row is reproduced bit for bit, and the re-run
/// carries every channel (the study keeps seven).
#[test]
fn rerun_reproduces_stored_time_histories_with_every_channel() {
    let d = common::scratch("time_histories", "rerun");
    let study = gust_study(&d, 10, &[("duration_s = 4.0", "duration_s = 1.0")]);
    let out = d.join("ds");
    let (ok, _, err) =
        common::flexmc_run(&[study.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let stored = batches(&out.join("time_histories"));
    let cases = flexmc::dataset::run::rerun(&out, None, &[0, 4, 9], true, false).unwrap();
    assert_eq!(cases.len(), 3);
    for case in cases {
        let (_, th) = case.outcome.unwrap();
        let th = th.expect("time history");
        assert!(th.names.len() > 20, "every channel: {}", th.names.len());
        let t = th.column("t").unwrap();
        let mut rows = 0;
        for b in &stored {
            let ids = b
                .column_by_name("sample_id")
                .unwrap()
                .as_primitive::<UInt64Type>();
            let ts = f64s(b, "t");
            for i in 0..b.num_rows() {
                if ids.value(i) != case.id {
                    continue;
                }
                let k = t
                    .iter()
                    .position(|x| x.to_bits() == ts[i].unwrap().to_bits())
                    .unwrap();
                for ch in [
                    "pitch_rad",
                    "q_rad_s",
                    "engine_pitch_torque_n_m",
                    "acc_z_m_s2",
                ] {
                    let v = f64s(b, ch)[i].unwrap();
                    assert_eq!(v.to_bits(), th.column(ch).unwrap()[k].to_bits(), "{ch}");
                }
                rows += 1;
            }
        }
        assert_eq!(
            rows,
            t.len(),
            "sample {}: every output time stored once",
            case.id
        );
    }
    // The CLI writes the full history next to the margins tables.
    let rr = d.join("rr");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args([
            "rerun",
            out.to_str().unwrap(),
            "--samples",
            "4",
            "--out",
            rr.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(rr.join("sample-4-max-q-time_history.parquet").exists());
    assert!(rr.join("sample-4-max-q-response.parquet").exists());
}

/// Requirements on time-history channels judge each dispersed sample on its statistic
/// of the channel, computed here from the stored rows (and its mean over 1–3 s,
/// `mean`): peak |q̄ α| (`max_abs`), the
/// largest α (`max`), the smallest α over t in [1, 3] s (`min` with `t_range_s`); the
/// verdicts' per-sample values equal them bit for bit and the failures are the samples
/// beyond each limit (the median, so about half fail). The study runs with the
/// requirement in it (checked against the kept channels at load).
#[test]
fn channel_requirements_judge_each_samples_statistic_of_its_history() {
    use flexmc::schema::study::{Comparator, MissingPolicy, Requirement};
    let d = common::scratch("time_histories", "channel-req");
    let keep = "keep = [\"pitch_rad\", \"q_rad_s\", \"engine_pitch_rad\", \"engine_pitch_torque_n_m\", \"fuel_z_m\", \"bend1_pitch_eta\", \"acc_z_m_s2\"]";
    let keep_more = keep.replace("]", ", \"alpha_rad\", \"q_alpha_pa_rad\"]");
    let study = gust_study(
        &d,
        30,
        &[
            (keep, keep_more.as_str()),
            ("[simulation]", &format!("{QA_REQ}\n[simulation]")),
        ],
    );
    let out = d.join("ds");
    let (ok, _, err) =
        common::flexmc_run(&[study.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    // Independent statistics from the stored rows.
    let (mut peak_qa, mut max_a, mut min_a) = (
        BTreeMap::<u64, f64>::new(),
        BTreeMap::<u64, f64>::new(),
        BTreeMap::<u64, f64>::new(),
    );
    // (sum, rows) of alpha over 1..3 s: the `mean` statistic.
    let mut sum_a = BTreeMap::<u64, (f64, f64)>::new();
    for b in batches(&out.join("time_histories")) {
        let ids = b
            .column_by_name("sample_id")
            .unwrap()
            .as_primitive::<UInt64Type>()
            .clone();
        let (t, qa, a) = (
            f64s(&b, "t"),
            f64s(&b, "q_alpha_pa_rad"),
            f64s(&b, "alpha_rad"),
        );
        for i in 0..b.num_rows() {
            let id = ids.value(i);
            if id == 0 {
                continue;
            }
            let (qa, a) = (qa[i].unwrap(), a[i].unwrap());
            let e = peak_qa.entry(id).or_insert(qa.abs());
            *e = e.max(qa.abs());
            let e = max_a.entry(id).or_insert(a);
            *e = e.max(a);
            let t = t[i].unwrap();
            if (1.0..=3.0).contains(&t) {
                let e = min_a.entry(id).or_insert(a);
                *e = e.min(a);
                let e = sum_a.entry(id).or_insert((0.0, 0.0));
                *e = (e.0 + a, e.1 + 1.0);
            }
        }
    }
    assert_eq!(peak_qa.len(), 30, "every dispersed sample has a history");
    let mean_a: BTreeMap<u64, f64> = sum_a.iter().map(|(k, (s, n))| (*k, s / n)).collect();
    let median = |m: &BTreeMap<u64, f64>| {
        let mut v: Vec<f64> = m.values().copied().collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let req = |metric: &str, channel: &str, cmp: Comparator, limit: f64, t: Option<[f64; 2]>| {
        Requirement {
            name: format!("{metric} {channel}"),
            metric: metric.into(),
            channel: Some(channel.into()),
            comparator: cmp,
            limit,
            probability: 0.9,
            confidence: 0.9,
            condition: None,
            loop_name: None,
            mode: None,
            t_range_s: t,
            failed_count_as_failures: true,
            missing: MissingPolicy::Fail,
        }
    };
    let reqs = [
        req(
            "max_abs",
            "q_alpha_pa_rad",
            Comparator::AtMost,
            median(&peak_qa),
            None,
        ),
        req("max", "alpha_rad", Comparator::AtMost, median(&max_a), None),
        req(
            "min",
            "alpha_rad",
            Comparator::AtLeast,
            median(&min_a),
            Some([1.0, 3.0]),
        ),
        req(
            "mean",
            "alpha_rad",
            Comparator::AtMost,
            median(&mean_a),
            Some([1.0, 3.0]),
        ),
    ];
    let ds = flexmc::dataset::integrity::Dataset::inspect(&out).unwrap();
    let verdicts = flexmc::stats::check::check(&ds, &reqs).unwrap();
    for ((v, r), want) in verdicts
        .iter()
        .zip(&reqs)
        .zip([&peak_qa, &max_a, &min_a, &mean_a])
    {
        let got: BTreeMap<u64, f64> = v.samples.iter().copied().collect();
        if r.metric == "mean" {
            // A sum over the rows: equal to rounding.
            assert_eq!(got.len(), want.len());
            for (k, x) in &got {
                assert!(
                    (x - want[k]).abs() <= 1e-12 * want[k].abs(),
                    "{}: sample {k}",
                    v.name
                );
            }
        } else {
            assert_eq!(&got, want, "{}: per-sample values", v.name);
        }
        let ge = r.comparator == Comparator::AtLeast;
        let fails = want
            .values()
            .filter(|x| if ge { **x < r.limit } else { **x > r.limit })
            .count() as u64;
        eprintln!(
            "{}: limit {:.6e}, {} of {} fail, pass {}",
            v.metric, r.limit, v.failures, v.n, v.pass
        );
        assert_eq!((v.n, v.failures), (30, fails), "{}", v.name);
        assert!(
            fails > 5 && fails < 25,
            "{}: the median splits the samples",
            v.name
        );
        assert!(!v.pass);
    }
    assert_eq!(verdicts[0].metric, "max_abs(q_alpha_pa_rad)");
    // The study's own requirement (limit 1e9) through `flexmc check`: passes.
    let (code, text, e) = common::flexmc(&["check", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{text}{e}");
    assert!(text.contains("max_abs(q_alpha_pa_rad)"), "{text}");
}
