//! A run in stages: a subset simulation's levels, each a set of chunks computed by a
//! caller-given chunk evaluation (its chains) and completed before the next level's
//! points can be drawn. The dataset is an ordinary one (same parts, seals, locks and
//! joining) whose manifest says how its levels are laid out; the run's end record
//! (`seals/levels.json`) says how many levels it took.

use super::{
    io, join_or_create, layout, remove_chunk_locks, run_chunks, AtomicBool, ChunkEval, Manifest,
    ParquetSink, Progress, RunError, RunOptions, RunSummary, Study, MAX_SAMPLES,
};
use crate::dataset::manifest::SubsetLayout;

/// A subset dataset being filled: its identity held (as every writer holds it) until
/// dropped.
pub struct LevelRun {
    out: std::path::PathBuf,
    manifest: Manifest,
    sink: ParquetSink,
    threads: Option<usize>,
    _writers: std::fs::File,
}

impl LevelRun {
    /// Creates or joins the subset dataset of `study` at `opts.out` with `levels`
    /// laid out as given and `columns` in its samples table; `seed` is the run's.
    pub fn start(
        study: &Study,
        opts: &RunOptions,
        seed: u64,
        levels: SubsetLayout,
        columns: Vec<String>,
    ) -> Result<LevelRun, RunError> {
        let n = levels.per_level.saturating_mul(levels.max_levels + 1);
        if n > MAX_SAMPLES {
            return Err(RunError::TooManySamples {
                samples: n,
                max: MAX_SAMPLES,
            });
        }
        let chunks = (levels.max_levels + 1).saturating_mul(
            levels
                .per_level
                .div_ceil(levels.chunk(study.definition().output.chunk_samples)),
        );
        if chunks > super::MAX_CHUNKS {
            return Err(RunError::TooManyChunks {
                samples: n,
                chunk: levels.chunk(study.definition().output.chunk_samples),
                chunks,
                max: super::MAX_CHUNKS,
            });
        }
        let mut manifest = super::manifest_of(study, n, seed);
        manifest.subset = Some(levels);
        let writers = join_or_create(&opts.out, &manifest, opts)?;
        let sink = ParquetSink::new(&opts.out, manifest.clone(), columns);
        Ok(LevelRun {
            out: opts.out.clone(),
            manifest,
            sink,
            threads: opts.threads,
            _writers: writers,
        })
    }

    /// The dataset's identity.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Computes the chunks of level `level` not yet complete (those of shard
    /// `(k, n)` first, then the rest, so every process finishes the level before it
    /// draws the next; chunks another writer holds are waited for).
    pub fn run_level(
        &self,
        level: u64,
        (k, nshards): (u64, u64),
        eval: &ChunkEval,
        cancel: &AtomicBool,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<RunSummary, RunError> {
        let Some(l) = &self.manifest.subset else {
            return Err(RunError::Internal(
                "a level run of a dataset without levels",
            ));
        };
        let chunks: Vec<(u64, u64)> = self
            .manifest
            .chunks(Some(level + 1))
            .into_iter()
            .filter(|&(_, last)| l.level_of(last) == level)
            .collect();
        let (mut mine, others): (Vec<_>, Vec<_>) = chunks
            .iter()
            .enumerate()
            .partition(|(i, _)| nshards > 0 && *i as u64 % nshards == k);
        mine.extend(others);
        let order: Vec<(u64, u64)> = mine.into_iter().map(|(_, c)| *c).collect();
        run_chunks(&order, eval, self.threads, &self.sink, cancel, progress)
    }

    /// Records that the run ended with `levels` levels (durably, after every one of
    /// their chunks is sealed): from now on the dataset is complete.
    pub fn finish(&self, levels: u64) -> Result<(), RunError> {
        let p = layout::levels_file(&self.out);
        let text = format!("{{\"levels\": {levels}}}\n");
        let tmp = layout::tmp_of(&p);
        std::fs::create_dir_all(self.out.join(layout::SEALS)).map_err(io(&p))?;
        {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp).map_err(io(&tmp))?;
            f.write_all(text.as_bytes()).map_err(io(&tmp))?;
            f.sync_all().map_err(io(&tmp))?;
        }
        std::fs::rename(&tmp, &p).map_err(io(&p))?;
        layout::sync_dir(&self.out.join(layout::SEALS)).map_err(io(&p))?;
        remove_chunk_locks(&self.out);
        Ok(())
    }
}
