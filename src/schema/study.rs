//! The study file: vehicles and flight conditions, analyses, dispersions, sampling,
//! requirements, output and the optional time simulation, as written.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::dispersion::{CorrelationDef, DispersionDef, Scheme};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// A study file: vehicles and conditions, analyses, dispersions, sampling, requirements.
pub struct StudyFile {
    /// Study name (also the default dataset directory under results/).
    pub name: String,
    #[serde(default)]
    /// Free text.
    pub description: String,
    /// Dispersed samples (ids 1..=N; sample 0 is the nominal vehicle).
    pub samples: u64,
    /// Master seed: sample i draws from the stream keyed by (seed, i).
    pub seed: u64,
    #[serde(default)]
    /// Random, Latin-hypercube or Sobol' sampling.
    pub scheme: Scheme,
    #[serde(default = "one_replicate", skip_serializing_if = "is_one")]
    /// With `scheme = "sobol"`: independently scrambled replicates; sample i belongs
    /// to replicate (i − 1) mod R (their means' spread estimates the error).
    pub replicates: u64,
    /// With `scheme = "subset"`: the requirement whose failure probability subset
    /// simulation estimates (`samples` is then the points per level).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subset: Option<SubsetDef>,
    /// Flight conditions: a vehicle file (relative to the study) and a condition in it.
    pub conditions: Vec<ConditionRef>,
    #[serde(default)]
    /// Which analyses every sample runs, and their grid.
    pub analysis: Analysis,
    #[serde(default)]
    /// Dispersed vehicle parameters.
    pub dispersions: Vec<DispersionDef>,
    #[serde(default)]
    /// Correlated groups of dispersions.
    pub correlations: Vec<CorrelationDef>,
    /// Acceptance requirements (evaluated by `flexmc check`).
    #[serde(default)]
    pub requirements: Vec<Requirement>,
    #[serde(default)]
    /// Dataset layout.
    pub output: OutputOptions,
    /// A time simulation run for every sample at every condition (its `keep` channels
    /// go to `time_histories`, their statistics across samples to `envelopes`).
    #[serde(default)]
    pub simulation: Option<super::simulation::SimDef>,
    /// `[[set]]`: definition paths set on every analysed vehicle when the study is
    /// loaded (the nominal design the dispersions perturb), in order, a later entry
    /// winning; what `Study.with_values` in Python writes into the study text.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set: Vec<SetDef>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
/// One `[[set]]` entry: a definition path and its value (a number, or an array of the
/// shape the path selects).
pub struct SetDef {
    /// A definition path (`control.loops[pitch].kp`, `modes[*].freq_hz`).
    pub path: String,
    /// The value set there.
    pub value: serde_json::Value,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
/// `[subset]`: a subset-simulation study of one requirement's failure probability.
pub struct SubsetDef {
    /// The requirement (by name; on a margins or modes metric).
    pub requirement: String,
    /// Conditional probability of each intermediate level (1/p0 and p0 * samples whole).
    #[serde(default = "default_p0")]
    pub p0: f64,
    /// Most levels after level 0 (the smallest probability reachable is about
    /// p0^(max_levels + 1)).
    #[serde(default = "default_max_levels")]
    pub max_levels: u64,
}

fn default_p0() -> f64 {
    0.1
}

fn default_max_levels() -> u64 {
    12
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// A flight condition of a study: a vehicle file and a condition in it, or a flight
/// definition and the flight times at which it is analysed.
pub struct ConditionRef {
    /// The vehicle file, relative to the study file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<PathBuf>,
    #[serde(default)]
    /// The condition by name (default: the vehicle's first).
    pub condition: Option<String>,
    /// Instead of `vehicle`: a flight definition (`model::flight`), relative to the
    /// study file; every sample is analysed at every one of `times_s` with the same
    /// draws.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flight: Option<PathBuf>,
    /// With `flight`: `start:step:end` or a list `a,b,c`, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub times_s: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// The analyses of every sample.
pub struct Analysis {
    #[serde(default = "yes")]
    /// Run the margins analysis (default true).
    pub margins: bool,
    /// Where the loops are broken: "axes" (default) or "actuators".
    #[serde(default)]
    pub break_at: BreakAt,
    #[serde(default = "f_min")]
    /// Lowest analysis frequency, Hz (default 0.01).
    pub f_min_hz: f64,
    #[serde(default = "f_max")]
    /// Highest analysis frequency, Hz (default 50).
    pub f_max_hz: f64,
    #[serde(default = "n_points")]
    /// Log-spaced grid points (default 2000).
    pub n_points: usize,
    /// Time-domain margins of every sample in the nonlinear closed loop (their
    /// columns join the margins table's rows of the loops tested).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sim_margins: Option<super::simulation::SimMarginsDef>,
}

fn yes() -> bool {
    true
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
            break_at: BreakAt::Axes,
            f_min_hz: f_min(),
            f_max_hz: f_max(),
            n_points: n_points(),
            sim_margins: None,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// Dataset layout.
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
    /// Requirement name (the rows of `flexmc check`).
    pub name: String,
    /// A column of the margins or modes table, e.g. `pm_deg`, `gm_low_db`; with
    /// `channel`, the statistic of that channel judged: `max_abs`, `max`, `min` or
    /// `mean` (over the output rows: of a `*_sat` channel, the fraction of the time at
    /// the limit).
    pub metric: String,
    /// A time-history channel (e.g. `q_alpha_pa_rad`): each sample is judged on the
    /// `metric` of it over its simulation (every matching condition, `t_range_s` on
    /// the flight time of a simulation over a flight, else on `t`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// ">=" or "<=".
    pub comparator: Comparator,
    /// The limit the metric is compared with.
    pub limit: f64,
    /// Success probability R to demonstrate.
    pub probability: f64,
    /// Confidence C of the demonstration.
    pub confidence: f64,
    #[serde(default)]
    /// Only this flight condition (default: every condition).
    pub condition: Option<String>,
    #[serde(default, rename = "loop")]
    /// Only this loop (default: every loop).
    pub loop_name: Option<String>,
    #[serde(default)]
    /// Only this mode: the metric is then a column of the modes table.
    pub mode: Option<String>,
    /// Only flight times in `[from, to]` s of flight conditions (a flight phase); each
    /// sample is judged on its worst value over them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_range_s: Option<[f64; 2]>,
    /// Count rejected and failed samples as failures (default true).
    #[serde(default = "yes")]
    pub failed_count_as_failures: bool,
    /// How a sample without the metric is judged (default `fail`): the margin is not
    /// known from the rigid crossings (every crossing of its kind lies in a mode
    /// window). A loop with no crossing of the kind at all has an infinite margin,
    /// which is a value, not a missing one.
    #[serde(default)]
    pub missing: MissingPolicy,
}

/// How a requirement judges a sample whose metric has no value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissingPolicy {
    /// The sample fails the requirement.
    #[default]
    Fail,
    /// The sample passes (another requirement, e.g. on the mode table, judges it).
    Pass,
}

/// Where the loops are broken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BreakAt {
    /// At each axis command (between control law and mixer): the default.
    #[default]
    Axes,
    /// At each actuator command (between mixer and actuator).
    Actuators,
}

impl BreakAt {
    /// The name files and tables use.
    pub fn as_str(self) -> &'static str {
        match self {
            BreakAt::Axes => "axes",
            BreakAt::Actuators => "actuators",
        }
    }
}

impl std::fmt::Display for BreakAt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

/// How a requirement compares a metric with its limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Comparator {
    /// metric ≥ limit passes (margins).
    #[serde(rename = ">=")]
    AtLeast,
    /// metric ≤ limit passes (peaks, closed-loop real parts).
    #[serde(rename = "<=")]
    AtMost,
}

impl std::fmt::Display for Comparator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Comparator::AtLeast => ">=",
            Comparator::AtMost => "<=",
        })
    }
}

fn one_replicate() -> u64 {
    1
}

fn is_one(r: &u64) -> bool {
    *r == 1
}
