//! A dispersion study: its loaded definition (vehicles, conditions, analyses), the
//! sampler (distributions, path targets, correlations, Latin hypercube, per-sample
//! streams), and the evaluation of one sample.

pub mod cached;
pub mod definition;
pub mod dispersion;
pub mod dist;
pub mod evaluate;
pub mod sobol;

pub use definition::Study;
pub use evaluate::{evaluate_sample, Evaluator, SampleResult, SampleStatus};
