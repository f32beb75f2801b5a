//! `flexmc sim-response`: one loop's broken-loop frequency response measured from the
//! nonlinear simulation by injected sinusoids (a sinestream), written as the table
//! `flexmc loop-margins` reads (freq_hz, <loop>_re, <loop>_im).

use std::path::PathBuf;

use anyhow::Result;

use flexmc::dataset::table::{Table, Values};
use flexmc::sim::response::{sim_response, SineStream};
use flexmc::sim::simulate::IntegratorDef;

use super::*;

/// The arguments of `flexmc sim-response`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Vehicle file, a study file (its first flight condition unless --condition), or a
    /// flight definition (with --t).
    pub target: PathBuf,
    #[arg(long)]
    pub condition: Option<String>,
    /// The loop broken (pitch, yaw, roll), the others closed.
    #[arg(long = "loop")]
    pub loop_name: String,
    /// Injection frequencies, Hz, comma-separated.
    #[arg(long, value_delimiter = ',', conflicts_with = "log_freq_hz")]
    pub freq_hz: Vec<f64>,
    /// Log-spaced frequencies F0:F1:N, Hz.
    #[arg(long)]
    pub log_freq_hz: Option<String>,
    /// Injection amplitude at the loop command, rad.
    #[arg(long, default_value_t = 1e-3)]
    pub amplitude_rad: f64,
    /// Settling before measuring: at least this many seconds (and 4 periods).
    #[arg(long, default_value_t = 20.0)]
    pub settle_s: f64,
    /// Periods per measurement block (blocks repeat until two in a row agree to 1e-4).
    #[arg(long, default_value_t = 4)]
    pub periods: usize,
    /// Longest simulated time per frequency, s.
    #[arg(long, default_value_t = 2000.0)]
    pub max_s: f64,
    /// RK4 step, s.
    #[arg(long, default_value_t = 1e-3)]
    pub dt: f64,
    /// The response table (Parquet).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub model: super::ModelArgs,
}

/// F0:F1:N as N log-spaced frequencies.
fn log_freqs(s: &str) -> Result<Vec<f64>> {
    let p: Vec<&str> = s.split(':').collect();
    anyhow::ensure!(p.len() == 3, "--log-freq-hz wants F0:F1:N, got '{s}'");
    let f0: f64 = p[0].parse()?;
    let f1: f64 = p[1].parse()?;
    let n: usize = p[2].parse()?;
    anyhow::ensure!(
        f0 > 0.0 && f1 > f0 && n >= 2,
        "--log-freq-hz needs 0 < F0 < F1 and N >= 2, got '{s}'"
    );
    let hz = 1.0 / std::f64::consts::TAU;
    Ok(flexmc::frequency::response::log_grid_rad_s(f0, f1, n)
        .into_iter()
        .map(|w| w * hz)
        .collect())
}

pub fn run(args: Args) -> Result<()> {
    let freqs = match &args.log_freq_hz {
        Some(s) => log_freqs(s)?,
        None => args.freq_hz.clone(),
    };
    anyhow::ensure!(
        !freqs.is_empty(),
        "give the frequencies: --freq-hz F,F,... or --log-freq-hz F0:F1:N"
    );
    let (v, k) = target_condition(&args.target, args.condition.as_deref(), args.model)?;
    let c = v.condition(k)?;
    let mut s = SineStream::new(freqs, args.amplitude_rad);
    s.settle_s = args.settle_s;
    s.periods = args.periods;
    s.max_s = args.max_s;
    s.integrator = IntegratorDef::Rk4 { dt_s: args.dt };
    let t0 = std::time::Instant::now();
    let got = sim_response(&c, &args.loop_name, &s, "command line")?;
    let wall = t0.elapsed().as_secs_f64();
    let lp = &args.loop_name;
    let mut text = format!(
        "{} / {}: loop {lp} broken at its command, {} rad injected\n{:>10} {:>10} {:>10} {:>12} {:>12}\n",
        v.name(),
        c.name(),
        args.amplitude_rad,
        "freq Hz",
        "gain dB",
        "phase deg",
        "|e| rad",
        "simulated s"
    );
    let simulated: f64 = got.iter().map(|m| m.simulated_s).sum();
    for m in &got {
        let l = nalgebra::Complex::new(m.l_re, m.l_im);
        text += &format!(
            "{:>10.4} {:>10.3} {:>10.2} {:>12.3e} {:>12.0}\n",
            m.freq_hz,
            20.0 * l.norm().log10(),
            l.arg().to_degrees(),
            m.e_amplitude_rad,
            m.simulated_s
        );
    }
    let mut t = Table::new();
    t.col(
        "freq_hz",
        "Hz",
        Values::F64(got.iter().map(|m| Some(m.freq_hz)).collect()),
    );
    t.col(
        &format!("{lp}_re"),
        "",
        Values::F64(got.iter().map(|m| Some(m.l_re)).collect()),
    );
    t.col(
        &format!("{lp}_im"),
        "",
        Values::F64(got.iter().map(|m| Some(m.l_im)).collect()),
    );
    t.meta("vehicle", v.name())
        .meta("condition", c.name())
        .meta("loop", lp.as_str())
        .meta("amplitude_rad", args.amplitude_rad.to_string())
        .meta(
            "measured",
            "flexmc sim-response: nonlinear simulation, sinestream at the loop command",
        );
    flexmc::dataset::table::stamp(&mut t);
    t.write(&args.out)?;
    text += &format!(
        "{} frequencies, {simulated:.0} s simulated in {wall:.2} s wall ({:.3} s per frequency point) -> {}",
        got.len(),
        wall / got.len() as f64,
        args.out.display()
    );
    out!("{text}");
    Ok(())
}
