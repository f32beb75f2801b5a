//! `flexmc sim-margins`: each loop's time-domain gain and delay margins in the
//! nonlinear closed loop (a gain factor or an added delay at the loop's command,
//! bisected until a pulse's response no longer dies out), printed and written as a
//! table with one row per loop.

use std::path::PathBuf;

use anyhow::Result;

use flexmc::dataset::table::{Table, Values};
use flexmc::sim::simulate::IntegratorDef;
use flexmc::sim::time_margins::{sim_margins, Bracketed, SimMarginOptions};

use super::*;

/// The arguments of `flexmc sim-margins`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Vehicle file, a study file (its first flight condition unless --condition), or a
    /// flight definition (with --t).
    pub target: PathBuf,
    #[arg(long)]
    pub condition: Option<String>,
    /// The loops to test (pitch, yaw, roll; repeatable); default every loop.
    #[arg(long = "loop")]
    pub loops: Vec<String>,
    /// Peak of the raised-cosine pulse injected at the loop command, rad.
    #[arg(long, default_value_t = 1e-3)]
    pub pulse_rad: f64,
    /// Duration of the pulse, s.
    #[arg(long, default_value_t = 0.5)]
    pub pulse_s: f64,
    /// Comparison window, s: at least half the period of the slowest oscillation near
    /// a margin.
    #[arg(long, default_value_t = 40.0)]
    pub window_s: f64,
    /// Windows per trial (the last two are compared).
    #[arg(long, default_value_t = 8)]
    pub windows: usize,
    /// Gain scan step, dB.
    #[arg(long, default_value_t = 2.0)]
    pub gain_step_db: f64,
    /// Largest gain change tried, dB.
    #[arg(long, default_value_t = 20.0)]
    pub max_gain_db: f64,
    /// Final gain bracket, dB.
    #[arg(long, default_value_t = 0.05)]
    pub gain_tol_db: f64,
    /// First added delay tried (then doubled), s.
    #[arg(long, default_value_t = 0.01)]
    pub delay_start_s: f64,
    /// Largest added delay tried, s.
    #[arg(long, default_value_t = 4.0)]
    pub max_delay_s: f64,
    /// Final delay bracket relative to the margin.
    #[arg(long, default_value_t = 0.005)]
    pub delay_tol: f64,
    /// RK4 step, s.
    #[arg(long, default_value_t = 1e-3)]
    pub dt: f64,
    /// The margins table (Parquet), one row per loop.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub model: super::ModelArgs,
}

pub fn run(args: Args) -> Result<()> {
    let (v, k) = target_condition(&args.target, args.condition.as_deref(), args.model)?;
    let c = v.condition(k)?;
    let o = SimMarginOptions {
        pulse_rad: args.pulse_rad,
        pulse_s: args.pulse_s,
        window_s: args.window_s,
        windows: args.windows,
        gain_step_db: args.gain_step_db,
        max_gain_db: args.max_gain_db,
        gain_tol_db: args.gain_tol_db,
        delay_start_s: args.delay_start_s,
        max_delay_s: args.max_delay_s,
        delay_tol: args.delay_tol,
        integrator: IntegratorDef::Rk4 { dt_s: args.dt },
        ..SimMarginOptions::default()
    };
    let t0 = std::time::Instant::now();
    let got = sim_margins(&c, &args.loops, &o, "command line")?;
    let wall = t0.elapsed().as_secs_f64();
    let mut text = format!(
        "{} / {}: time-domain margins, {} rad pulse over {} s, {} windows of {} s\n\
         {:<8} {:>9} {:>8} {:>9} {:>8} {:>9} {:>8} {:>8} {:>7} {:>11}\n",
        v.name(),
        c.name(),
        o.pulse_rad,
        o.pulse_s,
        o.windows,
        o.window_s,
        "loop",
        "GMlow dB",
        "at Hz",
        "GMhigh dB",
        "at Hz",
        "DM s",
        "at Hz",
        "PM deg",
        "trials",
        "simulated s"
    );
    let val = |b: &Option<Bracketed>, p: usize| opt(b.as_ref().map(|b| b.value), p);
    let hz = |b: &Option<Bracketed>| opt(b.as_ref().and_then(|b| b.freq_hz), 3);
    let mut simulated = 0.0;
    for m in &got {
        let all = [&m.gm_low_db, &m.gm_high_db, &m.delay_margin_s];
        let trials: usize = all
            .iter()
            .filter_map(|b| b.as_ref())
            .map(|b| b.trials)
            .sum();
        let sim_s: f64 = all
            .iter()
            .filter_map(|b| b.as_ref())
            .map(|b| b.simulated_s)
            .sum();
        simulated += sim_s;
        if !m.nominal_stable {
            text += &format!(
                "{:<8} the unmodified closed loop fails the test (unstable)\n",
                m.loop_name
            );
            continue;
        }
        text += &format!(
            "{:<8} {:>9} {:>8} {:>9} {:>8} {:>9} {:>8} {:>8} {:>7} {:>11.0}\n",
            m.loop_name,
            val(&m.gm_low_db, 3),
            hz(&m.gm_low_db),
            val(&m.gm_high_db, 3),
            hz(&m.gm_high_db),
            val(&m.delay_margin_s, 4),
            hz(&m.delay_margin_s),
            opt(m.pm_deg, 2),
            trials,
            sim_s
        );
    }
    text += &format!("{simulated:.0} s simulated in {wall:.1} s wall");
    if let Some(p) = &args.out {
        let mut t = Table::new();
        t.col(
            "loop",
            "",
            Values::Str(got.iter().map(|m| m.loop_name.clone()).collect()),
        );
        t.col(
            "nominal_stable",
            "",
            Values::Bool(got.iter().map(|m| m.nominal_stable).collect()),
        );
        let f = |g: &dyn Fn(&flexmc::sim::time_margins::SimMargins) -> Option<f64>| {
            Values::F64(got.iter().map(g).collect())
        };
        for (name, unit, pick) in [
            ("gm_low", "dB", 0usize),
            ("gm_high", "dB", 1),
            ("delay_margin", "s", 2),
        ] {
            let b = |m: &flexmc::sim::time_margins::SimMargins| {
                [&m.gm_low_db, &m.gm_high_db, &m.delay_margin_s][pick].clone()
            };
            let col = if unit == "s" {
                format!("{name}_s")
            } else {
                format!("{name}_db")
            };
            t.col(&col, unit, f(&|m| b(m).map(|b| b.value)));
            t.col(
                &format!("{col}_stable"),
                unit,
                f(&|m| b(m).map(|b| b.stable)),
            );
            t.col(
                &format!("{col}_unstable"),
                unit,
                f(&|m| b(m).map(|b| b.unstable)),
            );
            t.col(
                &format!("{name}_freq_hz"),
                "Hz",
                f(&|m| b(m).and_then(|b| b.freq_hz)),
            );
        }
        t.col("pm_deg", "deg", f(&|m| m.pm_deg));
        t.meta("vehicle", v.name())
            .meta("condition", c.name())
            .meta("pulse_rad", o.pulse_rad.to_string())
            .meta("window_s", o.window_s.to_string())
            .meta(
                "measured",
                "flexmc sim-margins: nonlinear simulation, gain and delay at the loop command",
            );
        flexmc::dataset::table::stamp(&mut t);
        t.write(p)?;
        text += &format!(" -> {}", p.display());
    }
    out!("{text}");
    Ok(())
}
