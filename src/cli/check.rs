//! `flexmc check`: evaluate the study's requirements on a dataset: exit 0 when all
//! pass, 1 when any fails, 2 on bad input.

use std::path::PathBuf;

use anyhow::Result;

use super::*;

/// The arguments of `flexmc check`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    pub dataset: PathBuf,
    /// Requirements from this study file instead of the dataset's own study text.
    #[arg(long)]
    pub study: Option<PathBuf>,
    /// Also write the verdicts as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also write the verdicts as Parquet (one row per requirement).
    #[arg(long)]
    pub parquet: Option<PathBuf>,
    /// Check the complete chunks of an incomplete dataset (every output says N of M).
    #[arg(long)]
    pub allow_incomplete: bool,
}

pub fn run(args: Args) -> Result<bool> {
    let Args {
        dataset,
        study,
        json,
        parquet,
        allow_incomplete,
    } = args;
    let ds = open_dataset(&dataset, allow_incomplete)?;
    check(&ds, study.as_deref(), json.as_deref(), parquet.as_deref())
}

fn check(
    dataset: &flexmc::dataset::integrity::Dataset,
    study: Option<&std::path::Path>,
    json: Option<&std::path::Path>,
    parquet: Option<&std::path::Path>,
) -> Result<bool> {
    let (_, st) = flexmc::stats::check::load(dataset, study)?;
    anyhow::ensure!(
        !st.requirements.is_empty(),
        "the study has no [[requirements]]"
    );
    let v = flexmc::stats::check::check(dataset, &st.requirements)?;
    if let Some(note) = dataset.completeness_note() {
        out!("{note}");
    }
    out!("{}", flexmc::stats::check::VerdictText(&v));
    if let Some(p) = parquet {
        flexmc::stats::check::verdict_table(&v).write(p)?;
    }
    if let Some(p) = json {
        write_atomic(p, serde_json::to_string_pretty(&v)?.as_bytes())?;
    }
    Ok(v.iter().all(|r| r.pass))
}
