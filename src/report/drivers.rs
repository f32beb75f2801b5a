//! What drives each requirement: the variance-based indices of its metric with their
//! intervals (given-data first-order, or Sobol' first-order and total for a Saltelli
//! design) and its failure drivers, the Kolmogorov–Smirnov distance of each parameter
//! between failed and passed samples with the significance threshold drawn.

use std::fmt::Write;

use super::svg::{esc, Chart};
use super::{figure, slug, ReportError, ReportSummary};
use crate::dataset::integrity::Dataset;
use crate::schema::dispersion::Scheme;
use crate::stats::check::{drivers_of, sensitivity_of, Sensitivity, Verdict};
use crate::stats::sensitivity::{
    given_data_significant, Estimate, FailureDrivers, ALPHA, CONFIDENCE,
};
use crate::study::definition::StudyFile;

/// Parameters drawn per chart.
const TOP: usize = 8;

/// Bar colours of the given-data indices: helps, hurts, significant without a
/// monotone trend, not significant.
const HELPS: &str = "rgb(68,170,136)";
const HURTS: &str = "rgb(210,90,40)";
const NONMONOTONE: &str = "rgb(70,130,200)";
const GREY: &str = "rgb(187,187,187)";

/// The sensitivity section: per requirement its indices chart and, when it has both
/// failed and passed samples, its failure-driver chart.
pub(super) fn section(
    html: &mut String,
    summary: &mut ReportSummary,
    dataset: &Dataset,
    study: &StudyFile,
    verdicts: &[Verdict],
    progress: &mut dyn FnMut(&str),
) -> Result<(), ReportError> {
    progress("sensitivity");
    let mut params = crate::stats::check::parameters(dataset)?;
    // A subset dataset: level 0 is the sample of the dispersions (later levels are
    // conditioned on the slack), and its failures are too few for drivers.
    let level0 = dataset.manifest.subset.as_ref().map(|l| l.per_level);
    if let Some(n) = level0 {
        for (_, m) in params.iter_mut() {
            m.retain(|id, _| *id <= n);
        }
    }
    if params.is_empty() {
        return Ok(());
    }
    let saltelli = study.scheme == Scheme::Saltelli;
    let seed = crate::stats::check::bootstrap_seed(dataset);
    html.push_str("<h2>Sensitivity and failure drivers</h2>\n");
    for v in verdicts {
        let mut v = v.clone();
        if let Some(n) = level0 {
            v.samples.retain(|x| x.0 <= n);
        }
        let v = &v;
        // A constant metric has no variance to share out.
        if v.samples.len() >= 8 && super::constant(&v.samples).is_none() {
            let s = sensitivity_of(&params, &v.samples, saltelli, seed);
            let (svg, cap) = indices_chart(v, &s, params.len());
            figure(html, summary, &format!("sens-{}", slug(&v.name)), svg, &cap);
        }
        if let Some(d) = drivers_of(v, &params).filter(|_| level0.is_none()) {
            let (svg, cap) = drivers_chart(v, &d, params.len());
            figure(
                html,
                summary,
                &format!("drivers-{}", slug(&v.name)),
                svg,
                &cap,
            );
        }
    }
    Ok(())
}

/// A horizontal bar with an interval whisker at row `i` of `k`.
fn bar(c: &mut Chart, i: usize, k: f64, off: f64, e: Estimate, color: &str) {
    let yc = k - i as f64 - 0.5 + off;
    c.rect(
        (0.0, e.value.max(0.0)),
        (yc - 0.16, yc + 0.16),
        "bar",
        &format!("fill:{color}"),
    );
    c.line(
        &[e.lo.max(c.x.0), e.hi.min(c.x.1)],
        &[yc, yc],
        "interval",
        "stroke:#222;stroke-width:1.2",
    );
}

fn label(c: &mut Chart, i: usize, k: f64, text: &str) {
    let y = c.py(k - i as f64 - 0.5) + 4.0;
    let x = c.px(c.x.1) - 4.0;
    let _ = writeln!(
        c.body,
        r#"<text class="category" x="{x:.1}" y="{y:.1}" font-size="11" text-anchor="end">{}</text>"#,
        esc(text)
    );
}

fn indices_chart(v: &Verdict, s: &Sensitivity, n_params: usize) -> (String, String) {
    let pct = CONFIDENCE * 100.0;
    let mut c;
    let caption;
    match s {
        Sensitivity::GivenData {
            indices,
            rho_threshold,
        } => {
            let shown: Vec<_> = indices.iter().take(TOP).collect();
            let k = shown.len().max(1) as f64;
            c = Chart::new(
                &format!("{}: what drives {}", v.name, v.metric),
                &format!("first-order share of the variance (given data, {pct:.0} % interval)"),
                "parameter (largest share on top)",
                (0.0, 1.0),
                (0.0, k),
            );
            c.hide_y_ticks();
            // Colour by what the parameter does to the requirement: a significant
            // monotone trend (Spearman) helps when it moves the metric away from the
            // limit, hurts when towards it; a significant share without a monotone
            // trend is blue, an insignificant one grey.
            let ge = v.comparator == ">=";
            for (i, g) in shown.iter().enumerate() {
                let monotone = g.rho.abs() > *rho_threshold;
                let sig = given_data_significant(g, n_params) || monotone;
                let color = match (sig, monotone, (g.rho > 0.0) == ge) {
                    (false, _, _) => GREY,
                    (true, false, _) => NONMONOTONE,
                    (true, true, true) => HELPS,
                    (true, true, false) => HURTS,
                };
                bar(&mut c, i, k, 0.0, g.first, color);
                let rho = if g.rho.abs() > *rho_threshold {
                    format!(", ρ {:+.2}", g.rho)
                } else {
                    String::new()
                };
                label(
                    &mut c,
                    i,
                    k,
                    &format!("{} {:.3}{rho}", g.name, g.first.value),
                );
            }
            c.legend(&[
                (
                    HELPS,
                    "raising it moves the metric away from the limit".into(),
                ),
                (
                    HURTS,
                    "raising it moves the metric towards the limit".into(),
                ),
                (NONMONOTONE, "significant share, no monotone trend".into()),
                (GREY, "not significant at this N".into()),
            ]);
            caption = format!(
                "{}: first-order share of each dispersed parameter in the variance of each sample's {} \
                 (given-data estimator, {pct:.0} % bootstrap interval; top {} of {n_params}). Green where \
                 raising the parameter helps the requirement, red where it hurts (the sign of a significant \
                 Spearman ρ against the rule's direction). Grey: neither \
                 the margin's ranks differ across the parameter's classes (Kruskal–Wallis) nor Spearman's ρ is \
                 significant, each at {:.0} % with Bonferroni over the {n_params} parameters (|ρ| > {rho_threshold:.3}); \
                 ρ is shown only where significant. Correlated dispersions can share variance, so the shares \
                 need not sum to 1.",
                v.name,
                v.metric,
                shown.len(),
                ALPHA * 100.0
            );
        }
        Sensitivity::Saltelli { indices, rows, .. } => {
            let shown: Vec<_> = indices.iter().take(TOP).collect();
            let k = shown.len().max(1) as f64;
            c = Chart::new(
                &format!("{}: what drives {}", v.name, v.metric),
                &format!("Sobol' index ({pct:.0} % interval)"),
                "parameter (largest total on top)",
                (0.0, 1.0),
                (0.0, k),
            );
            c.hide_y_ticks();
            for (i, g) in shown.iter().enumerate() {
                bar(&mut c, i, k, 0.18, g.first, "#4a8");
                bar(&mut c, i, k, -0.18, g.total, "#48c");
                label(
                    &mut c,
                    i,
                    k,
                    &format!("{} S {:.3} ST {:.3}", g.name, g.first.value, g.total.value),
                );
            }
            c.legend(&[
                ("#4a8", "first order S".into()),
                ("#48c", "total ST".into()),
            ]);
            caption = format!(
                "{}: Sobol' indices of each sample's {} from the Saltelli design ({rows} base rows; \
                 first-order S and total ST with {pct:.0} % bootstrap intervals; top {} of {n_params}).",
                v.name,
                v.metric,
                shown.len()
            );
        }
    }
    (c.finish(&format!("sens-{}", slug(&v.name))), caption)
}

fn drivers_chart(v: &Verdict, d: &FailureDrivers, n_params: usize) -> (String, String) {
    let shown: Vec<_> = d.drivers.iter().take(TOP).collect();
    let k = shown.len().max(1) as f64;
    let mut c = Chart::new(
        &format!("{}: failure drivers", v.name),
        "Kolmogorov–Smirnov distance, failed vs passed samples",
        "parameter (largest distance on top)",
        (0.0, 1.0),
        (0.0, k),
    );
    c.hide_y_ticks();
    for (i, x) in shown.iter().enumerate() {
        let color = if x.distance > d.threshold {
            "#c64"
        } else {
            "#bbb"
        };
        let yc = k - i as f64 - 0.5;
        c.rect(
            (0.0, x.distance),
            (yc - 0.3, yc + 0.3),
            "bar",
            &format!("fill:{color}"),
        );
        label(&mut c, i, k, &format!("{} {:.3}", x.name, x.distance));
    }
    c.vline(
        d.threshold,
        "threshold",
        "stroke:#b00;stroke-dasharray:4 3",
        &format!("{:.0} % significance", ALPHA * 100.0),
    );
    let caption = format!(
        "{}: for each dispersed parameter, the largest gap between its distribution in the {} failed and \
         the {} passed samples (two-sample Kolmogorov–Smirnov D; top {} of {n_params}). Red bars are \
         beyond the dashed threshold D = {:.3}, the critical distance at {:.0} % with Bonferroni over \
         the {n_params} parameters; grey ones are indistinguishable from chance at this N.",
        v.name,
        d.failed,
        d.passed,
        shown.len(),
        d.threshold,
        ALPHA * 100.0
    );
    (c.finish(&format!("drivers-{}", slug(&v.name))), caption)
}
