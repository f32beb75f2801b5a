//! `flexmc report`: one self-contained HTML page (inline SVG, no scripts, no external
//! files) for a dataset — the acceptance table, a histogram per requirement with its
//! limit and tolerance bound, Nichols charts per condition and loop with the sampled
//! open-loop responses and the requirement exclusion zones, time-history envelopes,
//! and what drives each requirement's metric and its failures (`drivers`).
//!
//! The open-loop responses are not stored in datasets (2,000+ points per loop and
//! sample); the report re-runs the chosen samples from their recorded draws, which
//! reproduces the stored margins bit for bit (`flexmc rerun`).

pub mod svg;

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::PathBuf;

use crate::dataset::integrity::Dataset;

use rayon::prelude::*;

use crate::stats::check::Verdict;
use crate::study::definition::Requirement;
use svg::{esc, Chart};

mod nichols;
mod tuning;
#[allow(unused_imports)]
use nichols::nichols;

mod drivers;
mod envelopes;
mod flight;
mod levels;
mod overview;
mod worst;
mod worst_case;

#[derive(Debug, thiserror::Error)]
/// Why a report could not be built (each variant names the file or step).
pub enum ReportError {
    /// The requirements could not be evaluated, or a table lacks a column.
    #[error(transparent)]
    Check(#[from] crate::stats::check::CheckError),
    /// A dataset file could not be read.
    #[error(transparent)]
    Output(#[from] crate::dataset::table::OutputError),
    /// A sample could not be re-run for the Nichols charts.
    #[error(transparent)]
    Rerun(#[from] crate::dataset::run::RunError),
    /// A worst-case record cannot be read.
    #[error(transparent)]
    Reliability(#[from] crate::reliability::ReliabilityError),
    /// A worst-case record of another study than the dataset's.
    #[error("{file}: a worst-case search of {study}, whose text differs from the dataset's study (the study hashes differ)")]
    OtherStudy {
        /// The record.
        file: String,
        /// The study it searched.
        study: String,
    },
}

#[derive(Debug, Clone)]
/// Options of the report.
pub struct ReportOptions {
    /// Study file, if it moved since the run.
    pub study: Option<PathBuf>,
    /// A `flexmc tune` history (`history.parquet`): adds the tuning section.
    pub tuning: Option<PathBuf>,
    /// With `tuning`: the baseline design's dataset (the tuned study's requirements
    /// before and after).
    pub baseline: Option<PathBuf>,
    /// Most samples drawn in each Nichols chart (nominal, each requirement's worst
    /// five, then evenly spread ids).
    pub max_curves: usize,
    /// `flexmc worst-case --json` records of the same study: the worst-case section.
    pub worst_cases: Vec<PathBuf>,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions {
            study: None,
            tuning: None,
            baseline: None,
            max_curves: 200,
            worst_cases: Vec::new(),
        }
    }
}

/// What went into the page, for callers and tests.
#[derive(Debug, Default)]
pub struct ReportSummary {
    /// Figure ids, in page order.
    pub figures: Vec<String>,
    /// Sample ids drawn in the Nichols charts.
    pub nichols_samples: Vec<u64>,
}

/// Axis label of a requirement's metric: its name and unit from the metric registry
/// (a time-history statistic names its channel, whose unit the channel name carries).
fn label(r: &Requirement) -> String {
    match &r.channel {
        Some(ch) => format!("{}({ch})", r.metric),
        None => crate::frequency::metrics::lookup(&r.metric, r.mode.is_some())
            .map_or(r.metric.clone(), |m| m.label()),
    }
}

fn figure(out: &mut String, summary: &mut ReportSummary, id: &str, svg: String, caption: &str) {
    let _ = writeln!(
        out,
        "<figure>\n{svg}<figcaption>{}</figcaption>\n</figure>",
        esc(caption)
    );
    summary.figures.push(id.to_string());
}

fn histogram(v: &Verdict, r: &Requirement) -> (String, String) {
    let vals: Vec<f64> = v.samples.iter().map(|s| s.1).collect();
    let mut lo = vals.iter().cloned().fold(v.limit, f64::min);
    let mut hi = vals.iter().cloned().fold(v.limit, f64::max);
    if let Some(t) = v.tolerance_bound.filter(|t| t.is_finite()) {
        lo = lo.min(t);
        hi = hi.max(t);
    }
    let pad = 0.05 * (hi - lo).max(1e-9);
    let (lo, hi) = (lo - pad, hi + pad);
    let nb = ((vals.len() as f64).sqrt() * 1.5).clamp(10.0, 40.0) as usize;
    let w = (hi - lo) / nb as f64;
    let mut counts = vec![0usize; nb];
    for x in &vals {
        let b = (((x - lo) / w) as usize).min(nb - 1);
        counts[b] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
    let mut c = Chart::new(
        &format!("{}: {} {} {}", v.name, v.metric, v.comparator, v.limit),
        &label(r),
        "samples",
        (lo, hi),
        (0.0, top),
    );
    for (b, n) in counts.iter().enumerate() {
        if *n > 0 {
            let x0 = lo + b as f64 * w;
            c.rect(
                (x0, x0 + w),
                (0.0, *n as f64),
                "bar",
                "fill:#7a9cc6;stroke:#fff;stroke-width:0.5",
            );
        }
    }
    c.vline(v.limit, "limit", "stroke:#c00;stroke-width:2", "limit");
    let mut legend = vec![("#c00", format!("limit {}", v.limit))];
    if let Some(t) = v.tolerance_bound.filter(|t| t.is_finite()) {
        c.vline(
            t,
            "tolerance-bound",
            "stroke:rgb(0,102,204);stroke-width:2;stroke-dasharray:6,3",
            "tolerance bound",
        );
        legend.push((
            "rgb(0,102,204)",
            format!("{}/{} bound {t:.3}", v.probability, v.confidence),
        ));
    }
    c.legend(&legend);
    let caption = format!(
        "{}: each sample's {} (its worst over the matching conditions, loops and times), N = \
         {} ({} shown, {} without the metric, {} rejected or failed); the tolerance bound is \
         the value the metric beats with probability {} at confidence {} ({}).",
        v.name,
        v.metric,
        v.n,
        vals.len(),
        v.missing,
        v.rejected_or_failed,
        v.probability,
        v.confidence,
        v.status
    );
    (c.finish(&format!("hist-{}", slug(&v.name))), caption)
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect()
}

/// Sample ids for the Nichols charts: nominal, every requirement's five worst, then
/// evenly spread ids up to `max`.
fn nichols_ids(n_samples: u64, verdicts: &[Verdict], max: usize) -> Vec<u64> {
    let mut ids: Vec<u64> = vec![0];
    for v in verdicts {
        let mut s = v.samples.clone();
        if v.comparator == ">=" {
            s.sort_by(|a, b| a.1.total_cmp(&b.1));
        } else {
            s.sort_by(|a, b| b.1.total_cmp(&a.1));
        }
        ids.extend(s.iter().take(5).map(|x| x.0));
    }
    let max = max.max(ids.len());
    let all = n_samples + 1;
    if all as usize <= max {
        ids.extend(0..all);
    } else {
        let room = max.saturating_sub(ids.len()).max(1) as u64;
        ids.extend((0..room).map(|k| 1 + k * (all - 1) / room));
    }
    ids.sort_unstable();
    ids.dedup();
    ids.truncate(max.max(1));
    ids
}

/// The page head: title, styles, the dataset line, completeness and description.
fn page_head(
    dataset: &Dataset,
    manifest: &crate::dataset::manifest::Manifest,
    study: &crate::study::definition::StudyFile,
) -> String {
    let mut html = String::new();
    let title = format!("flexmc report: {}", manifest.study_name);
    let _ = writeln!(
        html,
        r#"<!DOCTYPE html>
<html xmlns="http://www.w3.org/1999/xhtml" lang="en">
<head><meta charset="utf-8"/><title>{t}</title>
<style>body{{font-family:sans-serif;max-width:1360px;margin:1em auto;padding:0 1em}}
figure{{display:inline-block;margin:0.5em;vertical-align:top;width:640px}}
figcaption{{font-size:0.85em;color:rgb(51,51,51)}} table{{border-collapse:collapse}}
td,th{{border:1px solid #bbb;padding:2px 8px;text-align:right}} td.l,th.l{{text-align:left}}
.pass{{color:rgb(0,119,0);font-weight:bold}} .fail{{color:#b00;font-weight:bold}}
.notdem{{color:rgb(170,102,0);font-weight:bold}}</style></head>
<body>
<h1>{t}</h1>
<p>Dataset <code>{d}</code>: {n} dispersed samples and the nominal, seed {seed}, written by
flexmc {ver}.</p>"#,
        t = esc(&title),
        d = esc(&dataset.dir.display().to_string()),
        n = dataset.sample_counts().1 - 1,
        seed = manifest.seed,
        ver = esc(&manifest.flexmc_version)
    );
    if let Some(note) = dataset.completeness_note() {
        let _ = writeln!(html, r#"<p class="fail">{}</p>"#, esc(&note));
    }
    if let Some(d) = Some(study.description.trim()).filter(|d| !d.is_empty()) {
        let _ = writeln!(html, "<p class=\"description\">{}</p>", esc(d));
    }
    html
}

/// Builds the page. `progress` gets one line per stage.
pub fn build(
    dataset: &Dataset,
    opt: &ReportOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<(String, ReportSummary), ReportError> {
    let (manifest, study) = crate::stats::check::load(dataset, opt.study.as_deref())?;
    // Refused before any work: a record of another study.
    let worst_cases = worst_case::read(&opt.worst_cases, &manifest.study_hash)?;
    let mut summary = ReportSummary::default();
    let mut html = page_head(dataset, &manifest, &study);
    // The summary and contents go here once the sections exist.
    let head_len = html.len();

    // Acceptance.
    progress("acceptance");
    let verdicts = if study.requirements.is_empty() {
        Vec::new()
    } else {
        crate::stats::check::check(dataset, &study.requirements)?
    };
    acceptance_section(&mut html, &mut summary, &verdicts, &study.requirements);
    worst::section(&mut html, dataset, opt.study.as_deref(), &study, &verdicts)?;
    if let Some(h) = &opt.tuning {
        progress("tuning");
        let baseline = match &opt.baseline {
            Some(b) => {
                let ds = crate::dataset::integrity::Dataset::open(b, false)
                    .map_err(crate::stats::check::CheckError::from)?;
                Some(crate::stats::check::check(&ds, &study.requirements)?)
            }
            None => None,
        };
        tuning::section(&mut html, &mut summary, h, baseline.as_deref(), &verdicts)?;
    }
    worst_case::section(&mut html, &mut summary, &worst_cases);
    if study.analysis.margins {
        nichols_section(
            &mut html,
            &mut summary,
            dataset,
            opt,
            (
                dataset.sample_counts().1 - 1,
                &verdicts,
                &study.requirements,
            ),
            progress,
        )?;
    }
    // Margins against flight time.
    if manifest
        .tables
        .iter()
        .any(|t| t == crate::dataset::layout::MARGINS_ENVELOPES)
    {
        progress("margins against flight time");
        let charts = flight::margin_time_charts(dataset, &study.requirements)?;
        if !charts.is_empty() {
            html.push_str("<h2>Margins against flight time</h2>\n");
            for (id, s, cap) in charts {
                if s.is_empty() {
                    // A constant metric: its one line.
                    let _ = writeln!(html, "<p class=\"constant\" id=\"{id}\">{}</p>", esc(&cap));
                } else {
                    figure(&mut html, &mut summary, &id, s, &cap);
                }
            }
        }
    }
    // Time-history envelopes.
    progress("envelopes");
    let env = envelopes::read_envelopes(dataset)?;
    if !env.is_empty() {
        let nominal = envelopes::nominal_histories(dataset);
        html.push_str("<h2>Time-history envelopes</h2>\n");
        for ((cond, chan), e) in &env {
            // A simulation over a flight: drawn against flight time, which is not
            // itself charted.
            if chan == "t_flight_s" {
                continue;
            }
            let offset = env
                .get(&(cond.clone(), "t_flight_s".to_string()))
                .and_then(|f| Some(f.cols["mean"].first()? - f.t.first()?));
            let (s, cap) = envelopes::envelope_chart(
                (cond, chan),
                e,
                nominal.get(&(cond.clone(), chan.clone())),
                offset,
                &study.requirements,
            );
            figure(
                &mut html,
                &mut summary,
                &format!("env-{}-{}", slug(cond), slug(chan)),
                s,
                &cap,
            );
        }
    }

    if !verdicts.is_empty() {
        drivers::section(
            &mut html,
            &mut summary,
            dataset,
            &study,
            &verdicts,
            progress,
        )?;
    }
    let (body, mut toc) = overview::anchor_sections(&html[head_len..]);
    let mut top = String::new();
    if !verdicts.is_empty() {
        top = overview::summary(&verdicts, &study.requirements, &summary.figures);
        toc.insert(0, ("summary".into(), "Summary".into()));
    }
    let mut page = html[..head_len].to_string();
    page.push_str(&overview::contents(&toc));
    page.push_str(&top);
    page.push_str(&body);
    page.push_str("</body>\n</html>\n");
    Ok((page, summary))
}

/// The acceptance table and a histogram per requirement.
fn acceptance_section(
    html: &mut String,
    summary: &mut ReportSummary,
    verdicts: &[Verdict],
    requirements: &[Requirement],
) {
    html.push_str("<h2>Acceptance</h2>\n");
    if verdicts.is_empty() {
        html.push_str("<p>The study has no requirements.</p>\n");
    } else {
        html.push_str(
            "<table id=\"acceptance\"><tr><th class=\"l\">requirement</th><th class=\"l\">rule</th>\
             <th>R</th><th>C</th><th>N</th><th>failures</th><th>success</th>\
             <th>p_fail upper bound</th><th>tolerance bound</th><th>N needed</th><th>result</th></tr>\n",
        );
        for v in verdicts {
            let _ = writeln!(
                html,
                "<tr><td class=\"l\">{}</td><td class=\"l\">{} {} {}</td><td>{}</td><td>{}</td>\
                 <td>{}</td><td>{}</td><td>{:.5}</td><td>{:.3e}</td><td>{}</td><td>{}</td>\
                 <td class=\"{}\">{}</td></tr>",
                esc(&v.name),
                esc(&v.metric),
                esc(&v.comparator),
                v.limit,
                v.probability,
                v.confidence,
                v.n,
                v.failures,
                v.success_fraction,
                v.failure_upper_bound,
                tolerance_cell(v),
                if v.subset.is_some() {
                    "–".to_string()
                } else {
                    v.n_needed.to_string()
                },
                status_class(v.status),
                v.status
            );
        }
        html.push_str("</table>\n<h2>Margin distributions</h2>\n");
        for v in verdicts {
            let Some(r) = requirements.iter().find(|r| r.name == v.name) else {
                continue;
            };
            // A metric with one value in every sample: a line, not an empty chart.
            if let Some(x) = constant(&v.samples) {
                let _ = writeln!(
                    html,
                    "<p class=\"constant\" id=\"hist-{}\">{}: {} = {x} in all {} samples with a value ({}).</p>",
                    slug(&v.name),
                    esc(&v.name),
                    esc(&v.metric),
                    v.samples.len(),
                    v.status
                );
                continue;
            }
            let (s, cap) = match &v.subset {
                // The population's distribution: level 0, the independent draws.
                Some(sub) => {
                    let mut v0 = v.clone();
                    v0.samples.retain(|x| x.0 <= sub.per_level);
                    v0.n = sub.per_level;
                    let (s, cap) = histogram(&v0, r);
                    (s, format!("Level 0 of the subset simulation (its {} independent samples; the estimate is in the acceptance table). {cap}", sub.per_level))
                }
                None => histogram(v, r),
            };
            figure(html, summary, &format!("hist-{}", slug(&v.name)), s, &cap);
        }
        for v in verdicts.iter().filter(|v| v.subset.is_some()) {
            levels::section(html, summary, v);
        }
    }
}

/// Where a requirement is worst, unless its metric is constant (then no sample or
/// time is worse than another).
pub(super) fn worst_of(v: &Verdict) -> Option<&crate::stats::check::WorstAt> {
    v.extremes
        .worst
        .as_ref()
        .filter(|_| constant(&v.samples).is_none())
}

/// The one value of every sample, if they share one (none for no samples).
pub(super) fn constant(samples: &[(u64, f64)]) -> Option<f64> {
    let first = samples.first()?.1;
    samples.iter().all(|s| s.1 == first).then_some(first)
}

/// The CSS class of a status (NOT DEMONSTRATED is neither green nor red).
pub(super) fn status_class(s: crate::stats::check::Status) -> &'static str {
    use crate::stats::check::Status;
    match s {
        Status::Pass => "pass",
        Status::Fail => "fail",
        Status::NotDemonstrated => "notdem",
    }
}

/// The tolerance bound, or why there is none: N below the zero-failure N needed
/// for R at C gives no order statistic (a subset estimate has none by design).
fn tolerance_cell(v: &Verdict) -> String {
    match (v.tolerance_bound, &v.subset) {
        (Some(t), _) => format!("{t:.4}"),
        (None, Some(_)) => "– (subset estimate)".into(),
        (None, None) => format!(
            "– (N &lt; {})",
            crate::stats::required_samples(v.probability, v.confidence, 0)
        ),
    }
}

/// Nichols charts per condition and loop, from the chosen samples re-run.
fn nichols_section(
    html: &mut String,
    summary: &mut ReportSummary,
    dataset: &Dataset,
    opt: &ReportOptions,
    (n_samples, verdicts, requirements): (u64, &[Verdict], &[Requirement]),
    progress: &mut dyn FnMut(&str),
) -> Result<(), ReportError> {
    let ids = nichols_ids(n_samples, verdicts, opt.max_curves);
    progress(&format!(
        "re-running {} samples for the Nichols charts",
        ids.len()
    ));
    // A flight condition is shown at its worst slice only, so only that time is re-run.
    // A flight condition is shown at the time of its smallest 0.135 % disk margin
    // and at each requirement's worst flight time; why each time is shown goes into
    // its captions.
    let mut slices: BTreeMap<String, Vec<(f64, String)>> = BTreeMap::new();
    for (c, t) in flight::worst_slices(dataset)? {
        slices.entry(c).or_default().push((
            t,
            "the smallest 0.135 % percentile of the disk margin over the flight".into(),
        ));
    }
    for v in verdicts {
        // A constant metric has no worst time.
        let Some(w) = worst_of(v) else {
            continue;
        };
        let (Some(t), Some(times)) = (w.t_s, slices.get_mut(&w.condition)) else {
            continue;
        };
        let why = format!("where '{}' is worst (sample {})", v.name, w.sample_id);
        match times.iter_mut().find(|x| x.0 == t) {
            Some(x) => x.1 = format!("{}; {why}", x.1),
            None => times.push((t, why)),
        }
    }
    for times in slices.values_mut() {
        times.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let slice_times: Vec<f64> = slices.values().flatten().map(|x| x.0).collect();
    let cases: Vec<crate::dataset::run::RerunCase> = ids
        .par_chunks(8)
        .map(|c| {
            crate::dataset::run::rerun_at(
                &dataset.dir,
                opt.study.as_deref(),
                c,
                false,
                true,
                Some(&slice_times),
            )
        })
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .flatten()
        .collect();
    let mut groups: BTreeMap<
        (String, String),
        Vec<(u64, &crate::frequency::margins::LoopResponse)>,
    > = BTreeMap::new();
    let mut order: Vec<(String, String)> = Vec::new();
    // Display name → (condition, flight time, why that time).
    let mut shown: BTreeMap<String, (String, Option<f64>, Option<String>)> = BTreeMap::new();
    for case in &cases {
        let cond = match (case.t_s, slices.get(&case.condition)) {
            (Some(t), Some(times)) => match times.iter().find(|x| x.0 == t) {
                Some((_, why)) => {
                    let name = format!("{} at t = {t} s", case.condition);
                    shown.insert(
                        name.clone(),
                        (case.condition.clone(), Some(t), Some(why.clone())),
                    );
                    name
                }
                None => continue,
            },
            (Some(_), None) => continue,
            (None, _) => {
                shown.insert(case.condition.clone(), (case.condition.clone(), None, None));
                case.condition.clone()
            }
        };
        if let Ok((Some(rep), _)) = &case.outcome {
            for r in &rep.responses {
                let key = (cond.clone(), r.loop_name.clone());
                if !groups.contains_key(&key) {
                    order.push(key.clone());
                }
                groups.entry(key).or_default().push((case.id, r));
                if !summary.nichols_samples.contains(&case.id) {
                    summary.nichols_samples.push(case.id);
                }
            }
        }
    }
    let marks = nichols::Marks::of(verdicts);
    html.push_str("<h2>Nichols charts</h2>\n");
    for key in &order {
        let (raw, t, why) = &shown[&key.0];
        let (s, mut cap) = nichols(
            (&key.0, raw, *t),
            &key.1,
            &groups[key],
            requirements,
            &marks,
        );
        if let (Some(t), Some(why)) = (t, why) {
            cap.push_str(&format!(" Shown at t = {t} s: {why}."));
        }
        figure(
            html,
            summary,
            &format!("nichols-{}-{}", slug(&key.0), slug(&key.1)),
            s,
            &cap,
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::nichols::zone_limits;

    /// The shipped whole-ascent study bounds the gain-increase side by
    /// `gm_high_all_db >= 6` (not a metric named `gm_high_db`): its Nichols keep-out
    /// spans −6 dB to +3 dB (`gm_low_db >= 3`) and ±30° (`pm_deg >= 30`).
    #[test]
    fn keepout_zones_come_from_the_registry_whatever_the_metric_is_called() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/dispersions/heavy-lift-ascent.toml"
        ))
        .unwrap();
        let study: crate::schema::study::StudyFile = toml::from_str(&text).unwrap();
        let (pm, gl, gh) = zone_limits(
            &study.requirements,
            ("heavy-lift-ascent", Some(72.0)),
            "pitch",
        );
        assert_eq!((pm, gl, gh), (Some(30.0), Some(3.0), Some(6.0)));
        // gm_low_db >= 3 holds over 40-120 s only: no gain-reduction zone at 136 s.
        let at_136 = zone_limits(
            &study.requirements,
            ("heavy-lift-ascent", Some(136.0)),
            "pitch",
        );
        assert_eq!(at_136, (Some(30.0), None, Some(6.0)));
        // A channel statistic or a mode requirement bounds no zone.
        let mut reqs = study.requirements.clone();
        for r in &mut reqs {
            r.mode = Some("bend1".into());
        }
        assert_eq!(zone_limits(&reqs, ("c", None), "pitch"), (None, None, None));
    }
}
