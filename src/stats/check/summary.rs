//! `flexmc summary`: distributions and worst samples of each margin, with the
//! parameters ranked by their correlation with it.

use super::{higher_is_worse, margin_metrics, parameters, CheckError, Dataset};

/// One metric's summary in a dataset: condition, loop, metric and its statistics.
#[derive(Debug, Clone)]
pub struct MetricSummary {
    /// Flight condition.
    pub condition: String,
    /// Loop.
    pub loop_name: String,
    /// Metric (a margins column).
    pub metric: String,
    /// Count, mean, std, min, max, percentiles and worst sample ids.
    pub summary: crate::stats::Summary,
    /// Dispersed parameters ranked by |Spearman ρ| with the metric, strongest first.
    pub sensitivity: Vec<(String, crate::stats::RankCorrelation)>,
    /// For a flight condition: the flight time of the worst sample's worst value.
    pub worst_t_s: Option<f64>,
    /// A Sobol' study with replicates: the standard error of the mean from them.
    pub mean_se: Option<f64>,
}

/// What `flexmc summary` prints: per condition, loop and chosen metric its summary,
/// then the sensitivity rankings (the `top` strongest parameters of each).
#[derive(Debug, Clone)]
pub struct SummaryReport {
    /// Per (condition, loop, metric), in that order.
    pub metrics: Vec<MetricSummary>,
    /// Parameters shown per ranking.
    pub top: usize,
}

/// The summaries of the metrics in `want` of a dataset's margins table, with each
/// metric's sensitivity to every dispersed parameter (a parameter without a value for
/// a sample leaves that pair out).
pub fn summary_report(
    dataset: &Dataset,
    want: &[String],
    top: usize,
) -> Result<SummaryReport, CheckError> {
    let params = parameters(dataset)?;
    // A Sobol' study's replicates (the dataset keeps the study's text).
    let replicates =
        toml::from_str::<crate::schema::study::StudyFile>(&dataset.manifest.study_text)
            .map_or(1, |s| s.replicates);
    let mut metrics = Vec::new();
    for m in margin_metrics(dataset)? {
        if !want.contains(&m.metric) {
            continue;
        }
        let Some(mut summary) = crate::stats::summarize(&m.values, 5) else {
            continue;
        };
        if higher_is_worse(&m.metric) {
            // The worst of a lower-is-better metric (a closed-loop real part, a peak)
            // are its largest values.
            summary.worst = crate::stats::largest_ids(&m.values, 5);
        }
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
        let worst_t_s = (!m.t_s.is_empty())
            .then(|| {
                let up = higher_is_worse(&m.metric);
                let k = (0..y.len()).reduce(|a, b| {
                    if (up && y[b] > y[a]) || (!up && y[b] < y[a]) {
                        b
                    } else {
                        a
                    }
                })?;
                Some(m.t_s[k])
            })
            .flatten();
        metrics.push(MetricSummary {
            worst_t_s,
            mean_se: crate::stats::replicate_standard_error(&m.values, replicates),
            sensitivity: crate::stats::sensitivity(&cols, &y),
            condition: m.condition,
            loop_name: m.loop_name,
            metric: m.metric,
            summary,
        });
    }
    Ok(SummaryReport { metrics, top })
}

impl std::fmt::Display for SummaryReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{:<10} {:<8} {:<12} {:>6} {:>9} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}  worst ids",
            "condition", "loop", "metric", "count", "mean", "std", "min", "p0.135", "p2.275", "p50", "p97.725", "p99.865", "max"
        )?;
        for m in &self.metrics {
            let s = &m.summary;
            let p = s.percentiles;
            write!(
                f,
                "{:<10} {:<8} {:<12} {:>6} {:>9.4} {:>8.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4}  {:?}",
                m.condition, m.loop_name, m.metric, s.count, s.mean, s.std, s.min, p[0], p[1], p[2], p[3], p[4], s.max, s.worst
            )?;
            match m.worst_t_s {
                Some(t) => writeln!(f, "  worst at t = {t} s")?,
                None => writeln!(f)?,
            }
        }
        for m in self.metrics.iter().filter(|m| m.mean_se.is_some()) {
            writeln!(
                f,
                "{} {} {}: mean {:.6} ± {:.2e} (standard error from the Sobol' replicates)",
                m.condition,
                m.loop_name,
                m.metric,
                m.summary.mean,
                m.mean_se.unwrap_or(f64::NAN)
            )?;
        }
        if self.metrics.iter().any(|m| m.worst_t_s.is_some()) {
            writeln!(
                f,
                "(flight conditions: one value per sample, its worst over the flight times)"
            )?;
        }
        write!(
            f,
            "\nsensitivity (Spearman rank correlation with the margin):"
        )?;
        for m in &self.metrics {
            let shown: Vec<String> = m
                .sensitivity
                .iter()
                .take(self.top)
                .map(|(n, r)| match r.dropped {
                    0 => format!("{n} {:+.3}", r.rho),
                    k => format!("{n} {:+.3} ({k} samples without a value left out)", r.rho),
                })
                .collect();
            write!(
                f,
                "\n  {} / {} / {}: {}",
                m.condition,
                m.loop_name,
                m.metric,
                shown.join(", ")
            )?;
        }
        Ok(())
    }
}
