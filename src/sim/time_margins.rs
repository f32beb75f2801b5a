//! Time-domain stability margins of the nonlinear closed loop, as heritage
//! launch-vehicle practice checks the linear margins in the simulation: one loop is
//! broken at its command as in [`super::response`] (every other loop closed), the
//! actuators see e_l(t) = k · c_l(t − τ) + d(t) with a gain factor k and an added
//! delay τ, and d is one raised-cosine pulse (a broad-band kick). Each trial runs
//! `windows` windows of `window_s`, each of ten segments; with m_0 the peak of
//! |c_l − c_l(0)| over the first segment (the pulse's response) and m_i its peak in
//! window i (the discrete maximum refined by a parabola through its neighbours),
//! the trial is **unstable** when
//!
//! - the last window's peak is not below the one before (m_n ≥ m_{n−1}: growth or a
//!   sustained oscillation), and either the peak lies inside the last window (an
//!   oscillation it resolves) or m_n ≥ m_1 (a monotonic divergence); or
//! - the return passes `diverged` × m_0 or `limit_rad` at a segment's end (the run
//!   stops there), or the run fails after passing 10 m_0;
//!
//! and **stable** when it is not, or when a window's peak falls below `decayed` × m_0
//! (the run stops there). For a single dominant oscillation the test has the sign of
//! its growth rate whenever a window holds at least half a period of it, so the
//! window must be at least half the period of the slowest oscillation near a
//! margin, and the run long enough for the other modes to die out.
//!
//! The gain margins scan k = 10^{±g/20} at g = step, 2·step, … dB until a trial is
//! unstable (none up to `max_gain_db`: the margin is infinite), then bisect between
//! the last stable and the first unstable g to `gain_tol_db`; the delay margin scans
//! τ = start, 2·start, 4·start, … and bisects to `delay_tol` relative. Each margin
//! is reported as its bracket's midpoint with the oscillation frequency at the margin
//! (zero crossings of the return over the last two windows of the bracket's stable
//! end, else its unstable end), and the phase margin the delay margin implies at
//! that frequency, 360° f τ.

use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use crate::dynamics::nonlinear::NonlinearOptions;
use crate::model::condition::Condition;
use crate::schema::simulation::{IntegratorDef, SimDef};
use crate::sim::integrate::IntegrateError;
use crate::sim::response::loop_index;
use crate::sim::simulate::{
    check_integrator, integrate_observed, Ctx, Injection, LoopBreak, SimError, Simulation,
};

/// How the margins are searched.
#[derive(Debug, Clone)]
pub struct SimMarginOptions {
    /// Peak of the raised-cosine pulse injected at the loop command, rad.
    pub pulse_rad: f64,
    /// Its duration, s (at most a tenth of a window).
    pub pulse_s: f64,
    /// Length of a comparison window, s (at least half the period of the slowest
    /// oscillation near a margin).
    pub window_s: f64,
    /// Windows per trial (at least 3).
    pub windows: usize,
    /// Gain scan step, dB.
    pub gain_step_db: f64,
    /// Largest gain change tried, dB.
    pub max_gain_db: f64,
    /// Width of the final gain bracket, dB.
    pub gain_tol_db: f64,
    /// First added delay tried, s.
    pub delay_start_s: f64,
    /// Largest added delay tried, s.
    pub max_delay_s: f64,
    /// Width of the final delay bracket relative to its upper end.
    pub delay_tol: f64,
    /// A trial is unstable once the return exceeds this multiple of its peak over the
    /// first segment.
    pub diverged: f64,
    /// A trial is unstable once the return exceeds this, rad (control is lost
    /// whatever the pulse).
    pub limit_rad: f64,
    /// A trial is stable once a window's peak is below this fraction of the first
    /// segment's.
    pub decayed: f64,
    /// The integrator of each trial.
    pub integrator: IntegratorDef,
}

impl Default for SimMarginOptions {
    /// A 1 mrad pulse over 0.5 s, 8 windows of 40 s, gains in 2 dB steps to 20 dB
    /// bisected to 0.05 dB, delays from 10 ms doubling to 4 s bisected to 0.5 %,
    /// diverged at 100× or 0.5 rad, decayed at 1e-4, RK4 at 1 ms.
    fn default() -> Self {
        SimMarginOptions {
            pulse_rad: 1e-3,
            pulse_s: 0.5,
            window_s: 40.0,
            windows: 8,
            gain_step_db: 2.0,
            max_gain_db: 20.0,
            gain_tol_db: 0.05,
            delay_start_s: 0.01,
            max_delay_s: 4.0,
            delay_tol: 0.005,
            diverged: 100.0,
            limit_rad: 0.5,
            decayed: 1e-4,
            integrator: IntegratorDef::Rk4 { dt_s: 1e-3 },
        }
    }
}

impl SimMarginOptions {
    /// A study's `[analysis.sim_margins]`: each setting it gives, the defaults else.
    pub fn from_def(d: &crate::schema::simulation::SimMarginsDef) -> SimMarginOptions {
        let o = SimMarginOptions::default();
        SimMarginOptions {
            pulse_rad: d.pulse_rad.unwrap_or(o.pulse_rad),
            pulse_s: d.pulse_s.unwrap_or(o.pulse_s),
            window_s: d.window_s.unwrap_or(o.window_s),
            windows: d.windows.unwrap_or(o.windows),
            max_gain_db: d.max_gain_db.unwrap_or(o.max_gain_db),
            gain_tol_db: d.gain_tol_db.unwrap_or(o.gain_tol_db),
            max_delay_s: d.max_delay_s.unwrap_or(o.max_delay_s),
            delay_tol: d.delay_tol.unwrap_or(o.delay_tol),
            integrator: d
                .dt_s
                .map_or(o.integrator.clone(), |dt_s| IntegratorDef::Rk4 { dt_s }),
            ..o
        }
    }

    /// Checks the settings and that every loop of `loops` exists at condition `c`
    /// (what a run checks before its first sample).
    pub fn check(&self, c: &Condition, loops: &[String], source: &str) -> Result<(), SimError> {
        check(c, loops, self, &Ctx::new(source)).map(|_| ())
    }
}

/// One margin found by bracketing.
#[derive(Debug, Clone, Serialize)]
pub struct Bracketed {
    /// The bracket's midpoint (dB or s); infinite when no trial up to the search's
    /// limit was unstable.
    pub value: f64,
    /// The largest change found stable (dB or s).
    pub stable: f64,
    /// The smallest change found unstable (dB or s; infinite when none).
    pub unstable: f64,
    /// Oscillation frequency at the margin, Hz: the stable end's trial's (its last
    /// two windows, where the oscillation closest to instability remains), else the
    /// unstable end's (None: no oscillation seen, or no unstable trial).
    pub freq_hz: Option<f64>,
    /// Trials run.
    pub trials: usize,
    /// Time simulated over them, s.
    pub simulated_s: f64,
}

/// A loop's time-domain margins.
#[derive(Debug, Clone, Serialize)]
pub struct SimMargins {
    /// The loop.
    pub loop_name: String,
    /// Whether the unmodified closed loop passed the test (the margins are None when
    /// not).
    pub nominal_stable: bool,
    /// Gain reduction to instability, dB.
    pub gm_low_db: Option<Bracketed>,
    /// Gain increase to instability, dB.
    pub gm_high_db: Option<Bracketed>,
    /// Added delay to instability, s.
    pub delay_margin_s: Option<Bracketed>,
    /// 360° f τ at the delay margin's oscillation frequency, deg.
    pub pm_deg: Option<f64>,
}

/// One trial's verdict.
#[derive(Debug, Clone, Copy)]
struct Trial {
    unstable: bool,
    freq_hz: Option<f64>,
    simulated_s: f64,
}

/// Checked options and the loop indices of `loops` (all loops when empty).
fn check(
    c: &Condition,
    loops: &[String],
    o: &SimMarginOptions,
    ctx: &Ctx,
) -> Result<Vec<(usize, String)>, SimError> {
    for (f, v) in [
        ("pulse_rad", o.pulse_rad),
        ("pulse_s", o.pulse_s),
        ("window_s", o.window_s),
        ("gain_step_db", o.gain_step_db),
        ("max_gain_db", o.max_gain_db),
        ("gain_tol_db", o.gain_tol_db),
        ("delay_start_s", o.delay_start_s),
        ("max_delay_s", o.max_delay_s),
        ("delay_tol", o.delay_tol),
        ("decayed", o.decayed),
        ("limit_rad", o.limit_rad),
    ] {
        ctx.positive(f, v)?;
    }
    if o.windows < 3 {
        return Err(ctx.err("windows", format!("needs at least 3, got {}", o.windows)));
    }
    if o.pulse_s > o.window_s / SEGMENTS as f64 {
        return Err(ctx.err(
            "pulse_s",
            format!(
                "{} s is longer than a tenth of a window ({} s)",
                o.pulse_s, o.window_s
            ),
        ));
    }
    if !(o.diverged.is_finite() && o.diverged > 1.0) {
        return Err(ctx.err("diverged", format!("must exceed 1, got {}", o.diverged)));
    }
    if o.decayed >= 1.0 {
        return Err(ctx.err("decayed", format!("must be below 1, got {}", o.decayed)));
    }
    if o.delay_start_s > o.max_delay_s {
        return Err(ctx.err(
            "delay_start_s",
            format!(
                "{} s exceeds max_delay_s {} s",
                o.delay_start_s, o.max_delay_s
            ),
        ));
    }
    let mut out = Vec::new();
    if loops.is_empty() {
        let ctrl = c.control().ok_or_else(|| {
            ctx.err(
                "control",
                format!(
                    "{} has no [control]: there is no loop to break",
                    c.vehicle().source
                ),
            )
        })?;
        for (i, l) in ctrl.loops.iter().enumerate() {
            out.push((i, l.axis.name().to_string()));
        }
    }
    for l in loops {
        out.push((loop_index(c, l, ctx)?, l.clone()));
    }
    Ok(out)
}

/// The time-domain margins of each loop in `loops` (every loop when empty) at
/// condition `c`; the margins of all loops are searched in parallel.
pub fn sim_margins(
    c: &Condition,
    loops: &[String],
    o: &SimMarginOptions,
    source: &str,
) -> Result<Vec<SimMargins>, SimError> {
    let ctx = Ctx::new(source);
    let lps = check(c, loops, o, &ctx)?;
    // The unmodified loop first: margins are changes from a stable loop.
    let nominal: Vec<bool> = lps
        .par_iter()
        .map(|(lp, _)| trial(c, *lp, 1.0, 0.0, o, source, None).map(|t| !t.unstable))
        .collect::<Result<_, _>>()?;
    #[derive(Clone, Copy)]
    enum Kind {
        Low,
        High,
        Delay,
    }
    let jobs: Vec<(usize, Kind)> = (0..lps.len())
        .filter(|i| nominal[*i])
        .flat_map(|i| [(i, Kind::Low), (i, Kind::High), (i, Kind::Delay)])
        .collect();
    let found: Vec<Bracketed> = jobs
        .par_iter()
        .map(|(i, kind)| {
            let lp = lps[*i].0;
            match kind {
                Kind::Low => gain_search(o, |g| trial(c, lp, db_gain(-g), 0.0, o, source, None)),
                Kind::High => gain_search(o, |g| trial(c, lp, db_gain(g), 0.0, o, source, None)),
                Kind::Delay => delay_search(o, |d| trial(c, lp, 1.0, d, o, source, None)),
            }
        })
        .collect::<Result<_, _>>()?;
    let mut it = found.into_iter();
    Ok(lps
        .into_iter()
        .zip(nominal)
        .map(|((_, name), ok)| {
            let (low, high, delay) = if ok {
                (it.next(), it.next(), it.next())
            } else {
                (None, None, None)
            };
            let pm_deg = delay.as_ref().and_then(|d| {
                d.freq_hz
                    .filter(|_| d.value.is_finite())
                    .map(|f| 360.0 * f * d.value)
            });
            SimMargins {
                loop_name: name,
                nominal_stable: ok,
                gm_low_db: low,
                gm_high_db: high,
                delay_margin_s: delay,
                pm_deg,
            }
        })
        .collect())
}

fn db_gain(g_db: f64) -> f64 {
    10f64.powf(g_db / 20.0)
}

/// Scans the gain change in steps, then bisects the bracket in dB.
fn gain_search<F: FnMut(f64) -> Result<Trial, SimError>>(
    o: &SimMarginOptions,
    f: F,
) -> Result<Bracketed, SimError> {
    let n = (o.max_gain_db / o.gain_step_db).floor().max(1.0) as usize;
    let scan: Vec<f64> = (1..=n).map(|k| k as f64 * o.gain_step_db).collect();
    bracket(f, &scan, |lo, hi| hi - lo <= o.gain_tol_db)
}

/// Scans the added delay doubling, then bisects the bracket.
fn delay_search<F: FnMut(f64) -> Result<Trial, SimError>>(
    o: &SimMarginOptions,
    f: F,
) -> Result<Bracketed, SimError> {
    let mut scan = vec![o.delay_start_s];
    while scan[scan.len() - 1] * 2.0 <= o.max_delay_s {
        scan.push(scan[scan.len() - 1] * 2.0);
    }
    bracket(f, &scan, |lo, hi| hi - lo <= o.delay_tol * hi)
}

/// The first unstable value of `scan` (0 is known stable), then bisection until
/// `done(stable, unstable)`.
fn bracket<F, D>(mut f: F, scan: &[f64], done: D) -> Result<Bracketed, SimError>
where
    F: FnMut(f64) -> Result<Trial, SimError>,
    D: Fn(f64, f64) -> bool,
{
    let (mut trials, mut simulated_s) = (0usize, 0.0);
    let mut run = |v: f64| -> Result<Trial, SimError> {
        let t = f(v)?;
        trials += 1;
        simulated_s += t.simulated_s;
        Ok(t)
    };
    let mut lo = 0.0;
    // The stable end's trial (None: the unmodified loop).
    let mut lt: Option<Trial> = None;
    let mut hi: Option<(f64, Trial)> = None;
    for v in scan {
        let t = run(*v)?;
        if t.unstable {
            hi = Some((*v, t));
            break;
        }
        (lo, lt) = (*v, Some(t));
    }
    let Some((mut h, mut ht)) = hi else {
        return Ok(Bracketed {
            value: f64::INFINITY,
            stable: lo,
            unstable: f64::INFINITY,
            freq_hz: None,
            trials,
            simulated_s,
        });
    };
    while !done(lo, h) {
        let mid = 0.5 * (lo + h);
        let t = run(mid)?;
        if t.unstable {
            (h, ht) = (mid, t);
        } else {
            (lo, lt) = (mid, Some(t));
        }
    }
    // The stable end decays at small amplitude (the linear oscillation); the
    // unstable end may have grown into a limit it then oscillates at.
    Ok(Bracketed {
        value: 0.5 * (lo + h),
        stable: lo,
        unstable: h,
        freq_hz: lt.and_then(|t| t.freq_hz).or(ht.freq_hz),
        trials,
        simulated_s,
    })
}

/// One trial's verdict with the loop's return over it.
#[derive(Debug, Clone)]
pub struct PulseTrial {
    /// Whether the trial is unstable by the module's criterion.
    pub unstable: bool,
    /// Oscillation frequency over its last two windows, Hz.
    pub freq_hz: Option<f64>,
    /// (t, c_l(t) − c_l(0)) at every accepted step, up to where the trial stopped.
    pub ret: Vec<(f64, f64)>,
}

/// One trial of loop `loop_name` at gain factor `gain` and added delay `extra_s`
/// with the pulse of `o`, judged by the module's criterion, with its return (what
/// the searches decide on; also for inspecting a case, e.g. an amplitude-dependent
/// instability).
pub fn pulse_trial(
    c: &Condition,
    loop_name: &str,
    gain: f64,
    extra_s: f64,
    o: &SimMarginOptions,
    source: &str,
) -> Result<PulseTrial, SimError> {
    let ctx = Ctx::new(source);
    let lp = check(c, &[loop_name.to_string()], o, &ctx)?[0].0;
    ctx.positive("gain", gain)?;
    if !(extra_s.is_finite() && extra_s >= 0.0) {
        return Err(ctx.err(
            "extra_delay_s",
            format!("must be finite and ≥ 0, got {extra_s}"),
        ));
    }
    let mut ret = Vec::new();
    let t = trial(c, lp, gain, extra_s, o, source, Some(&mut ret))?;
    Ok(PulseTrial {
        unstable: t.unstable,
        freq_hz: t.freq_hz,
        ret,
    })
}

/// Segments per window: divergence is checked at each segment's end.
const SEGMENTS: usize = 10;

/// One closed-loop run with gain factor `gain` and added delay `extra_s` on loop
/// `lp`, judged by the module's criterion.
fn trial(
    c: &Condition,
    lp: usize,
    gain: f64,
    extra_s: f64,
    o: &SimMarginOptions,
    source: &str,
    mut full: Option<&mut Vec<(f64, f64)>>,
) -> Result<Trial, SimError> {
    let ctx = Ctx::new(source);
    let mut def = SimDef::new(o.window_s * o.windows as f64);
    def.output_dt_s = o.window_s;
    def.integrator = o.integrator.clone();
    def.closed_loop = Some(true);
    let nl = NonlinearOptions::default();
    let mut sim = Simulation::build(c, &def, &nl, source, Path::new("."), false, None)?;
    if extra_s > 0.0 {
        sim.add_loop_delay(lp, extra_s);
        check_integrator(&ctx, &o.integrator, sim.min_delay_s)?;
    }
    sim.brk = Some(LoopBreak {
        lp,
        gain,
        signal: Injection::Pulse {
            amplitude: o.pulse_rad,
            width_s: o.pulse_s,
        },
        ret: 0.0,
        trace: Some(Vec::new()),
    });
    let cap = sim.min_delay_s;
    let mut x = sim.initial_state().to_vec();
    let seg_s = o.window_s / SEGMENTS as f64;
    let mut r0: Option<f64> = None;
    let mut peaks: Vec<f64> = Vec::new();
    let mut window: Vec<(f64, f64)> = Vec::new();
    let mut last_interior = false;
    let mut seen_max = 0.0f64;
    // The return's peak over the first segment (the pulse's response).
    let mut m_ref: Option<f64> = None;
    // The window before the current one (the frequency is read over both).
    let mut prev: Vec<(f64, f64)> = Vec::new();
    let verdict = |unstable: bool, prev: &[(f64, f64)], window: &[(f64, f64)], k: f64| Trial {
        unstable,
        freq_hz: oscillation_hz(&[prev, window].concat()),
        simulated_s: k * seg_s,
    };
    for k in 0..o.windows * SEGMENTS {
        let (t0, t1) = (k as f64 * seg_s, (k + 1) as f64 * seg_s);
        let mut last = x.clone();
        let res = integrate_observed(&mut sim, &x, &[t0, t1], &o.integrator, cap, |_, xs| {
            last.clear();
            last.extend_from_slice(xs);
        });
        let failed = match res {
            Err(e) => Some(e),
            Ok(_) => sim
                .fail
                .take()
                .map(|(t, why)| IntegrateError::Rhs { t, why }),
        };
        x = last;
        let tr = std::mem::take(
            sim.brk
                .as_mut()
                .and_then(|b| b.trace.as_mut())
                .expect("the trial keeps its trace"),
        );
        let base = *r0.get_or_insert(tr.first().map_or(0.0, |p| p.1));
        let seg = tr.into_iter().map(|(t, r)| (t, r - base));
        match full.as_deref_mut() {
            Some(f) => {
                let n = f.len();
                f.extend(seg);
                window.extend_from_slice(&f[n..]);
            }
            None => window.extend(seg),
        }
        let seg_max = window.iter().fold(0.0f64, |m, p| m.max(p.1.abs()));
        seen_max = seen_max.max(seg_max);
        if let Some(e) = failed {
            // A run that fails after the return has grown has diverged; any other
            // failure is the simulation's own error.
            if m_ref.is_some_and(|m| seen_max > 10.0 * m) {
                return Ok(verdict(true, &prev, &window, (k + 1) as f64));
            }
            return Err(SimError::Integrate(e));
        }
        let Some(m_ref) = m_ref else {
            if seg_max <= 0.0 {
                return Err(ctx.err(
                    "pulse_rad",
                    "the pulse leaves the loop's return unchanged: nothing to judge",
                ));
            }
            m_ref = Some(seg_max);
            if seg_max > o.limit_rad {
                return Ok(verdict(true, &prev, &window, (k + 1) as f64));
            }
            continue;
        };
        if seg_max > o.diverged * m_ref || seg_max > o.limit_rad {
            return Ok(verdict(true, &prev, &window, (k + 1) as f64));
        }
        if (k + 1) % SEGMENTS != 0 {
            continue;
        }
        let (m, interior) = peak(&window);
        peaks.push(m);
        last_interior = interior;
        if peaks.len() > 1 && m < o.decayed * m_ref {
            return Ok(verdict(false, &prev, &window, (k + 1) as f64));
        }
        if (k + 1) < o.windows * SEGMENTS {
            prev = std::mem::take(&mut window);
        }
    }
    let n = peaks.len();
    let grows = peaks[n - 1] >= peaks[n - 2] && (last_interior || peaks[n - 1] >= peaks[0]);
    Ok(verdict(
        grows,
        &prev,
        &window,
        (o.windows * SEGMENTS) as f64,
    ))
}

/// The peak of |r| over `w` (a parabola through the discrete maximum and its
/// neighbours when it is inside the window), and whether it is inside.
fn peak(w: &[(f64, f64)]) -> (f64, bool) {
    let Some((i, _)) = w
        .iter()
        .enumerate()
        .max_by(|a, b| a.1 .1.abs().total_cmp(&b.1 .1.abs()))
    else {
        return (0.0, false);
    };
    let m = w[i].1.abs();
    if i == 0 || i + 1 == w.len() {
        return (m, false);
    }
    let (t0, y0) = (w[i - 1].0, w[i - 1].1.abs());
    let (t1, y1) = (w[i].0, m);
    let (t2, y2) = (w[i + 1].0, w[i + 1].1.abs());
    // Vertex of the parabola through the three points (unequal spacing allowed).
    let d0 = (y1 - y0) / (t1 - t0);
    let d1 = (y2 - y1) / (t2 - t1);
    let a = (d1 - d0) / (t2 - t0);
    if !(a < 0.0) {
        return (m, true);
    }
    // p(t) = y0 + d0 (t − t0) + a (t − t0)(t − t1), p'(tv) = 0.
    let tv = 0.5 * (t0 + t1) - d0 / (2.0 * a);
    let yv = y0 + d0 * (tv - t0) + a * (tv - t0) * (tv - t1);
    (yv.max(m), true)
}

/// The frequency of the oscillation in `w` from its zero crossings, Hz (None with
/// fewer than three).
fn oscillation_hz(w: &[(f64, f64)]) -> Option<f64> {
    let mut cross = Vec::new();
    for p in w.windows(2) {
        let ((ta, a), (tb, b)) = (p[0], p[1]);
        if a * b < 0.0 {
            cross.push(ta + (tb - ta) * a / (a - b));
        }
    }
    if cross.len() < 3 {
        return None;
    }
    let span = cross[cross.len() - 1] - cross[0];
    Some((cross.len() - 1) as f64 / (2.0 * span))
}
