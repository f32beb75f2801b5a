//! Time-domain simulation: fixed-step RK4 and adaptive Dormand–Prince integrators,
//! the closed-loop nonlinear simulation (inputs, gusts, delays, servo actuators), and
//! the time-varying simulation over a flight window.

mod error;
mod inputs;
pub mod integrate;
pub mod response;
pub mod simulate;
pub mod time_margins;
pub mod varying;
