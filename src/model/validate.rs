//! The checks and derived quantities of [`super::vehicle::Vehicle::new`]: the elastic model, gridpoint
//! shapes, the integrated CM (eq. 10), J_T, effectors with Γ (eq. 25), slosh, sensors,
//! flight conditions, and the modes against the paper's assumptions (eqs. 10, 11, 27).

use std::collections::{BTreeMap, HashSet};

use nalgebra::{DMatrix, Matrix3, Vector3};

use super::parts::{EffectorForce, EffectorModel, SensorModel, SloshModel};
use crate::linalg::skew;
use crate::schema::vehicle::VehicleFile;
use crate::schema::vehicle::{Aero, EffectorKind};
use crate::schema::InputError as VehicleError;

pub(crate) fn m3(a: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| a[i][j])
}

/// The validation context of a vehicle file (errors name the file and the field),
/// with the checks only vehicles need.
pub(crate) type Check<'a> = crate::schema::Ctx<'a, VehicleError>;

impl Check<'_> {
    /// Inertia tensor: symmetric and positive definite (or semi-definite where a point
    /// mass is allowed), and physically realizable (triangle inequality).
    pub(crate) fn inertia(
        &self,
        field: &str,
        a: &[[f64; 3]; 3],
        allow_zero: bool,
    ) -> Result<Matrix3<f64>, VehicleError> {
        self.inertia_opt(field, a, allow_zero, true)
    }
    /// `physical = false` skips the triangle inequality (finite-element lumped rotary
    /// inertias of beam slices are modelling quantities, not bodies).
    pub(crate) fn inertia_opt(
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
    pub(crate) fn unique<'n>(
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
    pub(crate) fn square(
        &self,
        field: &str,
        m: &[Vec<f64>],
        p: usize,
    ) -> Result<DMatrix<f64>, VehicleError> {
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
pub(crate) fn plane_basis(axis: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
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

pub(crate) struct Shapes {
    pub(crate) pos: Vector3<f64>,
    pub(crate) phi: DMatrix<f64>,
    pub(crate) psi: DMatrix<f64>,
    pub(crate) mass: f64,
    pub(crate) inertia: Matrix3<f64>,
}

/// The elastic model (modes or matrices): names, generalized mass μ, stiffness and
/// damping.
pub(crate) fn elastic_model(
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
pub(crate) fn gridpoint_shapes<'d>(
    c: &Check,
    def: &'d VehicleFile,
    p: usize,
) -> Result<BTreeMap<&'d str, Shapes>, VehicleError> {
    c.unique("gridpoints", def.gridpoints.iter().map(|g| &g.name))?;
    let mut grid: BTreeMap<&str, Shapes> = BTreeMap::new();
    for g in &def.gridpoints {
        let f = format!("gridpoints[{}]", g.name);
        if crate::schema::vehicle::position_unset(&g.position_m) {
            return Err(c.err(
                format!("{f}.position_m"),
                "missing: give it, or a fem_grid with the FEM deck in [modal] bulk".to_string(),
            ));
        }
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
pub(crate) fn gridpoint<'g>(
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
pub(crate) struct EffRaw {
    pub(crate) hinge: Vector3<f64>,
    pub(crate) r_e: Vector3<f64>,
    pub(crate) m: f64,
    pub(crate) j_cm: Matrix3<f64>,
}

pub(crate) fn raw_effectors(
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
pub(crate) fn raw_slosh(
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
pub(crate) fn parallel_axis(m: f64, r: &Vector3<f64>) -> Matrix3<f64> {
    m * (Matrix3::identity() * r.dot(r) - r * r.transpose())
}

/// The validated effectors about the integrated CM `cm`: hinges, forces, Γ (eq. 25);
/// adds each effector's inertia to `j_t` and its eq. (27) term to `mu_att`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn effector_models(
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
        let force = effector_force(c, e, &f, k)?;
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
            gimbal: e.gimbal.unwrap_or_default(),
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
pub(crate) fn slosh_models(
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
pub(crate) fn sensor_models(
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
pub(crate) fn check_conditions(c: &Check, def: &VehicleFile) -> Result<(), VehicleError> {
    if def.conditions.is_empty() {
        return Err(c.err("conditions", "at least one flight condition is required"));
    }
    c.unique("conditions", def.conditions.iter().map(|k| &k.name))?;
    for k in &def.conditions {
        let f = format!("conditions[{}]", k.name);
        c.positive(&format!("{f}.velocity_m_s"), k.velocity_m_s)?;
        c.non_negative(&format!("{f}.dynamic_pressure_pa"), k.dynamic_pressure_pa)?;
        if let Some(r) = k.density_kg_m3 {
            c.positive(&format!("{f}.density_kg_m3"), r)?;
        }
        c.finite(&format!("{f}.axial_force_other_n"), k.axial_force_other_n)?;
        if let Some(a) = &k.aero {
            check_aero(c, &f, a)?;
        }
    }
    Ok(())
}

/// With the base body's mass distribution on the gridpoints, the modes checked against
/// the paper's assumptions — B at the CM (10), no linear or angular momentum in
/// vibration (11), μ equal to eq. (27) — as warnings; returns μ by eq. (27) when the
/// gridpoints carry mass and there are modes.
#[allow(clippy::too_many_arguments)]
pub(crate) fn check_modes(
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

pub(crate) fn check_aero(c: &Check, f: &str, a: &Aero) -> Result<(), VehicleError> {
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

/// An effector's force model: a nozzle's thrust and direction, or an aerosurface's
/// effectiveness per hinge axis (`k` axes); each kind refuses the other's fields.
fn effector_force(
    c: &Check,
    e: &crate::schema::vehicle::Effector,
    f: &str,
    k: usize,
) -> Result<EffectorForce, VehicleError> {
    Ok(match e.kind {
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
    })
}
