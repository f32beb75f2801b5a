//! The `[[dispersions]]` and `[[correlations]]` of a study and its sampling scheme, as
//! written (resolved and validated by `study::dispersion::Sampler`).

use serde::{Deserialize, Serialize};

/// How a draw d changes the nominal value x₀.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Apply {
    /// x = x₀ + d
    Additive,
    /// x = x₀ (1 + d)
    Relative,
    /// x = x₀ · d (a factor, e.g. lognormal)
    Scale,
    /// x = d
    Absolute,
}

impl Apply {
    pub fn apply(self, x0: f64, d: f64) -> f64 {
        match self {
            Apply::Additive => x0 + d,
            Apply::Relative => x0 * (1.0 + d),
            Apply::Scale => x0 * d,
            Apply::Absolute => d,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistKind {
    Normal,
    TruncatedNormal,
    Uniform,
    Triangular,
    Lognormal,
    Choice,
}

/// One `[[dispersions]]` entry of a study.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DispersionDef {
    /// Path of a numeric vehicle field: `base.mass_kg`, `slosh[lox].freq_hz`,
    /// `modes[*].freq_hz`, `effectors[*].thrust_n`, `gridpoints[imu].psi[1]` (a whole
    /// mode-shape row, one draw), `aero.cn_alpha` (= `conditions[*].aero.cn_alpha`).
    /// Array selectors: `[name]`, `[index]` (0-based) or `[*]`.
    pub target: String,
    pub dist: DistKind,
    pub apply: Apply,
    #[serde(default)]
    pub mean: Option<f64>,
    #[serde(default)]
    pub sigma: Option<f64>,
    #[serde(default)]
    pub three_sigma: Option<f64>,
    #[serde(default)]
    pub lower: Option<f64>,
    #[serde(default)]
    pub upper: Option<f64>,
    #[serde(default)]
    pub mode: Option<f64>,
    #[serde(default)]
    pub median: Option<f64>,
    #[serde(default)]
    pub sigma_ln: Option<f64>,
    #[serde(default)]
    pub values: Vec<f64>,
    #[serde(default)]
    pub weights: Vec<f64>,
    /// With a wildcard: one draw for every matched element (default: one each).
    #[serde(default)]
    pub shared: bool,
    /// Correlated group this dispersion belongs to.
    #[serde(default)]
    pub group: Option<String>,
}

/// A correlated group: the matrix orders the group's dispersions as they appear.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorrelationDef {
    pub group: String,
    pub matrix: Vec<Vec<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    #[default]
    Random,
    LatinHypercube,
}
