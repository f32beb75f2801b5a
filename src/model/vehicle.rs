//! Vehicle definitions: the file schema, loading with precise error messages,
//! validation, and the derived CM-relative quantities of the paper (eqs. 10, 14–18,
//! 25, 27).

use std::path::Path;

use nalgebra::{DMatrix, Matrix3, Vector3};

use super::control::{ControlDef, ControlError, ControlSystem};
pub use super::parts::{EffectorForce, EffectorModel, SensorModel, SloshModel};
use super::validate::{
    check_conditions, check_modes, effector_models, elastic_model, gridpoint_shapes, parallel_axis,
    raw_effectors, raw_slosh, sensor_models, slosh_models, Check,
};
pub use crate::schema::vehicle::{Fidelity, SensorKind, VehicleFile};
/// Errors from reading or validating a vehicle file (the error every input shares):
/// every variant names the file, and the field path where one is known.
pub use crate::schema::InputError as VehicleError;
pub use crate::schema::{parse_toml_as, FieldError};

/// A validated vehicle with every quantity re-expressed about the integrated CM.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Where the definition came from (for messages).
    pub source: String,
    /// The definition as validated (the file, beam references resolved): read through
    /// [`Vehicle::definition`] to edit a copy and validate it again.
    file: VehicleFile,
    /// Model fidelity of every condition (the file's `[model] fidelity`, or
    /// [`Vehicle::with_fidelity`]).
    fidelity: Fidelity,
    /// The validated control system, when the file has `[control]`.
    control: Option<ControlSystem>,
    /// Total mass m_T, kg.
    pub m_total: f64,
    /// Integrated CM in the structural frame (eq. 10), m.
    pub cm_struct: Vector3<f64>,
    /// J_T about the integrated CM (base, slosh and effector inertias with
    /// parallel-axis terms), kg m².
    pub j_total: Matrix3<f64>,
    /// Base-body CM relative to the integrated CM (r_v).
    pub r_v: Vector3<f64>,
    /// Names of the p elastic modes, in coordinate order.
    pub mode_names: Vec<String>,
    /// Generalized mass μ (p×p) of the integrated-vehicle modes.
    pub mu: DMatrix<f64>,
    /// Modal stiffness K_b (p×p), N/m per modal coordinate.
    pub k_b: DMatrix<f64>,
    /// Modal damping D_b (p×p).
    pub d_b: DMatrix<f64>,
    /// The effector and slosh part of eq. (27); μ − μ_attached is the base body's
    /// share and must stay positive semi-definite.
    pub mu_attached: DMatrix<f64>,
    /// μ evaluated by eq. (27) when the gridpoints carry the base body's masses.
    pub mu_eq27: Option<DMatrix<f64>>,
    /// Effectors about the integrated CM, in file order.
    pub effectors: Vec<EffectorModel>,
    /// Slosh masses about the integrated CM, in file order.
    pub slosh: Vec<SloshModel>,
    /// Sensors about the integrated CM, in file order.
    pub sensors: Vec<SensorModel>,
    /// Departures from the paper's assumptions that are tolerated but worth knowing.
    pub warnings: Vec<String>,
}

/// Reads a vehicle file (TOML, or JSON when the name ends in `.json`).
pub fn load(path: impl AsRef<Path>) -> Result<Vehicle, VehicleError> {
    let path = path.as_ref();
    let (def, _, notes) = load_definition_with_notes(path)?;
    let mut v = Vehicle::new(def, path.display().to_string())?;
    v.warnings.extend(notes);
    Ok(v)
}

/// A vehicle file's definition with `[beam]` and `[modal]` resolved (not yet validated).
pub fn load_definition(path: &Path) -> Result<VehicleFile, VehicleError> {
    Ok(load_definition_and_beam(path)?.0)
}

/// [`load_definition`], and the beam it solved when the file has `[beam]` (its kept
/// modes: mode tracking compares them on the beam's stations).
pub fn load_definition_and_beam(
    path: &Path,
) -> Result<(VehicleFile, Option<super::beam::BeamModes>), VehicleError> {
    let (def, beam, _) = load_definition_with_notes(path)?;
    Ok((def, beam))
}

/// [`load_definition_and_beam`] with the notes of the FEM import (a typed `[base]`
/// differing from the FEM's grid point weight generator), which [`load`] keeps as
/// warnings.
fn load_definition_with_notes(
    path: &Path,
) -> Result<(VehicleFile, Option<super::beam::BeamModes>, Vec<String>), VehicleError> {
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
    let beam = expand_beam(&mut def, path)?;
    let modal = def.modal.clone();
    super::modal::expand_modal(&mut def, path)?;
    let notes = match &modal {
        Some(m) => super::gpwg::apply(&mut def, m, path)?,
        None => Vec::new(),
    };
    Ok((def, beam, notes))
}

/// Resolves `[beam]`: solves the beam, writes its modes into `modes` and the shape
/// rows of every gridpoint that names a station; afterwards the file is an ordinary
/// vehicle definition (so dispersions address `modes[*].freq_hz` as usual).
pub fn expand_beam(
    def: &mut VehicleFile,
    path: &Path,
) -> Result<Option<super::beam::BeamModes>, VehicleError> {
    let Some(b) = def.beam.take() else {
        return Ok(None);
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
    if !bp.is_file() {
        // Name the field that referred to it: a copied vehicle file loses its
        // relative references.
        return Err(inv(
            "beam.file".into(),
            format!(
                "'{}': no such file ({}; a relative path is resolved against the folder of this file)",
                b.file,
                bp.display()
            ),
        ));
    }
    let bm = match (b.modes, b.modes_per_kind) {
        (Some(n), None) => {
            // Solve one mode more than kept, when there is one, to see whether the cut
            // splits a degenerate (pitch/yaw) pair: that would make an axisymmetric
            // vehicle lopsided.
            let mut bm = super::beam::load(&bp, n + 1).or_else(|_| super::beam::load(&bp, n))?;
            if bm.modes.len() > n {
                let (last, next) = (&bm.modes[n - 1], &bm.modes[n]);
                if n > 0 && (last.freq_hz - next.freq_hz).abs() <= 1e-9 * next.freq_hz {
                    return Err(inv(
                        "beam.modes".into(),
                        format!(
                            "keeping {n} modes splits the degenerate pair '{}' / '{}' at {:.6} Hz; keep {} or {}",
                            last.name,
                            next.name,
                            next.freq_hz,
                            n - 1,
                            n + 1
                        ),
                    ));
                }
                bm.modes.truncate(n);
            }
            bm
        }
        (None, Some(k)) => super::beam::load_keep(
            &bp,
            super::beam::Keep::PerKind([k.axial, k.bend_yaw, k.bend_pitch, k.torsion]),
        )?,
        _ => {
            return Err(inv(
                "beam".into(),
                "give exactly one of modes (a count, lowest first) and modes_per_kind".into(),
            ))
        }
    };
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
    Ok(Some(bm))
}

/// Parses a vehicle file's TOML text; errors carry the line, column and field path.
pub fn parse_toml(text: &str, name: &str) -> Result<VehicleFile, VehicleError> {
    parse_toml_as(text, name)
}

/// Parses a vehicle file's JSON text; errors carry the line, column and field path.
pub fn parse_json(text: &str, name: &str) -> Result<VehicleFile, VehicleError> {
    crate::schema::parse_json_as(text, name)
}

/// A vehicle file's definition validated into a vehicle; errors name the vehicle by
/// its `name` (use [`Vehicle::new`] to name the file instead).
impl TryFrom<VehicleFile> for Vehicle {
    type Error = VehicleError;
    fn try_from(def: VehicleFile) -> Result<Vehicle, VehicleError> {
        let source = def.name.clone();
        Vehicle::new(def, source)
    }
}

impl Vehicle {
    /// This vehicle with each (definition path, value) of `sets` in place — a number,
    /// or a same-shape array — validated as a file would be. Paths address the
    /// definition as loaded (`[beam]` and `[modal]` already resolved into modes and
    /// gridpoints); errors name the source, `with_values.<path>` and the reason.
    pub fn with_values(
        &self,
        sets: impl IntoIterator<Item = (String, serde_json::Value)>,
    ) -> Result<Vehicle, VehicleError> {
        let source = self.source.clone();
        self.with_values_named(sets, &source, "with_values")
    }

    /// [`Vehicle::with_values`] with errors naming `source` and `what.<path>` (a
    /// study's `[[set]]`, say).
    pub fn with_values_named(
        &self,
        sets: impl IntoIterator<Item = (String, serde_json::Value)>,
        source: &str,
        what: &str,
    ) -> Result<Vehicle, VehicleError> {
        let def = with_paths(self.definition(), sets, &Check::new(source), what)?;
        Ok(Vehicle::new(def, self.source.clone())?.with_fidelity(self.fidelity()))
    }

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
        if crate::schema::vehicle::base_unset(&def.base) {
            return Err(c.err(
                "base",
                "missing: give [base] (mass_kg, cm_m, inertia_kg_m2), or [modal] base_from_gpwg"
                    .to_string(),
            ));
        }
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

        let fidelity = def.model.fidelity;
        let control = match &def.control {
            Some(cd) => Some(
                super::control::validate(
                    &super::control::Parts {
                        source: &source,
                        sensors: &sensors,
                        effectors: &effectors,
                    },
                    cd,
                )
                .map_err(VehicleError::Invalid)?,
            ),
            None => None,
        };
        Ok(Vehicle {
            source,
            file: def,
            fidelity,
            control,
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

    /// The definition this vehicle was validated from (beam and modal references
    /// resolved): clone it to edit by path and validate the copy again.
    pub fn definition(&self) -> &VehicleFile {
        &self.file
    }

    /// The definition this vehicle was validated from, taken out of it.
    pub fn into_definition(self) -> VehicleFile {
        self.file
    }

    /// Vehicle name.
    pub fn name(&self) -> &str {
        &self.file.name
    }

    /// Model fidelity every condition of this vehicle is assembled and simulated at.
    pub fn fidelity(&self) -> Fidelity {
        self.fidelity
    }

    /// This vehicle at another model fidelity (a per-run choice; the definition is
    /// unchanged).
    pub fn with_fidelity(mut self, fidelity: Fidelity) -> Vehicle {
        self.fidelity = fidelity;
        self
    }

    /// The validated control system (None: the file has no `[control]`).
    pub fn control(&self) -> Option<&ControlSystem> {
        self.control.as_ref()
    }

    /// Validates another control definition against this vehicle's sensors and
    /// effectors (a retuned or edited control law).
    pub fn control_for(&self, def: &ControlDef) -> Result<ControlSystem, ControlError> {
        super::control::validate(
            &super::control::Parts {
                source: &self.source,
                sensors: &self.sensors,
                effectors: &self.effectors,
            },
            def,
        )
    }

    /// Number of flight conditions.
    pub fn n_conditions(&self) -> usize {
        self.file.conditions.len()
    }

    /// Index of a flight condition by name (`None`: the first one).
    pub fn condition_index(&self, name: Option<&str>) -> Result<usize, VehicleError> {
        match name {
            None => Ok(0),
            Some(n) => self
                .file
                .conditions
                .iter()
                .position(|k| k.name == n)
                .ok_or_else(|| {
                    VehicleError::Invalid(crate::schema::FieldError {
                        path: self.source.clone(),
                        field: "conditions".into(),
                        reason: format!(
                            "no flight condition named '{n}' (available: {})",
                            self.file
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

/// `def` with each (path, value) of `sets` in place (numbers, or same-shape arrays);
/// errors name `what` (the section) and, for a path, `what.path`.
pub fn with_paths(
    def: &VehicleFile,
    sets: impl IntoIterator<Item = (String, serde_json::Value)>,
    c: &Check,
    what: &str,
) -> Result<VehicleFile, VehicleError> {
    use crate::schema::path::{self as defpath, Path as DefPath};
    let json = serde_json::to_value(def)
        .map_err(|e| c.err(what, format!("cannot represent the definition: {e}")))?;
    let mut out = def.clone();
    for (p, x) in sets {
        let field = format!("{what}.{p}");
        let parsed = DefPath::parse(&p).map_err(|e| c.err(&field, e.to_string()))?;
        let matches = defpath::select(&json, &parsed).map_err(|e| c.err(&field, e.to_string()))?;
        for m in matches {
            if m.value.is_null() {
                return Err(c.err(
                    &field,
                    format!("'{}' is not set in the definition", m.display),
                ));
            }
            defpath::set_at(&mut out, &m.steps, &m.display, &x).map_err(|e| {
                let reason = match e {
                    defpath::PathError::Shape { at, value, .. } => defpath::PathError::Shape {
                        at,
                        value,
                        current: m.value.to_string(),
                    },
                    e => e,
                };
                c.err(&field, reason.to_string())
            })?;
        }
    }
    Ok(out)
}
