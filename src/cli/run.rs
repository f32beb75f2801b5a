//! `flexmc run`: run a dispersion study: every sample's analyses on every core, written
//! as a Parquet dataset (samples/, margins/, modes/ part files) in sample order.

use std::path::PathBuf;

use anyhow::Result;

/// The arguments of `flexmc run`.
#[derive(clap::Args)]
pub struct Args {
    pub study: PathBuf,
    #[arg(long)]
    pub samples: Option<u64>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Dataset directory (default: results/<study name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub threads: Option<usize>,
    /// K/N: run one slice of N (also read from SLURM_ARRAY_TASK_ID/COUNT).
    #[arg(long)]
    pub shard: Option<String>,
    /// Complete an interrupted run of the same study.
    #[arg(long)]
    pub resume: bool,
    /// Overwrite an existing dataset.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        study,
        samples,
        seed,
        out,
        threads,
        shard,
        resume,
        force,
    } = args;
    let st = flexmc::study::Study::load(&study)?;
    let shard = flexmc::dataset::run::shard_from(shard.as_deref()).map_err(anyhow::Error::msg)?;
    let out = out.unwrap_or_else(|| PathBuf::from("results").join(&st.def.name));
    let opts = flexmc::dataset::run::RunOptions {
        out: out.clone(),
        threads,
        shard,
        resume,
        force,
        samples,
        seed,
    };
    let n = samples.unwrap_or(st.def.samples);
    let t0 = std::time::Instant::now();
    let mut last = 0.0;
    let mut progress = |done: u64, total: u64| {
        let el = t0.elapsed().as_secs_f64();
        if el - last > 0.5 || done == total {
            last = el;
            let rate = done as f64 / el.max(1e-9);
            let eta = (total - done) as f64 / rate.max(1e-12);
            eprint!(
                "\r  chunks {done}/{total}  {:.1} chunks/s  ETA {:.0} s   ",
                rate, eta
            );
        }
    };
    let s = flexmc::dataset::run::run(&st, &opts, &mut progress)?;
    eprintln!();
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
        out!("peak RSS {kb} kB");
    }
    let el = t0.elapsed().as_secs_f64();
    out!(
            "{}: {} samples run ({} chunks, {} skipped as complete) of {} + nominal, shard {}/{}, in {:.1} s ({:.1} samples/s); rejected {}, failed {} -> {}",
            st.def.name,
            s.samples_run,
            s.chunks_run,
            s.chunks_skipped,
            n,
            shard.0 + 1,
            shard.1,
            el,
            s.samples_run as f64 / el.max(1e-9),
            s.rejected,
            s.failed,
            out.display()
        );
    Ok(())
}
