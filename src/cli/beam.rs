//! `flexmc beam`: free-free modes of a lumped-mass beam model, as vehicle-file
//! [[modes]] and [[gridpoints]] TOML.

use std::path::PathBuf;

use anyhow::Result;

use super::*;

/// The arguments of `flexmc beam`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    pub beam: PathBuf,
    /// Number of elastic modes to keep.
    #[arg(long)]
    pub modes: usize,
    /// Modal damping ratio written for every mode.
    #[arg(long, default_value_t = 0.005)]
    pub damping: f64,
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        beam,
        modes,
        damping,
        out,
    } = args;
    anyhow::ensure!(
        damping.is_finite() && damping >= 0.0,
        "--damping must be a non-negative number"
    );
    let b = flexmc::model::beam::load(&beam, modes)?;
    write_atomic(&out, flexmc::model::beam::to_toml(&b, damping).as_bytes())?;
    for m in &b.modes {
        out!("{:<14} {:>10.4} Hz", m.name, m.freq_hz);
    }
    eprintln!(
        "{} rigid-body modes removed; {} elastic modes -> {}",
        b.rigid_removed,
        b.modes.len(),
        out.display()
    );
    Ok(())
}
