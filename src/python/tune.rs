//! `flexmc.tune` (the binding `Study.tune` calls): a tuning file run as `flexmc tune
//! --no-verify` does, its result as Python values and Arrow tables.

use std::path::PathBuf;

use pyo3::prelude::*;

use super::{batch, err, FlexmcError};
use crate::dataset::table::{Table, Values};

/// What `tune` returns: (study file the tuning names, parameter paths, initial values,
/// tuned values, feasible on the design set, constraints table, history table, tuned
/// study file, tuned vehicle and flight files).
type TuneRow = (
    PathBuf,
    Vec<String>,
    Vec<f64>,
    Vec<f64>,
    bool,
    Py<PyAny>,
    Py<PyAny>,
    PathBuf,
    Vec<PathBuf>,
);

/// Runs the tuning file `path` (as `flexmc tune --no-verify`, GIL released) and writes
/// the tuned files beside the originals.
#[pyfunction]
#[pyo3(signature = (path, threads=None))]
pub(super) fn tune(py: Python<'_>, path: PathBuf, threads: Option<usize>) -> PyResult<TuneRow> {
    // Ctrl-C stops the search (the tuning's own cancel) and writes no tuned file.
    let (study, r, hist, files) =
        super::interruptible(py, super::OnInterrupt::Wait, move |stop| {
            let t = crate::tune::Tuning::load(&path).map_err(err)?;
            let (n, _) = crate::dataset::run::worker_threads(threads);
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| FlexmcError::new_err(e.to_string()))?;
            let (r, obj) = pool
                .install(|| {
                    let control = crate::tune::RunControl {
                        cancel: Some(&stop),
                        ..Default::default()
                    };
                    crate::tune::tune(&t, &control, &mut |_| {})
                })
                .map_err(err)?;
            if stop.load(std::sync::atomic::Ordering::SeqCst) {
                return Err(FlexmcError::new_err(
                    "tuning interrupted: no tuned file written",
                ));
            }
            let hist = r.history_table(&obj);
            let files = crate::tune::write_tuned(&t, &r.tuned).map_err(err)?;
            Ok((PathBuf::from(&t.study.path), r, hist, files))
        })?;
    let mut c = Table::new();
    let cs = &r.constraints;
    c.col(
        "name",
        "",
        Values::Str(cs.iter().map(|c| c.name.clone()).collect()),
    )
    .col(
        "metric",
        "",
        Values::Str(cs.iter().map(|c| c.metric.clone()).collect()),
    )
    .col(
        "comparator",
        "",
        Values::Str(cs.iter().map(|c| c.comparator.to_string()).collect()),
    )
    .col(
        "bound",
        "",
        Values::F64(cs.iter().map(|c| Some(c.bound)).collect()),
    )
    .col(
        "plant",
        "",
        Values::Str(cs.iter().map(|c| c.plant_name.clone()).collect()),
    )
    .col(
        "goal",
        "",
        Values::Bool(cs.iter().map(|c| c.goal).collect()),
    )
    .col(
        "feasibility",
        "",
        Values::Bool(cs.iter().map(|c| c.hard).collect()),
    )
    .col(
        "slack_initial",
        "",
        Values::F64(r.slacks_initial.iter().map(|x| Some(*x)).collect()),
    )
    .col(
        "slack_tuned",
        "",
        Values::F64(r.slacks_tuned.iter().map(|x| Some(*x)).collect()),
    );
    Ok((
        study,
        r.paths.clone(),
        r.initial.clone(),
        r.tuned.clone(),
        r.feasible(),
        batch(py, &c)?,
        batch(py, &hist)?,
        files.study,
        files.vehicles,
    ))
}
