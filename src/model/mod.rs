//! Validated models built from [`crate::schema`] definitions: the vehicle with its
//! CM-relative derived quantities (eqs. 10, 14–18, 25, 27), the flight control system,
//! and the beam mode generator.

pub mod beam;
pub mod condition;
pub mod control;
pub mod flight;
pub mod gpwg;
pub mod loops;
pub mod modal;
pub mod parts;
mod validate;
pub mod vehicle;
