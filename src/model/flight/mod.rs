//! A flight: one vehicle configuration along its ascent, given as vehicle
//! files at key flight times (mass states, `schema::flight`), and the vehicle at any
//! time between them.
//!
//! **Mode tracking.** Neighbouring mass states are matched mode by mode with the
//! mass-weighted modal assurance criterion, MAC_ij = (a_iᵀ W b_j)² / (a_iᵀ W a_i ·
//! b_jᵀ W b_j): on the beam's stations with its lumped masses and inertias when both
//! states come from `[beam]` files with the same stations (the beam's own mass matrix,
//! in which its modes are orthonormal), else on the gridpoint shapes, weighted by their
//! lumped masses and rotary inertias when the file gives them, or by 1 on translations
//! and L² on rotations (L: the RMS distance of the gridpoints from their centroid). Pairs are taken
//! greedily by decreasing MAC; every mode of the earlier state must find a partner of
//! at least `mac_min`, or the flight is refused naming both states and the mode (a
//! crossing must not silently mix shapes). The later state's modes are then reordered
//! and renamed to the earlier state's and their signs aligned (a_iᵀ W b_j > 0), so a
//! mode keeps its name — and its dispersions — along the flight.
//!
//! **Interpolation.** Between states every number of the vehicle definition (mass
//! properties, positions, slosh masses and frequencies, tracked mode frequencies and
//! shapes, thrust, flight conditions, controller gains) is linear in time,
//! (1 − w) a + w b (a itself where a = b, so a constant property stays exactly
//! constant), which reproduces each state exactly at its own time; the
//! definitions must agree in everything that is not a number (names, kinds, counts),
//! which is checked with the path of the first difference. The paper's assumption
//! holds: parameters vary slowly, their time derivatives are not modelled.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

use crate::schema::flight::{FlightFile, InterpolateIn};
use crate::schema::vehicle::VehicleFile;
use crate::schema::InputError;

use super::vehicle::{load_definition_and_beam, parse_toml_as, Vehicle};
use crate::schema::path::{self as defpath, mix, Path as DefPath, Step};

mod tables;
mod tracking;
use super::vehicle::with_paths;
use tables::{
    apply_trajectory, bracket, read_aero_table, read_schedule, read_trajectory, set_aero,
    set_steps, table_at,
};
use tracking::{beam_basis, gridpoint_basis, track, Basis};

type Ctx<'a> = crate::schema::Ctx<'a, InputError>;

/// A loaded flight: its mass states with modes tracked to the first state's.
#[derive(Debug, Clone)]
pub struct Flight {
    /// The flight file.
    pub source: String,
    /// The flight's name.
    pub name: String,
    /// The variable the mass states are interpolated in.
    interpolate_in: InterpolateIn,
    /// (t_s, vehicle file, definition with modes reordered, renamed and sign-aligned
    /// to the first state's: what is interpolated).
    pub states: Vec<(f64, String, VehicleFile)>,
    /// Each state's definition as its file gives it, only its modes renamed to the
    /// tracked names: the vehicle at the state's own time, bit for bit the file's.
    pub own: Vec<VehicleFile>,
    /// Each tracked definition as JSON with the file-naming strings set alike (see
    /// `normalized`): what `definition_at` interpolates, built once.
    values: Vec<Value>,
    /// For each state after the first, the MAC of each tracked mode with its partner.
    pub tracking_mac: Vec<Vec<f64>>,
    /// The trajectory table: its column names (t_s first) and columns.
    pub trajectory: Option<(Vec<String>, Vec<Vec<f64>>)>,
    /// The gain schedule: its column names (`t_s` or `dynamic_pressure_pa` first, then
    /// parameter paths) and columns.
    pub schedule: Option<(Vec<String>, Vec<Vec<f64>>)>,
    /// Per schedule column after the first, the places of the definition it sets.
    schedule_steps: Vec<Vec<Vec<Step>>>,
    /// Per trajectory column named by a definition path, the places it sets.
    trajectory_steps: BTreeMap<String, Vec<Vec<Step>>>,
    /// Aero coefficients against Mach: column names (`mach` first) and columns.
    pub aero_table: Option<(Vec<String>, Vec<Vec<f64>>)>,
    /// Each mass state's total mass m_T, kg.
    pub state_mass_kg: Vec<f64>,
}

/// Trajectory columns besides `t_s`.
pub const TRAJECTORY_COLUMNS: [&str; 12] = [
    "velocity_m_s",
    "throttle",
    "altitude_m",
    "heading_deg",
    "flight_path_deg",
    "mach",
    "mass_kg",
    "dynamic_pressure_pa",
    "density_kg_m3",
    "axial_force_other_n",
    "cn_alpha",
    "cp_x_m",
];

/// True when the TOML file at `path` is a flight definition (it has `mass_states`).
pub fn is_flight_file(path: &Path) -> bool {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .is_some_and(|t| t.contains_key("mass_states"))
}

/// Why a file and an optional flight time do not name a vehicle
/// ([`load_vehicle_or_flight`]); the front ends word the remedy.
#[derive(Debug, thiserror::Error)]
pub enum VehicleOrFlightError {
    /// A flight definition without the flight time to take its vehicle at.
    #[error("{path} is a flight definition: it needs the flight time")]
    NeedsTime {
        /// The file.
        path: String,
    },
    /// A flight time for a plain vehicle file.
    #[error("{path} is a vehicle file: a flight time is for flight definitions")]
    TimeForVehicle {
        /// The file.
        path: String,
    },
    /// The file could not be read or validated.
    #[error(transparent)]
    Input(#[from] InputError),
}

/// The vehicle of `path`: a vehicle file (`t_s` None), or a flight definition at flight
/// time `t_s` (mass states interpolated, modes tracked).
pub fn load_vehicle_or_flight(
    path: &Path,
    t_s: Option<f64>,
) -> Result<Vehicle, VehicleOrFlightError> {
    let shown = || path.display().to_string();
    match (is_flight_file(path), t_s) {
        (true, Some(t)) => Ok(Flight::load(path)?.vehicle_at(t)?),
        (true, None) => Err(VehicleOrFlightError::NeedsTime { path: shown() }),
        (false, None) => Ok(super::vehicle::load(path)?),
        (false, Some(_)) => Err(VehicleOrFlightError::TimeForVehicle { path: shown() }),
    }
}

impl Flight {
    /// Reads a flight file and its vehicle files, validates each, tracks the modes.
    pub fn load(path: &Path) -> Result<Flight, InputError> {
        let name = path.display().to_string();
        let c = Ctx::new(&name);
        let text = std::fs::read_to_string(path).map_err(|source| InputError::Io {
            path: name.clone(),
            source,
        })?;
        let def: FlightFile = parse_toml_as(&text, &name)?;
        if def.mass_states.len() < 2 {
            return Err(c.err(
                "mass_states",
                format!(
                    "needs at least two mass states, got {}",
                    def.mass_states.len()
                ),
            ));
        }
        let mac_min = c.positive("mode_tracking.mac_min", def.mode_tracking.mac_min)?;
        if mac_min > 1.0 {
            return Err(c.err(
                "mode_tracking.mac_min",
                format!("must be in (0, 1], got {mac_min}"),
            ));
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut states: Vec<(f64, String, VehicleFile)> = Vec::new();
        let mut tracking_mac = Vec::new();
        let mut bases: Vec<Basis> = Vec::new();
        let mut owns: Vec<VehicleFile> = Vec::new();
        let mut values: Vec<Value> = Vec::new();
        let mut state_mass_kg: Vec<f64> = Vec::new();
        let mut last_file: Option<String> = None;
        for (k, ms) in def.mass_states.iter().enumerate() {
            c.finite(&format!("mass_states[{k}].t_s"), ms.t_s)?;
            if let Some((t0, _, _)) = states.last() {
                if ms.t_s <= *t0 {
                    return Err(c.err(
                        format!("mass_states[{k}].t_s"),
                        format!("{} s is not after the previous state's {t0} s", ms.t_s),
                    ));
                }
            }
            let (vname, mut vdef, beam) = state_definition(ms, k, dir, &mut last_file, &c)?;
            if vdef.elastic_matrices.is_some() {
                return Err(c.err(
                    format!("mass_states[{k}].vehicle"),
                    format!("{vname}: modes given as [elastic_matrices] cannot be tracked; give [[modes]], [beam] or [modal]"),
                ));
            }
            // Each state is a valid vehicle on its own.
            state_mass_kg.push(Vehicle::new(vdef.clone(), vname.clone())?.m_total);
            // Beam stations when this state and the previous have the same beam
            // stations, else the gridpoints.
            let mut own = vdef.clone();
            // Overrides may change the gridpoint shapes: track those then.
            let mut basis = match (&beam, ms.set.is_empty()) {
                (Some(b), true) => beam_basis(b),
                _ => gridpoint_basis(&vdef),
            };
            if let Some((t0, prev_name, prev)) = states.last() {
                let prev_basis: &Basis = bases.last().expect("a basis per state");
                let mut pb = prev_basis.clone();
                if pb.weights.len() != basis.weights.len() {
                    pb = gridpoint_basis(prev);
                    basis = gridpoint_basis(&vdef);
                }
                let order = track(prev, &pb, &mut vdef, &mut basis, mac_min).map_err(|why| {
                    c.err(
                        format!("mass_states[{k}]"),
                        format!(
                            "{prev_name} (t = {t0} s) → {vname} (t = {} s): {why}",
                            ms.t_s
                        ),
                    )
                })?;
                for (i, (j, _, _)) in order.iter().enumerate() {
                    own.modes[*j].name = prev.modes[i].name.clone();
                }
                tracking_mac.push(order.iter().map(|(_, mac, _)| *mac).collect());
            }
            // The definitions must agree in all but numbers.
            let value = normalized(&vdef, &def.name)?;
            if let (Some(a), Some((_, prev_name, _))) = (values.last(), states.last()) {
                defpath::interpolate(a, &value, 0.5).map_err(|reason| {
                    c.err(
                        format!("mass_states[{k}]"),
                        format!("{vname} differs from {prev_name} in more than numbers: {reason}"),
                    )
                })?;
            }
            values.push(value);
            bases.push(basis);
            owns.push(own);
            states.push((ms.t_s, vname, vdef));
        }
        let mut trajectory_steps = BTreeMap::new();
        let trajectory = match &def.trajectory {
            Some(t) => {
                let p = dir.join(&t.file);
                let (names, cols) =
                    read_trajectory(&p, &values[0], &states[0].2, &mut trajectory_steps)?;
                Some((names, cols))
            }
            None => None,
        };
        let aero_table = read_aero_for(&def, dir, trajectory.as_ref(), &c)?;
        check_propellant(&def, trajectory.as_ref(), &states, &state_mass_kg, &c)?;
        let mut schedule_steps = Vec::new();
        let schedule = match &def.schedule {
            Some(t) => Some(read_schedule(
                &dir.join(&t.file),
                &values[0],
                &states[0].2,
                &mut schedule_steps,
            )?),
            None => None,
        };
        Ok(Flight {
            source: name,
            name: def.name.clone(),
            interpolate_in: def.interpolate_in,
            states,
            own: owns,
            values,
            tracking_mac,
            trajectory,
            schedule,
            schedule_steps,
            trajectory_steps,
            aero_table,
            state_mass_kg,
        })
    }

    /// Flight times where the interpolated parameters change slope, s: the mass
    /// states, the trajectory rows and the rows of a schedule against time.
    pub fn breakpoints_s(&self) -> Vec<f64> {
        let mut t: Vec<f64> = self.states.iter().map(|s| s.0).collect();
        if let Some((_, cols)) = &self.trajectory {
            t.extend_from_slice(&cols[0]);
        }
        if let Some((names, cols)) = &self.schedule {
            if names[0] == "t_s" {
                t.extend_from_slice(&cols[0]);
            }
        }
        t.sort_by(f64::total_cmp);
        t.dedup();
        t
    }

    /// The trajectory's altitude against flight time (t_s, altitude_m), when it has one.
    pub fn altitude(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        let (names, cols) = self.trajectory.as_ref()?;
        let i = names.iter().position(|n| n == "altitude_m")?;
        Some((cols[0].clone(), cols[i].clone()))
    }

    /// The trajectory's heading and flight-path angle against flight time (t_s,
    /// heading_deg, flight_path_deg), when it has both columns.
    pub fn path_angles(&self) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        let (names, cols) = self.trajectory.as_ref()?;
        let h = names.iter().position(|n| n == "heading_deg")?;
        let g = names.iter().position(|n| n == "flight_path_deg")?;
        Some((cols[0].clone(), cols[h].clone(), cols[g].clone()))
    }

    /// First and last mass-state times, s.
    pub fn t_range(&self) -> (f64, f64) {
        (self.states[0].0, self.states[self.states.len() - 1].0)
    }

    /// The vehicle definition at flight time `t_s` (a mass state's own definition,
    /// unchanged, at its time).
    pub fn definition_at(&self, t_s: f64) -> Result<VehicleFile, InputError> {
        self.definition(t_s, true)
    }

    /// The definition at `t_s` with every mode in the tracked order and sign, at a
    /// mass state's time too (where [`Flight::definition_at`] gives the file as
    /// written): the same physical vehicle, its modal coordinates continuous along the
    /// flight, as a time-varying simulation needs.
    pub fn tracked_definition_at(&self, t_s: f64) -> Result<VehicleFile, InputError> {
        self.definition(t_s, false)
    }

    fn definition(&self, t_s: f64, own: bool) -> Result<VehicleFile, InputError> {
        if let Some(k) = self.states.iter().position(|(t, _, _)| *t == t_s && own) {
            return Ok(self.own[k].clone());
        }
        let (k, w) = self.bracket_weight(t_s)?;
        let c = Ctx::new(&self.source);
        let field = format!("t_s = {t_s}");
        let v = defpath::interpolate(&self.values[k], &self.values[k + 1], w)
            .map_err(|e| c.err(&field, e.to_string()))?;
        serde_json::from_value(v)
            .map_err(|e| c.err(&field, format!("interpolated definition: {e}")))
    }

    /// Each mass state's weight in the definition at `t_s` (inside the states' range):
    /// every number there is Σ weight_k · (state k's number), where states agree, that
    /// number itself.
    pub fn state_weights(&self, t_s: f64) -> Result<Vec<f64>, InputError> {
        let mut out = vec![0.0; self.states.len()];
        if let Some(k) = self.states.iter().position(|(t, _, _)| *t == t_s) {
            out[k] = 1.0;
            return Ok(out);
        }
        let (k, w) = self.bracket_weight(t_s)?;
        out[k] = 1.0 - w;
        out[k + 1] = w;
        Ok(out)
    }

    /// The states `k`, `k + 1` around `t_s` and the weight w of the later one.
    fn bracket_weight(&self, t_s: f64) -> Result<(usize, f64), InputError> {
        let (lo, hi) = self.t_range();
        if !(t_s >= lo && t_s <= hi) {
            return Err(Ctx::new(&self.source).err(
                "t_s",
                format!("{t_s} s is outside the mass states' {lo}..{hi} s"),
            ));
        }
        let k = self
            .states
            .iter()
            .rposition(|(t, _, _)| *t < t_s)
            .unwrap_or(0);
        let (ta, tb) = (self.states[k].0, self.states[k + 1].0);
        let c = Ctx::new(&self.source);
        let w = match (self.interpolate_in, &self.trajectory) {
            (crate::schema::flight::InterpolateIn::Propellant, Some((names, cols))) => {
                let mi = names
                    .iter()
                    .position(|x| x == "mass_kg")
                    .expect("checked at load");
                let m = table_at(&cols[0], &cols[mi], t_s).ok_or_else(|| {
                    c.err("trajectory", format!("{t_s} s is outside the trajectory"))
                })?;
                let (ma, mb) = (self.state_mass_kg[k], self.state_mass_kg[k + 1]);
                (ma - m) / (ma - mb)
            }
            _ => (t_s - ta) / (tb - ta),
        };
        Ok((k, w))
    }

    /// The validated vehicle at flight time `t_s`.
    pub fn vehicle_at(&self, t_s: f64) -> Result<Vehicle, InputError> {
        self.vehicle(t_s, true)
    }

    /// The validated vehicle at `t_s` from [`Flight::tracked_definition_at`].
    pub fn tracked_vehicle_at(&self, t_s: f64) -> Result<Vehicle, InputError> {
        self.vehicle(t_s, false)
    }

    fn vehicle(&self, t_s: f64, own: bool) -> Result<Vehicle, InputError> {
        let mut def = self.definition(t_s, own)?;
        let mut mach = None;
        if let Some((names, cols)) = &self.trajectory {
            mach = apply_trajectory(
                &mut def,
                names,
                cols,
                &self.trajectory_steps,
                t_s,
                &self.source,
            )?;
        }
        if let (Some((names, cols)), Some(m)) = (&self.aero_table, mach) {
            let c = Ctx::new(&self.source);
            let ms = &cols[0];
            let (k, w) = bracket(ms, m).ok_or_else(|| {
                c.err(
                    "aero_table",
                    format!(
                        "Mach {m} (at t = {t_s} s) is outside the table's {}..{}",
                        ms[0],
                        ms[ms.len() - 1]
                    ),
                )
            })?;
            let cond = def
                .conditions
                .first_mut()
                .ok_or_else(|| c.err("aero_table", "the vehicle has no condition"))?;
            for (n, col) in names.iter().zip(cols).skip(1) {
                set_aero(cond, n, mix(col[k], col[k + 1], w), &c)?;
            }
        }
        if let Some((names, cols)) = &self.schedule {
            let c = Ctx::new(&self.source);
            let x = if names[0] == "t_s" {
                t_s
            } else {
                def.conditions
                    .first()
                    .map(|c| c.dynamic_pressure_pa)
                    .ok_or_else(|| c.err("schedule", "the vehicle has no condition"))?
            };
            let xs = &cols[0];
            let (k, w) = bracket(xs, x).ok_or_else(|| {
                c.err(
                    "schedule",
                    format!(
                        "{} = {x} (at t = {t_s} s) is outside the schedule's {}..{}",
                        names[0],
                        xs[0],
                        xs[xs.len() - 1]
                    ),
                )
            })?;
            for (steps, col) in self.schedule_steps.iter().zip(cols.iter().skip(1)) {
                set_steps(&mut def, steps, mix(col[k], col[k + 1], w));
            }
        }
        // One name at every flight time, a mass state's time included: the flight's,
        // for the vehicle and its one condition (the time is `t_s`, apart), as a
        // study's dataset names the condition.
        def.name = self.name.clone();
        for c in &mut def.conditions {
            c.name = self.name.clone();
        }
        Vehicle::new(def, format!("{} @ t = {t_s} s", self.source))
    }
}

/// A definition as JSON with the strings that name the file rather than the vehicle
/// (the vehicle name, description, condition names) set alike.
fn normalized(d: &VehicleFile, flight: &str) -> Result<Value, InputError> {
    let mut d = d.clone();
    d.name = flight.to_string();
    d.description.clear();
    for c in &mut d.conditions {
        c.name = "flight".into();
    }
    serde_json::to_value(&d).map_err(|e| {
        Ctx::new(flight).err(
            "mass_states",
            format!("cannot represent the definition: {e}"),
        )
    })
}

/// The Mach aero table, if the flight has one: it needs a trajectory with a mach
/// column and may not give a coefficient the trajectory gives.
fn read_aero_for(
    def: &FlightFile,
    dir: &Path,
    trajectory: Option<&(Vec<String>, Vec<Vec<f64>>)>,
    c: &Ctx,
) -> Result<Option<(Vec<String>, Vec<Vec<f64>>)>, InputError> {
    Ok(match &def.aero_table {
        Some(t) => {
            let p = dir.join(&t.file);
            let table = read_aero_table(&p)?;
            let traj = trajectory
                .as_ref()
                .map(|(n, _)| n.clone())
                .unwrap_or_default();
            if !traj.iter().any(|n| n == "mach") {
                return Err(c.err(
                    "aero_table",
                    "aero coefficients against Mach need a [trajectory] with a mach column",
                ));
            }
            if let Some(n) = table.0.iter().skip(1).find(|n| traj.contains(n)) {
                return Err(c.err(
                    "aero_table",
                    format!("{n} is given by both the trajectory and the aero table"),
                ));
            }
            Some(table)
        }
        None => {
            if trajectory
                .as_ref()
                .is_some_and(|(n, _)| n.iter().any(|x| x == "mach"))
            {
                return Err(c.err(
                    "trajectory",
                    "the trajectory's mach column is used only with an [aero_table]; give one or drop the column",
                ));
            }
            None
        }
    })
}

/// Propellant-consumed interpolation: the trajectory's mass at each state's time
/// must be the state's own, and the mass must fall from state to state; a mass column
/// without it is refused.
fn check_propellant(
    def: &FlightFile,
    trajectory: Option<&(Vec<String>, Vec<Vec<f64>>)>,
    states: &[(f64, String, VehicleFile)],
    state_mass_kg: &[f64],
    c: &Ctx,
) -> Result<(), InputError> {
    let has_mass = trajectory
        .as_ref()
        .is_some_and(|(n, _)| n.iter().any(|x| x == "mass_kg"));
    match (def.interpolate_in, has_mass) {
        (crate::schema::flight::InterpolateIn::Propellant, false) => {
            return Err(c.err(
                "interpolate_in",
                "propellant needs a [trajectory] with a mass_kg column (the vehicle mass against time)",
            ))
        }
        (crate::schema::flight::InterpolateIn::Time, true) => {
            return Err(c.err(
                "trajectory",
                "the trajectory's mass_kg column is used only with interpolate_in = \"propellant\"; set it or drop the column",
            ))
        }
        (crate::schema::flight::InterpolateIn::Propellant, true) => {
            let (names, cols) = trajectory.as_ref().expect("checked");
            let mi = names.iter().position(|x| x == "mass_kg").expect("checked");
            for (k, (t, vname, _)) in states.iter().enumerate() {
                let m = table_at(&cols[0], &cols[mi], *t).ok_or_else(|| {
                    c.err("trajectory", format!("no row covers mass state {k} at {t} s"))
                })?;
                let own = state_mass_kg[k];
                if (m - own).abs() > 1e-6 * own {
                    return Err(c.err(
                        format!("mass_states[{k}]"),
                        format!("{vname}: total mass {own} kg, but the trajectory's mass_kg at {t} s is {m} kg (they must agree to 1e-6)"),
                    ));
                }
                if k > 0 && own >= state_mass_kg[k - 1] {
                    return Err(c.err(
                        format!("mass_states[{k}]"),
                        format!("{vname}: {own} kg is not less than the previous state's {} kg (propellant interpolation needs the mass to fall)", state_mass_kg[k - 1]),
                    ));
                }
            }
        }
        _ => {}
    }
    Ok(())
}

/// Mass state k's file (the previous state's when it names none), read with its
/// `set` overrides applied: (name in messages, definition, beam modes).
fn state_definition(
    ms: &crate::schema::flight::MassState,
    k: usize,
    dir: &Path,
    last_file: &mut Option<String>,
    c: &Ctx,
) -> Result<(String, VehicleFile, Option<crate::model::beam::BeamModes>), InputError> {
    let file = match (&ms.vehicle, last_file.as_ref()) {
        (Some(f), _) => f.clone(),
        (None, Some(f)) => f.clone(),
        (None, None) => {
            return Err(c.err(
                format!("mass_states[{k}].vehicle"),
                "the first mass state needs a vehicle file (later ones default to the previous state's)",
            ))
        }
    };
    *last_file = Some(file.clone());
    let vp = dir.join(&file);
    let (mut vdef, beam) = load_definition_and_beam(&vp)?;
    let vname = if ms.set.is_empty() {
        vp.display().to_string()
    } else {
        format!("{} with mass_states[{k}].set", vp.display())
    };
    if !ms.set.is_empty() {
        let mut sets = Vec::new();
        for (p, x) in &ms.set {
            let x = serde_json::to_value(x)
                .map_err(|e| c.err(format!("mass_states[{k}].set.{p}"), e.to_string()))?;
            sets.push((p.clone(), x));
        }
        vdef = with_paths(&vdef, sets, c, &format!("mass_states[{k}].set"))?;
    }
    Ok((vname, vdef, beam))
}
