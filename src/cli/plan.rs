//! `flexmc plan`: samples needed to show probability R at confidence C with k failures
//! allowed.

use anyhow::Result;

/// The arguments of `flexmc plan`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    #[arg(long)]
    pub probability: f64,
    #[arg(long)]
    pub confidence: f64,
    #[arg(long, default_value_t = 0)]
    pub failures: u64,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        probability,
        confidence,
        failures,
    } = args;
    anyhow::ensure!(
        probability > 0.0 && probability < 1.0 && confidence > 0.0 && confidence < 1.0,
        "--probability and --confidence must lie strictly between 0 and 1"
    );
    // Each step sums k + 1 binomial terms: bounded so the answer comes in well under a
    // second (and a plan with that many failures needs billions of samples anyway).
    anyhow::ensure!(
        failures <= flexmc::stats::MAX_PLAN_FAILURES,
        "--failures {failures}: at most {} (the demonstration would need more samples than any study runs)",
        flexmc::stats::MAX_PLAN_FAILURES
    );
    let n = flexmc::stats::required_samples(probability, confidence, failures);
    out!(
            "{n} samples show P(success) >= {probability} at {:.1} % confidence with at most {failures} failure(s)",
            100.0 * confidence
        );
    Ok(())
}
