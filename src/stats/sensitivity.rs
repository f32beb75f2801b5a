//! Which dispersions drive a metric, with their uncertainty (docs/sensitivity.md):
//!
//! - first-order variance shares S_j = Var(E[Y | X_j]) / Var(Y) from any dataset (a
//!   given-data estimator: the samples sorted by X_j into equal-count classes, the
//!   between-class share of the variance, adjusted for the classes' own degrees of
//!   freedom so an irrelevant parameter scores 0 on average);
//! - first-order and total Sobol' indices from a `saltelli` study (Saltelli 2010's
//!   first-order estimator, on outputs about their mean, and Jansen's total estimator
//!   on the A, B and A_B^j rows);
//! - a failure-driver ranking: the two-sample Kolmogorov–Smirnov distance between a
//!   parameter's values in failed and in passed samples, with the critical distance
//!   for the sample sizes at hand (Bonferroni over the parameters);
//! - Spearman correlations with their significance threshold.
//!
//! Every interval is a bootstrap over samples (rows of a Saltelli design), drawn from
//! a fixed seed so the same dataset gives the same interval.

use rand::{RngExt, SeedableRng};

use crate::study::dist::norm_quantile;

/// Bootstrap resamples behind every interval.
pub const BOOTSTRAP: usize = 400;
/// Two-sided confidence of the intervals.
pub const CONFIDENCE: f64 = 0.90;
/// Family-wise significance level of the rankings (Bonferroni over the parameters).
pub const ALPHA: f64 = 0.05;

/// An estimate with its bootstrap confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The estimate from all the data.
    pub value: f64,
    /// Lower end of the interval.
    pub lo: f64,
    /// Upper end of the interval.
    pub hi: f64,
}

/// The given-data first-order index of `y` on `x` (pairs with a NaN left out): the
/// samples sorted by x into ⌈√n⌉ equal-count classes (at most 200), and
/// S = 1 − [SS_within / (n − M)] / [SS_total / (n − 1)]. `None` below 8 pairs or for a
/// constant y.
pub fn first_order_given_data(x: &[f64], y: &[f64]) -> Option<f64> {
    let (xs, ys) = pairs(x, y);
    given_data(&xs, &ys, None)
}

fn pairs(x: &[f64], y: &[f64]) -> (Vec<f64>, Vec<f64>) {
    x.iter()
        .zip(y)
        .filter(|(a, b)| !a.is_nan() && !b.is_nan())
        .map(|(a, b)| (*a, *b))
        .unzip()
}

/// The estimator on the rows `rows` of (x, y) (all rows when `None`).
fn given_data(x: &[f64], y: &[f64], rows: Option<&[usize]>) -> Option<f64> {
    let mut idx: Vec<usize> = match rows {
        Some(r) => r.to_vec(),
        None => (0..x.len()).collect(),
    };
    let n = idx.len();
    if n < 8 {
        return None;
    }
    // Ties in x keep their row order: a stable sort, so the classes are reproducible.
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let m = ((n as f64).sqrt().ceil() as usize).clamp(2, 200);
    let mean = idx.iter().map(|&i| y[i]).sum::<f64>() / n as f64;
    let ss_total: f64 = idx.iter().map(|&i| (y[i] - mean).powi(2)).sum();
    if ss_total <= 0.0 {
        return None;
    }
    let mut ss_within = 0.0;
    for c in 0..m {
        let class = &idx[c * n / m..(c + 1) * n / m];
        let cm = class.iter().map(|&i| y[i]).sum::<f64>() / class.len() as f64;
        ss_within += class.iter().map(|&i| (y[i] - cm).powi(2)).sum::<f64>();
    }
    Some(1.0 - (ss_within / (n - m) as f64) / (ss_total / (n - 1) as f64))
}

/// How a bootstrap interval is placed around the estimate.
#[derive(Clone, Copy)]
enum Interval {
    /// [2θ̂ − q_{1−a}, 2θ̂ − q_a]: the basic bootstrap, which also corrects the
    /// estimator's own small-sample shift (Saltelli rows).
    Basic,
    /// The percentiles moved by θ̂ − mean(θ*): resampling duplicates samples, and a
    /// duplicate always shares its class, which shifts the given-data estimator
    /// upward by an artefact of resampling (≈ 0.025 at n = 1000), not of the data;
    /// only the spread is taken from the bootstrap.
    Centred,
}

/// A bootstrap interval of `stat` over resampled rows of `n` units. `None` when θ̂
/// is undefined.
fn bootstrap(
    n: usize,
    seed: u64,
    how: Interval,
    stat: impl Fn(Option<&[usize]>) -> Option<f64>,
) -> Option<Estimate> {
    let value = stat(None)?;
    let mut rng = rand::rngs::ChaCha12Rng::seed_from_u64(seed);
    let mut reps = Vec::with_capacity(BOOTSTRAP);
    let mut rows = vec![0; n];
    for _ in 0..BOOTSTRAP {
        for r in rows.iter_mut() {
            *r = rng.random_range(0..n);
        }
        if let Some(v) = stat(Some(&rows)) {
            reps.push(v);
        }
    }
    if reps.len() < BOOTSTRAP / 2 {
        return None;
    }
    reps.sort_by(f64::total_cmp);
    let a = (1.0 - CONFIDENCE) / 2.0;
    let q = |p: f64| reps[((p * reps.len() as f64) as usize).min(reps.len() - 1)];
    Some(match how {
        Interval::Basic => Estimate {
            value,
            lo: 2.0 * value - q(1.0 - a),
            hi: 2.0 * value - q(a),
        },
        Interval::Centred => {
            let shift = value - reps.iter().sum::<f64>() / reps.len() as f64;
            Estimate {
                value,
                lo: q(a) + shift,
                hi: q(1.0 - a) + shift,
            }
        }
    })
}

/// One parameter's first-order share of a metric's variance from the given data,
/// with its interval and its Spearman correlation.
#[derive(Debug, Clone, PartialEq)]
pub struct GivenData {
    /// The parameter (samples-table column).
    pub name: String,
    /// S_j and its bootstrap interval.
    pub first: Estimate,
    /// Spearman's ρ with the metric.
    pub rho: f64,
    /// The Kruskal–Wallis p-value of the metric's ranks across the estimator's classes
    /// (whether the conditional mean varies at all: distribution-free, not corrected
    /// for the number of parameters).
    pub p_value: f64,
    /// Pairs used.
    pub pairs: usize,
}

/// The Kruskal–Wallis test of y's ranks across the equal-count classes of x (the
/// estimator's classes), with the ties correction: H against χ²(M − 1).
fn kruskal_wallis(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len();
    if n < 8 {
        return 1.0;
    }
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let m = ((n as f64).sqrt().ceil() as usize).clamp(2, 200);
    let r = super::ranks(y);
    let nf = n as f64;
    let mut h = 0.0;
    for c in 0..m {
        let class = &idx[c * n / m..(c + 1) * n / m];
        let mean = class.iter().map(|&i| r[i]).sum::<f64>() / class.len() as f64;
        h += class.len() as f64 * (mean - (nf + 1.0) / 2.0).powi(2);
    }
    h *= 12.0 / (nf * (nf + 1.0));
    // Ties: divide by 1 − Σ(t³ − t)/(n³ − n) over the groups of tied y.
    let mut sorted = y.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mut ties = 0.0;
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && sorted[j + 1] == sorted[i] {
            j += 1;
        }
        let t = (j - i + 1) as f64;
        ties += t * t * t - t;
        i = j + 1;
    }
    let corr = 1.0 - ties / (nf * nf * nf - nf);
    if corr <= 0.0 {
        return 1.0;
    }
    chi2_upper(h / corr, (m - 1) as f64)
}

/// P(χ²_k > x): the regularized upper incomplete gamma Q(k/2, x/2), by its series
/// below a + 1 and its continued fraction above (Lentz).
pub fn chi2_upper(x: f64, k: f64) -> f64 {
    let (a, x) = (k / 2.0, x / 2.0);
    if x <= 0.0 {
        return 1.0;
    }
    let front = (-x + a * x.ln() - libm::lgamma(a)).exp();
    if x < a + 1.0 {
        let (mut ap, mut del) = (a, 1.0 / a);
        let mut sum = del;
        for _ in 0..10_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        return (1.0 - sum * front).clamp(0.0, 1.0);
    }
    let tiny = 1e-300;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / tiny;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..10_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < tiny {
            d = tiny;
        }
        c = b + an / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    (front * h).clamp(0.0, 1.0)
}

/// Whether a given-data index is significant at the family-wise [`ALPHA`] over
/// `tests` parameters: its Kruskal–Wallis p-value below ALPHA / tests.
pub fn given_data_significant(g: &GivenData, tests: usize) -> bool {
    g.p_value < ALPHA / tests.max(1) as f64
}

/// Every parameter's given-data first-order index of `metric`, largest first (a
/// parameter with too few pairs or a constant metric is left out). `seed` fixes the
/// bootstrap.
pub fn given_data_indices(
    params: &[(String, Vec<f64>)],
    metric: &[f64],
    seed: u64,
) -> Vec<GivenData> {
    let mut out: Vec<GivenData> = params
        .iter()
        .enumerate()
        .filter_map(|(k, (name, x))| {
            let (xs, ys) = pairs(x, metric);
            let first = bootstrap(
                xs.len(),
                seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                Interval::Centred,
                |r| given_data(&xs, &ys, r),
            )?;
            Some(GivenData {
                name: name.clone(),
                first,
                rho: super::spearman(&xs, &ys).rho,
                p_value: kruskal_wallis(&xs, &ys),
                pairs: xs.len(),
            })
        })
        .collect();
    out.sort_by(|a, b| b.first.value.total_cmp(&a.first.value));
    out
}

/// |ρ| above which a Spearman correlation over `n` pairs is significant at the
/// family-wise level [`ALPHA`] over `tests` parameters (two-sided; ρ√(n − 1) is
/// standard normal when the parameter does not matter).
pub fn spearman_threshold(n: usize, tests: usize) -> f64 {
    let a = ALPHA / tests.max(1) as f64;
    norm_quantile(1.0 - a / 2.0) / ((n.max(2) - 1) as f64).sqrt()
}

/// The first-order and total Sobol' indices of one parameter from a Saltelli design.
#[derive(Debug, Clone, PartialEq)]
pub struct SobolIndex {
    /// The parameter.
    pub name: String,
    /// First-order index S_j (Saltelli 2010) and its interval.
    pub first: Estimate,
    /// Total index S_Tj (Jansen 1999) and its interval.
    pub total: Estimate,
}

/// The Saltelli design's outputs: per base row r, f(A_r), f(B_r) and f(A_B^j_r) for
/// each parameter j (rows with a missing value are left out by the caller).
#[derive(Debug, Clone, Default)]
pub struct SaltelliRows {
    /// f(A) per row.
    pub a: Vec<f64>,
    /// f(B) per row.
    pub b: Vec<f64>,
    /// f(A_B^j) per parameter j, per row.
    pub ab: Vec<Vec<f64>>,
}

fn saltelli_stat(s: &SaltelliRows, j: usize, rows: Option<&[usize]>, total: bool) -> Option<f64> {
    let all: Vec<usize>;
    let rows = match rows {
        Some(r) => r,
        None => {
            all = (0..s.a.len()).collect();
            &all
        }
    };
    let n = rows.len() as f64;
    if rows.len() < 4 {
        return None;
    }
    let mean = rows.iter().map(|&r| s.a[r] + s.b[r]).sum::<f64>() / (2.0 * n);
    let var = rows
        .iter()
        .map(|&r| (s.a[r] - mean).powi(2) + (s.b[r] - mean).powi(2))
        .sum::<f64>()
        / (2.0 * n - 1.0);
    if var <= 0.0 {
        return None;
    }
    let ab = &s.ab[j];
    let num = if total {
        rows.iter().map(|&r| (s.a[r] - ab[r]).powi(2)).sum::<f64>() / (2.0 * n)
    } else {
        // f(B) about the mean: the same expectation (E f(A_B^j) = E f(A)), without
        // the variance a large mean multiplies in (a 32° phase margin that varies by
        // half a degree).
        rows.iter()
            .map(|&r| (s.b[r] - mean) * (ab[r] - s.a[r]))
            .sum::<f64>()
            / n
    };
    Some(num / var)
}

/// First-order and total indices of every parameter from a Saltelli design, largest
/// total first; `seed` fixes the bootstrap (over base rows).
pub fn saltelli_indices(names: &[String], rows: &SaltelliRows, seed: u64) -> Vec<SobolIndex> {
    let n = rows.a.len();
    let mut out: Vec<SobolIndex> = names
        .iter()
        .enumerate()
        .filter_map(|(j, name)| {
            let key = seed ^ (j as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            Some(SobolIndex {
                name: name.clone(),
                first: bootstrap(n, key, Interval::Basic, |r| {
                    saltelli_stat(rows, j, r, false)
                })?,
                total: bootstrap(n, key ^ 1, Interval::Basic, |r| {
                    saltelli_stat(rows, j, r, true)
                })?,
            })
        })
        .collect();
    out.sort_by(|a, b| b.total.value.total_cmp(&a.total.value));
    out
}

/// The two-sample Kolmogorov–Smirnov distance sup |F_a − F_b| (NaNs left out).
pub fn ks_distance(a: &[f64], b: &[f64]) -> f64 {
    let sorted = |v: &[f64]| {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
        s.sort_by(f64::total_cmp);
        s
    };
    let (a, b) = (sorted(a), sorted(b));
    if a.is_empty() || b.is_empty() {
        return 0.0;
    }
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (mut i, mut j, mut d) = (0, 0, 0.0f64);
    while i < a.len() && j < b.len() {
        // Step past every copy of the smaller value in both samples at once, so ties
        // between the samples do not count as a distance.
        let x = a[i].min(b[j]);
        while i < a.len() && a[i] == x {
            i += 1;
        }
        while j < b.len() && b[j] == x {
            j += 1;
        }
        d = d.max((i as f64 / na - j as f64 / nb).abs());
    }
    d
}

/// The Kolmogorov distribution's upper tail Q(λ) = 2 Σ_{k≥1} (−1)^{k−1} e^{−2k²λ²}.
pub fn kolmogorov_q(lambda: f64) -> f64 {
    if lambda < 0.2 {
        return 1.0;
    }
    let mut s = 0.0;
    for k in 1..=100 {
        let t = (-2.0 * (k * k) as f64 * lambda * lambda).exp();
        s += if k % 2 == 1 { t } else { -t };
        if t < 1e-16 {
            break;
        }
    }
    (2.0 * s).clamp(0.0, 1.0)
}

/// The p-value of a two-sample KS distance `d` between samples of `n` and `m` values
/// (the asymptotic distribution with Stephens' small-sample correction).
pub fn ks_p_value(d: f64, n: usize, m: usize) -> f64 {
    let ne = (n * m) as f64 / (n + m) as f64;
    let s = ne.sqrt();
    kolmogorov_q((s + 0.12 + 0.11 / s) * d)
}

/// The distance above which a two-sample KS test over `n` and `m` values rejects at
/// level `alpha` (the inverse of [`ks_p_value`], by bisection).
pub fn ks_critical(alpha: f64, n: usize, m: usize) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if ks_p_value(mid, n, m) > alpha {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// One parameter's distance between its failed and passed samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Driver {
    /// The parameter.
    pub name: String,
    /// The KS distance D.
    pub distance: f64,
    /// Its p-value (not corrected for the number of parameters).
    pub p_value: f64,
    /// Median of the parameter over the failed samples.
    pub failed_median: f64,
    /// Median over the passed samples.
    pub passed_median: f64,
}

/// The failure drivers of one requirement.
#[derive(Debug, Clone, PartialEq)]
pub struct FailureDrivers {
    /// Failed samples with values.
    pub failed: usize,
    /// Passed samples with values.
    pub passed: usize,
    /// The critical distance at [`ALPHA`] with Bonferroni over the parameters: a
    /// driver above it is significant.
    pub threshold: f64,
    /// Every parameter, largest distance first.
    pub drivers: Vec<Driver>,
}

fn median(v: &[f64]) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// The parameters ranked by the KS distance between their values in failed samples
/// (`failed[i]`) and passed ones; `None` when either group is empty.
pub fn failure_drivers(params: &[(String, Vec<f64>)], failed: &[bool]) -> Option<FailureDrivers> {
    let nf = failed.iter().filter(|f| **f).count();
    let np = failed.len() - nf;
    if nf == 0 || np == 0 {
        return None;
    }
    let mut drivers: Vec<Driver> = params
        .iter()
        .map(|(name, x)| {
            let (mut f, mut p) = (Vec::with_capacity(nf), Vec::with_capacity(np));
            for (v, bad) in x.iter().zip(failed) {
                if *bad {
                    f.push(*v)
                } else {
                    p.push(*v)
                }
            }
            let distance = ks_distance(&f, &p);
            Driver {
                name: name.clone(),
                distance,
                p_value: ks_p_value(distance, nf, np),
                failed_median: median(&f),
                passed_median: median(&p),
            }
        })
        .collect();
    drivers.sort_by(|a, b| b.distance.total_cmp(&a.distance));
    Some(FailureDrivers {
        failed: nf,
        passed: np,
        threshold: ks_critical(ALPHA / params.len().max(1) as f64, nf, np),
        drivers,
    })
}
