//! Thin command-line front end; all work happens in the library.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use flexmc::analysis::freq;
use flexmc::dynamics::linear::{self, LinearOptions};
use flexmc::vehicle;

#[derive(Parser)]
#[command(
    name = "flexmc",
    version,
    about = "Monte Carlo dispersion engine for flexible launch vehicles"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Print a vehicle's derived quantities, its linear model's states and poles.
    Show {
        vehicle: PathBuf,
        #[arg(long)]
        condition: Option<String>,
        /// Lock every hinge (the plant with the servos holding).
        #[arg(long)]
        lock_effectors: bool,
    },
    /// Write the analytic linear descriptor model as JSON (E, A, B, C, D row-major).
    Linearize {
        vehicle: PathBuf,
        #[arg(long)]
        condition: Option<String>,
        #[arg(long)]
        out: PathBuf,
        /// Lock every hinge (the plant with the servos holding).
        #[arg(long)]
        lock_effectors: bool,
    },
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Show {
            vehicle,
            condition,
            lock_effectors,
        } => show(&vehicle, condition.as_deref(), lock_effectors),
        Cmd::Linearize {
            vehicle,
            condition,
            out,
            lock_effectors,
        } => {
            let v = vehicle::load(&vehicle)?;
            let k = v.condition_index(condition.as_deref())?;
            let m = linear::assemble(&v, k, LinearOptions { lock_effectors })?;
            let text = serde_json::to_string(&m.to_json())?;
            write_atomic(&out, text.as_bytes())?;
            eprintln!(
                "{}: {} states, {} inputs, {} outputs -> {}",
                m.condition,
                m.n_states(),
                m.inputs.len(),
                m.outputs.len(),
                out.display()
            );
            Ok(())
        }
    }
}

/// Writes through a temporary file and a rename, so a failure never leaves a
/// half-written output behind.
fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp-flexmc");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

fn show(path: &std::path::Path, condition: Option<&str>, lock_effectors: bool) -> Result<()> {
    let v = vehicle::load(path)?;
    let k = v.condition_index(condition)?;
    println!("vehicle  {}  ({})", v.def.name, v.source);
    println!("condition {}", v.def.conditions[k].name);
    println!("m_T      {:.6e} kg", v.m_total);
    let c = v.cm_struct;
    println!(
        "CM       [{:.6}, {:.6}, {:.6}] m (structural frame)",
        c.x, c.y, c.z
    );
    let j = v.j_total;
    println!(
        "J_T      diag [{:.6e}, {:.6e}, {:.6e}] kg m^2",
        j[(0, 0)],
        j[(1, 1)],
        j[(2, 2)]
    );
    let a = linear::thrust_accel(&v, k);
    println!("a_B      [{:.4}, {:.4}, {:.4}] m/s^2", a.x, a.y, a.z);
    for w in &v.warnings {
        println!("warning: {w}");
    }
    let m = linear::assemble(&v, k, LinearOptions { lock_effectors })?;
    println!(
        "linear model: {} states, {} inputs, {} outputs",
        m.n_states(),
        m.inputs.len(),
        m.outputs.len()
    );
    println!(
        "states:  {}",
        m.states
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "inputs:  {}",
        m.inputs
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "outputs: {}",
        m.outputs
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!("open-loop poles (rad/s):");
    for p in freq::poles(&m)? {
        if p.im >= 0.0 {
            let wn = p.norm();
            let zeta = if wn > 0.0 { -p.re / wn } else { 0.0 };
            println!(
                "  {:>12.5} {:+12.5}j   |s| = {:9.4}  zeta = {:8.5}",
                p.re, p.im, wn, zeta
            );
        }
    }
    Ok(())
}
