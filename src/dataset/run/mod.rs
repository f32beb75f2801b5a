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

use crate::dataset::integrity::{chunk_state, verified_chunk_state, ChunkState, IntegrityError};
use crate::dataset::layout::{self, CHUNK_TABLES, LOCKS, MANIFEST, PARTS_KEY};
use crate::dataset::table::{Table, Values};
use crate::dataset::tables::{margins_table, modes_table, time_history_table};
use crate::frequency::analysis::analyze;
use crate::study::definition as study;
use crate::study::dispersion::Sampler;
use crate::study::evaluate::{Evaluator, SampleResult, SampleStatus};
use crate::study::Study;

mod levels;
mod locks;
mod rerun;
mod scheduler;
mod sink;
use locks::{join_or_create, lock_file, note_holder};

pub use levels::LevelRun;
pub use rerun::{rerun, rerun_at, sigma_units, RerunCase};
pub use scheduler::{run_chunks, run_in_memory, run_into, worker_threads, ChunkEval};
pub use sink::{result_tables, Claim, ClaimOutcome, MemorySink, ParquetSink, ResultTables, Sink};

#[derive(Debug, thiserror::Error)]
/// Why a run could not start or complete.
pub enum RunError {
    #[error(transparent)]
    /// The study file could not be read or checked.
    Study(#[from] crate::model::vehicle::VehicleError),
    #[error("{path}: the study file changed since the dataset was made (hash differs)")]
    /// A rerun's study file is not the dataset's.
    StudyChanged {
        /// The study file.
        path: String,
    },
    #[error("sample {id} is not in the dataset (0..={samples})")]
    /// A rerun asked for a sample the dataset does not have.
    NoSuchSample {
        /// The sample asked for.
        id: u64,
        /// The dataset's last sample id.
        samples: u64,
    },
    #[error("{dir}: no dataset to resume")]
    /// Resuming was asked where no dataset is.
    NothingToResume {
        /// The directory.
        dir: String,
    },
    #[error("samples = {samples}: more than the {max} a run takes")]
    /// More samples than a run takes.
    TooManySamples {
        /// Samples asked for.
        samples: u64,
        /// The limit.
        max: u64,
    },
    #[error("samples = {samples} in chunks of {chunk} (output.chunk_samples) makes {chunks} part files per table, more than {max}; raise output.chunk_samples")]
    /// More part files than a dataset may hold.
    TooManyChunks {
        /// Samples asked for.
        samples: u64,
        /// Samples per chunk.
        chunk: u64,
        /// The chunks that makes.
        chunks: u64,
        /// The limit.
        max: u64,
    },
    #[error("chunk size must be at least 1")]
    /// A chunk size of zero.
    EmptyChunks,
    #[error("shard {}/{count} is out of range", index + 1)]
    /// A shard index not below the shard count (`index` from 0).
    ShardOutOfRange {
        /// The shard, from 0.
        index: u64,
        /// Number of shards.
        count: u64,
    },
    #[error("{study}: every one of the {count} dispersed samples this run computed was rejected (the nominal is valid): the dispersions make no valid vehicle; the first reason: {first}")]
    /// The dispersions reject every sample: a dataset of nothing but rejections is
    /// no evidence, so the run fails (the dataset written says which draws).
    AllRejected {
        /// The study file.
        study: String,
        /// Dispersed samples computed (all rejected).
        count: u64,
        /// The first rejection's message.
        first: String,
    },
    #[error("{study}: requirements[{index}] ('{name}'): the study does not run margins (analysis.margins = false), so no requirement can be judged")]
    /// A requirement in a study that computes no margins.
    NoMarginsToJudge {
        /// The study file.
        study: String,
        /// The requirement's position.
        index: usize,
        /// Its name.
        name: String,
    },
    #[error("{study}: requirements[{index}].metric: unknown metric '{metric}' of the {table} table (known: {})", known.join(", "))]
    /// A requirement on a metric the table does not have.
    UnknownMetric {
        /// The study file.
        study: String,
        /// The requirement's position.
        index: usize,
        /// The metric named.
        metric: String,
        /// The table the requirement reads.
        table: String,
        /// The metrics the table has.
        known: Vec<String>,
    },
    #[error("{name}: {source}")]
    /// An envelopes file could not be computed from the parts.
    Envelope {
        /// The envelopes table.
        name: String,
        #[source]
        /// Why.
        source: crate::dataset::envelope::EnvelopeError,
    },
    #[error("{study}: scheme = \"subset\" runs level by level (reliability::run_subset; `flexmc run` does it)")]
    /// A subset study handed to the plain runner.
    SubsetStudy {
        /// The study file.
        study: String,
    },
    #[error("thread pool: {0}")]
    /// The worker pool could not be started.
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
    #[error("{0}")]
    /// A worker or the writer thread stopped abnormally (a bug, not an input problem).
    Internal(&'static str),
    #[error("{dir}: exists and is not a flexmc dataset; refusing to write into it")]
    /// The output directory holds other files and no dataset.
    NotADataset {
        /// The directory.
        dir: String,
    },
    #[error("{dir}: holds a dataset of {whose} with {}; refusing to join it", differences.join(", "))]
    /// The output directory holds a dataset of another identity.
    OtherDataset {
        /// The directory.
        dir: String,
        /// "this study" or "another study ('name')".
        whose: String,
        /// What differs (seed, N, study hash, …).
        differences: Vec<String>,
    },
    #[error("{dir}: another flexmc process is writing this dataset; replacing it is refused")]
    /// Replacing a dataset was asked while another process writes it.
    WriterActive {
        /// The directory.
        dir: String,
    },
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

/// A refusal a front end can tell its user how to get past, found in an error's chain:
/// the refusing error's own message and its facts. The front end words the hint (a
/// command-line option, a keyword argument).
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// An incomplete dataset, with the samples of its complete chunks and all samples.
    Incomplete {
        /// The incomplete-dataset message.
        message: String,
        /// Samples in complete chunks.
        complete: u64,
        /// Samples in the dataset.
        total: u64,
    },
    /// The output directory holds files and no dataset.
    NotADataset {
        /// The refusal's message.
        message: String,
    },
    /// The output directory holds a dataset of another identity.
    OtherDataset {
        /// The refusal's message.
        message: String,
    },
    /// Replacing a dataset that another process writes.
    WriterActive {
        /// The refusal's message.
        message: String,
        /// The dataset directory.
        dir: String,
    },
}

/// The first [`Refusal`] in the chain of `e` (itself, then its sources).
pub fn refusal(e: &(dyn std::error::Error + 'static)) -> Option<Refusal> {
    let mut cur = Some(e);
    while let Some(x) = cur {
        let run = x.downcast_ref::<RunError>();
        let integrity = x.downcast_ref::<IntegrityError>().or(match run {
            Some(RunError::Integrity(i)) => Some(i),
            _ => None,
        });
        if let Some(
            i @ IntegrityError::Incomplete {
                complete, total, ..
            },
        ) = integrity
        {
            return Some(Refusal::Incomplete {
                message: i.to_string(),
                complete: *complete,
                total: *total,
            });
        }
        let message = x.to_string();
        match run {
            Some(RunError::NotADataset { .. }) => return Some(Refusal::NotADataset { message }),
            Some(RunError::OtherDataset { .. }) => return Some(Refusal::OtherDataset { message }),
            Some(RunError::WriterActive { dir }) => {
                return Some(Refusal::WriterActive {
                    message,
                    dir: dir.clone(),
                })
            }
            _ => cur = x.source(),
        }
    }
    None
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
    /// Counts every sample this run evaluates as it finishes, inside unfinished chunks
    /// too: progress between the per-chunk [`Progress`] calls, for a front end that
    /// polls it (a notebook's bar).
    pub evaluated: Option<Arc<std::sync::atomic::AtomicU64>>,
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
    /// Dispersed samples (not the nominal) computed by this run, and how many of them
    /// were rejected, with the first rejection's message.
    pub dispersed: (u64, u64, Option<String>),
}

/// Where a run is, at the start and after every chunk.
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

/// Most dispersed samples a run takes: 10^9 is already core-years of margins analyses.
pub const MAX_SAMPLES: u64 = 1_000_000_000;

/// Most chunks (part files per table) a dataset has: beyond that, listing and checking
/// the directory costs more than the samples; a larger `chunk_samples` is the answer.
pub const MAX_CHUNKS: u64 = 1_000_000;

/// N of a run: `--samples` or the study's, within [`MAX_SAMPLES`] and [`MAX_CHUNKS`].
fn sample_count(study: &Study, opts: &RunOptions) -> Result<u64, RunError> {
    let n = opts.samples.unwrap_or(study.definition().samples);
    if n > MAX_SAMPLES {
        return Err(RunError::TooManySamples {
            samples: n,
            max: MAX_SAMPLES,
        });
    }
    let chunk = study.definition().output.chunk_samples.max(1);
    let chunks = (n + 1).div_ceil(chunk);
    if chunks > MAX_CHUNKS {
        return Err(RunError::TooManyChunks {
            samples: n,
            chunk,
            chunks,
            max: MAX_CHUNKS,
        });
    }
    Ok(n)
}

/// The identity a run of `study` with `opts` gives its dataset.
fn manifest_of(study: &Study, n: u64, seed: u64) -> Manifest {
    let mut tables: Vec<String> = vec!["margins".into(), "modes".into()];
    if study.definition().simulation.is_some() {
        tables.push("time_histories".into());
        tables.push(layout::ENVELOPES.into());
    }
    if study.definition().analysis.margins && study.vehicles.iter().any(|v| v.t_s.is_some()) {
        tables.push(layout::MARGINS_ENVELOPES.into());
    }
    tables.push("samples".into());
    Manifest {
        study_name: study.definition().name.clone(),
        study_hash: study::text_hash(&study.text),
        samples: n,
        seed,
        chunk_samples: study.definition().output.chunk_samples,
        flexmc_version: env!("CARGO_PKG_VERSION").into(),
        study_text: study.text.clone(),
        study_path: std::fs::canonicalize(&study.path)
            .map_or(study.path.clone(), |p| p.display().to_string()),
        tables,
        subset: None,
    }
}

/// Runs (a shard of) a study into its dataset directory, creating the dataset or
/// joining it (any number of processes, started at any time, with the same identity).
/// `progress` is called at the start and after every chunk.
pub fn run(
    study: &Study,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunSummary, RunError> {
    if study.definition().subset.is_some() {
        return Err(RunError::SubsetStudy {
            study: study.path.clone(),
        });
    }
    let n = sample_count(study, opts)?;
    let seed = opts.seed.unwrap_or(study.definition().seed);
    let (k, nshards) = opts.shard;
    if nshards == 0 || k >= nshards {
        return Err(RunError::ShardOutOfRange {
            index: k,
            count: nshards,
        });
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
        (cancel, opts.evaluated.as_deref()),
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
    if let (count, rejected, Some(first)) = &summary.dispersed {
        if *count > 0 && rejected == count {
            return Err(RunError::AllRejected {
                study: study.path.clone(),
                count: *count,
                first: first.clone(),
            });
        }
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
    for (i, r) in study.definition().requirements.iter().enumerate() {
        // On a time-history channel: checked against the stored channels at load.
        if r.channel.is_some() {
            continue;
        }
        let (known, table) = if r.mode.is_some() {
            (names(&MODE_METRICS), "modes")
        } else {
            let mut k = names(&MARGIN_METRICS);
            if study.definition().analysis.sim_margins.is_some() {
                k.extend(crate::dataset::tables::SIM_MARGIN_COLUMNS);
            }
            (k, "margins")
        };
        if !study.definition().analysis.margins {
            return Err(RunError::NoMarginsToJudge {
                study: study.path.clone(),
                index: i,
                name: r.name.clone(),
            });
        }
        if !known.contains(&r.metric.as_str()) {
            return Err(RunError::UnknownMetric {
                study: study.path.clone(),
                index: i,
                metric: r.metric.clone(),
                table: table.to_string(),
                known: known.iter().map(|k| k.to_string()).collect(),
            });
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
    let mut ds = crate::dataset::integrity::Dataset::inspect(out)?;
    // The envelopes are computed from the parts: their content is checked first, and
    // derived files that changed after their seal are rewritten.
    ds.verify(None);
    let corrupt: Vec<String> = ds
        .chunks
        .iter()
        .filter_map(|c| match &c.state {
            ChunkState::Bad(why) => Some(why.clone()),
            _ => None,
        })
        .collect();
    if !corrupt.is_empty() {
        return Err(RunError::Integrity(IntegrityError::Corrupt {
            dir: out.display().to_string(),
            detail: corrupt.join("; "),
        }));
    }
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
        .map_err(|source| RunError::Envelope {
            name: name.to_string(),
            source,
        })?;
        crate::dataset::table::stamp(&mut env);
        env.meta("study", m.study_name.clone())
            .meta("study_hash", m.study_hash.clone())
            .meta("study_text", m.study_text.clone())
            .meta("master_seed", m.seed.to_string())
            .meta("sample_range", format!("0-{}", m.samples))
            .meta("samples_total", m.samples.to_string());
        let part = env.write(&layout::derived_file(out, name))?;
        let mut seal = crate::dataset::seal::Seal::default();
        seal.parts.insert(name.to_string(), part);
        sink::write_seal(&layout::derived_seal(out, name), &seal)?;
        wrote = true;
    }
    Ok(wrote)
}
