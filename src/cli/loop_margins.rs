//! `flexmc loop-margins`: margins of a loop from elsewhere — a state space (the JSON
//! `flexmc linearize --loops` writes, or TOML with the same fields), transfer
//! functions, or a measured frequency response (CSV/Parquet).

use std::path::PathBuf;

use anyhow::Result;

use flexmc::frequency::anyloop::{margins_of, Feedback, LoopOptions, LoopReport};
use flexmc::frequency::margins::GridOptions;
use flexmc::model::loops::LoopInput;

use super::opt;

/// Feedback sign on the command line.
#[derive(clap::ValueEnum, Clone, Copy)]
pub enum Sign {
    /// u = −y (critical point −1).
    Negative,
    /// u = +y (critical point +1).
    Positive,
}

/// The arguments of `flexmc loop-margins`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The loop: .json/.toml (state space A, B, C, D[, E] or transfer functions) or
    /// .csv/.parquet (frequency response: freq_hz or freq_rad_s, and per loop
    /// <loop>_re/<loop>_im or <loop>_gain_db/<loop>_phase_deg).
    pub file: PathBuf,
    /// How the loop closes.
    #[arg(long, value_enum, default_value = "negative")]
    pub sign: Sign,
    /// Skews of the disk margins, comma-separated (−1 the disk of T, 0 balanced, 1
    /// the disk of S; any value).
    #[arg(long, default_value = "-1,0,1", allow_hyphen_values = true)]
    pub sigma: String,
    /// Print every gain and phase crossing of every loop.
    #[arg(long)]
    pub all_crossings: bool,
    /// The margins table (the columns of `flexmc margins --out`) as Parquet.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Every crossing (loop, kind gain/phase, freq_hz, gain_db, phase_deg, pm_deg,
    /// gm_db) as Parquet.
    #[arg(long)]
    pub crossings: Option<PathBuf>,
    /// The skewed disk margins (loop, sigma, alpha, gain and phase ranges) as Parquet.
    #[arg(long)]
    pub disks: Option<PathBuf>,
    /// L on the analysis grid (loop, freq_hz, gain_db, phase_deg) as Parquet.
    #[arg(long)]
    pub response: Option<PathBuf>,
    /// The whole report as JSON (a margin of +∞, no crossing of its kind, is null).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Lowest analysis frequency, Hz (with --f-max-hz; default: from the loop).
    #[arg(long, requires = "f_max_hz", allow_negative_numbers = true)]
    pub f_min_hz: Option<f64>,
    /// Highest analysis frequency, Hz.
    #[arg(long, requires = "f_min_hz", allow_negative_numbers = true)]
    pub f_max_hz: Option<f64>,
    /// Log-spaced analysis points between them.
    #[arg(long, default_value_t = 2000)]
    pub points: usize,
    /// Padé order of the delays in the closed-loop eigenvalues.
    #[arg(long, default_value_t = 4)]
    pub pade_order: usize,
}

pub fn run(args: Args) -> Result<()> {
    let input = LoopInput::load(&args.file)?;
    let sigmas = args
        .sigma
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| anyhow::anyhow!("--sigma: '{}' is not a number", s.trim()))
        })
        .collect::<Result<Vec<f64>>>()?;
    let grid = match (args.f_min_hz, args.f_max_hz) {
        (Some(f_min_hz), Some(f_max_hz)) => Some(GridOptions {
            f_min_hz,
            f_max_hz,
            n_points: args.points,
        }),
        _ => None,
    };
    let opts = LoopOptions {
        feedback: match args.sign {
            Sign::Negative => Feedback::Negative,
            Sign::Positive => Feedback::Positive,
        },
        sigmas,
        grid,
        pade_order: args.pade_order,
    };
    let r = margins_of(&input, &opts)?;
    print(&r, args.all_crossings);
    let tables = flexmc::dataset::tables::loop_report_tables(&r);
    for (table, path) in
        tables
            .into_iter()
            .zip([args.out, args.crossings, args.disks, args.response])
    {
        if let Some(p) = path {
            table.write(&p)?;
            eprintln!("wrote {} ({} rows)", p.display(), table.n_rows());
        }
    }
    if let Some(p) = args.json {
        super::write_atomic(&p, serde_json::to_string_pretty(&r)?.as_bytes())?;
        eprintln!("wrote {}", p.display());
    }
    Ok(())
}

fn print(r: &LoopReport, all: bool) {
    let sign = match r.feedback {
        Feedback::Negative => "negative",
        Feedback::Positive => "positive",
    };
    out!(
        "{} ({}, {} feedback, {} frequencies)",
        r.source,
        r.form.replace('_', " "),
        sign,
        r.n_grid
    );
    out!(
        "{:<14} {:>9} {:>9} {:>9} {:>9} {:>8} {:>9} {:>10} {:>8} {:>8}",
        "loop",
        "GMlow dB",
        "@ Hz",
        "GMhigh dB",
        "@ Hz",
        "PM deg",
        "@ Hz",
        "DM s",
        "disk α",
        "disk dB"
    );
    for l in &r.loops {
        let c = &l.classical;
        out!(
            "{:<14} {:>9} {:>9} {:>9} {:>9} {:>8} {:>9} {:>10} {:>8.4} {:>8.3}",
            l.loop_name,
            opt(c.gm_low_db, 3),
            opt(c.gm_low_freq_hz, 4),
            opt(c.gm_high_db, 3),
            opt(c.gm_high_freq_hz, 4),
            opt(c.pm_deg, 3),
            opt(c.pm_freq_hz, 4),
            opt(c.delay_margin_s, 5),
            l.disk.alpha,
            l.disk.gain_db
        );
        if all {
            for x in &c.gain_crossings {
                out!(
                    "    gain crossing  {:>12.6} Hz  phase {:>10.4} deg  PM {:>9.4} deg",
                    x.freq_rad_s / std::f64::consts::TAU,
                    x.phase_deg,
                    flexmc::frequency::margins::pm_of(x)
                );
            }
            for x in &c.phase_crossings {
                out!(
                    "    phase crossing {:>12.6} Hz  gain {:>10.4} dB   GM {:>9.4} dB",
                    x.freq_rad_s / std::f64::consts::TAU,
                    x.gain_db,
                    -x.gain_db
                );
            }
        }
    }
    if let Some(d) = &r.multiloop_disk {
        out!(
            "multi-loop disk margin: α {:.4}, ±{:.3} dB, ±{:.2} deg at {:.4} Hz",
            d.alpha,
            d.gain_db,
            d.phase_deg,
            d.freq_hz
        );
    }
    out!("skewed disk margins:");
    for s in &r.skewed {
        let d = &s.disk;
        out!(
            "  {:<14} σ {:>5.2}: α {:.4}, gain {:.4} to {:.4} ({:.3} to {:.3} dB), phase ±{:.2} deg at {:.4} Hz",
            s.loop_name,
            d.sigma,
            d.alpha,
            d.gain_low,
            d.gain_high,
            d.gain_low_db,
            d.gain_high_db,
            d.phase_deg,
            d.freq_hz
        );
    }
    match &r.eigen {
        Some(e) => out!(
            "closed loop: {} (max Re {:.4e} 1/s, least damping {:.4} at {:.4} Hz, {} states)",
            if e.stable { "stable" } else { "UNSTABLE" },
            e.max_real,
            e.min_damping,
            e.min_damping_freq_hz,
            e.n_states
        ),
        None => {
            out!("closed loop: not known from a measured response (disk margins assume it stable)")
        }
    }
}
