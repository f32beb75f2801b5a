//! The `[control]` section of a vehicle file: loops, filters, mixing, actuators and
//! margin criteria as written (validated into [`crate::model::control::ControlSystem`]).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
/// A rotation axis of the base body.
pub enum Axis {
    /// Roll, about x.
    Roll,
    /// Pitch, about y.
    Pitch,
    /// Yaw, about z.
    Yaw,
}

impl Axis {
    /// 0, 1, 2 for roll, pitch, yaw.
    pub fn index(self) -> usize {
        match self {
            Axis::Roll => 0,
            Axis::Pitch => 1,
            Axis::Yaw => 2,
        }
    }
    /// "roll", "pitch" or "yaw".
    pub fn name(self) -> &'static str {
        match self {
            Axis::Roll => "roll",
            Axis::Pitch => "pitch",
            Axis::Yaw => "yaw",
        }
    }
    pub(crate) fn letter(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }
}

/// `[control]` in a vehicle file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlDef {
    /// One loop per controlled axis.
    pub loops: Vec<LoopDef>,
    /// The servo actuators, one per driven hinge axis.
    pub actuators: Vec<ActuatorDef>,
    #[serde(default)]
    /// Criteria of the mode classification (gain and phase stabilization).
    pub criteria: Criteria,
    /// Padé order used for delays in state-space and eigenvalue work.
    #[serde(default = "default_pade")]
    pub pade_order: usize,
}

fn default_pade() -> usize {
    4
}

/// Thresholds for classifying flex and slosh modes.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Criteria {
    /// A mode whose peak loop gain is at or below this is gain stabilized, dB.
    #[serde(default = "default_gs")]
    pub gain_stabilized_db: f64,
    /// A mode above the gain threshold is phase stabilized when its phase margin is at
    /// least this, deg.
    #[serde(default = "default_ps")]
    pub phase_stabilized_deg: f64,
}

fn default_gs() -> f64 {
    -6.0
}
fn default_ps() -> f64 {
    30.0
}

impl Default for Criteria {
    fn default() -> Self {
        Criteria {
            gain_stabilized_db: default_gs(),
            phase_stabilized_deg: default_ps(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// A sensor's share of a blended loop signal.
pub struct SensorWeight {
    /// Sensor name.
    pub sensor: String,
    #[serde(default = "one")]
    /// Weight of its channel on the loop's axis (the blend is the weighted sum).
    pub weight: f64,
}

fn one() -> f64 {
    1.0
}

/// One axis loop: c = −F_cmd( k_p F_att(θ̂) + k_d F_rate(ω̂) + k_i ∫F_att(θ̂) ), then the
/// loop delay. Signs: a positive axis command must make a positive moment about the
/// axis (set by the mixing coefficients), so positive gains stabilize.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopDef {
    /// The axis the loop controls.
    pub axis: Axis,
    /// Blended attitude: Σ weight · (attitude sensor's channel about this axis).
    #[serde(default)]
    pub attitude: Vec<SensorWeight>,
    /// Blended rate: Σ weight · (rate gyro's channel about this axis).
    #[serde(default)]
    pub rate: Vec<SensorWeight>,
    /// Attitude gain, rad of command per rad.
    pub kp: f64,
    /// Rate gain, s.
    #[serde(default)]
    pub kd: f64,
    /// Integral gain, 1/s.
    #[serde(default)]
    pub ki: f64,
    #[serde(default)]
    /// Pure delay of the loop's command, s.
    pub delay_s: f64,
    #[serde(default)]
    /// Filter sections on the blended attitude signal, in series.
    pub attitude_filter: Vec<Filter>,
    #[serde(default)]
    /// Filter sections on the blended rate signal, in series.
    pub rate_filter: Vec<Filter>,
    /// Filter on the axis command (bending filters usually sit here).
    #[serde(default)]
    pub command_filter: Vec<Filter>,
}

/// A cascaded filter section.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Filter {
    /// 1/(τ s + 1)
    Lag {
        /// Time constant τ, s.
        tau_s: f64,
    },
    /// (τ₁ s + 1)/(τ₂ s + 1)
    LeadLag {
        /// Lead time constant τ₁, s.
        lead_s: f64,
        /// Lag time constant τ₂, s.
        lag_s: f64,
    },
    /// ω²/(s² + 2ζω s + ω²)
    Lowpass2 {
        /// Corner frequency ω/2π, Hz.
        freq_hz: f64,
        /// Damping ratio ζ.
        damping: f64,
    },
    /// (s² + 2ζ_n ω s + ω²)/(s² + 2ζ_d ω s + ω²)
    Notch {
        /// Notch frequency, Hz.
        freq_hz: f64,
        /// Numerator damping ζ_n (depth: ζ_n/ζ_d at the notch).
        damping_num: f64,
        /// Denominator damping ζ_d (width).
        damping_den: f64,
    },
    /// num(s)/den(s), descending powers of s.
    Tf {
        /// Numerator coefficients, descending powers of s.
        num: Vec<f64>,
        /// Denominator coefficients, descending powers of s.
        den: Vec<f64>,
    },
}

/// A servo actuator on one effector hinge axis.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorDef {
    /// The effector whose hinge the actuator drives.
    pub effector: String,
    /// The hinge axis by name (e.g. pitch).
    pub hinge: String,
    /// Servo stiffness K_a, N m/rad (or give bandwidth_hz and damping_ratio).
    #[serde(default)]
    pub stiffness_n_m_rad: Option<f64>,
    /// Servo damping C_a, N m s/rad.
    #[serde(default)]
    pub damping_n_m_s_rad: Option<f64>,
    /// Fixed-base bandwidth ω_a: K_a = J ω_a², C_a = 2 ζ_a ω_a J with J the effector
    /// inertia about the hinge axis.
    #[serde(default)]
    pub bandwidth_hz: Option<f64>,
    #[serde(default)]
    /// Damping ratio ζ_a with `bandwidth_hz`.
    pub damping_ratio: Option<f64>,
    /// First-order command lag, s.
    #[serde(default)]
    pub lag_s: f64,
    /// Pure delay on the command, s.
    #[serde(default)]
    pub delay_s: f64,
    /// Position limit of the servo, rad: its command is held within ±this (nonlinear
    /// simulations only; the linear analysis is the small-signal model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_limit_rad: Option<f64>,
    /// Rate limit of the servo, rad/s: the deflection rate the servo asks for,
    /// (K_a/C_a)·(command − deflection), is held within ±this (needs C_a > 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_limit_rad_s: Option<f64>,
    /// Hinge-torque limit of the servo, N m: its torque is held within ±this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_limit_n_m: Option<f64>,
    /// This actuator's row of the mixing matrix: deflection (rad) per unit command of
    /// each axis.
    pub mix: BTreeMap<Axis, f64>,
}

// Definition paths (`crate::schema::path`) address these records by the names the
// file uses.
use crate::schema::path::{opaque_nodes, record_node, Node};
opaque_nodes!(Axis);
record_node!(ControlDef {
    "loops" => loops, "actuators" => actuators, "criteria" => criteria, "pade_order" => pade_order,
});
record_node!(Criteria {
    "gain_stabilized_db" => gain_stabilized_db, "phase_stabilized_deg" => phase_stabilized_deg,
});
record_node!(SensorWeight { "sensor" => sensor, "weight" => weight });
record_node!(LoopDef {
    "axis" => axis, "attitude" => attitude, "rate" => rate, "kp" => kp, "kd" => kd,
    "ki" => ki, "delay_s" => delay_s, "attitude_filter" => attitude_filter,
    "rate_filter" => rate_filter, "command_filter" => command_filter,
});
record_node!(ActuatorDef {
    "effector" => effector, "hinge" => hinge, "stiffness_n_m_rad" => stiffness_n_m_rad,
    "damping_n_m_s_rad" => damping_n_m_s_rad, "bandwidth_hz" => bandwidth_hz,
    "damping_ratio" => damping_ratio, "lag_s" => lag_s, "delay_s" => delay_s, "mix" => mix,
    "position_limit_rad" => position_limit_rad, "rate_limit_rad_s" => rate_limit_rad_s,
    "torque_limit_n_m" => torque_limit_n_m,
});

impl Node for Filter {
    fn field(&mut self, key: &str) -> Option<&mut dyn Node> {
        Some(match (self, key) {
            (Filter::Lag { tau_s }, "tau_s") => tau_s,
            (Filter::LeadLag { lead_s, .. }, "lead_s") => lead_s,
            (Filter::LeadLag { lag_s, .. }, "lag_s") => lag_s,
            (Filter::Lowpass2 { freq_hz, .. }, "freq_hz") => freq_hz,
            (Filter::Lowpass2 { damping, .. }, "damping") => damping,
            (Filter::Notch { freq_hz, .. }, "freq_hz") => freq_hz,
            (Filter::Notch { damping_num, .. }, "damping_num") => damping_num,
            (Filter::Notch { damping_den, .. }, "damping_den") => damping_den,
            (Filter::Tf { num, .. }, "num") => num,
            (Filter::Tf { den, .. }, "den") => den,
            _ => return None,
        })
    }
}

/// An actuator's mix row, by axis name.
impl Node for BTreeMap<Axis, f64> {
    fn field(&mut self, key: &str) -> Option<&mut dyn Node> {
        let axis = [Axis::Roll, Axis::Pitch, Axis::Yaw]
            .into_iter()
            .find(|a| a.name() == key)?;
        self.get_mut(&axis).map(|x| x as &mut dyn Node)
    }
}
