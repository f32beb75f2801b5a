//! A subset-simulation dataset's page section: the estimate, a table of its levels,
//! and each level's values of the requirement's metric with the thresholds the levels
//! were conditioned on — how the chains walked into the failure domain.

use std::fmt::Write;

use super::svg::{esc, Chart};
use super::{figure, slug, ReportSummary};
use crate::stats::check::Verdict;

/// Points drawn per level (every k-th state, in id order).
const DRAWN: usize = 250;

/// The section of verdict `v` (one with a subset estimate).
pub(super) fn section(html: &mut String, summary: &mut ReportSummary, v: &Verdict) {
    let Some(s) = &v.subset else { return };
    let _ = writeln!(
        html,
        "<h2>Subset simulation</h2>\n<p>P(fail) of <b>{}</b> ({} {} {}): {}{:.4e}, coefficient of variation {:.3}, \
         90 % interval [{:.3e}, {:.3e}], from {} levels of {} points (level 0 independent draws, each later level \
         Markov chains conditioned on the previous level's threshold). The acceptance row judges the one-sided \
         bound at the requirement's confidence; the distributions and indices below it are of level 0 only.</p>",
        esc(&v.name),
        esc(&v.metric),
        esc(&v.comparator),
        v.limit,
        if s.reached { "" } else { "below " },
        s.probability,
        s.cov,
        s.interval.0,
        s.interval.1,
        s.levels.len(),
        s.per_level
    );
    html.push_str(
        "<table id=\"levels\"><tr><th>level</th><th>given slack ≤</th><th>next slack ≤</th>\
         <th>P(level)</th><th>CoV</th><th>chain steps that moved</th></tr>\n",
    );
    for (i, l) in s.levels.iter().enumerate() {
        let _ = writeln!(
            html,
            "<tr><td>{i}</td><td>{:.6}</td><td>{:.6}</td><td>{:.4e}</td><td>{:.3}</td><td>{:.3}</td></tr>",
            l.conditioned_on,
            l.threshold,
            l.probability,
            l.cov2.sqrt(),
            l.acceptance
        );
    }
    html.push_str("</table>\n");
    let (svg, cap) = chart(v);
    figure(
        html,
        summary,
        &format!("levels-{}", slug(&v.name)),
        svg,
        &cap,
    );
}

/// The metric's value of each level's points against the level, the thresholds as
/// segments, the limit as a line; failing points red.
fn chart(v: &Verdict) -> (String, String) {
    let Some(s) = &v.subset else {
        return (String::new(), String::new());
    };
    let n = s.per_level;
    let levels = s.levels.len();
    let ge = v.comparator == ">=";
    // A slack threshold in the metric's unit.
    let value_at = |slack: f64| if ge { v.limit + slack } else { v.limit - slack };
    let values: Vec<(u64, f64)> = v
        .samples
        .iter()
        .copied()
        .filter(|(id, x)| *id > 0 && *id <= n * levels as u64 && x.is_finite())
        .collect();
    let (mut lo, mut hi) = values
        .iter()
        .fold((v.limit, v.limit), |(a, b), x| (a.min(x.1), b.max(x.1)));
    let pad = 0.05 * (hi - lo).max(1e-9);
    lo -= pad;
    hi += pad;
    let mut c = Chart::new(
        &format!("{}: {} by level", v.name, v.metric),
        "level",
        &v.metric,
        (-0.5, levels as f64 - 0.5),
        (lo, hi),
    );
    let (dx, dy) = (0.006 * levels as f64, 0.004 * (hi - lo));
    let step = (n as usize).div_ceil(DRAWN).max(1);
    for (id, x) in &values {
        let j = ((id - 1) % n) as usize;
        if !j.is_multiple_of(step) {
            continue;
        }
        let l = ((id - 1) / n) as f64;
        let px = l - 0.35 + 0.7 * j as f64 / n as f64;
        let fails = if ge { *x < v.limit } else { *x > v.limit };
        let color = if fails { "#c00" } else { "#7a9cc6" };
        c.rect(
            (px - dx, px + dx),
            (x - dy, x + dy),
            "point",
            &format!("fill:{color}"),
        );
    }
    for (i, l) in s.levels.iter().enumerate() {
        if l.conditioned_on.is_finite() {
            let y = value_at(l.conditioned_on);
            c.line(
                &[i as f64 - 0.45, i as f64 + 0.45],
                &[y, y],
                "threshold",
                "stroke:#222;stroke-width:1.5;stroke-dasharray:4,2",
            );
        }
    }
    c.line(
        &[-0.5, levels as f64 - 0.5],
        &[v.limit, v.limit],
        "limit",
        "stroke:#c00;stroke-width:2",
    );
    c.legend(&[
        ("#c00", format!("limit {} (fails: red)", v.limit)),
        ("#222", "level's threshold".to_string()),
    ]);
    let caption = format!(
        "{}: each level's points ({} per level, every {}-th drawn) by their {}; level l's chains \
         sample the vehicles whose slack is below the dashed threshold (level l − 1's p0-quantile), \
         so the levels walk into the failure domain past the limit.",
        v.name, n, step, v.metric
    );
    (c.finish(&format!("levels-{}", slug(&v.name))), caption)
}
