//! The subset-simulation estimator (Au & Beck 2001) of a failure probability from the
//! limit-state values g of its levels — the figures `reliability::subset` computes as
//! it goes and `check` recomputes from a subset dataset's rows, so both say the same.
//!
//! A level of N points (level 0 independent; later levels p₀ N chains of 1/p₀ states,
//! chain after chain) has as its next threshold b the midpoint of its p₀ N-th and
//! (p₀ N + 1)-th smallest g, and P(g ≤ b | previous level) = p₀; the last level (at
//! least p₀ N points with g ≤ 0, or the most levels allowed) contributes the fraction
//! of its points that fail. P ≈ Π of the levels' probabilities; each level's squared
//! coefficient of variation is (1 − P_i)/(N P_i) · (1 + γ_i), γ_i from the correlation
//! of the failure indicators along its chains (0 for level 0), and the squares add up.

use crate::study::dispersion::{norm_quantile, subset_chains};

/// One level's figures.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LevelSummary {
    /// The threshold this level's points are conditioned on (+∞ for level 0).
    pub conditioned_on: f64,
    /// The next threshold (this level's p₀-quantile of g), or 0 at the last level
    /// (unless no point failed there: then its p₀-quantile, an upper bound).
    pub threshold: f64,
    /// P(g ≤ threshold | g ≤ conditioned_on) as estimated.
    pub probability: f64,
    /// Its squared coefficient of variation.
    pub cov2: f64,
    /// Fraction of the chains' candidates accepted (level 0: 1; NaN where not known).
    pub acceptance: f64,
}

/// A level assessed: its figures, whether it is the last, and its seeds.
#[derive(Debug, Clone)]
pub struct LevelAssessment {
    /// The figures (acceptance left as given).
    pub summary: LevelSummary,
    /// The last level: failures reached p₀ N, or the levels ran out.
    pub last: bool,
    /// The levels ran out before any point failed: the estimate is an upper bound.
    pub bound: bool,
    /// The indices of the p₀ N smallest g, smallest first (ties: lower index): the
    /// next level's chain seeds.
    pub seeds: Vec<usize>,
}

/// Why a set of levels cannot be a subset simulation.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SubsetError {
    /// p₀ N or 1/p₀ is not whole, or p₀ is outside (0, 0.5].
    #[error("p0 = {p0} with {per_level} points per level: p0 must be in (0, 0.5] with 1/p0 and p0 * N whole numbers")]
    Settings {
        /// p₀.
        p0: f64,
        /// N.
        per_level: usize,
    },
}

/// (chains p₀ N, states per chain 1/p₀) of a level of `per_level` points.
pub fn chain_shape(per_level: usize, p0: f64) -> Result<(usize, usize), SubsetError> {
    subset_chains(per_level, p0).ok_or(SubsetError::Settings { p0, per_level })
}

/// Au & Beck's γ of a level from its chains' failure indicators (chains of equal length).
fn gamma(chains: &[Vec<bool>], p: f64) -> f64 {
    let (nc, ns) = (chains.len(), chains.first().map_or(0, Vec::len));
    if ns < 2 || p <= 0.0 || p >= 1.0 {
        return 0.0;
    }
    let n = (nc * ns) as f64;
    let r0 = p * (1.0 - p);
    let mut gamma = 0.0;
    for k in 1..ns {
        let mut s = 0.0;
        for c in chains {
            for l in 0..ns - k {
                s += f64::from(u8::from(c[l] && c[l + k]));
            }
        }
        let rk = s / (n - (k * nc) as f64) - p * p;
        gamma += 2.0 * (1.0 - k as f64 / ns as f64) * rk / r0;
    }
    gamma.max(0.0)
}

/// Level `level` (of at most `max_levels` after level 0) with values `g` in chain order
/// (undefined values as −∞), conditioned on `conditioned_on`.
pub fn assess_level(
    g: &[f64],
    level: usize,
    (nc, ns): (usize, usize),
    p0: f64,
    max_levels: usize,
    conditioned_on: f64,
) -> LevelAssessment {
    let n = g.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| g[a].total_cmp(&g[b]).then(a.cmp(&b)));
    let failures = g.iter().filter(|v| **v <= 0.0).count();
    let last = failures >= nc || level == max_levels;
    // At the last level: the failures' fraction; with none (the levels ran out first),
    // this level's p₀-quantile still bounds P from above.
    let bound = last && failures == 0;
    let (b, p_level) = if last && !bound {
        (0.0, failures as f64 / n as f64)
    } else {
        (0.5 * (g[order[nc - 1]] + g[order[nc]]), p0)
    };
    let gam = if level == 0 {
        0.0
    } else {
        let ind: Vec<Vec<bool>> = (0..nc)
            .map(|c| (0..ns).map(|s| g[c * ns + s] <= b).collect())
            .collect();
        gamma(&ind, p_level)
    };
    let cov2 = if p_level > 0.0 {
        (1.0 - p_level) / (n as f64 * p_level) * (1.0 + gam)
    } else {
        f64::INFINITY
    };
    order.truncate(nc);
    LevelAssessment {
        summary: LevelSummary {
            conditioned_on,
            threshold: b,
            probability: p_level,
            cov2,
            acceptance: 1.0,
        },
        last,
        bound,
        seeds: order,
    }
}

/// The estimate of a run of levels.
#[derive(Debug, Clone, PartialEq)]
pub struct SubsetEstimate {
    /// P(fail): the product of the levels' probabilities.
    pub probability: f64,
    /// Its coefficient of variation.
    pub cov: f64,
    /// The two-sided interval at `confidence` (log-normal with that CoV).
    pub interval: (f64, f64),
}

/// P, CoV and the two-sided log-normal interval at `confidence` of `levels`.
pub fn estimate(levels: &[LevelSummary], confidence: f64) -> SubsetEstimate {
    let probability: f64 = levels.iter().map(|l| l.probability).product();
    let cov = levels.iter().map(|l| l.cov2).sum::<f64>().sqrt();
    let z = norm_quantile(0.5 + confidence / 2.0);
    let s = (1.0 + cov * cov).ln().sqrt();
    SubsetEstimate {
        probability,
        cov,
        interval: (probability * (-z * s).exp(), probability * (z * s).exp()),
    }
}

/// The one-sided upper bound at `confidence` of an estimate with coefficient of
/// variation `cov` (log-normal), what `check` compares with 1 − R.
pub fn upper_bound(probability: f64, cov: f64, confidence: f64) -> f64 {
    let s = (1.0 + cov * cov).ln().sqrt();
    (probability * (norm_quantile(confidence) * s).exp()).min(1.0)
}

/// Every level of a subset dataset assessed from its points' g in id order: level l
/// holds points l N .. (l + 1) N. The levels must end where the run ended (the last
/// one is the first that `assess_level` calls last); `None` when they do not.
pub fn assess_levels(
    g: &[f64],
    per_level: usize,
    p0: f64,
    max_levels: usize,
) -> Result<Option<Vec<LevelAssessment>>, SubsetError> {
    let shape = chain_shape(per_level, p0)?;
    if g.is_empty() || !g.len().is_multiple_of(per_level) {
        return Ok(None);
    }
    let count = g.len() / per_level;
    let mut out: Vec<LevelAssessment> = Vec::with_capacity(count);
    let mut conditioned_on = f64::INFINITY;
    for l in 0..count {
        let a = assess_level(
            &g[l * per_level..(l + 1) * per_level],
            l,
            shape,
            p0,
            max_levels,
            conditioned_on,
        );
        conditioned_on = a.summary.threshold;
        let last = a.last;
        out.push(a);
        if last {
            break;
        }
    }
    Ok((out.len() == count && out.last().is_some_and(|a| a.last)).then_some(out))
}

/// The levels as `flexmc rare-event` and `flexmc run` print them: one row per level
/// (the threshold it is conditioned on, the next, its probability, CoV and the
/// fraction of chain candidates accepted); no trailing newline.
pub struct LevelsText<'a>(pub &'a [LevelSummary]);

impl std::fmt::Display for LevelsText<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:>5} {:>14} {:>14} {:>12} {:>8} {:>10}",
            "level", "given slack <=", "next slack <=", "P(level)", "CoV", "accepted"
        )?;
        for (i, l) in self.0.iter().enumerate() {
            write!(
                f,
                "\n{i:>5} {:>14.6} {:>14.6} {:>12.4e} {:>8.3} {:>10.3}",
                l.conditioned_on,
                l.threshold,
                l.probability,
                l.cov2.sqrt(),
                l.acceptance
            )?;
        }
        Ok(())
    }
}
