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
    /// The dispersed value x from the nominal x₀ and the draw d.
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
/// The distribution of a dispersion's draw.
pub enum DistKind {
    /// Normal: `mean` (default 0) and `sigma` or `three_sigma`.
    Normal,
    /// Normal truncated exactly to [`lower`, `upper`].
    TruncatedNormal,
    /// Uniform on [`lower`, `upper`].
    Uniform,
    /// Triangular on [`lower`, `upper`] with `mode`.
    Triangular,
    /// Lognormal: ln d ~ N(ln `median`, `sigma_ln`²).
    Lognormal,
    /// One of `values`, with `weights` (default equal).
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
    /// The draw's distribution.
    pub dist: DistKind,
    /// How the draw changes the nominal value.
    pub apply: Apply,
    #[serde(default)]
    /// Mean of a normal draw (default 0; required when `apply = "absolute"`).
    pub mean: Option<f64>,
    #[serde(default)]
    /// Standard deviation of a normal draw.
    pub sigma: Option<f64>,
    #[serde(default)]
    /// Three standard deviations of a normal draw (instead of `sigma`).
    pub three_sigma: Option<f64>,
    #[serde(default)]
    /// Lower bound (truncated normal, uniform, triangular).
    pub lower: Option<f64>,
    #[serde(default)]
    /// Upper bound (truncated normal, uniform, triangular).
    pub upper: Option<f64>,
    #[serde(default)]
    /// Mode of a triangular draw.
    pub mode: Option<f64>,
    #[serde(default)]
    /// Median of a lognormal draw (default 1).
    pub median: Option<f64>,
    #[serde(default)]
    /// σ of ln d for a lognormal draw.
    pub sigma_ln: Option<f64>,
    #[serde(default)]
    /// The values of a choice.
    pub values: Vec<f64>,
    #[serde(default)]
    /// The weights of a choice's values (default equal).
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
    /// The group named by the dispersions' `group`.
    pub group: String,
    /// Correlation matrix (symmetric, positive definite, unit diagonal), in the order the group's dispersions appear.
    pub matrix: Vec<Vec<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
/// How the uniforms behind the draws are sampled.
pub enum Scheme {
    #[default]
    /// Independent draws per sample.
    Random,
    /// Latin hypercube: each dimension stratified over the N samples.
    LatinHypercube,
    /// Owen-scrambled Sobol' points (quasi-random: every dimension and every pair
    /// stratified at once; `replicates` independent scrambles for an error estimate).
    Sobol,
    /// A Saltelli design for Sobol' sensitivity indices: base rows of two independent
    /// draws A and B, each followed by A with one dimension taken from B, so the
    /// samples come in blocks of d + 2 (`samples` a multiple of it).
    Saltelli,
    /// Subset simulation of one requirement's failure probability (`[subset]`): level
    /// 0 independent draws, then levels of Markov chains conditioned on ever smaller
    /// slack, `samples` points per level.
    Subset,
}
