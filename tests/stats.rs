//! Acceptance statistics against the success-run and binomial tables (docs/acceptance.md), an independent incomplete-beta
//! computation, and synthetic datasets with known outcomes.

use std::path::{Path, PathBuf};
use std::process::Command;

use flexmc::dataset::table::{Table, Values};
use flexmc::stats::*;

#[test]
fn required_sample_counts_match_the_domain_table() {
    // R, C, [0, 1, 2, 3 failures allowed] (docs/acceptance.md).
    let table: [(f64, f64, [u64; 4]); 8] = [
        (0.9973, 0.90, [852, 1440, 1970, 2473]),
        (0.9973, 0.95, [1109, 1756, 2330, 2870]),
        (0.99865, 0.90, [1705, 2880, 3941, 4947]),
        (0.99865, 0.95, [2218, 3513, 4662, 5742]),
        (0.99, 0.90, [230, 388, 531, 667]),
        (0.99, 0.95, [299, 473, 628, 773]),
        (0.95, 0.90, [45, 77, 105, 132]),
        (0.95, 0.95, [59, 93, 124, 153]),
    ];
    for (r, c, ns) in table {
        for (k, n) in ns.iter().enumerate() {
            assert_eq!(required_samples(r, c, k as u64), *n, "R={r} C={c} k={k}");
        }
        // Zero failures: N ≥ ln(1−C)/ln R.
        assert_eq!(
            required_samples(r, c, 0),
            ((1.0 - c).ln() / r.ln()).ceil() as u64
        );
    }
}

/// Regularized incomplete beta I_x(a, b) by Lentz's continued fraction (independent of
/// the library's binomial sums).
fn inc_beta(x: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front =
        libm::lgamma(a + b) - libm::lgamma(a) - libm::lgamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - inc_beta(1.0 - x, b, a);
    }
    let tiny = 1e-300;
    let (mut c, mut d) = (1.0, 1.0 - (a + b) * x / (a + 1.0));
    if d.abs() < tiny {
        d = tiny;
    }
    d = 1.0 / d;
    let mut f = d;
    for m in 1..10_000 {
        let m = m as f64;
        for num in [
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0)),
        ] {
            d = 1.0 + num * d;
            if d.abs() < tiny {
                d = tiny;
            }
            c = 1.0 + num / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            f *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-16 {
            break;
        }
    }
    ln_front.exp() * f / a
}

#[test]
fn clopper_pearson_equals_exact_incomplete_beta() {
    for (k, n, c) in [
        (0u64, 852u64, 0.9),
        (0, 100, 0.95),
        (1, 1440, 0.9),
        (3, 2473, 0.9),
        (5, 200, 0.95),
        (12, 5000, 0.99),
        (40, 100, 0.9),
    ] {
        let ours = clopper_pearson_upper(k, n, c);
        // The bound is the C-quantile of Beta(k+1, n−k): I_p(k+1, n−k) = C.
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if inc_beta(mid, (k + 1) as f64, (n - k) as f64) < c {
                lo = mid
            } else {
                hi = mid
            }
        }
        let exact = 0.5 * (lo + hi);
        println!("k={k} n={n} C={c}: {ours:.12e} vs incomplete beta {exact:.12e}");
        assert!(
            (ours - exact).abs() <= 1e-10 * exact.max(1e-300) + 1e-15,
            "k={k} n={n}"
        );
        if k == 0 {
            assert!((ours - (1.0 - (1.0 - c).powf(1.0 / n as f64))).abs() < 1e-15);
        }
    }
}

/// A dataset with N dispersed samples whose `pm_deg` values are given; sample 0 is
/// the nominal. `status` marks rejected samples.
fn open(d: &Path) -> flexmc::dataset::integrity::Dataset {
    flexmc::dataset::integrity::Dataset::open(d, false).unwrap()
}

fn synthetic(dir: &Path, pm: &[f64], rejected: &[u64], reqs: &str) -> PathBuf {
    let _ = std::fs::remove_dir_all(dir);
    for t in ["samples", "margins", "modes", "seals"] {
        std::fs::create_dir_all(dir.join(t)).unwrap();
    }
    let n = pm.len() as u64;
    let mut seal = flexmc::dataset::seal::Seal::default();
    let study = format!("name = \"synthetic\"\nsamples = {n}\nseed = 1\n[[conditions]]\nvehicle = \"v.toml\"\n{reqs}");
    let manifest = serde_json::json!({
        "study_name": "synthetic", "study_hash": "0", "samples": n, "seed": 1, "chunk_samples": n + 1,
        "flexmc_version": "test", "study_text": study,
        "tables": ["margins", "modes", "samples"],
    });
    // A consistent dataset: every part stamped as the runner stamps it.
    let part = flexmc::dataset::layout::part_name(0, n);
    let stamp = |t: &mut Table, parts: Option<String>| {
        t.meta("study_hash", "0")
            .meta("master_seed", "1")
            .meta("samples_total", n.to_string())
            .meta("sample_range", format!("0-{n}"));
        if let Some(p) = parts {
            t.meta(flexmc::dataset::layout::PARTS_KEY, p);
        }
    };
    std::fs::write(dir.join("dataset.json"), manifest.to_string()).unwrap();
    let ids: Vec<u64> = (0..=n).collect();
    let mut s = Table::new();
    s.col("sample_id", "", Values::U64(ids.clone()))
        .col(
            "status",
            "",
            Values::Str(
                ids.iter()
                    .map(|i| {
                        if rejected.contains(i) {
                            "rejected"
                        } else {
                            "ok"
                        }
                        .to_string()
                    })
                    .collect(),
            ),
        )
        .col("message", "", Values::Str(vec![String::new(); ids.len()]));
    let n_margins = ids.len() - rejected.len();
    let kept: Vec<u64> = ids
        .iter()
        .copied()
        .filter(|i| !rejected.contains(i))
        .collect();
    let mut m = Table::new();
    m.col("sample_id", "", Values::U64(kept.clone()))
        .col("condition", "", Values::Str(vec!["c".into(); kept.len()]))
        .col("loop", "", Values::Str(vec!["pitch".into(); kept.len()]))
        .col(
            "pm_deg",
            "deg",
            Values::F64(
                kept.iter()
                    .map(|&i| Some(if i == 0 { 45.0 } else { pm[(i - 1) as usize] }))
                    .collect(),
            ),
        );
    stamp(&mut m, None);
    seal.parts.insert(
        "margins".into(),
        m.write(&dir.join("margins").join(&part)).unwrap(),
    );
    let mut md = Table::new();
    md.col("sample_id", "", Values::U64(vec![]))
        .col("condition", "", Values::Str(vec![]))
        .col("loop", "", Values::Str(vec![]))
        .col("mode", "", Values::Str(vec![]));
    stamp(&mut md, None);
    seal.parts.insert(
        "modes".into(),
        md.write(&dir.join("modes").join(&part)).unwrap(),
    );
    stamp(
        &mut s,
        Some(format!("margins={n_margins};modes=0;samples={}", ids.len())),
    );
    seal.parts.insert(
        "samples".into(),
        s.write(&dir.join("samples").join(&part)).unwrap(),
    );
    flexmc::dataset::seal::write(&flexmc::dataset::layout::seal_file(dir, 0, n), &seal).unwrap();
    dir.to_path_buf()
}

fn req(name: &str, limit: f64, r: f64, c: f64) -> String {
    format!("[[requirements]]\nname = \"{name}\"\nmetric = \"pm_deg\"\ncomparator = \">=\"\nlimit = {limit}\nprobability = {r}\nconfidence = {c}\n")
}

fn scratch(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("stats")
        .join(name)
}

#[test]
fn synthetic_dataset_passes_and_fails_where_it_should() {
    // 2000 samples, values 30 + i·0.01 except two failures below 20° at known ids.
    let mut pm: Vec<f64> = (0..2000)
        .map(|i| 30.0 + 0.01 * ((i * 7919) % 2000) as f64)
        .collect();
    pm[17] = 12.0;
    pm[999] = 19.5;
    let reqs = req("two failures, 0.9973/90", 20.0, 0.9973, 0.9)
        + &req("two failures, 0.99865/90", 20.0, 0.99865, 0.9)
        + &req("no failures", 10.0, 0.9973, 0.9);
    let d = synthetic(&scratch("known"), &pm, &[], &reqs);
    let (_, st) = flexmc::stats::check::load(&open(&d), None).unwrap();
    let v = flexmc::stats::check::check(&open(&d), &st.requirements).unwrap();
    // k = 2 in N = 2000: needs 1970 at (0.9973, 0.9) → pass; 3941 at (0.99865, 0.9) → fail.
    assert_eq!(
        (v[0].n, v[0].failures, v[0].n_needed, v[0].pass),
        (2000, 2, 1970, true)
    );
    assert_eq!((v[1].failures, v[1].n_needed, v[1].pass), (2, 3941, false));
    assert_eq!((v[2].failures, v[2].n_needed, v[2].pass), (0, 852, true));
    // Tolerance bound: the (k+1)-th smallest value, k the largest allowed failures
    // (Σ_{i≤k} C(N,i)(1−R)^i R^(N−i) ≤ 1 − C, computed here independently).
    let mut sorted = pm.clone();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
    for (i, r) in [(0usize, 0.9973f64), (1, 0.99865)] {
        let n = 2000u64;
        let tail = |k: u64| {
            (0..=k)
                .map(|j| {
                    (libm::lgamma(n as f64 + 1.0)
                        - libm::lgamma(j as f64 + 1.0)
                        - libm::lgamma((n - j) as f64 + 1.0)
                        + j as f64 * (1.0 - r).ln()
                        + (n - j) as f64 * r.ln())
                    .exp()
                })
                .sum::<f64>()
        };
        let k_allowed = (0..n).take_while(|&k| tail(k) <= 0.1).last();
        let expect = k_allowed.map(|k| sorted[k as usize]);
        assert_eq!(v[i].tolerance_bound, expect, "requirement {i}");
        // The tolerance bound verdict agrees with the Clopper–Pearson one.
        assert_eq!(v[i].tolerance_bound.is_some_and(|t| t >= 20.0), v[i].pass);
    }
    assert!((v[0].failure_upper_bound - clopper_pearson_upper(2, 2000, 0.9)).abs() < 1e-15);
}

/// Three statuses, not two: 200 samples without a violation cannot demonstrate
/// R = 0.9973 at C = 0.9 (N needed ln(0.1)/ln(0.9973) = 851.6 → 852), which is NOT
/// DEMONSTRATED; one sample below the limit is a FAIL whatever N; 2,000 samples without
/// a violation PASS. check prints the status, the Parquet table carries it.
#[test]
fn too_few_samples_without_a_violation_are_not_demonstrated_rather_than_failed() {
    let n_needed = ((0.1f64).ln() / (0.9973f64).ln()).ceil() as u64;
    assert_eq!(n_needed, 852);
    let pm: Vec<f64> = (0..200).map(|i| 40.0 + 0.01 * i as f64).collect();
    let mut with_one = pm.clone();
    with_one[50] = 25.0;
    let reqs = req("pm", 30.0, 0.9973, 0.9);
    use flexmc::stats::check::Status;
    for (name, values, n_big, want) in [
        ("clean-200", &pm, false, Status::NotDemonstrated),
        ("one-bad-200", &with_one, false, Status::Fail),
        ("clean-2000", &pm, true, Status::Pass),
    ] {
        let values: Vec<f64> = if n_big {
            (0..2000).map(|i| values[i % 200]).collect()
        } else {
            values.clone()
        };
        let d = synthetic(&scratch(name), &values, &[], &reqs);
        let (_, st) = flexmc::stats::check::load(&open(&d), None).unwrap();
        let v = flexmc::stats::check::check(&open(&d), &st.requirements).unwrap();
        assert_eq!(v[0].status, want, "{name}");
        assert_eq!(v[0].pass, want == Status::Pass, "{name}");
        if want == Status::NotDemonstrated {
            assert_eq!(v[0].n_needed, n_needed);
        }
        let text = flexmc::stats::check::VerdictText(&v).to_string();
        let row = text.lines().nth(1).unwrap();
        assert!(row.ends_with(want.as_str()), "{name}: {row}");
        let t = flexmc::stats::check::verdict_table(&v);
        let p = scratch(name).join("verdicts.parquet");
        t.write(&p).unwrap();
        let b = &flexmc::dataset::table::read_file(&p).unwrap()[0];
        let col = b
            .column_by_name("status")
            .unwrap()
            .as_any()
            .downcast_ref::<arrow_array::StringArray>()
            .unwrap()
            .value(0)
            .to_string();
        assert_eq!(col, want.as_str());
    }
}

#[test]
fn rejected_samples_count_as_failures_and_are_reported() {
    let pm: Vec<f64> = vec![35.0; 900];
    let d = synthetic(
        &scratch("rejected"),
        &pm,
        &[5, 6],
        &req("pm", 20.0, 0.9973, 0.9),
    );
    let (_, st) = flexmc::stats::check::load(&open(&d), None).unwrap();
    let v = flexmc::stats::check::check(&open(&d), &st.requirements).unwrap();
    assert_eq!(
        (v[0].n, v[0].failures, v[0].rejected_or_failed, v[0].pass),
        (900, 2, 2, false)
    );
    let reqs = req("pm", 20.0, 0.9973, 0.9).replace(
        "confidence = 0.9\n",
        "confidence = 0.9\nfailed_count_as_failures = false\n",
    );
    let d = synthetic(&scratch("rejected2"), &pm, &[5, 6], &reqs);
    let (_, st) = flexmc::stats::check::load(&open(&d), None).unwrap();
    let v = flexmc::stats::check::check(&open(&d), &st.requirements).unwrap();
    assert_eq!(
        (v[0].n, v[0].failures, v[0].rejected_or_failed, v[0].pass),
        (898, 0, 2, true)
    );
}

#[test]
fn check_exit_codes() {
    let exe = env!("CARGO_BIN_EXE_flexmc");
    let code = |d: &Path| {
        Command::new(exe)
            .arg("check")
            .arg(d)
            .output()
            .unwrap()
            .status
            .code()
            .unwrap()
    };
    let pass = synthetic(
        &scratch("exit-pass"),
        &vec![35.0; 900],
        &[],
        &req("pm", 20.0, 0.9973, 0.9),
    );
    assert_eq!(code(&pass), 0);
    let fail = synthetic(
        &scratch("exit-fail"),
        &vec![35.0; 800],
        &[],
        &req("pm", 20.0, 0.9973, 0.9),
    );
    assert_eq!(code(&fail), 1, "800 < 852 samples");
    assert_eq!(code(&scratch("does-not-exist")), 2);
    let bad = synthetic(
        &scratch("exit-bad"),
        &vec![35.0; 900],
        &[],
        &req("pm", 20.0, 0.9973, 0.9).replace("pm_deg", "pm_dg"),
    );
    let o = Command::new(exe).arg("check").arg(&bad).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown metric 'pm_dg'"));
    // plan prints the table value.
    let o = Command::new(exe)
        .args([
            "plan",
            "--probability",
            "0.99865",
            "--confidence",
            "0.95",
            "--failures",
            "2",
        ])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("4662 samples"));
}

#[test]
fn summaries_and_sensitivity_find_the_dominant_parameter() {
    // metric = 3·a − 0.2·b + small noise from c: a dominates.
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(4);
    let n = 500;
    let a: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let b: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let c: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let y: Vec<f64> = (0..n)
        .map(|i| 3.0 * a[i] - 0.2 * b[i] + 0.05 * c[i])
        .collect();
    let ranked = sensitivity(&[("b".into(), b), ("c".into(), c), ("a".into(), a)], &y);
    assert_eq!(ranked[0].0, "a");
    assert!(ranked[0].1.rho > 0.95 && ranked[1].0 == "b" && ranked[1].1.rho < 0.0);
    let s = summarize(
        &(0..n as u64)
            .map(|i| (i, y[i as usize]))
            .collect::<Vec<_>>(),
        3,
    )
    .unwrap();
    assert_eq!(s.count, n);
    let mut sorted = y.clone();
    sorted.sort_by(|p, q| p.partial_cmp(q).unwrap());
    assert_eq!(s.min, sorted[0]);
    assert_eq!(
        s.worst[0] as usize,
        y.iter().position(|v| *v == sorted[0]).unwrap()
    );
    assert!((s.percentiles[2] - (sorted[249] + sorted[250]) / 2.0).abs() < 1e-12);
}

/// Spearman's ρ by its definition, written independently of flexmc: pairs with a NaN
/// removed, each value's rank = 1 + (number below) + (ties − 1)/2 by counting (O(n²),
/// no sort), then Pearson's correlation of the ranks.
fn spearman_by_counting(x: &[f64], y: &[f64]) -> (f64, usize) {
    let pairs: Vec<(f64, f64)> = x
        .iter()
        .zip(y)
        .filter(|(a, b)| !a.is_nan() && !b.is_nan())
        .map(|(a, b)| (*a, *b))
        .collect();
    let rank = |v: &[f64]| -> Vec<f64> {
        v.iter()
            .map(|a| {
                let below = v.iter().filter(|b| *b < a).count() as f64;
                let equal = v.iter().filter(|b| *b == a).count() as f64;
                1.0 + below + (equal - 1.0) / 2.0
            })
            .collect()
    };
    let xs: Vec<f64> = pairs.iter().map(|p| p.0).collect();
    let ys: Vec<f64> = pairs.iter().map(|p| p.1).collect();
    let (rx, ry) = (rank(&xs), rank(&ys));
    let n = rx.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let sxy: f64 = rx.iter().zip(&ry).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = rx.iter().map(|a| (a - mx).powi(2)).sum();
    let syy: f64 = ry.iter().map(|b| (b - my).powi(2)).sum();
    (sxy / (sxx * syy).sqrt(), x.len() - pairs.len())
}

/// With ~6 % of the parameter values missing (NaN, as `summary` fills them
/// for samples without the parameter) and some metric values missing too, the
/// sensitivity equals the rank correlation of the complete pairs and says how many it
/// left out. (Sorting with NaN compared "equal" left the other values unsorted and
/// gave a wrong ρ.)
#[test]
fn spearman_with_missing_values_equals_an_independent_rank_correlation() {
    use flexmc::stats::spearman;
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(15);
    let n = 400;
    let mut x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    // Ties, as a discrete parameter would have.
    for v in x.iter_mut().step_by(7) {
        *v = 0.25;
    }
    let mut y: Vec<f64> = x
        .iter()
        .map(|a| a + 0.5 * rng.random_range(-1.0..1.0))
        .collect();
    let mut missing = 0;
    for i in 0..n {
        if rng.random_range(0.0..1.0) < 0.06 {
            x[i] = f64::NAN;
            missing += 1;
        } else if i % 50 == 3 {
            y[i] = f64::NAN;
            missing += 1;
        }
    }
    assert!(missing > 15, "{missing}");
    let (want, dropped) = spearman_by_counting(&x, &y);
    let got = spearman(&x, &y);
    assert_eq!(got.dropped, dropped);
    assert_eq!(got.pairs + got.dropped, n);
    assert!((got.rho - want).abs() < 1e-12, "{} vs {want}", got.rho);
    assert!(want > 0.5, "{want}: the test pairs are correlated");
}

/// The dataset's margins batches with `f` applied to every pm_deg value.
fn with_pm(
    ds: &flexmc::dataset::integrity::Dataset,
    f: impl Fn(Option<f64>) -> Option<f64>,
) -> Vec<arrow_array::RecordBatch> {
    ds.read_table("margins")
        .unwrap()
        .into_iter()
        .map(|b| {
            let i = b.schema().index_of("pm_deg").unwrap();
            let col = b
                .column(i)
                .as_any()
                .downcast_ref::<arrow_array::Float64Array>()
                .unwrap();
            let mapped: arrow_array::Float64Array = col.iter().map(&f).collect();
            let mut cols = b.columns().to_vec();
            cols[i] = std::sync::Arc::new(mapped);
            arrow_array::RecordBatch::try_new(b.schema(), cols).unwrap()
        })
        .collect()
}

/// Missing values fail unless the requirement says `missing = "pass"`;
/// infinite margins (no crossing at all) pass; a dataset whose every sample was
/// rejected (no margins part at all) is judged, not refused as "unknown metric".
#[test]
fn missing_values_fail_by_default_and_infinite_margins_pass() {
    use flexmc::schema::study::{MissingPolicy, StudyFile};
    // 100 samples: ids 1-10 have no value (every crossing in a mode window), ids
    // 11-20 an infinite margin, the rest 40°.
    let pm: Vec<f64> = (1..=100)
        .map(|i| match i {
            1..=10 => f64::NAN,
            11..=20 => f64::INFINITY,
            _ => 40.0,
        })
        .collect();
    let reqs = req("pm", 30.0, 0.9, 0.9);
    let d = synthetic(&scratch("missing"), &pm, &[], &reqs);
    // NaN stands in for a null in this synthetic table: make it null.
    let ds = open(&d);
    let samples = ds.read_table("samples").unwrap();
    let margins = with_pm(&ds, |v| v.filter(|x| !x.is_nan()));
    let (_, st): (_, StudyFile) = flexmc::stats::check::load(&ds, None).unwrap();
    let mut r = st.requirements[0].clone();
    let v = flexmc::stats::check::check_tables(&samples, &margins, &[], &[], &[r.clone()]).unwrap();
    assert_eq!((v[0].n, v[0].missing, v[0].failures), (100, 10, 10));
    r.missing = MissingPolicy::Pass;
    let v = flexmc::stats::check::check_tables(&samples, &margins, &[], &[], &[r.clone()]).unwrap();
    assert_eq!((v[0].n, v[0].missing, v[0].failures), (100, 10, 0));
    assert!(
        v[0].samples.iter().all(|(_, x)| x.is_finite()),
        "histogram values finite"
    );
    // A second row per sample (another flight time or condition) where ids 1-10 have
    // 40°: a known value elsewhere does not make up for the missing one.
    let known = with_pm(&ds, |v| v.map(|x| if x.is_nan() { 40.0 } else { x }));
    let both: Vec<_> = margins.iter().chain(&known).cloned().collect();
    let v = flexmc::stats::check::check_tables(&samples, &both, &[], &[], &[r.clone()]).unwrap();
    assert_eq!(
        (v[0].n, v[0].missing, v[0].failures),
        (100, 10, 0),
        "pass: known values decide"
    );
    r.missing = MissingPolicy::Fail;
    let v = flexmc::stats::check::check_tables(&samples, &both, &[], &[], &[r.clone()]).unwrap();
    assert_eq!(
        (v[0].n, v[0].missing, v[0].failures),
        (100, 10, 10),
        "fail: missing anywhere fails"
    );
    r.missing = MissingPolicy::Pass;
    // Every sample rejected and no margins part: judged (all fail), not an error.
    let all: Vec<u64> = (0..=100).collect();
    let d = synthetic(&scratch("rejected"), &pm, &all, &reqs);
    let ds = open(&d);
    let samples = ds.read_table("samples").unwrap();
    r.missing = MissingPolicy::Fail;
    let v = flexmc::stats::check::check_tables(&samples, &[], &[], &[], &[r]).unwrap();
    assert_eq!(
        (v[0].n, v[0].failures, v[0].rejected_or_failed),
        (100, 100, 100)
    );
    assert!(!v[0].pass);
}

/// For a metric where lower is better (a closed-loop real part), the summary's worst
/// sample ids are the largest values: a slow divergence, not the best-damped sample.
#[test]
fn worst_ids_of_a_lower_is_better_metric_are_its_largest_values() {
    let vals = [
        (1, -0.5),
        (2, 0.0117),
        (3, -0.2),
        (4, 0.002),
        (5, f64::NAN),
        (6, 0.002),
    ];
    assert_eq!(flexmc::stats::largest_ids(&vals, 3), vec![2, 4, 6]);
    assert!(flexmc::stats::check::higher_is_worse("cl_max_real_1_s"));
    assert!(!flexmc::stats::check::higher_is_worse("pm_deg"));
}
