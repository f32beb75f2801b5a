//! Analyses of a linear model: frequency response and eigenvalues.

pub mod freq;
