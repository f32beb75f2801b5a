//! Equations of motion: the analytic linear descriptor model (paper eqs. 44–53).

mod exact;
mod gimbal;
pub mod linear;
pub mod nonlinear;
mod state;
