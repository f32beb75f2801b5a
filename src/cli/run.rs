//! `flexmc run`: run a dispersion study: every sample's analyses on every core, written
//! as a Parquet dataset (samples/, margins/, modes/ part files) in sample order. Any
//! number of `flexmc run` processes (shards, Slurm array tasks, or plain copies) fill
//! one dataset together; SIGINT/SIGTERM stop it cleanly.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use anyhow::Result;

/// The arguments of `flexmc run`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    pub study: PathBuf,
    #[arg(long)]
    pub samples: Option<u64>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Dataset directory (default: results/<study name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: one per core; at most 4 per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// K/N: run one slice of N (also read from SLURM_ARRAY_TASK_ID/COUNT).
    #[arg(long)]
    pub shard: Option<String>,
    /// Require an existing dataset of this study to complete (a run joins an existing
    /// dataset of the same study, seed and N anyway).
    #[arg(long)]
    pub resume: bool,
    /// Replace an existing dataset (refused while another process writes it).
    #[arg(long)]
    pub force: bool,
    /// Show progress on stderr even when it is not a terminal.
    #[arg(long)]
    pub progress: bool,
    /// Also print the peak resident memory.
    #[arg(long)]
    pub verbose: bool,
}

/// Exit code of a run stopped by a signal: 128 + the signal number, as shells do.
pub struct Interrupted(pub u8);

pub fn run(args: Args) -> Result<std::result::Result<(), Interrupted>> {
    let Args {
        study,
        samples,
        seed,
        out,
        threads,
        shard,
        resume,
        force,
        progress: show_progress,
        verbose,
    } = args;
    anyhow::ensure!(
        threads != Some(0),
        "--threads 0: need at least 1 (leave it out for one per core)"
    );
    let st = flexmc::study::Study::load(&study)?;
    let shard = shard_from(shard.as_deref()).map_err(anyhow::Error::msg)?;
    let out = out.unwrap_or_else(|| {
        PathBuf::from("results").join(flexmc::study::definition::dir_name(&st.definition().name))
    });
    let (nthreads, capped) = flexmc::dataset::run::worker_threads(threads);
    if capped {
        eprintln!(
            "note: --threads {} is more than {} per core; using {nthreads}",
            threads.unwrap_or(0),
            flexmc::dataset::run::MAX_THREADS_PER_CORE
        );
    }
    // First signal: stop after the chunks being written; a second one ends at once.
    let cancel = Arc::new(AtomicBool::new(false));
    let signal = Arc::new(AtomicUsize::new(0));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, cancel.clone())?;
        signal_hook::flag::register_usize(sig, signal.clone(), sig as usize)?;
        signal_hook::flag::register(sig, cancel.clone())?;
    }
    let opts = flexmc::dataset::run::RunOptions {
        out: out.clone(),
        threads: Some(nthreads),
        shard,
        resume,
        force,
        samples,
        seed,
        cancel: Some(cancel),
        evaluated: None,
    };
    let n = samples.unwrap_or(st.definition().samples);
    let t0 = std::time::Instant::now();
    let show = show_progress || std::io::stderr().is_terminal();
    let mut last = -1.0;
    let mut shown = false;
    let mut progress = |p: &flexmc::dataset::run::Progress| {
        let el = t0.elapsed().as_secs_f64();
        if show && (el - last > 0.5 || p.samples_done == p.samples_total) {
            last = el;
            let rate = p.samples_run as f64 / el.max(1e-9);
            let left = p.samples_total - p.samples_done;
            let eta = if rate > 0.0 {
                format!("{:.0} s", left as f64 / rate)
            } else {
                "-".into()
            };
            eprint!(
                "\r  samples {}/{}  {rate:.1} samples/s  ETA {eta}   ",
                p.samples_done, p.samples_total
            );
            shown = true;
        }
    };
    let subset = if st.definition().subset.is_some() {
        Some(flexmc::reliability::run_subset(&st, &opts, &mut progress)?)
    } else {
        None
    };
    let s = match &subset {
        Some(r) => r.summary.clone(),
        None => flexmc::dataset::run::run(&st, &opts, &mut progress)?,
    };
    if shown {
        eprintln!();
    }
    if verbose {
        // Peak resident memory, for the bounded-memory check (Linux).
        if let Some(kb) = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|t| {
                t.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                    l.split_whitespace()
                        .nth(1)
                        .and_then(|x| x.parse::<u64>().ok())
                })
            })
        {
            eprintln!("peak RSS {kb} kB");
        }
    }
    let el = t0.elapsed().as_secs_f64();
    let (complete, all) = s.dataset_chunks;
    if s.interrupted {
        let sig = signal.load(Ordering::SeqCst);
        eprintln!(
            "interrupted: {complete} of {all} chunks complete; `flexmc run {} --out {} --resume` completes it",
            study.display(),
            out.display()
        );
        return Ok(Err(Interrupted(128 + sig.clamp(1, 127) as u8)));
    }
    let mut extra = String::new();
    if s.chunks_by_others > 0 {
        extra.push_str(&format!(", {} done by other writers", s.chunks_by_others));
    }
    if s.chunks_repaired > 0 {
        extra.push_str(&format!(", {} bad chunks recomputed", s.chunks_repaired));
    }
    out!(
        "{}: {} samples run ({} chunks, {} skipped as complete{extra}) of {}, shard {}/{}, in {:.1} s ({:.1} samples/s); rejected {}, failed {}; dataset {complete}/{all} chunks -> {}",
        st.definition().name,
        s.samples_run,
        s.chunks_run,
        s.chunks_skipped,
        if subset.is_some() {
            format!("{n} per level")
        } else {
            format!("{n} + nominal")
        },
        shard.0 + 1,
        shard.1,
        el,
        s.samples_run as f64 / el.max(1e-9),
        s.rejected,
        s.failed,
        out.display()
    );
    if let Some(r) = &subset {
        subset_lines(r, st.definition());
    }
    Ok(Ok(()))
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

/// A subset study's levels and estimate, after its run.
fn subset_lines(r: &flexmc::reliability::SubsetRun, def: &flexmc::schema::study::StudyFile) {
    let Some(sub) = &def.subset else { return };
    out!("{}", flexmc::stats::subset::LevelsText(&r.levels));
    if let Some(e) = &r.estimate {
        out!(
            "P(fail) of '{}' by subset simulation: {}{:.4e}, CoV {:.3}, 90 % interval [{:.4e}, {:.4e}] ({} levels; `flexmc check` judges it)",
            sub.requirement,
            if r.reached { "" } else { "below " },
            e.probability,
            e.cov,
            e.interval.0,
            e.interval.1,
            r.levels.len()
        );
    }
}
