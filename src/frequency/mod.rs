//! Frequency-domain analysis: plant frequency response and poles, the loop
//! interconnection and its fast kernels, stability margins, mode peaks, disk margins
//! and closed-loop eigenvalues.

pub mod analysis;
pub mod anyloop;
mod closed_loop;
pub mod disk;
pub mod export;
pub mod loops;
pub mod margins;
pub mod metrics;
pub mod nyquist;
pub mod peaks;
pub mod reeval;
pub mod response;
pub mod source;
pub mod text;

/// 2π: rad/s per Hz.
pub(crate) const TWO_PI: f64 = 2.0 * std::f64::consts::PI;
