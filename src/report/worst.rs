//! The worst samples and the dispersions: each requirement's worst sample with every
//! dispersed parameter's value (physical and in σ units of its own distribution,
//! readable names), and the study's dispersion table.

use std::fmt::Write;

use super::svg::esc;
use super::ReportError;
use crate::dataset::integrity::Dataset;
use crate::schema::describe::describe;
use crate::stats::check::Verdict;
use crate::study::definition::StudyFile;

/// A number for a table cell: four significant digits.
pub(super) fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = 3 - x.abs().log10().floor() as i32;
    if (-2..=8).contains(&digits) {
        format!("{:.*}", digits.max(0) as usize, x)
    } else {
        format!("{x:.3e}")
    }
}

/// The section: nothing without requirements that have a worst sample.
pub(super) fn section(
    html: &mut String,
    dataset: &Dataset,
    study_path: Option<&std::path::Path>,
    study: &StudyFile,
    verdicts: &[Verdict],
) -> Result<(), ReportError> {
    // (sample, the requirements it is the worst of), in requirement order.
    let mut worst: Vec<(u64, Vec<String>)> = Vec::new();
    for v in verdicts {
        let Some(w) = super::worst_of(v) else {
            continue;
        };
        match worst.iter_mut().find(|x| x.0 == w.sample_id) {
            Some(x) => x.1.push(v.name.clone()),
            None => worst.push((w.sample_id, vec![v.name.clone()])),
        }
    }
    let params = crate::stats::check::parameters(dataset)?;
    let nominal = nominal_row(dataset)?;
    if !worst.is_empty() && !params.is_empty() {
        let ids: Vec<u64> = worst.iter().map(|w| w.0).collect();
        let (columns, sigmas) = crate::dataset::run::sigma_units(dataset, study_path, &ids)?;
        html.push_str(
            "<h2>Worst samples</h2>\n<p>Each requirement's worst sample with every dispersed \
             parameter's value and, in brackets, its draw in σ units of the parameter's own \
             distribution (Φ⁻¹ of the draw's probability; 0 is the median draw).</p>\n\
             <table id=\"worst-samples\"><tr><th class=\"l\">parameter</th><th class=\"l\">column</th><th>nominal</th>",
        );
        for (id, names) in &worst {
            let _ = write!(
                html,
                "<th>sample {id}<br/><small>worst {}</small></th>",
                esc(&names.join(", "))
            );
        }
        html.push_str("</tr>\n");
        for (name, values) in &params {
            let k = columns.iter().position(|c| c == name);
            let _ = write!(
                html,
                "<tr><td class=\"l\">{}</td><td class=\"l\"><code>{}</code></td><td>{}</td>",
                esc(&describe(name)),
                esc(name),
                nominal.get(name).map_or("–".into(), |x| num(*x))
            );
            for (id, _) in &worst {
                let z = k.and_then(|k| sigmas.get(id).map(|s| s[k]));
                let _ = write!(
                    html,
                    "<td>{}{}</td>",
                    values.get(id).map_or("–".into(), |x| num(*x)),
                    z.map_or(String::new(), |z| format!(" ({z:+.2}σ)"))
                );
            }
            html.push_str("</tr>\n");
        }
        html.push_str("</table>\n");
    }
    dispersion_table(html, study);
    Ok(())
}

/// The nominal sample's (id 0) recorded value of every numeric samples column.
fn nominal_row(dataset: &Dataset) -> Result<std::collections::BTreeMap<String, f64>, ReportError> {
    use arrow_array::{Array, Float64Array, UInt64Array};
    let mut out = std::collections::BTreeMap::new();
    let batches = dataset
        .read_table("samples")
        .map_err(crate::stats::check::CheckError::from)?;
    for b in batches {
        let Some(ids) = b
            .column_by_name("sample_id")
            .and_then(|c| c.as_any().downcast_ref::<UInt64Array>().cloned())
        else {
            continue;
        };
        let Some(i) = (0..ids.len()).find(|&i| ids.value(i) == 0) else {
            continue;
        };
        for (f, c) in b.schema().fields().iter().zip(b.columns()) {
            if let Some(a) = c.as_any().downcast_ref::<Float64Array>() {
                if !a.is_null(i) {
                    out.insert(f.name().clone(), a.value(i));
                }
            }
        }
        break;
    }
    Ok(out)
}

/// The study's dispersions as written: target (in words too), distribution, how it is
/// applied, its parameters and group.
fn dispersion_table(html: &mut String, study: &StudyFile) {
    if study.dispersions.is_empty() {
        return;
    }
    html.push_str(
        "<h2>Dispersions</h2>\n<table id=\"dispersions\"><tr><th class=\"l\">target</th>\
         <th class=\"l\">parameter</th><th class=\"l\">distribution</th><th class=\"l\">applied</th>\
         <th class=\"l\">settings</th></tr>\n",
    );
    for d in &study.dispersions {
        let v = serde_json::to_value(d).unwrap_or_default();
        let text = |k: &str| {
            v.get(k)
                .map(|x| x.as_str().map_or(x.to_string(), str::to_string))
                .unwrap_or_default()
        };
        let settings: Vec<String> = v
            .as_object()
            .into_iter()
            .flatten()
            .filter(|(k, x)| {
                !["target", "dist", "apply"].contains(&k.as_str())
                    && !x.is_null()
                    && x.as_array().is_none_or(|a| !a.is_empty())
            })
            .map(|(k, x)| format!("{k} = {x}"))
            .collect();
        let _ = writeln!(
            html,
            "<tr><td class=\"l\"><code>{}</code></td><td class=\"l\">{}</td><td class=\"l\">{}</td>\
             <td class=\"l\">{}</td><td class=\"l\">{}</td></tr>",
            esc(&d.target),
            esc(&describe(&d.target)),
            esc(&text("dist")),
            esc(&text("apply")),
            esc(&settings.join(", "))
        );
    }
    html.push_str("</table>\n");
}
