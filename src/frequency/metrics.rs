//! The metric registry: every number the margins analysis reports per loop (a column of
//! the margins table) or per loop and mode (a column of the modes table), with its unit,
//! which direction is the worse one, what it means, which Nichols keep-out zone a lower
//! bound on it draws, and the function that reads it from an analysis result.
//!
//! The tables are built from this list, requirements are validated against it, and
//! `check`, `summary`, the report and the Python package take units, labels and the
//! failure direction from it: a metric is defined once, here. The definitions of the
//! margins themselves are in `docs/margins.md`.

use super::margins::{DiskMargin, EigenSummary, LoopMargins, ModeMargin};

/// Which direction of a metric is the better one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Better {
    /// A larger value is better (margins): the smallest value is the worst.
    Higher,
    /// A smaller value is better (growth rates, peaks): the largest value is the worst.
    Lower,
    /// No direction is better in itself (a frequency): a requirement's comparator says
    /// which side fails. Ranked like [`Better::Higher`] where a worst value is listed
    /// without a requirement (the smallest first).
    Neither,
}

/// The Nichols-chart keep-out zone that a lower bound (`>=`) on a metric bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keepout {
    /// Phase within ±limit of −180° (mod 360°).
    Phase,
    /// Gain up to +limit dB above the critical point (a gain-reduction margin: the
    /// loop gain may fall by `limit` dB).
    GainLow,
    /// Gain down to −limit dB below the critical point (a gain-increase margin).
    GainHigh,
}

/// Which table a metric is a column of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MetricTable {
    /// `margins`: one row per loop (and flight time).
    Margins,
    /// `modes`: one row per loop and flight or slosh mode.
    Modes,
}

impl MetricTable {
    /// The table's name in a dataset.
    pub fn name(self) -> &'static str {
        match self {
            MetricTable::Margins => "margins",
            MetricTable::Modes => "modes",
        }
    }
}

/// Where a metric's value comes from in an analysis result.
#[derive(Clone, Copy)]
pub enum Source {
    /// A margin of one loop broken alone.
    Loop(fn(&LoopMargins) -> Option<f64>),
    /// The multi-loop disk margin (the same on every loop's row).
    MultiLoop(fn(&DiskMargin) -> f64),
    /// The closed-loop eigenvalue summary (the same on every loop's row).
    Eigen(fn(&EigenSummary) -> f64),
    /// A mode's row of the modes table.
    Mode(fn(&ModeMargin) -> Option<f64>),
}

/// One metric: a numeric column of the margins or modes table.
#[derive(Clone, Copy)]
pub struct MetricSpec {
    /// Column name, as requirements and tables spell it.
    pub name: &'static str,
    /// SI unit ("" for a dimensionless number).
    pub unit: &'static str,
    /// Which direction is better.
    pub better: Better,
    /// One line for tables of parameters, axis captions and docs.
    pub description: &'static str,
    /// The keep-out zone a `>=` requirement on it bounds, if any.
    pub keepout: Option<Keepout>,
    /// Where the value comes from.
    pub source: Source,
}

impl std::fmt::Debug for MetricSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MetricSpec")
            .field("name", &self.name)
            .field("unit", &self.unit)
            .field("better", &self.better)
            .finish()
    }
}

impl MetricSpec {
    /// The table the metric is a column of.
    pub fn table(&self) -> MetricTable {
        match self.source {
            Source::Mode(_) => MetricTable::Modes,
            _ => MetricTable::Margins,
        }
    }

    /// Whether `a` is worse than `b` for this metric.
    pub fn worse(&self, a: f64, b: f64) -> bool {
        match self.better {
            Better::Lower => a > b,
            Better::Higher | Better::Neither => a < b,
        }
    }

    /// Axis label: the name with its unit in parentheses.
    pub fn label(&self) -> String {
        if self.unit.is_empty() {
            self.name.to_string()
        } else {
            format!("{} ({})", self.name, self.unit)
        }
    }
}

const fn spec(
    name: &'static str,
    unit: &'static str,
    better: Better,
    description: &'static str,
    keepout: Option<Keepout>,
    source: Source,
) -> MetricSpec {
    MetricSpec {
        name,
        unit,
        better,
        description,
        keepout,
        source,
    }
}

use Better::{Higher, Lower, Neither};
use Source::{Eigen, Loop, Mode, MultiLoop};

/// The numeric columns of the margins table, in column order.
#[rustfmt::skip]
pub static MARGIN_METRICS: [MetricSpec; 23] = [
    spec("gm_low_db", "dB", Higher, "gain-reduction margin outside the mode windows", Some(Keepout::GainLow), Loop(|l| l.classical.gm_low_db)),
    spec("gm_low_freq_hz", "Hz", Neither, "frequency of gm_low_db", None, Loop(|l| l.classical.gm_low_freq_hz)),
    spec("gm_high_db", "dB", Higher, "gain-increase margin outside the mode windows", Some(Keepout::GainHigh), Loop(|l| l.classical.gm_high_db)),
    spec("gm_high_freq_hz", "Hz", Neither, "frequency of gm_high_db", None, Loop(|l| l.classical.gm_high_freq_hz)),
    spec("pm_deg", "deg", Higher, "smallest phase margin over the gain crossovers", Some(Keepout::Phase), Loop(|l| l.classical.pm_deg)),
    spec("pm_freq_hz", "Hz", Neither, "frequency of pm_deg (the rigid crossover)", None, Loop(|l| l.classical.pm_freq_hz)),
    spec("delay_margin_s", "s", Higher, "smallest PM/crossover frequency over crossovers with positive PM", None, Loop(|l| l.classical.delay_margin_s)),
    spec("gm_any_db", "dB", Higher, "smallest gain margin either way over every phase crossing", None, Loop(|l| l.classical.gm_any_db)),
    spec("gm_any_freq_hz", "Hz", Neither, "frequency of gm_any_db", None, Loop(|l| l.classical.gm_any_freq_hz)),
    spec("gm_low_all_db", "dB", Higher, "gain-reduction margin over every phase crossing, mode windows included", Some(Keepout::GainLow), Loop(|l| l.classical.gm_low_all_db)),
    spec("gm_low_all_freq_hz", "Hz", Neither, "frequency of gm_low_all_db", None, Loop(|l| l.classical.gm_low_all_freq_hz)),
    spec("gm_high_all_db", "dB", Higher, "gain-increase margin over every phase crossing, mode windows included", Some(Keepout::GainHigh), Loop(|l| l.classical.gm_high_all_db)),
    spec("gm_high_all_freq_hz", "Hz", Neither, "frequency of gm_high_all_db", None, Loop(|l| l.classical.gm_high_all_freq_hz)),
    spec("disk_alpha", "", Higher, "balanced disk margin of the loop alone", None, Loop(|l| Some(l.disk.alpha))),
    spec("disk_gm_db", "dB", Higher, "gain margin the disk margin implies (±)", None, Loop(|l| Some(l.disk.gain_db))),
    spec("disk_pm_deg", "deg", Higher, "phase margin the disk margin implies (±)", None, Loop(|l| Some(l.disk.phase_deg))),
    spec("disk_freq_hz", "Hz", Neither, "frequency of the smallest disk", None, Loop(|l| Some(l.disk.freq_hz))),
    spec("multiloop_disk_alpha", "", Higher, "multi-loop disk margin (every loop perturbed at once)", None, MultiLoop(|d| d.alpha)),
    spec("multiloop_disk_gm_db", "dB", Higher, "gain margin the multi-loop disk margin implies (±)", None, MultiLoop(|d| d.gain_db)),
    spec("multiloop_disk_pm_deg", "deg", Higher, "phase margin the multi-loop disk margin implies (±)", None, MultiLoop(|d| d.phase_deg)),
    spec("cl_max_real_1_s", "1/s", Lower, "largest real part of the closed-loop eigenvalues", None, Eigen(|e| e.max_real)),
    spec("cl_min_damping", "", Higher, "smallest damping ratio of the oscillatory closed-loop eigenvalues", None, Eigen(|e| e.min_damping)),
    spec("cl_min_damping_freq_hz", "Hz", Neither, "frequency of the least-damped closed-loop eigenvalue", None, Eigen(|e| e.min_damping_freq_hz)),
];

/// The numeric columns of the modes table, in column order.
#[rustfmt::skip]
pub static MODE_METRICS: [MetricSpec; 4] = [
    spec("freq_hz", "Hz", Neither, "frequency of the mode's peak (or pole)", None, Mode(|m| Some(m.freq_hz))),
    spec("peak_gain_db", "dB", Lower, "loop gain at the mode's peak", None, Mode(|m| Some(m.peak_gain_db))),
    spec("phase_deg", "deg", Neither, "loop phase at the mode's peak", None, Mode(|m| Some(m.phase_deg))),
    spec("pm_deg", "deg", Higher, "phase margin of the mode", None, Mode(|m| m.pm_deg)),
];

/// A margins-table metric by name.
pub fn margin_metric(name: &str) -> Option<&'static MetricSpec> {
    MARGIN_METRICS.iter().find(|m| m.name == name)
}

/// A modes-table metric by name.
pub fn mode_metric(name: &str) -> Option<&'static MetricSpec> {
    MODE_METRICS.iter().find(|m| m.name == name)
}

/// The metric a requirement names: of the modes table when it has a mode filter, else
/// of the margins table.
pub fn lookup(name: &str, modes: bool) -> Option<&'static MetricSpec> {
    if modes {
        mode_metric(name)
    } else {
        margin_metric(name)
    }
}

/// The names of a list of metrics, for messages.
pub fn names(specs: &[MetricSpec]) -> Vec<&'static str> {
    specs.iter().map(|m| m.name).collect()
}

/// The metrics `summary` shows when none are named.
pub const SUMMARY_DEFAULT: [&str; 4] = ["pm_deg", "gm_low_db", "gm_high_db", "disk_alpha"];

/// The metrics the report charts against flight time besides the requirements' own.
pub const FLIGHT_CHART_DEFAULT: [&str; 4] = ["pm_deg", "gm_low_db", "gm_high_all_db", "disk_alpha"];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_defaults_are_registered() {
        for list in [&MARGIN_METRICS[..], &MODE_METRICS[..]] {
            let mut seen = std::collections::BTreeSet::new();
            assert!(list.iter().all(|m| seen.insert(m.name)));
        }
        for n in SUMMARY_DEFAULT.iter().chain(&FLIGHT_CHART_DEFAULT) {
            assert!(margin_metric(n).is_some(), "{n}");
        }
        // A unit in the name's suffix matches the registered unit.
        for m in MARGIN_METRICS.iter().chain(&MODE_METRICS) {
            let want = [
                ("_db", "dB"),
                ("_deg", "deg"),
                ("_hz", "Hz"),
                ("_1_s", "1/s"),
                ("_s", "s"),
            ]
            .iter()
            .find(|(s, _)| m.name.ends_with(s))
            .map_or("", |x| x.1);
            assert_eq!(m.unit, want, "{}", m.name);
        }
    }
}
