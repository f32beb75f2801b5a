//! `check` on a subset-simulation dataset: its requirement is judged on the subset
//! estimate recomputed from the rows (`stats::subset`, the same figures the run
//! printed), not on counts — the levels' points are conditioned on ever smaller slack,
//! so neither the failure fraction nor a Clopper–Pearson bound over them means
//! anything. The requirement passes when the one-sided upper bound of P(fail) at its
//! confidence (log-normal with the estimate's CoV) is at most 1 − R. The study's other
//! requirements are not judged by such a dataset and are left out.

use serde::Serialize;

use super::{Status, Verdict};
use crate::dataset::manifest::SubsetLayout;
use crate::stats::subset::{assess_levels, estimate, upper_bound, LevelSummary};

/// A requirement's subset-simulation estimate, as `check` reports it.
#[derive(Debug, Clone, Serialize)]
pub struct SubsetVerdict {
    /// P(fail).
    pub probability: f64,
    /// Its coefficient of variation.
    pub cov: f64,
    /// The 90 % two-sided interval (log-normal).
    pub interval: (f64, f64),
    /// Points per level.
    pub per_level: u64,
    /// Each level's figures.
    pub levels: Vec<LevelSummary>,
    /// False when the levels ran out before any point failed (P is an upper bound).
    pub reached: bool,
}

/// The verdicts of a subset dataset of `levels` levels (None: its run has not ended):
/// the layout's requirement judged on its estimate; the others dropped.
pub fn subset_verdicts(
    verdicts: Vec<Verdict>,
    layout: &SubsetLayout,
    levels: Option<u64>,
) -> Vec<Verdict> {
    verdicts
        .into_iter()
        .filter(|v| v.name == layout.requirement)
        .map(|v| judge(v, layout, levels))
        .collect()
}

fn judge(mut v: Verdict, layout: &SubsetLayout, levels: Option<u64>) -> Verdict {
    let n = layout.per_level;
    let count = levels.unwrap_or(0);
    let values: std::collections::BTreeMap<u64, f64> = v.samples.iter().copied().collect();
    let ge = v.comparator == ">=";
    let g: Vec<f64> = (1..=count * n)
        .map(|id| {
            values
                .get(&id)
                .filter(|x| x.is_finite())
                .map_or(f64::NEG_INFINITY, |&x| {
                    if ge {
                        x - v.limit
                    } else {
                        v.limit - x
                    }
                })
        })
        .collect();
    let assessed = assess_levels(&g, n as usize, layout.p0, layout.max_levels as usize)
        .ok()
        .flatten();
    v.n = g.len() as u64;
    v.tolerance_bound = None;
    v.n_needed = 0;
    let Some(a) = assessed else {
        // Not ended (or not a run of these levels): nothing is demonstrated.
        v.pass = false;
        v.status = Status::NotDemonstrated;
        v.failure_upper_bound = 1.0;
        v.success_fraction = f64::NAN;
        v.subset = None;
        return v;
    };
    let mut summaries: Vec<LevelSummary> = a.iter().map(|l| l.summary.clone()).collect();
    for (l, s) in summaries.iter_mut().enumerate().skip(1) {
        s.acceptance = moved_fraction(
            &g[l * n as usize..(l + 1) * n as usize],
            layout.chain as usize,
        );
    }
    let e = estimate(&summaries, 0.90);
    let last = &g[(count as usize - 1) * n as usize..];
    v.failures = last.iter().filter(|x| **x <= 0.0).count() as u64;
    v.success_fraction = 1.0 - e.probability;
    v.failure_upper_bound = upper_bound(e.probability, e.cov, v.confidence);
    v.pass = v.failure_upper_bound <= 1.0 - v.probability;
    v.status = Status::of(v.pass, v.failures, true);
    v.subset = Some(SubsetVerdict {
        probability: e.probability,
        cov: e.cov,
        interval: e.interval,
        per_level: n,
        reached: a.last().is_some_and(|l| !l.bound),
        levels: summaries,
    });
    v
}

/// The fraction of a level's chain steps whose value changed (a rejected candidate
/// repeats its state, value and all).
fn moved_fraction(g: &[f64], ns: usize) -> f64 {
    let (mut moved, mut steps) = (0usize, 0usize);
    for chain in g.chunks(ns) {
        for w in chain.windows(2) {
            steps += 1;
            moved += usize::from(w[0] != w[1]);
        }
    }
    moved as f64 / steps.max(1) as f64
}

/// Where a subset dataset's last level fails: each parameter's mean coordinate (σ)
/// over the last level's failing points (a sample of the failure region, whose mean
/// points towards the most probable failure point), largest |mean| first; with the
/// number of points it is over.
pub fn failure_region(
    verdict: &Verdict,
    coordinates: &[(String, std::collections::BTreeMap<u64, f64>)],
) -> (usize, Vec<(String, f64)>) {
    let Some(s) = &verdict.subset else {
        return (0, Vec::new());
    };
    let n = s.per_level;
    let levels = s.levels.len() as u64;
    let values: std::collections::BTreeMap<u64, f64> = verdict.samples.iter().copied().collect();
    let ge = verdict.comparator == ">=";
    let failing: Vec<u64> = ((levels - 1) * n + 1..=levels * n)
        .filter(|id| {
            values.get(id).filter(|x| x.is_finite()).is_none_or(|&x| {
                let slack = if ge {
                    x - verdict.limit
                } else {
                    verdict.limit - x
                };
                slack <= 0.0
            })
        })
        .collect();
    let mut out: Vec<(String, f64)> = coordinates
        .iter()
        .filter_map(|(name, m)| {
            let xs: Vec<f64> = failing.iter().filter_map(|id| m.get(id).copied()).collect();
            (!xs.is_empty()).then(|| {
                let base = name.strip_suffix(super::SIGMA_SUFFIX).unwrap_or(name);
                (base.to_string(), xs.iter().sum::<f64>() / xs.len() as f64)
            })
        })
        .collect();
    out.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
    (failing.len(), out)
}
