//! `flexmc report`: a self-contained HTML report (inline SVG) of a dataset: acceptance
//! table, margin histograms with limits and tolerance bounds, Nichols charts with the
//! exclusion zones, time-history envelopes, sensitivity rankings.

use std::path::PathBuf;

use anyhow::Result;

use super::*;

/// The arguments of `flexmc report`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    pub dataset: PathBuf,
    /// Output file (default: <dataset>/report.html).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Study file, if it moved since the run.
    #[arg(long)]
    pub study: Option<PathBuf>,
    /// Most samples drawn per Nichols chart.
    #[arg(long, default_value_t = 200)]
    pub max_curves: usize,
    /// Report on the complete chunks of an incomplete dataset (the page says N of M).
    #[arg(long)]
    pub allow_incomplete: bool,
    /// A `flexmc tune` history (`<out>/history.parquet`): adds a tuning section (the
    /// search's progress, the parameters before and after).
    #[arg(long)]
    pub tuning: Option<PathBuf>,
    /// With --tuning: the baseline design's dataset (`<out>/verify-baseline`), for each
    /// requirement's failures before and after.
    #[arg(long, requires = "tuning")]
    pub baseline: Option<PathBuf>,
    /// A `flexmc worst-case --json` record of the same study (repeatable): adds the
    /// worst-case section (worst point, FORM design point, each parameter there).
    #[arg(long)]
    pub worst_case: Vec<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        dataset,
        out,
        study,
        max_curves,
        allow_incomplete,
        tuning,
        baseline,
        worst_case,
    } = args;
    let ds = open_dataset(&dataset, allow_incomplete)?;
    anyhow::ensure!(max_curves > 0, "--max-curves must be at least 1");
    let opt = flexmc::report::ReportOptions {
        study,
        tuning,
        baseline,
        max_curves,
        worst_cases: worst_case,
    };
    let (html, summary) =
        flexmc::report::build(&ds, &opt, &mut |stage| eprintln!("report: {stage}"))?;
    let out = out.unwrap_or_else(|| dataset.join("report.html"));
    write_atomic(&out, html.as_bytes())?;
    eprintln!(
        "wrote {} ({} figures, {} samples in the Nichols charts)",
        out.display(),
        summary.figures.len(),
        summary.nichols_samples.len()
    );
    Ok(())
}
