//! Frequency-domain analysis: plant frequency response and poles, the loop
//! interconnection and its fast kernels, stability margins, mode peaks, disk margins
//! and closed-loop eigenvalues.

pub mod anyloop;
mod closed_loop;
pub mod disk;
pub mod loops;
pub mod margins;
pub mod metrics;
pub mod peaks;
pub mod response;
pub mod text;
