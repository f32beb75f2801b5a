//! Time-domain simulation: fixed-step RK4 and adaptive Dormand–Prince integrators,
//! and the closed-loop nonlinear simulation (inputs, gusts, delays, servo actuators).

mod inputs;
pub mod integrate;
pub mod simulate;
