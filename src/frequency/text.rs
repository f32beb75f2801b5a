//! The text form of a margins report: the table `flexmc margins` prints.

use std::fmt;

use super::margins::MarginReport;

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or("-".to_string(), |x| format!("{x:.prec$}"))
}

/// Per loop: classical margins with their frequencies, the gain margins over every
/// crossing (mode windows included; `inf`: no such crossing), delay margin and disk
/// margin; the multi-loop disk margin; per (loop, mode): peak, phase and class; the
/// closed-loop eigenvalue summary (lines without a trailing newline).
impl fmt::Display for MarginReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        loops(self, f)?;
        modes(self, f)?;
        eigen(self, f)
    }
}

/// The margins report without its mode table (`flexmc margins --brief`).
pub struct Brief<'a>(pub &'a MarginReport);

impl fmt::Display for Brief<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        loops(self.0, f)?;
        eigen(self.0, f)
    }
}

fn loops(s: &MarginReport, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    writeln!(
        f,
        "{} / {}  (loops broken at {})",
        s.vehicle, s.condition, s.break_at
    )?;
    writeln!(
        f,
        "{:<14} {:>9} {:>8} {:>9} {:>8} {:>9} {:>9} {:>8} {:>8} {:>9} {:>8} {:>8} {:>8}",
        "loop",
        "GMlow dB",
        "at Hz",
        "GMhigh dB",
        "at Hz",
        "GMlowAll",
        "GMhighAll",
        "PM deg",
        "at Hz",
        "DM s",
        "disk a",
        "dGM dB",
        "dPM deg"
    )?;
    for l in &s.loops {
        let c = &l.classical;
        writeln!(
            f,
            "{:<14} {:>9} {:>8} {:>9} {:>8} {:>9} {:>9} {:>8} {:>8} {:>9} {:>8.4} {:>8.2} {:>8.2}",
            l.loop_name,
            opt(c.gm_low_db, 2),
            opt(c.gm_low_freq_hz, 3),
            opt(c.gm_high_db, 2),
            opt(c.gm_high_freq_hz, 3),
            opt(c.gm_low_all_db, 2),
            opt(c.gm_high_all_db, 2),
            opt(c.pm_deg, 2),
            opt(c.pm_freq_hz, 3),
            opt(c.delay_margin_s, 4),
            l.disk.alpha,
            l.disk.gain_db,
            l.disk.phase_deg
        )?;
    }
    let m = &s.multiloop_disk;
    writeln!(
        f,
        "multi-loop disk margin: alpha {:.4}, +/-{:.2} dB, +/-{:.2} deg at {:.3} Hz",
        m.alpha, m.gain_db, m.phase_deg, m.freq_hz
    )
}

fn modes(s: &MarginReport, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    writeln!(
        f,
        "{:<14} {:<14} {:>9} {:>10} {:>9} {:<17} {:>8}",
        "loop", "mode", "freq Hz", "peak dB", "phase", "class", "PM deg"
    )?;
    for md in &s.modes {
        writeln!(
            f,
            "{:<14} {:<14} {:>9.4} {:>10.2} {:>9.1} {:<17} {:>8}",
            md.loop_name,
            md.mode,
            md.freq_hz,
            md.peak_gain_db,
            md.phase_deg,
            md.class,
            opt(md.pm_deg, 1)
        )?;
    }
    Ok(())
}

fn eigen(s: &MarginReport, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    let e = &s.eigen;
    write!(
        f,
        "closed loop: {} states, stable {}, max Re {:.4e} 1/s, min damping {:.4} at {:.3} Hz",
        e.n_states, e.stable, e.max_real, e.min_damping, e.min_damping_freq_hz
    )
}
