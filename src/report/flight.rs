//! Margins against flight time: per flight condition, loop and metric, the
//! dispersed samples' min–max and 0.135–99.865 % bands from `margins_envelopes`, the
//! nominal line, the worst samples' lines and every requirement's limit over its
//! flight phase. The margins part files are streamed one at a time (memory grows with
//! the samples × loops kept per pass, not with the rows).

use std::collections::BTreeMap;

use super::nichols::{FAILING, WORST_COLOURS};
use super::svg::Chart;
use super::{slug, ReportError};
use crate::dataset::integrity::Dataset;
use crate::stats::check::{col_f64, col_str, col_u64, higher_is_worse};
use crate::study::definition::Requirement;

/// Worst sample lines per chart.
const N_WORST: usize = 3;

/// (condition, loop, metric) → per t_s: mean, min, max, p0_135, p99_865 and the
/// sample count.
type Bands = BTreeMap<(String, String, String), Vec<(f64, [f64; 5], u64)>>;
/// (condition, loop, metric) → (t_s, value) points of one sample.
type Curves = BTreeMap<(String, String, String), Vec<(f64, f64)>>;

fn read_bands(dataset: &Dataset, metrics: &[String]) -> Result<Bands, ReportError> {
    let p = crate::dataset::layout::derived_file(
        &dataset.dir,
        crate::dataset::layout::MARGINS_ENVELOPES,
    );
    let mut out = Bands::new();
    if !p.exists() {
        return Ok(out);
    }
    let names = super::svg::BAND_COLUMNS;
    for b in crate::dataset::table::read_file(&p)? {
        let cond = col_str(&b, "condition")?;
        let lp = col_str(&b, "loop")?;
        let metric = col_str(&b, "metric")?;
        let t = col_f64(&b, "t_s")?;
        let count = col_u64(&b, "count")?;
        let cols: Vec<Vec<Option<f64>>> = names
            .iter()
            .map(|n| col_f64(&b, n))
            .collect::<Result<_, _>>()?;
        for i in 0..cond.len() {
            if !metrics.contains(&metric[i]) {
                continue;
            }
            let v: [f64; 5] = std::array::from_fn(|k| cols[k][i].unwrap_or(f64::NAN));
            out.entry((cond[i].clone(), lp[i].clone(), metric[i].clone()))
                .or_default()
                .push((t[i].unwrap_or(f64::NAN), v, count[i]));
        }
    }
    for v in out.values_mut() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(out)
}

/// Streams the margins part files: `row(sample, condition, loop, metric, t_s, value)`
/// for the charted metrics of rows with a flight time.
fn scan_margins(
    dataset: &Dataset,
    metrics: &[String],
    row: &mut dyn FnMut(u64, &str, &str, &str, f64, f64),
) -> Result<(), ReportError> {
    for f in dataset.part_files("margins") {
        for b in crate::dataset::table::read_file(&f)? {
            if b.schema().index_of("t_s").is_err() {
                continue;
            }
            let ids = col_u64(&b, "sample_id")?;
            let cond = col_str(&b, "condition")?;
            let lp = col_str(&b, "loop")?;
            let t = col_f64(&b, "t_s")?;
            for m in metrics {
                let Ok(v) = col_f64(&b, m) else { continue };
                for i in 0..ids.len() {
                    if let (Some(t), Some(v)) = (t[i], v[i]) {
                        row(ids[i], &cond[i], &lp[i], m, t, v);
                    }
                }
            }
        }
    }
    Ok(())
}

/// The section: one chart per flight condition, loop and metric (the requirements'
/// metrics of the margins table, then [`crate::frequency::metrics::FLIGHT_CHART_DEFAULT`]); nothing without flight
/// conditions. Returns the figures as (id, svg, caption).
pub fn margin_time_charts(
    dataset: &Dataset,
    requirements: &[Requirement],
) -> Result<Vec<(String, String, String)>, ReportError> {
    let mut metrics: Vec<String> = requirements
        .iter()
        .filter(|r| r.mode.is_none() && r.channel.is_none())
        .map(|r| r.metric.clone())
        .collect();
    metrics.extend(
        crate::frequency::metrics::FLIGHT_CHART_DEFAULT
            .iter()
            .map(|m| m.to_string()),
    );
    let mut seen = std::collections::BTreeSet::new();
    metrics.retain(|m| seen.insert(m.clone()));
    let bands = read_bands(dataset, &metrics)?;
    if bands.is_empty() {
        return Ok(Vec::new());
    }
    let (nominal, chosen, curves) = worst_curves(dataset, &metrics, requirements)?;
    // Requirements' metrics first, in the study's order, then the default metrics;
    // within a metric by condition, then loop.
    let mut keys: Vec<&(String, String, String)> = bands.keys().collect();
    keys.sort_by_key(|k| (metrics.iter().position(|m| *m == k.2), &k.0, &k.1));
    Ok(keys
        .into_iter()
        .filter_map(|key| time_chart(key, &bands[key], requirements, (&nominal, &chosen, &curves)))
        .collect())
}

/// Per flight condition, the flight time of its worst slice: where the 0.135 %
/// percentile of the disk margin α over the dispersed samples is smallest in any loop
/// (the Nichols charts show that time).
pub fn worst_slices(dataset: &Dataset) -> Result<BTreeMap<String, f64>, ReportError> {
    let bands = read_bands(dataset, &["disk_alpha".to_string()])?;
    let mut out: BTreeMap<String, (f64, f64)> = BTreeMap::new();
    for ((cond, _, _), rows) in &bands {
        for (t, v, _) in rows {
            let p = v[3];
            if !p.is_finite() {
                continue;
            }
            let e = out.entry(cond.clone()).or_insert((p, *t));
            if p < e.0 {
                *e = (p, *t);
            }
        }
    }
    Ok(out.into_iter().map(|(c, (_, t))| (c, t)).collect())
}

/// Failing curves drawn per chart at most (the rest are counted in the legend).
const MAX_FAILING: usize = 30;

/// Per chart: the [`N_WORST`] worst samples' ids, then the ids of samples that violate
/// a requirement on the chart's metric (at most [`MAX_FAILING`]) and their count.
#[derive(Debug, Default, Clone)]
struct Picked {
    worst: Vec<u64>,
    failing: Vec<u64>,
    failing_total: usize,
}

/// (condition, loop, metric) → the chosen samples.
type Chosen = BTreeMap<(String, String, String), Picked>;

/// The requirements a chart's limit lines come from: margins metrics of that
/// condition and loop.
fn chart_requirements<'a>(
    requirements: &'a [Requirement],
    (cond, lp, metric): (&str, &str, &str),
) -> Vec<&'a Requirement> {
    requirements
        .iter()
        .filter(|r| {
            r.mode.is_none()
                && r.channel.is_none()
                && r.metric == metric
                && r.condition.as_ref().is_none_or(|c| c == cond)
                && r.loop_name.as_ref().is_none_or(|l| l == lp)
        })
        .collect()
}

/// Whether a value at flight time t violates one of the requirements.
fn violates(reqs: &[&Requirement], t: f64, v: f64) -> bool {
    use crate::schema::study::Comparator;
    reqs.iter().any(|r| {
        r.t_range_s.is_none_or(|[a, b]| t >= a && t <= b)
            && match r.comparator {
                Comparator::AtLeast => v < r.limit,
                Comparator::AtMost => v > r.limit,
            }
    })
}
/// (condition, loop, metric) → sample id → its (t_s, value) points.
type SampleCurves = BTreeMap<(String, String, String), BTreeMap<u64, Vec<(f64, f64)>>>;

/// Two passes over the margins parts: the nominal curves and each sample's worst value
/// per chart, then the curves of each chart's [`N_WORST`] worst samples.
fn worst_curves(
    dataset: &Dataset,
    metrics: &[String],
    requirements: &[Requirement],
) -> Result<(Curves, Chosen, SampleCurves), ReportError> {
    // Pass 1: the nominal curves, each sample's worst value per chart and the samples
    // that violate a requirement of the chart.
    let mut nominal = Curves::new();
    let mut worst: BTreeMap<(String, String, String), BTreeMap<u64, f64>> = BTreeMap::new();
    let mut failing: BTreeMap<(String, String, String), std::collections::BTreeSet<u64>> =
        BTreeMap::new();
    let mut reqs: BTreeMap<(String, String, String), Vec<&Requirement>> = BTreeMap::new();
    scan_margins(dataset, metrics, &mut |id, c, l, m, t, v| {
        let key = (c.to_string(), l.to_string(), m.to_string());
        if id == 0 {
            nominal.entry(key).or_default().push((t, v));
            return;
        }
        let rs = reqs
            .entry(key.clone())
            .or_insert_with(|| chart_requirements(requirements, (c, l, m)));
        if violates(rs, t, v) {
            failing.entry(key.clone()).or_default().insert(id);
        }
        let up = higher_is_worse(m);
        let e = worst.entry(key).or_default().entry(id).or_insert(v);
        if (up && v > *e) || (!up && v < *e) {
            *e = v;
        }
    })?;
    let mut chosen = Chosen::new();
    for (key, per) in &worst {
        let mut s: Vec<(u64, f64)> = per.iter().map(|(a, b)| (*a, *b)).collect();
        if higher_is_worse(&key.2) {
            s.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        } else {
            s.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        }
        let worst: Vec<u64> = s.iter().take(N_WORST).map(|x| x.0).collect();
        let bad = failing.remove(key).unwrap_or_default();
        chosen.insert(
            key.clone(),
            Picked {
                failing: bad
                    .iter()
                    .copied()
                    .filter(|id| !worst.contains(id))
                    .take(MAX_FAILING)
                    .collect(),
                failing_total: bad.len(),
                worst,
            },
        );
    }
    // Pass 2: the chosen samples' curves.
    let mut curves: BTreeMap<(String, String, String), BTreeMap<u64, Vec<(f64, f64)>>> =
        BTreeMap::new();
    scan_margins(dataset, metrics, &mut |id, c, l, m, t, v| {
        let key = (c.to_string(), l.to_string(), m.to_string());
        if chosen
            .get(&key)
            .is_some_and(|p| p.worst.contains(&id) || p.failing.contains(&id))
        {
            curves
                .entry(key)
                .or_default()
                .entry(id)
                .or_default()
                .push((t, v));
        }
    })?;
    Ok((nominal, chosen, curves))
}

/// One margin-against-flight-time chart: the bands, the nominal, the worst samples and
/// each requirement's limit over its flight phase; None when no value is finite.
fn time_chart(
    key: &(String, String, String),
    rows: &[(f64, [f64; 5], u64)],
    requirements: &[Requirement],
    charts: (&Curves, &Chosen, &SampleCurves),
) -> Option<(String, String, String)> {
    let (cond, lp, metric) = key;
    let (nominal, chosen, curves) = charts;
    let t: Vec<f64> = rows.iter().map(|r| r.0).collect();
    let col = |k: usize| -> Vec<f64> { rows.iter().map(|r| r.1[k]).collect() };
    let (mean, lo, hi, p_lo, p_hi) = (col(0), col(1), col(2), col(3), col(4));
    let reqs = chart_requirements(requirements, (cond, lp, metric));
    let mut finite: Vec<f64> = lo
        .iter()
        .chain(&hi)
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    finite.extend(reqs.iter().map(|r| r.limit));
    if let Some(n) = nominal.get(key) {
        finite.extend(n.iter().map(|p| p.1).filter(|v| v.is_finite()));
    }
    let (ymin, ymax) = finite
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if !(ymin.is_finite() && ymax.is_finite()) {
        return None; // no finite value at any time (e.g. no crossing of that kind)
    }
    // The same value in every sample at every time (and the limit, if any): one
    // line of text instead of an empty chart.
    let data: Vec<f64> = lo
        .iter()
        .chain(&hi)
        .chain(nominal.get(key).iter().flat_map(|n| n.iter().map(|p| &p.1)))
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    if let Some(x) = data
        .first()
        .copied()
        .filter(|x| data.iter().all(|v| v == x))
    {
        let id = format!("time-{}-{}-{}", slug(cond), slug(lp), slug(metric));
        let limits: String = reqs
            .iter()
            .map(|r| format!(" ('{}': {} {} {})", r.name, metric, r.comparator, r.limit))
            .collect();
        return Some((
            id,
            String::new(),
            format!(
                "{metric} of the {lp} loop, {cond}: {x} in every sample at every analysed time{limits}."
            ),
        ));
    }
    let pad = 0.05 * (ymax - ymin).abs().max(1e-9);
    let (t0, t1) = (t[0], t[t.len() - 1].max(t[0] + 1e-9));
    let mut c = Chart::new(
        &format!("{metric}, {lp} loop, {cond}"),
        "flight time (s)",
        &crate::frequency::metrics::margin_metric(metric).map_or(metric.to_string(), |m| m.label()),
        (t0, t1),
        (ymin - pad, ymax + pad),
    );
    let n = rows.iter().map(|r| r.2).max().unwrap_or(0);
    let (minmax, sigma3) = super::svg::percentile_bands(n);
    c.band(&t, &lo, &hi, "band-minmax", "#dde6f3");
    let mut legend = vec![("#dde6f3", minmax)];
    if let Some(text) = sigma3 {
        c.band(&t, &p_lo, &p_hi, "band-3sigma", "#9db4d8");
        legend.push(("#9db4d8", text));
    }
    c.line(
        &t,
        &mean,
        "curve mean",
        "stroke:rgb(17,34,68);stroke-width:1",
    );
    legend.push(("rgb(17,34,68)", "mean".to_string()));
    if let Some(n) = nominal.get(key) {
        let (x, y): (Vec<f64>, Vec<f64>) = n.iter().copied().unzip();
        c.line(
            &x,
            &y,
            "curve nominal",
            "stroke:#c00;stroke-width:1.2;stroke-dasharray:4,2",
        );
        legend.push(("#c00", "nominal (sample 0)".into()));
    }
    let picked = chosen.get(key).cloned().unwrap_or_default();
    let ids = &picked.worst;
    let worst_text = draw_samples(&mut c, &mut legend, metric, &picked, curves.get(key));
    for r in &reqs {
        let (a, b) = r
            .t_range_s
            .map_or((t0, t1), |[a, b]| (a.max(t0), b.min(t1)));
        c.line(
            &[a, b],
            &[r.limit, r.limit],
            "limit",
            "stroke:#f44;stroke-width:2",
        );
    }
    if !reqs.is_empty() {
        legend.push(("#f44", "requirement limit".into()));
    }
    c.legend(&legend);
    let id = format!("time-{}-{}-{}", slug(cond), slug(lp), slug(metric));
    let caption = format!(
        "{metric} of the {lp} loop against flight time, {cond}: bands over the dispersed \
         samples at every analysed time (margins_envelopes), the nominal, the {} samples \
         with the worst value over the flight, each in its own colour{worst_text}, samples \
         that violate a limit in red{}.",
        ids.len(),
        if reqs.is_empty() {
            String::new()
        } else {
            format!(
                ", and the limit of {} over its flight phase",
                reqs.iter()
                    .map(|r| format!("'{}'", r.name))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    );
    Some((id.clone(), c.finish(&id), caption))
}

/// The failing samples (red) and the worst samples (each its own colour, the worst
/// point of the first marked) of a margin-against-time chart, with their legend
/// entries; returns the caption's words on the worst point.
fn draw_samples(
    c: &mut Chart,
    legend: &mut Vec<(&str, String)>,
    metric: &str,
    picked: &Picked,
    curves: Option<&BTreeMap<u64, Vec<(f64, f64)>>>,
) -> String {
    let ids = &picked.worst;
    for id in &picked.failing {
        if let Some(pts) = curves.and_then(|m| m.get(id)) {
            let (x, y): (Vec<f64>, Vec<f64>) = pts.iter().copied().unzip();
            c.line(
                &x,
                &y,
                "curve failing",
                "stroke:rgb(200,0,0);stroke-opacity:0.5;stroke-width:0.7",
            );
        }
    }
    if picked.failing_total > 0 {
        legend.push((
            FAILING,
            format!(
                "{} samples violating a limit ({} more drawn red)",
                picked.failing_total,
                picked.failing.len()
            ),
        ));
    }
    let up = higher_is_worse(metric);
    let unit = crate::frequency::metrics::margin_metric(metric).map_or("", |m| m.unit);
    let mut worst_text = String::new();
    for (k, id) in ids.iter().enumerate() {
        let Some(pts) = curves.and_then(|m| m.get(id)) else {
            continue;
        };
        let (x, y): (Vec<f64>, Vec<f64>) = pts.iter().copied().unzip();
        let colour = WORST_COLOURS[k % WORST_COLOURS.len()];
        c.line(
            &x,
            &y,
            &format!("curve worst sample-{id}"),
            &format!("stroke:{colour};stroke-width:1.3"),
        );
        // Where this sample is worst: marked on the chart and named in the legend.
        let at = pts
            .iter()
            .copied()
            .filter(|p| p.1.is_finite())
            .reduce(|a, b| {
                if (up && b.1 > a.1) || (!up && b.1 < a.1) {
                    b
                } else {
                    a
                }
            });
        if let Some((ta, va)) = at {
            let text = format!("sample {id}: {va:.3} {unit} at t = {ta} s");
            if k == 0 {
                c.marker(
                    ta,
                    va,
                    "worst-point",
                    colour,
                    &format!("{va:.2} {unit}, t = {ta} s, sample {id}"),
                );
                worst_text = format!(
                    "; the worst, sample {id}, reaches {va:.4} {unit} at t = {ta} s (marked)"
                );
            }
            legend.push((colour, text));
        }
    }
    worst_text
}
