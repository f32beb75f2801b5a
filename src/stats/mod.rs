//! Acceptance statistics: binomial success-run sample sizes, Clopper–Pearson bounds,
//! one-sided nonparametric (order-statistic) tolerance bounds, summaries, and
//! rank-correlation sensitivity.

pub mod check;
pub mod sensitivity;
pub mod subset;

/// ln C(n, k) via ln Γ.
fn ln_choose(n: u64, k: u64) -> f64 {
    libm::lgamma(n as f64 + 1.0) - libm::lgamma(k as f64 + 1.0) - libm::lgamma((n - k) as f64 + 1.0)
}

/// P(X ≤ k) for X ~ Binomial(n, p), summed in log space.
pub fn binom_cdf(k: u64, n: u64, p: f64) -> f64 {
    if p <= 0.0 {
        return 1.0;
    }
    if p >= 1.0 {
        return if k >= n { 1.0 } else { 0.0 };
    }
    let (lp, lq) = (p.ln(), (-p).ln_1p());
    (0..=k.min(n))
        .map(|i| (ln_choose(n, i) + i as f64 * lp + (n - i) as f64 * lq).exp())
        .sum::<f64>()
        .min(1.0)
}

/// Most allowed failures [`required_samples`] is asked for by the front ends (its cost
/// grows as k log N).
pub const MAX_PLAN_FAILURES: u64 = 100_000;

/// Smallest N such that observing at most `k` failures in N samples demonstrates a
/// success probability of at least `r` with confidence `c`:
/// Σ_{i≤k} C(N,i)(1−R)^i R^(N−i) ≤ 1 − C.
pub fn required_samples(r: f64, c: f64, k: u64) -> u64 {
    // The tail is decreasing in N: exponential search then bisection.
    let ok = |n: u64| n > k && binom_cdf(k, n, 1.0 - r) <= 1.0 - c;
    let mut hi = (k + 1).max(1);
    while !ok(hi) {
        hi *= 2;
    }
    let mut lo = hi / 2;
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if ok(mid) {
            hi = mid
        } else {
            lo = mid
        }
    }
    hi
}

/// Clopper–Pearson upper bound on the failure probability with `k` failures in `n`
/// at confidence `c`: the p with P(X ≤ k | n, p) = 1 − c (the c-quantile of
/// Beta(k+1, n−k)); for k = 0 it is 1 − (1−c)^(1/n).
pub fn clopper_pearson_upper(k: u64, n: u64, c: f64) -> f64 {
    if k >= n {
        return 1.0;
    }
    if k == 0 {
        return 1.0 - (1.0 - c).powf(1.0 / n as f64);
    }
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if binom_cdf(k, n, mid) > 1.0 - c {
            lo = mid
        } else {
            hi = mid
        }
        if hi - lo < 1e-16 {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Largest number of allowed failures k for which the (k+1)-th worst of `n` samples is
/// a one-sided tolerance bound at (r, c), or None when n is too small.
pub fn tolerance_rank(n: u64, r: f64, c: f64) -> Option<u64> {
    if n == 0 || binom_cdf(0, n, 1.0 - r) > 1.0 - c {
        return None;
    }
    let mut k = 0;
    while k + 1 < n && binom_cdf(k + 1, n, 1.0 - r) <= 1.0 - c {
        k += 1;
    }
    Some(k)
}

/// Summary of one metric.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    /// Number of values.
    pub count: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation.
    pub std: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Percentiles 0.135, 2.275, 50, 97.725, 99.865 (linear interpolation).
    pub percentiles: [f64; 5],
    /// Sample ids of the worst (smallest) values, worst first.
    pub worst: Vec<u64>,
}

pub use crate::dataset::envelope::PERCENTILES;

/// The standard error of the mean from `replicates` randomized replicates (a Sobol'
/// study's independent scrambles: dispersed sample i belongs to replicate
/// (i − 1) mod R): s/√R of the R replicate means. `None` for fewer than two replicates
/// with values; the nominal (id 0) and non-finite values are left out.
pub fn replicate_standard_error(values: &[(u64, f64)], replicates: u64) -> Option<f64> {
    if replicates < 2 {
        return None;
    }
    let mut sums = vec![(0.0, 0u64); replicates as usize];
    for &(id, x) in values {
        if id > 0 && x.is_finite() {
            let r = ((id - 1) % replicates) as usize;
            sums[r].0 += x;
            sums[r].1 += 1;
        }
    }
    let means: Vec<f64> = sums
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(s, n)| s / *n as f64)
        .collect();
    let k = means.len();
    if k < 2 {
        return None;
    }
    let m = means.iter().sum::<f64>() / k as f64;
    let var = means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (k - 1) as f64;
    Some((var / k as f64).sqrt())
}

/// The sample ids of the `n` largest finite values, largest first (ties: smaller id
/// first).
pub fn largest_ids(values: &[(u64, f64)], n: usize) -> Vec<u64> {
    let mut v: Vec<(u64, f64)> = values
        .iter()
        .copied()
        .filter(|(_, x)| x.is_finite())
        .collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    v.iter().take(n).map(|x| x.0).collect()
}

/// Count, mean, std, min, max, percentiles and the `n_worst` smallest values' sample ids of (sample id, value) pairs; `None` when empty.
pub fn summarize(values: &[(u64, f64)], n_worst: usize) -> Option<Summary> {
    let mut v: Vec<(u64, f64)> = values
        .iter()
        .copied()
        .filter(|(_, x)| x.is_finite())
        .collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| {
        a.1.partial_cmp(&b.1)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.0.cmp(&b.0))
    });
    let n = v.len();
    let mean = v.iter().map(|x| x.1).sum::<f64>() / n as f64;
    let var = if n > 1 {
        v.iter().map(|x| (x.1 - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0)
    } else {
        0.0
    };
    let pct = |p: f64| {
        let pos = p / 100.0 * (n - 1) as f64;
        let (i, f) = (pos.floor() as usize, pos - pos.floor());
        if i + 1 < n {
            v[i].1 * (1.0 - f) + v[i + 1].1 * f
        } else {
            v[n - 1].1
        }
    };
    Some(Summary {
        count: n,
        mean,
        std: var.sqrt(),
        min: v[0].1,
        max: v[n - 1].1,
        percentiles: PERCENTILES.map(pct),
        worst: v.iter().take(n_worst).map(|x| x.0).collect(),
    })
}

/// Average ranks (ties share their mean rank) of finite-or-infinite values; the
/// caller has removed NaN. `total_cmp` orders every value, so no comparison is left
/// undecided (a NaN treated as "equal" used to leave its neighbours unsorted).
fn ranks(x: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && x[idx[j + 1]] == x[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for k in i..=j {
            r[idx[k]] = avg;
        }
        i = j + 1;
    }
    r
}

/// A rank correlation and the pairs it was computed from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RankCorrelation {
    /// Spearman's ρ over the pairs where both values are present (0 when either side
    /// is constant or fewer than two pairs remain).
    pub rho: f64,
    /// Pairs used.
    pub pairs: usize,
    /// Pairs left out because either value is NaN (a parameter or metric with no value
    /// for that sample).
    pub dropped: usize,
}

/// Spearman rank correlation of the pairs (x_i, y_i) where neither is NaN.
pub fn spearman(x: &[f64], y: &[f64]) -> RankCorrelation {
    let (xs, ys): (Vec<f64>, Vec<f64>) = x
        .iter()
        .zip(y)
        .filter(|(a, b)| !a.is_nan() && !b.is_nan())
        .map(|(a, b)| (*a, *b))
        .unzip();
    let pairs = xs.len();
    let dropped = x.len().min(y.len()) - pairs;
    let (rx, ry) = (ranks(&xs), ranks(&ys));
    let n = pairs as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let cov: f64 = rx.iter().zip(&ry).map(|(a, b)| (a - mx) * (b - my)).sum();
    let vx: f64 = rx.iter().map(|a| (a - mx).powi(2)).sum();
    let vy: f64 = ry.iter().map(|b| (b - my).powi(2)).sum();
    let rho = if pairs < 2 || vx == 0.0 || vy == 0.0 {
        0.0
    } else {
        cov / (vx * vy).sqrt()
    };
    RankCorrelation {
        rho,
        pairs,
        dropped,
    }
}

/// Parameters ranked by |Spearman ρ| with the metric, strongest first (ties keep the
/// parameters' order).
pub fn sensitivity(
    params: &[(String, Vec<f64>)],
    metric: &[f64],
) -> Vec<(String, RankCorrelation)> {
    let mut out: Vec<(String, RankCorrelation)> = params
        .iter()
        .map(|(n, x)| (n.clone(), spearman(x, metric)))
        .collect();
    out.sort_by(|a, b| b.1.rho.abs().total_cmp(&a.1.rho.abs()));
    out
}
