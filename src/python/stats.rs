//! A dataset's statistics for Python: the `flexmc summary` text, and what drives each
//! metric and each requirement's failures as Arrow tables.

use std::path::PathBuf;

use pyo3::prelude::*;

use super::{batch, err};

/// The `flexmc summary` report of a dataset as text.
#[pyfunction]
#[pyo3(signature = (dataset, metrics=None, top=5, allow_incomplete=false))]
pub(super) fn summary(
    py: Python<'_>,
    dataset: PathBuf,
    metrics: Option<Vec<String>>,
    top: usize,
    allow_incomplete: bool,
) -> PyResult<String> {
    super::interruptible(py, super::OnInterrupt::Abandon, move |_| {
        let ds =
            crate::dataset::integrity::Dataset::open(&dataset, allow_incomplete).map_err(err)?;
        let want = metrics.unwrap_or_default();
        let r = crate::stats::check::summary_report(&ds, &want, top).map_err(err)?;
        Ok(r.to_string())
    })
}

/// What drives each summarized metric (`flexmc summary`'s sensitivity) as a table: one
/// row per condition, loop, metric and parameter.
#[pyfunction]
#[pyo3(signature = (dataset, metrics=None, allow_incomplete=false))]
pub(super) fn sensitivity(
    py: Python<'_>,
    dataset: PathBuf,
    metrics: Option<Vec<String>>,
    allow_incomplete: bool,
) -> PyResult<Py<PyAny>> {
    let t = super::interruptible(py, super::OnInterrupt::Abandon, move |_| {
        let ds =
            crate::dataset::integrity::Dataset::open(&dataset, allow_incomplete).map_err(err)?;
        let want = metrics.unwrap_or_else(|| {
            crate::frequency::metrics::SUMMARY_DEFAULT
                .map(String::from)
                .to_vec()
        });
        let r = crate::stats::check::summary_report(&ds, &want, 0).map_err(err)?;
        let groups: Vec<_> = r
            .metrics
            .into_iter()
            .map(|m| (m.condition, m.loop_name, m.metric, None, m.sensitivity))
            .collect();
        Ok::<_, PyErr>(crate::stats::check::sensitivity_table(&groups))
    })?;
    batch(py, &t)
}

/// Each requirement's failure drivers (Kolmogorov–Smirnov, failed vs passed samples) as
/// a table: one row per requirement and parameter.
#[pyfunction]
#[pyo3(signature = (dataset, study=None, allow_incomplete=false))]
pub(super) fn failure_drivers(
    py: Python<'_>,
    dataset: PathBuf,
    study: Option<PathBuf>,
    allow_incomplete: bool,
) -> PyResult<Py<PyAny>> {
    let t = super::interruptible(py, super::OnInterrupt::Abandon, move |_| {
        let ds =
            crate::dataset::integrity::Dataset::open(&dataset, allow_incomplete).map_err(err)?;
        let d = crate::stats::check::failure_drivers_report(&ds, study.as_deref()).map_err(err)?;
        Ok::<_, PyErr>(crate::stats::check::drivers_table(&d))
    })?;
    batch(py, &t)
}

/// The sensitivity of one loop's metric at every flight time of a flight dataset, as
/// a table with a `t_s` column.
#[pyfunction]
#[pyo3(signature = (dataset, loop_name, metric, condition=None, allow_incomplete=false))]
pub(super) fn sensitivity_over_time(
    py: Python<'_>,
    dataset: PathBuf,
    loop_name: String,
    metric: String,
    condition: Option<String>,
    allow_incomplete: bool,
) -> PyResult<Py<PyAny>> {
    let t = super::interruptible(py, super::OnInterrupt::Abandon, move |_| {
        let ds =
            crate::dataset::integrity::Dataset::open(&dataset, allow_incomplete).map_err(err)?;
        let per = crate::stats::check::sensitivity_over_time(
            &ds,
            condition.as_deref(),
            &loop_name,
            &metric,
        )
        .map_err(err)?;
        let groups: Vec<_> = per
            .into_iter()
            .map(|(c, t, s)| (c, loop_name.clone(), metric.clone(), Some(t), s))
            .collect();
        Ok::<_, PyErr>(crate::stats::check::sensitivity_table(&groups))
    })?;
    batch(py, &t)
}

/// What `rare_event` returns: (requirement, probability, CoV, interval low, interval
/// high, failures found, evaluations, levels table, points table).
type RareEventRow = (
    String,
    f64,
    f64,
    f64,
    f64,
    bool,
    usize,
    Py<PyAny>,
    Py<PyAny>,
);

/// Subset simulation of one requirement of the study `path` (as `flexmc rare-event`,
/// GIL released).
#[pyfunction]
#[pyo3(signature = (path, requirement=None, per_level=1000, p0=0.1, max_levels=12, seed=1, threads=None))]
#[allow(clippy::too_many_arguments)]
pub(super) fn rare_event(
    py: Python<'_>,
    path: PathBuf,
    requirement: Option<String>,
    per_level: usize,
    p0: f64,
    max_levels: usize,
    seed: u64,
    threads: Option<usize>,
) -> PyResult<RareEventRow> {
    let (name, r, levels, points) =
        super::interruptible(py, super::OnInterrupt::Abandon, move |_| {
            let study = crate::study::Study::load(&path).map_err(err)?;
            let limit =
                crate::reliability::StudyLimit::new(&study, requirement.as_deref()).map_err(err)?;
            let settings = crate::reliability::SubsetSettings {
                per_level,
                p0,
                max_levels,
                seed,
                ..Default::default()
            };
            let (n, _) = crate::dataset::run::worker_threads(threads);
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| super::FlexmcError::new_err(e.to_string()))?;
            let r = pool
                .install(|| {
                    crate::reliability::subset_simulation(limit.dims(), |x| limit.g(x), &settings)
                })
                .map_err(err)?;
            let levels = crate::reliability::subset_levels_table(&r);
            let points = crate::reliability::subset_points_table(&r, &limit);
            Ok((limit.requirement.name.clone(), r, levels, points))
        })?;
    Ok((
        name,
        r.probability,
        r.cov,
        r.interval.0,
        r.interval.1,
        r.reached,
        r.evaluations,
        batch(py, &levels)?,
        batch(py, &points)?,
    ))
}
