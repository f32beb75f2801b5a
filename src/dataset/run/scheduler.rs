//! The chunked parallel scheduler: chunks of a shard evaluated on the worker pool, two
//! in flight, handed to one writer thread through a bounded queue.

use super::{
    layout, sample_count, AtomicBool, Claim, ClaimOutcome, Evaluator, MemorySink, Ordering,
    Progress, RunError, RunOptions, RunSummary, SampleResult, SampleStatus, Sink, Study, IN_FLIGHT,
    MAX_THREADS_PER_CORE, WRITE_QUEUE,
};
use rayon::prelude::*;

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
/// after every chunk; `cancel` stops the run; `evaluated`, when given, counts each
/// sample as it is evaluated.
#[allow(clippy::too_many_arguments)]
pub fn run_into(
    study: &Study,
    evaluator: &Evaluator,
    n: u64,
    chunk: u64,
    (k, nshards): (u64, u64),
    threads: Option<usize>,
    sink: &dyn Sink,
    (cancel, evaluated): (&AtomicBool, Option<&std::sync::atomic::AtomicU64>),
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunSummary, RunError> {
    let mine = shard_chunks(n, chunk, (k, nshards))?;
    let eval = |first: u64, last: u64| -> Option<Vec<SampleResult>> {
        (first..=last)
            .into_par_iter()
            .map(|id| {
                (!cancel.load(Ordering::Relaxed)).then(|| {
                    let r = evaluator.evaluate(study, id);
                    if let Some(c) = evaluated {
                        c.fetch_add(1, Ordering::Relaxed);
                    }
                    r
                })
            })
            .collect()
    };
    run_chunks(&mine, &eval, threads, sink, cancel, progress)
}

/// How a chunk `first..=last` is computed: its samples' results in order, or None when
/// the run was cancelled inside it. Called on the worker pool.
pub type ChunkEval<'a> = dyn Fn(u64, u64) -> Option<Vec<SampleResult>> + Sync + 'a;

/// Computes the chunks `mine` with `eval` on `threads` threads, two at a time, handing
/// each to `sink` through one writer thread (as [`run_into`] does for a study's own
/// sampler; a subset simulation's levels use it with their chains).
pub fn run_chunks(
    mine: &[(u64, u64)],
    eval: &ChunkEval,
    threads: Option<usize>,
    sink: &dyn Sink,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunSummary, RunError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(worker_threads(threads).0)
        .build()
        .map_err(RunError::ThreadPool)?;
    let mut summary = RunSummary {
        chunks_share: mine.len() as u64,
        ..Default::default()
    };
    let mut prog = Progress {
        samples_total: mine.iter().map(|(f, l)| l - f + 1).sum(),
        ..Default::default()
    };
    // The share's size before the first chunk ends (a front end's bar starts at once).
    progress(&prog);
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
        let computed = pool.in_place_scope(|scope| -> Result<(), RunError> {
            let (done_tx, done_rx) = std::sync::mpsc::channel::<Done>();
            let mut in_flight = 0usize;
            // A finished chunk: counted and handed to the writer. False: stop (the
            // run was interrupted inside it, or the writer failed).
            let finish = |d: Done,
                          summary: &mut RunSummary,
                          prog: &mut Progress,
                          progress: &mut dyn FnMut(&Progress)| {
                finish_chunk(d, &tx, summary, prog, progress)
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
                            let results = eval(first, last);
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
            .unwrap_or(Err(RunError::Internal("the writer thread panicked")));
        written.and(computed)
    })?;
    Ok(summary)
}

/// Every sample of (a shard of) a study in memory, in sample order: the same results
/// that [`super::run`] writes, for tests and bindings.
pub fn run_in_memory(study: &Study, opts: &RunOptions) -> Result<Vec<SampleResult>, RunError> {
    let n = sample_count(study, opts)?;
    let seed = opts.seed.unwrap_or(study.definition().seed);
    let evaluator = Evaluator::new(study, n, seed)?;
    let sink = MemorySink::default();
    let never = AtomicBool::new(false);
    run_into(
        study,
        &evaluator,
        n,
        study.definition().output.chunk_samples,
        opts.shard,
        opts.threads,
        &sink,
        (
            opts.cancel.as_deref().unwrap_or(&never),
            opts.evaluated.as_deref(),
        ),
        &mut |_| {},
    )?;
    let mut results = sink
        .results
        .into_inner()
        .map_err(|_| RunError::Internal("memory sink poisoned"))?;
    // Chunks finish in any order.
    results.sort_by_key(|r| r.id);
    Ok(results)
}

/// A finished chunk, as its task reports it: (first, last, claim, results; None when
/// interrupted inside it).
type Done = (u64, u64, Claim, Option<Vec<SampleResult>>);

/// The chunks of 0..=n, `chunk` samples each, whose index is k modulo `nshards`.
fn shard_chunks(n: u64, chunk: u64, (k, nshards): (u64, u64)) -> Result<Vec<(u64, u64)>, RunError> {
    if nshards == 0 || k >= nshards {
        return Err(RunError::ShardOutOfRange {
            index: k,
            count: nshards,
        });
    }
    if chunk == 0 {
        return Err(RunError::EmptyChunks);
    }
    Ok(layout::chunks(n, chunk)
        .enumerate()
        .filter(|(c, _)| *c as u64 % nshards == k)
        .map(|(_, r)| r)
        .collect())
}

/// A finished chunk: counted and handed to the writer. False: stop (the run was
/// interrupted inside it, or the writer failed).
fn finish_chunk(
    (first, last, claim, results): Done,
    tx: &std::sync::mpsc::SyncSender<(u64, u64, Claim, Vec<SampleResult>)>,
    summary: &mut RunSummary,
    prog: &mut Progress,
    progress: &mut dyn FnMut(&Progress),
) -> bool {
    // Interrupted inside the chunk: it is abandoned, unwritten.
    let Some(results) = results else {
        summary.interrupted = true;
        return false;
    };
    let size = last - first + 1;
    for o in &results {
        let rejected = o.status == SampleStatus::Rejected;
        summary.rejected += u64::from(rejected);
        summary.failed += u64::from(o.status == SampleStatus::Failed);
        if o.id > 0 {
            summary.dispersed.0 += 1;
            summary.dispersed.1 += u64::from(rejected);
            if rejected && summary.dispersed.2.is_none() {
                summary.dispersed.2 = Some(o.message.clone());
            }
        }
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
}
