//! Time-history envelopes in the report: per condition and channel the dispersed
//! samples' bands from the envelopes table, the mean, the nominal history and the
//! channel's requirement limits.

use std::collections::BTreeMap;

use super::svg::{self, Chart};
use super::{slug, ReportError};
use crate::dataset::integrity::Dataset;
use crate::stats::check::{col_f64, col_str, col_u64};
use crate::study::definition::Requirement;

pub(super) struct Envelope {
    unit: String,
    pub(super) t: Vec<f64>,
    pub(super) cols: BTreeMap<String, Vec<f64>>,
    /// Most samples at any output time.
    count: u64,
}

pub(super) fn read_envelopes(
    dataset: &Dataset,
) -> Result<BTreeMap<(String, String), Envelope>, ReportError> {
    let p = crate::dataset::layout::envelopes_file(&dataset.dir);
    let mut out: BTreeMap<(String, String), Envelope> = BTreeMap::new();
    if !p.exists() {
        return Ok(out);
    }
    let names = super::svg::BAND_COLUMNS;
    for b in crate::dataset::table::read_file(&p)? {
        let cond = col_str(&b, "condition")?;
        let chan = col_str(&b, "channel")?;
        let unit = col_str(&b, "unit")?;
        let t = col_f64(&b, "t")?;
        let count = col_u64(&b, "count")?;
        let cols: Vec<Vec<Option<f64>>> = names
            .iter()
            .map(|n| col_f64(&b, n))
            .collect::<Result<_, _>>()?;
        for i in 0..cond.len() {
            let e = out
                .entry((cond[i].clone(), chan[i].clone()))
                .or_insert_with(|| Envelope {
                    unit: unit[i].clone(),
                    t: Vec::new(),
                    cols: BTreeMap::new(),
                    count: 0,
                });
            e.count = e.count.max(count[i]);
            e.t.push(t[i].unwrap_or(f64::NAN));
            for (n, c) in names.iter().zip(&cols) {
                e.cols
                    .entry(n.to_string())
                    .or_default()
                    .push(c[i].unwrap_or(f64::NAN));
            }
        }
    }
    Ok(out)
}

/// The nominal sample's time history per (condition, channel), if stored.
pub(super) fn nominal_histories(
    dataset: &Dataset,
) -> BTreeMap<(String, String), (Vec<f64>, Vec<f64>)> {
    let mut out = BTreeMap::new();
    let Some(first) = dataset.part_files("time_histories").into_iter().next() else {
        return out;
    };
    let Ok(parts) = crate::dataset::table::read_file(&first) else {
        return out;
    };
    for b in parts.iter().take(1) {
        let (Ok(ids), Ok(cond), Ok(t)) = (
            col_u64(b, "sample_id"),
            col_str(b, "condition"),
            col_f64(b, "t"),
        ) else {
            continue;
        };
        for f in b.schema().fields() {
            let name = f.name();
            if ["sample_id", "condition", "t"].contains(&name.as_str()) {
                continue;
            }
            let Ok(v) = col_f64(b, name) else { continue };
            for i in 0..ids.len() {
                if ids[i] == 0 {
                    let e: &mut (Vec<f64>, Vec<f64>) =
                        out.entry((cond[i].clone(), name.clone())).or_default();
                    e.0.push(t[i].unwrap_or(f64::NAN));
                    e.1.push(v[i].unwrap_or(f64::NAN));
                }
            }
        }
    }
    out
}

/// `offset_s`: the flight time at t = 0 for a simulation over a flight (the charts
/// are drawn against flight time), else None.
pub(super) fn envelope_chart(
    (cond, chan): (&str, &str),
    e: &Envelope,
    nominal: Option<&(Vec<f64>, Vec<f64>)>,
    offset_s: Option<f64>,
    requirements: &[Requirement],
) -> (String, String) {
    // The channel's requirements: their limits drawn over their time ranges (±limit
    // for a max_abs statistic).
    let reqs: Vec<&Requirement> = requirements
        .iter()
        .filter(|r| r.channel.as_deref() == Some(chan))
        .filter(|r| r.condition.as_deref().is_none_or(|c| c == cond))
        .collect();
    let limits: Vec<f64> = reqs
        .iter()
        .flat_map(|r| {
            if r.metric == "max_abs" {
                vec![r.limit, -r.limit]
            } else {
                vec![r.limit]
            }
        })
        .collect();
    let shift = |t: &[f64]| -> Vec<f64> { t.iter().map(|x| x + offset_s.unwrap_or(0.0)).collect() };
    let et = shift(&e.t);
    let nominal = nominal.map(|(t, v)| (shift(t), v.clone()));
    let nominal = nominal.as_ref();
    let x_label = if offset_s.is_some() {
        "flight time (s)"
    } else {
        "time (s)"
    };
    let fin = |v: &Vec<f64>| {
        v.iter()
            .cloned()
            .filter(|x| x.is_finite())
            .collect::<Vec<_>>()
    };
    let lo = fin(&e.cols["min"])
        .into_iter()
        .chain(limits.iter().copied())
        .fold(f64::INFINITY, f64::min);
    let hi = fin(&e.cols["max"])
        .into_iter()
        .chain(limits.iter().copied())
        .fold(f64::NEG_INFINITY, f64::max);
    let pad = 0.05 * (hi - lo).abs().max(1e-12);
    let t0 = et.first().copied().unwrap_or(0.0);
    let t1 = et.last().copied().unwrap_or(1.0);
    let unit = if e.unit.is_empty() {
        String::new()
    } else {
        format!(" ({})", e.unit)
    };
    let mut c = Chart::new(
        &format!("{chan} at {cond}"),
        x_label,
        &format!("{chan}{unit}"),
        (t0, t1),
        (lo - pad, hi + pad),
    );
    c.band(
        &et,
        &e.cols["min"],
        &e.cols["max"],
        "band-minmax",
        "#dde6f3",
    );
    let (minmax, sigma3) = svg::percentile_bands(e.count);
    let mut legend = vec![("#dde6f3", minmax)];
    if let Some(text) = sigma3 {
        c.band(
            &et,
            &e.cols["p0_135"],
            &e.cols["p99_865"],
            "band-3sigma",
            "#9db4d8",
        );
        legend.push(("#9db4d8", text));
    }
    c.line(
        &et,
        &e.cols["mean"],
        "curve mean",
        "stroke:rgb(17,34,68);stroke-width:1.2",
    );
    legend.push(("rgb(17,34,68)", "mean".to_string()));
    if let Some((t, v)) = nominal {
        c.line(
            t,
            v,
            "curve nominal",
            "stroke:#c00;stroke-width:1;stroke-dasharray:4,2",
        );
        legend.push(("#c00", "nominal (sample 0)".into()));
    }
    for r in &reqs {
        let (a, b) = r
            .t_range_s
            .map_or((t0, t1), |[a, b]| (a.max(t0), b.min(t1)));
        let ys = if r.metric == "max_abs" {
            vec![r.limit, -r.limit]
        } else {
            vec![r.limit]
        };
        for y in ys {
            c.line(&[a, b], &[y, y], "limit", "stroke:#f44;stroke-width:2");
        }
    }
    if !reqs.is_empty() {
        legend.push(("#f44", "requirement limit".into()));
    }
    c.legend(&legend);
    let caption = format!(
        "{chan} at {cond}: envelope over the dispersed samples at every output time \
         (exact order statistics, as `flexmc summary`), mean{}{}.",
        if nominal.is_some() {
            " and the nominal history"
        } else {
            ""
        },
        reqs.iter()
            .map(|r| format!(
                "; the limit of '{}' ({} {} {}) over {}",
                r.name,
                r.metric,
                r.comparator,
                r.limit,
                r.t_range_s
                    .map_or("the whole run".to_string(), |[a, b]| format!("{a}–{b} s"))
            ))
            .collect::<String>()
    );
    (
        c.finish(&format!("env-{}-{}", slug(cond), slug(chan))),
        caption,
    )
}
