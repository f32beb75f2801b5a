//! Nichols charts: the sampled open-loop responses of one condition and loop with the
//! keep-out zones the study's requirements bound.

use super::{slug, Chart, Requirement};

/// Exclusion zone limits for one (condition, loop) from the requirements, whatever
/// the metric bounding each is called (the registry's `keepout`): phase (deg), gain
/// upward (dB, a gain-reduction margin) and gain downward (dB, a gain-increase
/// margin); the largest `>=` limit of each kind.
/// The (phase, gain-reduction, gain-increase) margin limits that bound the keep-out
/// zone of a loop at a condition (and flight time: a requirement over a flight phase
/// applies only within it).
pub(super) fn zone_limits(
    reqs: &[Requirement],
    (cond, t): (&str, Option<f64>),
    lp: &str,
) -> (Option<f64>, Option<f64>, Option<f64>) {
    use crate::frequency::metrics::{margin_metric, Keepout};
    let lim = |zone: Keepout| {
        reqs.iter()
            .filter(|r| {
                r.comparator == crate::schema::study::Comparator::AtLeast
                    && r.mode.is_none()
                    && r.channel.is_none()
                    && margin_metric(&r.metric).is_some_and(|m| m.keepout == Some(zone))
            })
            .filter(|r| r.condition.as_deref().is_none_or(|c| c == cond))
            .filter(|r| r.loop_name.as_deref().is_none_or(|l| l == lp))
            .filter(|r| match (r.t_range_s, t) {
                (Some([a, b]), Some(t)) => t >= a && t <= b,
                _ => true,
            })
            .map(|r| r.limit)
            .reduce(f64::max)
    };
    (
        lim(Keepout::Phase),
        lim(Keepout::GainLow),
        lim(Keepout::GainHigh),
    )
}

/// Which samples a chart singles out: those that violate a requirement (drawn in the
/// failure style) and each requirement's worst (its own colour, labelled with its id).
#[derive(Debug, Default)]
pub(super) struct Marks {
    /// Ids of samples that violate at least one requirement.
    pub failing: std::collections::BTreeSet<u64>,
    /// (id, legend text) of each requirement's worst sample, in requirement order.
    pub worst: Vec<(u64, String)>,
}

/// Colours of the labelled worst samples (distinct from the blue samples, the black
/// nominal and the red failure style).
pub(super) const WORST_COLOURS: [&str; 6] = [
    "rgb(230,140,0)",
    "rgb(0,150,130)",
    "rgb(150,60,200)",
    "rgb(120,90,40)",
    "rgb(220,60,160)",
    "rgb(90,130,0)",
];

/// The failure style of a sample's curve.
pub(super) const FAILING: &str = "rgb(200,0,0)";

impl Marks {
    /// From the verdicts: a sample fails when its value violates the limit or it is
    /// counted as a failure without a value (a missing value); the worst
    /// is the smallest value of an at-least rule, the largest of an at-most rule.
    pub fn of(verdicts: &[crate::stats::check::Verdict]) -> Marks {
        let mut m = Marks::default();
        for v in verdicts {
            let ge = v.comparator == ">=";
            let bad = |x: f64| if ge { x < v.limit } else { x > v.limit };
            m.failing
                .extend(v.samples.iter().filter(|s| bad(s.1)).map(|s| s.0));
            m.failing.extend(v.unvalued_failures.iter().copied());
            let worst = v.samples.iter().copied().reduce(|a, b| {
                let b_worse = if ge { b.1 < a.1 } else { b.1 > a.1 };
                if b_worse || (b.1 == a.1 && b.0 < a.0) {
                    b
                } else {
                    a
                }
            });
            if let Some((id, x)) = worst {
                // One entry per sample, naming every requirement it is the worst of.
                if let Some(w) = m.worst.iter_mut().find(|w| w.0 == id) {
                    w.1.push_str(&format!(", '{}' ({x:.4})", v.name));
                } else if m.worst.len() < WORST_COLOURS.len() {
                    m.worst
                        .push((id, format!("sample {id}: worst '{}' ({x:.4})", v.name)));
                }
            }
        }
        m
    }
}

/// `cond`: (the name shown, the condition, the flight time charted).
pub(super) fn nichols(
    (cond, raw_cond, t): (&str, &str, Option<f64>),
    lp: &str,
    curves: &[(u64, &crate::frequency::margins::LoopResponse)],
    reqs: &[Requirement],
    marks: &Marks,
) -> (String, String) {
    // Frame the region that matters for stability: gains above −30 dB (far below the
    // critical points the curves only unwind phase), at most 1080° of phase.
    const FLOOR_DB: f64 = -30.0;
    let (mut p0, mut p1, mut g1) = (f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for (_, r) in curves {
        for (p, g) in r.phase_deg.iter().zip(&r.gain_db) {
            if p.is_finite() && g.is_finite() && *g >= FLOOR_DB {
                p0 = p0.min(*p);
                p1 = p1.max(*p);
                g1 = g1.max(*g);
            }
        }
    }
    if !(p0.is_finite() && p1.is_finite()) {
        (p0, p1, g1) = (-360.0, 0.0, 10.0);
    }
    let p1 = (p1.min(360.0) / 90.0).ceil() * 90.0;
    let p0 = ((p0 / 90.0).floor() * 90.0).max(p1 - 1080.0);
    let g0 = FLOOR_DB;
    let g1 = g1.clamp(10.0, 60.0).ceil();
    let mut c = Chart::new(
        &format!("Nichols: {cond} / {lp}"),
        "open-loop phase (deg)",
        "open-loop gain (dB)",
        (p0, p1),
        (g0, g1),
    );
    let (zone_drawn, zone_text) = draw_zones(&mut c, reqs, (raw_cond, t), lp, (p0, p1));
    // Passing samples first, then failing ones over them, then the labelled worst and
    // the nominal on top.
    let is_worst = |id: u64| marks.worst.iter().any(|w| w.0 == id);
    // The many sample curves share two styles, kept once in the chart.
    c.css(
        "path.curve{stroke:rgb(51,102,204);stroke-opacity:0.35;stroke-width:0.8}\
         path.failing{stroke:rgb(200,0,0);stroke-opacity:0.6;stroke-width:0.9}",
    );
    let mut nominal = None;
    let (mut passing, mut failing) = (0usize, 0usize);
    for fail_pass in [false, true] {
        for (id, r) in curves {
            if *id == 0 {
                nominal = Some(*r);
                continue;
            }
            if marks.failing.contains(id) != fail_pass || is_worst(*id) {
                continue;
            }
            let (class, style) = if fail_pass {
                failing += 1;
                ("curve failing", "")
            } else {
                passing += 1;
                ("curve", "")
            };
            c.line(&r.phase_deg, &r.gain_db, class, style);
        }
    }
    let mut legend = vec![("black", "nominal (sample 0)".to_string())];
    if passing > 0 {
        legend.push((
            "rgb(51,102,204)",
            format!("{passing} {} meeting every requirement", samples(passing)),
        ));
    }
    if failing > 0 {
        legend.push((
            FAILING,
            format!("{failing} {} violating a requirement", samples(failing)),
        ));
    }
    for (k, (wid, text)) in marks.worst.iter().enumerate() {
        if let Some((_, r)) = curves.iter().find(|(id, _)| id == wid) {
            let colour = WORST_COLOURS[k];
            let dash = if marks.failing.contains(wid) {
                ";stroke-dasharray:5,2"
            } else {
                ""
            };
            c.line(
                &r.phase_deg,
                &r.gain_db,
                &format!("curve worst sample-{wid}"),
                &format!("stroke:{colour};stroke-width:1.6{dash}"),
            );
            legend.push((colour, text.clone()));
        }
    }
    if let Some(r) = nominal {
        c.line(
            &r.phase_deg,
            &r.gain_db,
            "curve nominal",
            "stroke:black;stroke-width:1.8",
        );
    }
    if zone_drawn {
        legend.push(("#f44", "exclusion zone".into()));
    }
    c.legend(&legend);
    let caption = format!(
        "Nichols chart of the {lp} loop at {cond}, loop broken there with the other loops \
         closed, {} samples re-run from their recorded draws; samples that violate any \
         requirement in red, each requirement's worst sample in its own colour (dashed \
         when it violates); {zone_text}.{}",
        curves.len(),
        marks
            .worst
            .iter()
            .filter(|w| curves.iter().any(|(id, _)| *id == w.0))
            .map(|w| format!(" {}.", w.1))
            .collect::<String>()
    );
    (
        c.finish(&format!("nichols-{}-{}", slug(cond), slug(lp))),
        caption,
    )
}

/// The keep-out zones of the loop's margin requirements around every −180° (mod 360°)
/// point in the phase range; (whether any is drawn, the caption's words on them).
fn draw_zones(
    c: &mut Chart,
    reqs: &[Requirement],
    (raw_cond, t): (&str, Option<f64>),
    lp: &str,
    (p0, p1): (f64, f64),
) -> (bool, String) {
    let (pm, gl, gh) = zone_limits(reqs, (raw_cond, t), lp);
    let mut zone_text = String::from("no PM/GM requirement applies");
    let mut zone_drawn = false;
    if pm.is_some() || gl.is_some() || gh.is_some() {
        let says = |v: Option<f64>, what: &str, unit: &str| {
            v.map_or(format!("no {what} requirement"), |v| {
                format!("{what} ≥ {v}{unit}")
            })
        };
        let said = [
            says(pm, "phase margin", "°"),
            says(gh, "gain-increase margin", " dB"),
            says(gl, "gain-reduction margin", " dB"),
        ]
        .join(", ");
        let (pm, gl, gh) = (pm.unwrap_or(0.0), gl.unwrap_or(0.0), gh.unwrap_or(0.0));
        let mut k = ((p1 + 180.0) / 360.0).floor();
        while -180.0 + 360.0 * k >= p0 - pm {
            let cx = -180.0 + 360.0 * k;
            // Only a zone inside the frame counts as drawn (and enters the legend).
            zone_drawn |= c.rect(
                (cx - pm.max(0.5), cx + pm.max(0.5)),
                (-gh.max(0.25), gl.max(0.25)),
                "exclusion",
                "fill:#f44;fill-opacity:0.25;stroke:#c00;stroke-width:1",
            );
            k -= 1.0;
        }
        zone_text = if zone_drawn {
            format!(
                "exclusion zones: phase within ±{pm}° of −180° (mod 360°), gain from −{gh} dB \
                 to +{gl} dB ({said})"
            )
        } else {
            format!("the exclusion zones ({said}) lie outside the charted region")
        };
    }
    (zone_drawn, zone_text)
}

/// "sample" or "samples", for a count.
fn samples(n: usize) -> &'static str {
    if n == 1 {
        "sample"
    } else {
        "samples"
    }
}
