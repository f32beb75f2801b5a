//! The broken-loop frequency response measured from the nonlinear simulation, as a
//! sinestream: at each frequency the closed loop runs from trim with a sinusoid
//! injected at one loop's command (the loop broken there, every other loop closed),
//! the injection rising as a raised cosine over the settling time; after it, over
//! blocks of whole periods sampled uniformly, the Fourier coefficients at the
//! injection frequency of the loop's return c_l and of the signal sent on,
//! e_l = c_l + d, give L(jω) = −C_l/E_l, reported once two consecutive blocks agree
//! to [`SETTLED`] (a lightly damped mode near the frequency takes its decay time) — the loop-at-a-time L of the linear
//! analysis, with its sign convention (margins about −1), as a flight test or a
//! hardware-in-the-loop rig would measure it.

use std::path::Path;

use rayon::prelude::*;

use crate::dynamics::nonlinear::NonlinearOptions;
use crate::model::condition::Condition;
use crate::schema::simulation::{IntegratorDef, SimDef};
use crate::sim::simulate::{integrate_observed, Ctx, Injection, LoopBreak, SimError, Simulation};

/// How each frequency is measured.
#[derive(Debug, Clone)]
pub struct SineStream {
    /// Injection frequencies, Hz.
    pub freq_hz: Vec<f64>,
    /// Injection amplitude at the loop command, rad.
    pub amplitude_rad: f64,
    /// Settling before the measurement: at least this many periods and this many
    /// seconds (rounded up to whole periods).
    pub settle_periods: f64,
    /// Settling time at least, s.
    pub settle_s: f64,
    /// Periods measured.
    pub periods: usize,
    /// Samples per period.
    pub points_per_period: usize,
    /// The integrator of each run.
    pub integrator: IntegratorDef,
    /// Longest simulated time per frequency before it is reported unsettled, s.
    pub max_s: f64,
}

/// Consecutive measurement blocks agreeing to this relative difference in L mean the
/// response has settled.
pub const SETTLED: f64 = 1e-4;

impl SineStream {
    /// At `freq_hz` with `amplitude_rad`: 4 settling periods and at least 20 s, then
    /// blocks of 4 periods at 64 points each until two in a row agree (at most 2000 s
    /// simulated), RK4 at 1 ms.
    pub fn new(freq_hz: Vec<f64>, amplitude_rad: f64) -> SineStream {
        SineStream {
            freq_hz,
            amplitude_rad,
            settle_periods: 4.0,
            settle_s: 20.0,
            periods: 4,
            points_per_period: 64,
            integrator: IntegratorDef::Rk4 { dt_s: 1e-3 },
            max_s: 2000.0,
        }
    }
}

/// One measured frequency.
#[derive(Debug, Clone, Copy)]
pub struct Measured {
    /// The injection frequency, Hz.
    pub freq_hz: f64,
    /// L(jω) = −C_l/E_l, real part.
    pub l_re: f64,
    /// Its imaginary part.
    pub l_im: f64,
    /// Amplitude of e_l at the frequency, rad.
    pub e_amplitude_rad: f64,
    /// Amplitude of the return c_l at the frequency, rad.
    pub return_amplitude_rad: f64,
    /// Simulated time, s.
    pub simulated_s: f64,
}

/// The loop's measured response at every frequency of `s`, in their order (the
/// frequencies run on every core; each is one closed-loop simulation).
pub fn sim_response(
    c: &Condition,
    loop_name: &str,
    s: &SineStream,
    source: &str,
) -> Result<Vec<Measured>, SimError> {
    let ctx = Ctx::new(source);
    let lp = loop_index(c, loop_name, &ctx)?;
    ctx.positive("amplitude_rad", s.amplitude_rad)?;
    if s.freq_hz.is_empty() {
        return Err(ctx.err("freq_hz", "needs at least one frequency"));
    }
    for (i, f) in s.freq_hz.iter().enumerate() {
        ctx.positive(&format!("freq_hz[{i}]"), *f)?;
    }
    if s.periods == 0 || s.points_per_period < 8 {
        return Err(ctx.err(
            "periods",
            "needs at least one period measured and 8 points per period",
        ));
    }
    s.freq_hz
        .par_iter()
        .map(|f| measure(c, lp, *f, s, source))
        .collect()
}

/// The index of loop `loop_name` in `c`'s control system.
pub(crate) fn loop_index(c: &Condition, loop_name: &str, ctx: &Ctx) -> Result<usize, SimError> {
    let ctrl = c.control().ok_or_else(|| {
        ctx.err(
            "control",
            format!(
                "{} has no [control]: there is no loop to break",
                c.vehicle().source
            ),
        )
    })?;
    let names: Vec<&str> = ctrl.loops.iter().map(|l| l.axis.name()).collect();
    names.iter().position(|n| *n == loop_name).ok_or_else(|| {
        ctx.err(
            "loop",
            format!("no loop '{loop_name}' (loops: {})", names.join(", ")),
        )
    })
}

/// (C_l, E_l) at ω from uniform samples over whole periods: (re, im) each.
fn coefficients(
    sim: &mut Simulation,
    lp: usize,
    omega: f64,
    samples: &[(f64, Vec<f64>)],
) -> [f64; 4] {
    let (mut cr, mut ci, mut er, mut ei) = (0.0, 0.0, 0.0, 0.0);
    for (t, x) in samples {
        sim.law_out(x);
        sim.apply_break(*t);
        let b = sim.brk.as_ref().expect("the loop is broken");
        let (ret, e) = (b.ret, sim.c[lp]);
        let (sn, cs) = (omega * t).sin_cos();
        cr += ret * cs;
        ci -= ret * sn;
        er += e * cs;
        ei -= e * sn;
    }
    let n = samples.len() as f64;
    [2.0 * cr / n, 2.0 * ci / n, 2.0 * er / n, 2.0 * ei / n]
}

fn measure(
    c: &Condition,
    lp: usize,
    freq_hz: f64,
    s: &SineStream,
    source: &str,
) -> Result<Measured, SimError> {
    let period = 1.0 / freq_hz;
    let settle_n = (s.settle_periods.max(s.settle_s / period)).ceil().max(1.0);
    let ppp = s.points_per_period;
    let out_dt = period / ppp as f64;
    let mut def = SimDef::new(settle_n * period);
    def.output_dt_s = out_dt;
    def.integrator = s.integrator.clone();
    def.closed_loop = Some(true);
    let mut sim = Simulation::build(
        c,
        &def,
        &NonlinearOptions::default(),
        source,
        Path::new("."),
        false,
        None,
    )?;
    let omega = std::f64::consts::TAU * freq_hz;
    sim.brk = Some(LoopBreak {
        lp,
        gain: 1.0,
        signal: Injection::Sine {
            amplitude: s.amplitude_rad,
            omega_rad_s: omega,
            ramp_s: settle_n * period,
        },
        ret: 0.0,
        trace: None,
    });
    let cap = sim.min_delay_s;
    let mut x = sim.initial_state().to_vec();
    // Each segment's first time repeats the last one's end: its `accepted` call
    // records the same command twice, which the history's lookups take as one.
    // Settle, then measure block after block of `periods` periods until two
    // consecutive blocks give L within SETTLED of each other.
    let mut k0 = 0usize;
    let run = |sim: &mut Simulation, x: &mut Vec<f64>, k0: usize, n: usize, keep: bool| {
        let grid: Vec<f64> = (k0..=k0 + n * ppp).map(|k| k as f64 * out_dt).collect();
        let mut samples = Vec::with_capacity(if keep { n * ppp } else { 0 });
        let mut last = x.clone();
        integrate_observed(sim, x, &grid, &s.integrator, cap, |t, xs| {
            if keep && samples.len() < n * ppp {
                samples.push((t, xs.to_vec()));
            }
            last.clear();
            last.extend_from_slice(xs);
        })?;
        *x = last;
        if let Some((t, why)) = sim.fail.take() {
            return Err(SimError::Integrate(
                crate::sim::integrate::IntegrateError::Rhs { t, why },
            ));
        }
        Ok(samples)
    };
    run(&mut sim, &mut x, k0, settle_n as usize, false)?;
    k0 += settle_n as usize * ppp;
    let mut prev: Option<(f64, f64)> = None;
    loop {
        let samples = run(&mut sim, &mut x, k0, s.periods, true)?;
        k0 += s.periods * ppp;
        let [cr, ci, er, ei] = coefficients(&mut sim, lp, omega, &samples);
        let den = er * er + ei * ei;
        // L = −C/E.
        let l = (-(cr * er + ci * ei) / den, -(ci * er - cr * ei) / den);
        let simulated_s = k0 as f64 * out_dt;
        let settled =
            prev.is_some_and(|p| (l.0 - p.0).hypot(l.1 - p.1) <= SETTLED * l.0.hypot(l.1));
        if settled {
            return Ok(Measured {
                freq_hz,
                l_re: l.0,
                l_im: l.1,
                e_amplitude_rad: den.sqrt(),
                return_amplitude_rad: cr.hypot(ci),
                simulated_s,
            });
        }
        if simulated_s > s.max_s {
            return Err(Ctx::new(source).err(
                "freq_hz",
                format!(
                    "at {freq_hz} Hz the response has not settled after {simulated_s:.0} s \
                     (consecutive {}-period blocks differ by more than {SETTLED:e}); a lightly \
                     damped mode there, or a loop that does not converge: raise max_s",
                    s.periods
                ),
            ));
        }
        prev = Some(l);
    }
}
