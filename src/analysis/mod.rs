//! Analyses of a linear model: frequency response, eigenvalues, loop systems and
//! stability margins.

pub mod blockdiag;
pub mod freq;
pub mod integrate;
pub mod loops;
pub mod margins;
pub mod realschur;
pub mod simulate;
