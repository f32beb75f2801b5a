//! `flexmc rerun`: re-run chosen samples with exactly their draws; writes each sample's
//! margins, modes and full open-loop responses as Parquet, for debugging a failure.

use std::path::PathBuf;

use anyhow::{Context, Result};

use super::*;

/// The arguments of `flexmc rerun`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    pub dataset: PathBuf,
    #[arg(long, value_delimiter = ',')]
    pub samples: Vec<u64>,
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Study file, if it moved since the run.
    #[arg(long)]
    pub study: Option<PathBuf>,
    /// Re-run samples of an incomplete dataset.
    #[arg(long)]
    pub allow_incomplete: bool,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        dataset,
        samples,
        out,
        study,
        allow_incomplete,
    } = args;
    anyhow::ensure!(
        !samples.is_empty(),
        "--samples needs at least one sample id"
    );
    let ds = open_dataset(&dataset, allow_incomplete)?;
    if let Some(note) = ds.completeness_note() {
        out!("{note}");
    }
    let out = out.unwrap_or_else(|| dataset.join("rerun"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    for case in
        flexmc::dataset::run::rerun(&dataset, study.as_deref(), &samples, true, allow_incomplete)?
    {
        let (id, cond) = (case.id, case.condition.clone());
        match case.outcome {
            Ok((margins, history)) => {
                if let Some(rep) = margins {
                    let (m, md, resp) = flexmc::dataset::tables::report_tables(&rep);
                    for (name, mut t) in [("margins", m), ("modes", md), ("response", resp)] {
                        t.meta("sample_id", id.to_string());
                        t.write(&out.join(format!("sample-{id}-{cond}-{name}.parquet")))?;
                    }
                    for l in &rep.loops {
                        out!(
                                "sample {id} {cond} {}: PM {} deg, GM low {} dB, GM high {} dB, disk alpha {:.4}",
                                l.loop_name,
                                opt(l.classical.pm_deg, 3),
                                opt(l.classical.gm_low_db, 3),
                                opt(l.classical.gm_high_db, 3),
                                l.disk.alpha
                            );
                    }
                }
                if let Some(th) = history {
                    let mut t = flexmc::dataset::tables::time_history_table(&th);
                    t.meta("sample_id", id.to_string());
                    let p = out.join(format!("sample-{id}-{cond}-time_history.parquet"));
                    t.write(&p)?;
                    out!(
                        "sample {id} {cond}: time history, {} rows x {} channels",
                        th.columns.first().map_or(0, |c| c.len()),
                        th.names.len()
                    );
                }
            }
            Err(msg) => out!("sample {id} {cond}: rejected or failed: {msg}"),
        }
    }
    eprintln!("wrote {}", out.display());
    Ok(())
}
