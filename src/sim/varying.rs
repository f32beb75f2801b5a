//! Time-varying simulation over a window of a flight: the nonlinear model of
//! [`super::simulate`] with every parameter — mass properties, slosh, tracked modes,
//! trajectory (velocity, dynamic pressure, thrust, aero coefficients), gain schedule —
//! following the flight time.
//!
//! **The paper's assumption.** Parameters vary slowly and their time derivatives are
//! ignored: at flight time t the right-hand side is that of the vehicle frozen at t (no
//! ṁ thrust-damping or jet terms, no Ṁ ν momentum terms).
//!
//! **Knots.** Building the plant at every stage would cost a generalized-mass
//! factorization per evaluation, so the closed-loop system is built at knot times
//! t_0 < t_1 < … (every `param_dt_s` and at every breakpoint of the flight's tables:
//! mass states, trajectory and schedule rows) and the right-hand side between two
//! knots is blended, ż = f_a(t, z) + w (f_b(t, z) − f_a(t, z)) with
//! w = (t − t_a)/(t_b − t_a). That is exact at the knots and for every parameter that
//! enters the right-hand side affinely and is itself linear between breakpoints (the
//! dynamic pressure of a trajectory table, a gain of the schedule), and second order
//! in the knot spacing otherwise (a mass in M⁻¹). With every knot the same system it is
//! bit for bit the time-invariant simulation (f_b − f_a = 0).
//!
//! The command history that delayed lookups read is one for the whole run and holds
//! the blended command c_a + w (c_b − c_a) at each accepted step; the loop and actuator
//! delays themselves must not change along the window. Output rows are blended alike
//! and carry the flight time in `t_flight_s` (t stays the time from the start, on
//! which inputs, gusts and the output grid are defined). Only the knots the current
//! step reaches are alive (knots behind the last accepted step are dropped): memory
//! does not grow with the window.

use std::collections::BTreeMap;
use std::path::Path;

use super::integrate::{IntegrateError, Rhs, RhsError};
use super::simulate::{
    integrate_with, FlightClock, History, Recorder, SimDef, SimError, Simulation, Tables,
    TimeHistory,
};
use crate::dynamics::nonlinear::NonlinearOptions;
use crate::model::flight::Flight;
use crate::model::vehicle::Vehicle;

/// Builds the closed-loop system at knot k (its vehicle at the knot's flight time).
pub type KnotBuilder<'a> = Box<dyn FnMut(usize) -> Result<Simulation, SimError> + 'a>;

/// The time-varying closed-loop system as one right-hand side.
pub struct TimeVarying<'a> {
    start_s: f64,
    /// Knot times from the start, s: increasing, the first 0, the last at or after
    /// the end of the output grid.
    knots: Vec<f64>,
    build: KnotBuilder<'a>,
    /// Built knot systems (knot index, system).
    live: Vec<(usize, Simulation)>,
    hist: History,
    rec: Recorder,
    row: Vec<f64>,
    c: Vec<f64>,
    closed: bool,
    dim: usize,
    min_delay_s: f64,
    /// Knot 0's loop delays and per-actuator delays: every knot must have the same.
    delays: (Vec<f64>, Vec<f64>),
    names: Vec<String>,
    /// Knot 0's vehicle and condition (the run's metadata).
    vehicle: String,
    condition: String,
    x0: Vec<f64>,
    /// Where a varying delay comes from, for the message that refuses it.
    delay_hint: String,
    /// The first failure inside an evaluation (a knot that could not be built).
    err: Option<SimError>,
    fail: Option<(f64, RhsError)>,
    tmp: Vec<f64>,
    /// Knots built over the run.
    built: usize,
}

/// Most parameter knots a time-varying simulation holds.
pub const MAX_KNOTS: usize = 20_000;

/// Knot flight times over [from, to]: every `param_dt_s` from `from`, every breakpoint
/// strictly inside, and `to`.
pub fn knot_times(from_s: f64, to_s: f64, param_dt_s: f64, breakpoints: &[f64]) -> Vec<f64> {
    let n = ((to_s - from_s) / param_dt_s - 1e-9).ceil().max(1.0) as usize;
    let mut t: Vec<f64> = (0..n).map(|i| from_s + i as f64 * param_dt_s).collect();
    t.extend(
        breakpoints
            .iter()
            .copied()
            .filter(|b| *b > from_s && *b < to_s),
    );
    t.push(to_s);
    t.sort_by(f64::total_cmp);
    // Knots closer than a microsecond are one knot (a breakpoint on the uniform grid).
    t.dedup_by(|b, a| *b - *a < 1e-6);
    let last = t.len() - 1;
    if t.len() > 1 && to_s - t[last] < 1e-6 {
        t[last] = to_s;
    }
    t
}

fn delays_of(s: &Simulation) -> (Vec<f64>, Vec<f64>) {
    (
        s.loop_delay_s.clone(),
        s.acts.iter().map(|a| a.delay_s).collect(),
    )
}

impl<'a> TimeVarying<'a> {
    /// The channels its time history will hold, in column order (`t`, `t_flight_s`,
    /// then the kept ones).
    pub fn stored_channels(&self) -> Vec<String> {
        let mut n = self.rec.kept_names();
        n.insert(1, "t_flight_s".into());
        n
    }

    /// The system over knots at `knots_s` (flight times, increasing) starting at flight
    /// time `knots_s[0]`; knot 0 is built here (its errors are the definition's).
    pub fn new(knots_s: &[f64], mut build: KnotBuilder<'a>) -> Result<TimeVarying<'a>, SimError> {
        let bad = |m: String| SimError::Knot {
            t_s: knots_s.first().copied().unwrap_or(f64::NAN),
            msg: m,
        };
        if knots_s.len() < 2 {
            return Err(bad(
                "a time-varying simulation needs at least two knot times".into(),
            ));
        }
        if let Some(w) = knots_s.windows(2).find(|w| !(w[1] > w[0])) {
            return Err(bad(format!(
                "knot times must increase ({} then {})",
                w[0], w[1]
            )));
        }
        let start_s = knots_s[0];
        let knots: Vec<f64> = knots_s.iter().map(|t| t - start_s).collect();
        let k0 = build(0)?;
        let end = *k0.rec.grid.last().expect("grid has a point");
        let span = knots[knots.len() - 1];
        if end > span * (1.0 + 1e-12) {
            return Err(bad(format!(
                "the simulation lasts {end} s but the parameters are known only for {span} s from {start_s} s"
            )));
        }
        let rec = k0.rec.recording();
        Ok(TimeVarying {
            start_s,
            knots,
            hist: History {
                n: k0.c.len(),
                keep_s: k0.hist.keep_s,
                ..History::default()
            },
            rec,
            row: Vec::with_capacity(k0.row.capacity()),
            c: vec![0.0; k0.c.len()],
            closed: k0.law.is_some(),
            dim: k0.dim,
            min_delay_s: k0.min_delay_s,
            delays: delays_of(&k0),
            names: k0.rec.names.clone(),
            vehicle: k0.plant.vehicle.clone(),
            condition: k0.plant.condition.clone(),
            x0: k0.x0.clone(),
            delay_hint: "the vehicle at each knot sets them".into(),
            err: None,
            fail: None,
            tmp: vec![0.0; k0.dim],
            built: 1,
            live: vec![(0, k0)],
            build,
        })
    }

    /// The initial state (knot 0's).
    pub fn initial_state(&self) -> &[f64] {
        &self.x0
    }

    /// The knot and weight at time t from the start.
    fn segment(&self, t: f64) -> (usize, f64) {
        let n = self.knots.len();
        let k = self.knots.partition_point(|x| *x <= t).clamp(1, n - 1) - 1;
        (k, (t - self.knots[k]) / (self.knots[k + 1] - self.knots[k]))
    }

    /// The position in `live` of knot k, built when needed and checked against knot 0.
    fn knot(&mut self, k: usize) -> Result<usize, RhsError> {
        if let Some(i) = self.live.iter().position(|(j, _)| *j == k) {
            return Ok(i);
        }
        let t_s = self.start_s + self.knots[k];
        let knot_err = |msg: String| SimError::Knot { t_s, msg };
        let s = match (self.build)(k) {
            Ok(s) => s,
            Err(e) => {
                self.err.get_or_insert(match e {
                    SimError::Knot { .. } => e,
                    other => knot_err(other.to_string()),
                });
                return Err(RhsError::Knot { t_s });
            }
        };
        let problem = if s.dim != self.dim || s.rec.names != self.names {
            Some("its states or channels differ from the start's".to_string())
        } else if delays_of(&s) != self.delays {
            let (now, start) = (delays_of(&s), &self.delays);
            let mut diff: Vec<String> = Vec::new();
            for (what, a, b) in [("loop", &now.0, &start.0), ("actuator", &now.1, &start.1)] {
                for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
                    if x != y {
                        diff.push(format!("{what} {i} delay {x} s (at the start {y} s)"));
                    }
                }
            }
            Some(format!(
                "{}: delays may not vary along a simulation window; {}",
                diff.join(", "),
                self.delay_hint
            ))
        } else {
            None
        };
        if let Some(p) = problem {
            self.err.get_or_insert(knot_err(p));
            return Err(RhsError::Knot { t_s });
        }
        self.built += 1;
        self.live.push((k, s));
        Ok(self.live.len() - 1)
    }

    /// Runs `f` on knot system `i` holding the shared command history.
    fn with_history<R>(&mut self, i: usize, f: impl FnOnce(&mut Simulation) -> R) -> R {
        let s = &mut self.live[i].1;
        std::mem::swap(&mut s.hist, &mut self.hist);
        let r = f(s);
        std::mem::swap(&mut s.hist, &mut self.hist);
        r
    }

    /// Evaluates knot system `i` at (t, z) into `out` with the shared command history.
    fn eval_knot(&mut self, i: usize, t: f64, z: &[f64], out: &mut [f64]) -> Result<(), RhsError> {
        self.with_history(i, |s| s.eval_into(t, z, out))
    }

    /// Integrates over the grid and returns the time history.
    pub fn run(
        mut self,
        integrator: &super::simulate::IntegratorDef,
    ) -> Result<TimeHistory, SimError> {
        let x0 = self.x0.clone();
        let grid = self.rec.grid.clone();
        let cap = self.min_delay_s;
        let res = integrate_with(&mut self, &x0, &grid, integrator, cap);
        if let Some(e) = self.err.take() {
            return Err(e);
        }
        let stats = res?;
        if let Some((t, why)) = self.fail {
            return Err(SimError::Integrate(IntegrateError::Rhs { t, why }));
        }
        let mut metadata = BTreeMap::new();
        metadata.insert("vehicle_file".into(), self.vehicle.clone());
        metadata.insert("condition".into(), self.condition.clone());
        metadata.insert(
            "integrator_stats".into(),
            super::simulate::stats_json(&stats),
        );
        metadata.insert(
            "time_varying".into(),
            format!(
                "{{\"start_s\": {}, \"knots\": {}, \"knots_built\": {}, \"parameters\": \"frozen at each knot, right-hand side linear between knots; time derivatives of parameters ignored\"}}",
                self.start_s,
                self.knots.len(),
                self.built
            ),
        );
        let t_flight: Vec<f64> = grid.iter().map(|t| self.start_s + t).collect();
        Ok(self.rec.finish(
            stats,
            metadata,
            vec![("t_flight_s".into(), "s".into(), t_flight)],
        ))
    }
}

impl Rhs for TimeVarying<'_> {
    fn dim(&self) -> usize {
        self.dim
    }
    fn eval(&mut self, t: f64, z: &[f64], dz: &mut [f64]) -> Result<(), RhsError> {
        let (k, w) = self.segment(t);
        let ia = self.knot(k)?;
        self.eval_knot(ia, t, z, dz)?;
        if w != 0.0 {
            let ib = self.knot(k + 1)?;
            let mut tmp = std::mem::take(&mut self.tmp);
            let r = self.eval_knot(ib, t, z, &mut tmp);
            for (d, b) in dz.iter_mut().zip(&tmp) {
                *d += w * (b - *d);
            }
            self.tmp = tmp;
            r?;
        }
        Ok(())
    }
    fn accepted(&mut self, t: f64, z: &[f64]) {
        let (k, w) = self.segment(t);
        // Knots before this one are never evaluated again: time only moves forward
        // from an accepted step.
        self.live.retain(|(j, _)| *j >= k);
        let Ok(ia) = self.knot(k) else { return };
        let ib = if w != 0.0 {
            match self.knot(k + 1) {
                Ok(i) => Some(i),
                Err(_) => return,
            }
        } else {
            None
        };
        if self.closed {
            self.live[ia].1.law_out(z);
            self.c.copy_from_slice(&self.live[ia].1.c);
            if let Some(ib) = ib {
                let s = &mut self.live[ib].1;
                s.law_out(z);
                for (c, b) in self.c.iter_mut().zip(&s.c) {
                    *c += w * (b - *c);
                }
            }
            self.hist.push(t, &self.c);
        }
        if self.rec.due(t) {
            for (slot, i) in [(0, Some(ia)), (1, ib)] {
                let Some(i) = i else { continue };
                self.with_history(i, |s| s.sample(t, z));
                let s = &mut self.live[i].1;
                if let Some(f) = s.fail.take() {
                    self.fail.get_or_insert(f);
                }
                if slot == 0 {
                    self.row.clear();
                    self.row.extend_from_slice(&s.row);
                } else {
                    for (r, b) in self.row.iter_mut().zip(&s.row) {
                        *r += w * (b - *r);
                    }
                }
            }
            self.rec.push(&self.row);
        }
    }
}

/// The dispersed or nominal vehicle at a knot's flight time.
pub type VehicleAt<'a> =
    Box<dyn FnMut(f64) -> Result<Vehicle, Box<dyn std::error::Error + Send + Sync>> + 'a>;

/// The time-varying system of `def` on `flight`: from `def.start_s` for
/// `def.duration_s`, knots every `def.param_dt_s` and at the flight's breakpoints,
/// the vehicle at each knot from `vehicle_at` (a flight's tracked vehicle, or a
/// study's dispersed one).
pub fn flight_system<'a>(
    flight: &Flight,
    def: &'a SimDef,
    source: &'a str,
    base_dir: &'a Path,
    mut vehicle_at: VehicleAt<'a>,
) -> Result<TimeVarying<'a>, SimError> {
    let ctx = super::simulate::Ctx::new(source);
    let start_s = def.start_s.ok_or_else(|| {
        ctx.err(
            "start_s",
            format!(
                "a simulation over the flight {} needs the flight time it starts at, s",
                flight.source
            ),
        )
    })?;
    let start_s = ctx.finite("start_s", start_s)?;
    let dt = ctx.positive(
        "param_dt_s",
        def.param_dt_s
            .unwrap_or(super::simulate::DEFAULT_PARAM_DT_S),
    )?;
    let dur = ctx.positive("duration_s", def.duration_s)?;
    let (lo, hi) = flight.t_range();
    let end = start_s + dur;
    if !(start_s >= lo && end <= hi * (1.0 + 1e-12)) {
        return Err(ctx.err(
            "start_s",
            format!(
                "{start_s}..{end} s (start_s plus duration_s) is outside the flight's mass states {lo}..{hi} s ({})",
                flight.source
            ),
        ));
    }
    // Each knot holds a linearized vehicle: bounded before anything is allocated.
    let n_knots = (end.min(hi) - start_s) / dt;
    if n_knots > MAX_KNOTS as f64 {
        return Err(ctx.err(
            "param_dt_s",
            format!(
                "{dt} s over {dur} s is {n_knots:.3e} parameter knots, more than {MAX_KNOTS} (each holds the vehicle at that flight time); use a larger param_dt_s"
            ),
        ));
    }
    let knots = knot_times(start_s, end.min(hi), dt, &flight.breakpoints_s());
    let times = knots.clone();
    let clock = FlightClock {
        start_s,
        altitude: flight.altitude(),
        path_angles: flight.path_angles(),
    };
    // Input and wind tables once, not at every knot.
    let tables = Tables::read(source, def, base_dir, &clock)?;
    let build: KnotBuilder = Box::new(move |k| {
        let t_s = times[k];
        let v = vehicle_at(t_s).map_err(|e| SimError::Knot {
            t_s,
            msg: e.to_string(),
        })?;
        let c = v.condition(0).map_err(|e| SimError::Knot {
            t_s,
            msg: e.to_string(),
        })?;
        Simulation::build(
            &c,
            def,
            &NonlinearOptions::default(),
            source,
            base_dir,
            false,
            Some(&tables),
        )
    });
    let mut tv = TimeVarying::new(&knots, build)?;
    tv.delay_hint = format!(
        "they come from {}: its gain schedule or mass-state vehicles set control.loops[…].delay_s or an effector's delay_s differently along the window (hold them constant, or simulate windows between the changes)",
        flight.source
    );
    Ok(tv)
}

/// Simulates `def` on `flight` (the `flexmc simulate <flight> --from --to` path);
/// `fidelity` overrides the vehicle files'.
pub fn simulate_flight(
    flight: &Flight,
    fidelity: Option<crate::schema::vehicle::Fidelity>,
    def: &SimDef,
    source: &str,
    base_dir: &Path,
) -> Result<TimeHistory, SimError> {
    let at: VehicleAt = Box::new(move |t_s| {
        let v = flight.tracked_vehicle_at(t_s)?;
        Ok(match fidelity {
            Some(f) => v.with_fidelity(f),
            None => v,
        })
    });
    let tv = flight_system(flight, def, source, base_dir, at)?;
    let mut th = tv.run(&def.integrator)?;
    let json = serde_json::to_string(def).map_err(|e| {
        super::simulate::Ctx::new(source).err("simulation", format!("cannot describe the run: {e}"))
    })?;
    th.metadata.insert("simulation".into(), json);
    th.metadata
        .insert("flight_file".into(), flight.source.clone());
    Ok(th)
}
