//! Vehicle definitions: the file schema, loading with precise error messages,
//! validation, and the derived CM-relative quantities of the paper (eqs. 10, 14–18,
//! 25, 27).

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

pub use crate::schema::vehicle::*;
use nalgebra::{DMatrix, Matrix3, Vector3};

use crate::linalg::skew;

/// Errors from reading or validating a vehicle file (the error every input shares):
/// every variant names the file, and the field path where one is known.
pub use crate::schema::InputError as VehicleError;
pub use crate::schema::{parse_toml_as, FieldError};

/// A validated vehicle with every quantity re-expressed about the integrated CM.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Where the definition came from (for messages).
    pub source: String,
    pub def: VehicleFile,
    /// Total mass m_T, kg.
    pub m_total: f64,
    /// Integrated CM in the structural frame (eq. 10), m.
    pub cm_struct: Vector3<f64>,
    /// J_T about the integrated CM (base, slosh and effector inertias with
    /// parallel-axis terms), kg m².
    pub j_total: Matrix3<f64>,
    /// Base-body CM relative to the integrated CM (r_v).
    pub r_v: Vector3<f64>,
    pub mode_names: Vec<String>,
    /// Generalized mass μ (p×p) of the integrated-vehicle modes.
    pub mu: DMatrix<f64>,
    pub k_b: DMatrix<f64>,
    pub d_b: DMatrix<f64>,
    /// The effector and slosh part of eq. (27); μ − μ_attached is the base body's
    /// share and must stay positive semi-definite.
    pub mu_attached: DMatrix<f64>,
    /// μ evaluated by eq. (27) when the gridpoints carry the base body's masses.
    pub mu_eq27: Option<DMatrix<f64>>,
    pub effectors: Vec<EffectorModel>,
    pub slosh: Vec<SloshModel>,
    pub sensors: Vec<SensorModel>,
    /// Departures from the paper's assumptions that are tolerated but worth knowing.
    pub warnings: Vec<String>,
}

#[derive(Debug, Clone)]
pub enum EffectorForce {
    /// Thrust R along u (eqs. 32–34).
    Nozzle { thrust_n: f64, dir: Vector3<f64> },
    /// Force per unit dynamic pressure per rad about each hinge axis (columns).
    Aerosurface { effectiveness: DMatrix<f64> },
}

#[derive(Debug, Clone)]
pub struct EffectorModel {
    pub name: String,
    /// Gimbal pivot relative to the integrated CM (r_G).
    pub r_g: Vector3<f64>,
    /// Effector CM relative to the pivot (r_e).
    pub r_e: Vector3<f64>,
    pub mass: f64,
    /// Inertia about the effector's own CM.
    pub j_cm: Matrix3<f64>,
    /// Inertia about the hinge: J_cm − m r_e^× r_e^× (the J_e of eqs. 17, 23, 47).
    pub j_hinge: Matrix3<f64>,
    /// Hinge axes as columns (3×k).
    pub axes: DMatrix<f64>,
    pub hinge_names: Vec<String>,
    pub k_hinge: Vec<f64>,
    pub d_hinge: Vec<f64>,
    pub phi_g: DMatrix<f64>,
    pub psi_g: DMatrix<f64>,
    /// Γ = Φ_G − r_e^× Ψ_G (eq. 25): modal displacement of the effector CM.
    pub gamma: DMatrix<f64>,
    pub force: EffectorForce,
}

#[derive(Debug, Clone)]
pub struct SloshModel {
    pub name: String,
    pub r_s: Vector3<f64>,
    pub mass: f64,
    pub j: Matrix3<f64>,
    pub omega_rad_s: f64,
    pub zeta: f64,
    /// Orthonormal basis (3×2) of the plane normal to the thrust axis.
    pub basis: DMatrix<f64>,
    pub basis_names: [String; 2],
    pub phi_s: DMatrix<f64>,
}

#[derive(Debug, Clone)]
pub struct SensorModel {
    pub name: String,
    pub kind: SensorKind,
    /// Location relative to the integrated CM (r_y).
    pub r_y: Vector3<f64>,
    pub phi_y: DMatrix<f64>,
    pub psi_y: DMatrix<f64>,
}

/// Reads a vehicle file (TOML, or JSON when the name ends in `.json`).
pub fn load(path: impl AsRef<Path>) -> Result<Vehicle, VehicleError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| VehicleError::Io {
        path: name.clone(),
        source,
    })?;
    let mut def = if path.extension().and_then(|e| e.to_str()) == Some("json") {
        parse_json(&text, &name)?
    } else {
        parse_toml(&text, &name)?
    };
    expand_beam(&mut def, path)?;
    Vehicle::new(def, name)
}

/// Resolves `[beam]`: solves the beam, writes its modes into `modes` and the shape
/// rows of every gridpoint that names a station; afterwards the file is an ordinary
/// vehicle definition (so dispersions address `modes[*].freq_hz` as usual).
pub fn expand_beam(def: &mut VehicleFile, path: &Path) -> Result<(), VehicleError> {
    let Some(b) = def.beam.take() else {
        return Ok(());
    };
    let name = path.display().to_string();
    let inv = |field: String, reason: String| {
        VehicleError::Invalid(crate::schema::FieldError {
            path: name.clone(),
            field,
            reason,
        })
    };
    if !def.modes.is_empty() || def.elastic_matrices.is_some() {
        return Err(inv(
            "beam".into(),
            "give either [beam] or [[modes]] / [elastic_matrices], not both".into(),
        ));
    }
    if !(b.damping.is_finite() && b.damping >= 0.0) {
        return Err(inv(
            "beam.damping".into(),
            format!("must be finite and non-negative, got {}", b.damping),
        ));
    }
    let bp = path.parent().unwrap_or(Path::new(".")).join(&b.file);
    // Solve one mode more than kept, when there is one, to see whether the cut splits
    // a degenerate (pitch/yaw) pair: that would make an axisymmetric vehicle lopsided.
    let mut bm =
        super::beam::load(&bp, b.modes + 1).or_else(|_| super::beam::load(&bp, b.modes))?;
    if bm.modes.len() > b.modes {
        let (last, next) = (&bm.modes[b.modes - 1], &bm.modes[b.modes]);
        if b.modes > 0 && (last.freq_hz - next.freq_hz).abs() <= 1e-9 * next.freq_hz {
            return Err(inv(
                "beam.modes".into(),
                format!(
                    "keeping {} modes splits the degenerate pair '{}' / '{}' at {:.6} Hz; keep {} or {}",
                    b.modes,
                    last.name,
                    next.name,
                    next.freq_hz,
                    b.modes - 1,
                    b.modes + 1
                ),
            ));
        }
        bm.modes.truncate(b.modes);
    }
    def.modes = bm
        .modes
        .iter()
        .map(|m| crate::schema::vehicle::Mode {
            name: m.name.clone(),
            freq_hz: m.freq_hz,
            damping: b.damping,
            gen_mass: 1.0,
        })
        .collect();
    for (i, g) in def.gridpoints.iter_mut().enumerate() {
        let Some(st) = g.station.take() else {
            if g.phi.is_empty() && g.psi.is_empty() {
                return Err(inv(
                    format!("gridpoints[{}].station", g.name),
                    "with [beam], a gridpoint needs a station (or explicit phi and psi)".into(),
                ));
            }
            continue;
        };
        let Some(k) = bm.station_names.iter().position(|n| *n == st) else {
            return Err(inv(
                format!("gridpoints[{i}].station"),
                format!(
                    "unknown beam station '{st}' in {} (stations: {})",
                    bp.display(),
                    bm.station_names.join(", ")
                ),
            ));
        };
        if !g.phi.is_empty() || !g.psi.is_empty() {
            return Err(inv(
                format!("gridpoints[{}]", g.name),
                "give a station or phi/psi rows, not both".into(),
            ));
        }
        let r = [
            g.position_m[0] - bm.x_m[k],
            g.position_m[1],
            g.position_m[2],
        ];
        let (mut phi, mut psi) = (vec![Vec::new(); 3], vec![Vec::new(); 3]);
        for m in &bm.modes {
            let (f, p) = (m.phi.column(k), m.psi.column(k));
            let cross = [
                p[1] * r[2] - p[2] * r[1],
                p[2] * r[0] - p[0] * r[2],
                p[0] * r[1] - p[1] * r[0],
            ];
            for d in 0..3 {
                phi[d].push(f[d] + cross[d]);
                psi[d].push(p[d]);
            }
        }
        g.phi = phi;
        g.psi = psi;
    }
    Ok(())
}

/// Parses a vehicle file's TOML text; errors carry the line, column and field path.
pub fn parse_toml(text: &str, name: &str) -> Result<VehicleFile, VehicleError> {
    parse_toml_as(text, name)
}

/// Parses a vehicle file's JSON text; errors carry the line, column and field path.
pub fn parse_json(text: &str, name: &str) -> Result<VehicleFile, VehicleError> {
    crate::schema::parse_json_as(text, name)
}

fn m3(a: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| a[i][j])
}

/// The validation context of a vehicle file (errors name the file and the field),
/// with the checks only vehicles need.
type Check<'a> = crate::schema::Ctx<'a, VehicleError>;

impl Check<'_> {
    /// Inertia tensor: symmetric and positive definite (or semi-definite where a point
    /// mass is allowed), and physically realizable (triangle inequality).
    fn inertia(
        &self,
        field: &str,
        a: &[[f64; 3]; 3],
        allow_zero: bool,
    ) -> Result<Matrix3<f64>, VehicleError> {
        self.inertia_opt(field, a, allow_zero, true)
    }
    /// `physical = false` skips the triangle inequality (finite-element lumped rotary
    /// inertias of beam slices are modelling quantities, not bodies).
    fn inertia_opt(
        &self,
        field: &str,
        a: &[[f64; 3]; 3],
        allow_zero: bool,
        physical: bool,
    ) -> Result<Matrix3<f64>, VehicleError> {
        for (i, row) in a.iter().enumerate() {
            for (j, x) in row.iter().enumerate() {
                self.finite(&format!("{field}[{i}][{j}]"), *x)?;
            }
        }
        let j = m3(a);
        let scale = j.abs().max().max(1e-300);
        if (j - j.transpose()).abs().max() > 1e-9 * scale {
            return Err(self.err(field, "inertia tensor must be symmetric"));
        }
        if allow_zero && j.abs().max() == 0.0 {
            return Ok(j);
        }
        let eig = j.symmetric_eigen().eigenvalues;
        let (lo, hi) = (eig.min(), eig.max());
        let tol = 1e-12 * hi.abs();
        if lo < -tol || (!allow_zero && lo <= tol) {
            return Err(self.err(
                field,
                format!(
                    "inertia tensor must be positive definite; principal moments are {:.6e}, {:.6e}, {:.6e}",
                    eig[0], eig[1], eig[2]
                ),
            ));
        }
        let s = eig.sum();
        for k in 0..3 {
            if !physical {
                break;
            }
            if eig[k] > s - eig[k] + 1e-9 * s {
                return Err(self.err(
                    field,
                    format!(
                        "principal moments {:.6e}, {:.6e}, {:.6e} violate the triangle inequality (no real body has them)",
                        eig[0], eig[1], eig[2]
                    ),
                ));
            }
        }
        Ok(j)
    }
    fn unique<'n>(
        &self,
        field: &str,
        names: impl Iterator<Item = &'n String>,
    ) -> Result<(), VehicleError> {
        let mut seen = HashSet::new();
        for (i, n) in names.enumerate() {
            if n.trim().is_empty() {
                return Err(self.err(format!("{field}[{i}].name"), "name must not be empty"));
            }
            if !seen.insert(n.as_str()) {
                return Err(self.err(
                    format!("{field}[{i}].name"),
                    format!("duplicate name '{n}'"),
                ));
            }
        }
        Ok(())
    }
    fn square(&self, field: &str, m: &[Vec<f64>], p: usize) -> Result<DMatrix<f64>, VehicleError> {
        if m.len() != p {
            return Err(self.err(field, format!("must have {p} rows, has {}", m.len())));
        }
        let mut out = DMatrix::zeros(p, p);
        for (i, row) in m.iter().enumerate() {
            if row.len() != p {
                return Err(self.err(
                    format!("{field}[{i}]"),
                    format!("must have {p} entries, has {}", row.len()),
                ));
            }
            for (j, x) in row.iter().enumerate() {
                out[(i, j)] = self.finite(&format!("{field}[{i}][{j}]"), *x)?;
            }
        }
        Ok(out)
    }
}

/// Two unit vectors spanning the plane normal to `axis`, right-handed with it.
/// For the body x axis they are body y and z.
fn plane_basis(axis: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = axis.normalize();
    let trial = if a.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = (trial - a * a.dot(&trial)).normalize();
    let e2 = a.cross(&e1);
    (e1, e2)
}

struct Shapes {
    pos: Vector3<f64>,
    phi: DMatrix<f64>,
    psi: DMatrix<f64>,
    mass: f64,
    inertia: Matrix3<f64>,
}

/// The elastic model (modes or matrices): names, generalized mass μ, stiffness and
/// damping.
fn elastic_model(
    c: &Check,
    def: &VehicleFile,
) -> Result<(Vec<String>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>), VehicleError> {
    if !def.modes.is_empty() && def.elastic_matrices.is_some() {
        return Err(c.err(
            "elastic_matrices",
            "give either [[modes]] or [elastic_matrices], not both",
        ));
    }
    Ok(if let Some(em) = &def.elastic_matrices {
        let p = em.names.len();
        c.unique("elastic_matrices.names", em.names.iter())?;
        let mu = c.square("elastic_matrices.mass", &em.mass, p)?;
        let k = c.square("elastic_matrices.stiffness", &em.stiffness, p)?;
        let d = c.square("elastic_matrices.damping", &em.damping, p)?;
        if p > 0 {
            let sym = (&mu - mu.transpose()).abs().max();
            if sym > 1e-9 * mu.abs().max() {
                return Err(c.err(
                    "elastic_matrices.mass",
                    "generalized mass must be symmetric",
                ));
            }
            if mu.clone().cholesky().is_none() {
                return Err(c.err(
                    "elastic_matrices.mass",
                    "generalized mass must be positive definite",
                ));
            }
        }
        (em.names.clone(), mu, k, d)
    } else {
        c.unique("modes", def.modes.iter().map(|m| &m.name))?;
        let p = def.modes.len();
        let mut mu = DMatrix::zeros(p, p);
        let mut k = DMatrix::zeros(p, p);
        let mut d = DMatrix::zeros(p, p);
        for (i, m) in def.modes.iter().enumerate() {
            let f = format!("modes[{}]", m.name);
            let w = 2.0 * std::f64::consts::PI * c.positive(&format!("{f}.freq_hz"), m.freq_hz)?;
            let z = c.non_negative(&format!("{f}.damping"), m.damping)?;
            let g = c.positive(&format!("{f}.gen_mass"), m.gen_mass)?;
            mu[(i, i)] = g;
            k[(i, i)] = g * w * w;
            d[(i, i)] = 2.0 * z * w * g;
        }
        (def.modes.iter().map(|m| m.name.clone()).collect(), mu, k, d)
    })
}

/// Every gridpoint's position, mode shapes (3 × p) and lumped mass, by name.
fn gridpoint_shapes<'d>(
    c: &Check,
    def: &'d VehicleFile,
    p: usize,
) -> Result<BTreeMap<&'d str, Shapes>, VehicleError> {
    c.unique("gridpoints", def.gridpoints.iter().map(|g| &g.name))?;
    let mut grid: BTreeMap<&str, Shapes> = BTreeMap::new();
    for g in &def.gridpoints {
        let f = format!("gridpoints[{}]", g.name);
        let pos = c.vec3(&format!("{f}.position_m"), &g.position_m)?;
        let rows = |key: &str, m: &Vec<Vec<f64>>| -> Result<DMatrix<f64>, VehicleError> {
            if p == 0 && m.is_empty() {
                return Ok(DMatrix::zeros(3, 0));
            }
            if m.len() != 3 {
                return Err(c.err(
                    format!("{f}.{key}"),
                    format!(
                        "must have 3 rows (x, y, z) of {p} mode entries, has {} rows",
                        m.len()
                    ),
                ));
            }
            let mut out = DMatrix::zeros(3, p);
            for (i, row) in m.iter().enumerate() {
                if row.len() != p {
                    return Err(c.err(
                        format!("{f}.{key}[{i}]"),
                        format!(
                            "mode-shape row must have {p} entries (one per mode), has {}",
                            row.len()
                        ),
                    ));
                }
                for (j, x) in row.iter().enumerate() {
                    out[(i, j)] = c.finite(&format!("{f}.{key}[{i}][{j}]"), *x)?;
                }
            }
            Ok(out)
        };
        let phi = rows("phi", &g.phi)?;
        let psi = rows("psi", &g.psi)?;
        let mass = c.non_negative(&format!("{f}.mass_kg"), g.mass_kg)?;
        let inertia =
            c.inertia_opt(&format!("{f}.inertia_kg_m2"), &g.inertia_kg_m2, true, false)?;
        grid.insert(
            g.name.as_str(),
            Shapes {
                pos,
                phi,
                psi,
                mass,
                inertia,
            },
        );
    }
    Ok(grid)
}

/// A gridpoint by name, or an error listing the known ones.
fn gridpoint<'g>(
    c: &Check,
    grid: &'g BTreeMap<&str, Shapes>,
    field: String,
    name: &str,
) -> Result<&'g Shapes, VehicleError> {
    grid.get(name).ok_or_else(|| {
        let known: Vec<&str> = grid.keys().copied().collect();
        c.err(
            field,
            format!("unknown gridpoint '{name}' (known: {})", known.join(", ")),
        )
    })
}

/// An effector's mass properties in the structural frame, before the integrated CM is
/// known.
struct EffRaw {
    hinge: Vector3<f64>,
    r_e: Vector3<f64>,
    m: f64,
    j_cm: Matrix3<f64>,
}

fn raw_effectors(
    c: &Check,
    def: &VehicleFile,
    grid: &BTreeMap<&str, Shapes>,
) -> Result<Vec<EffRaw>, VehicleError> {
    c.unique("effectors", def.effectors.iter().map(|e| &e.name))?;
    let mut eff_raw = Vec::new();
    for e in &def.effectors {
        let f = format!("effectors[{}]", e.name);
        let g = gridpoint(c, grid, format!("{f}.gridpoint"), &e.gridpoint)?;
        let hinge = match &e.hinge_m {
            Some(h) => c.vec3(&format!("{f}.hinge_m"), h)?,
            None => g.pos,
        };
        let m = c.non_negative(&format!("{f}.mass_kg"), e.mass_kg)?;
        let r_e = c.vec3(&format!("{f}.cm_offset_m"), &e.cm_offset_m)?;
        let j_cm = c.inertia(&format!("{f}.inertia_kg_m2"), &e.inertia_kg_m2, true)?;
        eff_raw.push(EffRaw {
            hinge,
            r_e,
            m,
            j_cm,
        });
    }
    Ok(eff_raw)
}

/// Each tank's (position, mass, inertia) in the structural frame.
#[allow(clippy::type_complexity)]
fn raw_slosh(
    c: &Check,
    def: &VehicleFile,
) -> Result<Vec<(Vector3<f64>, f64, Matrix3<f64>)>, VehicleError> {
    c.unique("slosh", def.slosh.iter().map(|s| &s.name))?;
    let mut slosh_raw = Vec::new();
    for s in &def.slosh {
        let f = format!("slosh[{}]", s.name);
        let pos = c.vec3(&format!("{f}.position_m"), &s.position_m)?;
        let m = c.positive(&format!("{f}.mass_kg"), s.mass_kg)?;
        let j = c.inertia(&format!("{f}.inertia_kg_m2"), &s.inertia_kg_m2, true)?;
        slosh_raw.push((pos, m, j));
    }
    Ok(slosh_raw)
}

/// m (|r|² I − r rᵀ): the parallel-axis term of a mass m at r.
fn parallel_axis(m: f64, r: &Vector3<f64>) -> Matrix3<f64> {
    m * (Matrix3::identity() * r.dot(r) - r * r.transpose())
}

/// The validated effectors about the integrated CM `cm`: hinges, forces, Γ (eq. 25);
/// adds each effector's inertia to `j_t` and its eq. (27) term to `mu_att`.
#[allow(clippy::too_many_arguments)]
fn effector_models(
    c: &Check,
    def: &VehicleFile,
    eff_raw: &[EffRaw],
    grid: &BTreeMap<&str, Shapes>,
    cm: Vector3<f64>,
    m_t: f64,
    j_t: &mut Matrix3<f64>,
    mu_att: &mut DMatrix<f64>,
    warnings: &mut Vec<String>,
) -> Result<Vec<EffectorModel>, VehicleError> {
    let mut effectors = Vec::new();
    for (e, raw) in def.effectors.iter().zip(eff_raw) {
        let f = format!("effectors[{}]", e.name);
        let r_g = raw.hinge - cm;
        *j_t += raw.j_cm + parallel_axis(raw.m, &(r_g + raw.r_e));
        let k = e.hinge_axes.len();
        if k == 0 || k > 3 {
            return Err(c.err(
                format!("{f}.hinge_axes"),
                format!("needs 1 to 3 hinge axes, has {k}"),
            ));
        }
        let mut axes = DMatrix::zeros(3, k);
        for (i, a) in e.hinge_axes.iter().enumerate() {
            let u = c.unit(&format!("{f}.hinge_axes[{i}]"), a)?;
            axes.set_column(i, &u);
        }
        let gram = axes.transpose() * &axes - DMatrix::identity(k, k);
        if gram.abs().max() > 1e-6 {
            return Err(c.err(
                format!("{f}.hinge_axes"),
                "hinge axes must be mutually orthogonal",
            ));
        }
        let hinge_names = if e.hinge_names.is_empty() {
            match k {
                1 => vec!["deflection".to_string()],
                2 => vec!["pitch".to_string(), "yaw".to_string()],
                _ => vec!["a1".into(), "a2".into(), "a3".into()],
            }
        } else if e.hinge_names.len() == k {
            c.unique(&format!("{f}.hinge_names"), e.hinge_names.iter())?;
            e.hinge_names.clone()
        } else {
            return Err(c.err(
                format!("{f}.hinge_names"),
                format!(
                    "needs one name per hinge axis ({k}), has {}",
                    e.hinge_names.len()
                ),
            ));
        };
        let per_axis = |key: &str, v: &Vec<f64>| -> Result<Vec<f64>, VehicleError> {
            if v.len() != k {
                return Err(c.err(
                    format!("{f}.{key}"),
                    format!("needs one value per hinge axis ({k}), has {}", v.len()),
                ));
            }
            v.iter()
                .enumerate()
                .map(|(i, x)| c.non_negative(&format!("{f}.{key}[{i}]"), *x))
                .collect()
        };
        let k_hinge = per_axis("hinge_stiffness_n_m_rad", &e.hinge_stiffness_n_m_rad)?;
        let d_hinge = per_axis("hinge_damping_n_m_s_rad", &e.hinge_damping_n_m_s_rad)?;
        let j_hinge = raw.j_cm - raw.m * skew(&raw.r_e) * skew(&raw.r_e);
        // Each hinge axis must carry inertia, else E is singular.
        for i in 0..k {
            let a = Vector3::new(axes[(0, i)], axes[(1, i)], axes[(2, i)]);
            if a.dot(&(j_hinge * a)) <= 0.0 {
                return Err(c.err(
                    format!("{f}.inertia_kg_m2"),
                    format!("effector has no inertia about hinge axis '{}' (mass and inertia both zero about it)", hinge_names[i]),
                ));
            }
        }
        let force = match e.kind {
            EffectorKind::Nozzle => {
                if !e.effectiveness_m2_per_rad.is_empty() {
                    return Err(c.err(
                        format!("{f}.effectiveness_m2_per_rad"),
                        "a nozzle has thrust, not an aerosurface effectiveness",
                    ));
                }
                let thrust = e
                    .thrust_n
                    .ok_or_else(|| c.err(format!("{f}.thrust_n"), "a nozzle needs thrust_n"))?;
                let thrust = c.non_negative(&format!("{f}.thrust_n"), thrust)?;
                let dir = e
                    .thrust_dir
                    .ok_or_else(|| c.err(format!("{f}.thrust_dir"), "a nozzle needs thrust_dir"))?;
                let dir = c.unit(&format!("{f}.thrust_dir"), &dir)?;
                EffectorForce::Nozzle {
                    thrust_n: thrust,
                    dir,
                }
            }
            EffectorKind::Aerosurface => {
                if e.thrust_n.is_some() || e.thrust_dir.is_some() {
                    return Err(c.err(
                        format!("{f}.thrust_n"),
                        "an aerosurface has an effectiveness, not thrust",
                    ));
                }
                if e.effectiveness_m2_per_rad.len() != k {
                    return Err(c.err(
                        format!("{f}.effectiveness_m2_per_rad"),
                        format!(
                            "needs one 3-vector per hinge axis ({k}), has {}",
                            e.effectiveness_m2_per_rad.len()
                        ),
                    ));
                }
                let mut eff = DMatrix::zeros(3, k);
                for (i, v) in e.effectiveness_m2_per_rad.iter().enumerate() {
                    let col = c.vec3(&format!("{f}.effectiveness_m2_per_rad[{i}]"), v)?;
                    eff.set_column(i, &col);
                }
                EffectorForce::Aerosurface { effectiveness: eff }
            }
        };
        let g = gridpoint(c, grid, format!("{f}.gridpoint"), &e.gridpoint)?;
        let gamma = &g.phi - crate::linalg::dyn3(&skew(&raw.r_e)) * &g.psi;
        // Eq. (27) effector term Γᵀ m Φ_G − Γᵀ m r_e^× Ψ_G = m ΓᵀΓ, plus the
        // rotary inertia about the CM, Ψᵀ J_cm Ψ.
        *mu_att += raw.m * gamma.transpose() * &gamma
            + g.psi.transpose() * crate::linalg::dyn3(&raw.j_cm) * &g.psi;
        if raw.m > 0.05 * m_t {
            warnings.push(format!(
                "{f}: effector mass is {:.1} % of the vehicle; the paper assumes effector masses small",
                100.0 * raw.m / m_t
            ));
        }
        effectors.push(EffectorModel {
            name: e.name.clone(),
            r_g,
            r_e: raw.r_e,
            mass: raw.m,
            j_cm: raw.j_cm,
            j_hinge,
            axes,
            hinge_names,
            k_hinge,
            d_hinge,
            phi_g: g.phi.clone(),
            psi_g: g.psi.clone(),
            gamma,
            force,
        });
    }
    Ok(effectors)
}

/// The validated slosh masses about the integrated CM; adds each tank's inertia to
/// `j_t` and its eq. (27) term to `mu_att`.
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn slosh_models(
    c: &Check,
    def: &VehicleFile,
    slosh_raw: &[(Vector3<f64>, f64, Matrix3<f64>)],
    grid: &BTreeMap<&str, Shapes>,
    cm: Vector3<f64>,
    p: usize,
    j_t: &mut Matrix3<f64>,
    mu_att: &mut DMatrix<f64>,
) -> Result<Vec<SloshModel>, VehicleError> {
    let mut slosh = Vec::new();
    for (s, (pos, m, j)) in def.slosh.iter().zip(slosh_raw) {
        let f = format!("slosh[{}]", s.name);
        let r_s = pos - cm;
        *j_t += j + parallel_axis(*m, &r_s);
        let w = 2.0 * std::f64::consts::PI * c.positive(&format!("{f}.freq_hz"), s.freq_hz)?;
        let zeta = c.non_negative(&format!("{f}.damping"), s.damping)?;
        let axis = c.unit(&format!("{f}.axis"), &s.axis)?;
        if s.gridpoints.is_empty() {
            return Err(c.err(
                format!("{f}.gridpoints"),
                "a tank needs at least one centreline gridpoint",
            ));
        }
        let mut phi_s = DMatrix::zeros(3, p);
        for (i, gname) in s.gridpoints.iter().enumerate() {
            phi_s += &gridpoint(c, grid, format!("{f}.gridpoints[{i}]"), gname)?.phi;
        }
        phi_s /= s.gridpoints.len() as f64;
        let (e1, e2) = plane_basis(&axis);
        let mut basis = DMatrix::zeros(3, 2);
        basis.set_column(0, &e1);
        basis.set_column(1, &e2);
        let basis_names = if (axis - Vector3::x()).norm() < 1e-12 {
            ["y".to_string(), "z".to_string()]
        } else {
            ["a".to_string(), "b".to_string()]
        };
        *mu_att += *m * phi_s.transpose() * &phi_s;
        slosh.push(SloshModel {
            name: s.name.clone(),
            r_s,
            mass: *m,
            j: *j,
            omega_rad_s: w,
            zeta,
            basis,
            basis_names,
            phi_s,
        });
    }
    Ok(slosh)
}

/// The sensors about the integrated CM.
fn sensor_models(
    c: &Check,
    def: &VehicleFile,
    grid: &BTreeMap<&str, Shapes>,
    cm: Vector3<f64>,
) -> Result<Vec<SensorModel>, VehicleError> {
    c.unique("sensors", def.sensors.iter().map(|s| &s.name))?;
    let mut sensors = Vec::new();
    for s in &def.sensors {
        let f = format!("sensors[{}]", s.name);
        let g = gridpoint(c, grid, format!("{f}.gridpoint"), &s.gridpoint)?;
        let pos = match &s.position_m {
            Some(pm) => c.vec3(&format!("{f}.position_m"), pm)?,
            None => g.pos,
        };
        sensors.push(SensorModel {
            name: s.name.clone(),
            kind: s.kind,
            r_y: pos - cm,
            phi_y: g.phi.clone(),
            psi_y: g.psi.clone(),
        });
    }
    Ok(sensors)
}

/// Flight conditions: checked at load, so a bad file fails there, not at assembly.
fn check_conditions(c: &Check, def: &VehicleFile) -> Result<(), VehicleError> {
    if def.conditions.is_empty() {
        return Err(c.err("conditions", "at least one flight condition is required"));
    }
    c.unique("conditions", def.conditions.iter().map(|k| &k.name))?;
    for k in &def.conditions {
        let f = format!("conditions[{}]", k.name);
        c.positive(&format!("{f}.velocity_m_s"), k.velocity_m_s)?;
        c.non_negative(&format!("{f}.dynamic_pressure_pa"), k.dynamic_pressure_pa)?;
        c.finite(&format!("{f}.axial_force_other_n"), k.axial_force_other_n)?;
        if let Some(a) = &k.aero {
            check_aero(&c, &f, a)?;
        }
    }
    Ok(())
}

/// With the base body's mass distribution on the gridpoints, the modes checked against
/// the paper's assumptions — B at the CM (10), no linear or angular momentum in
/// vibration (11), μ equal to eq. (27) — as warnings; returns μ by eq. (27) when the
/// gridpoints carry mass and there are modes.
#[allow(clippy::too_many_arguments)]
fn check_modes(
    grid: &BTreeMap<&str, Shapes>,
    effectors: &[EffectorModel],
    slosh: &[SloshModel],
    (m_v, cm_v): (f64, Vector3<f64>),
    (m_t, cm, j_t): (f64, Vector3<f64>, Matrix3<f64>),
    mode_names: &[String],
    (mu, mu_att): (&DMatrix<f64>, &DMatrix<f64>),
    warnings: &mut Vec<String>,
) -> Option<DMatrix<f64>> {
    let p = mode_names.len();
    let mut mu27_out = None;
    let lumped: f64 = grid.values().map(|g| g.mass).sum();
    if lumped > 0.0 {
        let rel = (lumped - m_v).abs() / m_v;
        if rel > 1e-6 {
            warnings.push(format!(
                "gridpoint masses sum to {lumped:.6e} kg but base.mass_kg is {m_v:.6e} kg"
            ));
        }
        let gcm = grid.values().map(|g| g.mass * g.pos).sum::<Vector3<f64>>() / lumped;
        if (gcm - cm_v).norm() > 1e-6 * (1.0 + cm_v.norm()) {
            warnings.push(format!(
                "gridpoint masses put the base CM at [{:.4}, {:.4}, {:.4}] m, base.cm_m says [{:.4}, {:.4}, {:.4}] m",
                gcm.x, gcm.y, gcm.z, cm_v.x, cm_v.y, cm_v.z
            ));
        }
        if p > 0 {
            let mut lin = DMatrix::zeros(3, p);
            let mut ang = DMatrix::zeros(3, p);
            let mut mu27 = mu_att.clone();
            for g in grid.values() {
                let r = crate::linalg::dyn3(&skew(&(g.pos - cm)));
                let jk = crate::linalg::dyn3(&g.inertia);
                lin += &g.phi * g.mass;
                ang += &r * &g.phi * g.mass + &jk * &g.psi;
                mu27 += g.phi.transpose() * &g.phi * g.mass + g.psi.transpose() * &jk * &g.psi;
            }
            for e in effectors {
                let rc = crate::linalg::dyn3(&skew(&(e.r_g + e.r_e)));
                lin += &e.gamma * e.mass;
                ang += &rc * &e.gamma * e.mass + crate::linalg::dyn3(&e.j_cm) * &e.psi_g;
            }
            for s in slosh {
                lin += &s.phi_s * s.mass;
                ang += crate::linalg::dyn3(&skew(&s.r_s)) * &s.phi_s * s.mass;
            }
            let jmax = j_t.abs().max();
            for k in 0..p {
                let scale = mu[(k, k)].sqrt();
                let l = lin.column(k).norm() / (m_t.sqrt() * scale);
                let a = ang.column(k).norm() / (jmax.sqrt() * scale);
                if l > 1e-3 || a > 1e-3 {
                    warnings.push(format!(
                        "mode '{}' carries momentum (eq. 11): linear {l:.2e}, angular {a:.2e} of the orthogonal-mode scale; the model assumes 0",
                        mode_names[k]
                    ));
                }
            }
            let dev = (&mu27 - mu).abs().max() / mu.abs().max();
            if dev > 1e-3 {
                warnings.push(format!(
                    "generalized mass differs from eq. (27) over the gridpoint, slosh and effector masses by {dev:.2e} (relative)"
                ));
            }
            mu27_out = Some(mu27);
        }
    }
    mu27_out
}

impl Vehicle {
    /// Validates a definition and computes every derived quantity.
    pub fn new(def: VehicleFile, source: impl Into<String>) -> Result<Vehicle, VehicleError> {
        let source = source.into();
        let c = Check::new(&source);
        let mut warnings = Vec::new();
        if def.beam.is_some() || def.gridpoints.iter().any(|g| g.station.is_some()) {
            return Err(c.err(
                "beam",
                "a beam reference is resolved when the file is loaded (vehicle::load)",
            ));
        }
        let (mode_names, mu, k_b, d_b) = elastic_model(&c, &def)?;
        let p = mode_names.len();
        let grid = gridpoint_shapes(&c, &def, p)?;

        // Base body, effectors and slosh in the structural frame.
        let m_v = c.positive("base.mass_kg", def.base.mass_kg)?;
        let cm_v = c.vec3("base.cm_m", &def.base.cm_m)?;
        let j_v = c.inertia("base.inertia_kg_m2", &def.base.inertia_kg_m2, false)?;
        let eff_raw = raw_effectors(&c, &def, &grid)?;
        let slosh_raw = raw_slosh(&c, &def)?;

        // Integrated CM (eq. 10) and total mass.
        let mut m_t = m_v;
        let mut first = m_v * cm_v;
        for e in &eff_raw {
            m_t += e.m;
            first += e.m * (e.hinge + e.r_e);
        }
        for (pos, m, _) in &slosh_raw {
            m_t += m;
            first += *m * pos;
        }
        let cm = first / m_t;

        // J_T about the integrated CM: each inertia about its own CM plus m (|r|² I − r rᵀ).
        let r_v = cm_v - cm;
        let mut j_t = j_v + parallel_axis(m_v, &r_v);
        let mut mu_att = DMatrix::zeros(p, p);
        let effectors = effector_models(
            &c,
            &def,
            &eff_raw,
            &grid,
            cm,
            m_t,
            &mut j_t,
            &mut mu_att,
            &mut warnings,
        )?;
        let slosh = slosh_models(&c, &def, &slosh_raw, &grid, cm, p, &mut j_t, &mut mu_att)?;
        let sensors = sensor_models(&c, &def, &grid, cm)?;
        check_conditions(&c, &def)?;
        let mu27_out = check_modes(
            &grid,
            &effectors,
            &slosh,
            (m_v, cm_v),
            (m_t, cm, j_t),
            &mode_names,
            (&mu, &mu_att),
            &mut warnings,
        );

        // The base body's own share of μ (eq. 27) must be positive semi-definite.
        if p > 0 {
            let base_share = &mu - &mu_att;
            let sym = (&base_share + base_share.transpose()) * 0.5;
            let lo = sym.symmetric_eigen().eigenvalues.min();
            if lo < -1e-9 * mu.abs().max() {
                warnings.push(format!(
                    "generalized mass μ is smaller than the effector and slosh terms of eq. (27) alone (min eigenvalue of the base-body share {lo:.3e}): mode shapes and masses are inconsistent"
                ));
            }
        }

        Ok(Vehicle {
            source,
            def,
            m_total: m_t,
            cm_struct: cm,
            j_total: j_t,
            r_v,
            mode_names,
            mu,
            k_b,
            d_b,
            mu_attached: mu_att,
            mu_eq27: mu27_out,
            effectors,
            slosh,
            sensors,
            warnings,
        })
    }

    /// Number of elastic modes p.
    pub fn n_modes(&self) -> usize {
        self.mode_names.len()
    }

    /// Index of a flight condition by name (`None`: the first one).
    pub fn condition_index(&self, name: Option<&str>) -> Result<usize, VehicleError> {
        match name {
            None => Ok(0),
            Some(n) => self
                .def
                .conditions
                .iter()
                .position(|k| k.name == n)
                .ok_or_else(|| {
                    VehicleError::Invalid(crate::schema::FieldError {
                        path: self.source.clone(),
                        field: "conditions".into(),
                        reason: format!(
                            "no flight condition named '{n}' (available: {})",
                            self.def
                                .conditions
                                .iter()
                                .map(|k| k.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    })
                }),
        }
    }
}

fn check_aero(c: &Check, f: &str, a: &Aero) -> Result<(), VehicleError> {
    let classical = [
        a.cn_alpha.is_some(),
        a.ref_area_m2.is_some(),
        a.cp_m.is_some(),
    ];
    if classical.iter().any(|x| *x) && !classical.iter().all(|x| *x) {
        return Err(c.err(
            format!("{f}.aero"),
            "the classical form needs cn_alpha, ref_area_m2 and cp_m together",
        ));
    }
    if let Some(x) = a.cn_alpha {
        c.finite(&format!("{f}.aero.cn_alpha"), x)?;
    }
    if let Some(x) = a.cy_beta {
        c.finite(&format!("{f}.aero.cy_beta"), x)?;
    }
    if let Some(x) = a.ref_area_m2 {
        c.positive(&format!("{f}.aero.ref_area_m2"), x)?;
    }
    if let Some(x) = &a.cp_m {
        c.vec3(&format!("{f}.aero.cp_m"), x)?;
    }
    let mats = [
        ("k_tr", &a.k_tr),
        ("c_tv", &a.c_tv),
        ("c_tw", &a.c_tw),
        ("k_rr", &a.k_rr),
        ("c_rv", &a.c_rv),
        ("c_rw", &a.c_rw),
    ];
    let any_matrix = mats.iter().any(|(_, m)| m.is_some());
    for (key, m) in mats {
        if let Some(m) = m {
            for (i, row) in m.iter().enumerate() {
                for (j, x) in row.iter().enumerate() {
                    c.finite(&format!("{f}.aero.{key}[{i}][{j}]"), *x)?;
                }
            }
        }
    }
    match (&a.moment_ref_m, any_matrix) {
        (Some(r), _) => {
            c.vec3(&format!("{f}.aero.moment_ref_m"), r)?;
        }
        (None, true) => {
            return Err(c.err(
                format!("{f}.aero.moment_ref_m"),
                "matrix-form aero needs the moment reference point moment_ref_m",
            ))
        }
        (None, false) => {}
    }
    Ok(())
}
