//! # flexmc
//!
//! Monte Carlo dispersion engine for flexible, multi-actuated launch vehicles, built on
//! the integrated flight-dynamics model of the seed paper ("A Flight Dynamics Model
//! for a Multi-Actuated Flexible Rocket Vehicle", equations (1)–(53)).
//!
//! ## Architecture
//!
//! ```text
//! vehicle/     file schema (TOML/JSON), validation, CM-relative derived quantities,
//!    │         beam mode generator
//! dynamics/    generalized mass, linear descriptor model E ẋ = A x + B u, y = C x + D u,
//!    │         nonlinear Boltzmann–Hamel equations (44)–(48) with sensors (51), (53)
//! control/     loops, filters, mixing, servo actuators, LTI blocks and diagrams
//!    │
//! analysis/    frequency response, loop systems (block-diagonal residue kernel, checked
//!    │         against a Schur kernel), margins, disk margins, closed-loop eigenvalues;
//!    │         RK4 / DP5(4) integrators and the closed-loop nonlinear time simulation
//! dispersion/  distributions, path targets, correlated groups, LHS, per-sample streams
//!    │
//! runner/      study files, parallel runner, chunked checkpoint/resume, shards, rerun
//!    │
//! output/      Parquet tables (units in field metadata, run description in file metadata)
//!    │
//! stats/       acceptance (Clopper–Pearson, tolerance bounds, sample counts), summaries,
//!              sensitivity
//! ```
//!
//! `main.rs` is a thin CLI over these; library code reports progress through a
//! callback and never prints. Errors are typed per module.
//!
//! ## Data path of one sample
//!
//! 1. [`runner::Study::load`] reads the study and its vehicle files;
//!    [`dispersion::Sampler`] resolves every dispersion target against the vehicle.
//! 2. For sample i, [`dispersion::Sampler::draws`] takes uniforms from the stream
//!    keyed by (seed, i) (stratified for Latin hypercube, correlated through the
//!    Gaussian copula) and maps them through each distribution's inverse CDF;
//!    [`dispersion::Sampler::apply`] writes them into the vehicle file and re-validates
//!    it with [`vehicle::Vehicle::new`] (integrated CM, eq. 10; m_T; J_T; Γ, eq. 25; μ
//!    checks, eqs. 11 and 27) — an unphysical sample is recorded as rejected.
//! 3. [`dynamics::linear::assemble`] builds the descriptor model from the momenta
//!    (12), (18), (20), (23), (29), the thrust forces (33)–(34), aerodynamics (36), the
//!    trajectory transformation (35) and the sensors (51), (53).
//! 4. [`analysis::loops::LoopSystem`] closes it with actuators, sensors, filters, gains
//!    and the mixer; its open system is reduced once to real Schur form, block by
//!    block of its strongly connected components ([`analysis::realschur::schur`]),
//!    and then to a block-diagonal residue form ([`analysis::blockdiag`]), checked
//!    against the Schur kernel; [`analysis::margins::analyze`] evaluates every loop on the grid,
//!    refines crossings, classifies flex and slosh modes, computes disk margins and
//!    the closed-loop eigenvalues of the Padé-delay closed loop
//!    ([`analysis::loops::LoopSystem::closed_loop_pade_real`], formed from the same
//!    open system).
//! 5. [`runner::run`] gathers a chunk of samples computed in parallel and writes the
//!    samples, margins and modes part files ([`output::Table`]); [`stats`] reads them
//!    back for `flexmc check` and `flexmc summary`.
//!
//! A time simulation ([`analysis::simulate::simulate`]) takes the same vehicle to
//! [`dynamics::nonlinear::NonlinearPlant`] (generalized mass factored once), wraps it
//! with the control law ([`control::ControlSystem::law`]), exact delays and servo
//! actuators as one right-hand side, integrates it on the output grid
//! ([`analysis::integrate`]) and returns a [`analysis::simulate::TimeHistory`].

pub mod analysis;
pub mod control;
pub mod dispersion;
pub mod dynamics;
pub mod math;
pub mod output;
pub mod report;
pub mod runner;
pub mod stats;
pub mod vehicle;
