//! The dispersion runner: draws every sample from its own stream, runs the analyses
//! across cores (rayon), and writes the dataset in sample order as one part file per
//! chunk of samples, each written atomically. A killed run leaves only complete
//! chunks, which `resume` skips; a shard runs every n-th chunk into the same dataset
//! directory, so shards need no merge step.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::dataset::table::{Table, Values};
use crate::dataset::tables::{report_tables, time_history_table};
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

#[derive(Debug, Clone)]
/// How to run a study.
pub struct RunOptions {
    /// Dataset directory.
    pub out: PathBuf,
    /// Worker threads (None: one per core).
    pub threads: Option<usize>,
    /// (k, n): run chunks with index % n == k (0-based k).
    pub shard: (u64, u64),
    /// Complete an interrupted run of the same study.
    pub resume: bool,
    /// Overwrite an existing dataset of this or another study.
    pub force: bool,
    /// Sample count instead of the study's.
    pub samples: Option<u64>,
    /// Master seed instead of the study's.
    pub seed: Option<u64>,
}

pub use super::manifest::Manifest;

#[derive(Debug, Clone, Default)]
/// What a run did.
pub struct RunSummary {
    /// Chunks computed by this run.
    pub chunks_run: u64,
    /// Chunks found complete and skipped (resume).
    pub chunks_skipped: u64,
    /// Samples computed by this run.
    pub samples_run: u64,
    /// Samples rejected (unphysical or invalid vehicle).
    pub rejected: u64,
    /// Samples whose analysis failed.
    pub failed: u64,
    /// Whether this run wrote the envelopes (it completed a dataset with simulations).
    pub envelopes: bool,
}

const TABLES: [&str; 5] = ["margins", "modes", "time_histories", "envelopes", "samples"];

fn io(path: &Path) -> impl Fn(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Prepares the dataset directory: refuses another study's dataset (or an unrelated
/// directory) unless `force`; refuses to restart this study's dataset unless `resume`
/// or `force`.
fn prepare(out: &Path, m: &Manifest, opts: &RunOptions, tables: &[&str]) -> Result<(), RunError> {
    let mpath = out.join("dataset.json");
    if mpath.exists() {
        let text = std::fs::read_to_string(&mpath).map_err(io(&mpath))?;
        let old: Manifest = serde_json::from_str(&text).map_err(|e| {
            RunError::Setup(format!(
                "{}: not a flexmc dataset manifest: {e}",
                mpath.display()
            ))
        })?;
        let same = old.study_hash == m.study_hash
            && old.study_path == m.study_path
            && old.samples == m.samples
            && old.seed == m.seed
            && old.chunk_samples == m.chunk_samples;
        if same && opts.resume {
            return Ok(());
        }
        if !opts.force {
            return Err(RunError::Setup(if same {
                format!("{}: already holds this study's dataset; use --resume to complete it or --force to overwrite it", out.display())
            } else {
                format!(
                    "{}: holds a dataset of another study ('{}', hash {}, {} samples, seed {}); refusing to overwrite it (use another --out, or --force)",
                    out.display(),
                    old.study_name,
                    old.study_hash,
                    old.samples,
                    old.seed
                )
            }));
        }
        for t in TABLES {
            let d = out.join(t);
            if d.exists() {
                std::fs::remove_dir_all(&d).map_err(io(&d))?;
            }
        }
    } else if out.exists()
        && std::fs::read_dir(out).map_err(io(out))?.next().is_some()
        && !opts.force
    {
        return Err(RunError::Setup(format!("{}: exists and is not a flexmc dataset; refusing to write into it (use another --out, or --force)", out.display())));
    } else if opts.resume {
        return Err(RunError::Setup(format!(
            "{}: no dataset to resume",
            out.display()
        )));
    }
    std::fs::create_dir_all(out).map_err(io(out))?;
    for t in tables {
        let d = out.join(t);
        std::fs::create_dir_all(&d).map_err(io(&d))?;
    }
    let tmp = out.join("dataset.json.tmp");
    std::fs::write(
        &tmp,
        serde_json::to_string_pretty(m).expect("manifest serializes"),
    )
    .map_err(io(&tmp))?;
    std::fs::rename(&tmp, &mpath).map_err(io(&mpath))?;
    Ok(())
}

fn with_id(mut t: Table, id: u64) -> Table {
    let n = t.n_rows();
    t.columns.insert(
        0,
        ("sample_id".into(), String::new(), Values::U64(vec![id; n])),
    );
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
            Values::Str(vec![condition.to_string(); n]),
        ),
    );
    with_id(t, id)
}

fn part_name(first: u64, last: u64) -> String {
    format!("part-{first:09}-{last:09}.parquet")
}

/// Where a run's results go, one chunk of consecutive samples at a time, in sample
/// order: [`ParquetSink`] for datasets, [`MemorySink`] for tests and bindings.
pub trait Sink {
    /// Whether the chunk of samples `first..=last` is already complete (a resumed run
    /// skips it).
    fn is_complete(&self, first: u64, last: u64) -> bool;
    /// Takes the results of samples `first..=last`, in sample order.
    fn write_chunk(
        &mut self,
        first: u64,
        last: u64,
        results: Vec<SampleResult>,
    ) -> Result<(), RunError>;
}

/// Keeps every result in memory.
#[derive(Debug, Default)]
pub struct MemorySink {
    /// The results received, in sample order.
    pub results: Vec<SampleResult>,
}

impl Sink for MemorySink {
    fn is_complete(&self, _first: u64, _last: u64) -> bool {
        false
    }
    fn write_chunk(
        &mut self,
        _first: u64,
        _last: u64,
        results: Vec<SampleResult>,
    ) -> Result<(), RunError> {
        self.results.extend(results);
        Ok(())
    }
}

/// Writes each chunk as one part file per table (`samples`, `margins`, `modes`,
/// `time_histories`) of a dataset directory, each atomically; the `samples` part goes
/// last and marks the chunk complete for `--resume`.
pub struct ParquetSink {
    out: PathBuf,
    columns: Vec<String>,
    manifest: Manifest,
    resume: bool,
}

impl ParquetSink {
    /// The sink of a prepared dataset directory `out` whose manifest is `manifest`;
    /// `columns` names the dispersed parameters; `resume` lets complete chunks be
    /// skipped.
    pub fn new(out: &Path, manifest: Manifest, columns: Vec<String>, resume: bool) -> ParquetSink {
        ParquetSink {
            out: out.to_path_buf(),
            columns,
            manifest,
            resume,
        }
    }
}

impl Sink for ParquetSink {
    fn is_complete(&self, first: u64, last: u64) -> bool {
        self.resume
            && self
                .out
                .join("samples")
                .join(part_name(first, last))
                .exists()
    }

    fn write_chunk(
        &mut self,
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
        for o in &results {
            for c in &o.conditions {
                if let Some(r) = &c.margins {
                    let (m, md, _) = report_tables(r);
                    push(&mut margins, with_id(m, o.id))?;
                    push(&mut modes, with_id(md, o.id))?;
                }
                if let Some(th) = &c.history {
                    push(&mut histories, history_table(th, o.id, &c.condition))?;
                }
            }
        }
        let name = part_name(first, last);
        let m = &self.manifest;
        // samples last: its part file marks the chunk complete for --resume.
        for (t, table) in [
            ("margins", margins),
            ("modes", modes),
            ("time_histories", histories),
            ("samples", Some(samples)),
        ] {
            let Some(mut table) = table else { continue };
            table.metadata.clear();
            crate::dataset::table::stamp(&mut table);
            table
                .meta("study", m.study_name.clone())
                .meta("study_hash", m.study_hash.clone())
                .meta("study_text", m.study_text.clone())
                .meta("master_seed", m.seed.to_string())
                .meta("sample_range", format!("{first}-{last}"))
                .meta("samples_total", m.samples.to_string());
            table.write(&self.out.join(t).join(&name))?;
        }
        Ok(())
    }
}

/// Evaluates the chunks of `chunk` samples of 0..=n whose index is `k` modulo `nshards`
/// on `threads` threads (0: one per core), handing each chunk's results to `sink` in
/// sample order. `progress(done, total)` is called after every chunk.
#[allow(clippy::too_many_arguments)]
pub fn run_into(
    study: &Study,
    evaluator: &Evaluator,
    n: u64,
    chunk: u64,
    (k, nshards): (u64, u64),
    threads: Option<usize>,
    sink: &mut dyn Sink,
    progress: &mut dyn FnMut(u64, u64),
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
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| RunError::Setup(format!("thread pool: {e}")))?;
    let n_chunks = (n + 1).div_ceil(chunk);
    let mine: Vec<u64> = (0..n_chunks).filter(|c| c % nshards == k).collect();
    let total = mine.len() as u64;
    let mut summary = RunSummary::default();
    for (done, &c) in mine.iter().enumerate() {
        let first = c * chunk;
        let last = ((c + 1) * chunk - 1).min(n);
        if sink.is_complete(first, last) {
            summary.chunks_skipped += 1;
            progress(done as u64 + 1, total);
            continue;
        }
        let results: Vec<SampleResult> = pool.install(|| {
            (first..=last)
                .into_par_iter()
                .map(|id| evaluator.evaluate(study, id))
                .collect()
        });
        for o in &results {
            summary.rejected += u64::from(o.status == SampleStatus::Rejected);
            summary.failed += u64::from(o.status == SampleStatus::Failed);
        }
        sink.write_chunk(first, last, results)?;
        summary.chunks_run += 1;
        summary.samples_run += last - first + 1;
        progress(done as u64 + 1, total);
    }
    Ok(summary)
}

/// Every sample of (a shard of) a study in memory, in sample order: the same results
/// that [`run`] writes, for tests and bindings.
pub fn run_in_memory(study: &Study, opts: &RunOptions) -> Result<Vec<SampleResult>, RunError> {
    let n = opts.samples.unwrap_or(study.def.samples);
    let seed = opts.seed.unwrap_or(study.def.seed);
    let evaluator = Evaluator::new(study, n, seed)?;
    let mut sink = MemorySink::default();
    run_into(
        study,
        &evaluator,
        n,
        study.def.output.chunk_samples,
        opts.shard,
        opts.threads,
        &mut sink,
        &mut |_, _| {},
    )?;
    Ok(sink.results)
}

/// Runs (a shard of) a study into its dataset directory. `progress(done, total)` is
/// called after every chunk.
pub fn run(
    study: &Study,
    opts: &RunOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<RunSummary, RunError> {
    let n = opts.samples.unwrap_or(study.def.samples);
    let seed = opts.seed.unwrap_or(study.def.seed);
    let (k, nshards) = opts.shard;
    if nshards == 0 || k >= nshards {
        return Err(RunError::Setup(format!(
            "shard {}/{} is out of range",
            k + 1,
            nshards
        )));
    }
    let chunk = study.def.output.chunk_samples;
    let manifest = Manifest {
        study_name: study.def.name.clone(),
        study_hash: study::text_hash(&study.text),
        samples: n,
        seed,
        chunk_samples: chunk,
        flexmc_version: env!("CARGO_PKG_VERSION").into(),
        study_text: study.text.clone(),
        study_path: std::fs::canonicalize(&study.path)
            .map_or(study.path.clone(), |p| p.display().to_string()),
    };
    let evaluator = Evaluator::new(study, n, seed)?;
    let tables: &[&str] = if study.def.simulation.is_some() {
        &TABLES
    } else {
        &["margins", "modes", "samples"]
    };
    prepare(&opts.out, &manifest, opts, tables)?;
    let mut sink = ParquetSink::new(
        &opts.out,
        manifest.clone(),
        evaluator.columns(),
        opts.resume,
    );
    let mut summary = run_into(
        study,
        &evaluator,
        n,
        chunk,
        opts.shard,
        opts.threads,
        &mut sink,
        progress,
    )?;
    let n_chunks = (n + 1).div_ceil(chunk);
    // Envelopes need every sample: whichever run completes the dataset writes them
    // (shards finishing together write identical files, each atomically).
    if study.def.simulation.is_some() {
        let complete = (0..n_chunks).all(|c| {
            let (first, last) = (c * chunk, ((c + 1) * chunk - 1).min(n));
            opts.out
                .join("samples")
                .join(part_name(first, last))
                .exists()
        });
        if complete {
            let mut env = crate::dataset::envelope::envelopes(
                &opts.out.join("time_histories"),
                Default::default(),
            )
            .map_err(|e| RunError::Setup(format!("envelopes: {e}")))?;
            crate::dataset::table::stamp(&mut env);
            env.meta("study", study.def.name.clone())
                .meta("study_hash", manifest.study_hash.clone())
                .meta("study_text", study.text.clone())
                .meta("master_seed", seed.to_string())
                .meta("sample_range", format!("0-{n}"))
                .meta("samples_total", n.to_string());
            env.write(&opts.out.join("envelopes").join("envelopes.parquet"))?;
            summary.envelopes = true;
        }
    }
    Ok(summary)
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
/// `histories: false` skips the simulation (margins only, e.g. for the report).
pub fn rerun(
    dataset: &Path,
    study_override: Option<&Path>,
    ids: &[u64],
    histories: bool,
) -> Result<Vec<RerunCase>, RunError> {
    let mp = dataset.join("dataset.json");
    let text = std::fs::read_to_string(&mp).map_err(io(&mp))?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| RunError::Setup(format!("{}: {e}", mp.display())))?;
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
        .map(|(_, vdef, _)| {
            Sampler::new(
                &study.path,
                vdef,
                &study.def.dispersions,
                &study.def.correlations,
                m.samples,
                m.seed,
                study.def.scheme,
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut out = Vec::new();
    for &id in ids {
        if id > m.samples {
            return Err(RunError::Setup(format!(
                "sample {id} is not in the dataset (0..={})",
                m.samples
            )));
        }
        for ((vpath, vdef, cond), s) in study.vehicles.iter().zip(&samplers) {
            let applied = s.apply(vdef, vpath, id).vehicle;
            let condition = vdef.conditions[*cond].name.clone();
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
                    Some(analyze(&v, *cond, &ctrl, at, &grid).map_err(|e| e.to_string())?)
                } else {
                    None
                };
                let history = match &sim_def {
                    Some(sd) => Some(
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
                    None => None,
                };
                Ok((margins, history))
            });
            out.push(RerunCase {
                id,
                condition,
                outcome,
            });
        }
    }
    Ok(out)
}
