//! Where a requirement's metric is worst over the dispersed samples (sample, value,
//! condition, loop or mode, flight time) and its value on the nominal vehicle: the
//! facts a review's summary states next to the verdict.

use serde::Serialize;

/// The worst matching row of a requirement over the dispersed samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorstAt {
    /// The sample.
    pub sample_id: u64,
    /// Its value (the worst of any matching row).
    pub value: f64,
    /// The condition of that row.
    pub condition: String,
    /// Its loop (margins and modes rows).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loop_name: Option<String>,
    /// Its mode (mode requirements).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mode: Option<String>,
    /// Its flight time (rows of a flight condition), or the time of a time-history
    /// row, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t_s: Option<f64>,
}

/// A requirement's worst row and nominal value, gathered row by row.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Extremes {
    /// The worst dispersed row (None when no row has a finite value).
    pub worst: Option<WorstAt>,
    /// The nominal vehicle's (sample 0) worst matching value.
    pub nominal: Option<f64>,
}

impl Extremes {
    /// One matching row with a finite value `v`; `at` gives (condition, loop, mode,
    /// t_s) only when the row becomes the worst. `ge`: an at-least rule (smaller is
    /// worse). The first of equal values is kept (rows are read in a fixed order).
    pub(super) fn see(
        &mut self,
        ge: bool,
        id: u64,
        v: f64,
        at: impl FnOnce() -> (String, Option<String>, Option<String>, Option<f64>),
    ) {
        if !v.is_finite() {
            return;
        }
        let worse = |old: f64| if ge { v < old } else { v > old };
        if id == 0 {
            if self.nominal.is_none_or(worse) {
                self.nominal = Some(v);
            }
            return;
        }
        if self.worst.as_ref().is_none_or(|w| worse(w.value)) {
            let (condition, loop_name, mode, t_s) = at();
            self.worst = Some(WorstAt {
                sample_id: id,
                value: v,
                condition,
                loop_name,
                mode,
                t_s,
            });
        }
    }
}
