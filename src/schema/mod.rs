//! File formats as written: the serde definitions of vehicle, control, study,
//! simulation and dispersion files. Nothing here is validated; [`crate::model`] and
//! [`crate::study`] build checked models from these.

pub mod control;
pub mod table;
pub mod vehicle;
