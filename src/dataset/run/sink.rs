//! Where a run's results go: the `Sink` trait, `MemorySink` (tests, bindings) and
//! `ParquetSink` (a dataset directory, one part file per table and chunk, claimed
//! through per-chunk locks), and the rows each table gets.

use super::{
    io, layout, lock_file, margins_table, modes_table, note_holder, time_history_table,
    verified_chunk_state, ChunkState, File, Manifest, Mutex, Path, PathBuf, RunError, SampleResult,
    Table, Values, CHUNK_TABLES, PARTS_KEY,
};

pub(super) fn with_id(mut t: Table, id: u64) -> Table {
    let n = t.n_rows();
    t.columns.insert(
        0,
        ("sample_id".into(), String::new(), Values::U64(vec![id; n])),
    );
    t
}

/// With `timed` (the study has a flight condition), a leading `t_s` column: the
/// flight time, null for a vehicle condition.
pub(super) fn with_time(mut t: Table, timed: bool, t_s: Option<f64>) -> Table {
    if timed {
        let n = t.n_rows();
        t.columns
            .insert(0, ("t_s".into(), "s".into(), Values::F64(vec![t_s; n])));
    }
    t
}

pub(super) fn push(
    acc: &mut Option<Table>,
    t: Table,
) -> Result<(), crate::dataset::table::OutputError> {
    match acc {
        Some(a) => a.append(&t)?,
        None => *acc = Some(t),
    }
    Ok(())
}

/// A time history as rows of the `time_histories` table: sample_id, condition, t, the
/// kept channels.
pub(super) fn history_table(
    th: &crate::sim::simulate::TimeHistory,
    id: u64,
    condition: &str,
) -> Table {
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

/// The tables of in-memory results, as a run writes them into a chunk's part files
/// (without the part files' metadata).
pub struct ResultTables {
    /// One row per sample: id, status, message, drawn values.
    pub samples: Table,
    /// One row per sample, condition (and flight time) and loop.
    pub margins: Option<Table>,
    /// One row per sample, condition and mode.
    pub modes: Option<Table>,
    /// Time histories, when the study simulates.
    pub histories: Option<Table>,
}

/// [`ResultTables`] of `results`; `columns` names the drawn values (the samples
/// table's parameter columns).
pub fn result_tables(
    results: &[SampleResult],
    columns: &[String],
) -> Result<ResultTables, crate::dataset::table::OutputError> {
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
    for (j, col) in columns.iter().enumerate() {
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
    for o in results {
        for c in &o.conditions {
            if let Some(r) = &c.margins {
                let timed = |t: Table| with_id(with_time(t, timed, c.t_s), o.id);
                let mut m = margins_table(r);
                if let Some(s) = &c.sim_margins {
                    m = crate::dataset::tables::with_sim_margins(m, s);
                }
                push(&mut margins, timed(m))?;
                push(&mut modes, timed(modes_table(r)))?;
            }
            if let Some(th) = &c.history {
                push(&mut histories, history_table(th, o.id, &c.condition))?;
            }
        }
    }
    Ok(ResultTables {
        samples,
        margins,
        modes,
        histories,
    })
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
            .map_err(|_| RunError::Internal("memory sink poisoned"))?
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
        let repaired = match verified_chunk_state(&self.out, &self.manifest, first, last) {
            ChunkState::Complete(_) => return Ok(ClaimOutcome::Done),
            ChunkState::Missing => false,
            ChunkState::Bad(_) => true,
        };
        // Whatever a dead writer (or a corruption) left of this chunk goes, the
        // completion record first.
        let seal = layout::seal_file(&self.out, first, last);
        for f in [layout::tmp_of(&seal), seal.clone()] {
            if std::fs::symlink_metadata(&f).is_ok() {
                std::fs::remove_file(&f).map_err(io(&f))?;
            }
        }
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
        let ResultTables {
            mut samples,
            margins,
            modes,
            histories,
        } = result_tables(&results, &self.columns)?;
        let name = layout::part_name(first, last);
        let m = &self.manifest;
        if let Some(l) = &m.subset {
            let levels = results.iter().map(|r| l.level_of(r.id)).collect();
            samples.col("level", "", Values::U64(levels));
        }
        let mut parts = Vec::new();
        let mut seal = crate::dataset::seal::Seal::default();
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
            let p = table.write(&self.out.join(t).join(&name))?;
            seal.parts.insert(t.to_string(), p);
        }
        // Last: the seal, the chunk's completion record.
        write_seal(&layout::seal_file(&self.out, first, last), &seal)
    }
}

/// Writes a seal atomically and durably.
pub(crate) fn write_seal(path: &Path, seal: &crate::dataset::seal::Seal) -> Result<(), RunError> {
    crate::dataset::seal::write(path, seal).map_err(io(path))
}
