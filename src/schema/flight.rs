//! The flight definition: one vehicle configuration along its ascent, as
//! vehicle files at key flight times (mass states), between which every property is
//! interpolated with the elastic modes tracked from state to state.

use serde::{Deserialize, Serialize};

/// A flight definition file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightFile {
    /// Flight name.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The vehicle at key flight times, in increasing time (at least two).
    pub mass_states: Vec<MassState>,
    /// Mode tracking between neighbouring mass states.
    #[serde(default)]
    pub mode_tracking: ModeTracking,
    /// The flight condition against time, replacing the mass states' conditions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<TrajectoryRef>,
    /// Controller gains and filter parameters against flight time or dynamic pressure,
    /// replacing the mass states' values.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleRef>,
    /// What the mass states are interpolated in: `time` (default) or `propellant`
    /// consumed (the trajectory then gives the vehicle mass `mass_kg` against time).
    #[serde(default)]
    pub interpolate_in: InterpolateIn,
    /// Aero coefficients against Mach (the trajectory then gives `mach`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aero_table: Option<AeroTableRef>,
}

/// `[aero_table]`: a table (CSV or Parquet) of `mach` (strictly increasing) against
/// `cn_alpha` and/or `cp_x_m`; at any time the coefficients are linear in the
/// trajectory's Mach number between rows.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AeroTableRef {
    /// The table, relative to the flight file.
    pub file: String,
}

/// `[schedule]`: a table (CSV or Parquet) whose first column is `t_s` or
/// `dynamic_pressure_pa` (strictly increasing) and whose other columns name one number
/// of the vehicle definition each, e.g. `control.loops[pitch].kp` or
/// `control.loops[yaw].command_filter[1].freq_hz` (a list element by its `name` or
/// `axis`, or by index). At any time each is linear between the rows; the filters keep
/// their structure, only these parameters change.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleRef {
    /// The table, relative to the flight file.
    pub file: String,
}

/// `[trajectory]`: a table (CSV or Parquet, header names with units) of flight time
/// `t_s` against `velocity_m_s` and `dynamic_pressure_pa`, and optionally
/// `axial_force_other_n`, `cn_alpha` and `cp_x_m` (the centre of pressure's x): at any
/// time the vehicle has one condition, these columns interpolated linearly in time
/// and the rest of the condition from the mass states.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryRef {
    /// The table, relative to the flight file.
    pub file: String,
}

/// The vehicle at one flight time: a vehicle file, and/or inline overrides of its
/// numbers.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassState {
    /// Flight time, s.
    pub t_s: f64,
    /// Vehicle file, relative to the flight file (default: the previous state's file;
    /// the first state must name one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<String>,
    /// Inline overrides of the mass-varying fields: definition paths (as in a
    /// schedule: `base.mass_kg`, `slosh[lox1].freq_hz`, `modes[bend1].freq_hz`,
    /// `gridpoints[imu].phi`, `effectors[e_center].thrust_n`) to the value at this
    /// time (a number, or an array for a vector, matrix or mode-shape row set).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub set: std::collections::BTreeMap<String, toml::Value>,
}

/// `[mode_tracking]`: how modes of neighbouring mass states are matched.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModeTracking {
    /// Least modal assurance criterion (0–1) a match must reach.
    #[serde(default = "mac_min")]
    pub mac_min: f64,
}

fn mac_min() -> f64 {
    0.8
}

impl Default for ModeTracking {
    fn default() -> Self {
        ModeTracking { mac_min: mac_min() }
    }
}

/// `interpolate_in`: the variable the mass states are linear in.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InterpolateIn {
    /// Flight time.
    #[default]
    Time,
    /// Propellant consumed: w = (m_a − m(t)) / (m_a − m_b), m(t) the trajectory's
    /// `mass_kg`, m_a and m_b the states' total masses (which the trajectory must match
    /// at the states' times). With a throttle bucket the propellant burnt, not the
    /// time elapsed, sets the tanks' fill.
    Propellant,
}

/// Why a flight-time list cannot be read (each variant holds the text as given).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimesError {
    /// Neither `start:step:end` nor a list of numbers.
    #[error("'{0}': expected start:step:end or a comma-separated list")]
    Syntax(String),
    /// A range with start after end or a non-positive step.
    #[error("'{0}': needs start ≤ end and a positive step")]
    Range(String),
    /// More than a million times.
    #[error("'{0}': more than a million times")]
    TooMany(String),
    /// A time not after the one before it.
    #[error("'{text}': {time} does not follow {after} (times must increase)")]
    NotIncreasing {
        /// The text as given.
        text: String,
        /// The time out of order.
        time: f64,
        /// The time before it.
        after: f64,
    },
}

/// Flight times from `start:step:end` (both ends included when the step divides the
/// span; start + i·step, so whole-second steps give exact whole numbers) or a
/// comma-separated list, increasing.
pub fn parse_times(s: &str) -> Result<Vec<f64>, TimesError> {
    let bad = || TimesError::Syntax(s.to_string());
    let parts: Vec<&str> = s.split(':').collect();
    let out = if parts.len() == 3 {
        let v: Vec<f64> = parts
            .iter()
            .map(|p| p.trim().parse::<f64>().map_err(|_| bad()))
            .collect::<Result<_, _>>()?;
        let (a, step, b) = (v[0], v[1], v[2]);
        if !(a.is_finite() && b.is_finite() && step.is_finite() && step > 0.0 && b >= a) {
            return Err(TimesError::Range(s.to_string()));
        }
        let n = ((b - a) / step + 1e-9).floor() as usize;
        if n >= 1_000_000 {
            return Err(TimesError::TooMany(s.to_string()));
        }
        (0..=n).map(|i| a + i as f64 * step).collect()
    } else {
        s.split(',')
            .map(|p| p.trim().parse::<f64>().map_err(|_| bad()))
            .collect::<Result<Vec<_>, _>>()?
    };
    if out.is_empty() || !out.iter().all(|t| t.is_finite()) {
        return Err(bad());
    }
    // Each time once, in order: a repeated time would count its samples twice in the
    // margins envelopes.
    if let Some(w) = out.windows(2).find(|w| w[1] <= w[0]) {
        return Err(TimesError::NotIncreasing {
            text: s.to_string(),
            time: w[1],
            after: w[0],
        });
    }
    Ok(out)
}
