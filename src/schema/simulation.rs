//! The `[simulation]` section of a study (and `flexmc simulate --sim`): duration,
//! integrator, command inputs, gust, initial values, kept channels; and the
//! `TYPE:key=value,...` specs of the command line.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// A simulation: `[simulation]` in a study, or built from `flexmc simulate` flags.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimDef {
    /// Simulated time, s.
    pub duration_s: f64,
    /// Output grid spacing, s.
    #[serde(default = "default_output_dt")]
    pub output_dt_s: f64,
    #[serde(default)]
    /// The integrator (default RK4 with 1 ms steps).
    pub integrator: IntegratorDef,
    /// Command profiles added to actuator commands (before the actuator's delay and lag).
    #[serde(default)]
    pub inputs: Vec<InputDef>,
    /// Initial values by channel name (`q_rad_s`, `roll_rad` as a 3-2-1 Euler angle,
    /// `engine_pitch_rad`, `bend1_pitch_eta`, `fuel_y_m`, `pos_x_m`, …); others zero.
    #[serde(default)]
    pub initial: BTreeMap<String, f64>,
    #[serde(default)]
    /// A 1-cosine gust.
    pub gust: Option<GustDef>,
    /// A wind profile from a table, added to the gust.
    #[serde(default)]
    pub wind: Option<WindDef>,
    /// Close the flight-control loops (default: when the vehicle has `[control]`).
    /// Open loop, the servos still hold and follow the input profiles.
    #[serde(default)]
    pub closed_loop: Option<bool>,
    /// Channels written (empty: all); `t` always comes first.
    #[serde(default)]
    pub keep: Vec<String>,
    /// Keep every n-th output row (1: all).
    #[serde(default = "one")]
    pub decimate: usize,
    /// Over a flight: the flight time at which the simulation starts, s (it runs
    /// `duration_s` from there, every parameter following the flight time).
    #[serde(default)]
    pub start_s: Option<f64>,
    /// Over a flight: the spacing of the knot times at which the closed loop is built
    /// (plus every breakpoint of the flight's tables), s; default 0.1.
    #[serde(default)]
    pub param_dt_s: Option<f64>,
}

impl SimDef {
    /// A simulation of `duration_s` with every other setting at its default: output
    /// every 0.01 s, RK4 at 1 ms, no inputs, gust or wind, zero initial state, the
    /// loops closed when the vehicle has `[control]`, every channel and row kept.
    pub fn new(duration_s: f64) -> SimDef {
        SimDef {
            duration_s,
            output_dt_s: default_output_dt(),
            integrator: IntegratorDef::default(),
            inputs: Vec::new(),
            initial: BTreeMap::new(),
            gust: None,
            wind: None,
            closed_loop: None,
            keep: Vec::new(),
            decimate: one(),
            start_s: None,
            param_dt_s: None,
        }
    }
}

/// Default knot spacing of a simulation over a flight, s.
pub const DEFAULT_PARAM_DT_S: f64 = 0.1;

fn one() -> usize {
    1
}

fn default_output_dt() -> f64 {
    0.01
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "snake_case", deny_unknown_fields)]
/// The integrator of a simulation.
pub enum IntegratorDef {
    /// Classical Runge–Kutta 4, fixed step.
    Rk4 {
        #[serde(default = "default_dt")]
        /// Step, s (at most the shortest loop or actuator delay).
        dt_s: f64,
    },
    /// Dormand–Prince 5(4) with error control.
    Dopri5 {
        #[serde(default = "default_rtol")]
        /// Relative tolerance.
        rtol: f64,
        #[serde(default = "default_atol")]
        /// Absolute tolerance.
        atol: f64,
        /// Largest step, s (0: unlimited; always capped at the shortest delay).
        #[serde(default)]
        max_step_s: f64,
    },
}

fn default_dt() -> f64 {
    1e-3
}
fn default_rtol() -> f64 {
    1e-8
}
fn default_atol() -> f64 {
    1e-10
}

impl Default for IntegratorDef {
    fn default() -> Self {
        IntegratorDef::Rk4 { dt_s: default_dt() }
    }
}

/// A command profile on one actuator, rad (zero outside its time window).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum InputDef {
    /// A from t0 on.
    Step {
        /// The actuator (effector_hinge) the profile drives.
        actuator: String,
        /// Amplitude, rad.
        amp_rad: f64,
        /// Start time, s.
        #[serde(default)]
        t0_s: f64,
    },
    /// rate·(t − t0) from t0, held after t1.
    Ramp {
        /// The actuator (effector_hinge) the profile drives.
        actuator: String,
        /// Ramp rate, rad/s.
        rate_rad_s: f64,
        /// Start time, s.
        #[serde(default)]
        t0_s: f64,
        /// End time, s (none: open-ended).
        #[serde(default)]
        t1_s: Option<f64>,
    },
    /// A sin(2πf(t − t0) + φ) for t0 ≤ t < t1.
    Sine {
        /// The actuator (effector_hinge) the profile drives.
        actuator: String,
        /// Amplitude, rad.
        amp_rad: f64,
        /// Frequency, Hz.
        freq_hz: f64,
        /// Phase at t0, degrees.
        #[serde(default)]
        phase_deg: f64,
        /// Start time, s.
        #[serde(default)]
        t0_s: f64,
        /// End time, s (none: open-ended).
        #[serde(default)]
        t1_s: Option<f64>,
    },
    /// A sin(2πfτ)·½(1 − cos(2πfτ/N)) for 0 ≤ τ = t − t0 < N/f (the paper's wavelet).
    Wavelet {
        /// The actuator (effector_hinge) the profile drives.
        actuator: String,
        /// Amplitude, rad.
        amp_rad: f64,
        /// Frequency, Hz.
        freq_hz: f64,
        /// Cycles N of the wavelet.
        cycles: f64,
        /// Start time, s.
        #[serde(default)]
        t0_s: f64,
    },
    /// A tabulated series (CSV with a header row, or Parquet), interpolated linearly
    /// and held at its end values. A relative path is relative to the defining file.
    Table {
        /// The actuator (effector_hinge) the profile drives.
        actuator: String,
        /// The table file.
        file: String,
        /// The time column (default `t`).
        #[serde(default = "default_time_column")]
        time_column: String,
        /// The value column, rad.
        column: String,
    },
}

fn default_time_column() -> String {
    "t".into()
}

impl InputDef {
    /// The actuator the profile drives.
    pub fn actuator(&self) -> &str {
        match self {
            InputDef::Step { actuator, .. }
            | InputDef::Ramp { actuator, .. }
            | InputDef::Sine { actuator, .. }
            | InputDef::Wavelet { actuator, .. }
            | InputDef::Table { actuator, .. } => actuator,
        }
    }
}

/// A 1-cosine gust: wind v_g(t) = A/2 (1 − cos(2π(t − t0)/L)) along `direction` for
/// t0 ≤ t ≤ t0 + L, in the trajectory frame (the air-relative velocity is v_T − v_g).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GustDef {
    /// Peak gust velocity, m/s.
    pub amp_m_s: f64,
    /// Gust duration (the 1-cosine period), s.
    pub length_s: f64,
    #[serde(default)]
    /// Start time, s.
    pub t0_s: f64,
    #[serde(default = "default_gust_dir")]
    /// Gust direction in the trajectory frame (the body axes at trim), normalized;
    /// the gust velocity is that of the air, as the wind table's.
    pub direction: [f64; 3],
}

/// A wind profile: a table (CSV with a header row, or Parquet) whose first column is
/// `t` (time from the start of the simulation, s), `t_flight_s` (flight time, for a
/// simulation over a flight) or `altitude_m` (the flight trajectory's altitude at the
/// current flight time: the trajectory needs an `altitude_m` column), and whose other
/// columns are any of `wind_x_m_s`, `wind_y_m_s`, `wind_z_m_s` (wind velocity in the
/// trajectory frame like the gust's; a missing component is zero), or else
/// `wind_speed_m_s` and `wind_from_deg` (a horizontal wind blowing from that
/// direction, deg clockwise from north), projected into the trajectory frame with
/// `heading_deg` and `flight_path_deg` (here, or the flight trajectory's columns of
/// those names). Linear between rows, held at the end rows. A relative path is
/// relative to the defining file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindDef {
    /// The table file.
    pub file: String,
    /// For a wind by speed and direction: the velocity's heading, deg clockwise from
    /// north (default: the flight trajectory's `heading_deg`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_deg: Option<f64>,
    /// For a wind by speed and direction: the velocity's flight-path angle above the
    /// horizon, deg (default: the flight trajectory's `flight_path_deg`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flight_path_deg: Option<f64>,
}

fn default_gust_dir() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// Why a `key=value,...` flag string (`--input`, `--gust`) cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SpecError {
    /// A comma-separated part without `=`.
    #[error("'{part}' is not key=value")]
    NotKeyValue {
        /// The part as given.
        part: String,
    },
    /// A key given twice.
    #[error("'{key}' given twice")]
    Twice {
        /// The key.
        key: String,
    },
    /// An input spec without its `TYPE:` prefix.
    #[error("'{spec}': expected TYPE:key=value,... (types: step, ramp, sine, wavelet, table)")]
    NoType {
        /// The spec as given.
        spec: String,
    },
    /// The keys do not make a valid input or gust.
    #[error("'{spec}': {reason}")]
    Invalid {
        /// The spec as given.
        spec: String,
        /// What the definition's schema says.
        reason: String,
    },
}

/// Parses `key=value,key=value` flags; values are TOML (numbers, `[0,0,1]`) or bare
/// words taken as strings.
pub fn parse_spec(spec: &str) -> Result<toml::Table, SpecError> {
    let mut out = toml::Table::new();
    let mut depth = 0i32;
    let mut start = 0;
    let mut parts = Vec::new();
    for (i, ch) in spec.char_indices() {
        match ch {
            '[' => depth += 1,
            ']' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&spec[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&spec[start..]);
    for p in parts.into_iter().filter(|p| !p.trim().is_empty()) {
        let Some((k, v)) = p.split_once('=') else {
            return Err(SpecError::NotKeyValue {
                part: p.to_string(),
            });
        };
        let (k, v) = (k.trim(), v.trim());
        let value = match format!("v = {v}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(v.into())),
            Err(_) => toml::Value::String(v.to_string()),
        };
        if out.insert(k.to_string(), value).is_some() {
            return Err(SpecError::Twice { key: k.to_string() });
        }
    }
    Ok(out)
}

/// `--input TYPE:key=value,...`, e.g. `wavelet:actuator=engine_pitch,amp_rad=0.001745,freq_hz=2,cycles=3`.
pub fn input_from_spec(spec: &str) -> Result<InputDef, SpecError> {
    let (kind, rest) = spec.split_once(':').ok_or_else(|| SpecError::NoType {
        spec: spec.to_string(),
    })?;
    let mut t = parse_spec(rest)?;
    t.insert("type".into(), toml::Value::String(kind.trim().to_string()));
    toml::Value::Table(t)
        .try_into()
        .map_err(|e: toml::de::Error| SpecError::Invalid {
            spec: spec.to_string(),
            reason: e.message().to_string(),
        })
}

/// `--gust key=value,...`, e.g. `amp_m_s=10,length_s=2,t0_s=1,direction=[0,0,1]`.
pub fn gust_from_spec(spec: &str) -> Result<GustDef, SpecError> {
    toml::Value::Table(parse_spec(spec)?)
        .try_into()
        .map_err(|e: toml::de::Error| SpecError::Invalid {
            spec: spec.to_string(),
            reason: e.message().to_string(),
        })
}

/// `[analysis.sim_margins]`: time-domain margins of every sample at every condition
/// (`flexmc sim-margins` per sample); each setting left out takes the command's
/// default.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimMarginsDef {
    /// Loops tested (empty: every loop).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub loops: Vec<String>,
    /// Peak of the pulse at the loop command, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pulse_rad: Option<f64>,
    /// Duration of the pulse, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pulse_s: Option<f64>,
    /// Comparison window, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_s: Option<f64>,
    /// Windows per trial.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub windows: Option<usize>,
    /// Largest gain change tried, dB.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_gain_db: Option<f64>,
    /// Final gain bracket, dB.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain_tol_db: Option<f64>,
    /// Largest added delay tried, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_delay_s: Option<f64>,
    /// Final delay bracket relative to the margin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_tol: Option<f64>,
    /// RK4 step, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt_s: Option<f64>,
}
