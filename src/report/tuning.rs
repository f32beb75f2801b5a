//! The report's tuning section: what `flexmc tune` did, read from its history table
//! (`history.parquet`: one row per evaluation with the parameter values, the smallest
//! slack, the violation of the hard constraints and the constraint that set the
//! score), and with a baseline dataset the requirements before and after.

use std::fmt::Write;
use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, UInt64Type};

use super::svg::{esc, Chart};
use super::{figure, ReportError, ReportSummary};
use crate::stats::check::Verdict;

/// The history's columns: parameters (name, values), score per evaluation, binding.
struct History {
    params: Vec<(String, Vec<f64>)>,
    min_slack: Vec<f64>,
    violation: Vec<f64>,
    binding: Vec<String>,
    meta: std::collections::BTreeMap<String, String>,
}

fn read_history(path: &Path) -> Result<History, ReportError> {
    let shown = path.display().to_string();
    let bad = |m: String| {
        ReportError::Output(crate::dataset::table::OutputError::Parquet {
            path: shown.clone(),
            message: m,
        })
    };
    let batches = crate::dataset::table::read_file(path)?;
    let meta = crate::dataset::integrity::footer(path)
        .map(|(_, kv)| kv)
        .unwrap_or_default();
    let first = batches
        .first()
        .ok_or_else(|| bad("an empty history (no evaluation)".into()))?;
    let schema = first.schema();
    let mut h = History {
        params: Vec::new(),
        min_slack: Vec::new(),
        violation: Vec::new(),
        binding: Vec::new(),
        meta,
    };
    // The parameters are the columns between `start` and `min_slack`.
    for f in schema.fields() {
        match f.name().as_str() {
            "evaluation" | "start" => {}
            "min_slack" => break,
            name => h.params.push((name.to_string(), Vec::new())),
        }
    }
    for b in &batches {
        let f64s = |name: &str| -> Result<Vec<f64>, ReportError> {
            let c = b
                .column_by_name(name)
                .and_then(|c| c.as_primitive_opt::<Float64Type>().cloned())
                .ok_or_else(|| {
                    bad(format!(
                        "no Float64 column '{name}': not a flexmc tune history"
                    ))
                })?;
            Ok(c.iter().map(|x| x.unwrap_or(f64::NAN)).collect())
        };
        b.column_by_name("evaluation")
            .and_then(|c| c.as_primitive_opt::<UInt64Type>().cloned())
            .ok_or_else(|| bad("no evaluation column: not a flexmc tune history".into()))?;
        h.min_slack.extend(f64s("min_slack")?);
        h.violation.extend(f64s("violation")?);
        for (name, vals) in &mut h.params {
            vals.extend(f64s(name)?);
        }
        let c = b
            .column_by_name("binding")
            .and_then(|c| c.as_string_opt::<i32>().cloned())
            .ok_or_else(|| bad("no binding column: not a flexmc tune history".into()))?;
        h.binding
            .extend(c.iter().map(|s| s.unwrap_or("").to_string()));
    }
    Ok(h)
}

/// The tuning section: the search's progress, the parameters before and after, and
/// (with the baseline's verdicts) each requirement's failures before and after.
pub(super) fn section(
    html: &mut String,
    summary: &mut ReportSummary,
    history: &Path,
    baseline: Option<&[Verdict]>,
    verdicts: &[Verdict],
) -> Result<(), ReportError> {
    let h = read_history(history)?;
    let n = h.min_slack.len();
    // Lexicographic score: hard violation first, then the smallest slack.
    let key = |i: usize| (h.violation[i], h.min_slack[i]);
    let best = (0..n)
        .max_by(|&a, &b| {
            key(a)
                .partial_cmp(&key(b))
                .unwrap_or(std::cmp::Ordering::Less)
        })
        .unwrap_or(0);
    html.push_str("<h2 id=\"tuning\">Tuning</h2>\n");
    let _ = writeln!(
        html,
        "<p>History <code>{}</code> (tuning file <code>{}</code>, design seed {}, {} design samples): {n} evaluations; the best is evaluation {best}, its smallest slack {:+.4} (violation {:.4}) set by <b>{}</b>.</p>",
        esc(&history.display().to_string()),
        esc(h.meta.get("tuning_file").map_or("?", String::as_str)),
        esc(h.meta.get("design_seed").map_or("?", String::as_str)),
        esc(h.meta.get("design_samples").map_or("?", String::as_str)),
        h.min_slack[best],
        h.violation[best],
        esc(&h.binding[best])
    );
    html.push_str("<table id=\"tuning-parameters\"><tr><th class=\"l\">parameter</th><th>initial</th><th>tuned</th></tr>\n");
    for (name, v) in &h.params {
        let _ = writeln!(
            html,
            "<tr><td class=\"l\">{}</td><td>{:.6}</td><td>{:.6}</td></tr>",
            esc(name),
            v[0],
            v[best]
        );
    }
    html.push_str("</table>\n");
    // Progress: each evaluation's score (the violation while a hard constraint is
    // broken, else the smallest slack) and the best so far.
    let score: Vec<f64> = (0..n)
        .map(|i| {
            if h.violation[i] < 0.0 {
                h.violation[i]
            } else {
                h.min_slack[i]
            }
        })
        .collect();
    let mut best_so_far = Vec::with_capacity(n);
    let mut run = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for i in 0..n {
        if key(i) > run {
            run = key(i);
        }
        best_so_far.push(if run.0 < 0.0 { run.0 } else { run.1 });
    }
    let xs: Vec<f64> = (0..n).map(|i| i as f64).collect();
    let finite = score.iter().chain(&best_so_far).filter(|v| v.is_finite());
    let lo = finite.clone().fold(0.0_f64, |a, v| a.min(*v));
    let hi = finite.fold(0.0_f64, |a, v| a.max(*v));
    let mut c = Chart::new(
        "Tuning progress",
        "evaluation",
        "score (slack, or violation < 0)",
        (0.0, (n.max(2) - 1) as f64),
        (lo, hi),
    );
    c.line(
        &xs,
        &vec![0.0; n],
        "zero",
        "stroke:rgb(120,120,120);stroke-dasharray:4 3;fill:none",
    );
    c.line(
        &xs,
        &score,
        "each",
        "stroke:rgb(160,160,220);stroke-width:1;fill:none",
    );
    c.line(
        &xs,
        &best_so_far,
        "best",
        "stroke:rgb(0,70,170);stroke-width:2;fill:none",
    );
    c.legend(&[
        ("rgb(160,160,220)", "each evaluation".into()),
        ("rgb(0,70,170)", "best so far".into()),
    ]);
    figure(
        html,
        summary,
        "tuning-progress",
        c.finish("tuning-progress"),
        "The max–min search: the smallest normalized slack over the design set (below zero: the most violated hard constraint) at each evaluation, and the best so far.",
    );
    if let Some(base) = baseline {
        html.push_str("<table id=\"tuning-before-after\"><tr><th class=\"l\">requirement</th><th>baseline failures</th><th>baseline</th><th>tuned failures</th><th>tuned</th></tr>\n");
        for v in verdicts {
            let b = base.iter().find(|b| b.name == v.name);
            let cell = |x: Option<&Verdict>| match x {
                Some(x) => format!(
                    "<td>{}/{}</td><td class=\"{}\">{}</td>",
                    x.failures,
                    x.n,
                    super::status_class(x.status),
                    x.status
                ),
                None => "<td>–</td><td>–</td>".into(),
            };
            let _ = writeln!(
                html,
                "<tr><td class=\"l\">{}</td>{}{}</tr>",
                esc(&v.name),
                cell(b),
                cell(Some(v))
            );
        }
        html.push_str("</table>\n");
    }
    Ok(())
}
