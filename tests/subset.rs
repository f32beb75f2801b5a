//! Subset simulation against failure probabilities known in closed form: a linear
//! limit state in 10 standard normals (P = Φ(−β)) and a curved one, the outside of a
//! sphere (P = P(χ²₁₀ > c)), each over 100 seeded repetitions: the estimates against
//! the exact value and against their own stated coefficient of variation.

use flexmc::reliability::{subset_simulation, SubsetSettings};
use flexmc::stats::sensitivity::chi2_upper;

fn phi_minus(b: f64) -> f64 {
    0.5 * libm::erfc(b / std::f64::consts::SQRT_2)
}

/// (estimates, stated CoVs) over `reps` seeds.
fn repeat(
    reps: u64,
    d: usize,
    g: impl Fn(&[f64]) -> f64 + Sync + Copy,
) -> (Vec<f64>, Vec<f64>, usize) {
    let (mut p, mut cov, mut evals) = (Vec::new(), Vec::new(), 0);
    for seed in 0..reps {
        let s = SubsetSettings {
            seed,
            ..Default::default()
        };
        let r = subset_simulation(d, g, &s).unwrap();
        assert!(r.reached);
        p.push(r.probability);
        cov.push(r.cov);
        evals = evals.max(r.evaluations);
    }
    (p, cov, evals)
}

/// The claims of the estimator over repetitions: at least 90 of 100 estimates within
/// twice their own stated CoV of the exact value, the mean within 2 standard errors
/// plus a 5 % bias allowance (subset simulation's bias is O(1/N)), and the stated CoV
/// within 30 % of the observed spread.
fn judge(name: &str, exact: f64, p: &[f64], cov: &[f64]) {
    let n = p.len() as f64;
    let mean = p.iter().sum::<f64>() / n;
    let sd = (p.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let observed = sd / mean;
    let stated = cov.iter().sum::<f64>() / n;
    let within = p
        .iter()
        .zip(cov)
        .filter(|(x, c)| (*x / exact - 1.0).abs() <= 2.0 * *c)
        .count();
    eprintln!("{name}: exact {exact:.4e}, mean {mean:.4e}, observed CoV {observed:.3}, stated {stated:.3}, {within}/{} within 2 CoV", p.len());
    assert!(
        within as f64 >= 0.9 * n,
        "{name}: only {within} of {n} within 2 stated CoV"
    );
    assert!(
        (mean / exact - 1.0).abs() <= 2.0 * observed / n.sqrt() + 0.05,
        "{name}: mean {mean:e} vs {exact:e}"
    );
    assert!(
        (stated / observed - 1.0).abs() <= 0.3,
        "{name}: stated CoV {stated:.3} vs observed {observed:.3}"
    );
}

#[test]
fn subset_simulation_of_a_linear_limit_state_matches_phi_of_minus_beta() {
    let beta = 3.5;
    let a: Vec<f64> = (1..=10).map(|k| k as f64).collect();
    let norm = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    let g = move |x: &[f64]| beta - x.iter().zip(&a).map(|(x, a)| x * a).sum::<f64>() / norm;
    let (p, cov, evals) = repeat(100, 10, &g);
    judge("linear", phi_minus(beta), &p, &cov);
    // Four levels of 1000: 3700 evaluations against ~4e6 plain samples for a 10 % CoV.
    assert!(evals <= 4600, "{evals} evaluations");
}

#[test]
fn subset_simulation_outside_a_sphere_matches_the_chi_square_tail() {
    let c = 35.56;
    let g = move |x: &[f64]| c - x.iter().map(|v| v * v).sum::<f64>();
    let (p, cov, _) = repeat(100, 10, g);
    judge("sphere", chi2_upper(c, 10.0), &p, &cov);
}

#[test]
fn subset_simulation_is_the_same_on_any_thread_count_and_counts_undefined_points_as_failed() {
    let g = |x: &[f64]| if x[0] > 3.0 { f64::NAN } else { 3.0 - x[0] };
    let s = SubsetSettings {
        seed: 5,
        ..Default::default()
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let a = one.install(|| subset_simulation(3, g, &s).unwrap());
    let b = two.install(|| subset_simulation(3, g, &s).unwrap());
    assert_eq!(a.probability, b.probability);
    assert_eq!(a.points.len(), b.points.len());
    assert!(a
        .points
        .iter()
        .zip(&b.points)
        .all(|(p, q)| p.xi == q.xi && p.g.to_bits() == q.g.to_bits()));
    // Undefined beyond x₀ = 3 is failed: P = Φ(−3) = 1.35e-3.
    assert!(
        (a.probability / phi_minus(3.0) - 1.0).abs() < 3.0 * a.cov,
        "{} ± {}",
        a.probability,
        a.cov
    );
    // Bad settings are refused.
    let bad = SubsetSettings {
        p0: 0.3,
        ..Default::default()
    };
    assert!(subset_simulation(3, g, &bad)
        .unwrap_err()
        .to_string()
        .contains("p0 = 0.3"));
}

/// `flexmc rare-event` on the Greensite study's closed-loop stability (about 11 % of
/// samples fail, so one level decides): P within the combined uncertainty of the
/// shipped study's own 1000-sample Latin-hypercube count (109 failures), and every
/// point written with its level.
#[test]
fn rare_event_on_greensite_stability_agrees_with_the_monte_carlo_count() {
    let dir = std::env::temp_dir().join(format!("flexmc-rare-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("points.parquet");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args([
            "rare-event",
            "dispersions/greensite-maxq.toml",
            "--requirement",
            "closed loop stable",
            "--seed",
            "3",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line = text.lines().next().unwrap();
    let number_after = |tag: &str| -> f64 {
        let rest = line.split(tag).nth(1).unwrap();
        rest.split(',').next().unwrap().parse().unwrap()
    };
    let (p, cov) = (number_after(": "), number_after("CoV "));
    let mc = 109.0 / 1000.0;
    let se = (p * cov).hypot((mc * (1.0 - mc) / 1000.0f64).sqrt());
    assert!(
        (p - mc).abs() < 2.5 * se,
        "subset {p} ± {} vs Monte Carlo {mc}",
        p * cov
    );
    let f = std::fs::File::open(&out).unwrap();
    let r = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap();
    let rows: usize = r
        .map(|b| {
            let b = b.unwrap();
            assert!(b.schema().index_of("level").is_ok() && b.schema().index_of("slack").is_ok());
            b.num_rows()
        })
        .sum();
    assert_eq!(rows, 1000, "one level of 1000 points");
    let _ = std::fs::remove_dir_all(&dir);
}
