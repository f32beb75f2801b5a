//! `flexmc summary`: distributions and worst samples of each margin, the parameters
//! that drive each (variance-based indices with intervals, significant correlations
//! only), and each requirement's failure drivers.

use super::drivers::{bootstrap_seed, drivers_with, sensitivity_of, Sensitivity};
use super::{higher_is_worse, margin_metrics, parameters, CheckError, Dataset};
use crate::stats::sensitivity::{given_data_significant, FailureDrivers, ALPHA, CONFIDENCE};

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
    /// What drives the metric: variance-based indices of each dispersed parameter.
    pub sensitivity: Sensitivity,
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
    /// Dispersed parameters.
    pub parameters: usize,
    /// Per requirement of the study with both failed and passed samples: its failure
    /// drivers.
    pub drivers: Vec<(String, FailureDrivers)>,
    /// A subset dataset: its requirement's verdict, and the failure region (the last
    /// level's failing points and each parameter's mean coordinate over them, σ). The
    /// statistics and indices are then of level 0 only, and no failure drivers are
    /// computed (the levels' points are not a sample of the dispersions).
    pub subset: Option<(super::Verdict, usize, Vec<(String, f64)>)>,
}

/// The summaries of the metrics in `want` of a dataset's margins table, with each
/// metric's sensitivity to every dispersed parameter (a parameter without a value for
/// a sample leaves that pair out).
pub fn summary_report(
    dataset: &Dataset,
    want: &[String],
    top: usize,
) -> Result<SummaryReport, CheckError> {
    // A subset dataset: level 0 (its N independent points) is the sample of the
    // dispersions; later levels are conditioned on the requirement's slack.
    let level0 = dataset.manifest.subset.as_ref().map(|l| l.per_level);
    let keep = |id: u64| level0.is_none_or(|n| id <= n);
    let mut params = parameters(dataset)?;
    for (_, m) in params.iter_mut() {
        m.retain(|id, _| keep(*id));
    }
    // The scheme and a Sobol' study's replicates (the dataset keeps the study's text).
    let (_, study) = super::load(dataset, None)?;
    let saltelli = study.scheme == crate::schema::dispersion::Scheme::Saltelli;
    let seed = bootstrap_seed(dataset);
    let mut metrics = Vec::new();
    for mut m in margin_metrics(dataset)? {
        if !want.contains(&m.metric) {
            continue;
        }
        if level0.is_some() {
            let kept: Vec<bool> = m.values.iter().map(|v| keep(v.0)).collect();
            let mut it = kept.iter();
            m.values.retain(|_| *it.next().unwrap_or(&false));
            if !m.t_s.is_empty() {
                let mut it = kept.iter();
                m.t_s.retain(|_| *it.next().unwrap_or(&false));
            }
        }
        let Some(mut summary) = crate::stats::summarize(&m.values, 5) else {
            continue;
        };
        if higher_is_worse(&m.metric) {
            // The worst of a lower-is-better metric (a closed-loop real part, a peak)
            // are its largest values.
            summary.worst = crate::stats::largest_ids(&m.values, 5);
        }
        let y: Vec<f64> = m.values.iter().map(|v| v.1).collect();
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
            mean_se: crate::stats::replicate_standard_error(&m.values, study.replicates),
            sensitivity: sensitivity_of(&params, &m.values, saltelli, seed),
            condition: m.condition,
            loop_name: m.loop_name,
            metric: m.metric,
            summary,
        });
    }
    let (drivers, subset) = if level0.is_some() {
        let v = super::check(dataset, &study.requirements)?;
        let coords = super::coordinates_of(&dataset.read_table("samples")?)?;
        let subset = v.into_iter().next().map(|v| {
            let (n, region) = super::levels::failure_region(&v, &coords);
            (v, n, region)
        });
        (Vec::new(), subset)
    } else {
        (drivers_with(dataset, &study.requirements, &params)?, None)
    };
    Ok(SummaryReport {
        metrics,
        top,
        parameters: params.len(),
        drivers,
        subset,
    })
}

impl std::fmt::Display for SummaryReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if let Some((v, _, _)) = &self.subset {
            if let Some(s) = &v.subset {
                writeln!(
                    f,
                    "subset simulation of '{}' ({} {} {}): P(fail) {}{:.4e}, CoV {:.3}, 90 % interval [{:.3e}, {:.3e}], {} levels of {}; the statistics below are of level 0 (its {} independent samples; later levels are conditioned on the slack)",
                    v.name,
                    v.metric,
                    v.comparator,
                    v.limit,
                    if s.reached { "" } else { "below " },
                    s.probability,
                    s.cov,
                    s.interval.0,
                    s.interval.1,
                    s.levels.len(),
                    s.per_level,
                    s.per_level
                )?;
            }
        }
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
        self.fmt_sensitivity(f)?;
        self.fmt_drivers(f)?;
        if let Some((v, n, region)) = &self.subset {
            let shown: Vec<String> = region
                .iter()
                .take(self.top)
                .map(|(name, m)| format!("{name} {m:+.2}σ"))
                .collect();
            write!(
                f,
                "\nfailure region of '{}' (mean coordinate of the last level's {n} failing points, σ; the failure domain lies that way): {}",
                v.name,
                if shown.is_empty() { "no failing point".to_string() } else { shown.join(", ") }
            )?;
        }
        Ok(())
    }
}

impl SummaryReport {
    fn fmt_sensitivity(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let pct = CONFIDENCE * 100.0;
        for (k, m) in self.metrics.iter().enumerate() {
            let head = format!("  {} / {} / {}", m.condition, m.loop_name, m.metric);
            match &m.sensitivity {
                Sensitivity::GivenData {
                    indices,
                    rho_threshold,
                } => {
                    if k == 0 {
                        write!(
                            f,
                            "\nsensitivity (first-order share of the margin's variance from the given data, {pct:.0} % bootstrap interval; \
                             a parameter is shown when the margin differs across its classes (Kruskal–Wallis) or its Spearman ρ is significant, \
                             each at {:.0} % over {} parameters (Bonferroni; |ρ| > {rho_threshold:.3}); ρ is shown where significant):",
                            ALPHA * 100.0,
                            self.parameters
                        )?;
                    }
                    let shown: Vec<String> = indices
                        .iter()
                        .filter(|g| {
                            given_data_significant(g, self.parameters)
                                || g.rho.abs() > *rho_threshold
                        })
                        .take(self.top)
                        .map(|g| {
                            let rho = if g.rho.abs() > *rho_threshold {
                                format!(" ρ {:+.3}", g.rho)
                            } else {
                                String::new()
                            };
                            format!(
                                "{} {:.3} [{:.3}, {:.3}]{rho}",
                                g.name, g.first.value, g.first.lo, g.first.hi
                            )
                        })
                        .collect();
                    if shown.is_empty() {
                        let n = indices.first().map_or(0, |g| g.pairs);
                        write!(
                            f,
                            "\n{head}: no parameter stands out from sampling noise at N = {n}"
                        )?;
                    } else {
                        write!(f, "\n{head}: {}", shown.join(", "))?;
                    }
                }
                Sensitivity::Saltelli {
                    indices,
                    rows,
                    incomplete,
                } => {
                    if k == 0 {
                        write!(
                            f,
                            "\nsensitivity (Sobol' indices of the Saltelli design: first-order S and total ST, {pct:.0} % bootstrap intervals over base rows):"
                        )?;
                    }
                    let shown: Vec<String> = indices
                        .iter()
                        .take(self.top)
                        .map(|g| {
                            format!(
                                "{} S {:.3} [{:.3}, {:.3}] ST {:.3} [{:.3}, {:.3}]",
                                g.name,
                                g.first.value,
                                g.first.lo,
                                g.first.hi,
                                g.total.value,
                                g.total.lo,
                                g.total.hi
                            )
                        })
                        .collect();
                    let left = match incomplete {
                        0 => String::new(),
                        k => format!("; {k} incomplete rows left out"),
                    };
                    write!(f, "\n{head} ({rows} rows{left}): {}", shown.join(", "))?;
                }
            }
        }
        Ok(())
    }

    fn fmt_drivers(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.drivers.is_empty() {
            return Ok(());
        }
        write!(
            f,
            "\n\nfailure drivers (two-sample Kolmogorov–Smirnov distance D between each parameter's values in failed and in passed samples; \
             * significant at {:.0} % with Bonferroni over {} parameters):",
            ALPHA * 100.0,
            self.parameters
        )?;
        for (name, d) in &self.drivers {
            let shown: Vec<String> = d
                .drivers
                .iter()
                .take(self.top)
                .map(|x| {
                    let star = if x.distance > d.threshold { "*" } else { "" };
                    format!(
                        "{} D {:.3}{star} (median {:.4} failed, {:.4} passed)",
                        x.name, x.distance, x.failed_median, x.passed_median
                    )
                })
                .collect();
            write!(
                f,
                "\n  {name} ({} failed, {} passed; significant above D = {:.3}): {}",
                d.failed,
                d.passed,
                d.threshold,
                shown.join(", ")
            )?;
        }
        Ok(())
    }
}
