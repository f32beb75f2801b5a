//! Beyond plain Monte Carlo: the worst case of a requirement within a radius of the
//! dispersion space and its FORM design point (the most probable failure point), in
//! the standard-normal space of the study's own sampler — correlations and marginals
//! as the sampler applies them, every distribution's bounds honoured by construction
//! (a draw is a marginal quantile of Φ(z)). See docs/reliability.md.
//!
//! `search` holds the two searches on any limit state (tested against closed forms);
//! `limit` makes a study requirement one; `record` is a search as a file.

pub mod limit;
pub mod record;
pub mod scheme;
pub mod search;
pub mod subset;

pub use limit::{StudyLimit, WorstAt};
pub use record::WorstCaseRecord;
pub use scheme::{run_subset, SubsetRun};
pub use search::{design_point, worst_case, DesignPoint, SearchSettings, WorstPoint};
pub use subset::{subset_simulation, SubsetResult, SubsetSettings};

use crate::study::dispersion::norm_cdf;
use crate::study::evaluate::SampleResult;

/// Why a search cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum ReliabilityError {
    /// The requirement asked for cannot be searched.
    #[error("{study}: requirement: {reason}")]
    Requirement {
        /// The study file.
        study: String,
        /// Why.
        reason: String,
    },
    /// The study's sampler or conditions cannot be built.
    #[error(transparent)]
    Evaluate(#[from] crate::study::evaluate::EvaluateError),
    /// A subset study's dataset cannot be written (not transparent: front ends find
    /// the run's refusals in the error's chain).
    #[error("{0}")]
    Run(#[source] Box<crate::dataset::run::RunError>),
    /// A dataset of starts cannot be read.
    #[error(transparent)]
    Integrity(#[from] crate::dataset::integrity::IntegrityError),
    /// A dataset of starts cannot be checked.
    #[error(transparent)]
    Check(#[from] crate::stats::check::CheckError),
    /// A worst-case record (`flexmc worst-case --json`) cannot be read.
    #[error("{path}: {reason}")]
    Record {
        /// The file.
        path: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A dataset of starts is of another study.
    #[error("{dataset}: a dataset of another study text than {study} (its study hash differs)")]
    OtherStudy {
        /// The dataset.
        dataset: String,
        /// The study searched.
        study: String,
    },
}

impl From<crate::dataset::run::RunError> for ReliabilityError {
    fn from(e: crate::dataset::run::RunError) -> Self {
        ReliabilityError::Run(Box::new(e))
    }
}

/// One dispersed parameter at a point of the search.
#[derive(Debug, Clone)]
pub struct Coordinate {
    /// The parameter (a samples-table column).
    pub name: String,
    /// ξ_k, σ units.
    pub sigma: f64,
    /// Its marginal percentile Φ(ξ_k) before the correlation.
    pub percentile: f64,
    /// The draw the sampler applies (the value, or the relative / additive / scale
    /// change, per the dispersion's `apply`).
    pub draw: f64,
    /// The value recorded in the samples table for this point (the applied value; a
    /// vector target's draw).
    pub value: f64,
}

/// The worst case of a study requirement, and its FORM design point.
#[derive(Debug, Clone)]
pub struct StudyWorstCase {
    /// The requirement's name and `metric cmp limit`.
    pub requirement: String,
    /// `metric >= limit` (or `<=`).
    pub criterion: String,
    /// The radius searched, σ.
    pub radius: f64,
    /// The worst point.
    pub worst: WorstPoint,
    /// The metric's value there (the worst the check reads).
    pub worst_value: f64,
    /// Where it happens.
    pub worst_at: Option<WorstAt>,
    /// The point's parameters.
    pub coordinates: Vec<Coordinate>,
    /// The metric re-evaluated at the reported draws by a fresh evaluator (equal to
    /// `worst_value` when the search's evaluation is reproducible).
    pub verified_value: Option<f64>,
    /// The nominal vehicle's value.
    pub nominal_value: Option<f64>,
    /// The design point, when a failure point was reached (within |ξ_k| ≤ 8).
    pub design: Option<DesignPoint>,
    /// The design point's parameters.
    pub design_coordinates: Vec<Coordinate>,
}

impl StudyLimit<'_> {
    /// The coordinates of ξ in words: each parameter's σ, percentile, draw and the
    /// value `r` (the evaluation at ξ) recorded.
    pub fn coordinates(&self, xi: &[f64], r: &SampleResult) -> Vec<Coordinate> {
        let draws = self.sampler().draws_from_normals(xi);
        self.names()
            .iter()
            .enumerate()
            .map(|(k, n)| Coordinate {
                name: n.clone(),
                sigma: xi[k],
                percentile: norm_cdf(xi[k]),
                draw: draws[k],
                value: r.values.get(k).copied().unwrap_or(f64::NAN),
            })
            .collect()
    }
}

/// The worst case of `limit` within `settings.radius`, then its FORM design point
/// (started from the origin, the worst point and the given starts), each point's
/// parameters, and the worst value re-evaluated by a fresh evaluator.
pub fn study_worst_case(
    limit: &StudyLimit,
    settings: &SearchSettings,
) -> Result<StudyWorstCase, ReliabilityError> {
    let d = limit.dims();
    let g = |x: &[f64]| limit.g(x);
    let worst = worst_case(d, g, settings);
    let r = limit.result(&worst.xi);
    let worst_value = limit.value_of(&r).unwrap_or(f64::NAN);
    let worst_at = limit.worst_at(&r);
    let fresh = StudyLimit::new(limit.study(), Some(&limit.requirement.name))?;
    let verified_value = fresh.value_of(&fresh.result(&worst.xi));
    let nominal_value = limit.value_of(&limit.result(&vec![0.0; d]));
    // From the worst point and from the given starts as they are (a dataset's failed
    // samples lie on the failure side, usually outside the ball).
    let mut from = vec![worst.xi.clone()];
    from.extend(settings.starts.iter().cloned());
    let design = design_point(d, g, &from, 8.0, settings);
    let design_coordinates = design
        .as_ref()
        .map(|p| limit.coordinates(&p.xi, &limit.result(&p.xi)))
        .unwrap_or_default();
    let req = &limit.requirement;
    Ok(StudyWorstCase {
        requirement: req.name.clone(),
        criterion: format!("{} {} {}", req.metric, req.comparator, req.limit),
        radius: settings.radius,
        coordinates: limit.coordinates(&worst.xi, &r),
        worst,
        worst_value,
        worst_at,
        verified_value,
        nominal_value,
        design,
        design_coordinates,
    })
}

/// Every level's points of a subset simulation of `limit` as a table: `level`,
/// `slack` (null where undefined), and per parameter its σ coordinate (`<name>#sigma`)
/// and the draw the sampler applies (`<name>#draw`); the estimate in the metadata.
pub fn subset_points_table(r: &SubsetResult, limit: &StudyLimit) -> crate::dataset::table::Table {
    use crate::dataset::table::{Table, Values};
    let mut t = Table::new();
    t.col(
        "level",
        "",
        Values::U64(r.points.iter().map(|p| p.level as u64).collect()),
    )
    .col(
        "slack",
        "",
        Values::F64(
            r.points
                .iter()
                .map(|p| p.g.is_finite().then_some(p.g))
                .collect(),
        ),
    );
    let draws: Vec<Vec<f64>> = r
        .points
        .iter()
        .map(|p| limit.sampler().draws_from_normals(&p.xi))
        .collect();
    for (k, name) in limit.names().iter().enumerate() {
        t.col(
            &format!("{name}#sigma"),
            "1",
            Values::F64(r.points.iter().map(|p| Some(p.xi[k])).collect()),
        );
        t.col(
            &format!("{name}#draw"),
            "",
            Values::F64(draws.iter().map(|d| Some(d[k])).collect()),
        );
    }
    t.meta("requirement", limit.requirement.name.clone())
        .meta("probability", r.probability.to_string())
        .meta("cov", r.cov.to_string());
    t
}

/// The levels of a subset simulation as a table: `level`, `conditioned_on`,
/// `threshold`, `probability`, `cov`, `acceptance`.
pub fn subset_levels_table(r: &SubsetResult) -> crate::dataset::table::Table {
    use crate::dataset::table::{Table, Values};
    let col = |f: fn(&subset::LevelSummary) -> f64| {
        Values::F64(r.levels.iter().map(|l| Some(f(l))).collect())
    };
    let mut t = Table::new();
    t.col(
        "level",
        "",
        Values::U64((0..r.levels.len() as u64).collect()),
    )
    .col("conditioned_on", "", col(|l| l.conditioned_on))
    .col("threshold", "", col(|l| l.threshold))
    .col("probability", "1", col(|l| l.probability))
    .col("cov", "1", col(|l| l.cov2.sqrt()))
    .col("acceptance", "1", col(|l| l.acceptance));
    t
}
