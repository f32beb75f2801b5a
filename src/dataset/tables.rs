//! Dataset tables of in-memory results: a margins report as its margins, modes and
//! response tables, and a time history as a table of its channels.

use crate::dataset::table::{stamp, Table, Values, Values::*};
use crate::frequency::anyloop::{Feedback, LoopReport};
use crate::frequency::margins::{
    pm_of, Crossing, DiskMargin, EigenSummary, LoopMargins, LoopResponse, MarginReport, SkewedDisk,
};
use crate::frequency::metrics::{Source, MARGIN_METRICS, MODE_METRICS};
use crate::sim::simulate::TimeHistory;

/// Blocks of tables (one `[margins, modes, response]` per value of a sweep or flight
/// time, in order), each led by a column `lead` = (name, unit) holding its value, stacked
/// into one of each: the tables `flexmc margins FLIGHT --times` and Python's sweeps
/// write.
pub fn stack_blocks(
    blocks: Vec<(f64, [Table; 3])>,
    lead: (&str, &str),
) -> Result<[Table; 3], crate::dataset::table::OutputError> {
    let mut all: Option<[Table; 3]> = None;
    for (x, mut ts) in blocks {
        for t in &mut ts {
            let n = t.n_rows();
            t.columns
                .insert(0, (lead.0.into(), lead.1.into(), F64(vec![Some(x); n])));
        }
        match &mut all {
            None => all = Some(ts),
            Some(a) => {
                for (acc, t) in a.iter_mut().zip(&ts) {
                    acc.append(t)?;
                }
            }
        }
    }
    Ok(all.unwrap_or_default())
}

/// Parquet tables of a margins report: one row per loop (margins, loop and multi-loop
/// disk margins, closed-loop eigenvalue summary), one row per (loop, mode), and the
/// open-loop responses in long form (loop, freq_hz, gain_db, phase_deg).
pub fn report_tables(r: &MarginReport) -> (Table, Table, Table) {
    (margins_table(r), modes_table(r), response_table(r))
}

/// The report's description on a table: version, time, vehicle, condition, break point.
fn described(mut t: Table, r: &MarginReport) -> Table {
    stamp(&mut t);
    t.meta("vehicle", r.vehicle.clone());
    t.meta("condition", r.condition.clone());
    t.meta("break_at", r.break_at.as_str());
    t
}

/// One row per loop: margins, disk margins, closed-loop eigenvalue summary.
pub fn margins_table(r: &MarginReport) -> Table {
    let m = loop_rows(
        &r.condition,
        &r.loops,
        Some(&r.multiloop_disk),
        Some(&r.eigen),
    );
    described(m, r)
}

/// The margins table's columns of a study with `[analysis.sim_margins]`, which
/// requirements may name.
pub const SIM_MARGIN_COLUMNS: [&str; 7] = [
    "sim_gm_low_db",
    "sim_gm_low_freq_hz",
    "sim_gm_high_db",
    "sim_gm_high_freq_hz",
    "sim_delay_margin_s",
    "sim_delay_freq_hz",
    "sim_pm_deg",
];

/// The margins table `t` with the time-domain margins of the loops in `m` as columns
/// (`sim_gm_low_db`, `sim_gm_high_db`, `sim_delay_margin_s`, `sim_pm_deg` and the
/// frequencies at each margin), matched by the `loop` column; a loop not tested, or
/// whose unmodified loop failed the test, has them null.
pub fn with_sim_margins(mut t: Table, m: &[crate::sim::time_margins::SimMargins]) -> Table {
    use crate::sim::time_margins::SimMargins;
    let loops: Vec<String> = match t.columns.iter().find(|c| c.0 == "loop") {
        Some((_, _, Str(v))) => v.clone(),
        _ => return t,
    };
    let of = |l: &str| m.iter().find(|s| s.loop_name == l && s.nominal_stable);
    type Pick = fn(&SimMargins) -> Option<f64>;
    let cols: [(&str, &str, Pick); SIM_MARGIN_COLUMNS.len()] = [
        ("sim_gm_low_db", "dB", |s| {
            s.gm_low_db.as_ref().map(|b| b.value)
        }),
        ("sim_gm_low_freq_hz", "Hz", |s| {
            s.gm_low_db.as_ref().and_then(|b| b.freq_hz)
        }),
        ("sim_gm_high_db", "dB", |s| {
            s.gm_high_db.as_ref().map(|b| b.value)
        }),
        ("sim_gm_high_freq_hz", "Hz", |s| {
            s.gm_high_db.as_ref().and_then(|b| b.freq_hz)
        }),
        ("sim_delay_margin_s", "s", |s| {
            s.delay_margin_s.as_ref().map(|b| b.value)
        }),
        ("sim_delay_freq_hz", "Hz", |s| {
            s.delay_margin_s.as_ref().and_then(|b| b.freq_hz)
        }),
        ("sim_pm_deg", "deg", |s| s.pm_deg),
    ];
    debug_assert!(cols.iter().zip(SIM_MARGIN_COLUMNS).all(|(c, n)| c.0 == n));
    for (name, unit, pick) in cols {
        let v = loops.iter().map(|l| of(l).and_then(pick)).collect();
        t.col(name, unit, F64(v));
    }
    t
}

/// The margins table's rows for `loops`; without a multi-loop disk margin or
/// eigenvalues (a measured loop) those columns are left out.
fn loop_rows(
    condition: &str,
    loops: &[LoopMargins],
    multiloop_disk: Option<&DiskMargin>,
    eigen: Option<&EigenSummary>,
) -> Table {
    let n = loops.len();
    let mut m = Table::new();
    m.col("condition", "", Runs(vec![(condition.to_string(), n)]))
        .col(
            "loop",
            "",
            Str(loops.iter().map(|l| l.loop_name.clone()).collect()),
        );
    for spec in &MARGIN_METRICS {
        let vals = match spec.source {
            Source::Loop(f) => loops.iter().map(f).collect(),
            Source::MultiLoop(f) => match multiloop_disk {
                Some(d) => vec![Some(f(d)); n],
                None => continue,
            },
            Source::Eigen(f) => match eigen {
                Some(e) => vec![Some(f(e)); n],
                None => continue,
            },
            Source::Mode(_) => continue,
        };
        // The verdict column goes before the eigenvalue metrics it summarizes.
        if let (Source::Eigen(_), Some(e)) = (spec.source, eigen) {
            if m.columns.iter().all(|c| c.0 != "cl_stable") {
                m.col("cl_stable", "", Bool(vec![e.stable; n]));
            }
        }
        m.col(spec.name, spec.unit, F64(vals));
    }
    m
}

/// The tables of a loop brought from elsewhere ([`crate::frequency::anyloop`]): the
/// margins table (the columns of `flexmc margins`; a measured loop has no multi-loop
/// or closed-loop columns), every crossing (kind `gain` or `phase`, with the PM of a
/// gain crossing and the gain change −|L| dB that brings a phase crossing to −1), the
/// skewed disk margins, and the responses on the analysis grid (the columns of
/// `flexmc margins --response`).
pub fn loop_report_tables(r: &LoopReport) -> [Table; 4] {
    let condition = r
        .meta
        .iter()
        .find(|(k, _)| k == "condition")
        .map_or(String::new(), |(_, v)| v.clone());
    let describe = |mut t: Table| {
        stamp(&mut t);
        t.meta("loop_file", r.source.clone());
        t.meta("form", r.form.clone());
        t.meta(
            "feedback",
            match r.feedback {
                Feedback::Negative => "negative",
                Feedback::Positive => "positive",
            },
        );
        for (k, v) in &r.meta {
            t.meta(k, v.clone());
        }
        t
    };
    let margins = loop_rows(
        &condition,
        &r.loops,
        r.multiloop_disk.as_ref(),
        r.eigen.as_ref(),
    );
    let mut c = Table::new();
    let (mut lp, mut kind) = (Vec::new(), Vec::new());
    let (mut f, mut g, mut ph, mut pm, mut gm) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for l in &r.loops {
        let mut all: Vec<(&str, &Crossing)> = l
            .classical
            .gain_crossings
            .iter()
            .map(|c| ("gain", c))
            .chain(l.classical.phase_crossings.iter().map(|c| ("phase", c)))
            .collect();
        all.sort_by(|a, b| a.1.freq_rad_s.total_cmp(&b.1.freq_rad_s));
        for (k, x) in all {
            lp.push(l.loop_name.clone());
            kind.push(k.to_string());
            f.push(Some(x.freq_rad_s / std::f64::consts::TAU));
            g.push(Some(x.gain_db));
            ph.push(Some(x.phase_deg));
            pm.push((k == "gain").then(|| pm_of(x)));
            gm.push((k == "phase").then_some(-x.gain_db));
        }
    }
    c.col("loop", "", Str(lp))
        .col("kind", "", Str(kind))
        .col("freq_hz", "Hz", F64(f))
        .col("gain_db", "dB", F64(g))
        .col("phase_deg", "deg", F64(ph))
        .col("pm_deg", "deg", F64(pm))
        .col("gm_db", "dB", F64(gm));
    let mut d = Table::new();
    let sk = &r.skewed;
    let col = |f: &dyn Fn(&SkewedDisk) -> f64| F64(sk.iter().map(|s| Some(f(&s.disk))).collect());
    d.col(
        "loop",
        "",
        Str(sk.iter().map(|s| s.loop_name.clone()).collect()),
    )
    .col("sigma", "", col(&|d| d.sigma))
    .col("alpha", "", col(&|d| d.alpha))
    .col("gain_low", "", col(&|d| d.gain_low))
    .col("gain_high", "", col(&|d| d.gain_high))
    .col("gain_low_db", "dB", col(&|d| d.gain_low_db))
    .col("gain_high_db", "dB", col(&|d| d.gain_high_db))
    .col("phase_deg", "deg", col(&|d| d.phase_deg))
    .col("freq_hz", "Hz", col(&|d| d.freq_hz));
    let rs = response_rows(&condition, &r.responses);
    [margins, c, d, rs].map(describe)
}

/// One row per (loop, mode): frequency, peak, phase, class and PM.
pub fn modes_table(r: &MarginReport) -> Table {
    let mut md = Table::new();
    let mm = &r.modes;
    md.col("condition", "", Runs(vec![(r.condition.clone(), mm.len())]))
        .col(
            "loop",
            "",
            Str(mm.iter().map(|x| x.loop_name.clone()).collect()),
        )
        .col("mode", "", Str(mm.iter().map(|x| x.mode.clone()).collect()))
        .col(
            "kind",
            "",
            Str(mm.iter().map(|x| x.kind.as_str().into()).collect()),
        );
    for spec in &MODE_METRICS {
        let Source::Mode(f) = spec.source else {
            continue;
        };
        // The stabilization class stands before the mode's phase margin it explains.
        if spec.name == "pm_deg" {
            md.col(
                "class",
                "",
                Str(mm.iter().map(|x| x.class.as_str().into()).collect()),
            );
        }
        md.col(spec.name, spec.unit, F64(mm.iter().map(f).collect()));
    }
    described(md, r)
}

/// The open-loop responses in long form (2,000+ rows per loop: datasets leave it out).
pub fn response_table(r: &MarginReport) -> Table {
    described(response_rows(&r.condition, &r.responses), r)
}

/// Columns condition, loop, freq_hz, gain_db, phase_deg: one row per loop and frequency.
fn response_rows(condition: &str, responses: &[LoopResponse]) -> Table {
    let mut rs = Table::new();
    let (mut lp, mut nr) = (Vec::new(), 0);
    let (mut fr, mut g, mut ph) = (Vec::new(), Vec::new(), Vec::new());
    for resp in responses {
        let n = resp.freq_hz.len();
        lp.push((resp.loop_name.clone(), n));
        nr += n;
        fr.extend(resp.freq_hz.iter().map(|x| Some(*x)));
        g.extend(resp.gain_db.iter().map(|x| Some(*x)));
        ph.extend(resp.phase_deg.iter().map(|x| Some(*x)));
    }
    rs.col("condition", "", Runs(vec![(condition.to_string(), nr)]))
        .col("loop", "", Runs(lp))
        .col("freq_hz", "Hz", F64(fr))
        .col("gain_db", "dB", F64(g))
        .col("phase_deg", "deg", F64(ph));
    rs
}

/// A time history as a table: one column per channel (with its unit), the run
/// description as file metadata.
pub fn time_history_table(th: &TimeHistory) -> Table {
    let mut t = Table::new();
    for ((n, u), c) in th.names.iter().zip(&th.units).zip(&th.columns) {
        t.col(n, u, Values::F64(c.iter().map(|x| Some(*x)).collect()));
    }
    for (k, v) in &th.metadata {
        t.meta(k, v.clone());
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The metric lists that requirements are validated against at load are
    /// exactly the numeric columns the tables have.
    #[test]
    fn metric_lists_are_the_numeric_columns_of_the_tables() {
        let v = crate::model::vehicle::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/dispersions/vehicles/greensite-maxq.toml"
        )))
        .unwrap();
        let ctrl = v.control().unwrap().clone();
        let grid = crate::frequency::margins::GridOptions {
            f_min_hz: 0.01,
            f_max_hz: 50.0,
            n_points: 200,
        };
        let r = crate::frequency::analysis::analyze(
            &v.condition(0).unwrap().with_control(&ctrl),
            Default::default(),
            &grid,
        )
        .unwrap();
        let (m, md, _) = report_tables(&r);
        let numeric = |t: &Table| -> Vec<String> {
            t.columns
                .iter()
                .filter(|c| matches!(c.2, Values::F64(_)))
                .map(|c| c.0.clone())
                .collect()
        };
        let names = |l: &[crate::frequency::metrics::MetricSpec]| -> Vec<String> {
            l.iter().map(|s| s.name.to_string()).collect()
        };
        assert_eq!(numeric(&m), names(&MARGIN_METRICS));
        assert_eq!(numeric(&md), names(&MODE_METRICS));
    }
}
