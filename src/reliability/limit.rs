//! A study requirement as a limit state in the sampler's standard-normal space:
//! g(ξ) = value − limit for `metric >= limit` (limit − value for `<=`), in the
//! metric's unit, where value is what `flexmc check` reads for one sample — the worst
//! over the loops, conditions, modes and flight times the requirement covers — of the
//! vehicle with the draws at ξ ([`Sampler::draws_from_normals`]). Every point is
//! evaluated by the ordinary sample evaluation ([`Evaluator::evaluate_draws`]).

use crate::dataset::run::result_tables;
use crate::schema::study::{Comparator, Requirement};
use crate::stats::check::check_tables;
use crate::study::definition::Study;
use crate::study::dispersion::Sampler;
use crate::study::evaluate::{Evaluator, SampleResult, SampleStatus};

use super::ReliabilityError;

/// One requirement of a study, as a function of ξ.
#[derive(Debug)]
pub struct StudyLimit<'a> {
    study: &'a Study,
    evaluator: Evaluator,
    /// The requirement judged.
    pub requirement: Requirement,
    columns: Vec<String>,
}

/// Where the worst value of a point lies.
#[derive(Debug, Clone)]
pub struct WorstAt {
    /// The condition's name.
    pub condition: String,
    /// Its flight time, for a flight condition.
    pub t_s: Option<f64>,
    /// The value there.
    pub value: f64,
}

impl<'a> StudyLimit<'a> {
    /// The requirement named `name` of `study` (default: its first requirement), which
    /// must be on a margins or modes metric.
    pub fn new(study: &'a Study, name: Option<&str>) -> Result<StudyLimit<'a>, ReliabilityError> {
        let reqs = &study.definition().requirements;
        let req =
            match name {
                Some(n) => reqs.iter().find(|r| r.name == n).ok_or_else(|| {
                    ReliabilityError::Requirement {
                        study: study.path.clone(),
                        reason: format!(
                            "no requirement named '{n}' (requirements: {})",
                            reqs.iter()
                                .map(|r| r.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    }
                })?,
                None => reqs.first().ok_or_else(|| ReliabilityError::Requirement {
                    study: study.path.clone(),
                    reason: "the study states no requirement".into(),
                })?,
            };
        if req.channel.is_some() {
            return Err(ReliabilityError::Requirement {
                study: study.path.clone(),
                reason: format!(
                    "'{}' is on a time-history channel: only margins and modes requirements are searched",
                    req.name
                ),
            });
        }
        let d = study.definition();
        let evaluator = Evaluator::new(study, d.samples, d.seed)?.with_simulation(None);
        let columns = evaluator.columns();
        if columns.is_empty() {
            return Err(ReliabilityError::Requirement {
                study: study.path.clone(),
                reason: "the study disperses nothing: there is no space to search".into(),
            });
        }
        Ok(StudyLimit {
            study,
            evaluator,
            requirement: req.clone(),
            columns,
        })
    }

    /// The study searched.
    pub fn study(&self) -> &'a Study {
        self.study
    }

    /// The dimension of ξ (one per dispersed parameter).
    pub fn dims(&self) -> usize {
        self.columns.len()
    }

    /// The dispersed parameters' names, in ξ order.
    pub fn names(&self) -> &[String] {
        &self.columns
    }

    /// The sampler that maps ξ to draws.
    pub fn sampler(&self) -> &Sampler {
        self.evaluator.sampler()
    }

    /// The evaluation of the nominal vehicle (sample 0: no draws applied).
    pub fn nominal(&self) -> SampleResult {
        self.evaluator.evaluate(self.study, 0)
    }

    /// The evaluation of the vehicle with the draws at ξ.
    pub fn result(&self, xi: &[f64]) -> SampleResult {
        let draws = self.sampler().draws_from_normals(xi);
        self.evaluator.evaluate_draws(self.study, 1, &draws)
    }

    /// The requirement's value for one evaluated sample: the worst the check reads
    /// (None: rejected, failed, or no value).
    pub fn value_of(&self, r: &SampleResult) -> Option<f64> {
        if r.status != SampleStatus::Ok {
            return None;
        }
        let t = result_tables(std::slice::from_ref(r), &self.columns).ok()?;
        let batch = |t: &Option<crate::dataset::table::Table>| -> Option<Vec<_>> {
            Some(match t {
                Some(t) => vec![t.batch().ok()?],
                None => Vec::new(),
            })
        };
        let samples = vec![t.samples.batch().ok()?];
        let v = check_tables(
            &samples,
            &batch(&t.margins)?,
            &batch(&t.modes)?,
            &[],
            std::slice::from_ref(&self.requirement),
        )
        .ok()?;
        v.first()?
            .samples
            .iter()
            .find(|(id, _)| *id == r.id)
            .map(|(_, x)| *x)
            .filter(|x| x.is_finite())
    }

    /// The limit state at a value: positive when the requirement holds.
    pub fn slack(&self, value: f64) -> f64 {
        match self.requirement.comparator {
            Comparator::AtLeast => value - self.requirement.limit,
            Comparator::AtMost => self.requirement.limit - value,
        }
    }

    /// g(ξ) (NaN where the vehicle is rejected, the analysis fails or has no value).
    pub fn g(&self, xi: &[f64]) -> f64 {
        self.value_of(&self.result(xi))
            .map_or(f64::NAN, |v| self.slack(v))
    }

    /// The points of the `n` samples of dataset `dir` (a complete run of this study)
    /// with the worst values of the requirement, worst first: starts for a search.
    pub fn dataset_starts(
        &self,
        dir: &std::path::Path,
        n: usize,
    ) -> Result<Vec<Vec<f64>>, ReliabilityError> {
        let ds = crate::dataset::integrity::Dataset::open(dir, false)?;
        let m = &ds.manifest;
        if m.study_hash != crate::study::definition::text_hash(&self.study.text) {
            return Err(ReliabilityError::OtherStudy {
                dataset: dir.display().to_string(),
                study: self.study.path.clone(),
            });
        }
        let v = crate::stats::check::check(&ds, std::slice::from_ref(&self.requirement))?;
        let mut s: Vec<(u64, f64)> = v
            .first()
            .map(|v| v.samples.clone())
            .unwrap_or_default()
            .into_iter()
            .filter(|(id, x)| *id > 0 && x.is_finite())
            .collect();
        s.sort_by(|a, b| {
            self.slack(a.1)
                .total_cmp(&self.slack(b.1))
                .then(a.0.cmp(&b.0))
        });
        let ev = Evaluator::new(self.study, m.samples, m.seed)?;
        Ok(s.iter()
            .take(n)
            .map(|(id, _)| ev.sampler().normals(*id))
            .collect())
    }

    /// The condition (and flight time) where `r` has its worst value.
    pub fn worst_at(&self, r: &SampleResult) -> Option<WorstAt> {
        let mut best: Option<WorstAt> = None;
        for c in &r.conditions {
            let one = SampleResult {
                id: r.id,
                status: r.status,
                message: String::new(),
                values: r.values.clone(),
                conditions: vec![c.clone()],
            };
            let Some(v) = self.value_of(&one) else {
                continue;
            };
            if best
                .as_ref()
                .is_none_or(|b| self.slack(v) < self.slack(b.value))
            {
                best = Some(WorstAt {
                    condition: c.condition.clone(),
                    t_s: c.t_s,
                    value: v,
                });
            }
        }
        best
    }
}
