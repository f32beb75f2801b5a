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
    py.detach(|| {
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
    let t = py.detach(|| {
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
    let t = py.detach(|| {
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
    let t = py.detach(|| {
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
