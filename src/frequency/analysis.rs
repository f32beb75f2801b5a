//! The full margins analysis of one vehicle at one flight condition: the cached plant
//! and the law in cascade for the open-loop margins ([`super::reeval`]), the loop
//! system's matrices for the closed-loop eigenvalues (`closed_loop`).

use super::loops::{BreakAt, DelayModel, LoopError, LoopSystem};
use super::margins::{
    analysis_grid, eigen_summary, open_loop_margins, EigenSummary, GridOptions, MarginReport,
};
use crate::model::condition::Condition;

/// Full margins analysis of one vehicle and flight condition.
pub fn analyze(
    c: &Condition,
    at: BreakAt,
    grid_opt: &GridOptions,
) -> Result<MarginReport, LoopError> {
    analyze_with_delays(c, at, grid_opt, DelayModel::Exact)
}

/// [`analyze`] with the delays as given: exact (e^{−jωτ}, the default) or as Padé
/// blocks inside the loop system — the system `flexmc linearize --loops` exports, for
/// comparing with an analysis of that export.
pub fn analyze_with_delays(
    c: &Condition,
    at: BreakAt,
    grid_opt: &GridOptions,
    delays: DelayModel,
) -> Result<MarginReport, LoopError> {
    analyze_keeping(c, at, grid_opt, delays, true)
}

/// [`analyze_with_delays`], keeping each loop's response on the grid or not (a study
/// run does not store them; they cost three transcendental functions per point and
/// loop).
pub fn analyze_keeping(
    c: &Condition,
    at: BreakAt,
    grid_opt: &GridOptions,
    delays: DelayModel,
    keep_responses: bool,
) -> Result<MarginReport, LoopError> {
    let v = c.vehicle();
    let ctrl = super::loops::control_of(c)?;
    let (plant, ss) = crate::dynamics::linear::assemble_standard(c, Default::default())?;
    // The loop system O itself: its matrices give the closed-loop eigenvalues (and, in
    // Padé mode, the frequency responses too).
    let sys = LoopSystem::build_from(c, delays, &plant, &ss)?;
    let (cl, report_of) = match delays {
        // Exact delays: the cascade of the cached plant and the law, as every
        // controller-only re-evaluation computes it.
        DelayModel::Exact => {
            let cache = super::reeval::PlantCache::for_full_analysis(c, &plant, &ss, grid_opt, at)?;
            let (_, _, ol) = cache.open_loop(ctrl, keep_responses)?;
            (Some(cache), ol)
        }
        DelayModel::Pade(_) => {
            let grid = analysis_grid(&sys, grid_opt)?;
            let vmodes = super::peaks::vehicle_modes(v);
            (
                None,
                open_loop_margins(&sys, &vmodes, ctrl, at, &grid, keep_responses)?,
            )
        }
    };
    let eigen = closed_loop_eigen(&sys, ctrl.pade_order)?;
    Ok(match cl {
        Some(cache) => cache.report(report_of, eigen),
        None => MarginReport {
            vehicle: v.name().to_string(),
            condition: c.name().to_string(),
            break_at: at,
            loops: report_of.loops,
            multiloop_disk: report_of.multiloop_disk,
            modes: report_of.modes,
            eigen,
            responses: report_of.responses,
        },
    })
}

/// The closed-loop eigenvalue summary of a loop system with every delay in Padé form
/// of `pade_order`: the eigenvalues of its balanced closed-loop matrix and the Padé
/// poles its delay grouping leaves out (those of a Padé-mode build), from an
/// exact-delay system without assembling the vehicle again.
pub(crate) fn closed_loop_eigen(
    sys: &LoopSystem,
    pade_order: usize,
) -> Result<EigenSummary, LoopError> {
    let (acl, mut cl_poles) = sys
        .closed_loop_pade_real(pade_order)
        .ok_or_else(|| LoopError::AlgebraicLoop(sys.name.clone()))?;
    cl_poles.extend(
        crate::linalg::eigenvalues(&acl)
            .ok_or_else(|| LoopError::Schur(format!("{} (closed-loop eigenvalues)", sys.name)))?,
    );
    Ok(eigen_summary(&cl_poles))
}

/// Wall-clock time of the whole per-sample analysis over repetitions on one thread.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    /// Repetitions.
    pub n: usize,
    /// Mean time per analysis, s.
    pub mean_s: f64,
    /// Median time, s.
    pub median_s: f64,
    /// Shortest time, s.
    pub min_s: f64,
}

impl std::fmt::Display for Timing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "timing: {} repetitions, per sample mean {:.3} ms, median {:.3} ms, min {:.3} ms",
            self.n,
            1e3 * self.mean_s,
            1e3 * self.median_s,
            1e3 * self.min_s
        )
    }
}

/// Times `n` (≥ 1) repetitions of [`analyze`] with the default grid (assembly,
/// kernel, every loop on the full grid, mode peaks, disk margins, closed-loop
/// eigenvalues).
pub fn time_analysis(c: &Condition, at: BreakAt, n: usize) -> Result<Timing, LoopError> {
    let n = n.max(1);
    let mut times = Vec::with_capacity(n);
    for _ in 0..n {
        let t0 = std::time::Instant::now();
        std::hint::black_box(analyze(c, at, &GridOptions::default())?);
        times.push(t0.elapsed().as_secs_f64());
    }
    times.sort_by(|a, b| a.total_cmp(b));
    Ok(Timing {
        n,
        mean_s: times.iter().sum::<f64>() / n as f64,
        median_s: times[n / 2],
        min_s: times[0],
    })
}
