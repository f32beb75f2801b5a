//! Nonlinear time simulation: the plant of [`crate::dynamics::nonlinear`] driven by
//! servo actuators τ = K_a(δ_ref − δ) − C_a δ̇ (optional first-order command lag and
//! pure delay), with the flight control law closed around the sensors when the
//! vehicle has one, command profiles added to actuator commands, initial conditions on
//! any state and a 1-cosine gust. One row per output time.
//!
//! Signal path at time t (z = [plant x, control-law states, actuator lag states]):
//! sensors y(x) → law c(t) = C_l x_l + D_l y (one command per loop) → loop delay and
//! actuator delay (c_l(t − d_l − d_a), linear interpolation of the command history
//! recorded at accepted steps; constant before the start) → mixing plus the input
//! profile u_a(t − d_a) → lag → servo torque on the hinge. Steps never exceed the
//! shortest delay, so every delayed value lies in the accepted history. Accelerometers
//! are not fed back (they need ẇ; the law uses attitude and rate sensors only).

use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

use nalgebra::Vector3;

use crate::dynamics::nonlinear::{self, NonlinearOptions, NonlinearPlant, Q0, QUAT};
use crate::linalg::lti::Lti;
use crate::model::condition::Condition;
use crate::model::control::ControlSystem;
use crate::model::vehicle::Vehicle;
use crate::sim::integrate::{self, IntegrateError, Rhs, RhsError, Stats, Tolerance};

pub(crate) use super::error::Ctx;
pub use super::error::SimError;
pub use super::inputs::FlightClock;
pub use crate::schema::simulation::{IntegratorDef, SimDef, DEFAULT_PARAM_DT_S};

mod recorder;
mod setup;
pub(crate) use super::inputs::{
    gust_of, input_profile, wind_of, Gust, Profile, Wind, WIND_COLUMNS,
};
pub(crate) use recorder::Recorder;
pub(crate) use setup::MAX_OUTPUT_POINTS;
pub(crate) use setup::{
    actuators, channels, check_integrator, delay_bounds, initial_state, integrate_observed,
    integrate_with, kept_channels, output_grid, stats_json, Tables,
};

#[derive(Debug, Clone)]
pub(crate) struct Act {
    pub(crate) hinge: usize,
    pub(crate) k_a: f64,
    pub(crate) c_a: f64,
    pub(crate) lag_s: f64,
    /// Index of the lag state in z.
    pub(crate) lag_state: Option<usize>,
    pub(crate) delay_s: f64,
    /// Mixing row: deflection per unit command of each loop.
    pub(crate) mix: Vec<f64>,
    pub(crate) inputs: Vec<Profile>,
    pub(crate) limits: crate::model::control::ServoLimits,
}

/// Which of an actuator's limits hold at an instant: position, rate, torque.
pub(crate) type Saturated = [bool; 3];

impl Act {
    /// The servo torque about the hinge for the (lagged) command `r`, deflection `d`
    /// and deflection rate `rate`: τ = K_a (r − d) − C_a ḋ (the paper's servo), written
    /// as τ = C_a (v − ḋ) with the asked-for rate v = (K_a/C_a)(r − d), with the
    /// command clamped to the position limit, v to the rate limit and τ to the torque
    /// limit. Each clamp is Lipschitz (no event, no step-size collapse); where no limit
    /// holds it is the linear servo, bit for bit.
    pub(crate) fn servo_torque(&self, r: f64, d: f64, rate: f64) -> (f64, Saturated) {
        let mut sat = [false; 3];
        let l = &self.limits;
        let r = match l.position_rad {
            Some(p) if r.abs() > p => {
                sat[0] = true;
                p.copysign(r)
            }
            _ => r,
        };
        let mut tau = self.k_a * (r - d) - self.c_a * rate;
        if let Some(rl) = l.rate_rad_s {
            let v = self.k_a / self.c_a * (r - d);
            if v.abs() > rl {
                sat[1] = true;
                tau = self.c_a * (rl.copysign(v) - rate);
            }
        }
        if let Some(tl) = l.torque_n_m {
            if tau.abs() > tl {
                sat[2] = true;
                tau = tl.copysign(tau);
            }
        }
        (tau, sat)
    }
}

/// Loop-command history c(t) at accepted steps, for delayed lookups.
#[derive(Debug, Clone, Default)]
pub(crate) struct History {
    pub(crate) t: VecDeque<f64>,
    /// n values per entry, entries in time order.
    pub(crate) v: VecDeque<f64>,
    pub(crate) n: usize,
    pub(crate) keep_s: f64,
}

impl History {
    pub(crate) fn push(&mut self, t: f64, c: &[f64]) {
        self.t.push_back(t);
        self.v.extend(c.iter().copied());
        // Drop entries no delayed lookup can reach (keep one at or before t − keep).
        while self.t.len() > 2 && self.t[1] < t - self.keep_s {
            self.t.pop_front();
            for _ in 0..self.n {
                self.v.pop_front();
            }
        }
    }
    /// c_k(τ), constant before the first entry; `now` is (t, c(t)) of the current
    /// stage, used for τ after the last accepted time.
    pub(crate) fn at(&self, k: usize, tau: f64, now_t: f64, now: &[f64]) -> f64 {
        let m = self.t.len();
        if m == 0 || tau >= now_t {
            return now[k];
        }
        if tau <= self.t[0] {
            return self.v[k];
        }
        let last = self.t[m - 1];
        if tau >= last {
            let v0 = self.v[(m - 1) * self.n + k];
            if now_t <= last {
                return v0;
            }
            return v0 + (now[k] - v0) * (tau - last) / (now_t - last);
        }
        let i = self.t.partition_point(|x| *x <= tau);
        let (t0, t1) = (self.t[i - 1], self.t[i]);
        let (v0, v1) = (self.v[(i - 1) * self.n + k], self.v[i * self.n + k]);
        v0 + (v1 - v0) * (tau - t0) / (t1 - t0)
    }
}

/// A time history: one column per channel, rows at the output times.
#[derive(Debug, Clone)]
pub struct TimeHistory {
    /// Channel names (`t` first).
    pub names: Vec<String>,
    /// Channel units.
    pub units: Vec<String>,
    /// Channel values, one vector per channel, one entry per output time.
    pub columns: Vec<Vec<f64>>,
    /// Integrator statistics.
    pub stats: Stats,
    /// File metadata: the simulation definition (JSON), vehicle, condition, integrator.
    pub metadata: BTreeMap<String, String>,
}

impl TimeHistory {
    /// A channel by name.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
    }
    /// Number of output times.
    pub fn n_rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.len())
    }
}

/// The closed system (plant, control law, actuators) as one right-hand side.
pub struct Simulation {
    pub(super) plant: NonlinearPlant,
    np: usize,
    /// Control law (none when open loop) and the offset of its states in z.
    pub(super) law: Option<Lti>,
    nl: usize,
    pub(super) loop_delay_s: Vec<f64>,
    pub(super) acts: Vec<Act>,
    gust: Option<Gust>,
    wind: Option<Wind>,
    pub(super) hist: History,
    pub(super) dim: usize,
    /// Shortest positive command delay (∞: none); bounds the step.
    pub(crate) min_delay_s: f64,
    // Work buffers.
    y: Vec<f64>,
    pub(crate) c: Vec<f64>,
    tau: Vec<f64>,
    u: Vec<f64>,
    /// Servo torque of each actuator.
    act_tau: Vec<f64>,
    /// Which limits of each actuator hold at the last evaluation.
    act_sat: Vec<Saturated>,
    dz: Vec<f64>,
    /// Channel values at the current time (one row, before unwrapping).
    pub(super) row: Vec<f64>,
    pub(crate) rec: Recorder,
    pub(crate) fail: Option<(f64, RhsError)>,
    pub(super) x0: Vec<f64>,
    /// A loop broken at its command (sim-response): None in every other run.
    pub(crate) brk: Option<LoopBreak>,
}

/// A loop broken at its command c_l (before the loop and actuator delays): the
/// actuators see e_l = gain · c_l + d(t), and c_l, the loop's return, is kept.
#[derive(Debug, Clone)]
pub(crate) struct LoopBreak {
    pub(crate) lp: usize,
    pub(crate) gain: f64,
    pub(crate) signal: Injection,
    /// c_l at the last evaluation.
    pub(crate) ret: f64,
    /// (t, c_l) at every accepted step, when kept (time-domain margins).
    pub(crate) trace: Option<Vec<(f64, f64)>>,
}

/// The signal d(t) injected at a broken loop's command.
#[derive(Debug, Clone)]
pub(crate) enum Injection {
    /// a(t) sin(ω t), the amplitude rising as a raised cosine over `ramp_s` (a softer
    /// start): the sinestream.
    Sine {
        amplitude: f64,
        omega_rad_s: f64,
        ramp_s: f64,
    },
    /// One raised-cosine pulse a (1 − cos 2πt/w)/2 over [0, w]: a broad-band kick
    /// (time-domain margins).
    Pulse { amplitude: f64, width_s: f64 },
}

impl LoopBreak {
    /// The injected signal at t.
    pub(crate) fn injection(&self, t: f64) -> f64 {
        use std::f64::consts::{PI, TAU};
        match self.signal {
            Injection::Sine {
                amplitude,
                omega_rad_s,
                ramp_s,
            } => {
                let env = if t < ramp_s {
                    0.5 * (1.0 - (PI * t / ramp_s).cos())
                } else {
                    1.0
                };
                amplitude * env * (omega_rad_s * t).sin()
            }
            Injection::Pulse { amplitude, width_s } => {
                if (0.0..width_s).contains(&t) {
                    0.5 * amplitude * (1.0 - (TAU * t / width_s).cos())
                } else {
                    0.0
                }
            }
        }
    }
}

impl Simulation {
    /// The channels its time history will hold, in column order (`t` first).
    pub fn stored_channels(&self) -> Vec<String> {
        self.rec.kept_names()
    }

    /// Validates `def` against the vehicle at condition `c` and builds the system
    /// (the loops closed with the condition's control system). `source` names where
    /// `def` came from (for errors); table files are resolved against `base_dir`.
    pub fn new(
        c: &Condition,
        def: &SimDef,
        plant_opt: &NonlinearOptions,
        source: &str,
        base_dir: &Path,
    ) -> Result<Simulation, SimError> {
        Self::build(c, def, plant_opt, source, base_dir, true, None)
    }

    /// [`Simulation::new`]; `record` false for a system that is only evaluated (a
    /// knot of a time-varying simulation: its rows are not held); `tables`: the
    /// definition's input and wind tables read once for every knot of a run over a
    /// flight (None: read here, for a vehicle).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn build(
        c: &Condition,
        def: &SimDef,
        plant_opt: &NonlinearOptions,
        source: &str,
        base_dir: &Path,
        record: bool,
        tables: Option<&Tables>,
    ) -> Result<Simulation, SimError> {
        let v = c.vehicle();
        let ctx = Ctx::new(source);
        let (duration, out_dt) = check_window(&ctx, def, v, tables.is_some())?;
        let ctrl: Option<&ControlSystem> = c.control();
        if plant_opt.lock_effectors && ctrl.is_some() {
            return Err(ctx.err(
                "lock_effectors",
                "a vehicle with servo actuators cannot be simulated with locked hinges",
            ));
        }
        let closed = match (def.closed_loop, &ctrl) {
            (Some(true), None) => {
                return Err(ctx.err(
                    "closed_loop",
                    format!("{} has no [control] section to close", v.source),
                ))
            }
            (Some(c), _) => c,
            (None, c) => c.is_some(),
        };
        let plant = NonlinearPlant::new(c, plant_opt)?;
        let np = plant.dim();
        let ny = plant.sensor_outputs.len();
        let (law, nl, loop_delay_s, n_loops): (_, _, Vec<f64>, _) = match (&ctrl, closed) {
            (Some(c), true) => {
                let l = c.law(ny);
                let n = l.n_states();
                (
                    Some(l),
                    n,
                    c.loops.iter().map(|l| l.delay_s).collect(),
                    c.loops.len(),
                )
            }
            (Some(c), false) => (None, 0, vec![0.0; c.loops.len()], c.loops.len()),
            _ => (None, 0, Vec::new(), 0),
        };
        // Actuators, lag states after the law states.
        let mut dim = np + nl;
        let act_names = ctrl
            .as_ref()
            .map(|c| c.actuator_names())
            .unwrap_or_default();
        let mut acts = actuators(ctrl, n_loops, &mut dim);
        // Input profiles.
        for (k, inp) in def.inputs.iter().enumerate() {
            let f = |name: &str| format!("inputs[{k}].{name}");
            let Some(ai) = act_names.iter().position(|n| n == inp.actuator()) else {
                return Err(ctx.err(
                    f("actuator"),
                    if act_names.is_empty() {
                        format!(
                            "unknown actuator '{}': {} has no [control] actuators",
                            inp.actuator(),
                            v.source
                        )
                    } else {
                        format!(
                            "unknown actuator '{}' (known: {})",
                            inp.actuator(),
                            act_names.join(", ")
                        )
                    },
                ));
            };
            acts[ai].inputs.push(match tables {
                Some(t) => t.profiles[k].clone(),
                None => input_profile(&ctx, k, inp, base_dir)?,
            });
        }
        let (min_delay, max_delay) = delay_bounds(&acts, &loop_delay_s);
        check_integrator(&ctx, &def.integrator, min_delay)?;
        let gust = gust_of(&ctx, def.gust.as_ref())?;
        let wind = match tables {
            Some(t) => t.wind.clone(),
            None => wind_of(&ctx, def.wind.as_ref(), base_dir, None)?,
        };
        let x0 = initial_state(&ctx, def, &plant, dim)?;
        let grid = output_grid(duration, out_dt);
        let (names, units) = channels(&plant, ctrl, closed, gust.is_some(), wind.is_some());
        if def.decimate == 0 {
            return Err(ctx.err("decimate", "must be at least 1"));
        }
        let keep = kept_channels(&ctx, &def.keep, &names)?;
        let row = Vec::with_capacity(names.len());
        let rec = Recorder::new(grid, names, units, keep, def.decimate, record);
        let nh = plant.n_hinge();
        Ok(Simulation {
            y: vec![0.0; ny],
            c: vec![0.0; n_loops],
            tau: vec![0.0; nh],
            u: vec![0.0; acts.len()],
            act_tau: vec![0.0; acts.len()],
            act_sat: vec![[false; 3]; acts.len()],
            dz: vec![0.0; dim],
            hist: History {
                n: n_loops,
                keep_s: max_delay,
                ..History::default()
            },
            plant,
            np,
            law,
            nl,
            loop_delay_s,
            acts,
            gust,
            wind,
            dim,
            min_delay_s: min_delay,
            row,
            rec,
            fail: None,
            x0,
            brk: None,
        })
    }

    /// The initial state.
    pub fn initial_state(&self) -> &[f64] {
        &self.x0
    }
    /// The output times, s.
    pub fn grid(&self) -> &[f64] {
        &self.rec.grid
    }
    /// The nonlinear plant.
    pub fn plant(&self) -> &NonlinearPlant {
        &self.plant
    }

    /// Loop commands c(t) (undelayed) from the current state into `self.c`.
    pub(crate) fn law_out(&mut self, z: &[f64]) {
        if let Some(l) = &self.law {
            self.plant.sensors(&z[..self.np], false, &mut self.y);
            let xl = &z[self.np..self.np + self.nl];
            for (r, c) in self.c.iter_mut().enumerate() {
                let mut s = 0.0;
                for (j, x) in xl.iter().enumerate() {
                    s += l.c[(r, j)] * x;
                }
                for (k, y) in self.y.iter().enumerate() {
                    s += l.d[(r, k)] * y;
                }
                *c = s;
            }
        }
    }

    /// Actuator commands u_a after delays, servo torques, from `self.c` at time t.
    pub(crate) fn torques(&mut self, t: f64, z: &[f64]) {
        let xw = self.plant.xw();
        self.tau.iter_mut().for_each(|x| *x = 0.0);
        for (i, a) in self.acts.iter().enumerate() {
            let mut u = 0.0;
            if self.law.is_some() {
                for (l, m) in a.mix.iter().enumerate() {
                    if *m != 0.0 {
                        let tau = t - self.loop_delay_s[l] - a.delay_s;
                        u += m * self.hist.at(l, tau, t, &self.c);
                    }
                }
            }
            for p in &a.inputs {
                u += p.value(t - a.delay_s);
            }
            self.u[i] = u;
            let r = match a.lag_state {
                Some(k) => z[k],
                None => u,
            };
            let h = a.hinge;
            let (tau, sat) = a.servo_torque(r, z[Q0 + h], z[xw + 6 + h]);
            self.act_tau[i] = tau;
            self.act_sat[i] = sat;
            self.tau[h] += tau;
        }
    }

    /// The air's velocity at `t` (gust plus wind table), trajectory frame, m/s.
    fn air_velocity(&self, t: f64) -> Vector3<f64> {
        let mut g = self.gust.as_ref().map_or(Vector3::zeros(), |g| g.at(t));
        if let Some(w) = &self.wind {
            g += w.at(t);
        }
        g
    }

    /// Breaks the loop (when one is broken): c_l kept, e_l in its place.
    pub(crate) fn apply_break(&mut self, t: f64) {
        if let Some(b) = &mut self.brk {
            b.ret = self.c[b.lp];
            self.c[b.lp] = b.gain * b.ret + b.injection(t);
        }
    }

    /// Adds `extra_s` to loop `lp`'s delay (time-domain delay margins): the history
    /// keeps the longer past and the steps stay within the shortest delay.
    pub(crate) fn add_loop_delay(&mut self, lp: usize, extra_s: f64) {
        self.loop_delay_s[lp] += extra_s;
        let (min_delay, max_delay) = delay_bounds(&self.acts, &self.loop_delay_s);
        self.min_delay_s = min_delay;
        self.hist.keep_s = max_delay;
    }

    pub(crate) fn eval_into(&mut self, t: f64, z: &[f64], dz: &mut [f64]) -> Result<(), RhsError> {
        self.law_out(z);
        self.apply_break(t);
        self.torques(t, z);
        let g = self.air_velocity(t);
        let np = self.np;
        self.plant.eval(&z[..np], &self.tau, &g, &mut dz[..np])?;
        if let Some(l) = &self.law {
            let xl = &z[np..np + self.nl];
            for r in 0..self.nl {
                let mut s = 0.0;
                for (j, x) in xl.iter().enumerate() {
                    s += l.a[(r, j)] * x;
                }
                for (k, y) in self.y.iter().enumerate() {
                    s += l.b[(r, k)] * y;
                }
                dz[np + r] = s;
            }
        }
        for (i, a) in self.acts.iter().enumerate() {
            if let Some(k) = a.lag_state {
                dz[k] = (self.u[i] - z[k]) / a.lag_s;
            }
        }
        Ok(())
    }

    /// The channel values at (t, z) into `self.row`, in channel order (Euler angles
    /// not yet unwrapped); a failed evaluation is remembered.
    pub(crate) fn sample(&mut self, t: f64, z: &[f64]) {
        let mut dz = std::mem::take(&mut self.dz);
        if let Err(e) = self.eval_into(t, z, &mut dz) {
            self.fail.get_or_insert((t, e));
        }
        self.dz = dz;
        let np = self.np;
        let x = &z[..np];
        let air = self.air_velocity(t);
        let row = &mut self.row;
        row.clear();
        row.push(t);
        row.extend_from_slice(&x[..7]);
        let (r, p, yw) = nonlinear::euler321(&nonlinear::attitude(x));
        row.extend_from_slice(&[r, p, yw]);
        row.extend_from_slice(&x[Q0..]);
        self.plant.sensors(x, true, &mut self.y);
        row.extend_from_slice(&self.y);
        if !self.acts.is_empty() {
            row.extend_from_slice(&self.u);
            row.extend_from_slice(&self.act_tau);
            if self.law.is_some() {
                row.extend_from_slice(&self.c);
            }
            // 1 where a limit holds, 0 where not: a limit's time fraction is its mean.
            for (a, sat) in self.acts.iter().zip(&self.act_sat) {
                let set = [
                    a.limits.position_rad.is_some(),
                    a.limits.rate_rad_s.is_some(),
                    a.limits.torque_n_m.is_some(),
                ];
                for (s, on) in sat.iter().zip(set) {
                    if on {
                        row.push(f64::from(u8::from(*s)));
                    }
                }
            }
        }
        if let Some(g) = &self.gust {
            row.extend(g.at(t).iter().copied());
        }
        if let Some(w) = &self.wind {
            row.extend(w.at(t).iter().copied());
        }
        if let Some(a) = self.plant.air_angles(x, &air) {
            row.extend_from_slice(&a);
        }
    }

    pub(crate) fn record(&mut self, t: f64, z: &[f64]) {
        self.sample(t, z);
        self.rec.push(&self.row);
    }

    /// Integrates over the grid and returns the time history.
    pub fn run(mut self, integrator: &IntegratorDef) -> Result<TimeHistory, SimError> {
        let x0 = self.x0.clone();
        let grid = self.rec.grid.clone();
        let cap = self.min_delay_s;
        let stats = integrate_with(&mut self, &x0, &grid, integrator, cap)?;
        if let Some((t, why)) = self.fail {
            return Err(SimError::Integrate(IntegrateError::Rhs { t, why }));
        }
        let mut metadata = BTreeMap::new();
        metadata.insert("vehicle_file".into(), self.plant.vehicle.clone());
        metadata.insert("condition".into(), self.plant.condition.clone());
        metadata.insert("integrator_stats".into(), stats_json(&stats));
        Ok(self.rec.finish(stats, metadata, Vec::new()))
    }
}

impl Rhs for Simulation {
    fn dim(&self) -> usize {
        self.dim
    }
    fn eval(&mut self, t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), RhsError> {
        self.eval_into(t, x, dx)
    }
    fn accepted(&mut self, t: f64, x: &[f64]) {
        if self.law.is_some() {
            self.law_out(x);
            self.apply_break(t);
            if let Some(b) = &mut self.brk {
                if let Some(tr) = &mut b.trace {
                    tr.push((t, b.ret));
                }
            }
            let c = std::mem::take(&mut self.c);
            self.hist.push(t, &c);
            self.c = c;
        }
        if self.rec.due(t) {
            self.record(t, x);
        }
    }
}

/// Builds, runs and describes one simulation (the `flexmc simulate` path).
pub fn simulate(
    c: &Condition,
    def: &SimDef,
    source: &str,
    base_dir: &Path,
) -> Result<TimeHistory, SimError> {
    let sim = Simulation::new(c, def, &NonlinearOptions::default(), source, base_dir)?;
    let mut th = sim.run(&def.integrator)?;
    let json = serde_json::to_string(def)
        .map_err(|e| Ctx::new(source).err("simulation", format!("cannot describe the run: {e}")))?;
    th.metadata.insert("simulation".into(), json);
    Ok(th)
}

/// The run's window: flight-only settings refused on a vehicle, a positive duration
/// and output step, the output times and RK4 steps within their limits. Returns
/// (duration, output step), s.
fn check_window(
    ctx: &Ctx,
    def: &SimDef,
    v: &Vehicle,
    over_flight: bool,
) -> Result<(f64, f64), SimError> {
    if !over_flight {
        for (f, given) in [
            ("start_s", def.start_s.is_some()),
            ("param_dt_s", def.param_dt_s.is_some()),
        ] {
            if given {
                return Err(ctx.err(
                    f,
                    format!(
                        "is for a simulation over a flight; {} is a vehicle",
                        v.source
                    ),
                ));
            }
        }
    }
    let duration = ctx.positive("duration_s", def.duration_s)?;
    let out_dt = ctx.positive("output_dt_s", def.output_dt_s)?;
    if out_dt > duration {
        return Err(ctx.err(
            "output_dt_s",
            format!("{out_dt} s is longer than the duration {duration} s"),
        ));
    }
    // Every output time is held in memory until the sample is written.
    let points = duration / out_dt;
    if points > MAX_OUTPUT_POINTS as f64 {
        return Err(ctx.err(
            "output_dt_s",
            format!(
                "{duration} s at {out_dt} s is {points:.3e} output times, more than {MAX_OUTPUT_POINTS}; use a longer output_dt_s or a shorter duration_s"
            ),
        ));
    }
    if let IntegratorDef::Rk4 { dt_s } = &def.integrator {
        let steps = duration / dt_s;
        if steps > crate::sim::integrate::MAX_STEPS as f64 {
            return Err(ctx.err(
                "integrator.dt_s",
                format!(
                    "{duration} s at {dt_s} s is {steps:.3e} steps, more than {}",
                    crate::sim::integrate::MAX_STEPS
                ),
            ));
        }
    }
    Ok((duration, out_dt))
}
