//! `flexmc check`: evaluates a study's requirements on its dataset.

use std::collections::BTreeMap;
use std::path::Path;

use arrow_array::{Array, Float64Array, RecordBatch, StringArray, UInt64Array};
use serde::Serialize;

use super::{clopper_pearson_upper, required_samples, tolerance_rank};
use crate::dataset::integrity::Dataset;
use crate::dataset::manifest::Manifest;
use crate::study::definition::{Requirement, StudyFile};

mod drivers;
mod extreme;
mod history;
mod levels;
mod metrics;
mod summary;
pub use drivers::{
    aligned, bootstrap_seed, drivers_of, drivers_table, failure_drivers_report, sensitivity_of,
    sensitivity_over_time, sensitivity_table, Sensitivity,
};
pub use extreme::{Extremes, WorstAt};
pub use levels::SubsetVerdict;
pub use metrics::{
    coordinates_of, higher_is_worse, margin_metrics, margin_metrics_of, parameters, parameters_of,
    MetricData, SIGMA_SUFFIX,
};
pub use summary::{summary_report, MetricSummary, SummaryReport};

#[derive(Debug, thiserror::Error)]
/// Why a dataset could not be checked (each variant names the file or requirement).
pub enum CheckError {
    /// A part file could not be read.
    #[error(transparent)]
    Read(#[from] crate::schema::table::ReadError),
    /// The dataset's tables could not be read.
    #[error(transparent)]
    Dataset(#[from] crate::dataset::integrity::IntegrityError),
    /// The study file given could not be read.
    #[error("{path}: {source}")]
    StudyFile {
        /// The file.
        path: String,
        #[source]
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The study text does not parse.
    #[error(transparent)]
    Study(#[from] crate::schema::InputError),
    /// A table lacks a column, or holds it with another type.
    #[error("{}", column_message(column, problem))]
    Column {
        /// The column.
        column: String,
        /// What is wrong with it.
        problem: ColumnProblem,
    },
    /// A requirement names a metric its table does not have.
    #[error("requirements[{index}] ({name}): unknown metric '{metric}' of the {table} table (known: {})", known.join(", "))]
    UnknownMetric {
        /// The requirement's position.
        index: usize,
        /// Its name.
        name: String,
        /// The metric named.
        metric: String,
        /// The table the requirement reads.
        table: String,
        /// The metrics the table has.
        known: Vec<String>,
    },
    /// A requirement with a flight-time window on a table without flight times.
    #[error("{field}: t_range_s needs flight conditions; the {table} table has no t_s column")]
    NoFlightTimes {
        /// The requirement's field path.
        field: String,
        /// The table.
        table: String,
    },
    /// No sample has a row the requirement's filters match.
    #[error("{field}: no sample matches the requirement's filters")]
    NoMatch {
        /// The requirement's field path.
        field: String,
    },
}

/// What is wrong with a column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnProblem {
    /// Not in the table.
    Missing,
    /// A metric column that is not in the table.
    NoMetric,
    /// Not of the type expected (its name).
    NotA(&'static str),
}

fn column_message(column: &str, p: &ColumnProblem) -> String {
    match p {
        ColumnProblem::Missing => format!("column '{column}' missing"),
        ColumnProblem::NoMetric => format!("no metric column '{column}'"),
        ColumnProblem::NotA(t) => format!("column '{column}' is not {t}"),
    }
}

fn column_err(column: &str, problem: ColumnProblem) -> CheckError {
    CheckError::Column {
        column: column.to_string(),
        problem,
    }
}

/// One requirement's verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    /// Requirement name.
    pub name: String,
    /// The metric judged.
    pub metric: String,
    /// ">=" or "<=".
    pub comparator: String,
    /// The limit.
    pub limit: f64,
    /// Success probability R to demonstrate.
    pub probability: f64,
    /// Confidence C.
    pub confidence: f64,
    /// Dispersed samples evaluated.
    pub n: u64,
    /// Failures (including rejected/failed samples when they count).
    pub failures: u64,
    /// Rejected or failed samples among them.
    pub rejected_or_failed: u64,
    /// Samples judged on a missing value (every crossing of the kind in a mode window):
    /// failures unless the requirement says `missing = "pass"`.
    pub missing: u64,
    /// Whether missing values counted as passing.
    pub missing_pass: bool,
    /// Whether rejected and failed samples counted as failures.
    pub failed_count_as_failures: bool,
    /// Fraction of the N samples that pass.
    pub success_fraction: f64,
    /// Clopper–Pearson upper bound on the failure probability at the confidence.
    pub failure_upper_bound: f64,
    /// The (k+1)-th worst value, a one-sided (R, C) tolerance bound; None when N is
    /// too small for any.
    pub tolerance_bound: Option<f64>,
    /// Samples needed to demonstrate (R, C) with the observed failures.
    pub n_needed: u64,
    /// Whether the requirement is demonstrated (no more failures than R at C allows;
    /// on a subset dataset, the upper bound of its estimate at C at most 1 − R).
    pub pass: bool,
    /// PASS, FAIL (violations drawn, or a subset estimate above 1 − R) or NOT
    /// DEMONSTRATED (no violation, but N below the N needed): set with `pass`.
    pub status: Status,
    /// Where the metric is worst over the dispersed samples, and its nominal value.
    pub extremes: Extremes,
    /// On a subset-simulation dataset: the estimate the verdict rests on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub subset: Option<SubsetVerdict>,
    /// Each evaluated sample's worst matching value (ok samples that have the metric),
    /// for histograms.
    #[serde(skip)]
    pub samples: Vec<(u64, f64)>,
    /// Samples counted as failures without a value in `samples`: a missing value
    /// (unless `missing = "pass"`), or a rejected or failed sample when those count.
    #[serde(skip)]
    pub unvalued_failures: Vec<u64>,
}

/// A requirement's verdict in three words: `pass` alone calls a requirement with no
/// violation but too few samples a failure, which a review reads as a violation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Status {
    /// Demonstrated at R and C.
    #[serde(rename = "PASS")]
    Pass,
    /// Samples violate the limit (a violation drawn is a failure to explain, whatever
    /// N), or a subset estimate's bound exceeds 1 − R.
    #[serde(rename = "FAIL")]
    Fail,
    /// No sample violates the limit, but N is below the N needed for R at C.
    #[serde(rename = "NOT DEMONSTRATED")]
    NotDemonstrated,
}

impl Status {
    /// The status of a verdict from its pass flag and failures (a subset estimate has
    /// no N needed: it passes or fails).
    pub fn of(pass: bool, failures: u64, subset: bool) -> Status {
        match (pass, failures, subset) {
            (true, _, _) => Status::Pass,
            (false, 0, false) => Status::NotDemonstrated,
            _ => Status::Fail,
        }
    }

    /// As `check` prints it.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Pass => "PASS",
            Status::Fail => "FAIL",
            Status::NotDemonstrated => "NOT DEMONSTRATED",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // pad, not write_str: table columns give it a width.
        f.pad(self.as_str())
    }
}

pub(crate) fn col_u64(b: &RecordBatch, name: &str) -> Result<Vec<u64>, CheckError> {
    let c = b
        .column_by_name(name)
        .ok_or_else(|| column_err(name, ColumnProblem::Missing))?;
    let a = c
        .as_any()
        .downcast_ref::<UInt64Array>()
        .ok_or_else(|| column_err(name, ColumnProblem::NotA("u64")))?;
    Ok(a.values().to_vec())
}

pub(crate) fn col_str(b: &RecordBatch, name: &str) -> Result<Vec<String>, CheckError> {
    let c = b
        .column_by_name(name)
        .ok_or_else(|| column_err(name, ColumnProblem::Missing))?;
    let a = c
        .as_any()
        .downcast_ref::<StringArray>()
        .ok_or_else(|| column_err(name, ColumnProblem::NotA("a string")))?;
    Ok((0..a.len()).map(|i| a.value(i).to_string()).collect())
}

pub(crate) fn col_f64(b: &RecordBatch, name: &str) -> Result<Vec<Option<f64>>, CheckError> {
    let c = b
        .column_by_name(name)
        .ok_or_else(|| column_err(name, ColumnProblem::NoMetric))?;
    let a = c
        .as_any()
        .downcast_ref::<Float64Array>()
        .ok_or_else(|| column_err(name, ColumnProblem::NotA("a number")))?;
    Ok((0..a.len())
        .map(|i| if a.is_null(i) { None } else { Some(a.value(i)) })
        .collect())
}

/// The dataset's identity and the study it was made from (its own text unless given).
pub fn load(dataset: &Dataset, study: Option<&Path>) -> Result<(Manifest, StudyFile), CheckError> {
    let m = dataset.manifest.clone();
    let (name, stext) = match study {
        Some(p) => (
            p.display().to_string(),
            std::fs::read_to_string(p).map_err(|source| CheckError::StudyFile {
                path: p.display().to_string(),
                source,
            })?,
        ),
        None => (
            format!(
                "{} (study text)",
                dataset.dir.join("dataset.json").display()
            ),
            m.study_text.clone(),
        ),
    };
    let s: StudyFile = crate::schema::parse_toml_as(&stext, &name)?;
    Ok((m, s))
}

/// The record batches of one table of a dataset (its complete chunks, in sample order).
fn read_table(dataset: &Dataset, table: &str) -> Result<Vec<RecordBatch>, CheckError> {
    Ok(dataset.read_table(table)?)
}

/// Evaluates every requirement on a dataset, streaming its part files one at a time
/// (memory grows with the samples and requirements, not with the rows: a study over
/// flight times has a row per sample, time and loop).
pub fn check(dataset: &Dataset, reqs: &[Requirement]) -> Result<Vec<Verdict>, CheckError> {
    let mut acc = Judge::new(reqs)?;
    let histories = reqs.iter().any(|r| r.channel.is_some());
    for (table, kind) in [
        ("samples", Kind::Samples),
        ("margins", Kind::Margins),
        ("modes", Kind::Modes),
        ("time_histories", Kind::Histories),
    ] {
        if kind == Kind::Histories && !histories {
            continue;
        }
        for f in dataset.part_files(table) {
            let batches = crate::schema::table::read_parquet(&f)?;
            for b in &batches {
                acc.add(b, kind)?;
            }
        }
    }
    let verdicts = acc.finish()?;
    Ok(match &dataset.manifest.subset {
        Some(l) => levels::subset_verdicts(verdicts, l, dataset.subset_levels),
        None => verdicts,
    })
}

/// Evaluates every requirement on in-memory tables: the samples, margins, modes and
/// time-history tables of a dataset (or of a run kept in memory), as Arrow record
/// batches.
pub fn check_tables(
    samples: &[RecordBatch],
    margins: &[RecordBatch],
    modes: &[RecordBatch],
    histories: &[RecordBatch],
    reqs: &[Requirement],
) -> Result<Vec<Verdict>, CheckError> {
    let mut acc = Judge::new(reqs)?;
    for (batches, kind) in [
        (samples, Kind::Samples),
        (margins, Kind::Margins),
        (modes, Kind::Modes),
        (histories, Kind::Histories),
    ] {
        for b in batches {
            acc.add(b, kind)?;
        }
    }
    acc.finish()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Samples,
    Margins,
    Modes,
    Histories,
}

/// Requirements being judged over a stream of record batches.
struct Judge<'a> {
    reqs: &'a [Requirement],
    /// Sample status of dispersed samples (id ≥ 1): ok or not.
    status: BTreeMap<u64, bool>,
    /// Per requirement: the worst matching value per sample (None: the metric absent
    /// in every row), and the samples lacking it in some matching row (its margin is
    /// not known there: at another condition or flight time, a value does not make up
    /// for it).
    worst: Vec<BTreeMap<u64, Option<f64>>>,
    lacking: Vec<std::collections::BTreeSet<u64>>,
    /// Per requirement: the worst row and the nominal value.
    extremes: Vec<Extremes>,
    /// Per `mean` requirement: each sample's (sum, rows, first condition) over its
    /// matching rows.
    means: Vec<BTreeMap<u64, (f64, u64, String)>>,
}

impl<'a> Judge<'a> {
    fn new(reqs: &'a [Requirement]) -> Result<Judge<'a>, CheckError> {
        for (ri, r) in reqs.iter().enumerate() {
            use crate::frequency::metrics::{names, MARGIN_METRICS, MODE_METRICS};
            let (known, tname): (Vec<&str>, &str) = if r.channel.is_some() {
                (
                    crate::study::definition::CHANNEL_METRICS.to_vec(),
                    "time-history channel statistics",
                )
            } else if r.mode.is_some() {
                (names(&MODE_METRICS), "modes")
            } else {
                // The time-domain margins are columns of a study that has them (the
                // run refuses them otherwise).
                let mut k = names(&MARGIN_METRICS);
                k.extend(crate::dataset::tables::SIM_MARGIN_COLUMNS);
                (k, "margins")
            };
            if !known.contains(&r.metric.as_str()) {
                return Err(CheckError::UnknownMetric {
                    index: ri,
                    name: r.name.clone(),
                    metric: r.metric.clone(),
                    table: tname.to_string(),
                    known: known.iter().map(|k| k.to_string()).collect(),
                });
            }
        }
        Ok(Judge {
            reqs,
            status: BTreeMap::new(),
            worst: vec![BTreeMap::new(); reqs.len()],
            lacking: vec![Default::default(); reqs.len()],
            extremes: vec![Extremes::default(); reqs.len()],
            means: vec![BTreeMap::new(); reqs.len()],
        })
    }

    fn add(&mut self, b: &RecordBatch, kind: Kind) -> Result<(), CheckError> {
        if kind == Kind::Samples {
            for (id, st) in col_u64(b, "sample_id")?
                .into_iter()
                .zip(col_str(b, "status")?)
            {
                if id > 0 {
                    self.status.insert(id, st == "ok");
                }
            }
            return Ok(());
        }
        if kind == Kind::Histories {
            return self.add_history(b);
        }
        for (ri, r) in self.reqs.iter().enumerate() {
            if (kind == Kind::Modes) != r.mode.is_some() || r.channel.is_some() {
                continue;
            }
            // A table without the column (every sample rejected) has nothing to judge.
            if b.column_by_name(&r.metric).is_none() {
                continue;
            }
            let field = format!("requirements[{ri}] ({})", r.name);
            let tname = if kind == Kind::Modes {
                "modes"
            } else {
                "margins"
            };
            let ge = r.comparator == crate::schema::study::Comparator::AtLeast;
            let ids = col_u64(b, "sample_id")?;
            let conds = col_str(b, "condition")?;
            let loops = col_str(b, "loop")?;
            let mode_col = if r.mode.is_some() {
                Some(col_str(b, "mode")?)
            } else {
                None
            };
            let vals = col_f64(b, &r.metric)?;
            let times = match r.t_range_s {
                Some(_) if b.schema().index_of("t_s").is_err() => {
                    return Err(CheckError::NoFlightTimes {
                        field: field.clone(),
                        table: tname.to_string(),
                    })
                }
                Some(_) => Some(col_f64(b, "t_s")?),
                None => None,
            };
            let outside = |i: usize| match (r.t_range_s, &times) {
                (Some([a, b]), Some(t)) => !t[i].is_some_and(|t| t >= a && t <= b),
                _ => false,
            };
            let (worst, lacking) = (&mut self.worst[ri], &mut self.lacking[ri]);
            let extremes = &mut self.extremes[ri];
            // The rows' flight times for `extremes`: the column read above when the
            // requirement has a time range, else read here (not copied).
            let read_t;
            let flight_t = match &times {
                Some(t) => Some(t),
                None if b.schema().index_of("t_s").is_ok() => {
                    read_t = col_f64(b, "t_s")?;
                    Some(&read_t)
                }
                None => None,
            };
            for i in 0..ids.len() {
                if outside(i)
                    || r.condition.as_ref().is_some_and(|c| *c != conds[i])
                    || r.loop_name.as_ref().is_some_and(|l| *l != loops[i])
                    || r.mode
                        .as_ref()
                        .is_some_and(|m| Some(m) != mode_col.as_ref().map(|mc| &mc[i]))
                {
                    continue;
                }
                if let Some(v) = vals[i] {
                    extremes.see(ge, ids[i], v, || {
                        (
                            conds[i].clone(),
                            Some(loops[i].clone()),
                            mode_col.as_ref().map(|m| m[i].clone()),
                            flight_t.as_ref().and_then(|t| t[i]),
                        )
                    });
                }
                if ids[i] == 0 {
                    continue;
                }
                let e = worst.entry(ids[i]).or_insert(None);
                match vals[i] {
                    None => {
                        lacking.insert(ids[i]);
                    }
                    Some(v) => {
                        *e = Some(match *e {
                            None => v,
                            Some(w) if ge => w.min(v),
                            Some(w) => w.max(v),
                        });
                    }
                }
            }
        }
        Ok(())
    }

    fn finish(mut self) -> Result<Vec<Verdict>, CheckError> {
        self.settle_means();
        let mut out = Vec::new();
        for (ri, r) in self.reqs.iter().enumerate() {
            let field = format!("requirements[{ri}] ({})", r.name);
            let ge = r.comparator == crate::schema::study::Comparator::AtLeast;
            let (worst, lacking) = (&self.worst[ri], &self.lacking[ri]);
            let pass_missing = r.missing == crate::schema::study::MissingPolicy::Pass;
            let (mut n, mut k, mut bad, mut missing) = (0u64, 0u64, 0u64, 0u64);
            let mut values: Vec<f64> = Vec::new();
            let mut samples: Vec<(u64, f64)> = Vec::new();
            let mut unvalued_failures: Vec<u64> = Vec::new();
            for (id, ok) in &self.status {
                if !ok {
                    bad += 1;
                    if r.failed_count_as_failures {
                        n += 1;
                        k += 1;
                        unvalued_failures.push(*id);
                        values.push(if ge { f64::NEG_INFINITY } else { f64::INFINITY });
                    }
                    continue;
                }
                n += 1;
                let is_lacking = lacking.contains(id);
                // A sample lacking the metric somewhere is judged as missing, unless
                // the policy passes missing values (then its known values decide).
                let known = worst
                    .get(id)
                    .copied()
                    .flatten()
                    .filter(|_| !is_lacking || pass_missing);
                match known {
                    Some(v) => {
                        if is_lacking {
                            missing += 1;
                        }
                        if (ge && v < r.limit) || (!ge && v > r.limit) {
                            k += 1;
                        }
                        values.push(v);
                        if v.is_finite() {
                            samples.push((*id, v));
                        }
                    }
                    None => {
                        missing += 1;
                        if pass_missing {
                            values.push(if ge { f64::INFINITY } else { f64::NEG_INFINITY });
                        } else {
                            k += 1;
                            unvalued_failures.push(*id);
                            values.push(if ge { f64::NEG_INFINITY } else { f64::INFINITY });
                        }
                    }
                }
            }
            if n == 0 {
                return Err(CheckError::NoMatch {
                    field: field.clone(),
                });
            }
            // Order statistic: (k+1)-th worst.
            values.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
            if !ge {
                values.reverse();
            }
            let tol = tolerance_rank(n, r.probability, r.confidence).map(|kk| values[kk as usize]);
            let upper = clopper_pearson_upper(k, n, r.confidence);
            let n_needed = required_samples(r.probability, r.confidence, k);
            out.push(Verdict {
                name: r.name.clone(),
                metric: match &r.channel {
                    Some(c) => format!("{}({c})", r.metric),
                    None => r.metric.clone(),
                },
                comparator: r.comparator.to_string(),
                limit: r.limit,
                probability: r.probability,
                confidence: r.confidence,
                n,
                failures: k,
                rejected_or_failed: bad,
                missing,
                missing_pass: pass_missing,
                failed_count_as_failures: r.failed_count_as_failures,
                success_fraction: 1.0 - k as f64 / n as f64,
                failure_upper_bound: upper,
                tolerance_bound: tol,
                n_needed,
                pass: upper <= 1.0 - r.probability,
                status: Status::of(upper <= 1.0 - r.probability, k, false),
                extremes: self.extremes[ri].clone(),
                subset: None,
                samples,
                unvalued_failures,
            });
        }
        Ok(out)
    }
}

/// The verdicts as a table (one row per requirement), for `flexmc check --parquet`.
pub fn verdict_table(v: &[Verdict]) -> crate::dataset::table::Table {
    use crate::dataset::table::{stamp, Table, Values::*};
    let s = |f: &dyn Fn(&Verdict) -> String| Str(v.iter().map(f).collect());
    let f = |f: &dyn Fn(&Verdict) -> Option<f64>| F64(v.iter().map(f).collect());
    let u = |f: &dyn Fn(&Verdict) -> u64| U64(v.iter().map(f).collect());
    let mut t = Table::new();
    t.col("requirement", "", s(&|r| r.name.clone()))
        .col("metric", "", s(&|r| r.metric.clone()))
        .col("comparator", "", s(&|r| r.comparator.clone()))
        .col("limit", "", f(&|r| Some(r.limit)))
        .col("probability", "", f(&|r| Some(r.probability)))
        .col("confidence", "", f(&|r| Some(r.confidence)))
        .col("n", "", u(&|r| r.n))
        .col("failures", "", u(&|r| r.failures))
        .col("rejected_or_failed", "", u(&|r| r.rejected_or_failed))
        .col("missing", "", u(&|r| r.missing))
        .col("success_fraction", "", f(&|r| Some(r.success_fraction)))
        .col(
            "failure_upper_bound",
            "",
            f(&|r| Some(r.failure_upper_bound)),
        )
        .col("tolerance_bound", "", f(&|r| r.tolerance_bound))
        .col("n_needed", "", u(&|r| r.n_needed))
        .col("pass", "", Bool(v.iter().map(|r| r.pass).collect()))
        .col("status", "", s(&|r| r.status.to_string()));
    // A subset dataset's verdict: the estimate it rests on (other datasets' tables are
    // as before).
    if v.iter().any(|r| r.subset.is_some()) {
        let sub = |g: &dyn Fn(&SubsetVerdict) -> f64| f(&|r| r.subset.as_ref().map(g));
        t.col("subset_probability", "", sub(&|s| s.probability))
            .col("subset_cov", "", sub(&|s| s.cov))
            .col("subset_interval_lo", "", sub(&|s| s.interval.0))
            .col("subset_interval_hi", "", sub(&|s| s.interval.1))
            .col("subset_levels", "", sub(&|s| s.levels.len() as f64))
            .col("subset_per_level", "", sub(&|s| s.per_level as f64));
    }
    stamp(&mut t);
    t
}

/// The verdicts as the table `flexmc check` prints: one row per requirement (rule, N,
/// failures, success fraction, Clopper–Pearson bound, tolerance bound, N needed,
/// PASS/FAIL), a note where samples were rejected or had no value, and the R @ C of
/// each requirement (no trailing newline).
pub struct VerdictText<'a>(pub &'a [Verdict]);

impl std::fmt::Display for VerdictText<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        writeln!(
            f,
            "{:<32} {:<34} {:>6} {:>5} {:>8} {:>10} {:>11} {:>8} {:>6}",
            "requirement",
            "rule",
            "N",
            "fail",
            "success",
            "p_fail UB",
            "tol. bound",
            "N need",
            "result"
        )?;
        for r in v {
            writeln!(
                f,
                "{:<32} {:<34} {:>6} {:>5} {:>8.5} {:>10.3e} {:>11} {:>8} {:>6}",
                r.name,
                format!("{} {} {}", r.metric, r.comparator, r.limit),
                r.n,
                r.failures,
                r.success_fraction,
                r.failure_upper_bound,
                r.tolerance_bound
                    .map_or("-".to_string(), |t| format!("{t:.4}")),
                if r.subset.is_some() {
                    "-".to_string()
                } else {
                    r.n_needed.to_string()
                },
                r.status
            )?;
            if let Some(s) = &r.subset {
                writeln!(
                    f,
                    "{:<32} (subset simulation, {} levels of {}: P(fail) {}{:.4e}, CoV {:.3}, 90 % interval [{:.3e}, {:.3e}]; p_fail UB is its one-sided bound at C; fail counts the last level's)",
                    "",
                    s.levels.len(),
                    s.per_level,
                    if s.reached { "" } else { "below " },
                    s.probability,
                    s.cov,
                    s.interval.0,
                    s.interval.1
                )?;
            }
            if r.rejected_or_failed > 0 || r.missing > 0 {
                let counted = |yes: bool| {
                    if yes {
                        "counted as failures"
                    } else {
                        "not counted"
                    }
                };
                writeln!(
                    f,
                    "{:<32} ({} rejected/failed samples {}; {} judged on a missing value, {})",
                    "",
                    r.rejected_or_failed,
                    counted(r.failed_count_as_failures),
                    r.missing,
                    if r.missing_pass {
                        "counted as passing (missing = \"pass\")"
                    } else {
                        "counted as failures"
                    }
                )?;
            }
        }
        write!(
            f,
            "(R = probability, C = confidence per requirement: {})",
            v.iter()
                .map(|r| format!("{} @ {}", r.probability, r.confidence))
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}
