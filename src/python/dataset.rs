//! `Dataset.status()` and `flexmc.plan` from Python: what `flexmc status` and `flexmc
//! plan` say, as values.

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::{with_hint, InputError};
use crate::dataset::integrity::{live_writers, ChunkState, Dataset};

/// `flexmc status` as a dict: identity, chunk states (bad ones with the reason),
/// sample counts by status, part files per table, whether a run holds the dataset
/// and the writers at work. `verify` hashes every part (else the samples table's).
#[pyfunction]
#[pyo3(signature = (dataset, verify=false))]
pub(super) fn dataset_status(
    py: Python<'_>,
    dataset: PathBuf,
    verify: bool,
) -> PyResult<Py<PyAny>> {
    type Status = (
        Dataset,
        std::collections::BTreeMap<String, u64>,
        Vec<(String, usize)>,
        (bool, Vec<crate::dataset::integrity::Writer>),
    );
    let (ds, counts, parts, (live, writers)) = py.detach(|| -> PyResult<Status> {
        let mut ds = Dataset::inspect(&dataset).map_err(|e| InputError::new_err(with_hint(&e)))?;
        ds.verify(if verify { None } else { Some(&["samples"]) });
        let counts = ds.status_counts().map_err(super::err)?;
        let parts = ds
            .manifest
            .tables
            .iter()
            .filter(|t| !crate::dataset::layout::DERIVED.contains(&t.as_str()))
            .map(|t| (t.clone(), ds.part_files(t).len()))
            .collect();
        let w = live_writers(&ds.dir);
        Ok((ds, counts, parts, w))
    })?;
    let d = PyDict::new(py);
    let (done, all) = ds.sample_counts();
    let state = |s: &ChunkState| match s {
        ChunkState::Complete(_) => "complete",
        ChunkState::Bad(_) => "bad",
        _ => "missing",
    };
    let count = |k: &str| ds.chunks.iter().filter(|c| state(&c.state) == k).count();
    d.set_item("complete", done == all)?;
    d.set_item("samples_done", done)?;
    d.set_item("samples_total", all)?;
    for k in ["ok", "rejected", "failed"] {
        d.set_item(k, counts.get(k).copied().unwrap_or(0))?;
    }
    d.set_item("chunks_complete", count("complete"))?;
    d.set_item("chunks_missing", count("missing"))?;
    d.set_item("chunks_total", ds.chunks.len())?;
    let bad: Vec<(u64, u64, String)> = ds
        .chunks
        .iter()
        .filter_map(|c| match &c.state {
            ChunkState::Bad(r) => Some((c.first, c.last, r.clone())),
            _ => None,
        })
        .collect();
    d.set_item("bad_chunks", bad)?;
    d.set_item(
        "part_files",
        parts
            .into_iter()
            .collect::<std::collections::BTreeMap<_, _>>(),
    )?;
    d.set_item("live", live)?;
    let ws: Vec<(String, u64, Vec<(u64, u64)>)> = writers
        .into_iter()
        .map(|w| (w.host, w.pid, w.chunks))
        .collect();
    d.set_item("writers", ws)?;
    Ok(d.into_any().unbind())
}

/// The samples needed to show P(success) ≥ `probability` at `confidence` with at most
/// `failures` failures (`flexmc plan`).
#[pyfunction]
#[pyo3(signature = (probability, confidence, failures=0))]
pub(super) fn plan(probability: f64, confidence: f64, failures: u64) -> PyResult<u64> {
    let inside = |x: f64| x > 0.0 && x < 1.0;
    if !inside(probability) {
        return Err(InputError::new_err(format!(
            "probability = {probability}: must lie strictly between 0 and 1"
        )));
    }
    if !inside(confidence) {
        return Err(InputError::new_err(format!(
            "confidence = {confidence}: must lie strictly between 0 and 1"
        )));
    }
    if failures > crate::stats::MAX_PLAN_FAILURES {
        return Err(InputError::new_err(format!(
            "failures = {failures}: at most {} (the demonstration would need more samples than any study runs)",
            crate::stats::MAX_PLAN_FAILURES
        )));
    }
    Ok(crate::stats::required_samples(
        probability,
        confidence,
        failures,
    ))
}
