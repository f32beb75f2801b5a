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

use crate::stats::subset::{assess_level, chain_shape, estimate};
pub use crate::stats::subset::{LevelSummary, SubsetError};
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

pub(crate) fn g_or_fail(g: &(impl Fn(&[f64]) -> f64 + Sync), x: &[f64]) -> f64 {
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

/// ξ of level 0's point `i` (from 0): d standard normals from its own stream.
pub fn level_zero_point(seed: u64, i: usize, d: usize) -> Vec<f64> {
    let mut r = rng(seed, 0, i);
    (0..d).map(|_| normal(&mut r)).collect()
}

/// Chain `c` of level `level`: `states` states from `seed_point` (its first state),
/// each candidate ρ ξ + √(1 − ρ²) Z accepted iff its g ≤ `b`; `eval` gives g (NaN,
/// undefined, counts as failed) and whatever else the caller keeps of a point. Returns
/// each state's (ξ, g, what `eval` kept) and the accepted candidates.
pub fn grow_chain<T: Clone>(
    (seed, level, c): (u64, usize, usize),
    seed_point: (Vec<f64>, f64, T),
    states: usize,
    (b, rho): (f64, f64),
    eval: impl Fn(&[f64]) -> (f64, T),
) -> (Vec<(Vec<f64>, f64, T)>, usize) {
    let spread = (1.0 - rho * rho).sqrt();
    let mut r = rng(seed, level, c);
    let mut chain = Vec::with_capacity(states);
    let mut state = seed_point;
    let mut accepted = 0;
    chain.push(state.clone());
    for _ in 1..states {
        let cand: Vec<f64> = state
            .0
            .iter()
            .map(|x| rho * x + spread * normal(&mut r))
            .collect();
        let (gc, kept) = eval(&cand);
        let gc = if gc.is_nan() { f64::NEG_INFINITY } else { gc };
        if gc <= b {
            state = (cand, gc, kept);
            accepted += 1;
        }
        chain.push(state.clone());
    }
    (chain, accepted)
}

/// Subset simulation of P(g(ξ) ≤ 0) for ξ ~ N(0, I_d).
pub fn subset_simulation(
    d: usize,
    g: impl Fn(&[f64]) -> f64 + Sync,
    settings: &SubsetSettings,
) -> Result<SubsetResult, SubsetError> {
    let n = settings.per_level;
    let (nc, ns) = chain_shape(n, settings.p0)?;
    // Level 0: independent draws, one keyed stream per point.
    let mut current: Vec<SubsetPoint> = (0..n)
        .into_par_iter()
        .map(|i| {
            let xi = level_zero_point(settings.seed, i, d);
            let g = g_or_fail(&g, &xi);
            SubsetPoint { level: 0, xi, g }
        })
        .collect();
    let mut evaluations = n;
    let mut points = current.clone();
    let mut levels = Vec::new();
    let mut conditioned_on = f64::INFINITY;
    let mut acceptance = 1.0;
    let mut level = 0;
    loop {
        let gs: Vec<f64> = current.iter().map(|p| p.g).collect();
        let a = assess_level(
            &gs,
            level,
            (nc, ns),
            settings.p0,
            settings.max_levels,
            conditioned_on,
        );
        levels.push(LevelSummary {
            acceptance,
            ..a.summary.clone()
        });
        if a.last {
            let e = estimate(&levels, settings.confidence);
            return Ok(SubsetResult {
                probability: e.probability,
                cov: e.cov,
                interval: e.interval,
                levels,
                points,
                evaluations,
                reached: !a.bound,
            });
        }
        let b = a.summary.threshold;
        let next = level + 1;
        let grown: Vec<(Vec<(Vec<f64>, f64, ())>, usize)> = a
            .seeds
            .par_iter()
            .enumerate()
            .map(|(c, &i)| {
                let p = &current[i];
                grow_chain(
                    (settings.seed, next, c),
                    (p.xi.clone(), p.g, ()),
                    ns,
                    (b, settings.rho),
                    |x| (g(x), ()),
                )
            })
            .collect();
        evaluations += nc * (ns - 1);
        acceptance = grown.iter().map(|g| g.1).sum::<usize>() as f64 / (nc * (ns - 1)) as f64;
        current = grown
            .into_iter()
            .flat_map(|g| g.0)
            .map(|(xi, g, ())| SubsetPoint { level: next, xi, g })
            .collect();
        points.extend(current.iter().cloned());
        conditioned_on = b;
        level += 1;
    }
}
