//! Python bindings, behind the `python` cargo feature: the extension module
//! `flexmc._flexmc` that the pure-Python package `flexmc` (`src/python/flexmc/`) wraps.
//! A front end like the CLI — it sits above every layer and only calls the library.
//!
//! Tables cross as Arrow record batches through the C data interface (`arrow-pyarrow`):
//! pyarrow takes the buffers over without copying. The GIL is released while the
//! library computes; `Study.run` runs on a worker thread while the calling thread
//! checks Python's signals every 50 ms, so Ctrl-C in a notebook sets the run's cancel
//! flag (finished chunks are written, the dataset stays resumable) and then raises
//! `KeyboardInterrupt`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use arrow_array::RecordBatch;
use arrow_pyarrow::ToPyArrow;
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

use crate::dataset::table::Table;

mod dataset;
mod flight;
mod stats;
mod tune;
mod vehicle;

use vehicle::Vehicle;

create_exception!(
    _flexmc,
    FlexmcError,
    PyException,
    "An analysis could not be carried out (the CLI's exit code 2 for anything but bad input)."
);
create_exception!(
    _flexmc,
    InputError,
    FlexmcError,
    "A bad input: a malformed or invalid file, an unknown field or value (the CLI's exit code 2); the message names the file, the field and the reason."
);

/// Maps a library error to `InputError` when it is about the input, else `FlexmcError`.
fn err<E: std::error::Error + 'static>(e: E) -> PyErr {
    let msg = with_hint(&e);
    if is_input(&e) {
        InputError::new_err(msg)
    } else {
        FlexmcError::new_err(msg)
    }
}

/// The message with what to do about it in Python (the library's errors carry the
/// facts; the arguments that change them are this front end's).
fn with_hint(e: &(dyn std::error::Error + 'static)) -> String {
    use crate::dataset::run::{refusal, Refusal};
    let msg = e.to_string();
    let (inner, hinted) = match refusal(e) {
        Some(Refusal::Incomplete {
            message,
            complete,
            total,
        }) => {
            let hinted = message.replace(
                &format!("({complete} complete samples of {total})"),
                &format!("(pass allow_incomplete=True to use the {complete} complete samples of {total} anyway)"),
            );
            (message, hinted)
        }
        Some(Refusal::NotADataset { message }) => {
            let h = format!("{message} (choose another out, or force=True)");
            (message, h)
        }
        Some(Refusal::OtherDataset { message }) => {
            let h = format!("{message} (choose another out, or force=True to replace it)");
            (message, h)
        }
        Some(Refusal::WriterActive { message, .. }) => {
            let h = format!("{message}; force=True is refused while it writes");
            (message, h)
        }
        None => return msg,
    };
    msg.replace(&inner, &hinted)
}

/// Whether an error is about the user's input, by type: an input or field error, or a
/// module error's variant that wraps one (`#[error(transparent)]` variants hand on
/// their inner error's source, not the inner error, so they are matched here).
fn is_input(e: &(dyn std::error::Error + 'static)) -> bool {
    use crate::dataset::run::RunError;
    use crate::dynamics::linear::ModelError;
    use crate::frequency::loops::LoopError;
    use crate::schema::{FieldError, InputError as In};
    use crate::sim::simulate::SimError;
    use crate::stats::check::CheckError;
    use crate::study::evaluate::EvaluateError;
    let model = |m: &ModelError| matches!(m, ModelError::Vehicle(_));
    let run_input = |r: &RunError| {
        matches!(
            r,
            RunError::Study(_)
                | RunError::Dispersion(_)
                | RunError::NotADataset { .. }
                | RunError::OtherDataset { .. }
        ) || matches!(
            r,
            RunError::Evaluate(EvaluateError::Dispersion(_) | EvaluateError::Flight(_))
        )
    };
    let mut cur: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(x) = cur {
        let wraps_input = x.is::<In>()
            || x.is::<FieldError>()
            || x.downcast_ref::<ModelError>().is_some_and(model)
            || x.downcast_ref::<LoopError>()
                .is_some_and(|l| matches!(l, LoopError::Model(m) if model(m)))
            || x.downcast_ref::<SimError>().is_some_and(|s| match s {
                SimError::Input(_) => true,
                SimError::Model(m) => model(m),
                _ => false,
            })
            || x.downcast_ref::<EvaluateError>().is_some_and(|v| {
                matches!(v, EvaluateError::Dispersion(_) | EvaluateError::Flight(_))
            })
            || x.downcast_ref::<RunError>().is_some_and(run_input)
            // A run behind the subset driver's error: boxed.
            || x.downcast_ref::<Box<RunError>>().is_some_and(|r| run_input(r))
            || x.is::<crate::study::dispersion::DispersionError>()
            || x.downcast_ref::<CheckError>()
                .is_some_and(|c| matches!(c, CheckError::Study(_)));
        if wraps_input {
            return true;
        }
        cur = x.source();
    }
    false
}

/// Waits up to `ms` for `worker` to finish, GIL released; whether it has.
fn wait_for<T>(py: Python<'_>, worker: &std::thread::JoinHandle<T>, ms: u64) -> bool {
    py.detach(|| {
        let t0 = std::time::Instant::now();
        while t0.elapsed() < std::time::Duration::from_millis(ms) {
            if worker.is_finished() {
                return true;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        worker.is_finished()
    })
}

/// What a long call does with its work when Ctrl-C arrives.
#[derive(Clone, Copy, PartialEq)]
pub(crate) enum OnInterrupt {
    /// Work only in memory: raise at once; the worker's result is dropped when it ends.
    Abandon,
    /// Work that writes: set the cancel flag and wait for the worker to stop (it
    /// must then write nothing).
    Wait,
}

/// Runs `f` on a worker thread (GIL released) while this thread checks Python's
/// signals every 20 ms: Ctrl-C sets the flag `f` is given and raises
/// KeyboardInterrupt, so a notebook's long call stops when asked.
pub(crate) fn interruptible<T: Send + 'static>(
    py: Python<'_>,
    on: OnInterrupt,
    f: impl FnOnce(Arc<AtomicBool>) -> PyResult<T> + Send + 'static,
) -> PyResult<T> {
    let cancel = Arc::new(AtomicBool::new(false));
    let c = cancel.clone();
    let worker = std::thread::spawn(move || f(c));
    loop {
        let done = wait_for(py, &worker, 20);
        if done {
            break;
        }
        if let Err(e) = py.check_signals() {
            cancel.store(true, Ordering::SeqCst);
            if on == OnInterrupt::Wait {
                let _ = py.detach(|| worker.join());
            }
            return Err(e);
        }
    }
    worker
        .join()
        .map_err(|_| FlexmcError::new_err("the worker thread panicked"))?
}

fn batch(py: Python<'_>, t: &Table) -> PyResult<Py<PyAny>> {
    let b: RecordBatch = t.batch().map_err(|e| FlexmcError::new_err(e.to_string()))?;
    Ok(b.to_pyarrow(py)?.unbind())
}

fn batches(py: Python<'_>, b: &[RecordBatch]) -> PyResult<Vec<Py<PyAny>>> {
    b.iter().map(|b| Ok(b.to_pyarrow(py)?.unbind())).collect()
}

/// A loaded study.
#[pyclass(module = "flexmc._flexmc", frozen)]
pub struct Study {
    st: Arc<crate::study::Study>,
    path: PathBuf,
}

/// Progress shared between the run thread and the caller: (done, total, run).
type Shared = Arc<Mutex<(u64, u64, u64)>>;

#[pymethods]
impl Study {
    /// Loads a study file (and its vehicles).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Study> {
        let st = py.detach(|| {
            let st = crate::study::Study::load(&path).map_err(err)?;
            crate::study::evaluate::check_dispersions(&st).map_err(err)?;
            Ok::<_, PyErr>(st)
        })?;
        Ok(Study {
            st: Arc::new(st),
            path,
        })
    }

    /// The study's name.
    #[getter]
    fn name(&self) -> String {
        self.st.definition().name.clone()
    }

    /// The study's sample count.
    #[getter]
    fn samples(&self) -> u64 {
        self.st.definition().samples
    }

    /// The default dataset directory (`results/<study name>`).
    #[getter]
    fn default_out(&self) -> PathBuf {
        PathBuf::from("results").join(crate::study::definition::dir_name(
            &self.st.definition().name,
        ))
    }

    /// Runs the study into the dataset `out` (as `flexmc run`). `progress(done,
    /// total, run)` is called from this thread about every 50 ms. Ctrl-C stops the run
    /// between chunks and raises KeyboardInterrupt; the dataset is resumable. Returns
    /// the run summary as a dict.
    #[pyo3(signature = (out, samples=None, seed=None, threads=None, resume=false, force=false, progress=None))]
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        py: Python<'_>,
        out: PathBuf,
        samples: Option<u64>,
        seed: Option<u64>,
        threads: Option<usize>,
        resume: bool,
        force: bool,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Py<PyAny>> {
        if threads == Some(0) {
            return Err(InputError::new_err(
                "threads = 0: need at least 1 (None for one per core)",
            ));
        }
        let cancel = Arc::new(AtomicBool::new(false));
        let evaluated = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let opts = crate::dataset::run::RunOptions {
            out,
            threads: Some(crate::dataset::run::worker_threads(threads).0),
            shard: (0, 1),
            resume,
            force,
            samples,
            seed,
            cancel: Some(cancel.clone()),
            evaluated: Some(evaluated.clone()),
        };
        let shared: Shared = Arc::new(Mutex::new((0, 0, 0)));
        let (st, sh) = (self.st.clone(), shared.clone());
        let worker = std::thread::spawn(move || {
            let mut cb = |p: &crate::dataset::run::Progress| {
                if let Ok(mut g) = sh.lock() {
                    *g = (p.samples_done, p.samples_total, p.samples_run);
                }
            };
            // Each error mapped as itself (a RunError behind the subset driver's
            // transparent wrapper would hide its refusal from the hints).
            if st.definition().subset.is_some() {
                crate::reliability::run_subset(&st, &opts, &mut cb)
                    .map(|r| r.summary)
                    .map_err(err)
            } else {
                crate::dataset::run::run(&st, &opts, &mut cb).map_err(err)
            }
        });
        let mut interrupted = None;
        let mut last = (u64::MAX, 0, 0);
        loop {
            let done = wait_for(py, &worker, 50);
            if interrupted.is_none() {
                if let Err(e) = py.check_signals() {
                    cancel.store(true, Ordering::SeqCst);
                    interrupted = Some(e);
                }
            }
            let chunks = *shared
                .lock()
                .map_err(|_| FlexmcError::new_err("progress lock poisoned"))?;
            // Between chunks: the samples evaluated so far inside unfinished ones too
            // (done = skipped + every sample evaluated, at least what chunks report).
            let (finished, total, run) = chunks;
            let inside = evaluated.load(Ordering::Relaxed).max(run);
            let now = (
                (finished + (inside - run)).min(total.max(finished)),
                total,
                inside,
            );
            if let Some(cb) = &progress {
                if now != last && now.1 > 0 && interrupted.is_none() {
                    last = now;
                    if let Err(e) = cb.call1(py, now) {
                        cancel.store(true, Ordering::SeqCst);
                        interrupted = Some(e);
                    }
                }
            }
            if done {
                break;
            }
        }
        let s = worker
            .join()
            .map_err(|_| FlexmcError::new_err("the run thread panicked"))??;
        let d = pyo3::types::PyDict::new(py);
        d.set_item("samples_run", s.samples_run)?;
        d.set_item("chunks_run", s.chunks_run)?;
        d.set_item("chunks_skipped", s.chunks_skipped)?;
        d.set_item("rejected", s.rejected)?;
        d.set_item("failed", s.failed)?;
        d.set_item("interrupted", s.interrupted)?;
        d.set_item("chunks_complete", s.dataset_chunks.0)?;
        d.set_item("chunks_total", s.dataset_chunks.1)?;
        if let Some(e) = interrupted {
            // What the stopped run did goes with the exception (Study.last_run).
            e.value(py).setattr("run_summary", d)?;
            return Err(e);
        }
        Ok(d.into_any().unbind())
    }

    /// One sample evaluated in memory (0 = nominal) with the draws it has in a run of
    /// `samples` samples from `seed` (default: the study's; Latin hypercube strata
    /// depend on the count): (status, message, draws as a dict, [(condition, t_s,
    /// margins, modes, response)] with pyarrow record batches).
    #[pyo3(signature = (sample_id, samples=None, seed=None))]
    #[allow(clippy::type_complexity)]
    fn evaluate(
        &self,
        py: Python<'_>,
        sample_id: u64,
        samples: Option<u64>,
        seed: Option<u64>,
    ) -> PyResult<(
        String,
        String,
        Py<PyAny>,
        Vec<(String, Option<f64>, Py<PyAny>, Py<PyAny>, Py<PyAny>)>,
    )> {
        let st = self.st.clone();
        let (r, cols) = interruptible(py, OnInterrupt::Abandon, move |_| {
            let st = &st;
            let n = samples.unwrap_or(st.definition().samples);
            if st.definition().subset.is_some() && sample_id > 0 {
                return Err(InputError::new_err(format!(
                    "sample {sample_id}: a subset study's samples are the states of its chains, drawn from the previous level's results; re-run one from its dataset (Dataset.rerun), which reads its recorded coordinates"
                )));
            }
            if sample_id > n {
                return Err(InputError::new_err(format!(
                    "sample {sample_id}: a run of {n} samples has ids 0 (nominal) to {n}"
                )));
            }
            let ev =
                crate::study::evaluate::Evaluator::new(st, n, seed.unwrap_or(st.definition().seed))
                    .map_err(err)?
                    .with_responses(true);
            Ok((ev.evaluate(st, sample_id), ev.columns()))
        })?;
        let draws = pyo3::types::PyDict::new(py);
        for (c, v) in cols.iter().zip(&r.values) {
            draws.set_item(c, *v)?;
        }
        let mut conds = Vec::new();
        for c in &r.conditions {
            if let Some(m) = &c.margins {
                let (mut a, mut b, mut resp) = crate::dataset::tables::report_tables(m);
                if let Some(t) = c.t_s {
                    for tb in [&mut a, &mut b, &mut resp] {
                        flight::lead_t_s(tb, t);
                    }
                }
                conds.push((
                    c.condition.clone(),
                    c.t_s,
                    batch(py, &a)?,
                    batch(py, &b)?,
                    batch(py, &resp)?,
                ));
            }
        }
        Ok((
            r.status.as_str().to_string(),
            r.message.clone(),
            draws.into_any().unbind(),
            conds,
        ))
    }

    /// This study with each definition path of `values_json` (`[[path, value], …]`)
    /// set on every vehicle it analyses: its text with those `[[set]]` entries added
    /// (the dataset of a run records that text, so check, report and rerun see the
    /// edited design), validated as a file would be; no file is written.
    fn with_values(&self, py: Python<'_>, values_json: &str) -> PyResult<Study> {
        let sets = vehicle::parse_values(values_json)?;
        let (st, path) = (&self.st, &self.path);
        let st = py.detach(|| -> PyResult<crate::study::Study> {
            let shown = path.display().to_string();
            let mut t: toml::Table = st
                .text
                .parse()
                .map_err(|e| InputError::new_err(format!("{shown}: {e}")))?;
            let entry = t
                .entry("set")
                .or_insert_with(|| toml::Value::Array(Vec::new()));
            let toml::Value::Array(arr) = entry else {
                return Err(InputError::new_err(format!(
                    "{shown}: set: an array of tables [[set]]"
                )));
            };
            for (p, x) in sets {
                let value = toml::Value::try_from(&x)
                    .map_err(|e| InputError::new_err(format!("with_values.{p}: {x}: {e}")))?;
                let mut row = toml::Table::new();
                row.insert("path".into(), toml::Value::String(p));
                row.insert("value".into(), value);
                arr.push(toml::Value::Table(row));
            }
            let body = toml::to_string(&t).map_err(|e| FlexmcError::new_err(e.to_string()))?;
            let text = format!("# {shown} with values set in memory (Study.with_values)\n{body}");
            let st = crate::study::Study::from_text(&text, path).map_err(err)?;
            crate::study::evaluate::check_dispersions(&st).map_err(err)?;
            Ok(st)
        })?;
        Ok(Study {
            st: Arc::new(st),
            path: self.path.clone(),
        })
    }

    /// The study text's hash (a dataset's `study_hash` when it is of this study).
    #[getter]
    fn study_hash(&self) -> String {
        crate::study::definition::text_hash(&self.st.text)
    }

    /// The study file's path.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }
}

/// The record batches of one dataset table (`margins`, `samples`, `modes`,
/// `histories`, …), read from its complete chunks' part files in order, after every
/// part's content hash is checked.
#[pyfunction]
#[pyo3(signature = (dataset, table, allow_incomplete=false))]
fn read_table(
    py: Python<'_>,
    dataset: PathBuf,
    table: &str,
    allow_incomplete: bool,
) -> PyResult<Vec<Py<PyAny>>> {
    let b = py.detach(|| -> Result<Vec<RecordBatch>, PyErr> {
        let ds =
            crate::dataset::integrity::Dataset::open(&dataset, allow_incomplete).map_err(err)?;
        let dir = ds.dir.join(table);
        if !dir.is_dir() {
            return Err(InputError::new_err(format!(
                "{}: no table '{table}'",
                dataset.display()
            )));
        }
        // Only what the dataset vouches for: the complete chunks' sealed parts (never
        // a stray or an unfinished file), or the derived table's one file.
        if crate::dataset::layout::DERIVED.contains(&table) {
            crate::dataset::table::read_file(&crate::dataset::layout::derived_file(&ds.dir, table))
                .map_err(err)
        } else {
            ds.read_table(table).map_err(err)
        }
    })?;
    batches(py, &b)
}

/// A dataset's identity, read and checked as every reader opens it (an `InputError`
/// for a directory that is no dataset, or an incomplete one unless
/// `allow_incomplete`): (study name, study hash, N, seed, flexmc version, study file,
/// samples of the complete chunks and of the whole run, nominal included).
#[pyfunction]
#[pyo3(signature = (dataset, allow_incomplete=false))]
#[allow(clippy::type_complexity)]
fn dataset_identity(
    py: Python<'_>,
    dataset: PathBuf,
    allow_incomplete: bool,
) -> PyResult<(String, String, u64, u64, String, String, u64, u64)> {
    py.detach(|| {
        // Whatever keeps a directory from being read as a dataset is about the input.
        let ds = crate::dataset::integrity::Dataset::open(&dataset, allow_incomplete)
            .map_err(|e| InputError::new_err(with_hint(&e)))?;
        let (done, total) = ds.sample_counts();
        let m = ds.manifest;
        Ok((
            m.study_name,
            m.study_hash,
            m.samples,
            m.seed,
            m.flexmc_version,
            m.study_path,
            done,
            total,
        ))
    })
}

/// `flexmc report`: the HTML page of a dataset written to `out` (atomically: a page
/// or nothing); returns the figure ids.
#[pyfunction]
#[pyo3(signature = (dataset, out, study=None, max_curves=200, allow_incomplete=false, worst_cases=Vec::new()))]
fn report(
    py: Python<'_>,
    dataset: PathBuf,
    out: PathBuf,
    study: Option<PathBuf>,
    max_curves: usize,
    allow_incomplete: bool,
    worst_cases: Vec<PathBuf>,
) -> PyResult<Vec<String>> {
    if max_curves == 0 {
        return Err(InputError::new_err("max_curves: at least 1"));
    }
    // Ctrl-C raises at once; the page, built on, is then not written.
    interruptible(py, OnInterrupt::Abandon, move |stop| {
        let ds =
            crate::dataset::integrity::Dataset::open(&dataset, allow_incomplete).map_err(err)?;
        let opt = crate::report::ReportOptions {
            study,
            max_curves,
            worst_cases,
            ..Default::default()
        };
        let (html, summary) = crate::report::build(&ds, &opt, &mut |_| {}).map_err(err)?;
        if stop.load(Ordering::SeqCst) {
            return Err(FlexmcError::new_err("report interrupted: no page written"));
        }
        let tmp = out.with_extension("html.partial");
        std::fs::write(&tmp, html.as_bytes())
            .and_then(|_| std::fs::rename(&tmp, &out))
            .map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                FlexmcError::new_err(format!("{}: {e}", out.display()))
            })?;
        Ok(summary.figures)
    })
}

/// The verdicts of the study's requirements on a dataset, as a record batch (the
/// table `flexmc check --parquet` writes).
#[pyfunction]
#[pyo3(signature = (dataset, study=None, allow_incomplete=false))]
fn check(
    py: Python<'_>,
    dataset: PathBuf,
    study: Option<PathBuf>,
    allow_incomplete: bool,
) -> PyResult<Py<PyAny>> {
    let t = interruptible(py, OnInterrupt::Abandon, move |_| {
        let ds =
            crate::dataset::integrity::Dataset::open(&dataset, allow_incomplete).map_err(err)?;
        let (_, st) = crate::stats::check::load(&ds, study.as_deref()).map_err(err)?;
        let v = crate::stats::check::check(&ds, &st.requirements).map_err(err)?;
        Ok(crate::stats::check::verdict_table(&v))
    })?;
    batch(py, &t)
}

/// One re-run case: (sample id, condition, t_s, error message or None, [margins,
/// modes, response] or None, time history or None).
type RerunRow = (
    u64,
    String,
    Option<f64>,
    Option<String>,
    Option<Vec<Py<PyAny>>>,
    Option<Py<PyAny>>,
);

/// Re-runs samples of a dataset with exactly their draws (`flexmc rerun`): per sample
/// and condition, the margins tables and the full time history.
#[pyfunction]
#[pyo3(signature = (dataset, ids, study=None, allow_incomplete=false))]
fn rerun(
    py: Python<'_>,
    dataset: PathBuf,
    ids: Vec<u64>,
    study: Option<PathBuf>,
    allow_incomplete: bool,
) -> PyResult<Vec<RerunRow>> {
    let cases = interruptible(py, OnInterrupt::Abandon, move |_| {
        crate::dataset::run::rerun(&dataset, study.as_deref(), &ids, true, allow_incomplete)
            .map_err(err)
    })?;
    let mut out = Vec::new();
    for c in cases {
        let row = match c.outcome {
            Err(msg) => (c.id, c.condition, c.t_s, Some(msg), None, None),
            Ok((m, th)) => {
                let m = match m {
                    Some(rep) => {
                        let (mut a, mut b, mut r) = crate::dataset::tables::report_tables(&rep);
                        if let Some(t) = c.t_s {
                            for tb in [&mut a, &mut b, &mut r] {
                                flight::lead_t_s(tb, t);
                            }
                        }
                        Some(vec![batch(py, &a)?, batch(py, &b)?, batch(py, &r)?])
                    }
                    None => None,
                };
                let th = match th {
                    Some(th) => Some(batch(py, &crate::dataset::tables::time_history_table(&th))?),
                    None => None,
                };
                (c.id, c.condition, c.t_s, None, m, th)
            }
        };
        out.push(row);
    }
    Ok(out)
}

/// Margins of a loop from elsewhere (a python-control system, say) as a state space:
/// the margins, crossings, skewed-disk and response tables of `flexmc loop-margins`.
#[pyfunction]
#[pyo3(signature = (a, b, c, d, names, delay_s, positive=false, sigmas=vec![-1.0, 0.0, 1.0]))]
#[allow(clippy::too_many_arguments)]
fn loop_margins(
    py: Python<'_>,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    c: Vec<Vec<f64>>,
    d: Vec<Vec<f64>>,
    names: Vec<String>,
    delay_s: Vec<f64>,
    positive: bool,
    sigmas: Vec<f64>,
) -> PyResult<Vec<Py<PyAny>>> {
    let m = |rows: &Vec<Vec<f64>>, cols: usize| -> PyResult<nalgebra::DMatrix<f64>> {
        for (i, r) in rows.iter().enumerate() {
            if r.len() != cols {
                return Err(InputError::new_err(format!(
                    "row {i} has {} entries, expected {cols}",
                    r.len()
                )));
            }
        }
        Ok(nalgebra::DMatrix::from_fn(rows.len(), cols, |i, j| {
            rows[i][j]
        }))
    };
    let n = a.len();
    let nu = b.first().map_or(0, |r| r.len());
    let (a, b, c, d) = (m(&a, n)?, m(&b, nu)?, m(&c, n)?, m(&d, nu)?);
    let tables = py.detach(|| -> Result<[Table; 4], PyErr> {
        let input =
            crate::model::loops::LoopInput::state_space(names, a, b, c, d, delay_s, "python")
                .map_err(err)?;
        let opts = crate::frequency::anyloop::LoopOptions {
            feedback: if positive {
                crate::frequency::anyloop::Feedback::Positive
            } else {
                crate::frequency::anyloop::Feedback::Negative
            },
            sigmas,
            ..Default::default()
        };
        let r = crate::frequency::anyloop::margins_of(&input, &opts).map_err(err)?;
        Ok(crate::dataset::tables::loop_report_tables(&r))
    })?;
    tables.iter().map(|t| batch(py, t)).collect()
}

/// A record batch made in Rust (one f64 column `x` of n values) and the address of
/// its value buffer, so a test can see that pyarrow keeps the same memory.
#[pyfunction]
fn _batch_with_address(py: Python<'_>, n: usize) -> PyResult<(Py<PyAny>, usize)> {
    let mut t = Table::new();
    t.col(
        "x",
        "",
        crate::dataset::table::Values::F64((0..n).map(|i| Some(i as f64)).collect()),
    );
    let b = t.batch().map_err(|e| FlexmcError::new_err(e.to_string()))?;
    let addr = b.column(0).to_data().buffers()[0].as_ptr() as usize;
    Ok((b.to_pyarrow(py)?.unbind(), addr))
}

/// The extension module.
#[pymodule]
#[pyo3(name = "_flexmc")]
fn flexmc_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Vehicle>()?;
    m.add_class::<flight::Flight>()?;
    m.add_function(wrap_pyfunction!(flight::parse_times, m)?)?;
    m.add_class::<Study>()?;
    m.add_function(wrap_pyfunction!(read_table, m)?)?;
    m.add_function(wrap_pyfunction!(dataset_identity, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::dataset_status, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::plan, m)?)?;
    m.add_function(wrap_pyfunction!(report, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(stats::summary, m)?)?;
    m.add_function(wrap_pyfunction!(stats::sensitivity, m)?)?;
    m.add_function(wrap_pyfunction!(stats::failure_drivers, m)?)?;
    m.add_function(wrap_pyfunction!(stats::sensitivity_over_time, m)?)?;
    m.add_function(wrap_pyfunction!(stats::rare_event, m)?)?;
    m.add_function(wrap_pyfunction!(rerun, m)?)?;
    m.add_function(wrap_pyfunction!(loop_margins, m)?)?;
    m.add_function(wrap_pyfunction!(tune::tune, m)?)?;
    m.add_function(wrap_pyfunction!(_batch_with_address, m)?)?;
    m.add("FlexmcError", m.py().get_type::<FlexmcError>())?;
    m.add("InputError", m.py().get_type::<InputError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
