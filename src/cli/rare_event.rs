//! `flexmc rare-event STUDY`: the probability that one requirement fails, by subset
//! simulation in the sampler's standard-normal space — for probabilities too small for
//! the study's plain Monte Carlo (docs/reliability.md#rare-event-probability).

use std::path::PathBuf;

use anyhow::Result;

use flexmc::reliability::{subset_simulation, StudyLimit, SubsetSettings};

/// The arguments of `flexmc rare-event`.
#[derive(clap::Args)]
pub struct Args {
    /// The study file.
    pub study: PathBuf,
    /// The requirement (default: the study's first).
    #[arg(long)]
    pub requirement: Option<String>,
    /// Points per level N.
    #[arg(long, default_value_t = 1000)]
    pub per_level: usize,
    /// Conditional probability of each intermediate level.
    #[arg(long, default_value_t = 0.1)]
    pub p0: f64,
    /// Most levels after the first.
    #[arg(long, default_value_t = 12)]
    pub max_levels: usize,
    /// Seed of every draw.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write every level's points (level, g, σ coordinates and draws) to this Parquet file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: Args) -> Result<bool> {
    anyhow::ensure!(
        (10..=10_000_000).contains(&args.per_level),
        "--per-level: between 10 and 10,000,000 points per level, got {}",
        args.per_level
    );
    anyhow::ensure!(
        args.max_levels <= 100,
        "--max-levels: at most 100 (p0^100 is beyond any probability), got {}",
        args.max_levels
    );
    let study = flexmc::Study::load(&args.study)?;
    let limit = StudyLimit::new(&study, args.requirement.as_deref())?;
    let settings = SubsetSettings {
        per_level: args.per_level,
        p0: args.p0,
        max_levels: args.max_levels,
        seed: args.seed,
        ..Default::default()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()?;
    let t0 = std::time::Instant::now();
    let r = pool
        .install(|| subset_simulation(limit.dims(), |x| limit.g(x), &settings))
        .map_err(|e| anyhow::anyhow!("--p0 / --per-level: {e}"))?;
    let secs = t0.elapsed().as_secs_f64();
    let req = &limit.requirement;
    out!(
        "P(fail) of '{}' ({} {} {}) in {}: {}{:.4e}, CoV {:.3}, {:.0} % interval [{:.4e}, {:.4e}]{}",
        req.name,
        req.metric,
        req.comparator,
        req.limit,
        study.path,
        if r.reached { "" } else { "below " },
        r.probability,
        r.cov,
        settings.confidence * 100.0,
        r.interval.0,
        r.interval.1,
        if r.reached {
            ""
        } else {
            " (no point failed within --max-levels levels: an upper bound, from the last level's slack quantile)"
        }
    );
    out!(
        "subset simulation: {} levels of {} points (p0 = {}), {} evaluations in {secs:.1} s; plain Monte Carlo needs about {:.0} samples for the same CoV",
        r.levels.len(),
        settings.per_level,
        settings.p0,
        r.evaluations,
        (1.0 - r.probability) / (r.probability * r.cov * r.cov)
    );
    out!("{}", flexmc::stats::subset::LevelsText(&r.levels));
    if let Some(path) = &args.out {
        flexmc::reliability::subset_points_table(&r, &limit).write(path)?;
        out!("points of every level -> {}", path.display());
    }
    Ok(true)
}
