//! The vehicle file as users write it (TOML or JSON): every position is in one fixed
//! structural frame whose axes are parallel to the body axes (x forward along the
//! vehicle axis, y right, z down). Its origin is arbitrary: flexmc re-expresses every
//! position relative to the integrated centre of mass (paper eq. 10).

use serde::{Deserialize, Serialize};

/// One vehicle at one mass state. It may carry several flight conditions that share
/// that mass state (different dynamic pressure, aero, velocity); a different mass state
/// (liftoff vs. pre-staging) is a different vehicle file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    /// Vehicle name.
    pub name: String,
    #[serde(default)]
    /// Free text.
    pub description: String,
    /// The base body's mass properties. With `[modal] base_from_gpwg` it may be left out:
    /// the FEM's grid point weight generator gives it.
    #[serde(default = "unset_base")]
    pub base: BaseBody,
    /// Structural gridpoints: location and mode-shape rows (Φ translation, Ψ rotation).
    #[serde(default)]
    pub gridpoints: Vec<Gridpoint>,
    /// Elastic modes in diagonal form. Exclusive with `elastic_matrices`.
    #[serde(default)]
    pub modes: Vec<Mode>,
    /// Elastic model as full generalized mass, stiffness and damping matrices (need
    /// not be symmetric for stiffness and damping, paper Sec. III.C).
    #[serde(default)]
    pub elastic_matrices: Option<ElasticMatrices>,
    #[serde(default)]
    /// Gimballed nozzles and aerosurfaces.
    pub effectors: Vec<Effector>,
    #[serde(default)]
    /// Slosh masses (one per tank and fill).
    pub slosh: Vec<Slosh>,
    #[serde(default)]
    /// Rate gyros, attitude sensors, accelerometers.
    pub sensors: Vec<Sensor>,
    /// Flight conditions (at least one).
    pub conditions: Vec<FlightCondition>,
    /// Flight control system and actuators (optional).
    #[serde(default)]
    pub control: Option<crate::schema::control::ControlDef>,
    /// Elastic modes from a beam file instead of `[[modes]]`: [`crate::model::vehicle::load`]
    /// solves it and fills `modes` and the Φ/Ψ rows of gridpoints that name a station.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beam: Option<BeamRef>,
    /// Elastic modes from FEM normal-modes output (NASTRAN punch or f06, or a neutral
    /// table) instead of `[[modes]]`: [`crate::model::vehicle::load`] maps them into
    /// `modes` and the Φ/Ψ rows of gridpoints that name a `fem_grid`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub modal: Option<ModalRef>,
    /// Model settings (`[model]`): which physics the dynamics include.
    #[serde(default)]
    pub model: ModelSettings,
}

/// `[model]`: model settings of a vehicle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSettings {
    /// `exact` (default) or `paper`.
    #[serde(default)]
    pub fidelity: Fidelity,
}

/// Which physics the linear and nonlinear models include.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fidelity {
    /// The paper's equations plus the accelerating-frame loads on displaced effector
    /// and slosh masses (docs/theory.md, the accelerating frame), which the paper's energy leaves out.
    #[default]
    Exact,
    /// The paper's equations (1)–(53), term for term.
    Paper,
}

/// A fidelity name that is neither `exact` nor `paper`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("fidelity '{0}': use exact or paper")]
pub struct UnknownFidelity(pub String);

impl std::str::FromStr for Fidelity {
    type Err = UnknownFidelity;
    fn from_str(s: &str) -> Result<Fidelity, UnknownFidelity> {
        match s {
            "exact" => Ok(Fidelity::Exact),
            "paper" => Ok(Fidelity::Paper),
            _ => Err(UnknownFidelity(s.to_string())),
        }
    }
}

/// `[beam]`: the vehicle's elastic modes come from a lumped-mass beam file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamRef {
    /// Beam file, relative to the vehicle file.
    pub file: String,
    /// Elastic modes kept (lowest first, rigid-body modes removed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub modes: Option<usize>,
    /// Instead of `modes`: the lowest modes of each kind, e.g. `{ bend_yaw = 6,
    /// bend_pitch = 6, torsion = 3 }` — the same physical modes at every mass state of
    /// a flight, where a count cut can swap modes at its edge.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub modes_per_kind: Option<ModesPerKind>,
    /// Modal damping ratio given to every mode.
    pub damping: f64,
}

/// `[beam] modes_per_kind`: how many of each kind of beam mode to keep (missing: 0).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModesPerKind {
    /// Axial (u) modes.
    #[serde(default)]
    pub axial: usize,
    /// Bending modes in the x–y plane (v, θz).
    #[serde(default)]
    pub bend_yaw: usize,
    /// Bending modes in the x–z plane (w, θy).
    #[serde(default)]
    pub bend_pitch: usize,
    /// Torsion modes (θx).
    #[serde(default)]
    pub torsion: usize,
}

/// `[modal]`: which FEM output, in which units and frame, normalized how, and which
/// modes of it the vehicle keeps.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModalRef {
    /// FEM output, relative to the vehicle file: a punch file (`.pch`), printed output
    /// (`.f06`), or a neutral table (`.csv`, `.parquet`). (In a `flexmc modes import`
    /// map the command line names it.)
    #[serde(default)]
    pub file: String,
    /// With a punch file of MAX- or POINT-normalized shapes: the f06 of the same run,
    /// whose eigenvalue table gives the generalized masses.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gen_mass_file: Option<String>,
    /// The FEM's length unit: `m`, `mm`, `cm`, `in` or `ft`.
    pub length_unit: String,
    /// The FEM's mass unit: `kg`, `t` (tonne, as in mm–t–s models), `slinch`
    /// (lbf·s²/in = 175.1268 kg) or `slug` (lbf·s²/ft = 14.5939 kg).
    pub mass_unit: String,
    /// flexmc's x, y and z axes as signed FEM axes (`["-x", "y", "-z"]` for a FEM with
    /// x aft and z the other way); a proper rotation. Default: the same axes.
    #[serde(default = "same_axes")]
    pub axes: [String; 3],
    /// How the file's shapes are normalized: `mass` (generalized mass 1, the default),
    /// `max` or `point` (rescaled by the generalized masses).
    #[serde(default = "mass_norm")]
    pub normalization: String,
    /// Keep the shapes as delivered (in SI) with their generalized masses, instead of
    /// rescaling them to unit generalized mass.
    #[serde(default)]
    pub keep_gen_mass: bool,
    /// Modes below this frequency are rigid-body modes and are removed, Hz.
    #[serde(default = "rigid_hz")]
    pub rigid_below_hz: f64,
    /// Keep the first `count` elastic modes (exactly one of `count`, `band_hz`, `ids`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<usize>,
    /// Keep the elastic modes with lo ≤ f ≤ hi, Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub band_hz: Option<[f64; 2]>,
    /// Keep these FEM mode numbers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ids: Option<Vec<u32>>,
    /// One modal damping ratio for every kept mode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<f64>,
    /// Damping ratio per FEM mode number, `[[mode, zeta], …]` (with `damping`: the
    /// others get that value).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub damping_table: Vec<(u32, f64)>,
    /// The subcase to read when the file has several.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subcase: Option<u32>,
    /// The superelement to read when the file has several (0: the residual structure).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub superelement: Option<u32>,
    /// The FEM's bulk data (`.bdf`, `.dat`, relative to this file): `GRID` positions and
    /// `CORD2R`/`CORD1R` systems, so a gridpoint with a `fem_grid` needs no
    /// `position_m`, and eigenvectors printed in a grid's output system (CD ≠ 0) are
    /// turned into the basic system first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk: Option<String>,
    /// Where the FEM's basic origin lies in the vehicle's structural frame, m (for
    /// positions from `bulk` and the CM from `base_from_gpwg`).
    #[serde(default, skip_serializing_if = "is_zero3")]
    pub origin_m: [f64; 3],
    /// An f06 with the grid point weight generator output (relative to this file): the
    /// base body's mass, CM and inertia when `[base]` is left out, converted to the
    /// vehicle's units and frame; with `[base]` given, a difference is a warning.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_from_gpwg: Option<String>,
    /// `PARAM,WTMASS` of the FEM run: the generator prints mass divided by it.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub gpwg_wtmass: f64,
}

/// The map file of `flexmc modes import`: a `[modal]` table and the gridpoints that
/// take FEM grids, as in a vehicle file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModalMap {
    /// Units, frame, normalization, selection and damping.
    pub modal: ModalRef,
    /// Gridpoints with their `fem_grid`.
    #[serde(default)]
    pub gridpoints: Vec<Gridpoint>,
}

/// A base body not given in the file (NaN mass: filled from the FEM or refused).
fn unset_base() -> BaseBody {
    BaseBody {
        mass_kg: f64::NAN,
        cm_m: [f64::NAN; 3],
        inertia_kg_m2: [[f64::NAN; 3]; 3],
    }
}

/// True for a `[base]` the file left out.
pub fn base_unset(b: &BaseBody) -> bool {
    b.mass_kg.is_nan()
        && b.cm_m.iter().all(|x| x.is_nan())
        && b.inertia_kg_m2.iter().flatten().all(|x| x.is_nan())
}

/// A position not given in the file (NaN: filled from the FEM deck or refused).
fn unset_position() -> [f64; 3] {
    [f64::NAN; 3]
}

/// True for a position the file left out.
pub fn position_unset(p: &[f64; 3]) -> bool {
    p.iter().all(|x| x.is_nan())
}

fn is_one(v: &f64) -> bool {
    *v == 1.0
}

fn is_zero3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| *x == 0.0)
}

fn same_axes() -> [String; 3] {
    ["x".into(), "y".into(), "z".into()]
}

fn mass_norm() -> String {
    "mass".into()
}

fn rigid_hz() -> f64 {
    0.1
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// The base (structure) body's rigid mass properties.
pub struct BaseBody {
    /// Mass of the base body (structure plus non-sloshing propellant), kg.
    pub mass_kg: f64,
    /// Base-body CM in the structural frame, m.
    pub cm_m: [f64; 3],
    /// Inertia tensor about the base body's own CM, kg m².
    pub inertia_kg_m2: [[f64; 3]; 3],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// A structural point with its mode shapes (Φ translation, Ψ rotation, 3 × p each).
pub struct Gridpoint {
    /// Gridpoint name.
    pub name: String,
    /// Location in the structural frame, m. With `[modal] bulk` and a `fem_grid` it may
    /// be left out: the deck's grid position gives it.
    #[serde(default = "unset_position")]
    pub position_m: [f64; 3],
    /// Translational mode-shape rows Φ: 3 rows (x, y, z) of p entries each.
    #[serde(default)]
    pub phi: Vec<Vec<f64>>,
    /// Rotational mode-shape rows Ψ: 3 rows of p entries each, rad per unit η.
    #[serde(default)]
    pub psi: Vec<Vec<f64>>,
    /// Optional lumped base-body mass at this gridpoint, kg. When the gridpoints carry
    /// the base body's mass distribution, flexmc checks the modes against eqs. (10)–(11)
    /// and evaluates μ by eq. (27).
    #[serde(default)]
    pub mass_kg: f64,
    /// Rotary inertia of that lumped mass about the gridpoint, kg m².
    #[serde(default)]
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// With `[beam]`: the beam station this point hangs on; Φ and Ψ come from that
    /// station, carried rigidly to `position_m` (Φ = Φ_s + Ψ_s × (r − r_s), Ψ = Ψ_s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub station: Option<String>,
    /// With `[modal]`: the FEM grid ID whose eigenvector rows this point takes
    /// (converted to flexmc's frame and units).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fem_grid: Option<u64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// An elastic mode with diagonal modal mass, stiffness and damping.
pub struct Mode {
    /// Mode name.
    pub name: String,
    /// Natural frequency, Hz.
    pub freq_hz: f64,
    /// Fraction of critical damping.
    pub damping: f64,
    /// Generalized (modal) mass; 1 for mass-normalized shapes.
    #[serde(default = "one")]
    pub gen_mass: f64,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// The elastic model as full p × p matrices instead of `[[modes]]`.
pub struct ElasticMatrices {
    /// Mode names, in coordinate order.
    pub names: Vec<String>,
    /// μ (p×p), row-major.
    pub mass: Vec<Vec<f64>>,
    /// K_b (p×p).
    pub stiffness: Vec<Vec<f64>>,
    /// D_b (p×p).
    pub damping: Vec<Vec<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
/// What an effector is.
pub enum EffectorKind {
    /// A gimballed nozzle: thrust along its axis.
    Nozzle,
    /// A movable aerosurface: an aerodynamic force per rad of deflection.
    Aerosurface,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
/// The kinematics of a multi-axis hinge.
pub enum Gimbal {
    /// A ring: rotation about the first hinge axis (the outer one, fixed in the
    /// base), then about the second as the ring carries it, then the third; each
    /// servo torques about its own ring axis and the hinge rates are the ring's angle
    /// rates.
    #[default]
    Ring,
    /// One rotation exp(θ^×) by the vector θ = Σ a_c δ_c.
    Exp,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// A gimballed nozzle or an aerosurface on one to three hinge axes.
pub struct Effector {
    /// Effector name.
    pub name: String,
    #[serde(rename = "type")]
    /// Nozzle or aerosurface.
    pub kind: EffectorKind,
    /// Gridpoint the hinge hangs on (its Φ, Ψ rows are the effector's Φ_G, Ψ_G).
    pub gridpoint: String,
    /// Hinge (gimbal pivot) location; defaults to the gridpoint's position.
    #[serde(default)]
    pub hinge_m: Option<[f64; 3]>,
    /// Unit hinge axes in body axes, one per actuated degree of freedom (a 2-axis
    /// nozzle: rock and tilt). Rotation about any other axis is locked.
    pub hinge_axes: Vec<[f64; 3]>,
    /// Names of the hinge axes (default "pitch"/"yaw" for 2 axes, "deflection" for 1).
    #[serde(default)]
    pub hinge_names: Vec<String>,
    /// How a hinge of two or three axes turns in the nonlinear model (default
    /// `ring`); one axis turns the same either way, and the linear model is the
    /// first-order model of both.
    #[serde(default)]
    pub gimbal: Option<Gimbal>,
    /// Mass of the moving part, kg.
    pub mass_kg: f64,
    /// Effector CM relative to the hinge, m (paper r_e).
    pub cm_offset_m: [f64; 3],
    /// Inertia about the effector's own CM, kg m².
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// Hinge stiffness per hinge axis, N m/rad.
    pub hinge_stiffness_n_m_rad: Vec<f64>,
    /// Hinge damping per hinge axis, N m s/rad.
    pub hinge_damping_n_m_s_rad: Vec<f64>,
    /// Nozzle: thrust magnitude R, N.
    #[serde(default)]
    pub thrust_n: Option<f64>,
    /// Nozzle: undeflected thrust direction u (unit vector, body axes).
    #[serde(default)]
    pub thrust_dir: Option<[f64; 3]>,
    /// Aerosurface: force on the vehicle per unit dynamic pressure per radian of
    /// deflection about each hinge axis (one 3-vector per hinge axis), m²/rad.
    #[serde(default)]
    pub effectiveness_m2_per_rad: Vec<[f64; 3]>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// A slosh mass: a spring-mass in the plane normal to the tank axis.
pub struct Slosh {
    /// Tank name.
    pub name: String,
    /// Tank centreline gridpoints; the slosh Φ_s is their average (equal force
    /// distribution, slides "Modeling Assumptions IV").
    pub gridpoints: Vec<String>,
    /// Unperturbed slosh-mass location in the structural frame, m.
    pub position_m: [f64; 3],
    /// Slosh mass, kg.
    pub mass_kg: f64,
    /// Inertia of the sloshing fluid (constant), kg m²; adds to J_T only.
    #[serde(default)]
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// Slosh natural frequency at this mass state and axial acceleration, Hz.
    pub freq_hz: f64,
    /// Slosh damping ratio.
    pub damping: f64,
    /// Mean thrust axis; the slosh mass moves in the plane normal to it.
    #[serde(default = "x_axis")]
    pub axis: [f64; 3],
}

fn x_axis() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
/// What a sensor measures.
pub enum SensorKind {
    /// Angular rate of the sensor's axes (eq. 51).
    RateGyro,
    /// Attitude of the sensor's axes (eq. 51).
    Attitude,
    /// Specific force at the sensor (eq. 53).
    Accelerometer,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// A sensor at a gridpoint.
pub struct Sensor {
    /// Sensor name.
    pub name: String,
    #[serde(rename = "type")]
    /// Rate gyro, attitude or accelerometer.
    pub kind: SensorKind,
    /// The gridpoint whose mode slopes it sees.
    pub gridpoint: String,
    /// Sensor location; defaults to the gridpoint's position.
    #[serde(default)]
    pub position_m: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// A flight condition: velocity, dynamic pressure, other axial force, aerodynamics.
pub struct FlightCondition {
    /// Condition name.
    pub name: String,
    /// Airspeed, m/s.
    pub velocity_m_s: f64,
    /// Dynamic pressure, Pa.
    pub dynamic_pressure_pa: f64,
    /// Air density, kg/m³: when given, the simulations' q̄ α channel uses the
    /// air-relative speed, ½ ρ |v_air|² (else the condition's q̄); the linear model
    /// and the aerodynamic forces keep `dynamic_pressure_pa`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density_kg_m3: Option<f64>,
    /// Axial force not produced by the effectors (fixed engines' thrust minus drag),
    /// N along +x. With the effector thrusts it sets the thrust acceleration a_B.
    #[serde(default)]
    pub axial_force_other_n: f64,
    #[serde(default)]
    /// Rigid-body aerodynamics (none: a vacuum condition).
    pub aero: Option<Aero>,
}

/// Rigid-body aerodynamics (paper eq. 36): the classical scalar form, the full
/// matrix form, or both (summed).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Aero {
    /// Normal-force slope C_Nα, 1/rad (pitch plane).
    #[serde(default)]
    pub cn_alpha: Option<f64>,
    /// Side-force slope C_Yβ magnitude, 1/rad (yaw plane); defaults to C_Nα.
    #[serde(default)]
    pub cy_beta: Option<f64>,
    #[serde(default)]
    /// Reference area, m².
    pub ref_area_m2: Option<f64>,
    /// Centre of pressure in the structural frame, m.
    #[serde(default)]
    pub cp_m: Option<[f64; 3]>,
    /// Point about which the matrix-form moments are given (structural frame).
    #[serde(default)]
    pub moment_ref_m: Option<[f64; 3]>,
    /// f = −(K_tr θ + C_tv v_T + C_tω ω), τ = −(K_rr θ + C_rv v_T + C_rω ω).
    #[serde(default)]
    pub k_tr: Option<[[f64; 3]; 3]>,
    #[serde(default)]
    /// C_tv, N/(m/s).
    pub c_tv: Option<[[f64; 3]; 3]>,
    #[serde(default)]
    /// C_tω, N/(rad/s).
    pub c_tw: Option<[[f64; 3]; 3]>,
    #[serde(default)]
    /// K_rr, N m/rad.
    pub k_rr: Option<[[f64; 3]; 3]>,
    #[serde(default)]
    /// C_rv, N m/(m/s).
    pub c_rv: Option<[[f64; 3]; 3]>,
    #[serde(default)]
    /// C_rω, N m/(rad/s).
    pub c_rw: Option<[[f64; 3]; 3]>,
}

// Definition paths (`crate::schema::path`) address these records by the names the
// file uses.
use crate::schema::path::{opaque_nodes, record_node};
opaque_nodes!(Fidelity, EffectorKind, SensorKind, Gimbal);
record_node!(VehicleFile {
    "name" => name, "description" => description, "base" => base,
    "gridpoints" => gridpoints, "modes" => modes, "elastic_matrices" => elastic_matrices,
    "effectors" => effectors, "slosh" => slosh, "sensors" => sensors,
    "conditions" => conditions, "control" => control, "beam" => beam, "modal" => modal,
    "model" => model,
});
record_node!(ModelSettings { "fidelity" => fidelity });
record_node!(BeamRef {
    "file" => file, "modes" => modes, "modes_per_kind" => modes_per_kind, "damping" => damping,
});
record_node!(ModesPerKind {
    "axial" => axial, "bend_yaw" => bend_yaw, "bend_pitch" => bend_pitch, "torsion" => torsion,
});
record_node!(ModalRef {
    "file" => file, "gen_mass_file" => gen_mass_file, "length_unit" => length_unit,
    "mass_unit" => mass_unit, "axes" => axes, "normalization" => normalization,
    "keep_gen_mass" => keep_gen_mass, "rigid_below_hz" => rigid_below_hz, "count" => count,
    "band_hz" => band_hz, "ids" => ids, "damping" => damping,
    "damping_table" => damping_table, "subcase" => subcase,
});
record_node!(BaseBody { "mass_kg" => mass_kg, "cm_m" => cm_m, "inertia_kg_m2" => inertia_kg_m2 });
record_node!(Gridpoint {
    "name" => name, "position_m" => position_m, "phi" => phi, "psi" => psi,
    "mass_kg" => mass_kg, "inertia_kg_m2" => inertia_kg_m2, "station" => station,
    "fem_grid" => fem_grid,
});
record_node!(Mode { "name" => name, "freq_hz" => freq_hz, "damping" => damping, "gen_mass" => gen_mass });
record_node!(ElasticMatrices {
    "names" => names, "mass" => mass, "stiffness" => stiffness, "damping" => damping,
});
record_node!(Effector {
    "name" => name, "type" => kind, "gridpoint" => gridpoint, "hinge_m" => hinge_m,
    "hinge_axes" => hinge_axes, "hinge_names" => hinge_names, "gimbal" => gimbal,
    "mass_kg" => mass_kg,
    "cm_offset_m" => cm_offset_m, "inertia_kg_m2" => inertia_kg_m2,
    "hinge_stiffness_n_m_rad" => hinge_stiffness_n_m_rad,
    "hinge_damping_n_m_s_rad" => hinge_damping_n_m_s_rad, "thrust_n" => thrust_n,
    "thrust_dir" => thrust_dir, "effectiveness_m2_per_rad" => effectiveness_m2_per_rad,
});
record_node!(Slosh {
    "name" => name, "gridpoints" => gridpoints, "position_m" => position_m,
    "mass_kg" => mass_kg, "inertia_kg_m2" => inertia_kg_m2, "freq_hz" => freq_hz,
    "damping" => damping, "axis" => axis,
});
record_node!(Sensor { "name" => name, "type" => kind, "gridpoint" => gridpoint, "position_m" => position_m });
record_node!(FlightCondition {
    "name" => name, "velocity_m_s" => velocity_m_s, "dynamic_pressure_pa" => dynamic_pressure_pa,
    "density_kg_m3" => density_kg_m3,
    "axial_force_other_n" => axial_force_other_n, "aero" => aero,
});
record_node!(Aero {
    "cn_alpha" => cn_alpha, "cy_beta" => cy_beta, "ref_area_m2" => ref_area_m2,
    "cp_m" => cp_m, "moment_ref_m" => moment_ref_m, "k_tr" => k_tr, "c_tv" => c_tv,
    "c_tw" => c_tw, "k_rr" => k_rr, "c_rv" => c_rv, "c_rw" => c_rw,
});
