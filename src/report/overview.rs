//! The top of the page: a summary per requirement (status, worst value with where it
//! happens, the nominal value, links to its figures) and a table of contents of the
//! sections.

use std::fmt::Write;

use super::svg::esc;
use super::{slug, status_class};
use crate::stats::check::Verdict;

/// Gives every `<h2>` of `body` an id (kept where it has one) and returns the body
/// and the (id, title) list for the table of contents.
pub(super) fn anchor_sections(body: &str) -> (String, Vec<(String, String)>) {
    let mut out = String::with_capacity(body.len() + 256);
    let mut toc = Vec::new();
    let mut rest = body;
    while let Some(k) = rest.find("<h2") {
        out.push_str(&rest[..k]);
        let after = &rest[k..];
        let (Some(open_end), Some(close)) = (after.find('>'), after.find("</h2>")) else {
            out.push_str(after);
            return (out, toc);
        };
        let tag = &after[..open_end];
        let title = &after[open_end + 1..close];
        // Titles are plain text here: the first words (before any markup) name it.
        let plain = title.split('<').next().unwrap_or(title).trim().to_string();
        let id = match tag.find("id=\"") {
            Some(i) => tag[i + 4..].split('"').next().unwrap_or("").to_string(),
            None => format!("sec-{}", slug(&plain)),
        };
        let _ = write!(out, "<h2 id=\"{id}\">{title}</h2>");
        toc.push((id, plain));
        rest = &after[close + 5..];
    }
    out.push_str(rest);
    (out, toc)
}

/// The figure ids of a requirement: its histogram, levels, sensitivity and failure
/// drivers, and the margin-against-time charts of its metric (and loop).
fn figures_of<'a>(v: &Verdict, loop_name: Option<&str>, figures: &'a [String]) -> Vec<&'a str> {
    let name = slug(&v.name);
    let own = [
        format!("hist-{name}"),
        format!("levels-{name}"),
        format!("sens-{name}"),
        format!("drivers-{name}"),
        format!("worstcase-{name}"),
    ];
    let metric = format!("-{}", slug(&v.metric));
    let on_loop =
        |f: &str, sep: &str| loop_name.is_none_or(|l| f.contains(&format!("-{}{sep}", slug(l))));
    // A margins requirement (not a mode's or a channel's) also links the Nichols
    // charts of its loop.
    let margins = crate::frequency::metrics::margin_metric(&v.metric).is_some();
    figures
        .iter()
        .filter(|f| {
            own.contains(f)
                || (f.starts_with("time-") && f.ends_with(&metric) && on_loop(f, "-"))
                || (margins && f.starts_with("nichols-") && on_loop(f, ""))
        })
        .map(|f| f.as_str())
        .collect()
}

/// The summary table: one row per requirement.
pub(super) fn summary(
    verdicts: &[Verdict],
    requirements: &[crate::study::definition::Requirement],
    figures: &[String],
) -> String {
    let mut html = String::from(
        "<h2 id=\"summary\">Summary</h2>\n<table id=\"summary-table\"><tr><th class=\"l\">requirement</th>\
         <th class=\"l\">status</th><th class=\"l\">worst value (sample, where)</th><th>nominal</th>\
         <th class=\"l\">figures</th></tr>\n",
    );
    for v in verdicts {
        let r = requirements.iter().find(|r| r.name == v.name);
        let status = match v.status {
            crate::stats::check::Status::Pass => "PASS".to_string(),
            crate::stats::check::Status::Fail if v.subset.is_some() => "FAIL".to_string(),
            crate::stats::check::Status::Fail => {
                format!("FAIL: {} of {} samples violate", v.failures, v.n)
            }
            crate::stats::check::Status::NotDemonstrated => format!(
                "NOT DEMONSTRATED: no violation in N = {}, {} needed",
                v.n, v.n_needed
            ),
        };
        let worst = match &v.extremes.worst {
            Some(w) => {
                let mut at = vec![w.condition.clone()];
                if let Some(l) = &w.loop_name {
                    at.push(format!("{l} loop"));
                }
                if let Some(m) = &w.mode {
                    at.push(format!("mode {m}"));
                }
                if let Some(t) = w.t_s {
                    at.push(format!("t = {t} s"));
                }
                format!(
                    "{} (sample {}, {})",
                    value(w.value),
                    w.sample_id,
                    at.join(", ")
                )
            }
            None => "–".to_string(),
        };
        let nominal = v.extremes.nominal.map_or("–".to_string(), value);
        let loop_name = r.and_then(|r| r.loop_name.as_deref());
        let links = figures_of(v, loop_name, figures)
            .iter()
            .map(|f| format!("<a href=\"#{}\">{}</a>", esc(f), esc(f)))
            .collect::<Vec<_>>()
            .join(" ");
        let _ = writeln!(
            html,
            "<tr><td class=\"l\">{}<br/><small>{} {} {}</small></td><td class=\"l {}\">{}</td>\
             <td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            esc(&v.name),
            esc(&v.metric),
            esc(&v.comparator),
            v.limit,
            status_class(v.status),
            esc(&status),
            esc(&worst),
            nominal,
            links
        );
    }
    html.push_str("</table>\n");
    html
}

/// A value with four decimals, or three significant digits when that would hide it.
fn value(x: f64) -> String {
    if x != 0.0 && (x.abs() < 1e-2 || x.abs() >= 1e6) {
        format!("{x:.3e}")
    } else {
        format!("{x:.4}")
    }
}

/// The table of contents.
pub(super) fn contents(toc: &[(String, String)]) -> String {
    let mut html = String::from("<nav id=\"contents\"><b>Contents</b><ol>\n");
    for (id, title) in toc {
        let _ = writeln!(html, "<li><a href=\"#{}\">{}</a></li>", esc(id), title);
    }
    html.push_str("</ol></nav>\n");
    html
}
