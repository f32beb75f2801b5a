//! A worst-case search as a file (`flexmc worst-case --json`): what the report's
//! worst-case section and scripts read. JSON has no NaN or infinity, so a value that is
//! not finite (a requirement's metric undefined at a point) is `null`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{Coordinate, ReliabilityError, StudyWorstCase};

/// The record's format tag, checked when it is read.
pub const FORMAT: &str = "flexmc worst-case 1";

/// One dispersed parameter at a point.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CoordinateRecord {
    /// The parameter (a samples-table column).
    pub name: String,
    /// ξ_k, σ units.
    pub sigma: f64,
    /// Φ(ξ_k).
    pub percentile: f64,
    /// The draw the sampler applies.
    pub draw: Option<f64>,
    /// The value recorded in the samples table for this point.
    pub value: Option<f64>,
}

/// The FORM design point.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct DesignRecord {
    /// Hasofer–Lind index ‖ξ*‖ (negative when the nominal fails).
    pub beta: f64,
    /// Φ(−β).
    pub pf: f64,
    /// The limit state there (≈ 0).
    pub value: Option<f64>,
    /// Evaluations of the design-point search.
    pub evaluations: usize,
    /// False when the search used up its evaluations (β is then an upper bound).
    pub converged: bool,
    /// Direction cosines, in `coordinates` order (Σ α² = 1).
    pub alpha: Vec<f64>,
    /// The design point's parameters.
    pub coordinates: Vec<CoordinateRecord>,
}

/// A worst-case search of one study requirement.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WorstCaseRecord {
    /// [`FORMAT`].
    pub format: String,
    /// The version of flexmc that searched.
    pub flexmc_version: String,
    /// The study file, as given.
    pub study: String,
    /// The study text's hash (a dataset's `study_hash`): which datasets it belongs to.
    pub study_hash: String,
    /// The requirement's name.
    pub requirement: String,
    /// `metric >= limit` (or `<=`).
    pub criterion: String,
    /// The radius searched, σ.
    pub radius: f64,
    /// The nominal vehicle's value.
    pub nominal_value: Option<f64>,
    /// The worst value found within the radius.
    pub worst_value: Option<f64>,
    /// The slack there (negative: the requirement fails).
    pub worst_slack: Option<f64>,
    /// The condition of the worst value.
    pub worst_condition: Option<String>,
    /// Its flight time, for a flight condition.
    pub worst_t_s: Option<f64>,
    /// ‖ξ‖ of the worst point.
    pub worst_norm: f64,
    /// Whether the ball constrains the worst point.
    pub on_radius: bool,
    /// The worst value re-evaluated at the recorded draws by a fresh evaluator.
    pub verified_value: Option<f64>,
    /// The best slack reached from each start (nominal first).
    pub per_start: Vec<Option<f64>>,
    /// Whether each start converged.
    pub converged: Vec<bool>,
    /// Evaluations of both searches.
    pub evaluations: usize,
    /// The worst point's parameters.
    pub coordinates: Vec<CoordinateRecord>,
    /// The design point, when a failure point was reached.
    pub design: Option<DesignRecord>,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn coordinates(cs: &[Coordinate]) -> Vec<CoordinateRecord> {
    cs.iter()
        .map(|c| CoordinateRecord {
            name: c.name.clone(),
            sigma: c.sigma,
            percentile: c.percentile,
            draw: finite(c.draw),
            value: finite(c.value),
        })
        .collect()
}

impl WorstCaseRecord {
    /// The record of `w`, a search of the study whose path and text are given.
    pub fn new(w: &StudyWorstCase, study_path: &str, study_text: &str) -> WorstCaseRecord {
        WorstCaseRecord {
            format: FORMAT.into(),
            flexmc_version: env!("CARGO_PKG_VERSION").into(),
            study: study_path.into(),
            study_hash: crate::study::definition::text_hash(study_text),
            requirement: w.requirement.clone(),
            criterion: w.criterion.clone(),
            radius: w.radius,
            nominal_value: w.nominal_value.and_then(finite),
            worst_value: finite(w.worst_value),
            worst_slack: finite(w.worst.value),
            worst_condition: w.worst_at.as_ref().map(|a| a.condition.clone()),
            worst_t_s: w.worst_at.as_ref().and_then(|a| a.t_s),
            worst_norm: w.worst.norm,
            on_radius: w.worst.on_radius(w.radius),
            verified_value: w.verified_value.and_then(finite),
            per_start: w.worst.per_start.iter().map(|v| finite(*v)).collect(),
            converged: w.worst.converged.clone(),
            evaluations: w.worst.evaluations + w.design.as_ref().map_or(0, |d| d.evaluations),
            coordinates: coordinates(&w.coordinates),
            design: w.design.as_ref().map(|p| DesignRecord {
                beta: p.beta,
                pf: p.pf,
                value: finite(p.value),
                evaluations: p.evaluations,
                converged: p.converged,
                alpha: p.alpha.clone(),
                coordinates: coordinates(&w.design_coordinates),
            }),
        }
    }

    /// Reads a record written by [`WorstCaseRecord::to_json`]; the error names the
    /// file and what is wrong with it.
    pub fn read(path: &Path) -> Result<WorstCaseRecord, ReliabilityError> {
        let bad = |reason: String| ReliabilityError::Record {
            path: path.display().to_string(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
        match value.get("format").and_then(|f| f.as_str()) {
            Some(FORMAT) => {}
            Some(other) => {
                return Err(bad(format!(
                    "format '{other}', this flexmc reads '{FORMAT}'"
                )))
            }
            None => {
                return Err(bad(
                    "no \"format\" field: not written by `flexmc worst-case --json`".into(),
                ))
            }
        }
        let r: WorstCaseRecord = serde_path_to_error::deserialize(value)
            .map_err(|e| bad(format!("field {}: {}", e.path(), e.inner())))?;
        if let Some(d) = &r.design {
            if d.alpha.len() != d.coordinates.len() {
                return Err(bad(format!(
                    "field design.alpha: {} values for {} coordinates",
                    d.alpha.len(),
                    d.coordinates.len()
                )));
            }
        }
        if r.per_start.len() != r.converged.len() {
            return Err(bad(format!(
                "field converged: {} values for {} starts",
                r.converged.len(),
                r.per_start.len()
            )));
        }
        Ok(r)
    }

    /// The record as pretty-printed JSON.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string_pretty(self)
    }
}
