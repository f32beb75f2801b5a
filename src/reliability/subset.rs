//! Subset simulation (Au & Beck 2001) for a failure probability too small for plain
//! Monte Carlo, on any limit state g(ξ) in the standard-normal space (failed where
//! g ≤ 0; an undefined g — a rejected vehicle, a failed analysis — counts as failed,
//! as `check` counts it by default).
//!
//! P(F) is a product of conditional probabilities: level 0 draws N independent points;
//! its p₀ N points with the smallest g define the threshold b₁ (the p₀-quantile) and
//! seed p₀ N Markov chains of 1/p₀ states each, which sample ξ conditional on g ≤ b₁;
//! and so on until at least p₀ N points of a level fail. Then
//! P ≈ p₀^m · (failures at level m) / N. The chains use conditional sampling
//! (Papaioannou et al. 2015): a candidate ξ' = ρ ξ + √(1 − ρ²) Z leaves the standard
//! normal invariant in any dimension, and is accepted iff g(ξ') ≤ b. The coefficient of
//! variation is Au & Beck's: per level δ² = (1 − P_i)/(N P_i) · (1 + γ_i), with γ_i from
//! the correlation of the failure indicators along the chains, summed over levels.
//!
//! Every random number comes from a stream keyed by (seed, level, chain) — level 0
//! keys one per point — drawn in step order, and chains are evaluated in parallel but
//! taken in chain order: the same result on any thread count.

use rand::RngExt;
use rayon::prelude::*;

use crate::study::dispersion::{norm_quantile, sample_rng};

/// How subset simulation runs.
#[derive(Debug, Clone)]
pub struct SubsetSettings {
    /// Points per level N.
    pub per_level: usize,
    /// Conditional probability of each intermediate level p₀ (1/p₀ and p₀ N whole).
    pub p0: f64,
    /// Most levels after level 0 (the smallest probability reachable is about p₀^(this + 1)).
    pub max_levels: usize,
    /// Correlation ρ of a chain's candidate with its current state.
    pub rho: f64,
    /// Seed of every draw.
    pub seed: u64,
    /// Two-sided confidence of the interval.
    pub confidence: f64,
}

impl Default for SubsetSettings {
    fn default() -> Self {
        SubsetSettings {
            per_level: 1000,
            p0: 0.1,
            max_levels: 12,
            rho: 0.8,
            seed: 1,
            confidence: 0.90,
        }
    }
}

/// One point of a level.
#[derive(Debug, Clone)]
pub struct SubsetPoint {
    /// Level (0: the independent draws).
    pub level: usize,
    /// ξ, σ units.
    pub xi: Vec<f64>,
    /// g(ξ) (−∞ where undefined).
    pub g: f64,
}

/// One level's figures.
#[derive(Debug, Clone, PartialEq)]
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
    /// Fraction of the chains' candidates accepted (level 0: 1).
    pub acceptance: f64,
}

/// What subset simulation found.
#[derive(Debug, Clone)]
pub struct SubsetResult {
    /// The failure probability estimate.
    pub probability: f64,
    /// Its coefficient of variation (Au & Beck).
    pub cov: f64,
    /// The confidence interval (log-normal with that CoV).
    pub interval: (f64, f64),
    /// Per level.
    pub levels: Vec<LevelSummary>,
    /// Every point of every level, in level and chain order.
    pub points: Vec<SubsetPoint>,
    /// Evaluations of g.
    pub evaluations: usize,
    /// Whether failures were found (false: `max_levels` ran out before any point
    /// failed, and `probability` is an upper bound, the last level's P(g ≤ b)).
    pub reached: bool,
}

/// Why subset simulation cannot run with these settings.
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

fn g_or_fail(g: &(impl Fn(&[f64]) -> f64 + Sync), x: &[f64]) -> f64 {
    let v = g(x);
    if v.is_nan() {
        f64::NEG_INFINITY
    } else {
        v
    }
}

/// The stream of a level's point (level 0) or chain: the sampler's keyed streams, one
/// key per level.
fn rng(seed: u64, level: usize, chain: usize) -> rand::rngs::ChaCha12Rng {
    let key = seed ^ (level as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x5B5E_7000_0000_0000;
    sample_rng(key, chain as u64 + 1)
}

/// A standard normal by inversion (as the sampler draws its normals).
fn normal(r: &mut rand::rngs::ChaCha12Rng) -> f64 {
    loop {
        let u: f64 = r.random();
        if u > 0.0 {
            return norm_quantile(u);
        }
    }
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

/// Subset simulation of P(g(ξ) ≤ 0) for ξ ~ N(0, I_d).
pub fn subset_simulation(
    d: usize,
    g: impl Fn(&[f64]) -> f64 + Sync,
    settings: &SubsetSettings,
) -> Result<SubsetResult, SubsetError> {
    let n = settings.per_level;
    let p0 = settings.p0;
    let nc = (p0 * n as f64).round() as usize;
    let ns = (1.0 / p0).round() as usize;
    if !(p0 > 0.0 && p0 <= 0.5) || nc * ns != n || (nc as f64 - p0 * n as f64).abs() > 1e-9 {
        return Err(SubsetError::Settings { p0, per_level: n });
    }
    let rho = settings.rho;
    let spread = (1.0 - rho * rho).sqrt();
    // Level 0: independent draws, one keyed stream per point.
    let mut current: Vec<SubsetPoint> = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut r = rng(settings.seed, 0, i);
            let xi: Vec<f64> = (0..d).map(|_| normal(&mut r)).collect();
            let g = g_or_fail(&g, &xi);
            SubsetPoint { level: 0, xi, g }
        })
        .collect();
    let mut evaluations = n;
    let mut points = current.clone();
    let mut levels = Vec::new();
    let mut conditioned_on = f64::INFINITY;
    let mut acceptance = 1.0;
    let mut product = 1.0;
    let mut cov2_sum = 0.0;
    let mut level = 0;
    loop {
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| current[a].g.total_cmp(&current[b].g).then(a.cmp(&b)));
        let failures = current.iter().filter(|p| p.g <= 0.0).count();
        let last = failures >= nc || level == settings.max_levels;
        // At the last level: the failures' fraction; with none (the levels ran out
        // first), this level's p₀-quantile still bounds P from above.
        let bound = last && failures == 0;
        let (b, p_level) = if last && !bound {
            (0.0, failures as f64 / n as f64)
        } else {
            (0.5 * (current[order[nc - 1]].g + current[order[nc]].g), p0)
        };
        // γ from the indicators along this level's chains (level 0 is independent).
        let gam = if level == 0 {
            0.0
        } else {
            let ind: Vec<Vec<bool>> = (0..nc)
                .map(|c| (0..ns).map(|s| current[c * ns + s].g <= b).collect())
                .collect();
            gamma(&ind, p_level)
        };
        let cov2 = if p_level > 0.0 {
            (1.0 - p_level) / (n as f64 * p_level) * (1.0 + gam)
        } else {
            f64::INFINITY
        };
        levels.push(LevelSummary {
            conditioned_on,
            threshold: b,
            probability: p_level,
            cov2,
            acceptance,
        });
        product *= p_level;
        cov2_sum += cov2;
        if last {
            let cov = cov2_sum.sqrt();
            let z = norm_quantile(0.5 + settings.confidence / 2.0);
            let s = (1.0 + cov * cov).ln().sqrt();
            return Ok(SubsetResult {
                probability: product,
                cov,
                interval: (product * (-z * s).exp(), product * (z * s).exp()),
                levels,
                points,
                evaluations,
                reached: !bound,
            });
        }
        // The seeds: the nc points with the smallest g (all ≤ b), in that order.
        let seeds: Vec<SubsetPoint> = order[..nc].iter().map(|&i| current[i].clone()).collect();
        let next = level + 1;
        let grown: Vec<(Vec<SubsetPoint>, usize)> = seeds
            .par_iter()
            .enumerate()
            .map(|(c, seed)| {
                let mut r = rng(settings.seed, next, c);
                let mut chain = Vec::with_capacity(ns);
                let mut state = SubsetPoint {
                    level: next,
                    ..seed.clone()
                };
                let mut accepted = 0;
                chain.push(state.clone());
                for _ in 1..ns {
                    let cand: Vec<f64> = state
                        .xi
                        .iter()
                        .map(|x| rho * x + spread * normal(&mut r))
                        .collect();
                    let gc = g_or_fail(&g, &cand);
                    if gc <= b {
                        state = SubsetPoint {
                            level: next,
                            xi: cand,
                            g: gc,
                        };
                        accepted += 1;
                    }
                    chain.push(state.clone());
                }
                (chain, accepted)
            })
            .collect();
        evaluations += nc * (ns - 1);
        acceptance = grown.iter().map(|g| g.1).sum::<usize>() as f64 / (nc * (ns - 1)) as f64;
        current = grown.into_iter().flat_map(|g| g.0).collect();
        points.extend(current.iter().cloned());
        conditioned_on = b;
        level += 1;
    }
}
