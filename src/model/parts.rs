//! The validated parts of a vehicle about the integrated CM: effectors (eqs. 17, 23,
//! 25, 32–34), slosh masses and sensors, as [`super::vehicle::Vehicle::new`] derives them.

use nalgebra::{DMatrix, Matrix3, Vector3};

use crate::schema::vehicle::SensorKind;

#[derive(Debug, Clone)]
/// The force an effector produces.
pub enum EffectorForce {
    /// Thrust R along u (eqs. 32–34).
    Nozzle {
        /// Thrust, N.
        thrust_n: f64,
        /// Unit thrust direction at zero deflection, structural frame.
        dir: Vector3<f64>,
    },
    /// Force per unit dynamic pressure per rad about each hinge axis (columns).
    Aerosurface {
        /// 3×k: force per unit dynamic pressure per rad of each hinge axis, m²/rad.
        effectiveness: DMatrix<f64>,
    },
}

#[derive(Debug, Clone)]
/// A validated effector (gimballed nozzle or aerosurface) about the integrated CM.
pub struct EffectorModel {
    /// Effector name.
    pub name: String,
    /// Gimbal pivot relative to the integrated CM (r_G).
    pub r_g: Vector3<f64>,
    /// Effector CM relative to the pivot (r_e).
    pub r_e: Vector3<f64>,
    /// Effector mass, kg.
    pub mass: f64,
    /// Inertia about the effector's own CM.
    pub j_cm: Matrix3<f64>,
    /// Inertia about the hinge: J_cm − m r_e^× r_e^× (the J_e of eqs. 17, 23, 47).
    pub j_hinge: Matrix3<f64>,
    /// Hinge axes as columns (3×k).
    pub axes: DMatrix<f64>,
    /// Name of each hinge axis (e.g. pitch, yaw).
    pub hinge_names: Vec<String>,
    /// How the axes compose in the nonlinear model (outer axis first).
    pub gimbal: crate::schema::vehicle::Gimbal,
    /// Hinge spring stiffness per axis, N m/rad.
    pub k_hinge: Vec<f64>,
    /// Hinge damping per axis, N m s/rad.
    pub d_hinge: Vec<f64>,
    /// Mode slopes of translation Φ_G (3×p) at the effector's gridpoint.
    pub phi_g: DMatrix<f64>,
    /// Mode slopes of rotation Ψ_G (3×p) at the effector's gridpoint.
    pub psi_g: DMatrix<f64>,
    /// Γ = Φ_G − r_e^× Ψ_G (eq. 25): modal displacement of the effector CM.
    pub gamma: DMatrix<f64>,
    /// Thrust or aerodynamic force.
    pub force: EffectorForce,
}

#[derive(Debug, Clone)]
/// A validated slosh mass (pendulum-equivalent spring-mass) about the integrated CM.
pub struct SloshModel {
    /// Tank name.
    pub name: String,
    /// Slosh mass position relative to the integrated CM (r_s), m.
    pub r_s: Vector3<f64>,
    /// Slosh mass, kg.
    pub mass: f64,
    /// Inertia of the slosh mass about its own CM, kg m².
    pub j: Matrix3<f64>,
    /// Slosh natural frequency, rad/s.
    pub omega_rad_s: f64,
    /// Slosh damping ratio.
    pub zeta: f64,
    /// Orthonormal basis (3×2) of the plane normal to the thrust axis.
    pub basis: DMatrix<f64>,
    /// Names of the two in-plane displacement coordinates.
    pub basis_names: [String; 2],
    /// Mode shape Φ_s (3×p) at the tank: the mean of its centreline gridpoints.
    pub phi_s: DMatrix<f64>,
}

#[derive(Debug, Clone)]
/// A validated sensor about the integrated CM.
pub struct SensorModel {
    /// Sensor name.
    pub name: String,
    /// Rate gyro, attitude sensor or accelerometer.
    pub kind: SensorKind,
    /// Location relative to the integrated CM (r_y).
    pub r_y: Vector3<f64>,
    /// Mode slopes of translation Φ_y (3×p) at the sensor.
    pub phi_y: DMatrix<f64>,
    /// Mode slopes of rotation Ψ_y (3×p) at the sensor.
    pub psi_y: DMatrix<f64>,
}
