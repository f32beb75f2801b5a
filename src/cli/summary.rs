//! `flexmc summary`: per-metric summaries of a dataset (per condition and loop): count,
//! mean, std, min, max, percentiles 0.135/2.275/50/97.725/99.865, worst sample ids; what
//! drives each margin and each requirement's failures (docs/sensitivity.md).

use std::path::PathBuf;

use anyhow::Result;

/// The arguments of `flexmc summary`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    pub dataset: PathBuf,
    /// Only these metrics (default: pm_deg, gm_low_db, gm_high_db, disk_alpha).
    #[arg(long, value_delimiter = ',')]
    pub metrics: Option<Vec<String>>,
    /// Parameters shown in each sensitivity ranking.
    #[arg(long, default_value_t = 5)]
    pub top: usize,
    /// Summarize the complete chunks of an incomplete dataset (the output says N of M).
    #[arg(long)]
    pub allow_incomplete: bool,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        dataset,
        metrics,
        top,
        allow_incomplete,
    } = args;
    let ds = super::open_dataset(&dataset, allow_incomplete)?;
    let want = metrics.unwrap_or_else(|| {
        flexmc::frequency::metrics::SUMMARY_DEFAULT
            .map(String::from)
            .to_vec()
    });
    let report = flexmc::stats::check::summary_report(&ds, &want, top)?;
    if let Some(note) = ds.completeness_note() {
        out!("{note}");
    }
    out!("{report}");
    Ok(())
}
