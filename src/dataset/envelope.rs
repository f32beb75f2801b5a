//! Envelopes of time histories across samples: per condition, channel and output
//! time, the count, mean, standard deviation, min, max and the percentiles of
//! [`PERCENTILES`] — exact (the same order statistics and interpolation as
//! `stats::summarize`) with memory independent of the sample count.
//!
//! The `time_histories` part files are streamed several times, one part file in
//! memory at a time: a first pass takes count, mean and variance (Welford, in sample
//! order), min and max per cell; then each needed order statistic is located by
//! repeated histograms over a shrinking value interval until few enough values remain
//! to collect and sort. Memory is O(cells × (bins + cap)); the number of passes grows
//! like log_bins(N / cap).

use std::path::{Path, PathBuf};

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, UInt64Type};
use arrow_array::Array;

use crate::dataset::table::{OutputError, Table, Values};

/// The percentiles (in %) of every summary and envelope: the ±3σ and ±2σ tails of a
/// normal distribution and the median.
pub const PERCENTILES: [f64; 5] = [0.135, 2.275, 50.0, 97.725, 99.865];

#[derive(Debug, thiserror::Error)]
/// Why the envelopes could not be computed.
pub enum EnvelopeError {
    #[error(transparent)]
    /// A part file could not be read.
    Output(#[from] OutputError),
    #[error("{path}: {reason}")]
    /// A part file holds data the envelopes cannot use.
    Data {
        /// The file.
        path: String,
        /// What is wrong with it.
        reason: String,
    },
}

/// Tuning of the order-statistic search (results do not depend on it).
#[derive(Debug, Clone, Copy)]
pub struct EnvelopeOptions {
    /// Histogram bins per search pass.
    pub bins: usize,
    /// Values collected and sorted once an interval holds at most this many.
    pub collect_cap: u64,
}

impl Default for EnvelopeOptions {
    fn default() -> Self {
        EnvelopeOptions {
            bins: 32,
            collect_cap: 16,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Cell {
    n: u64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Default for Cell {
    fn default() -> Self {
        Cell {
            n: 0,
            mean: 0.0,
            m2: 0.0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Hist,
    Collect,
    Done,
}

#[derive(Debug, Clone)]
struct Target {
    rank: u64,
    lo: f64,
    hi: f64,
    /// Whether `hi` itself belongs to the interval.
    incl: bool,
    /// Values of the cell below `lo`.
    below: u64,
    count: u64,
    mode: Mode,
    in_min: f64,
    in_max: f64,
    hist: usize,
    vals: Vec<f64>,
    value: f64,
}

impl Target {
    fn contains(&self, x: f64) -> bool {
        x >= self.lo && (x < self.hi || (self.incl && x == self.hi))
    }
    fn edge(&self, j: usize, bins: usize) -> f64 {
        if j == bins {
            self.hi
        } else {
            self.lo + j as f64 * ((self.hi - self.lo) / bins as f64)
        }
    }
    fn bin(&self, x: f64, bins: usize) -> usize {
        let w = (self.hi - self.lo) / bins as f64;
        let mut j = (((x - self.lo) / w) as usize).min(bins - 1);
        while j > 0 && x < self.edge(j, bins) {
            j -= 1;
        }
        while j < bins - 1 && x >= self.edge(j + 1, bins) {
            j += 1;
        }
        j
    }
}

/// Which columns make a cell: the group columns (joined into one key), the time
/// column, and whether each (sample, group)'s rows come in time order on one common
/// grid (time histories) or are looked up by their time value (margins, whose rows
/// are time-major with the loops interleaved).
#[derive(Debug, Clone, Copy)]
struct Keys {
    groups: &'static [&'static str],
    time: &'static str,
    sequential: bool,
    /// Leave out sample 0 (the nominal vehicle).
    dispersed_only: bool,
}

const HISTORIES: Keys = Keys {
    groups: &["condition"],
    time: "t",
    sequential: true,
    dispersed_only: false,
};

const MARGINS: Keys = Keys {
    groups: &["condition", "loop"],
    time: "t_s",
    sequential: false,
    dispersed_only: true,
};

/// Separates the group columns' values in a cell key.
const SEP: char = '\u{1f}';

/// Cell addressing: groups in order of appearance, each with its time grid.
struct Grid {
    keys: Keys,
    conditions: Vec<String>,
    times: Vec<Vec<f64>>,
    channels: Vec<(String, String)>,
}

fn part_files(dir: &Path) -> Result<Vec<PathBuf>, EnvelopeError> {
    let rd = std::fs::read_dir(dir).map_err(|e| EnvelopeError::Data {
        path: dir.display().to_string(),
        reason: e.to_string(),
    })?;
    let mut f: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|x| x.to_str()) == Some("parquet"))
        .collect();
    f.sort();
    Ok(f)
}

/// Streams every row: `row(condition, time index, channel values)`. On the first pass
/// (`grid` empty) the conditions, channels and time grids are discovered.
fn scan(
    files: &[PathBuf],
    grid: &mut Grid,
    discover: bool,
    row: &mut dyn FnMut(usize, usize, &[f64]),
) -> Result<(), EnvelopeError> {
    let mut last: Option<(u64, usize)> = None;
    let mut pos = 0usize;
    let mut vals: Vec<f64> = Vec::new();
    for f in files {
        let name = f.display().to_string();
        let bad = |reason: String| EnvelopeError::Data {
            path: name.clone(),
            reason,
        };
        for b in crate::dataset::table::read_file(f)? {
            let schema = b.schema();
            let idx = |n: &str| {
                schema
                    .index_of(n)
                    .map_err(|_| bad(format!("no '{n}' column")))
            };
            let sid = b
                .column(idx("sample_id")?)
                .as_primitive_opt::<UInt64Type>()
                .ok_or_else(|| bad("sample_id is not uint64".into()))?
                .clone();
            let keys = grid.keys;
            let groups = keys
                .groups
                .iter()
                .map(|g| {
                    Ok(b.column(idx(g)?)
                        .as_string_opt::<i32>()
                        .ok_or_else(|| bad(format!("{g} is not a string")))?
                        .clone())
                })
                .collect::<Result<Vec<_>, EnvelopeError>>()?;
            let t = b
                .column(idx(keys.time)?)
                .as_primitive_opt::<Float64Type>()
                .ok_or_else(|| bad(format!("{} is not float64", keys.time)))?
                .clone();
            if discover && grid.channels.is_empty() {
                for fld in schema.fields() {
                    let n = fld.name();
                    if n != keys.time && fld.data_type() == &arrow_schema::DataType::Float64 {
                        let unit = fld.metadata().get("unit").cloned().unwrap_or_default();
                        grid.channels.push((n.clone(), unit));
                    }
                }
            }
            let mut chans = Vec::new();
            for (n, _) in &grid.channels {
                chans.push(
                    b.column(idx(n)?)
                        .as_primitive_opt::<Float64Type>()
                        .ok_or_else(|| bad(format!("{n} is not float64")))?
                        .clone(),
                );
            }
            vals.resize(chans.len(), 0.0);
            let mut key = String::new();
            for r in 0..b.num_rows() {
                if t.is_null(r) || (keys.dispersed_only && sid.value(r) == 0) {
                    // A vehicle condition's rows in a study with flights: no time.
                    continue;
                }
                key.clear();
                for (j, g) in groups.iter().enumerate() {
                    if j > 0 {
                        key.push(SEP);
                    }
                    key.push_str(g.value(r));
                }
                let c = key.as_str();
                let ci = match grid.conditions.iter().position(|x| x == c) {
                    Some(i) => i,
                    None if discover => {
                        grid.conditions.push(c.to_string());
                        grid.times.push(Vec::new());
                        grid.conditions.len() - 1
                    }
                    None => return Err(bad(format!("condition '{c}' appeared between passes"))),
                };
                let tv = t.value(r);
                let ts = &mut grid.times[ci];
                if keys.sequential {
                    let k = (sid.value(r), ci);
                    pos = if last == Some(k) { pos + 1 } else { 0 };
                    last = Some(k);
                    if pos == ts.len() && discover {
                        ts.push(tv);
                    } else if pos >= ts.len() || ts[pos] != tv {
                        return Err(bad(format!(
                            "sample {}: time {tv} s at row {pos} of condition '{c}' is off the common output grid",
                            k.0
                        )));
                    }
                } else {
                    pos = match ts.iter().position(|x| *x == tv) {
                        Some(p) => p,
                        None if discover => {
                            ts.push(tv);
                            ts.len() - 1
                        }
                        None => {
                            return Err(bad(format!(
                                "sample {}: time {tv} s of '{}' appeared between passes",
                                sid.value(r),
                                c.replace(SEP, "/")
                            )))
                        }
                    };
                }
                for (v, a) in vals.iter_mut().zip(&chans) {
                    *v = if a.is_null(r) { f64::NAN } else { a.value(r) };
                }
                row(ci, pos, &vals);
            }
        }
    }
    Ok(())
}

/// Computes the envelopes of every part file of a `time_histories` directory.
pub fn envelopes(dir: &Path, opt: EnvelopeOptions) -> Result<Table, EnvelopeError> {
    envelopes_of(&part_files(dir)?, opt)
}

/// Computes the envelopes of the given `time_histories` part files (a dataset's
/// complete chunks, in sample order).
pub fn envelopes_of(files: &[PathBuf], opt: EnvelopeOptions) -> Result<Table, EnvelopeError> {
    envelopes_keyed(files, opt, HISTORIES)
}

/// Envelopes of the flight conditions' margins across samples (the `margins` part
/// files of a dataset with flight conditions): per condition, loop, metric and flight
/// time `t_s`, the statistics of [`envelopes_of`], with the same bounded memory. Rows
/// without a flight time (vehicle conditions) are left out.
pub fn margins_envelopes_of(
    files: &[PathBuf],
    opt: EnvelopeOptions,
) -> Result<Table, EnvelopeError> {
    envelopes_keyed(files, opt, MARGINS)
}

fn envelopes_keyed(
    files: &[PathBuf],
    opt: EnvelopeOptions,
    keys: Keys,
) -> Result<Table, EnvelopeError> {
    let dir = files
        .first()
        .and_then(|f| f.parent())
        .unwrap_or(Path::new("time_histories"));
    let mut grid = Grid {
        keys,
        conditions: Vec::new(),
        times: Vec::new(),
        channels: Vec::new(),
    };
    let cells = moments(files, &mut grid)?;
    let nch = grid.channels.len();
    let offsets: Vec<usize> = cells
        .iter()
        .scan(0, |acc, c| {
            let o = *acc;
            *acc += c.len();
            Some(o)
        })
        .collect();
    let flat: Vec<Cell> = cells.into_iter().flatten().collect();
    let (mut targets, span) = order_targets(&flat, opt.collect_cap);
    let bins = opt.bins.max(2);
    let mut passes = 0;
    while targets.iter().any(|t| t.mode != Mode::Done) {
        passes += 1;
        if passes > 200 {
            return Err(EnvelopeError::Data {
                path: dir.display().to_string(),
                reason: "order-statistic search did not converge".into(),
            });
        }
        let layout = CellLayout {
            offsets: &offsets,
            span: &span,
            nch,
        };
        narrow(
            files,
            &mut grid,
            &layout,
            &mut targets,
            bins,
            opt.collect_cap,
        )?;
    }
    Ok(envelope_table(
        &grid, &flat, &offsets, &span, &targets, passes,
    ))
}

/// Pass 1: count, mean, variance (Welford, in sample order), min and max per cell;
/// the cells grow with the time grids the scan discovers.
fn moments(files: &[PathBuf], grid: &mut Grid) -> Result<Vec<Vec<Cell>>, EnvelopeError> {
    let mut cells: Vec<Vec<Cell>> = Vec::new();
    let mut nch = 0;
    scan(files, grid, true, &mut |ci, ti, vals| {
        nch = vals.len();
        if cells.len() <= ci {
            cells.resize(ci + 1, Vec::new());
        }
        let cs = &mut cells[ci];
        if cs.len() < (ti + 1) * nch {
            cs.resize((ti + 1) * nch, Cell::default());
        }
        for (k, &x) in vals.iter().enumerate() {
            if !x.is_finite() {
                continue;
            }
            let c = &mut cs[ti * nch + k];
            c.n += 1;
            let d = x - c.mean;
            c.mean += d / c.n as f64;
            c.m2 += d * (x - c.mean);
            c.min = c.min.min(x);
            c.max = c.max.max(x);
        }
    })?;
    Ok(cells)
}

/// The order statistics each cell's percentiles need, as search targets over the
/// cell's value range; with each cell's (first target, count).
fn order_targets(flat: &[Cell], collect_cap: u64) -> (Vec<Target>, Vec<(usize, usize)>) {
    let needed = |n: u64| -> Vec<u64> {
        let mut r = Vec::new();
        for p in PERCENTILES {
            let pos = p / 100.0 * (n - 1) as f64;
            let (i, f) = (pos.floor() as u64, pos - pos.floor());
            r.push(i);
            if f > 0.0 && i + 1 < n {
                r.push(i + 1);
            }
        }
        r.sort_unstable();
        r.dedup();
        r
    };
    let mut targets: Vec<Target> = Vec::new();
    let mut span: Vec<(usize, usize)> = Vec::with_capacity(flat.len());
    for c in flat {
        let start = targets.len();
        if c.n > 0 {
            for rank in needed(c.n) {
                let done = c.min == c.max;
                targets.push(Target {
                    rank,
                    lo: c.min,
                    hi: c.max,
                    incl: true,
                    below: 0,
                    count: c.n,
                    mode: if done {
                        Mode::Done
                    } else if c.n <= collect_cap {
                        Mode::Collect
                    } else {
                        Mode::Hist
                    },
                    in_min: f64::INFINITY,
                    in_max: f64::NEG_INFINITY,
                    hist: 0,
                    vals: Vec::new(),
                    value: c.min,
                });
            }
        }
        span.push((start, targets.len() - start));
    }
    (targets, span)
}

/// Where each cell's targets are: the cell offset of each condition, each cell's
/// (first target, count), the channels per time.
struct CellLayout<'a> {
    offsets: &'a [usize],
    span: &'a [(usize, usize)],
    nch: usize,
}

/// One narrowing pass: a histogram (or, once few enough values remain, the values
/// themselves) of each open target's interval, then each target's interval shrunk to
/// the bin holding its rank.
fn narrow(
    files: &[PathBuf],
    grid: &mut Grid,
    layout: &CellLayout,
    targets: &mut [Target],
    bins: usize,
    collect_cap: u64,
) -> Result<(), EnvelopeError> {
    let (offsets, span, nch) = (layout.offsets, layout.span, layout.nch);
    let mut n_hist = 0;
    for t in targets.iter_mut() {
        t.in_min = f64::INFINITY;
        t.in_max = f64::NEG_INFINITY;
        if t.mode == Mode::Hist {
            t.hist = n_hist;
            n_hist += 1;
        }
    }
    let mut hist = vec![0u32; n_hist * bins];
    scan(files, grid, false, &mut |ci, ti, vals| {
        for (k, &x) in vals.iter().enumerate() {
            if !x.is_finite() {
                continue;
            }
            let (s, n) = span[offsets[ci] + ti * nch + k];
            for t in &mut targets[s..s + n] {
                if t.mode == Mode::Done || !t.contains(x) {
                    continue;
                }
                t.in_min = t.in_min.min(x);
                t.in_max = t.in_max.max(x);
                match t.mode {
                    Mode::Hist => hist[t.hist * bins + t.bin(x, bins)] += 1,
                    Mode::Collect => t.vals.push(x),
                    Mode::Done => {}
                }
            }
        }
    })?;
    for t in targets.iter_mut() {
        match t.mode {
            Mode::Done => {}
            Mode::Collect => {
                t.vals.sort_by(f64::total_cmp);
                t.value = t.vals[(t.rank - t.below) as usize];
                t.vals = Vec::new();
                t.mode = Mode::Done;
            }
            Mode::Hist if t.in_min == t.in_max => {
                t.value = t.in_min;
                t.mode = Mode::Done;
            }
            Mode::Hist => {
                let h = &hist[t.hist * bins..(t.hist + 1) * bins];
                let mut below = t.below;
                let mut b = 0;
                while b < bins - 1 && below + h[b] as u64 <= t.rank {
                    below += h[b] as u64;
                    b += 1;
                }
                let (lo, hi) = (t.edge(b, bins), t.edge(b + 1, bins));
                t.incl = t.incl && b == bins - 1;
                t.lo = lo;
                t.hi = hi;
                t.below = below;
                t.count = h[b] as u64;
                if t.count <= collect_cap {
                    t.mode = Mode::Collect;
                }
            }
        }
    }
    Ok(())
}

/// The envelope table: per condition, channel and output time, the count, mean, std,
/// min, max and the percentiles.
fn envelope_table(
    grid: &Grid,
    flat: &[Cell],
    offsets: &[usize],
    span: &[(usize, usize)],
    targets: &[Target],
    passes: usize,
) -> Table {
    let nch = grid.channels.len();
    let ng = grid.keys.groups.len();
    // Rows: group, channel, time.
    let mut group: Vec<Vec<String>> = vec![Vec::new(); ng];
    let (mut chan, mut unit, mut tcol, mut count) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut stats: Vec<Vec<Option<f64>>> = vec![Vec::new(); 4 + PERCENTILES.len()];
    for (ci, cname) in grid.conditions.iter().enumerate() {
        for (k, (chname, u)) in grid.channels.iter().enumerate() {
            for (ti, tv) in grid.times[ci].iter().enumerate() {
                let idx = offsets[ci] + ti * nch + k;
                let c = flat[idx];
                for (g, v) in group.iter_mut().zip(cname.split(SEP)) {
                    g.push(v.to_string());
                }
                chan.push(chname.clone());
                unit.push(u.clone());
                tcol.push(Some(*tv));
                count.push(c.n);
                if c.n == 0 {
                    stats.iter_mut().for_each(|s| s.push(None));
                    continue;
                }
                let std = if c.n > 1 {
                    (c.m2 / (c.n - 1) as f64).sqrt()
                } else {
                    0.0
                };
                stats[0].push(Some(c.mean));
                stats[1].push(Some(std));
                stats[2].push(Some(c.min));
                stats[3].push(Some(c.max));
                let (s, n) = span[idx];
                let ts = &targets[s..s + n];
                let at = |r: u64| ts.iter().find(|t| t.rank == r).map(|t| t.value);
                for (j, p) in PERCENTILES.iter().enumerate() {
                    let pos = p / 100.0 * (c.n - 1) as f64;
                    let (i, f) = (pos.floor() as u64, pos - pos.floor());
                    let vi = at(i).unwrap_or(f64::NAN);
                    let v = if f > 0.0 && i + 1 < c.n {
                        vi * (1.0 - f) + at(i + 1).unwrap_or(f64::NAN) * f
                    } else {
                        vi
                    };
                    stats[4 + j].push(Some(v));
                }
            }
        }
    }
    let mut t = Table::new();
    for (g, v) in grid.keys.groups.iter().zip(group) {
        t.col(g, "", Values::Str(v));
    }
    let channel = if grid.keys.sequential {
        "channel"
    } else {
        "metric"
    };
    t.col(channel, "", Values::Str(chan))
        .col("unit", "", Values::Str(unit))
        .col(grid.keys.time, "s", Values::F64(tcol))
        .col("count", "", Values::U64(count));
    let mut names = vec!["mean".to_string(), "std".into(), "min".into(), "max".into()];
    names.extend(
        PERCENTILES
            .iter()
            .map(|p| format!("p{}", p.to_string().replace('.', "_"))),
    );
    for (n, v) in names.iter().zip(stats) {
        t.col(n, "", Values::F64(v));
    }
    t.meta("envelope_passes", (passes + 1).to_string());
    t
}
