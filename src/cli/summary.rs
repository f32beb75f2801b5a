//! `flexmc summary`: per-metric summaries of a dataset (per condition and loop): count,
//! mean, std, min, max, percentiles 0.135/2.275/50/97.725/99.865, worst sample ids; and
//! the dispersed parameters ranked by Spearman correlation with each margin.

use std::path::PathBuf;

use anyhow::Result;

/// The arguments of `flexmc summary`.
#[derive(clap::Args)]
pub struct Args {
    pub dataset: PathBuf,
    /// Only these metrics (default: pm_deg, gm_low_db, gm_high_db, disk_alpha).
    #[arg(long, value_delimiter = ',')]
    pub metrics: Option<Vec<String>>,
    /// Parameters shown in each sensitivity ranking.
    #[arg(long, default_value_t = 5)]
    pub top: usize,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        dataset,
        metrics,
        top,
    } = args;
    let want = metrics.unwrap_or_else(|| {
        ["pm_deg", "gm_low_db", "gm_high_db", "disk_alpha"]
            .map(String::from)
            .to_vec()
    });
    let report = flexmc::stats::check::summary_report(&dataset, &want, top)?;
    out!("{report}");
    Ok(())
}
