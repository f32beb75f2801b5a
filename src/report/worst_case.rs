//! The report's worst-case section: a `flexmc worst-case --json` search of the same
//! study — the worst value within the radius, where it happens and whether a fresh
//! evaluation reproduces it, the FORM design point (β, Φ(−β)), and each dispersed
//! parameter at both points (σ coordinates charted, physical values tabled).

use std::fmt::Write;
use std::path::PathBuf;

use super::svg::{esc, Chart};
use super::{figure, slug, ReportError, ReportSummary};
use crate::reliability::record::{CoordinateRecord, WorstCaseRecord};
use crate::schema::describe::describe;

/// Parameters charted per search (largest |σ| at the worst point first).
const TOP: usize = 12;
/// Bar colours: towards the worst case / the design point.
const WORST: &str = "rgb(210,90,40)";
const DESIGN: &str = "rgb(70,130,200)";

fn opt(x: Option<f64>) -> String {
    x.map_or("–".into(), super::worst::num)
}

/// Reads the records and refuses one of another study than the dataset's.
pub(super) fn read(
    paths: &[PathBuf],
    study_hash: &str,
) -> Result<Vec<(PathBuf, WorstCaseRecord)>, ReportError> {
    paths
        .iter()
        .map(|p| {
            let r = WorstCaseRecord::read(p)?;
            if r.study_hash != study_hash {
                return Err(ReportError::OtherStudy {
                    file: p.display().to_string(),
                    study: r.study.clone(),
                });
            }
            Ok((p.clone(), r))
        })
        .collect()
}

/// The section, one subsection per search.
pub(super) fn section(
    html: &mut String,
    summary: &mut ReportSummary,
    records: &[(PathBuf, WorstCaseRecord)],
) {
    if records.is_empty() {
        return;
    }
    html.push_str(
        "<h2>Worst case and design point</h2>\n<p>Searches of the study's own dispersion \
         space (<code>flexmc worst-case</code>), in the standard-normal coordinates ξ of its \
         sampler (correlations and marginals applied as in the run, every distribution's bounds \
         honoured): the worst value of a requirement's metric within a ball of radius R σ, and \
         the FORM design point, the failure point nearest the nominal (reliability index β = \
         ‖ξ*‖, first-order P(fail) ≈ Φ(−β)).</p>\n",
    );
    for (path, r) in records {
        subsection(html, summary, path, r);
    }
}

fn subsection(
    html: &mut String,
    summary: &mut ReportSummary,
    path: &std::path::Path,
    r: &WorstCaseRecord,
) {
    let id = format!("worstcase-{}", slug(&r.requirement));
    let mut at = Vec::new();
    if let Some(c) = &r.worst_condition {
        at.push(c.clone());
    }
    if let Some(t) = r.worst_t_s {
        at.push(format!("t = {t} s"));
    }
    let verdict = match r.worst_slack {
        Some(s) if s < 0.0 => "the requirement fails there",
        Some(_) => "the requirement holds everywhere in the ball",
        None => "the metric is undefined there",
    };
    let converged = r.converged.iter().filter(|c| **c).count();
    let _ = writeln!(
        html,
        "<h3 id=\"{id}-text\">{req}: <code>{crit}</code> within {rad}σ</h3>\n<p>From <code>{file}</code>: \
         nominal value {nom}; worst value <b>{worst}</b>{at} (slack {slack}: {verdict}), ‖ξ‖ = {norm:.3}σ \
         ({where_}); re-evaluated at the recorded draws by a fresh evaluator: {verified}. {n} starts \
         (the nominal first), {converged} converged; best slack per start: {starts}; {evals} evaluations \
         in all.</p>",
        req = esc(&r.requirement),
        crit = esc(&r.criterion),
        rad = r.radius,
        file = esc(&path.display().to_string()),
        nom = opt(r.nominal_value),
        worst = opt(r.worst_value),
        at = if at.is_empty() {
            String::new()
        } else {
            format!(" at {}", esc(&at.join(", ")))
        },
        slack = r.worst_slack.map_or("–".into(), |s| format!("{s:+.4}")),
        norm = r.worst_norm,
        where_ = if r.on_radius {
            "on the radius: a larger ball reaches worse"
        } else {
            "inside the radius: a local worst"
        },
        verified = opt(r.verified_value),
        n = r.per_start.len(),
        starts = r
            .per_start
            .iter()
            .zip(&r.converged)
            .map(|(v, c)| format!(
                "{}{}",
                v.map_or("–".into(), |v| format!("{v:+.3}")),
                if *c { "" } else { "*" }
            ))
            .collect::<Vec<_>>()
            .join(" "),
        evals = r.evaluations,
    );
    if converged < r.converged.len() {
        html.push_str(
            "<p class=\"notdem\">* used up its evaluations before converging (raise \
             <code>--evaluations</code>).</p>\n",
        );
    }
    match &r.design {
        Some(d) => {
            let _ = writeln!(
                html,
                "<p>FORM design point: β = <b>{:.4}</b>, P(fail) ≈ Φ(−β) = <b>{:.3e}</b> (limit state there \
                 {}; {} evaluations){}.</p>",
                d.beta,
                d.pf,
                d.value.map_or("–".into(), |v| format!("{v:+.2e}")),
                d.evaluations,
                if d.converged {
                    ""
                } else {
                    "; <span class=\"notdem\">not converged: β is an upper bound</span>"
                }
            );
        }
        None => html.push_str(
            "<p>FORM design point: no failure point within 8σ of every parameter (P(fail) below \
             Φ(−8) ≈ 6e-16 to first order).</p>\n",
        ),
    }
    let (svg, cap) = chart(r, &id);
    figure(html, summary, &id, svg, &cap);
    table(html, r, &id);
}

/// Parameters by |σ| at the worst point, largest first.
fn order(r: &WorstCaseRecord) -> Vec<usize> {
    let mut k: Vec<usize> = (0..r.coordinates.len()).collect();
    k.sort_by(|&a, &b| {
        r.coordinates[b]
            .sigma
            .abs()
            .total_cmp(&r.coordinates[a].sigma.abs())
            .then(a.cmp(&b))
    });
    k
}

fn design_coordinate<'a>(r: &'a WorstCaseRecord, name: &str) -> Option<&'a CoordinateRecord> {
    r.design
        .as_ref()
        .and_then(|d| d.coordinates.iter().find(|c| c.name == name))
}

fn chart(r: &WorstCaseRecord, id: &str) -> (String, String) {
    let shown: Vec<usize> = order(r).into_iter().take(TOP).collect();
    let k = shown.len().max(1) as f64;
    let mut extent = r.radius;
    for &i in &shown {
        let c = &r.coordinates[i];
        extent = extent.max(c.sigma.abs());
        if let Some(d) = design_coordinate(r, &c.name) {
            extent = extent.max(d.sigma.abs());
        }
    }
    let extent = (extent * 1.1).max(0.5);
    let mut c = Chart::new(
        &format!("{}: where the worst case lies", r.requirement),
        "ξ, σ of the parameter's own distribution",
        "parameter (largest |ξ| at the worst point on top)",
        (-extent, extent),
        (0.0, k),
    );
    c.hide_y_ticks();
    for (row, &i) in shown.iter().enumerate() {
        let p = &r.coordinates[i];
        let yc = k - row as f64 - 0.5;
        c.rect(
            (p.sigma.min(0.0), p.sigma.max(0.0)),
            (yc + 0.02, yc + 0.32),
            "bar",
            &format!("fill:{WORST}"),
        );
        if let Some(d) = design_coordinate(r, &p.name) {
            c.rect(
                (d.sigma.min(0.0), d.sigma.max(0.0)),
                (yc - 0.32, yc - 0.02),
                "bar",
                &format!("fill:{DESIGN}"),
            );
        }
        let y = c.py(yc) + 4.0;
        // The name on the side where the bars reach less far.
        let d = design_coordinate(r, &p.name).map_or(0.0, |d| d.sigma);
        let right = p.sigma.max(d).max(0.0);
        let left = -p.sigma.min(d).min(0.0);
        let (x, anchor) = if right >= left {
            (c.px(-extent) + 4.0, "start")
        } else {
            (c.px(extent) - 4.0, "end")
        };
        let _ = writeln!(
            c.body,
            r#"<text class="category" x="{x:.1}" y="{y:.1}" font-size="11" text-anchor="{anchor}">{}</text>"#,
            esc(&p.name)
        );
    }
    // The nominal, ξ = 0 (named in the caption: a label would sit on the top bar).
    c.vline(0.0, "nominal", "stroke:#222", "");
    let mut legend = vec![(WORST, format!("worst point within {}σ", r.radius))];
    if r.design.is_some() {
        legend.push((DESIGN, "FORM design point".into()));
    }
    c.legend(&legend);
    let caption = format!(
        "{}: each dispersed parameter's coordinate ξ (σ of its own distribution; 0 is the median \
         draw; the vertical line is the nominal, ξ = 0) at the worst point within {}σ{} (top {} of {} by \
         |ξ| at the worst point). The bars show which way each parameter moves to make {} worst; the table gives the physical values.",
        r.requirement,
        r.radius,
        if r.design.is_some() {
            " and at the FORM design point"
        } else {
            ""
        },
        shown.len(),
        r.coordinates.len(),
        r.criterion.split(' ').next().unwrap_or(""),
    );
    (c.finish(id), caption)
}

fn table(html: &mut String, r: &WorstCaseRecord, id: &str) {
    let design = r.design.is_some();
    let _ = write!(
        html,
        "<table id=\"{id}-table\"><tr><th class=\"l\">parameter</th><th class=\"l\">column</th>\
         <th>worst ξ (σ)</th><th>worst value</th>"
    );
    if design {
        html.push_str("<th>design ξ (σ)</th><th>design value</th><th>α</th>");
    }
    html.push_str("</tr>\n");
    for i in order(r) {
        let p = &r.coordinates[i];
        let _ = write!(
            html,
            "<tr><td class=\"l\">{}</td><td class=\"l\"><code>{}</code></td><td>{:+.3}</td><td>{}</td>",
            esc(&describe(&p.name)),
            esc(&p.name),
            p.sigma,
            opt(p.value)
        );
        if let Some(d) = &r.design {
            match d.coordinates.iter().position(|c| c.name == p.name) {
                Some(j) => {
                    let _ = write!(
                        html,
                        "<td>{:+.3}</td><td>{}</td><td>{:+.3}</td>",
                        d.coordinates[j].sigma,
                        opt(d.coordinates[j].value),
                        d.alpha[j]
                    );
                }
                None => html.push_str("<td>–</td><td>–</td><td>–</td>"),
            }
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n");
}
