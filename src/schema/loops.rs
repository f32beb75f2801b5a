//! Loop files for `flexmc loop-margins`, as written: a state-space loop (the
//! JSON `flexmc linearize --loops` writes, or TOML with the same fields) or transfer
//! functions (`num`/`den` or `zeros`/`poles`/`gain`, one per loop or a matrix of them).
//! Frequency-response tables are CSV/Parquet and read by [`crate::schema::table`].

use serde::Deserialize;

/// A loop file (JSON or TOML). Exactly one of the state space (`A`, `B`, `C`, `D`),
/// `loop` (SISO loops, one transfer function each) or `transfer` (a matrix) is given.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct LoopFileDef {
    /// Loop names, one per loop channel (state space and transfer matrix).
    pub loops: Option<Vec<String>>,
    /// State matrix, row-major.
    pub A: Option<Vec<Vec<f64>>>,
    /// Input matrix.
    pub B: Option<Vec<Vec<f64>>>,
    /// Output matrix.
    pub C: Option<Vec<Vec<f64>>>,
    /// Feed-through matrix (zero when omitted).
    pub D: Option<Vec<Vec<f64>>>,
    /// Descriptor matrix E (E ẋ = A x + B u); must be invertible.
    pub E: Option<Vec<Vec<f64>>>,
    /// SISO loops, one transfer function each (`[[loop]]` in TOML).
    #[serde(rename = "loop")]
    pub siso: Option<Vec<SisoDef>>,
    /// A transfer matrix, rows = loop outputs, columns = loop inputs.
    pub transfer: Option<Vec<Vec<TfDef>>>,
    /// A pure delay per loop channel, s (applied at the loop's input).
    pub delay_s: Option<Vec<f64>>,
    /// Analysis frequencies, Hz (`flexmc linearize --loops` writes the vehicle's grid).
    pub freq_hz: Option<Vec<f64>>,
    /// Sample time, s: refused unless zero (continuous time only).
    pub sample_time_s: Option<f64>,
    /// As `sample_time_s` (MATLAB's `Ts`).
    #[serde(rename = "Ts")]
    pub ts: Option<f64>,
    /// As `sample_time_s` (python-control's `dt`).
    pub dt: Option<f64>,
    /// Descriptive fields `flexmc linearize --loops` writes (kept in the output's metadata).
    pub vehicle: Option<String>,
    /// As `vehicle`.
    pub condition: Option<String>,
    /// As `vehicle`.
    pub break_at: Option<String>,
    /// As `vehicle`.
    pub delay_model: Option<String>,
    /// A free-text note (JSON has no comments); `_comment` also accepted.
    #[serde(alias = "_comment")]
    pub comment: Option<String>,
}

/// One SISO loop of a `[[loop]]` list: a name, a transfer function (the fields of
/// [`TfDef`]) and an optional delay.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SisoDef {
    /// Loop name.
    pub name: String,
    /// Numerator coefficients, descending powers of s.
    pub num: Option<Vec<f64>>,
    /// Denominator coefficients, descending powers of s.
    pub den: Option<Vec<f64>>,
    /// Zeros, rad/s.
    pub zeros: Option<Vec<Root>>,
    /// Poles, rad/s.
    pub poles: Option<Vec<Root>>,
    /// Gain k of k Π(s − z) / Π(s − p).
    pub gain: Option<f64>,
    /// Pure delay, s.
    pub delay_s: Option<f64>,
}

impl SisoDef {
    /// The transfer-function fields.
    pub fn tf(&self) -> TfDef {
        TfDef {
            num: self.num.clone(),
            den: self.den.clone(),
            zeros: self.zeros.clone(),
            poles: self.poles.clone(),
            gain: self.gain,
        }
    }
}

/// A transfer function: `num`/`den` (descending powers of s) or `zeros`/`poles`/`gain`
/// (roots as numbers or `[re, im]` pairs, complex ones with their conjugates).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TfDef {
    /// Numerator coefficients, descending powers of s.
    pub num: Option<Vec<f64>>,
    /// Denominator coefficients, descending powers of s.
    pub den: Option<Vec<f64>>,
    /// Zeros, rad/s.
    pub zeros: Option<Vec<Root>>,
    /// Poles, rad/s.
    pub poles: Option<Vec<Root>>,
    /// Gain k of k Π(s − z) / Π(s − p).
    pub gain: Option<f64>,
}

/// A root: a real number or a `[re, im]` pair.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(untagged)]
pub enum Root {
    /// A real root.
    Real(f64),
    /// A complex root `[re, im]`.
    Complex([f64; 2]),
}

impl Root {
    /// (re, im).
    pub fn parts(self) -> (f64, f64) {
        match self {
            Root::Real(x) => (x, 0.0),
            Root::Complex([re, im]) => (re, im),
        }
    }
}
