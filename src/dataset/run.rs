//! The dispersion runner: draws every sample from its own stream, runs the analyses
//! across cores (rayon), and writes the dataset as one part file per table and chunk
//! of samples, each atomically and durably. A killed run leaves only complete chunks,
//! which the next run of the same command skips; any number of processes (shards,
//! Slurm array tasks, copies) fill one dataset directory through per-chunk locks, so
//! shards need no merge step.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use rayon::prelude::*;

use crate::dataset::integrity::{chunk_state, ChunkState, IntegrityError};
use crate::dataset::layout::{self, CHUNK_TABLES, LOCKS, MANIFEST, PARTS_KEY};
use crate::dataset::table::{Table, Values};
use crate::dataset::tables::{margins_table, modes_table, time_history_table};
use crate::frequency::margins::analyze;
use crate::study::definition as study;
use crate::study::dispersion::Sampler;
use crate::study::evaluate::{Evaluator, SampleResult, SampleStatus};
use crate::study::Study;

#[derive(Debug, thiserror::Error)]
/// Why a run could not start or complete.
pub enum RunError {
    #[error("{0}")]
    /// A bad option or dataset directory (the message says which and why).
    Setup(String),
    #[error(transparent)]
    /// A dispersion could not be resolved against the vehicle.
    Dispersion(#[from] crate::study::dispersion::DispersionError),
    #[error(transparent)]
    /// The study's samplers could not be built.
    Evaluate(#[from] crate::study::evaluate::EvaluateError),
    #[error(transparent)]
    /// A part file could not be written.
    Output(#[from] crate::dataset::table::OutputError),
    #[error(transparent)]
    /// The dataset is incomplete or its identity unreadable.
    Integrity(#[from] IntegrityError),
    #[error("{path}: {source}")]
    /// A file or directory operation failed.
    Io {
        /// The file or directory.
        path: String,
        #[source]
        /// The operating system's error.
        source: std::io::Error,
    },
}

/// Most worker threads a run starts per core: more only adds contention.
pub const MAX_THREADS_PER_CORE: usize = 4;

/// Finished chunks waiting for the writer: enough to keep the workers busy while one is
/// encoded, few enough that memory stays bounded.
const WRITE_QUEUE: usize = 2;

/// Chunks computing at once: with two, no worker idles at a chunk's end.
const IN_FLIGHT: usize = 2;

#[derive(Debug, Clone, Default)]
/// How to run a study.
pub struct RunOptions {
    /// Dataset directory.
    pub out: PathBuf,
    /// Worker threads (None: one per core; at most [`MAX_THREADS_PER_CORE`] per core).
    pub threads: Option<usize>,
    /// (k, n): run chunks with index % n == k (0-based k).
    pub shard: (u64, u64),
    /// Require an existing dataset of the same identity (a run joins one anyway).
    pub resume: bool,
    /// Replace an existing dataset of this or another study (refused while another
    /// process is writing it).
    pub force: bool,
    /// Sample count instead of the study's.
    pub samples: Option<u64>,
    /// Master seed instead of the study's.
    pub seed: Option<u64>,
    /// Set (by a signal handler, say) to stop: chunks in flight are abandoned, finished
    /// ones are written, and the run returns with `interrupted`.
    pub cancel: Option<Arc<AtomicBool>>,
}

pub use super::manifest::Manifest;

#[derive(Debug, Clone, Default)]
/// What a run did.
pub struct RunSummary {
    /// Chunks of this run's share (its shard).
    pub chunks_share: u64,
    /// Chunks computed and written by this run.
    pub chunks_run: u64,
    /// Chunks found complete and skipped.
    pub chunks_skipped: u64,
    /// Chunks completed by another live writer while this run waited for them.
    pub chunks_by_others: u64,
    /// Chunks found bad (unreadable, wrong rows or metadata) and recomputed.
    pub chunks_repaired: u64,
    /// Samples computed by this run.
    pub samples_run: u64,
    /// Samples rejected (unphysical or invalid vehicle).
    pub rejected: u64,
    /// Samples whose analysis failed.
    pub failed: u64,
    /// Whether this run wrote the envelopes (it completed a dataset with simulations).
    pub envelopes: bool,
    /// Stopped by `cancel` before its share was complete.
    pub interrupted: bool,
    /// Complete chunks of the whole dataset when the run ended, and all its chunks.
    pub dataset_chunks: (u64, u64),
}

/// Where a run is, after every chunk.
#[derive(Debug, Clone, Copy, Default)]
pub struct Progress {
    /// Samples of this run's share done (computed, skipped or done by others).
    pub samples_done: u64,
    /// Samples in this run's share.
    pub samples_total: u64,
    /// Samples computed by this run so far (for the rate).
    pub samples_run: u64,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Opens (creating) a lock file.
fn lock_file(path: &Path) -> Result<File, RunError> {
    std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(path)
        .map_err(io(path))
}

/// Records who holds a lock (for `flexmc status`): host, pid, start time.
fn note_holder(f: &mut File) {
    use std::io::{Seek, Write};
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "?".into());
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let _ = f.set_len(0);
    let _ = f.seek(std::io::SeekFrom::Start(0));
    let _ = write!(
        f,
        "host={host} pid={} since_unix_s={now}",
        std::process::id()
    );
}

/// Writes `dataset.json` durably: temporary file, fsync, rename, fsync of the directory.
fn write_manifest(out: &Path, m: &Manifest) -> Result<(), RunError> {
    let mpath = out.join(MANIFEST);
    let tmp = layout::tmp_of(&mpath);
    {
        use std::io::Write;
        let mut f = File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(
            serde_json::to_string_pretty(m)
                .expect("manifest serializes")
                .as_bytes(),
        )
        .map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
    }
    std::fs::rename(&tmp, &mpath).map_err(io(&mpath))?;
    layout::sync_dir(out).map_err(io(out))
}

/// Creates the dataset `out` with identity `m`, or joins it when it already holds the
/// same identity, under the identity lock, so runs started at the same instant agree
/// on one dataset. Refuses another identity (naming what differs) or an unrelated
/// non-empty directory unless `force`; `force` is refused while another process
/// writes. Returns the writers lock, held shared for the whole run.
fn join_or_create(out: &Path, m: &Manifest, opts: &RunOptions) -> Result<File, RunError> {
    let mpath = out.join(MANIFEST);
    // A creator writes dataset.json before any table directory, so a listing that
    // shows other entries while dataset.json is still absent afterwards is not ours.
    let foreign = |dir: &Path| -> Result<bool, RunError> {
        if !dir.exists() || dir.join(MANIFEST).exists() {
            return Ok(false);
        }
        let others = std::fs::read_dir(dir).map_err(io(dir))?.flatten().any(|e| {
            let n = e.file_name();
            n != LOCKS && n != layout::tmp_of(Path::new(MANIFEST)).as_os_str()
        });
        Ok(others && !dir.join(MANIFEST).exists())
    };
    // Checked before anything is created in a directory that is not ours.
    if !opts.force && foreign(out)? {
        return Err(RunError::Setup(format!("{}: exists and is not a flexmc dataset; refusing to write into it (use another --out, or --force)", out.display())));
    }
    let locks = out.join(LOCKS);
    std::fs::create_dir_all(&locks).map_err(io(&locks))?;
    let ipath = layout::identity_lock(out);
    let identity = lock_file(&ipath)?;
    identity.lock().map_err(io(&ipath))?;
    let wpath = layout::writers_lock(out);
    let writers = lock_file(&wpath)?;
    let existing = if mpath.exists() {
        Some(crate::dataset::integrity::read_manifest(out))
    } else {
        None
    };
    let create = match existing {
        Some(Ok(old)) => {
            let diffs = old.identity_differences(m);
            if diffs.is_empty() && !opts.force {
                false
            } else if !opts.force {
                let whose = if old.study_hash == m.study_hash {
                    "this study".to_string()
                } else {
                    format!("another study ('{}')", old.study_name)
                };
                return Err(RunError::Setup(format!(
                    "{}: holds a dataset of {whose} with {}; refusing to join it (use another --out, or --force to replace it)",
                    out.display(),
                    diffs.join(", ")
                )));
            } else {
                true
            }
        }
        Some(Err(e)) if !opts.force => return Err(e.into()),
        Some(Err(_)) => true,
        None => {
            if opts.resume {
                return Err(RunError::Setup(format!(
                    "{}: no dataset to resume",
                    out.display()
                )));
            }
            true
        }
    };
    if create {
        if opts.force {
            match writers.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    return Err(RunError::Setup(format!(
                        "{}: another flexmc process is writing this dataset (see `flexmc status {}`); --force refused",
                        out.display(),
                        out.display()
                    )))
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(io(&wpath)(e)),
            }
            // The marker goes first: a crash part-way leaves no dataset, not a mixed one.
            if mpath.exists() {
                std::fs::remove_file(&mpath).map_err(io(&mpath))?;
            }
            for t in CHUNK_TABLES.iter().chain(&layout::DERIVED) {
                let d = out.join(t);
                if d.exists() {
                    std::fs::remove_dir_all(&d).map_err(io(&d))?;
                }
            }
            writers.unlock().map_err(io(&wpath))?;
        }
        write_manifest(out, m)?;
        for t in &m.tables {
            let d = out.join(t);
            std::fs::create_dir_all(&d).map_err(io(&d))?;
        }
    }
    writers.lock_shared().map_err(io(&wpath))?;
    drop(identity);
    Ok(writers)
}

fn with_id(mut t: Table, id: u64) -> Table {
    let n = t.n_rows();
    t.columns.insert(
        0,
        ("sample_id".into(), String::new(), Values::U64(vec![id; n])),
    );
    t
}

/// With `timed` (the study has a flight condition), a leading `t_s` column: the
/// flight time, null for a vehicle condition.
fn with_time(mut t: Table, timed: bool, t_s: Option<f64>) -> Table {
    if timed {
        let n = t.n_rows();
        t.columns
            .insert(0, ("t_s".into(), "s".into(), Values::F64(vec![t_s; n])));
    }
    t
}

fn push(acc: &mut Option<Table>, t: Table) -> Result<(), crate::dataset::table::OutputError> {
    match acc {
        Some(a) => a.append(&t)?,
        None => *acc = Some(t),
    }
    Ok(())
}

/// A time history as rows of the `time_histories` table: sample_id, condition, t, the
/// kept channels.
fn history_table(th: &crate::sim::simulate::TimeHistory, id: u64, condition: &str) -> Table {
    let mut t = time_history_table(th);
    t.metadata.clear();
    let n = t.n_rows();
    t.columns.insert(
        0,
        (
            "condition".into(),
            String::new(),
            Values::Runs(vec![(condition.to_string(), n)]),
        ),
    );
    with_id(t, id)
}

/// A chunk held by this run: the lock (released when dropped) and whether the chunk
/// was bad on disk and is being recomputed.
#[derive(Debug)]
pub struct Claim {
    _lock: Option<File>,
    /// The chunk was present but bad.
    pub repaired: bool,
}

impl Claim {
    /// A claim without a lock (sinks that are not shared between processes).
    pub fn unlocked() -> Claim {
        Claim {
            _lock: None,
            repaired: false,
        }
    }
}

/// What [`Sink::claim`] found.
#[derive(Debug)]
pub enum ClaimOutcome {
    /// The chunk is complete on disk.
    Done,
    /// Another live writer holds it.
    Busy,
    /// This run computes it.
    Mine(Claim),
}

/// Where a run's results go, one chunk of consecutive samples at a time, in sample
/// order: [`ParquetSink`] for datasets, [`MemorySink`] for tests and bindings. Chunks
/// are claimed by the computing thread and written by one writer thread.
pub trait Sink: Sync {
    /// Claims chunk `first..=last` for this run, unless it is complete or (with
    /// `wait` false) another writer holds it; `wait` blocks until the other writer is
    /// done (or dead) instead.
    fn claim(&self, first: u64, last: u64, wait: bool) -> Result<ClaimOutcome, RunError>;
    /// Takes the results of samples `first..=last`, in sample order.
    fn write_chunk(
        &self,
        first: u64,
        last: u64,
        results: Vec<SampleResult>,
    ) -> Result<(), RunError>;
}

/// Keeps every result in memory.
#[derive(Debug, Default)]
pub struct MemorySink {
    /// The results received, chunk by chunk in the order chunks finish.
    pub results: Mutex<Vec<SampleResult>>,
}

impl Sink for MemorySink {
    fn claim(&self, _first: u64, _last: u64, _wait: bool) -> Result<ClaimOutcome, RunError> {
        Ok(ClaimOutcome::Mine(Claim::unlocked()))
    }
    fn write_chunk(
        &self,
        _first: u64,
        _last: u64,
        results: Vec<SampleResult>,
    ) -> Result<(), RunError> {
        self.results
            .lock()
            .map_err(|_| RunError::Setup("memory sink poisoned".into()))?
            .extend(results);
        Ok(())
    }
}

/// Writes each chunk as one part file per table (`margins`, `modes`, `time_histories`,
/// then `samples`) of a dataset directory, each atomically and durably; the `samples`
/// part goes last, marks the chunk complete and lists its siblings' row counts.
/// Chunks are claimed through per-chunk advisory locks (`locks/`), so any number of
/// processes can fill one dataset.
pub struct ParquetSink {
    out: PathBuf,
    columns: Vec<String>,
    manifest: Manifest,
}

impl ParquetSink {
    /// The sink of a prepared dataset directory `out` whose manifest is `manifest`;
    /// `columns` names the dispersed parameters.
    pub fn new(out: &Path, manifest: Manifest, columns: Vec<String>) -> ParquetSink {
        ParquetSink {
            out: out.to_path_buf(),
            columns,
            manifest,
        }
    }
}

impl Sink for ParquetSink {
    fn claim(&self, first: u64, last: u64, wait: bool) -> Result<ClaimOutcome, RunError> {
        let lpath = layout::chunk_lock(&self.out, first, last);
        let mut lock = lock_file(&lpath)?;
        if wait {
            lock.lock().map_err(io(&lpath))?;
        } else {
            match lock.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => return Ok(ClaimOutcome::Busy),
                Err(std::fs::TryLockError::Error(e)) => return Err(io(&lpath)(e)),
            }
        }
        let repaired = match chunk_state(&self.out, &self.manifest, first, last) {
            ChunkState::Complete(_) => return Ok(ClaimOutcome::Done),
            ChunkState::Missing => false,
            ChunkState::Bad(_) => true,
        };
        // Whatever a dead writer left of this chunk goes, the completion marker first.
        let name = layout::part_name(first, last);
        for t in CHUNK_TABLES.iter().rev() {
            let p = self.out.join(t).join(&name);
            for f in [layout::tmp_of(&p), p] {
                if f.exists() {
                    std::fs::remove_file(&f).map_err(io(&f))?;
                }
            }
        }
        note_holder(&mut lock);
        Ok(ClaimOutcome::Mine(Claim {
            _lock: Some(lock),
            repaired,
        }))
    }

    fn write_chunk(
        &self,
        first: u64,
        last: u64,
        results: Vec<SampleResult>,
    ) -> Result<(), RunError> {
        let mut samples = Table::new();
        samples
            .col(
                "sample_id",
                "",
                Values::U64(results.iter().map(|o| o.id).collect()),
            )
            .col(
                "status",
                "",
                Values::Str(
                    results
                        .iter()
                        .map(|o| o.status.as_str().to_string())
                        .collect(),
                ),
            )
            .col(
                "message",
                "",
                Values::Str(results.iter().map(|o| o.message.clone()).collect()),
            );
        for (j, col) in self.columns.iter().enumerate() {
            samples.col(
                col,
                "",
                Values::F64(results.iter().map(|o| o.values.get(j).copied()).collect()),
            );
        }
        let mut margins: Option<Table> = None;
        let mut modes: Option<Table> = None;
        let mut histories: Option<Table> = None;
        // A t_s column when the study has flight conditions (every ok sample has rows
        // at all conditions, so every chunk with rows agrees).
        let timed = results
            .iter()
            .any(|o| o.conditions.iter().any(|c| c.t_s.is_some()));
        for o in &results {
            for c in &o.conditions {
                if let Some(r) = &c.margins {
                    let timed = |t: Table| with_id(with_time(t, timed, c.t_s), o.id);
                    push(&mut margins, timed(margins_table(r)))?;
                    push(&mut modes, timed(modes_table(r)))?;
                }
                if let Some(th) = &c.history {
                    push(&mut histories, history_table(th, o.id, &c.condition))?;
                }
            }
        }
        let name = layout::part_name(first, last);
        let m = &self.manifest;
        let mut parts = Vec::new();
        // samples last: its part file marks the chunk complete.
        for (t, table) in [
            ("margins", margins),
            ("modes", modes),
            ("time_histories", histories),
            ("samples", Some(samples)),
        ] {
            let Some(mut table) = table else { continue };
            parts.push(format!("{t}={}", table.n_rows()));
            table.metadata.clear();
            crate::dataset::table::stamp(&mut table);
            table
                .meta("study", m.study_name.clone())
                .meta("study_hash", m.study_hash.clone())
                .meta("study_text", m.study_text.clone())
                .meta("master_seed", m.seed.to_string())
                .meta("sample_range", format!("{first}-{last}"))
                .meta("samples_total", m.samples.to_string());
            if t == "samples" {
                table.meta(PARTS_KEY, parts.join(";"));
            }
            table.write(&self.out.join(t).join(&name))?;
        }
        Ok(())
    }
}

/// The worker count: `threads` (None or 0: one per core), capped at
/// [`MAX_THREADS_PER_CORE`] per core. Returns (threads, whether it was capped).
pub fn worker_threads(threads: Option<usize>) -> (usize, bool) {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    match threads {
        None | Some(0) => (cores, false),
        Some(t) if t > cores * MAX_THREADS_PER_CORE => (cores * MAX_THREADS_PER_CORE, true),
        Some(t) => (t, false),
    }
}

/// Evaluates the chunks of `chunk` samples of 0..=n whose index is `k` modulo `nshards`
/// on `threads` threads (see [`worker_threads`]), two chunks at a time, handing each
/// chunk's results (its samples in order; chunks in the order they finish) to `sink`
/// through one writer thread, so the workers go on while one is written. Chunks
/// another writer holds are done last, after waiting for it. `progress` is called
/// after every chunk; `cancel` stops the run.
#[allow(clippy::too_many_arguments)]
pub fn run_into(
    study: &Study,
    evaluator: &Evaluator,
    n: u64,
    chunk: u64,
    (k, nshards): (u64, u64),
    threads: Option<usize>,
    sink: &dyn Sink,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunSummary, RunError> {
    if nshards == 0 || k >= nshards {
        return Err(RunError::Setup(format!(
            "shard {}/{} is out of range",
            k + 1,
            nshards
        )));
    }
    if chunk == 0 {
        return Err(RunError::Setup("chunk size must be at least 1".into()));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(worker_threads(threads).0)
        .build()
        .map_err(|e| RunError::Setup(format!("thread pool: {e}")))?;
    let mine: Vec<(u64, u64)> = layout::chunks(n, chunk)
        .enumerate()
        .filter(|(c, _)| *c as u64 % nshards == k)
        .map(|(_, r)| r)
        .collect();
    let mut summary = RunSummary {
        chunks_share: mine.len() as u64,
        ..Default::default()
    };
    let mut prog = Progress {
        samples_total: mine.iter().map(|(f, l)| l - f + 1).sum(),
        ..Default::default()
    };
    std::thread::scope(|s| {
        let (tx, rx) =
            std::sync::mpsc::sync_channel::<(u64, u64, Claim, Vec<SampleResult>)>(WRITE_QUEUE);
        let writer = s.spawn(move || -> Result<(), RunError> {
            for (first, last, claim, results) in rx {
                sink.write_chunk(first, last, results)?;
                drop(claim);
            }
            Ok(())
        });
        type Done = (u64, u64, Claim, Option<Vec<SampleResult>>);
        let computed = pool.in_place_scope(|scope| -> Result<(), RunError> {
            let (done_tx, done_rx) = std::sync::mpsc::channel::<Done>();
            let mut in_flight = 0usize;
            // A finished chunk: counted and handed to the writer. False: stop (the
            // run was interrupted inside it, or the writer failed).
            let finish = |(first, last, claim, results): Done,
                          summary: &mut RunSummary,
                          prog: &mut Progress,
                          progress: &mut dyn FnMut(&Progress)|
             -> bool {
                // Interrupted inside the chunk: it is abandoned, unwritten.
                let Some(results) = results else {
                    summary.interrupted = true;
                    return false;
                };
                let size = last - first + 1;
                for o in &results {
                    summary.rejected += u64::from(o.status == SampleStatus::Rejected);
                    summary.failed += u64::from(o.status == SampleStatus::Failed);
                }
                summary.chunks_repaired += u64::from(claim.repaired);
                if tx.send((first, last, claim, results)).is_err() {
                    return false; // the writer stopped on an error, reported below
                }
                summary.chunks_run += 1;
                summary.samples_run += size;
                prog.samples_run += size;
                prog.samples_done += size;
                progress(prog);
                true
            };
            let mut work: Vec<((u64, u64), bool)> = mine.iter().map(|&r| (r, false)).collect();
            let mut i = 0;
            let mut stopped = false;
            while i < work.len() && !stopped {
                if cancel.load(Ordering::Relaxed) {
                    summary.interrupted = true;
                    break;
                }
                let ((first, last), wait) = work[i];
                i += 1;
                // At most IN_FLIGHT chunks computing (the workers start the next chunk
                // while the last samples of one finish); none before blocking on
                // another writer's chunk, whose writer may wait for claims of ours.
                let limit = if wait { 0 } else { IN_FLIGHT - 1 };
                while in_flight > limit && !stopped {
                    in_flight -= 1;
                    stopped = !finish(
                        done_rx.recv().expect("a chunk task reports"),
                        &mut summary,
                        &mut prog,
                        progress,
                    );
                }
                if stopped {
                    break;
                }
                match sink.claim(first, last, wait)? {
                    ClaimOutcome::Busy => work.push(((first, last), true)),
                    ClaimOutcome::Done => {
                        if wait {
                            summary.chunks_by_others += 1;
                        } else {
                            summary.chunks_skipped += 1;
                        }
                        prog.samples_done += last - first + 1;
                        progress(&prog);
                    }
                    ClaimOutcome::Mine(claim) => {
                        let done_tx = done_tx.clone();
                        scope.spawn(move |_| {
                            let results: Option<Vec<SampleResult>> = (first..=last)
                                .into_par_iter()
                                .map(|id| {
                                    (!cancel.load(Ordering::Relaxed))
                                        .then(|| evaluator.evaluate(study, id))
                                })
                                .collect();
                            let _ = done_tx.send((first, last, claim, results));
                        });
                        in_flight += 1;
                    }
                }
            }
            // Chunks still computing are finished and written, or (interrupted)
            // abandoned.
            while in_flight > 0 {
                in_flight -= 1;
                let r = done_rx.recv().expect("a chunk task reports");
                if !stopped {
                    stopped = !finish(r, &mut summary, &mut prog, progress);
                }
            }
            Ok(())
        });
        drop(tx);
        let written = writer
            .join()
            .unwrap_or_else(|_| Err(RunError::Setup("the writer thread panicked".into())));
        written.and(computed)
    })?;
    Ok(summary)
}

/// Every sample of (a shard of) a study in memory, in sample order: the same results
/// that [`run`] writes, for tests and bindings.
pub fn run_in_memory(study: &Study, opts: &RunOptions) -> Result<Vec<SampleResult>, RunError> {
    let n = sample_count(study, opts)?;
    let seed = opts.seed.unwrap_or(study.def.seed);
    let evaluator = Evaluator::new(study, n, seed)?;
    let sink = MemorySink::default();
    let never = AtomicBool::new(false);
    run_into(
        study,
        &evaluator,
        n,
        study.def.output.chunk_samples,
        opts.shard,
        opts.threads,
        &sink,
        opts.cancel.as_deref().unwrap_or(&never),
        &mut |_| {},
    )?;
    let mut results = sink
        .results
        .into_inner()
        .map_err(|_| RunError::Setup("memory sink poisoned".into()))?;
    // Chunks finish in any order.
    results.sort_by_key(|r| r.id);
    Ok(results)
}

/// Most dispersed samples a run takes: 10^9 is already core-years of margins analyses.
pub const MAX_SAMPLES: u64 = 1_000_000_000;

/// Most chunks (part files per table) a dataset has: beyond that, listing and checking
/// the directory costs more than the samples; a larger `chunk_samples` is the answer.
pub const MAX_CHUNKS: u64 = 1_000_000;

/// N of a run: `--samples` or the study's, within [`MAX_SAMPLES`] and [`MAX_CHUNKS`].
fn sample_count(study: &Study, opts: &RunOptions) -> Result<u64, RunError> {
    let n = opts.samples.unwrap_or(study.def.samples);
    if n > MAX_SAMPLES {
        return Err(RunError::Setup(format!(
            "samples = {n}: more than the {MAX_SAMPLES} a run takes"
        )));
    }
    let chunk = study.def.output.chunk_samples.max(1);
    let chunks = (n + 1).div_ceil(chunk);
    if chunks > MAX_CHUNKS {
        return Err(RunError::Setup(format!(
            "samples = {n} in chunks of {chunk} (output.chunk_samples) makes {chunks} part files per table, more than {MAX_CHUNKS}; raise output.chunk_samples"
        )));
    }
    Ok(n)
}

/// The identity a run of `study` with `opts` gives its dataset.
fn manifest_of(study: &Study, n: u64, seed: u64) -> Manifest {
    let mut tables: Vec<String> = vec!["margins".into(), "modes".into()];
    if study.def.simulation.is_some() {
        tables.push("time_histories".into());
        tables.push(layout::ENVELOPES.into());
    }
    if study.def.analysis.margins && study.vehicles.iter().any(|v| v.t_s.is_some()) {
        tables.push(layout::MARGINS_ENVELOPES.into());
    }
    tables.push("samples".into());
    Manifest {
        study_name: study.def.name.clone(),
        study_hash: study::text_hash(&study.text),
        samples: n,
        seed,
        chunk_samples: study.def.output.chunk_samples,
        flexmc_version: env!("CARGO_PKG_VERSION").into(),
        study_text: study.text.clone(),
        study_path: std::fs::canonicalize(&study.path)
            .map_or(study.path.clone(), |p| p.display().to_string()),
        tables,
    }
}

/// Runs (a shard of) a study into its dataset directory, creating the dataset or
/// joining it (any number of processes, started at any time, with the same identity).
/// `progress` is called after every chunk.
pub fn run(
    study: &Study,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunSummary, RunError> {
    let n = sample_count(study, opts)?;
    let seed = opts.seed.unwrap_or(study.def.seed);
    let (k, nshards) = opts.shard;
    if nshards == 0 || k >= nshards {
        return Err(RunError::Setup(format!(
            "shard {}/{} is out of range",
            k + 1,
            nshards
        )));
    }
    check_requirements(study)?;
    let manifest = manifest_of(study, n, seed);
    let chunk = manifest.chunk_samples;
    let evaluator = Evaluator::new(study, n, seed)?;
    let _writers = join_or_create(&opts.out, &manifest, opts)?;
    let sink = ParquetSink::new(&opts.out, manifest.clone(), evaluator.columns());
    let never = AtomicBool::new(false);
    let cancel = opts.cancel.as_deref().unwrap_or(&never);
    let mut summary = run_into(
        study,
        &evaluator,
        n,
        chunk,
        opts.shard,
        opts.threads,
        &sink,
        cancel,
        progress,
    )?;
    let complete = |out: &Path| {
        layout::chunks(n, chunk)
            .filter(|&(f, l)| matches!(chunk_state(out, &manifest, f, l), ChunkState::Complete(_)))
            .count() as u64
    };
    let n_chunks = layout::chunks(n, chunk).count() as u64;
    summary.dataset_chunks = (complete(&opts.out), n_chunks);
    // Envelopes need every sample: whichever run completes the dataset writes them.
    if manifest
        .tables
        .iter()
        .any(|t| layout::DERIVED.contains(&t.as_str()))
        && !summary.interrupted
        && summary.dataset_chunks.0 == n_chunks
    {
        summary.envelopes = write_envelopes(&opts.out, &manifest)?;
    }
    if summary.dataset_chunks.0 == n_chunks && !summary.interrupted {
        remove_chunk_locks(&opts.out);
    }
    Ok(summary)
}

/// A complete dataset needs no chunk locks: every later claim finds its chunk complete.
/// A lock still held (a writer checking a chunk right now) stays.
fn remove_chunk_locks(out: &Path) {
    let Ok(rd) = std::fs::read_dir(out.join(LOCKS)) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        let is_chunk = e.file_name().to_string_lossy().starts_with("chunk-");
        if let (true, Ok(f)) = (is_chunk, File::open(&p)) {
            if f.try_lock().is_ok() {
                let _ = std::fs::remove_file(&p);
            }
        }
    }
}

/// Refuses, before any work, a requirement that names a metric the dataset will not
/// have (it used to surface only in `check`, after the whole run).
fn check_requirements(study: &Study) -> Result<(), RunError> {
    use crate::frequency::metrics::{names, MARGIN_METRICS, MODE_METRICS};
    for (i, r) in study.def.requirements.iter().enumerate() {
        // On a time-history channel: checked against the stored channels at load.
        if r.channel.is_some() {
            continue;
        }
        let (known, table) = if r.mode.is_some() {
            (names(&MODE_METRICS), "modes")
        } else {
            (names(&MARGIN_METRICS), "margins")
        };
        if !study.def.analysis.margins {
            return Err(RunError::Setup(format!(
                "{}: requirements[{i}] ('{}'): the study does not run margins (analysis.margins = false), so no requirement can be judged",
                study.path, r.name
            )));
        }
        if !known.contains(&r.metric.as_str()) {
            return Err(RunError::Setup(format!(
                "{}: requirements[{i}].metric: unknown metric '{}' of the {table} table (known: {})",
                study.path,
                r.metric,
                known.join(", ")
            )));
        }
    }
    Ok(())
}

/// Writes the envelopes (time histories; margins over flight time) of a complete
/// dataset under the envelopes lock, unless consistent files are already there.
/// Returns whether it wrote any.
fn write_envelopes(out: &Path, m: &Manifest) -> Result<bool, RunError> {
    let lpath = layout::envelopes_lock(out);
    let mut lock = lock_file(&lpath)?;
    lock.lock().map_err(io(&lpath))?;
    let ds = crate::dataset::integrity::Dataset::inspect(out)?;
    let mut wrote = false;
    for (name, state) in [
        (layout::ENVELOPES, &ds.envelopes),
        (layout::MARGINS_ENVELOPES, &ds.margins_envelopes),
    ] {
        if !matches!(state, Some(Err(_))) {
            continue;
        }
        note_holder(&mut lock);
        let mut env = if name == layout::ENVELOPES {
            crate::dataset::envelope::envelopes_of(
                &ds.part_files("time_histories"),
                Default::default(),
            )
        } else {
            crate::dataset::envelope::margins_envelopes_of(
                &ds.part_files("margins"),
                Default::default(),
            )
        }
        .map_err(|e| RunError::Setup(format!("{name}: {e}")))?;
        crate::dataset::table::stamp(&mut env);
        env.meta("study", m.study_name.clone())
            .meta("study_hash", m.study_hash.clone())
            .meta("study_text", m.study_text.clone())
            .meta("master_seed", m.seed.to_string())
            .meta("sample_range", format!("0-{}", m.samples))
            .meta("samples_total", m.samples.to_string());
        env.write(&layout::derived_file(out, name))?;
        wrote = true;
    }
    Ok(wrote)
}

/// Shard from `--shard K/N` (1-based K), else from SLURM array variables, else 1/1.
pub fn shard_from(arg: Option<&str>) -> Result<(u64, u64), String> {
    let parse = |k: &str, n: &str| -> Result<(u64, u64), String> {
        let k: u64 = k
            .trim()
            .parse()
            .map_err(|_| format!("bad shard index '{k}'"))?;
        let n: u64 = n
            .trim()
            .parse()
            .map_err(|_| format!("bad shard count '{n}'"))?;
        if n == 0 || k == 0 || k > n {
            return Err(format!("shard {k}/{n}: need 1 ≤ K ≤ N"));
        }
        Ok((k - 1, n))
    };
    if let Some(s) = arg {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("--shard takes K/N, got '{s}'"))?;
        return parse(k, n);
    }
    match (
        std::env::var("SLURM_ARRAY_TASK_ID"),
        std::env::var("SLURM_ARRAY_TASK_COUNT"),
    ) {
        // SLURM task ids of `--array=0-(N-1)` start at 0.
        (Ok(id), Ok(count)) => {
            let id: u64 = id
                .trim()
                .parse()
                .map_err(|_| format!("bad SLURM_ARRAY_TASK_ID '{id}'"))?;
            parse(&(id + 1).to_string(), &count)
        }
        _ => Ok((0, 1)),
    }
}

/// One re-run sample at one flight condition.
#[derive(Debug)]
pub struct RerunCase {
    /// The sample id.
    pub id: u64,
    /// The flight condition's name.
    pub condition: String,
    /// The flight time, for a flight condition.
    pub t_s: Option<f64>,
    /// The margins analysis (when the study runs margins) and the time history (when
    /// it has a `[simulation]`: every channel at every output time, whatever the
    /// study keeps), or why the sample was rejected or failed.
    pub outcome: Result<
        (
            Option<crate::frequency::margins::MarginReport>,
            Option<crate::sim::simulate::TimeHistory>,
        ),
        String,
    >,
}

/// Re-runs chosen samples of a dataset with exactly their draws (same study, seed and
/// sample count, checked by the study hash).
/// `histories: false` skips the simulation (margins only, e.g. for the report). An
/// incomplete dataset is refused unless `allow_incomplete`.
pub fn rerun(
    dataset: &Path,
    study_override: Option<&Path>,
    ids: &[u64],
    histories: bool,
    allow_incomplete: bool,
) -> Result<Vec<RerunCase>, RunError> {
    rerun_at(
        dataset,
        study_override,
        ids,
        histories,
        allow_incomplete,
        None,
    )
}

/// [`rerun`] with a flight condition's times limited to `times` (when given; vehicle
/// conditions always run): the report's Nichols charts need one slice of a flight.
pub fn rerun_at(
    dataset: &Path,
    study_override: Option<&Path>,
    ids: &[u64],
    histories: bool,
    allow_incomplete: bool,
    times: Option<&[f64]>,
) -> Result<Vec<RerunCase>, RunError> {
    let m = crate::dataset::integrity::Dataset::open(dataset, allow_incomplete)?.manifest;
    let sp = match study_override {
        Some(p) => p.to_path_buf(),
        None => PathBuf::from(&m.study_path),
    };
    let study = Study::load(&sp).map_err(|e| RunError::Setup(e.to_string()))?;
    if study::text_hash(&study.text) != m.study_hash {
        return Err(RunError::Setup(format!(
            "{}: the study file changed since the dataset was made (hash differs)",
            sp.display()
        )));
    }
    let (at, grid) = study.analysis_settings();
    let dir = Path::new(&study.path).parent().unwrap_or(Path::new("."));
    // Full histories for debugging: every channel, every output time.
    let sim_def = study
        .def
        .simulation
        .clone()
        .filter(|_| histories)
        .map(|mut sd| {
            sd.keep.clear();
            sd.decimate = 1;
            sd
        });
    // One sampler per flight condition for all requested ids.
    let samplers = study
        .vehicles
        .iter()
        .map(|sc| {
            Sampler::new(
                &study.path,
                &sc.def,
                &study.def.dispersions,
                &study.def.correlations,
                m.samples,
                m.seed,
                study.def.scheme,
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    let flight_samplers = study
        .vehicles
        .iter()
        .map(|sc| crate::study::evaluate::flight_sampler(&study, sc, m.samples, m.seed))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| RunError::Setup(e.to_string()))?;
    let mut out = Vec::new();
    for &id in ids {
        if id > m.samples {
            return Err(RunError::Setup(format!(
                "sample {id} is not in the dataset (0..={})",
                m.samples
            )));
        }
        for ((sc, s), fs) in study.vehicles.iter().zip(&samplers).zip(&flight_samplers) {
            if let (Some(ts), Some(t)) = (times, sc.t_s) {
                if !ts.contains(&t) {
                    continue;
                }
            }
            let cond = &sc.cond;
            let applied = s.apply(&sc.def, &sc.path, id).vehicle;
            let condition = sc.name.clone();
            let outcome = applied.and_then(|v| {
                let margins = if study.def.analysis.margins {
                    let ctrl = v
                        .def
                        .control
                        .as_ref()
                        .ok_or_else(|| "no [control] section".to_string())
                        .and_then(|c| {
                            crate::model::control::validate(&v, c).map_err(|e| e.to_string())
                        })?;
                    let mut r = analyze(&v, *cond, &ctrl, at, &grid).map_err(|e| e.to_string())?;
                    r.condition = condition.clone();
                    Some(r)
                } else {
                    None
                };
                let history = match (&sim_def, &sc.sim_flight, fs, sc.t_s) {
                    (Some(sd), Some(fl), Some(fs), _) => Some(
                        crate::study::evaluate::flight_history(
                            &study, fl, fs, &sc.path, sd, id, dir,
                        )
                        .map_err(|(_, e)| format!("simulation at {condition}: {e}"))?,
                    ),
                    (Some(sd), _, _, None) => Some(
                        crate::sim::simulate::Simulation::new(
                            &v,
                            *cond,
                            sd,
                            &Default::default(),
                            &study.path,
                            dir,
                        )
                        .and_then(|sim| sim.run(&sd.integrator))
                        .map_err(|e| format!("simulation at {condition}: {e}"))?,
                    ),
                    _ => None,
                };
                Ok((margins, history))
            });
            out.push(RerunCase {
                id,
                condition,
                t_s: sc.t_s,
                outcome,
            });
        }
    }
    Ok(out)
}
