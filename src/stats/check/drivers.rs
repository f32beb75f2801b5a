//! What drives a dataset's metrics and failures: variance-based indices of each metric
//! (given-data first-order, or Sobol' first-order and total from a Saltelli design)
//! and the Kolmogorov–Smirnov failure drivers of each requirement, as `summary`, the
//! report and Python show them.

use super::{
    check, col_f64, col_str, col_u64, load, parameters, BTreeMap, CheckError, Dataset, Verdict,
};
use crate::dataset::table::{Table, Values};
use crate::stats::sensitivity::{
    failure_drivers, given_data_indices, saltelli_indices, spearman_threshold, FailureDrivers,
    GivenData, SaltelliRows, SobolIndex,
};
use rayon::prelude::*;

/// The sensitivity of one metric to the dispersed parameters.
#[derive(Debug, Clone)]
pub enum Sensitivity {
    /// Given-data first-order indices (any sampling scheme), largest first, with
    /// Spearman's ρ and the |ρ| a significant correlation needs.
    GivenData {
        /// Per parameter.
        indices: Vec<GivenData>,
        /// |ρ| above which a correlation is significant (5 %, Bonferroni).
        rho_threshold: f64,
    },
    /// First-order and total Sobol' indices of a Saltelli design, largest total first.
    Saltelli {
        /// Per parameter.
        indices: Vec<SobolIndex>,
        /// Complete base rows used.
        rows: usize,
        /// Base rows left out because one of their samples has no value.
        incomplete: usize,
    },
}

/// Parameter columns aligned to the samples of `values` (NaN where a sample lacks one).
pub fn aligned(
    params: &[(String, BTreeMap<u64, f64>)],
    values: &[(u64, f64)],
) -> Vec<(String, Vec<f64>)> {
    params
        .iter()
        .map(|(n, map)| {
            let col = values
                .iter()
                .map(|(i, _)| map.get(i).copied().unwrap_or(f64::NAN))
                .collect();
            (n.clone(), col)
        })
        .collect()
}

/// The sensitivity of a metric's per-sample values: Sobol' indices when the dataset is
/// a Saltelli design (`saltelli`), else given-data indices. `seed` fixes the bootstrap.
pub fn sensitivity_of(
    params: &[(String, BTreeMap<u64, f64>)],
    values: &[(u64, f64)],
    saltelli: bool,
    seed: u64,
) -> Sensitivity {
    if saltelli {
        let d = params.len();
        let block = d as u64 + 2;
        let mut rows: BTreeMap<u64, Vec<Option<f64>>> = BTreeMap::new();
        for &(id, v) in values {
            if id == 0 {
                continue;
            }
            let slot = rows
                .entry((id - 1) / block)
                .or_insert_with(|| vec![None; d + 2]);
            slot[((id - 1) % block) as usize] = Some(v);
        }
        let mut s = SaltelliRows {
            ab: vec![Vec::new(); d],
            ..Default::default()
        };
        let mut incomplete = 0;
        for row in rows.values() {
            let Some(row): Option<Vec<f64>> = row.iter().copied().collect() else {
                incomplete += 1;
                continue;
            };
            s.a.push(row[0]);
            s.b.push(row[1]);
            for j in 0..d {
                s.ab[j].push(row[2 + j]);
            }
        }
        let names: Vec<String> = params.iter().map(|p| p.0.clone()).collect();
        return Sensitivity::Saltelli {
            rows: s.a.len(),
            indices: saltelli_indices(&names, &s, seed),
            incomplete,
        };
    }
    let y: Vec<f64> = values.iter().map(|v| v.1).collect();
    Sensitivity::GivenData {
        indices: given_data_indices(&aligned(params, values), &y, seed),
        rho_threshold: spearman_threshold(y.len(), params.len()),
    }
}

/// Whether a value fails a requirement's limit.
fn fails(v: &Verdict, x: f64) -> bool {
    if v.comparator == "<=" {
        x > v.limit
    } else {
        x < v.limit
    }
}

/// A requirement's failure drivers over the samples it judged on a value (rejected
/// samples and missing values are left out); `None` when none or all of them fail.
pub fn drivers_of(v: &Verdict, params: &[(String, BTreeMap<u64, f64>)]) -> Option<FailureDrivers> {
    let failed: Vec<bool> = v.samples.iter().map(|s| fails(v, s.1)).collect();
    failure_drivers(&aligned(params, &v.samples), &failed)
}

/// The failure drivers of every requirement of the dataset's study (or of `study`, a
/// study file given instead) that has both failed and passed samples.
pub fn failure_drivers_report(
    dataset: &Dataset,
    study: Option<&std::path::Path>,
) -> Result<Vec<(String, FailureDrivers)>, CheckError> {
    let (_, s) = load(dataset, study)?;
    drivers_with(dataset, &s.requirements, &parameters(dataset)?)
}

/// The failure drivers of `requirements` on a dataset whose parameters the caller
/// already read (`summary` has them).
pub(super) fn drivers_with(
    dataset: &Dataset,
    requirements: &[crate::study::definition::Requirement],
    params: &[(String, BTreeMap<u64, f64>)],
) -> Result<Vec<(String, FailureDrivers)>, CheckError> {
    Ok(check(dataset, requirements)?
        .iter()
        .filter_map(|v| Some((v.name.clone(), drivers_of(v, params)?)))
        .collect())
}

/// The seed of a dataset's bootstrap intervals: derived from its own seed, so a
/// dataset always shows the same intervals (summary, report, Python alike).
pub fn bootstrap_seed(dataset: &Dataset) -> u64 {
    dataset.manifest.seed ^ 0xB007_5712_A9C0_FFEE
}

/// The sensitivity of one loop's metric at every flight time of a flight dataset
/// (condition `condition`, or every condition with flight times), in time order: each
/// time's values across the samples, with their bootstrap intervals (times in
/// parallel). Empty for a dataset without flight times.
pub fn sensitivity_over_time(
    dataset: &Dataset,
    condition: Option<&str>,
    loop_name: &str,
    metric: &str,
) -> Result<Vec<(String, f64, Sensitivity)>, CheckError> {
    let (_, study) = load(dataset, None)?;
    let saltelli = study.scheme == crate::schema::dispersion::Scheme::Saltelli;
    let params = parameters(dataset)?;
    // (condition, t_s bits) → (sample id, value); t_s ≥ 0, so its bits order as it.
    let mut at: BTreeMap<(String, u64), Vec<(u64, f64)>> = BTreeMap::new();
    for f in dataset.part_files("margins") {
        for b in crate::schema::table::read_parquet(&f)? {
            if b.schema().index_of("t_s").is_err() {
                return Ok(Vec::new());
            }
            let (ids, conds, loops) = (
                col_u64(&b, "sample_id")?,
                col_str(&b, "condition")?,
                col_str(&b, "loop")?,
            );
            let (t, v) = (col_f64(&b, "t_s")?, col_f64(&b, metric)?);
            for i in 0..ids.len() {
                let keep =
                    ids[i] > 0 && loops[i] == loop_name && condition.is_none_or(|c| c == conds[i]);
                if let (true, Some(t), Some(v)) = (keep, t[i], v[i]) {
                    at.entry((conds[i].clone(), t.to_bits()))
                        .or_default()
                        .push((ids[i], v));
                }
            }
        }
    }
    let seed = bootstrap_seed(dataset);
    Ok(at
        .into_par_iter()
        .map(|((c, t), mut values)| {
            values.sort_by_key(|v| v.0);
            (
                c,
                f64::from_bits(t),
                sensitivity_of(&params, &values, saltelli, seed),
            )
        })
        .collect())
}

/// One row per (metric group, parameter) of the sensitivity of each summarized metric:
/// condition, loop, metric, t_s (the flight time, or null for the per-sample value),
/// method, parameter, first (with lo/hi), total (with lo/hi;
/// null for given data), rho and p_value (Kruskal–Wallis across the classes; both
/// null for Saltelli).
pub fn sensitivity_table(groups: &[(String, String, String, Option<f64>, Sensitivity)]) -> Table {
    let mut c: [Vec<String>; 5] = Default::default();
    let mut f: [Vec<Option<f64>>; 8] = Default::default();
    let mut times = Vec::new();
    for (cond, lp, metric, t_s, s) in groups {
        let mut push = |method: &str, name: &str, vals: [Option<f64>; 8]| {
            for (col, v) in c.iter_mut().zip([cond, lp, metric, method, name]) {
                col.push(v.to_string());
            }
            for (col, v) in f.iter_mut().zip(vals) {
                col.push(v);
            }
            times.push(*t_s);
        };
        match s {
            Sensitivity::GivenData { indices, .. } => {
                for g in indices {
                    let e = g.first;
                    push(
                        "given_data",
                        &g.name,
                        [
                            Some(e.value),
                            Some(e.lo),
                            Some(e.hi),
                            None,
                            None,
                            None,
                            Some(g.rho),
                            Some(g.p_value),
                        ],
                    );
                }
            }
            Sensitivity::Saltelli { indices, .. } => {
                for g in indices {
                    let (e, t) = (g.first, g.total);
                    push(
                        "saltelli",
                        &g.name,
                        [
                            Some(e.value),
                            Some(e.lo),
                            Some(e.hi),
                            Some(t.value),
                            Some(t.lo),
                            Some(t.hi),
                            None,
                            None,
                        ],
                    );
                }
            }
        }
    }
    let mut t = Table::new();
    let [cond, lp, metric, method, name] = c;
    t.col("condition", "", Values::Str(cond))
        .col("loop", "", Values::Str(lp))
        .col("metric", "", Values::Str(metric))
        .col("t_s", "s", Values::F64(times))
        .col("method", "", Values::Str(method))
        .col("parameter", "", Values::Str(name));
    for (n, v) in [
        "first", "first_lo", "first_hi", "total", "total_lo", "total_hi", "rho", "p_value",
    ]
    .iter()
    .zip(f)
    {
        t.col(n, "1", Values::F64(v));
    }
    t
}

/// One row per (requirement, parameter) of the failure drivers: requirement, parameter,
/// distance, p_value, threshold, significant, failed, passed, failed_median,
/// passed_median.
pub fn drivers_table(all: &[(String, FailureDrivers)]) -> Table {
    let (mut req, mut name, mut sig) = (Vec::new(), Vec::new(), Vec::new());
    let (mut nf, mut np) = (Vec::new(), Vec::new());
    let mut f: [Vec<Option<f64>>; 5] = Default::default();
    for (r, d) in all {
        for x in &d.drivers {
            req.push(r.clone());
            name.push(x.name.clone());
            sig.push(x.distance > d.threshold);
            nf.push(d.failed as u64);
            np.push(d.passed as u64);
            for (col, v) in f.iter_mut().zip([
                x.distance,
                x.p_value,
                d.threshold,
                x.failed_median,
                x.passed_median,
            ]) {
                col.push(Some(v));
            }
        }
    }
    let mut t = Table::new();
    let [dist, p, th, fm, pm] = f;
    t.col("requirement", "", Values::Str(req))
        .col("parameter", "", Values::Str(name))
        .col("distance", "1", Values::F64(dist))
        .col("p_value", "1", Values::F64(p))
        .col("threshold", "1", Values::F64(th))
        .col("significant", "", Values::Bool(sig))
        .col("failed", "", Values::U64(nf))
        .col("passed", "", Values::U64(np))
        .col("failed_median", "", Values::F64(fm))
        .col("passed_median", "", Values::F64(pm));
    t
}
