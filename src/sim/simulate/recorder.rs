//! The output recorder: rows sampled on the output grid, Euler angles unwrapped,
//! kept channels and decimation, then the time history.

use super::{BTreeMap, Stats, TimeHistory};

/// The rows of a time history as they are accepted at the output times: the Euler
/// angles unwrapped across rows, the kept channels and decimation applied at the end.
#[derive(Debug, Clone)]
pub(crate) struct Recorder {
    pub(crate) grid: Vec<f64>,
    next_row: usize,
    pub(crate) names: Vec<String>,
    pub(crate) units: Vec<String>,
    rows: Vec<Vec<f64>>,
    euler_prev: Option<[f64; 3]>,
    /// Kept channel indices (empty: all) and row decimation.
    keep: Vec<usize>,
    decimate: usize,
}

/// Column of the roll angle in a row (after t, the position and the quaternion).
pub(super) const EULER: usize = 8;

impl Recorder {
    /// `record` false: a recorder that only describes the channels (the knot systems
    /// of a time-varying simulation record nothing themselves).
    pub(crate) fn new(
        grid: Vec<f64>,
        names: Vec<String>,
        units: Vec<String>,
        keep: Vec<usize>,
        decimate: usize,
        record: bool,
    ) -> Recorder {
        let cap = if record { grid.len() } else { 0 };
        let rows = names.iter().map(|_| Vec::with_capacity(cap)).collect();
        Recorder {
            grid,
            next_row: 0,
            names,
            units,
            rows,
            euler_prev: None,
            keep,
            decimate,
        }
    }

    /// An empty recorder of the same channels, kept channels and decimation that
    /// holds its rows.
    pub(crate) fn recording(&self) -> Recorder {
        Recorder::new(
            self.grid.clone(),
            self.names.clone(),
            self.units.clone(),
            self.keep.clone(),
            self.decimate,
            true,
        )
    }

    /// True when `t` is the next output time.
    pub(crate) fn due(&self, t: f64) -> bool {
        self.next_row < self.grid.len() && t == self.grid[self.next_row]
    }

    /// Appends one row (channel order), unwrapping its 3-2-1 Euler angles so a
    /// spinning vehicle's roll is continuous.
    pub(crate) fn push(&mut self, row: &[f64]) {
        let mut e = [row[EULER], row[EULER + 1], row[EULER + 2]];
        if let Some(prev) = self.euler_prev {
            for i in 0..3 {
                let two_pi = 2.0 * std::f64::consts::PI;
                e[i] += two_pi * ((prev[i] - e[i]) / two_pi).round();
            }
        }
        self.euler_prev = Some(e);
        for (i, (r, v)) in self.rows.iter_mut().zip(row).enumerate() {
            r.push(if (EULER..EULER + 3).contains(&i) {
                e[i - EULER]
            } else {
                *v
            });
        }
        self.next_row += 1;
    }

    /// Names of the channels a finished history holds (`t` and the kept ones).
    pub(crate) fn kept_names(&self) -> Vec<String> {
        if self.keep.is_empty() {
            self.names.clone()
        } else {
            std::iter::once(0)
                .chain(self.keep.iter().copied())
                .map(|c| self.names[c].clone())
                .collect()
        }
    }

    /// The kept channels at the kept rows; `extra` columns (name, unit, one value per
    /// output time) follow `t`.
    pub(crate) fn finish(
        &self,
        stats: Stats,
        metadata: BTreeMap<String, String>,
        extra: Vec<(String, String, Vec<f64>)>,
    ) -> TimeHistory {
        let cols: Vec<usize> = if self.keep.is_empty() {
            (0..self.names.len()).collect()
        } else {
            std::iter::once(0)
                .chain(self.keep.iter().copied())
                .collect()
        };
        let d = self.decimate;
        let mut names: Vec<String> = cols.iter().map(|&c| self.names[c].clone()).collect();
        let mut units: Vec<String> = cols.iter().map(|&c| self.units[c].clone()).collect();
        let mut columns: Vec<Vec<f64>> = cols
            .iter()
            .map(|&c| self.rows[c].iter().copied().step_by(d).collect())
            .collect();
        for (i, (n, u, v)) in extra.into_iter().enumerate() {
            names.insert(1 + i, n);
            units.insert(1 + i, u);
            columns.insert(1 + i, v.into_iter().step_by(d).collect());
        }
        TimeHistory {
            names,
            units,
            columns,
            stats,
            metadata,
        }
    }
}
