//! Tuning files (`flexmc tune`): which definition values the tuner may move (by
//! definition path, with bounds), the design set it judges them on, performance goals
//! beside the study's requirements, and the optimizer's budget. See docs/tuning.md.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::study::Comparator;

/// A `[tune]` file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuneFile {
    /// The study whose requirements the design must pass, relative to this file.
    pub study: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Structural changes applied before tuning (another filter section, a different
    /// blend): each replaces what a definition path selects with a value of any shape.
    /// The tuned files carry them; the verification's baseline does not.
    #[serde(default)]
    pub structure: Vec<StructureChange>,
    /// The values the tuner moves.
    #[serde(default)]
    pub parameters: Vec<TuneParameter>,
    /// Gain-schedule columns over flight time, each parametrized by its values at a
    /// few knots (linear between, held beyond the ends): for studies over a flight.
    #[serde(default)]
    pub schedule: Vec<ScheduleParameter>,
    /// Control values tuned per mass state of a flight (one value per state, linear
    /// between states as the flight interpolates them): for studies over a flight.
    #[serde(default)]
    pub per_state: Vec<StateParameter>,
    /// The plants the design is judged on.
    #[serde(default)]
    pub design: DesignSet,
    /// Performance goals that keep the tuner from passing by turning the loop down:
    /// constraints the design must meet, not margins it maximizes.
    #[serde(default)]
    pub goals: Vec<Goal>,
    /// Extra margin per requirement metric, in the metric's unit: a requirement
    /// `metric >= limit` becomes `metric >= limit + pad` on the design plants (`<=`:
    /// `limit - pad`).
    #[serde(default)]
    pub pad: BTreeMap<String, f64>,
    /// Slack normalization per metric (the metric change counted as one unit of slack);
    /// defaults by unit (10 deg, 3 dB, 0.1 1/s, else the limit's magnitude or 1).
    #[serde(default)]
    pub scale: BTreeMap<String, f64>,
    /// Metrics whose requirements are constraints to satisfy on every design plant,
    /// not margins to maximize (default: `cl_max_real_1_s`; a closed loop with a pole
    /// at the origin has no stability room to gain).
    #[serde(default = "default_feasibility")]
    pub feasibility: Vec<String>,
    /// Optimizer budget and starts.
    #[serde(default)]
    pub optimizer: OptimizerSettings,
    /// The verification Monte Carlo on the tuned design.
    #[serde(default)]
    pub verify: VerifySettings,
}

fn default_feasibility() -> Vec<String> {
    vec!["cl_max_real_1_s".into()]
}

/// One structural change: what `path` (a definition path) selects is replaced by
/// `value`, or, when it is a list, gets `append` added at its end (exactly one of the
/// two).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructureChange {
    /// What to change, e.g. `control.loops[*].command_filter`.
    pub path: String,
    /// The new value, in the vehicle file's own form (a table, a list of tables, a
    /// number).
    #[serde(default)]
    pub value: Option<toml::Value>,
    /// An element added at the end of the list the path selects (another filter
    /// section), keeping what each vehicle or mass state already has there.
    #[serde(default)]
    pub append: Option<toml::Value>,
}

/// A control value tuned per mass state of a flight: one parameter per mass state,
/// starting at the state's own value; between states the flight interpolates them.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateParameter {
    /// Definition path under `control`, e.g.
    /// `control.loops[pitch].command_filter[3].freq_hz`.
    pub path: String,
    /// Further paths set to the same value in each state (the yaw loop's twin of a
    /// pitch filter, say).
    #[serde(default)]
    pub also: Vec<String>,
    /// Lower bound of every state's value.
    pub lower: f64,
    /// Upper bound of every state's value.
    pub upper: f64,
    /// Search each value in log10.
    #[serde(default)]
    pub log: bool,
}

/// One tunable value: every number a definition path selects takes the same value.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuneParameter {
    /// Definition path into each analysed vehicle, e.g. `control.loops[*].kp` or
    /// `control.loops[pitch].command_filter[0].freq_hz`.
    pub path: String,
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
    /// Search in log10 of the value (gains, frequencies); needs a positive lower bound.
    #[serde(default)]
    pub log: bool,
    /// Starting value (default: the definition's own).
    #[serde(default)]
    pub initial: Option<f64>,
}

/// A gain-schedule column tuned by its values at knots in flight time.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleParameter {
    /// Definition path the column sets, e.g. `control.loops[pitch].kp`.
    pub path: String,
    /// Further columns set to the same knot values (the yaw loop's twin, say).
    #[serde(default)]
    pub also: Vec<String>,
    /// Knot times, s, increasing; they must span the design's flight times.
    pub knots_s: Vec<f64>,
    /// Lower bound of every knot value.
    pub lower: f64,
    /// Upper bound of every knot value.
    pub upper: f64,
    /// Search each knot value in log10.
    #[serde(default)]
    pub log: bool,
}

/// The design set: the nominal plant plus `samples` dispersed plants drawn by the
/// study's own sampler with the design seed (never the study's or the verification
/// seed).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignSet {
    /// Dispersed plants (sample ids 1..=samples of the design draw).
    #[serde(default = "default_design_samples")]
    pub samples: u64,
    /// Seed of the design draw.
    #[serde(default = "default_design_seed")]
    pub seed: u64,
    /// An existing dataset of the study (relative to the tuning file) whose worst
    /// samples join the design set: per requirement, the `worst` samples with the
    /// worst values, re-run with their own draws.
    #[serde(default)]
    pub from_dataset: Option<String>,
    /// Samples taken per requirement from `from_dataset`.
    #[serde(default = "default_worst")]
    pub worst: usize,
    /// For a study over a flight: the flight times the design judges (`start:step:end`
    /// or a list; each one of the study's times). Default: all of them.
    #[serde(default)]
    pub times_s: Option<String>,
}

fn default_design_samples() -> u64 {
    32
}

fn default_worst() -> usize {
    10
}

fn default_design_seed() -> u64 {
    1
}

impl Default for DesignSet {
    fn default() -> Self {
        DesignSet {
            samples: default_design_samples(),
            seed: default_design_seed(),
            times_s: None,
            from_dataset: None,
            worst: default_worst(),
        }
    }
}

/// Which plants a goal is judged on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalPlants {
    /// The nominal plant only (the default: a crossover frequency, say).
    #[default]
    Nominal,
    /// Every design plant.
    All,
}

/// A performance goal on a margins-table metric (or, with `mode`, a modes-table one):
/// `metric (>=|<=) limit`, the limit given outright or relative to the baseline
/// design's value on the nominal plant.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    /// Name in messages and tables.
    pub name: String,
    /// A margins-table metric (`pm_freq_hz`, `pm_deg`, …).
    pub metric: String,
    /// `>=` or `<=`.
    pub comparator: Comparator,
    /// The bound, in the metric's unit.
    #[serde(default)]
    pub limit: Option<f64>,
    /// The bound as a multiple of the baseline design's nominal value (0.9: at least
    /// 90 % of it with `>=`).
    #[serde(default)]
    pub relative: Option<f64>,
    /// Only this loop (default: every loop, the worst counts).
    #[serde(default, rename = "loop")]
    pub loop_name: Option<String>,
    /// A modes-table goal: the metric of this mode (a mode's name, or `elastic` /
    /// `slosh` for every mode of that kind), worst over the loops it couples into.
    #[serde(default)]
    pub mode: Option<String>,
    /// Nominal plant only (default) or every design plant.
    #[serde(default)]
    pub plants: GoalPlants,
    /// Count the goal's slack in the margin the tuner maximizes (like a requirement)
    /// instead of only requiring it (default false: a constraint).
    #[serde(default)]
    pub margin: bool,
}

/// Optimizer settings.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerSettings {
    /// Most objective evaluations over all starts (one evaluation analyses every
    /// design plant).
    #[serde(default = "default_max_evaluations")]
    pub max_evaluations: usize,
    /// Starts: the initial design, then points drawn in the bounds with `seed`.
    #[serde(default = "default_starts")]
    pub starts: usize,
    /// Seed of the extra starts.
    #[serde(default = "default_optimizer_seed")]
    pub seed: u64,
    /// Initial step, as a fraction of each parameter's (log) range.
    #[serde(default = "default_rho_begin")]
    pub step: f64,
    /// Final step (the accuracy asked), as a fraction of the range.
    #[serde(default = "default_rho_end")]
    pub tolerance: f64,
}

fn default_max_evaluations() -> usize {
    300
}

fn default_starts() -> usize {
    3
}

fn default_optimizer_seed() -> u64 {
    1
}

fn default_rho_begin() -> f64 {
    0.2
}

fn default_rho_end() -> f64 {
    1e-4
}

impl Default for OptimizerSettings {
    fn default() -> Self {
        OptimizerSettings {
            max_evaluations: default_max_evaluations(),
            starts: default_starts(),
            seed: default_optimizer_seed(),
            step: default_rho_begin(),
            tolerance: default_rho_end(),
        }
    }
}

/// The verification run of the tuned design.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerifySettings {
    /// Seed of the verification Monte Carlo (default: derived from the study's seed,
    /// different from it and from the design seed).
    #[serde(default)]
    pub seed: Option<u64>,
    /// Samples (default: the study's own N).
    #[serde(default)]
    pub samples: Option<u64>,
}
