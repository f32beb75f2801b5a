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
    let params = flexmc::stats::check::parameters(&dataset)?;
    out!(
            "{:<10} {:<8} {:<12} {:>6} {:>9} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}  worst ids",
            "condition", "loop", "metric", "count", "mean", "std", "min", "p0.135", "p2.275", "p50", "p97.725", "p99.865", "max"
        );
    let mut rankings = Vec::new();
    for m in flexmc::stats::check::margin_metrics(&dataset)? {
        if !want.contains(&m.metric) {
            continue;
        }
        let Some(s) = flexmc::stats::summarize(&m.values, 5) else {
            continue;
        };
        let p = s.percentiles;
        out!(
                "{:<10} {:<8} {:<12} {:>6} {:>9.4} {:>8.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4}  {:?}",
                m.condition, m.loop_name, m.metric, s.count, s.mean, s.std, s.min, p[0], p[1], p[2], p[3], p[4], s.max, s.worst
            );
        let ids: Vec<u64> = m.values.iter().map(|v| v.0).collect();
        let y: Vec<f64> = m.values.iter().map(|v| v.1).collect();
        let cols: Vec<(String, Vec<f64>)> = params
            .iter()
            .map(|(n, map)| {
                (
                    n.clone(),
                    ids.iter()
                        .map(|i| map.get(i).copied().unwrap_or(f64::NAN))
                        .collect(),
                )
            })
            .collect();
        rankings.push((
            format!("{} / {} / {}", m.condition, m.loop_name, m.metric),
            flexmc::stats::sensitivity(&cols, &y),
        ));
    }
    out!("\nsensitivity (Spearman rank correlation with the margin):");
    for (what, r) in rankings {
        let shown: Vec<String> = r
            .iter()
            .take(top)
            .map(|(n, r)| match r.dropped {
                0 => format!("{n} {:+.3}", r.rho),
                k => format!("{n} {:+.3} ({k} samples without a value left out)", r.rho),
            })
            .collect();
        out!("  {what}: {}", shown.join(", "));
    }
    Ok(())
}
