//! The beam file of the mode generator (`flexmc beam`, or `[beam]` in a vehicle
//! file): stations along x with lumped masses and the element stiffnesses between
//! them, as written (solved by `model::beam`).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// A lumped-mass beam model: stations along x with masses and inertias, and the element stiffnesses between them.
pub struct BeamFile {
    /// Beam name.
    pub name: String,
    /// Stations in increasing x.
    pub stations: Vec<Station>,
}

/// A station: a lumped mass, and the properties of the element to the next station
/// (omitted on the last one).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Station {
    #[serde(default)]
    /// Station name (default `s<i>`), used for the gridpoints.
    pub name: Option<String>,
    /// Axial position, m.
    pub x_m: f64,
    /// Lumped mass, kg.
    pub mass_kg: f64,
    /// Rotary inertia of the lumped mass about its own axes [I_xx, I_yy, I_zz], kg m².
    #[serde(default)]
    pub inertia_kg_m2: [f64; 3],
    /// Bending stiffness of the element to the next station: [EI_y (w, pitch plane),
    /// EI_z (v, yaw plane)], N m².
    #[serde(default)]
    pub ei_n_m2: Option<[f64; 2]>,
    /// Torsional stiffness GJ, N m².
    #[serde(default)]
    pub gj_n_m2: Option<f64>,
    /// Axial stiffness EA, N.
    #[serde(default)]
    pub ea_n: Option<f64>,
}
