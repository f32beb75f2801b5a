//! # flexmc
//!
//! Monte Carlo dispersion engine for flexible, multi-actuated launch vehicles, built on
//! the integrated flight-dynamics model of the seed paper ("A Flight Dynamics Model
//! for a Multi-Actuated Flexible Rocket Vehicle", equations (1)–(53)).
//!
//! ## Architecture
//!
//! ```text
//! vehicle/   file schema (TOML/JSON), validation, CM-relative derived quantities
//!    │
//! dynamics/  generalized mass, linear descriptor model E ẋ = A x + B u, y = C x + D u
//!    │
//! analysis/  frequency response, eigenvalues
//! ```
//!
//! Later layers (control laws, margins, the dispersion sampler, the parallel runner,
//! Parquet output, statistics and reports) build on these; see the README for their
//! state.
//!
//! ## Data path of one model
//!
//! 1. [`vehicle::load`] parses a file with errors that name the file, line and field;
//!    [`vehicle::Vehicle::new`] validates it and computes the integrated CM (eq. 10),
//!    m_T, J_T, every position relative to the CM, Γ (eq. 25) and the attached part of
//!    μ (eq. 27).
//! 2. [`dynamics::linear::assemble`] builds the generalized mass from the momenta
//!    (12), (18), (20), (23), (29), the generalized forces of thrust (33)–(34),
//!    aerodynamics (36), springs and dampers (31), the trajectory transformation (35),
//!    and the sensor rows (51), (53); it projects them onto hinge axes and slosh planes.
//! 3. [`analysis::freq`] evaluates G(jω) and the poles.

pub mod analysis;
pub mod control;
pub mod dispersion;
pub mod dynamics;
pub mod math;
pub mod output;
pub mod runner;
pub mod stats;
pub mod vehicle;
