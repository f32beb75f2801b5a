//! A loaded study: its file (the `schema::study` definitions), checked, with every
//! vehicle it names loaded and validated.

use std::path::Path;

use crate::model::vehicle::{self, VehicleError, VehicleFile};

pub use crate::schema::study::*;

/// A loaded study: its text (for hashing), directory and the nominal vehicle files.
#[derive(Debug, Clone)]
pub struct Study {
    /// The study file's path, as given.
    pub path: String,
    /// The study file's text (hashed into the dataset's identity).
    pub text: String,
    /// The study as parsed.
    pub def: StudyFile,
    /// (vehicle file path as given, parsed definition, condition index)
    pub vehicles: Vec<(String, VehicleFile, usize)>,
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
    /// Loop-breaking point and frequency grid of the margins analysis.
    pub fn analysis_settings(
        &self,
    ) -> (
        crate::frequency::loops::BreakAt,
        crate::frequency::margins::GridOptions,
    ) {
        let a = &self.def.analysis;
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
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| VehicleError::Io {
            path: name.clone(),
            source,
        })?;
        let def: StudyFile = vehicle::parse_toml_as(&text, &name)?;
        let inv = |field: &str, reason: String| {
            VehicleError::Invalid(crate::schema::FieldError {
                path: name.clone(),
                field: field.into(),
                reason,
            })
        };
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
        for (i, r) in def.requirements.iter().enumerate() {
            let f = format!("requirements[{i}]");
            if !(r.probability > 0.0 && r.probability < 1.0)
                || !(r.confidence > 0.0 && r.confidence < 1.0)
            {
                return Err(inv(
                    &f,
                    "probability and confidence must lie strictly between 0 and 1".into(),
                ));
            }
            if !r.limit.is_finite() {
                return Err(inv(&format!("{f}.limit"), "must be finite".into()));
            }
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut vehicles = Vec::new();
        for c in &def.conditions {
            let vp = dir.join(&c.vehicle);
            let v = vehicle::load(&vp)?;
            let k = v.condition_index(c.condition.as_deref())?;
            // The nominal vehicle's control is checked here, as `flexmc margins` checks
            // it, so a bad gain or filter is refused before the run, not found in every
            // sample's rejection message.
            if let (Some(c), true) = (&v.def.control, def.analysis.margins) {
                crate::model::control::validate(&v, c).map_err(VehicleError::Invalid)?;
            }
            if v.def.control.is_none() && def.analysis.margins {
                return Err(inv(
                    "conditions",
                    format!(
                        "{}: margins need a [control] section in the vehicle",
                        vp.display()
                    ),
                ));
            }
            if let Some(sd) = &def.simulation {
                crate::sim::simulate::Simulation::new(&v, k, sd, &Default::default(), &name, dir)
                    .map_err(|e| match e {
                    crate::sim::simulate::SimError::Input(f) => {
                        inv(&format!("simulation.{}", f.field), f.reason)
                    }
                    other => inv("simulation", format!("{}: {other}", vp.display())),
                })?;
            }
            if !def.analysis.margins && def.simulation.is_none() {
                return Err(inv(
                    "analysis",
                    "nothing to run: margins = false and no [simulation]".into(),
                ));
            }
            vehicles.push((vp.display().to_string(), v.def, k));
        }
        Ok(Study {
            path: name,
            text: text.clone(),
            def,
            vehicles,
        })
    }
}
