//! Equations of motion: the analytic linear descriptor model (paper eqs. 44–53).

mod exact;
pub mod linear;
pub mod nonlinear;
mod state;
