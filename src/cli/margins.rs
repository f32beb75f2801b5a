//! `flexmc margins`: stability margins of every loop, flex/slosh mode peaks, disk
//! margins and closed-loop eigenvalues.

use std::path::PathBuf;

use anyhow::{Context, Result};

use flexmc::model::vehicle;

use super::*;

/// The arguments of `flexmc margins`.
#[derive(clap::Args)]
pub struct Args {
    pub vehicle: PathBuf,
    #[arg(long)]
    pub condition: Option<String>,
    /// Break the loops at each actuator command instead of each axis command.
    #[arg(long)]
    pub at_actuators: bool,
    /// Per-loop margins as Parquet.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Per-(loop, mode) flex and slosh table as Parquet.
    #[arg(long)]
    pub modes: Option<PathBuf>,
    /// Open-loop responses (loop, freq_hz, gain_db, phase_deg) as Parquet, for Nichols plots.
    #[arg(long)]
    pub response: Option<PathBuf>,
    /// Also time the whole per-sample analysis (assembly, kernel, every loop on the
    /// full grid, mode peaks, disk margins, closed-loop eigenvalues) over N
    /// repetitions on this thread and print the figures.
    #[arg(long, value_name = "N")]
    pub timing: Option<usize>,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        vehicle,
        condition,
        at_actuators,
        out,
        modes,
        response,
        timing,
    } = args;
    margins(
        &vehicle,
        condition.as_deref(),
        at_actuators,
        [out, modes, response],
        timing,
    )
}

fn margins(
    path: &std::path::Path,
    condition: Option<&str>,
    at_actuators: bool,
    outs: [Option<PathBuf>; 3],
    timing: Option<usize>,
) -> Result<()> {
    use flexmc::frequency::loops::BreakAt;
    use flexmc::frequency::margins::{analyze, GridOptions};
    let v = vehicle::load(path)?;
    let k = v.condition_index(condition)?;
    let def = v
        .def
        .control
        .as_ref()
        .with_context(|| format!("{}: no [control] section", v.source))?;
    let ctrl = flexmc::model::control::validate(&v, def)?;
    let at = if at_actuators {
        BreakAt::Actuators
    } else {
        BreakAt::Axes
    };
    let r = analyze(&v, k, &ctrl, at, &GridOptions::default())?;
    if let Some(n) = timing {
        anyhow::ensure!(n > 0, "--timing: the repetition count must be at least 1");
        let mut times = Vec::with_capacity(n);
        for _ in 0..n {
            let t0 = std::time::Instant::now();
            std::hint::black_box(analyze(&v, k, &ctrl, at, &GridOptions::default())?);
            times.push(t0.elapsed().as_secs_f64());
        }
        times.sort_by(|a, b| a.total_cmp(b));
        let mean = times.iter().sum::<f64>() / n as f64;
        out!(
            "timing: {n} repetitions, per sample mean {:.3} ms, median {:.3} ms, min {:.3} ms",
            1e3 * mean,
            1e3 * times[n / 2],
            1e3 * times[0]
        );
    }
    out!(
        "{} / {}  (loops broken at {})",
        r.vehicle,
        r.condition,
        r.break_at
    );
    out!(
        "{:<14} {:>9} {:>8} {:>9} {:>8} {:>8} {:>8} {:>9} {:>8} {:>8} {:>8}",
        "loop",
        "GMlow dB",
        "at Hz",
        "GMhigh dB",
        "at Hz",
        "PM deg",
        "at Hz",
        "DM s",
        "disk a",
        "dGM dB",
        "dPM deg"
    );
    for l in &r.loops {
        let c = &l.classical;
        out!(
            "{:<14} {:>9} {:>8} {:>9} {:>8} {:>8} {:>8} {:>9} {:>8.4} {:>8.2} {:>8.2}",
            l.loop_name,
            opt(c.gm_low_db, 2),
            opt(c.gm_low_freq_hz, 3),
            opt(c.gm_high_db, 2),
            opt(c.gm_high_freq_hz, 3),
            opt(c.pm_deg, 2),
            opt(c.pm_freq_hz, 3),
            opt(c.delay_margin_s, 4),
            l.disk.alpha,
            l.disk.gain_db,
            l.disk.phase_deg
        );
    }
    let m = &r.multiloop_disk;
    out!(
        "multi-loop disk margin: alpha {:.4}, +/-{:.2} dB, +/-{:.2} deg at {:.3} Hz",
        m.alpha,
        m.gain_db,
        m.phase_deg,
        m.freq_hz
    );
    out!(
        "{:<14} {:<14} {:>9} {:>10} {:>9} {:<17} {:>8}",
        "loop",
        "mode",
        "freq Hz",
        "peak dB",
        "phase",
        "class",
        "PM deg"
    );
    for md in &r.modes {
        out!(
            "{:<14} {:<14} {:>9.4} {:>10.2} {:>9.1} {:<17} {:>8}",
            md.loop_name,
            md.mode,
            md.freq_hz,
            md.peak_gain_db,
            md.phase_deg,
            md.class,
            opt(md.pm_deg, 1)
        );
    }
    let e = &r.eigen;
    out!(
        "closed loop: {} states, stable {}, max Re {:.4e} 1/s, min damping {:.4} at {:.3} Hz",
        e.n_states,
        e.stable,
        e.max_real,
        e.min_damping,
        e.min_damping_freq_hz
    );
    let (tm, tmd, tr) = flexmc::dataset::tables::report_tables(&r);
    for (table, path) in [tm, tmd, tr].iter_mut().zip(outs) {
        if let Some(p) = path {
            table.meta("vehicle_file", v.source.clone());
            table.write(&p)?;
            eprintln!("wrote {} ({} rows)", p.display(), table.n_rows());
        }
    }
    Ok(())
}
