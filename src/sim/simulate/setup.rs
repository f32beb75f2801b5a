//! What a simulation is built from: servo actuators, delay bounds, the integrator's
//! checks, the initial state, the output grid and channels, input tables.

use super::{
    input_profile, integrate, nonlinear, wind_of, Act, ControlSystem, Ctx, FlightClock,
    IntegrateError, IntegratorDef, NonlinearPlant, Path, Profile, Rhs, SimDef, SimError, Stats,
    Tolerance, Wind, Q0, QUAT, WIND_COLUMNS,
};

/// The actuators of the control system, each lag state numbered after `*dim` (which
/// grows by one per lagged actuator).
pub(crate) fn actuators(ctrl: Option<&ControlSystem>, n_loops: usize, dim: &mut usize) -> Vec<Act> {
    let mut acts = Vec::new();
    if let Some(c) = ctrl {
        for (i, a) in c.actuators.iter().enumerate() {
            let lag_state = (a.lag_s > 0.0).then(|| {
                *dim += 1;
                *dim - 1
            });
            acts.push(Act {
                hinge: a.hinge_index,
                k_a: a.k_a,
                c_a: a.c_a,
                lag_s: a.lag_s,
                lag_state,
                delay_s: a.delay_s,
                mix: (0..n_loops).map(|l| c.mixing[(i, l)]).collect(),
                inputs: Vec::new(),
                limits: a.limits,
            });
        }
    }
    acts
}

/// The shortest positive and the longest delay on any actuator's command path (each
/// delayed lookup must land in accepted history, which bounds the step).
pub(crate) fn delay_bounds(acts: &[Act], loop_delay_s: &[f64]) -> (f64, f64) {
    let mut delays: Vec<f64> = Vec::new();
    for a in acts {
        delays.push(a.delay_s);
        for (l, d) in loop_delay_s.iter().enumerate() {
            if a.mix[l] != 0.0 {
                delays.push(d + a.delay_s);
            }
        }
    }
    let min_delay = delays
        .iter()
        .copied()
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    let max_delay = delays.iter().copied().fold(0.0, f64::max);
    (min_delay, max_delay)
}

/// The integrator's settings, checked against the shortest delay.
pub(crate) fn check_integrator(
    ctx: &Ctx,
    integrator: &IntegratorDef,
    min_delay: f64,
) -> Result<(), SimError> {
    match integrator {
        IntegratorDef::Rk4 { dt_s } => {
            let dt = ctx.positive("integrator.dt_s", *dt_s)?;
            if dt > min_delay * (1.0 + 1e-12) {
                return Err(ctx.err(
                    "integrator.dt_s",
                    format!(
                        "{dt} s exceeds the shortest loop/actuator delay {min_delay} s; use dt_s ≤ {min_delay}"
                    ),
                ));
            }
        }
        IntegratorDef::Dopri5 {
            rtol,
            atol,
            max_step_s,
        } => {
            ctx.positive("integrator.rtol", *rtol)?;
            ctx.positive("integrator.atol", *atol)?;
            if !(max_step_s.is_finite() && *max_step_s >= 0.0) {
                return Err(ctx.err(
                    "integrator.max_step_s",
                    format!("must be zero (unlimited) or positive, got {max_step_s}"),
                ));
            }
        }
    }
    Ok(())
}

/// The initial state: positions, 3-2-1 Euler angles (as the attitude quaternion) and
/// any other state by its channel name; the rest zero.
pub(crate) fn initial_state(
    ctx: &Ctx,
    def: &SimDef,
    plant: &NonlinearPlant,
    dim: usize,
) -> Result<Vec<f64>, SimError> {
    let mut x0 = vec![0.0; dim];
    x0[QUAT] = 1.0;
    let mut euler = [0.0; 3];
    let state_names: Vec<&str> = plant
        .linear_states
        .iter()
        .map(|c| c.name.as_str())
        .collect();
    for (name, val) in &def.initial {
        let field = format!("initial.{name}");
        let val = ctx.finite(&field, *val)?;
        match ["pos_x_m", "pos_y_m", "pos_z_m"]
            .iter()
            .position(|n| n == name)
        {
            Some(i) => x0[i] = val,
            None => match state_names.iter().position(|n| n == name) {
                Some(i) if i < 3 => euler[i] = val,
                Some(i) => x0[Q0 + i - 3] = val,
                None => {
                    return Err(ctx.err(
                        "initial",
                        format!(
                            "unknown channel '{name}' (states: pos_x_m, pos_y_m, pos_z_m, {})",
                            state_names.join(", ")
                        ),
                    ))
                }
            },
        }
    }
    let q = nonlinear::from_euler321(euler[0], euler[1], euler[2]);
    x0[QUAT..QUAT + 4].copy_from_slice(&[q.w, q.i, q.j, q.k]);
    Ok(x0)
}

/// Output times k·dt (no accumulated rounding), ending at the duration.
pub(crate) fn output_grid(duration: f64, out_dt: f64) -> Vec<f64> {
    let mut grid: Vec<f64> = (0..)
        .map(|k| k as f64 * out_dt)
        .take_while(|t| *t <= duration * (1.0 + 1e-12))
        .collect();
    if duration - grid[grid.len() - 1] > 1e-9 * out_dt {
        grid.push(duration);
    }
    let last = grid.len() - 1;
    grid[last] = grid[last].min(duration);
    grid
}

/// Flow-angle channels of a condition with aerodynamics ([`NonlinearPlant::air_angles`]).
pub(crate) const AIR_COLUMNS: [(&str, &str); 4] = [
    ("alpha_rad", "rad"),
    ("beta_rad", "rad"),
    ("alpha_total_rad", "rad"),
    ("q_alpha_pa_rad", "Pa rad"),
];

/// Channel names and units of the time history, in column order.
pub(crate) fn channels(
    plant: &NonlinearPlant,
    ctrl: Option<&ControlSystem>,
    closed: bool,
    gust: bool,
    wind: bool,
) -> (Vec<String>, Vec<String>) {
    let mut names: Vec<String> = Vec::new();
    let mut units: Vec<String> = Vec::new();
    let mut add = |n: &str, u: &str| {
        names.push(n.to_string());
        units.push(u.to_string());
    };
    add("t", "s");
    for a in ["x", "y", "z"] {
        add(&format!("pos_{a}_m"), "m");
    }
    for a in ["w", "x", "y", "z"] {
        add(&format!("quat_{a}"), "");
    }
    for c in &plant.linear_states {
        add(&c.name, &c.unit);
    }
    for c in &plant.sensor_outputs {
        add(&c.name, &c.unit);
    }
    if let Some(c) = ctrl {
        for a in &c.actuators {
            add(&format!("{}_cmd_rad", a.name), "rad");
        }
        for a in &c.actuators {
            add(&format!("{}_torque_n_m", a.name), "N m");
        }
        if closed {
            for l in &c.loops {
                add(&format!("{}_cmd_rad", l.axis.name()), "rad");
            }
        }
        // Saturation channels of the limits each actuator has (1: holding).
        for a in &c.actuators {
            let l = &a.limits;
            for (set, what) in [
                (l.position_rad.is_some(), "position"),
                (l.rate_rad_s.is_some(), "rate"),
                (l.torque_n_m.is_some(), "torque"),
            ] {
                if set {
                    add(&format!("{}_{what}_sat", a.name), "");
                }
            }
        }
    }
    if gust {
        for a in ["x", "y", "z"] {
            add(&format!("gust_{a}_m_s"), "m/s");
        }
    }
    if wind {
        for c in WIND_COLUMNS {
            add(c, "m/s");
        }
    }
    if plant.air.is_some() {
        for (n, u) in AIR_COLUMNS {
            add(n, u);
        }
    }
    (names, units)
}

/// Most output times of one simulation (held in memory until written).
pub const MAX_OUTPUT_POINTS: u64 = 1_000_000;

/// Column indices of the `keep` channels (`t` always comes first and is not listed).
pub(crate) fn kept_channels(
    ctx: &Ctx,
    keep_names: &[String],
    names: &[String],
) -> Result<Vec<usize>, SimError> {
    let mut keep = Vec::new();
    for (i, k) in keep_names.iter().enumerate() {
        // Two columns of one name make a Parquet file pyarrow cannot read.
        if let Some(j) = keep_names[..i].iter().position(|x| x == k) {
            return Err(ctx.err(
                format!("keep[{i}]"),
                format!("'{k}' is already kept (keep[{j}])"),
            ));
        }
        match names.iter().position(|n| n == k) {
            Some(j) if j > 0 => keep.push(j),
            Some(_) => {}
            None => {
                return Err(ctx.err(
                    format!("keep[{i}]"),
                    format!(
                        "unknown channel '{k}' (channels: {})",
                        names[1..].join(", ")
                    ),
                ))
            }
        }
    }
    Ok(keep)
}

/// The table files a simulation definition reads (input profiles, the wind), read
/// once for all knots of a time-varying run.
pub(crate) struct Tables {
    /// One profile per `def.inputs` entry.
    pub(crate) profiles: Vec<Profile>,
    pub(crate) wind: Option<Wind>,
}

impl Tables {
    /// Reads and checks `def`'s tables; `clock` places the run in a flight.
    pub(crate) fn read(
        source: &str,
        def: &SimDef,
        base_dir: &Path,
        clock: &FlightClock,
    ) -> Result<Tables, SimError> {
        let ctx = Ctx::new(source);
        let profiles = def
            .inputs
            .iter()
            .enumerate()
            .map(|(k, inp)| input_profile(&ctx, k, inp, base_dir))
            .collect::<Result<_, _>>()?;
        let wind = wind_of(&ctx, def.wind.as_ref(), base_dir, Some(clock))?;
        Ok(Tables { profiles, wind })
    }
}

/// The integrator statistics as the JSON of a time history's metadata.
pub(crate) fn stats_json(stats: &Stats) -> String {
    format!(
        "{{\"steps\": {}, \"rejected\": {}, \"evaluations\": {}}}",
        stats.steps, stats.rejected, stats.evaluations
    )
}

/// Integrates `rhs` over `grid` with the simulation's integrator; adaptive steps are
/// capped at the shortest command delay `min_delay_s` (every delayed lookup must land
/// in accepted history).
pub(crate) fn integrate_with<R: Rhs>(
    rhs: &mut R,
    x0: &[f64],
    grid: &[f64],
    integrator: &IntegratorDef,
    min_delay_s: f64,
) -> Result<Stats, IntegrateError> {
    integrate_observed(rhs, x0, grid, integrator, min_delay_s, |_, _| {})
}

/// [`integrate_with`], handing each grid time's state to `out`.
pub(crate) fn integrate_observed<R: Rhs, F: FnMut(f64, &[f64])>(
    rhs: &mut R,
    x0: &[f64],
    grid: &[f64],
    integrator: &IntegratorDef,
    min_delay_s: f64,
    out: F,
) -> Result<Stats, IntegrateError> {
    match integrator {
        IntegratorDef::Rk4 { dt_s } => integrate::rk4(rhs, x0, grid, *dt_s, out),
        IntegratorDef::Dopri5 {
            rtol,
            atol,
            max_step_s,
        } => {
            let cap = min_delay_s;
            let h_max = match (*max_step_s > 0.0, cap.is_finite()) {
                (true, true) => max_step_s.min(cap),
                (true, false) => *max_step_s,
                (false, true) => cap,
                (false, false) => 0.0,
            };
            let tol = Tolerance {
                rtol: *rtol,
                atol: *atol,
                h0: 0.0,
                h_max,
            };
            integrate::dopri5(rhs, x0, grid, tol, out)
        }
    }
}
