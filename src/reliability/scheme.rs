//! `scheme = "subset"`: subset simulation run as a study, every level's points written
//! to the dataset as it completes (ids l·N + 1 ..= (l + 1)·N for level l, a `level`
//! column, each parameter's ξ in a `<name>#sigma` column), resumable and shardable like
//! an ordinary run. The chains and streams are those of [`super::subset`], so the
//! dataset's estimate is `flexmc rare-event`'s for the same seed and N; `check`
//! recomputes it from the rows (`stats::subset`).
//!
//! A level's points depend on the previous level's values, so the run goes level by
//! level: each process computes the level's chunks (whole chains), then reads the
//! level back from the dataset — the same rows whoever wrote them — and draws the
//! next. A chain's first state is its seed, evaluated again (one evaluation per chain
//! more than the in-memory simulation).

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use crate::dataset::integrity::Dataset;
use crate::dataset::manifest::SubsetLayout;
use crate::dataset::run::{LevelRun, Progress, RunOptions, RunSummary};
use crate::stats::check::{coordinates_of, SIGMA_SUFFIX};
use crate::stats::subset::{assess_level, chain_shape, estimate, LevelSummary, SubsetEstimate};
use crate::study::definition::Study;
use crate::study::evaluate::SampleResult;

use super::limit::StudyLimit;
use super::subset::{grow_chain, level_zero_point, SubsetSettings};
use super::ReliabilityError;

/// What a subset study's run did and, when it reached its last level, found.
#[derive(Debug, Clone, Default)]
pub struct SubsetRun {
    /// The chunks and samples as an ordinary run counts them, over all levels.
    pub summary: RunSummary,
    /// Every level read back so far.
    pub levels: Vec<LevelSummary>,
    /// The estimate, once the last level is complete.
    pub estimate: Option<SubsetEstimate>,
    /// Whether failures were reached (false: the levels ran out, an upper bound).
    pub reached: bool,
}

/// A level's points as read back: ξ and g (−∞ where undefined), in id order.
type LevelPoints = Vec<(Vec<f64>, f64)>;

fn sigma_name(c: &str) -> String {
    format!("{c}{SIGMA_SUFFIX}")
}

/// Runs (a shard of) subset study `study` into `opts.out`; `progress` after every chunk.
pub fn run_subset(
    study: &Study,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<SubsetRun, ReliabilityError> {
    let def = study.definition();
    let sub = def
        .subset
        .as_ref()
        .ok_or_else(|| ReliabilityError::Requirement {
            study: study.path.clone(),
            reason: "not a subset study (scheme = \"subset\" with a [subset] table)".into(),
        })?;
    let n = opts.samples.unwrap_or(def.samples) as usize;
    let (nc, ns) = chain_shape(n, sub.p0).map_err(|e| ReliabilityError::Requirement {
        study: study.path.clone(),
        reason: format!("samples: {e}"),
    })?;
    let settings = SubsetSettings {
        per_level: n,
        p0: sub.p0,
        max_levels: sub.max_levels as usize,
        seed: opts.seed.unwrap_or(def.seed),
        ..Default::default()
    };
    let limit = StudyLimit::new(study, Some(&sub.requirement))?;
    let names = limit.names().to_vec();
    let mut columns = names.clone();
    columns.extend(names.iter().map(|c| sigma_name(c)));
    let layout = SubsetLayout {
        per_level: n as u64,
        max_levels: sub.max_levels,
        chain: ns as u64,
        p0: sub.p0,
        requirement: sub.requirement.clone(),
    };
    let run = LevelRun::start(study, opts, settings.seed, layout.clone(), columns)?;
    let never = AtomicBool::new(false);
    let cancel = opts.cancel.as_deref().unwrap_or(&never);
    let points = Points {
        limit: &limit,
        seed: settings.seed,
        rho: settings.rho,
        ns,
        cancel,
        evaluated: opts.evaluated.as_deref(),
    };
    let mut out = SubsetRun::default();
    let mut prev: LevelPoints = Vec::new();
    let mut seeds: Vec<usize> = Vec::new();
    let mut conditioned_on = f64::INFINITY;
    for level in 0..=sub.max_levels {
        let base = 1 + level * n as u64;
        let eval = |first: u64, last: u64| -> Option<Vec<SampleResult>> {
            if level == 0 {
                points.level_zero(first, last)
            } else {
                let chains = ((first - base) as usize / ns)..((last + 1 - base) as usize / ns);
                points.chains(level, base, chains, (&prev, &seeds), conditioned_on)
            }
        };
        let s = run.run_level(level, opts.shard, &eval, cancel, progress)?;
        add_summary(&mut out.summary, &s);
        if s.interrupted {
            out.summary.interrupted = true;
            // Chunks of the levels begun (the later levels' are not known yet).
            let ds = Dataset::inspect(&opts.out)?;
            let begun = run.manifest().chunks(Some(level + 1));
            let complete = ds
                .chunks
                .iter()
                .filter(|c| begun.contains(&(c.first, c.last)))
                .filter(|c| matches!(c.state, crate::dataset::integrity::ChunkState::Complete(_)))
                .count() as u64;
            out.summary.dataset_chunks = (complete, begun.len() as u64);
            return Ok(out);
        }
        let points = read_level(study, &limit, &opts.out, &layout, level)?;
        let gs: Vec<f64> = points.iter().map(|p| p.1).collect();
        let a = assess_level(
            &gs,
            level as usize,
            (nc, ns),
            sub.p0,
            sub.max_levels as usize,
            conditioned_on,
        );
        out.levels.push(LevelSummary {
            acceptance: acceptance(&points, level, ns),
            ..a.summary.clone()
        });
        if a.last {
            run.finish(level + 1)?;
            out.estimate = Some(estimate(&out.levels, settings.confidence));
            out.reached = !a.bound;
            let chunks = run.manifest().chunks(Some(level + 1)).len() as u64;
            out.summary.dataset_chunks = (chunks, chunks);
            return Ok(out);
        }
        conditioned_on = a.summary.threshold;
        seeds = a.seeds;
        prev = points;
    }
    Err(ReliabilityError::Requirement {
        study: study.path.clone(),
        reason: "the levels ended without a last level (a bug)".into(),
    })
}

/// How a subset run evaluates its points: each as a dispersed sample at its ξ (the
/// check leaves the nominal, id 0, out of a requirement's values), labelled with its
/// id, its ξ appended to its values for the `#sigma` columns.
struct Points<'a> {
    limit: &'a StudyLimit<'a>,
    seed: u64,
    rho: f64,
    ns: usize,
    cancel: &'a AtomicBool,
    /// Counts the samples done inside unfinished chunks (a point, a whole chain).
    evaluated: Option<&'a std::sync::atomic::AtomicU64>,
}

impl Points<'_> {
    fn point(&self, xi: &[f64], id: u64) -> (f64, SampleResult) {
        let mut r = self.limit.result(xi);
        let g = self
            .limit
            .value_of(&r)
            .map_or(f64::NAN, |v| self.limit.slack(v));
        r.id = id;
        r.values.extend_from_slice(xi);
        (g, r)
    }

    fn count(&self, k: u64) {
        if let Some(c) = self.evaluated {
            c.fetch_add(k, Ordering::Relaxed);
        }
    }

    /// Level 0's samples first..=last: independent points (and the nominal vehicle).
    fn level_zero(&self, first: u64, last: u64) -> Option<Vec<SampleResult>> {
        let d = self.limit.dims();
        (first..=last)
            .into_par_iter()
            .map(|id| {
                if self.cancel.load(Ordering::Relaxed) {
                    return None;
                }
                if id == 0 {
                    // The nominal vehicle itself (no coordinates: NaN).
                    let mut r = self.limit.nominal();
                    r.values.extend(std::iter::repeat_n(f64::NAN, d));
                    return Some(r);
                }
                let xi = level_zero_point(self.seed, (id - 1) as usize, d);
                let r = self.point(&xi, id).1;
                self.count(1);
                Some(r)
            })
            .collect()
    }

    /// The chains `chains` of level `level` (ids from `base`), seeded by `seeds` into
    /// the previous level's points, conditioned on slack ≤ `b`.
    fn chains(
        &self,
        level: u64,
        base: u64,
        chains: std::ops::Range<usize>,
        (prev, seeds): (&LevelPoints, &[usize]),
        b: f64,
    ) -> Option<Vec<SampleResult>> {
        let ns = self.ns;
        let grown: Option<Vec<Vec<SampleResult>>> = chains
            .into_par_iter()
            .map(|c| {
                if self.cancel.load(Ordering::Relaxed) {
                    return None;
                }
                let (xi, g) = &prev[seeds[c]];
                let (_, r) = self.point(xi, 0);
                let (states, _) = grow_chain(
                    (self.seed, level as usize, c),
                    (xi.clone(), *g, r),
                    ns,
                    (b, self.rho),
                    |x| self.point(x, 0),
                );
                self.count(ns as u64);
                Some(
                    states
                        .into_iter()
                        .enumerate()
                        .map(|(s, (_, _, mut r))| {
                            r.id = base + (c * ns + s) as u64;
                            r
                        })
                        .collect(),
                )
            })
            .collect();
        grown.map(|c| c.into_iter().flatten().collect())
    }
}

/// The fraction of a level's chain steps that moved (level 0: 1).
fn acceptance(points: &LevelPoints, level: u64, ns: usize) -> f64 {
    if level == 0 || ns < 2 {
        return 1.0;
    }
    let (mut moved, mut steps) = (0usize, 0usize);
    for chain in points.chunks(ns) {
        for w in chain.windows(2) {
            steps += 1;
            moved += usize::from(w[0].0 != w[1].0);
        }
    }
    moved as f64 / steps.max(1) as f64
}

fn add_summary(total: &mut RunSummary, s: &RunSummary) {
    total.chunks_share += s.chunks_share;
    total.chunks_run += s.chunks_run;
    total.chunks_skipped += s.chunks_skipped;
    total.chunks_by_others += s.chunks_by_others;
    total.chunks_repaired += s.chunks_repaired;
    total.samples_run += s.samples_run;
    total.rejected += s.rejected;
    total.failed += s.failed;
}

/// Level `level` of the dataset at `dir` as written: each point's ξ from the `#sigma`
/// columns and g from the requirement's value as `check` reads it (−∞ without one).
fn read_level(
    study: &Study,
    limit: &StudyLimit,
    dir: &std::path::Path,
    layout: &SubsetLayout,
    level: u64,
) -> Result<LevelPoints, ReliabilityError> {
    let ds = Dataset::open(dir, true)?;
    let (lo, hi) = (1 + level * layout.per_level, (level + 1) * layout.per_level);
    let params = coordinates_of(&ds.read_table("samples")?)?;
    let xi_cols: Vec<&std::collections::BTreeMap<u64, f64>> = limit
        .names()
        .iter()
        .map(|c| {
            let name = sigma_name(c);
            params
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, m)| m)
                .ok_or_else(|| ReliabilityError::Requirement {
                    study: study.path.clone(),
                    reason: format!("{}: the samples table has no {name} column", dir.display()),
                })
        })
        .collect::<Result<_, _>>()?;
    let v = crate::stats::check::check(&ds, std::slice::from_ref(&limit.requirement))?;
    let values: std::collections::BTreeMap<u64, f64> = v
        .first()
        .map(|v| v.samples.iter().copied().collect())
        .unwrap_or_default();
    (lo..=hi)
        .map(|id| {
            let xi: Option<Vec<f64>> = xi_cols.iter().map(|m| m.get(&id).copied()).collect();
            let xi = xi.ok_or_else(|| ReliabilityError::Requirement {
                study: study.path.clone(),
                reason: format!(
                    "{}: sample {id} of level {level} is missing after the level ran (another writer's chunk failed?)",
                    dir.display()
                ),
            })?;
            let g = values
                .get(&id)
                .filter(|x| x.is_finite())
                .map_or(f64::NEG_INFINITY, |&x| limit.slack(x));
            Ok((xi, g))
        })
        .collect()
}
