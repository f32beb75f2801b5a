//! A loaded study: its file (the `schema::study` definitions), checked, with every
//! vehicle it names loaded and validated.

use std::path::Path;

use crate::model::vehicle::{self, VehicleError, VehicleFile};

pub use crate::schema::study::{Requirement, StudyFile};

/// A loaded study: its text (for hashing), directory and the nominal vehicle files.
#[derive(Debug, Clone)]
pub struct Study {
    /// The study file's path, as given.
    pub path: String,
    /// The study file's text (hashed into the dataset's identity).
    pub text: String,
    /// The study as parsed and checked ([`Study::definition`]).
    file: StudyFile,
    /// Every analysed vehicle, in order: one per plain condition, one per flight time
    /// of a flight condition.
    pub vehicles: Vec<StudyCondition>,
}

/// One analysed vehicle of a study: a vehicle file's condition, or a flight at one
/// flight time.
#[derive(Debug, Clone)]
pub struct StudyCondition {
    /// The vehicle (or flight) file, as the study names it, joined to its directory.
    pub path: String,
    /// The nominal definition (a flight's: interpolated at `t_s`): what the sampler
    /// disperses.
    pub nominal: VehicleFile,
    /// The condition's index in `nominal`.
    pub cond: usize,
    /// The name in the dataset's `condition` column: the vehicle's condition name, or
    /// the flight's name at every one of its times.
    pub name: String,
    /// The flight time, for a flight condition.
    pub t_s: Option<f64>,
    /// The flight, on the first time of a flight condition when the study has a
    /// `[simulation]`: the one time-varying simulation of the condition runs there.
    pub sim_flight: Option<std::sync::Arc<crate::model::flight::Flight>>,
}

/// Most samples per chunk (a chunk's results are held in memory until written).
pub const MAX_CHUNK_SAMPLES: u64 = 10_000;

/// A study name as one safe directory name: characters other than ASCII letters,
/// digits, `-`, `_` and `.` become `_`, leading dots go (no `..`, no hidden or absolute
/// path), and an empty result is `study`. The default output directory is
/// `results/<this>`.
pub fn dir_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    let s = s.trim_start_matches('.');
    if s.is_empty() {
        "study".into()
    } else {
        s.to_string()
    }
}

/// FNV-1a 64 of the study text: identifies a dataset's study.
pub fn text_hash(s: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.as_bytes() {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

impl Study {
    /// The study definition as parsed and checked.
    pub fn definition(&self) -> &StudyFile {
        &self.file
    }

    /// Loop-breaking point and frequency grid of the margins analysis.
    pub fn analysis_settings(
        &self,
    ) -> (
        crate::frequency::loops::BreakAt,
        crate::frequency::margins::GridOptions,
    ) {
        let a = &self.file.analysis;
        let at = a.break_at;
        (
            at,
            crate::frequency::margins::GridOptions {
                f_min_hz: a.f_min_hz,
                f_max_hz: a.f_max_hz,
                n_points: a.n_points,
            },
        )
    }

    /// Reads the study file and every vehicle it names, and checks them.
    pub fn load(path: &Path) -> Result<Study, VehicleError> {
        let text = std::fs::read_to_string(path).map_err(|source| VehicleError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Study::from_text(&text, path)
    }

    /// A study from its text, as if read from `path` (relative vehicle and flight
    /// files resolve against its folder; errors name it).
    pub fn from_text(text: &str, path: &Path) -> Result<Study, VehicleError> {
        let text = text.to_string();
        let name = path.display().to_string();
        let def: StudyFile = vehicle::parse_toml_as(&text, &name)?;
        let inv = |field: &str, reason: String| {
            VehicleError::Invalid(crate::schema::FieldError {
                path: name.clone(),
                field: field.into(),
                reason,
            })
        };
        check_settings(&def, &inv)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut vehicles = Vec::new();
        // (condition name, the channels its time histories hold).
        let mut stored: Vec<(String, Vec<String>)> = Vec::new();
        for (ci, c) in def.conditions.iter().enumerate() {
            let f = format!("conditions[{ci}]");
            // (path, vehicle, condition index, t_s, flight to simulate) per analysed
            // vehicle.
            type Here = (
                String,
                crate::model::vehicle::Vehicle,
                usize,
                Option<f64>,
                Option<std::sync::Arc<crate::model::flight::Flight>>,
            );
            let mut here: Vec<Here> = Vec::new();
            let mut cname = None;
            match (&c.vehicle, &c.flight) {
                (Some(vp), None) => {
                    if c.times_s.is_some() {
                        return Err(inv(
                            &format!("{f}.times_s"),
                            "times_s needs a flight, not a vehicle".into(),
                        ));
                    }
                    let vp = dir.join(vp);
                    let v = with_set(vehicle::load(&vp)?, &def, &name)?;
                    let k = v.condition_index(c.condition.as_deref())?;
                    here.push((vp.display().to_string(), v, k, None, None));
                }
                (None, Some(fp)) => {
                    if c.condition.is_some() {
                        return Err(inv(
                            &format!("{f}.condition"),
                            "a flight has one condition per flight time; give times_s".into(),
                        ));
                    }
                    let fpath = dir.join(fp);
                    let flight = crate::model::flight::Flight::load(&fpath)?;
                    cname = Some(flight.name.clone());
                    let times = match (c.times_s.as_deref(), &def.simulation) {
                        (Some(times), _) => crate::schema::flight::parse_times(times)
                            .map_err(|e| inv(&format!("{f}.times_s"), e.to_string()))?,
                        // A simulation only: the condition is the flight at its start.
                        (None, Some(sd)) if !def.analysis.margins => {
                            vec![sd.start_s.ok_or_else(|| {
                                inv(
                                    "simulation.start_s",
                                    format!("a simulation over the flight {} needs the flight time it starts at, s", fpath.display()),
                                )
                            })?]
                        }
                        (None, _) => {
                            return Err(inv(
                                &format!("{f}.times_s"),
                                "a flight condition needs times_s (start:step:end or a list), s"
                                    .into(),
                            ))
                        }
                    };
                    if !def.set.is_empty() && def.simulation.is_some() {
                        return Err(inv(
                            "set",
                            format!("the time-varying simulation over the flight {} reads the flight's mass states, which [[set]] does not edit: set the values in the mass-state files", fpath.display()),
                        ));
                    }
                    let sim = def
                        .simulation
                        .as_ref()
                        .map(|_| std::sync::Arc::new(flight.clone()));
                    for (i, t) in times.into_iter().enumerate() {
                        let v = with_set(flight.vehicle_at(t)?, &def, &name)?;
                        let sf = if i == 0 { sim.clone() } else { None };
                        here.push((fpath.display().to_string(), v, 0, Some(t), sf));
                    }
                }
                _ => {
                    return Err(inv(&f, "give exactly one of vehicle and flight".into()));
                }
            }
            for (vp, v, k, t_s, sim_flight) in here {
                // The nominal vehicle's control was checked when it was validated, so a
                // bad gain or filter is refused before the run, not found in every
                // sample's rejection message.
                if v.control().is_none() && def.analysis.margins {
                    return Err(inv(
                        "conditions",
                        format!("{vp}: margins need a [control] section in the vehicle"),
                    ));
                }
                let cond_name = cname
                    .clone()
                    .unwrap_or_else(|| v.definition().conditions[k].name.clone());
                if let Some(names) = simulation_channels(
                    &def,
                    (&v, k, t_s),
                    sim_flight.as_deref(),
                    (&name, dir),
                    &vp,
                    &inv,
                )? {
                    stored.push((cond_name.clone(), names));
                }
                if !def.analysis.margins && def.simulation.is_none() {
                    return Err(inv(
                        "analysis",
                        "nothing to run: margins = false and no [simulation]".into(),
                    ));
                }
                vehicles.push(StudyCondition {
                    path: vp,
                    nominal: v.into_definition(),
                    cond: k,
                    name: cond_name,
                    t_s,
                    sim_flight,
                });
            }
        }
        check_channel_requirements(&def, &stored).map_err(|(f, m)| inv(&f, m))?;
        check_chunk_rows(&def, vehicles.len()).map_err(|m| inv("output.chunk_samples", m))?;
        Ok(Study {
            path: name,
            text: text.clone(),
            file: def,
            vehicles,
        })
    }
}

/// `v` with the study's `[[set]]` values in place, validated (errors name the study
/// file and `set.<path>`).
fn with_set(
    v: crate::model::vehicle::Vehicle,
    def: &StudyFile,
    study: &str,
) -> Result<crate::model::vehicle::Vehicle, VehicleError> {
    if def.set.is_empty() {
        return Ok(v);
    }
    let sets = def.set.iter().map(|s| (s.path.clone(), s.value.clone()));
    v.with_values_named(sets, study, "set")
}

/// Most result rows (condition results and time-history rows) a chunk may hold.
pub const MAX_CHUNK_ROWS: f64 = 2.0e7;

/// A chunk's results (every condition, every output time) are held in memory until
/// written: bounded before the run starts.
fn check_chunk_rows(def: &StudyFile, conditions: usize) -> Result<(), String> {
    let per_condition = 1.0
        + def
            .simulation
            .as_ref()
            .map_or(0.0, |s| (s.duration_s / s.output_dt_s).max(0.0) + 1.0);
    let rows = def.output.chunk_samples as f64 * conditions as f64 * per_condition;
    if rows > MAX_CHUNK_ROWS {
        return Err(format!(
            "{} samples per chunk × {conditions} conditions × {per_condition:.0} rows each is {rows:.3e} rows held in memory per chunk, more than {MAX_CHUNK_ROWS:.0e}; lower output.chunk_samples (or analyse fewer flight times)",
            def.output.chunk_samples
        ));
    }
    Ok(())
}

/// The statistics a requirement on a time-history channel can judge.
pub const CHANNEL_METRICS: [&str; 4] = ["max_abs", "max", "min", "mean"];

/// A requirement on a time-history channel: a known statistic, no loop or mode filter,
/// and a channel every condition it covers stores. Returns (field, reason).
fn check_channel_requirements(
    def: &StudyFile,
    stored: &[(String, Vec<String>)],
) -> Result<(), (String, String)> {
    for (i, r) in def.requirements.iter().enumerate() {
        let Some(ch) = &r.channel else { continue };
        let f = format!("requirements[{i}]");
        if !CHANNEL_METRICS.contains(&r.metric.as_str()) {
            return Err((
                format!("{f}.metric"),
                format!(
                    "'{}' is not a statistic of a time-history channel (known: {})",
                    r.metric,
                    CHANNEL_METRICS.join(", ")
                ),
            ));
        }
        for (what, set) in [("loop", r.loop_name.is_some()), ("mode", r.mode.is_some())] {
            if set {
                return Err((
                    format!("{f}.{what}"),
                    "a requirement on a time-history channel has no loop or mode".into(),
                ));
            }
        }
        if def.simulation.is_none() {
            return Err((
                format!("{f}.channel"),
                format!("'{ch}': the study has no [simulation], so no time histories"),
            ));
        }
        let mut matched = false;
        for (cond, names) in stored {
            if r.condition.as_ref().is_some_and(|c| c != cond) {
                continue;
            }
            matched = true;
            if ch == "t" || !names.iter().any(|n| n == ch) {
                return Err((
                    format!("{f}.channel"),
                    format!(
                        "'{ch}' is not a channel the time histories of condition '{cond}' hold (they hold: {})",
                        names[1..].join(", ")
                    ),
                ));
            }
        }
        if !matched {
            return Err((
                format!("{f}.condition"),
                format!(
                    "no simulated condition '{}'",
                    r.condition.as_deref().unwrap_or("")
                ),
            ));
        }
    }
    Ok(())
}

/// The study's own settings: at least one condition, a chunk size within bounds, a
/// frequency grid, and requirements with probability and confidence in (0, 1), a
/// finite limit and an ordered flight phase.
fn check_settings(
    def: &StudyFile,
    inv: &dyn Fn(&str, String) -> VehicleError,
) -> Result<(), VehicleError> {
    if def.conditions.is_empty() {
        return Err(inv(
            "conditions",
            "a study needs at least one flight condition".into(),
        ));
    }
    // A chunk's results are held in memory until written.
    if !(1..=MAX_CHUNK_SAMPLES).contains(&def.output.chunk_samples) {
        return Err(inv(
            "output.chunk_samples",
            format!(
                "{}: must be 1–{MAX_CHUNK_SAMPLES}",
                def.output.chunk_samples
            ),
        ));
    }
    if !(def.analysis.f_min_hz > 0.0
        && def.analysis.f_max_hz > def.analysis.f_min_hz
        && def.analysis.n_points >= 10)
    {
        return Err(inv(
            "analysis",
            "need 0 < f_min_hz < f_max_hz and n_points ≥ 10".into(),
        ));
    }
    check_subset(def, inv)?;
    let mut names = std::collections::BTreeSet::new();
    for (i, r) in def.requirements.iter().enumerate() {
        let f = format!("requirements[{i}]");
        if !names.insert(r.name.as_str()) {
            return Err(inv(
                &format!("{f}.name"),
                format!(
                    "'{}' is the name of an earlier requirement (check's rows are found by name)",
                    r.name
                ),
            ));
        }
        if !(r.probability > 0.0 && r.probability < 1.0 && r.confidence > 0.0 && r.confidence < 1.0)
        {
            return Err(inv(
                &f,
                "probability and confidence must lie strictly between 0 and 1".into(),
            ));
        }
        if !r.limit.is_finite() {
            return Err(inv(&format!("{f}.limit"), "must be finite".into()));
        }
        if let Some([a, b]) = r.t_range_s {
            if !(a.is_finite() && b.is_finite() && a <= b) {
                return Err(inv(
                    &format!("{f}.t_range_s"),
                    format!("[{a}, {b}]: needs finite from ≤ to, s"),
                ));
            }
        }
    }
    Ok(())
}

/// `scheme = "subset"` and `[subset]` go together; its requirement is one of the
/// study's on a margins or modes metric, p0 makes whole chains of the samples per
/// level, and there are levels to run and a space to run them in.
fn check_subset(
    def: &StudyFile,
    inv: &dyn Fn(&str, String) -> VehicleError,
) -> Result<(), VehicleError> {
    use crate::schema::dispersion::Scheme;
    let sub = match (&def.subset, def.scheme == Scheme::Subset) {
        (None, false) => return Ok(()),
        (Some(_), false) => {
            return Err(inv(
                "subset",
                "[subset] needs scheme = \"subset\"".into(),
            ))
        }
        (None, true) => {
            return Err(inv(
                "scheme",
                "scheme = \"subset\" needs a [subset] table naming the requirement (requirement = \"…\")".into(),
            ))
        }
        (Some(s), true) => s,
    };
    let Some(req) = def.requirements.iter().find(|r| r.name == sub.requirement) else {
        return Err(inv(
            "subset.requirement",
            format!(
                "no requirement named '{}' (requirements: {})",
                sub.requirement,
                def.requirements
                    .iter()
                    .map(|r| r.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    };
    if req.channel.is_some() {
        return Err(inv(
            "subset.requirement",
            format!(
                "'{}' is on a time-history channel: subset simulation runs on margins and modes requirements",
                req.name
            ),
        ));
    }
    if crate::study::dispersion::subset_chains(def.samples as usize, sub.p0).is_none() {
        return Err(inv(
            "subset.p0",
            format!(
                "{} with samples = {} points per level: p0 must be in (0, 0.5] with 1/p0 and p0 * samples whole numbers",
                sub.p0, def.samples
            ),
        ));
    }
    if !(1..=100).contains(&sub.max_levels) {
        return Err(inv(
            "subset.max_levels",
            format!(
                "{}: must be 1–100 (p0^100 is beyond any probability)",
                sub.max_levels
            ),
        ));
    }
    if def.simulation.is_some() {
        return Err(inv(
            "simulation",
            "scheme = \"subset\" runs the margins and modes analyses only (the chains' states are points of the standard-normal space, not samples of the sampler a simulation draws from): remove [simulation]".into(),
        ));
    }
    if def.dispersions.is_empty() {
        return Err(inv(
            "dispersions",
            "scheme = \"subset\" needs dispersions: there is no space to run chains in".into(),
        ));
    }
    Ok(())
}

/// The channels a condition's simulation stores, found by building it once (its
/// definition's errors surface at load); None without a `[simulation]`.
fn simulation_channels(
    def: &StudyFile,
    (v, k, t_s): (&crate::model::vehicle::Vehicle, usize, Option<f64>),
    sim_flight: Option<&crate::model::flight::Flight>,
    (name, dir): (&str, &Path),
    vp: &str,
    inv: &dyn Fn(&str, String) -> VehicleError,
) -> Result<Option<Vec<String>>, VehicleError> {
    let sim_check = match (&def.simulation, sim_flight, t_s) {
        (Some(sd), Some(fl), _) => {
            // Builds the first knot: the definition's errors surface here.
            let at: crate::sim::varying::VehicleAt = Box::new(|t| Ok(fl.tracked_vehicle_at(t)?));
            Some(
                crate::sim::varying::flight_system(fl, sd, name, dir, at)
                    .map(|s| s.stored_channels()),
            )
        }
        (Some(sd), None, None) => Some(
            crate::sim::simulate::Simulation::new(
                &v.condition(k)?,
                sd,
                &Default::default(),
                name,
                dir,
            )
            .map(|s| s.stored_channels()),
        ),
        _ => None,
    };
    sim_check
        .map(|r| {
            r.map_err(|e| match e {
                crate::sim::simulate::SimError::Input(f) => {
                    inv(&format!("simulation.{}", f.field), f.reason)
                }
                other => inv("simulation", format!("{vp}: {other}")),
            })
        })
        .transpose()
}
