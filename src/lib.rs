//! # flexmc
//!
//! Monte Carlo dispersion engine for flexible, multi-actuated launch vehicles, built on
//! the integrated flight-dynamics model of the seed paper ("A Flight Dynamics Model
//! for a Multi-Actuated Flexible Rocket Vehicle", equations (1)–(53)).
//!
//! ## Architecture
//!
//! Layers, lowest first; a module imports only from layers below it
//! (`ARCHITECTURE.md`, enforced by `tests/layers.rs`):
//!
//! ```text
//! linalg     (crate-private) real Schur form and swaps, Schur and block-diagonal
//!    │       frequency-response kernels, state-space blocks and diagrams, balancing
//! schema     file formats as written: vehicle, control, input tables
//!    │
//! model      validated vehicle (CM-relative quantities, eqs. 10, 11, 17, 25, 27),
//!    │       flight control system, beam mode generator
//! dynamics   linear descriptor model E ẋ = A x + B u, y = C x + D u, and the nonlinear
//!    │       Boltzmann–Hamel equations (44)–(48) with sensors (51), (53)
//! frequency  loops, margins, disk margins, mode peaks,    sim   RK4 / DP5(4), the
//!    │       closed-loop eigenvalues                            closed-loop simulation
//! study      loaded study, sampler (distributions, targets, correlations, LHS)
//!    │
//! dataset    Parquet tables, the parallel chunked runner (resume, shards, rerun),
//!    │       time-history envelopes
//! stats      acceptance (Clopper–Pearson, tolerance bounds), summaries, sensitivity
//!    │
//! report     the HTML report
//! ```
//!
//! `main.rs` is a thin CLI over these; library code reports progress through a
//! callback and never prints. Errors are typed per module.
//!
//! ## From a vehicle file to a margins table
//!
//! ```
//! use flexmc::frequency::loops::BreakAt;
//! use flexmc::frequency::{analysis::analyze, margins::GridOptions};
//! use flexmc::model::vehicle;
//!
//! // Validated on load: the vehicle, its flight conditions and its control system.
//! let v = vehicle::load("dispersions/vehicles/greensite-maxq.toml")?;
//! let report = analyze(&v.condition("max-q")?, BreakAt::Axes, &GridOptions::default())?;
//! for l in &report.loops {
//!     let pm = l.classical.pm_deg.expect("a gain crossover");
//!     assert!(pm > 30.0, "{}: PM {pm} deg", l.loop_name);
//! }
//! // The same results as the Parquet tables `flexmc margins --out` writes.
//! let (margins, _modes, _responses) = flexmc::dataset::tables::report_tables(&report);
//! assert_eq!(margins.n_rows(), report.loops.len());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Data path of one sample
//!
//! 1. [`study::Study::load`] reads the study and its vehicle files;
//!    [`study::dispersion::Sampler`] resolves every dispersion target against the
//!    vehicle.
//! 2. For sample i, [`study::dispersion::Sampler::draws`] takes uniforms from the
//!    stream keyed by (seed, i) (stratified for Latin hypercube, correlated through
//!    the Gaussian copula) and maps them through each distribution's inverse CDF;
//!    [`study::dispersion::Sampler::apply`] writes them into the vehicle file and
//!    re-validates it with [`model::vehicle::Vehicle::new`] (integrated CM, eq. 10;
//!    m_T; J_T; Γ, eq. 25; μ checks, eqs. 11 and 27) — an unphysical sample is
//!    recorded as rejected.
//! 3. [`dynamics::linear::assemble`] builds the descriptor model from the momenta
//!    (12), (18), (20), (23), (29), the thrust forces (33)–(34), aerodynamics (36), the
//!    trajectory transformation (35) and the sensors (51), (53).
//! 4. [`frequency::loops::LoopSystem`] closes it with actuators, sensors, filters,
//!    gains and the mixer; its open system is reduced once to real Schur form, block by
//!    block of its strongly connected components, and then to a block-diagonal residue
//!    form, checked against the Schur kernel; [`frequency::analysis::analyze`]
//!    evaluates every loop on the grid, refines crossings, classifies flex and slosh
//!    modes, computes disk margins and the closed-loop eigenvalues of the Padé-delay
//!    closed loop ([`frequency::loops::LoopSystem::closed_loop_pade_real`], formed
//!    from the same open system).
//! 5. [`dataset::run::run`] gathers a chunk of samples computed in parallel and writes
//!    the samples, margins and modes part files ([`dataset::table::Table`]);
//!    [`stats`] reads them back for `flexmc check` and `flexmc summary`.
//!
//! A time simulation ([`sim::simulate::simulate`]) takes the same vehicle to
//! [`dynamics::nonlinear::NonlinearPlant`] (generalized mass factored once), wraps it
//! with the control law ([`model::control::ControlSystem::law`]), exact delays and
//! servo actuators as one right-hand side, integrates it on the output grid
//! ([`sim::integrate`]) and returns a [`sim::simulate::TimeHistory`].

pub mod dataset;
pub mod dynamics;
pub mod frequency;
mod linalg;
pub mod model;
#[cfg(feature = "python")]
mod python;
pub mod reliability;
pub mod report;
pub mod schema;
pub mod sim;
pub mod stats;
pub mod study;
pub mod tune;

pub use dataset::run::{run, run_in_memory, MemorySink, ParquetSink, RunOptions, Sink};
pub use dynamics::linear::{assemble, LinearModel, LinearOptions};
pub use frequency::loops::{BreakAt, LoopSystem};
pub use frequency::{
    analysis::analyze,
    margins::{GridOptions, MarginReport},
};
pub use linalg::lti::{Diagram, Lti, Signal};
pub use linalg::C64;
pub use model::control::ControlSystem;
pub use model::vehicle::{Vehicle, VehicleFile};
pub use schema::{FieldError, InputError};
pub use sim::simulate::{simulate, SimDef, TimeHistory};
pub use study::{evaluate_sample, Evaluator, SampleResult, SampleStatus, Study};

/// The crate-private kernels, reachable for the integration tests that check them
/// against independent references (dense complex solves, textbook sweeps). Not API.
#[doc(hidden)]
pub mod test_support {
    pub use crate::linalg::blockdiag::BlockDiag;
    pub use crate::linalg::kernel::Kernel;
    pub use crate::linalg::lti::balance_scaling;
    pub use crate::linalg::realschur::{block_sizes, eigenvalues_dense, schur, SchurParts};
    pub use crate::linalg::{eigenvalues, strong_components};
}
