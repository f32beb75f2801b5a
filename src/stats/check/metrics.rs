//! A dataset's margins columns grouped by condition and loop (each sample's worst
//! value over flight times), and its dispersed parameter values: what `summary` and
//! the report's sensitivity read.

use super::{col_f64, col_str, col_u64, read_table, BTreeMap, CheckError, Dataset, RecordBatch};

/// One metric column of the margins table per (condition, loop), dispersed samples
/// only, with the applied parameter values for sensitivity.
pub struct MetricData {
    /// Flight condition.
    pub condition: String,
    /// Loop.
    pub loop_name: String,
    /// Metric (a margins column).
    pub metric: String,
    /// (sample id, value) of each dispersed sample that has it. For a flight
    /// condition: each sample's worst value over the flight times (the smallest; the
    /// largest for `cl_max_real_1_s`), one per sample as requirements judge them.
    pub values: Vec<(u64, f64)>,
    /// For a flight condition, the flight time of each value (else empty).
    pub t_s: Vec<f64>,
}

/// Whether a larger value of a margins column is the worse one (the registry's
/// direction; a column it does not list ranks smallest first).
pub fn higher_is_worse(metric: &str) -> bool {
    crate::frequency::metrics::margin_metric(metric)
        .is_some_and(|m| m.better == crate::frequency::metrics::Better::Lower)
}

/// The suffix of a subset dataset's standard-normal coordinate columns.
pub const SIGMA_SUFFIX: &str = "#sigma";

pub(super) fn f64_columns(b: &RecordBatch) -> Vec<String> {
    b.schema()
        .fields()
        .iter()
        .filter(|f| *f.data_type() == arrow_schema::DataType::Float64)
        .map(|f| f.name().clone())
        .collect()
}

/// Every numeric margins column of a dataset, grouped by condition and loop; the part
/// files are streamed one at a time.
pub fn margin_metrics(dataset: &Dataset) -> Result<Vec<MetricData>, CheckError> {
    let mut g = MetricGroups::default();
    for f in dataset.part_files("margins") {
        let batches = crate::schema::table::read_parquet(&f)?;
        for b in &batches {
            g.add(b)?;
        }
    }
    Ok(g.finish())
}

/// Every numeric column of an in-memory margins table, grouped by condition and loop.
pub fn margin_metrics_of(margins: &[RecordBatch]) -> Result<Vec<MetricData>, CheckError> {
    let mut g = MetricGroups::default();
    for b in margins {
        g.add(b)?;
    }
    Ok(g.finish())
}

/// (condition, loop, metric) → sample id → (worst value, its flight time).
#[derive(Default)]
pub(super) struct MetricGroups {
    names: Option<Vec<String>>,
    groups: BTreeMap<(String, String, String), BTreeMap<u64, (f64, Option<f64>)>>,
}

impl MetricGroups {
    fn add(&mut self, b: &RecordBatch) -> Result<(), CheckError> {
        let names = self
            .names
            .get_or_insert_with(|| f64_columns(b).into_iter().filter(|n| n != "t_s").collect())
            .clone();
        let ids = col_u64(b, "sample_id")?;
        let conds = col_str(b, "condition")?;
        let loops = col_str(b, "loop")?;
        let times = if b.schema().index_of("t_s").is_ok() {
            col_f64(b, "t_s")?
        } else {
            vec![None; ids.len()]
        };
        for name in &names {
            let vals = col_f64(b, name)?;
            let up = higher_is_worse(name);
            for i in 0..ids.len() {
                if ids[i] == 0 {
                    continue;
                }
                let Some(v) = vals[i] else { continue };
                let g = self
                    .groups
                    .entry((conds[i].clone(), loops[i].clone(), name.clone()))
                    .or_default();
                let e = g.entry(ids[i]).or_insert((v, times[i]));
                if (up && v > e.0) || (!up && v < e.0) {
                    *e = (v, times[i]);
                }
            }
        }
        Ok(())
    }

    fn finish(self) -> Vec<MetricData> {
        self.groups
            .into_iter()
            .map(|((condition, loop_name, metric), per)| {
                let timed = per.values().any(|(_, t)| t.is_some());
                MetricData {
                    condition,
                    loop_name,
                    metric,
                    values: per.iter().map(|(id, (v, _))| (*id, *v)).collect(),
                    t_s: if timed {
                        per.values().map(|(_, t)| t.unwrap_or(f64::NAN)).collect()
                    } else {
                        Vec::new()
                    },
                }
            })
            .collect()
    }
}

/// Dispersed parameter columns of a dataset's samples table: (name, sample id → value).
pub fn parameters(dataset: &Dataset) -> Result<Vec<(String, BTreeMap<u64, f64>)>, CheckError> {
    parameters_of(&read_table(dataset, "samples")?)
}

/// Dispersed parameter columns of an in-memory samples table.
#[allow(clippy::type_complexity)]
pub fn parameters_of(
    samples: &[RecordBatch],
) -> Result<Vec<(String, BTreeMap<u64, f64>)>, CheckError> {
    columns_of(samples, &|n| !n.ends_with(SIGMA_SUFFIX))
}

/// A subset dataset's standard-normal coordinates: each `<parameter>#sigma` column of
/// the samples table by sample id, named as the samples table names it.
pub fn coordinates_of(
    samples: &[RecordBatch],
) -> Result<Vec<(String, BTreeMap<u64, f64>)>, CheckError> {
    columns_of(samples, &|n| n.ends_with(SIGMA_SUFFIX))
}

fn columns_of(
    samples: &[RecordBatch],
    keep: &dyn Fn(&str) -> bool,
) -> Result<Vec<(String, BTreeMap<u64, f64>)>, CheckError> {
    let Some(first) = samples.first() else {
        return Ok(vec![]);
    };
    // A subset dataset's `#sigma` columns are the points' coordinates, not further
    // parameters.
    let names: Vec<String> = f64_columns(first).into_iter().filter(|n| keep(n)).collect();
    let mut out: Vec<(String, BTreeMap<u64, f64>)> =
        names.iter().map(|n| (n.clone(), BTreeMap::new())).collect();
    for b in samples {
        let ids = col_u64(b, "sample_id")?;
        for (k, name) in names.iter().enumerate() {
            for (i, v) in col_f64(b, name)?.into_iter().enumerate() {
                if let (Some(v), true) = (v, ids[i] > 0) {
                    out[k].1.insert(ids[i], v);
                }
            }
        }
    }
    Ok(out)
}
