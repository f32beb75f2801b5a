//! Variance-based sensitivity and failure drivers against functions whose indices are
//! known in closed form (Ishigami & Homma 1990; a linear model of independent normals,
//! S_j = S_Tj = a_j² / Σ a²), the Kolmogorov distribution's published quantiles, and
//! the null distributions the significance thresholds claim.

use flexmc::stats::sensitivity::{
    chi2_upper, failure_drivers, first_order_given_data, given_data_indices,
    given_data_significant, kolmogorov_q, ks_critical, ks_distance, ks_p_value, saltelli_indices,
    spearman_threshold, SaltelliRows, CONFIDENCE,
};
use rand::{Rng, RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

fn rng(seed: u64) -> rand::rngs::ChaCha12Rng {
    rand::rngs::ChaCha12Rng::seed_from_u64(seed)
}

const PI: f64 = std::f64::consts::PI;

fn ishigami(x: &[f64]) -> f64 {
    x[0].sin() + 7.0 * x[1].sin().powi(2) + 0.1 * x[2].powi(4) * x[0].sin()
}

/// Ishigami's first-order and total indices (a = 7, b = 0.1).
fn ishigami_indices() -> ([f64; 3], [f64; 3]) {
    let (a, b) = (7.0, 0.1);
    let v = a * a / 8.0 + b * PI.powi(4) / 5.0 + b * b * PI.powi(8) / 18.0 + 0.5;
    let v1 = 0.5 * (1.0 + b * PI.powi(4) / 5.0).powi(2);
    let v2 = a * a / 8.0;
    let v13 = 8.0 * b * b * PI.powi(8) / 225.0;
    ([v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v])
}

fn uniform_pi(r: &mut impl Rng) -> f64 {
    -PI + 2.0 * PI * r.random::<f64>()
}

/// A Saltelli design of `n` rows of `d` inputs drawn by `draw`, evaluated by `f`.
fn saltelli(
    n: usize,
    d: usize,
    seed: u64,
    draw: fn(&mut rand::rngs::ChaCha12Rng) -> f64,
    f: impl Fn(&[f64]) -> f64,
) -> SaltelliRows {
    let mut r = rng(seed);
    let mut s = SaltelliRows {
        ab: vec![Vec::new(); d],
        ..Default::default()
    };
    for _ in 0..n {
        let a: Vec<f64> = (0..d).map(|_| draw(&mut r)).collect();
        let b: Vec<f64> = (0..d).map(|_| draw(&mut r)).collect();
        s.a.push(f(&a));
        s.b.push(f(&b));
        for j in 0..d {
            let mut x = a.clone();
            x[j] = b[j];
            s.ab[j].push(f(&x));
        }
    }
    s
}

fn normal(r: &mut rand::rngs::ChaCha12Rng) -> f64 {
    StandardNormal.sample(r)
}

fn names(d: usize) -> Vec<String> {
    (1..=d).map(|j| format!("x{j}")).collect()
}

#[test]
fn given_data_first_order_indices_of_ishigami_are_within_0_02_of_the_analytic_values() {
    let mut r = rng(1);
    let n = 20_000;
    let x: Vec<Vec<f64>> = (0..3)
        .map(|_| (0..n).map(|_| uniform_pi(&mut r)).collect())
        .collect();
    let y: Vec<f64> = (0..n)
        .map(|i| ishigami(&[x[0][i], x[1][i], x[2][i]]))
        .collect();
    let (s, _) = ishigami_indices();
    for j in 0..3 {
        let est = first_order_given_data(&x[j], &y).expect("defined");
        assert!(
            (est - s[j]).abs() < 0.02,
            "S{} = {est:.4}, analytic {:.4}",
            j + 1,
            s[j]
        );
    }
}

#[test]
fn saltelli_first_order_and_total_indices_of_ishigami_are_within_0_02_of_the_analytic_values() {
    let rows = saltelli(20_000, 3, 2, uniform_pi, ishigami);
    let (s, st) = ishigami_indices();
    let idx = saltelli_indices(&names(3), &rows, 9);
    for (j, name) in names(3).iter().enumerate() {
        let e = idx
            .iter()
            .find(|e| &e.name == name)
            .expect("every parameter");
        assert!(
            (e.first.value - s[j]).abs() < 0.02,
            "{name}: S = {:.4}, analytic {:.4}",
            e.first.value,
            s[j]
        );
        assert!(
            (e.total.value - st[j]).abs() < 0.02,
            "{name}: ST = {:.4}, analytic {:.4}",
            e.total.value,
            st[j]
        );
        assert!(e.first.lo <= e.first.value && e.first.value <= e.first.hi);
    }
    // Ranked by total index: x1 (0.558), x2 (0.442), x3 (0.244).
    assert_eq!(
        idx.iter().map(|e| e.name.as_str()).collect::<Vec<_>>(),
        ["x1", "x2", "x3"]
    );
}

const A: [f64; 3] = [1.0, 2.0, 0.5];

fn linear(x: &[f64]) -> f64 {
    x.iter().zip(A).map(|(x, a)| a * x).sum()
}

fn linear_index(j: usize) -> f64 {
    A[j] * A[j] / A.iter().map(|a| a * a).sum::<f64>()
}

/// The fraction of (repetition, parameter) intervals that hold the true index.
fn coverage(reps: u64, interval: impl Fn(u64) -> Vec<[f64; 3]>) -> f64 {
    let (mut hit, mut all) = (0, 0);
    for seed in 0..reps {
        for (lo, hi, truth) in interval(seed).into_iter().map(|v| (v[0], v[1], v[2])) {
            all += 1;
            hit += usize::from(lo <= truth && truth <= hi);
        }
    }
    hit as f64 / all as f64
}

#[test]
fn saltelli_bootstrap_intervals_cover_the_linear_models_indices_at_their_nominal_rate() {
    let c = coverage(200, |seed| {
        let rows = saltelli(400, 3, 1000 + seed, normal, linear);
        let idx = saltelli_indices(&names(3), &rows, seed);
        let mut v = Vec::new();
        for (j, name) in names(3).iter().enumerate() {
            let e = idx
                .iter()
                .find(|e| &e.name == name)
                .expect("every parameter");
            v.push([e.first.lo, e.first.hi, linear_index(j)]);
            v.push([e.total.lo, e.total.hi, linear_index(j)]);
        }
        v
    });
    assert!(
        (c - CONFIDENCE).abs() <= 0.05,
        "coverage {c:.3} against {CONFIDENCE}"
    );
}

#[test]
fn given_data_bootstrap_intervals_cover_the_linear_models_indices_at_their_nominal_rate() {
    let c = coverage(200, |seed| {
        let mut r = rng(5000 + seed);
        let n = 1000;
        let x: Vec<Vec<f64>> = (0..3)
            .map(|_| (0..n).map(|_| normal(&mut r)).collect())
            .collect();
        let y: Vec<f64> = (0..n)
            .map(|i| linear(&[x[0][i], x[1][i], x[2][i]]))
            .collect();
        let params: Vec<(String, Vec<f64>)> = names(3).into_iter().zip(x).collect();
        given_data_indices(&params, &y, seed)
            .into_iter()
            .map(|g| {
                let j: usize = g.name[1..].parse::<usize>().expect("x<j>") - 1;
                [g.first.lo, g.first.hi, linear_index(j)]
            })
            .collect()
    });
    assert!(
        (c - CONFIDENCE).abs() <= 0.05,
        "coverage {c:.3} against {CONFIDENCE}"
    );
}

#[test]
fn kolmogorov_tail_matches_its_published_critical_values() {
    // Smirnov's table: P(√n D > λ) = 0.10, 0.05, 0.01 at λ = 1.2238, 1.3581, 1.6276.
    for (lambda, p) in [(1.2238, 0.10), (1.3581, 0.05), (1.6276, 0.01)] {
        assert!(
            (kolmogorov_q(lambda) - p).abs() < 2e-4,
            "Q({lambda}) = {}",
            kolmogorov_q(lambda)
        );
    }
    // Large samples: the critical distance tends to c(α) √((n + m)/(n m)).
    let d = ks_critical(0.05, 20_000, 30_000);
    let asym = 1.3581 * ((50_000.0) / (20_000.0 * 30_000.0f64)).sqrt();
    assert!((d / asym - 1.0).abs() < 2e-3, "{d} vs {asym}");
}

#[test]
fn ks_distance_is_the_largest_gap_between_the_empirical_distributions() {
    // F_a and F_b of {1,2,3} and {2.5,3.5,4.5,5.5}: 2/3 − 0 on [2, 2.5), 1 − 1/4 on
    // [3, 3.5), the largest.
    let d = ks_distance(&[1.0, 2.0, 3.0], &[2.5, 3.5, 4.5, 5.5]);
    assert!((d - 0.75).abs() < 1e-12, "{d}");
    // Ties across the samples are no distance; identical samples are at 0.
    assert_eq!(
        ks_distance(&[1.0, 1.0, 2.0], &[1.0, 2.0, 1.0, 2.0, 1.0, 1.0]),
        0.0
    );
}

#[test]
fn the_ks_and_spearman_thresholds_reject_an_irrelevant_parameter_at_their_stated_rate() {
    // 2000 repetitions of 50 failed and 400 passed samples of one distribution: the
    // KS test at 5 % rejects about 5 % (it is slightly conservative); Spearman's
    // threshold likewise for ρ with an independent metric.
    let (mut ks, mut sp) = (0, 0);
    let reps = 2000;
    for seed in 0..reps {
        let mut r = rng(9000 + seed);
        let f: Vec<f64> = (0..50).map(|_| normal(&mut r)).collect();
        let p: Vec<f64> = (0..400).map(|_| normal(&mut r)).collect();
        ks += usize::from(ks_p_value(ks_distance(&f, &p), 50, 400) < 0.05);
        let y: Vec<f64> = (0..450).map(|_| normal(&mut r)).collect();
        let x: Vec<f64> = f.iter().chain(&p).copied().collect();
        sp += usize::from(flexmc::stats::spearman(&x, &y).rho.abs() > spearman_threshold(450, 1));
    }
    let (ks, sp) = (ks as f64 / reps as f64, sp as f64 / reps as f64);
    assert!(
        (0.03..=0.06).contains(&ks),
        "KS rejects {ks:.3} of null cases at 5 %"
    );
    assert!(
        (0.035..=0.065).contains(&sp),
        "Spearman rejects {sp:.3} of null cases at 5 %"
    );
}

#[test]
fn failure_drivers_rank_the_parameter_that_causes_the_failures_first_and_only_it_significant() {
    // Fails when x1 + 0.3 x2 > 1.5; x3 and x4 do nothing.
    let mut r = rng(77);
    let n = 2000;
    let x: Vec<Vec<f64>> = (0..4)
        .map(|_| (0..n).map(|_| normal(&mut r)).collect())
        .collect();
    let failed: Vec<bool> = (0..n).map(|i| x[0][i] + 0.3 * x[1][i] > 1.5).collect();
    let params: Vec<(String, Vec<f64>)> = names(4).into_iter().zip(x).collect();
    let d = failure_drivers(&params, &failed).expect("both groups");
    assert_eq!(d.drivers[0].name, "x1");
    assert!(d.drivers[0].distance > d.threshold && d.drivers[1].distance > d.threshold);
    assert_eq!(d.drivers[1].name, "x2");
    assert!(
        d.drivers[2..].iter().all(|v| v.distance < d.threshold),
        "{:?}",
        d.drivers
    );
    assert!(d.drivers[0].failed_median > d.drivers[0].passed_median);
}

#[test]
fn the_chi_square_tail_matches_its_published_quantiles() {
    // Upper 5 % and 1 % points of χ² with 1, 10 and 30 degrees of freedom; χ²(2) is
    // exponential, P = e^{−x/2}.
    for (x, k, p) in [
        (3.841459, 1.0, 0.05),
        (18.307038, 10.0, 0.05),
        (50.892181, 30.0, 0.01),
        (6.634897, 1.0, 0.01),
    ] {
        assert!(
            (chi2_upper(x, k) - p).abs() < 1e-6,
            "χ²({k}) > {x}: {}",
            chi2_upper(x, k)
        );
    }
    for x in [0.1, 1.0, 7.0, 40.0] {
        assert!((chi2_upper(x, 2.0) - (-x / 2.0f64).exp()).abs() < 1e-13);
    }
}

#[test]
fn the_given_data_significance_rejects_an_irrelevant_parameter_at_its_stated_rate_and_finds_a_weak_one(
) {
    // Kruskal–Wallis across the estimator's classes: about 5 % of 1000 null cases at
    // 5 % (one test), and a parameter carrying 3 % of the variance found at N = 1000
    // in more than 80 % of cases (87 % measured; Spearman finds a linear one sooner).
    let (mut null, mut weak) = (0, 0);
    let reps = 1000;
    for seed in 0..reps {
        let mut r = rng(20_000 + seed);
        let n = 1000;
        let x: Vec<f64> = (0..n).map(|_| normal(&mut r)).collect();
        let e: Vec<f64> = (0..n).map(|_| normal(&mut r)).collect();
        let params = vec![("x".to_string(), x.clone())];
        null += usize::from(given_data_significant(
            &given_data_indices(&params, &e, seed)[0],
            1,
        ));
        let y: Vec<f64> = x.iter().zip(&e).map(|(x, e)| 0.176 * x + e).collect();
        weak += usize::from(given_data_significant(
            &given_data_indices(&params, &y, seed)[0],
            1,
        ));
    }
    let null = null as f64 / reps as f64;
    assert!(
        (0.03..=0.07).contains(&null),
        "rejects {null:.3} of null cases at 5 %"
    );
    assert!(
        weak as f64 / reps as f64 > 0.8,
        "finds the 3 % parameter in {weak} of {reps}"
    );
}
