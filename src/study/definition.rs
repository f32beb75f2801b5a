//! The study file: vehicles and flight conditions, analyses, dispersions, sampling,
//! and requirements.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::study::dispersion::{CorrelationDef, DispersionDef, Scheme};
use crate::model::vehicle::{self, VehicleError, VehicleFile};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Dispersed samples (ids 1..=N; sample 0 is the nominal vehicle).
    pub samples: u64,
    pub seed: u64,
    #[serde(default)]
    pub scheme: Scheme,
    /// Flight conditions: a vehicle file (relative to the study) and a condition in it.
    pub conditions: Vec<ConditionRef>,
    #[serde(default)]
    pub analysis: Analysis,
    #[serde(default)]
    pub dispersions: Vec<DispersionDef>,
    #[serde(default)]
    pub correlations: Vec<CorrelationDef>,
    /// Acceptance requirements (evaluated by `flexmc check`).
    #[serde(default)]
    pub requirements: Vec<Requirement>,
    #[serde(default)]
    pub output: OutputOptions,
    /// A time simulation run for every sample at every condition (its `keep` channels
    /// go to `time_histories`, their statistics across samples to `envelopes`).
    #[serde(default)]
    pub simulation: Option<crate::sim::simulate::SimDef>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConditionRef {
    pub vehicle: PathBuf,
    #[serde(default)]
    pub condition: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Analysis {
    #[serde(default = "yes")]
    pub margins: bool,
    /// "axes" (default) or "actuators".
    #[serde(default = "axes")]
    pub break_at: String,
    #[serde(default = "f_min")]
    pub f_min_hz: f64,
    #[serde(default = "f_max")]
    pub f_max_hz: f64,
    #[serde(default = "n_points")]
    pub n_points: usize,
}

fn yes() -> bool {
    true
}
fn axes() -> String {
    "axes".into()
}
fn f_min() -> f64 {
    0.01
}
fn f_max() -> f64 {
    50.0
}
fn n_points() -> usize {
    2000
}

impl Default for Analysis {
    fn default() -> Self {
        Analysis {
            margins: true,
            break_at: axes(),
            f_min_hz: f_min(),
            f_max_hz: f_max(),
            n_points: n_points(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputOptions {
    /// Samples per part file (and per row group): the unit of checkpointing.
    #[serde(default = "chunk")]
    pub chunk_samples: u64,
}

fn chunk() -> u64 {
    64
}

impl Default for OutputOptions {
    fn default() -> Self {
        OutputOptions {
            chunk_samples: chunk(),
        }
    }
}

/// "metric comparator limit for probability R at confidence C", with filters.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Requirement {
    pub name: String,
    /// A column of the margins or modes table, e.g. `pm_deg`, `gm_low_db`.
    pub metric: String,
    /// ">=" or "<=".
    pub comparator: String,
    pub limit: f64,
    pub probability: f64,
    pub confidence: f64,
    #[serde(default)]
    pub condition: Option<String>,
    #[serde(default, rename = "loop")]
    pub loop_name: Option<String>,
    #[serde(default)]
    pub mode: Option<String>,
    /// Count rejected and failed samples as failures (default true).
    #[serde(default = "yes")]
    pub failed_count_as_failures: bool,
}

/// A loaded study: its text (for hashing), directory and the nominal vehicle files.
#[derive(Debug, Clone)]
pub struct Study {
    pub path: String,
    pub text: String,
    pub def: StudyFile,
    /// (vehicle file path as given, parsed definition, condition index)
    pub vehicles: Vec<(String, VehicleFile, usize)>,
}

/// FNV-1a 64 of the study text: identifies a dataset's study.
pub fn text_hash(s: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.as_bytes() {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

impl Study {
    /// Loop-breaking point and frequency grid of the margins analysis.
    pub fn analysis_settings(
        &self,
    ) -> (
        crate::frequency::loops::BreakAt,
        crate::frequency::margins::GridOptions,
    ) {
        let a = &self.def.analysis;
        let at = if a.break_at == "actuators" {
            crate::frequency::loops::BreakAt::Actuators
        } else {
            crate::frequency::loops::BreakAt::Axes
        };
        (
            at,
            crate::frequency::margins::GridOptions {
                f_min_hz: a.f_min_hz,
                f_max_hz: a.f_max_hz,
                n_points: a.n_points,
            },
        )
    }

    pub fn load(path: &Path) -> Result<Study, VehicleError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| VehicleError::Io {
            path: name.clone(),
            source,
        })?;
        let def: StudyFile = vehicle::parse_toml_as(&text, &name)?;
        let inv = |field: &str, reason: String| VehicleError::Invalid {
            path: name.clone(),
            field: field.into(),
            reason,
        };
        if def.conditions.is_empty() {
            return Err(inv(
                "conditions",
                "a study needs at least one flight condition".into(),
            ));
        }
        if def.output.chunk_samples == 0 {
            return Err(inv("output.chunk_samples", "must be at least 1".into()));
        }
        if !(def.analysis.break_at == "axes" || def.analysis.break_at == "actuators") {
            return Err(inv(
                "analysis.break_at",
                format!(
                    "must be \"axes\" or \"actuators\", got \"{}\"",
                    def.analysis.break_at
                ),
            ));
        }
        if !(def.analysis.f_min_hz > 0.0
            && def.analysis.f_max_hz > def.analysis.f_min_hz
            && def.analysis.n_points >= 10)
        {
            return Err(inv(
                "analysis",
                "need 0 < f_min_hz < f_max_hz and n_points ≥ 10".into(),
            ));
        }
        for (i, r) in def.requirements.iter().enumerate() {
            let f = format!("requirements[{i}]");
            if !(r.comparator == ">=" || r.comparator == "<=") {
                return Err(inv(
                    &format!("{f}.comparator"),
                    format!("must be \">=\" or \"<=\", got \"{}\"", r.comparator),
                ));
            }
            if !(r.probability > 0.0 && r.probability < 1.0)
                || !(r.confidence > 0.0 && r.confidence < 1.0)
            {
                return Err(inv(
                    &f,
                    "probability and confidence must lie strictly between 0 and 1".into(),
                ));
            }
            if !r.limit.is_finite() {
                return Err(inv(&format!("{f}.limit"), "must be finite".into()));
            }
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut vehicles = Vec::new();
        for c in &def.conditions {
            let vp = dir.join(&c.vehicle);
            let v = vehicle::load(&vp)?;
            let k = v.condition_index(c.condition.as_deref())?;
            if v.def.control.is_none() && def.analysis.margins {
                return Err(inv(
                    "conditions",
                    format!(
                        "{}: margins need a [control] section in the vehicle",
                        vp.display()
                    ),
                ));
            }
            if let Some(sd) = &def.simulation {
                crate::sim::simulate::Simulation::new(
                    &v,
                    k,
                    sd,
                    &Default::default(),
                    &name,
                    dir,
                )
                .map_err(|e| match e {
                    crate::sim::simulate::SimError::Input { field, reason, .. } => {
                        inv(&format!("simulation.{field}"), reason)
                    }
                    other => inv("simulation", format!("{}: {other}", vp.display())),
                })?;
            }
            if !def.analysis.margins && def.simulation.is_none() {
                return Err(inv(
                    "analysis",
                    "nothing to run: margins = false and no [simulation]".into(),
                ));
            }
            vehicles.push((vp.display().to_string(), v.def, k));
        }
        Ok(Study {
            path: name,
            text: text.clone(),
            def,
            vehicles,
        })
    }
}
