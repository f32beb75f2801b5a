//! Command inputs of a simulation (step, ramp, sine, wavelet, tabulated profiles read
//! from CSV or Parquet) and the 1-cosine gust, checked into their run-time forms.

use std::path::Path;

use nalgebra::Vector3;

use super::error::{Ctx, SimError};
use crate::schema::simulation::{GustDef, InputDef, WindDef};

#[derive(Debug, Clone)]
pub(crate) enum Profile {
    Step {
        a: f64,
        t0: f64,
    },
    Ramp {
        rate: f64,
        t0: f64,
        t1: f64,
    },
    Sine {
        a: f64,
        w: f64,
        ph: f64,
        t0: f64,
        t1: f64,
    },
    Wavelet {
        a: f64,
        w: f64,
        n: f64,
        t0: f64,
    },
    Table {
        t: Vec<f64>,
        v: Vec<f64>,
    },
}

impl Profile {
    pub(crate) fn value(&self, t: f64) -> f64 {
        match self {
            Profile::Step { a, t0 } => {
                if t >= *t0 {
                    *a
                } else {
                    0.0
                }
            }
            Profile::Ramp { rate, t0, t1 } => rate * (t.min(*t1) - t0).max(0.0),
            Profile::Sine { a, w, ph, t0, t1 } => {
                if t >= *t0 && t < *t1 {
                    a * (w * (t - t0) + ph).sin()
                } else {
                    0.0
                }
            }
            Profile::Wavelet { a, w, n, t0 } => {
                let tau = t - t0;
                if tau >= 0.0 && w * tau < 2.0 * std::f64::consts::PI * n {
                    a * (w * tau).sin() * 0.5 * (1.0 - (w * tau / n).cos())
                } else {
                    0.0
                }
            }
            Profile::Table { t: ts, v } => interp(ts, v, t),
        }
    }
}

/// Linear interpolation in a strictly increasing table, held at the ends.
pub(crate) fn interp(ts: &[f64], v: &[f64], t: f64) -> f64 {
    if t <= ts[0] {
        return v[0];
    }
    let k = ts.partition_point(|x| *x <= t);
    if k >= ts.len() {
        return v[v.len() - 1];
    }
    let (t0, t1) = (ts[k - 1], ts[k]);
    v[k - 1] + (v[k] - v[k - 1]) * (t - t0) / (t1 - t0)
}

/// Reads (time, value) columns of a CSV or Parquet table.
pub(crate) fn read_table(
    ctx: &Ctx,
    field: &str,
    path: &Path,
    tcol: &str,
    vcol: &str,
) -> Result<(Vec<f64>, Vec<f64>), SimError> {
    let shown = path.display().to_string();
    let (names, cols) = crate::schema::table::read_columns(path)
        .map_err(|reason| ctx.err(field, reason.to_string()))?;
    let pick = |want: &str| -> Result<Vec<f64>, SimError> {
        match names.iter().position(|n| n == want) {
            Some(i) if !cols[i].is_empty() => Ok(cols[i].clone()),
            Some(_) => Err(ctx.err(field, format!("{shown}: column '{want}' is not numeric"))),
            None => Err(ctx.err(
                field,
                format!(
                    "{shown}: unknown column '{want}' (columns: {})",
                    names.join(", ")
                ),
            )),
        }
    };
    let t = pick(tcol)?;
    let v = pick(vcol)?;
    if t.len() < 2 {
        return Err(ctx.err(field, format!("{shown}: a table needs at least two rows")));
    }
    if let Some(i) = t.iter().chain(&v).position(|x| !x.is_finite()) {
        return Err(ctx.err(
            field,
            format!("{shown}: non-finite value in row {}", i % t.len() + 1),
        ));
    }
    if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
        return Err(ctx.err(
            field,
            format!(
                "{shown}: column '{tcol}' must increase strictly (row {}: {} after {})",
                i + 2,
                t[i + 1],
                t[i]
            ),
        ));
    }
    Ok((t, v))
}

#[derive(Debug, Clone)]
pub(crate) struct Gust {
    pub(crate) amp: f64,
    pub(crate) len: f64,
    pub(crate) t0: f64,
    pub(crate) dir: Vector3<f64>,
}

impl Gust {
    pub(crate) fn at(&self, t: f64) -> Vector3<f64> {
        let tau = t - self.t0;
        if (0.0..=self.len).contains(&tau) {
            self.dir
                * (0.5 * self.amp * (1.0 - (2.0 * std::f64::consts::PI * tau / self.len).cos()))
        } else {
            Vector3::zeros()
        }
    }
}

/// Input `k`'s command profile, checked.
pub(crate) fn input_profile(
    ctx: &Ctx,
    k: usize,
    inp: &InputDef,
    base_dir: &Path,
) -> Result<Profile, SimError> {
    let f = |name: &str| format!("inputs[{k}].{name}");
    let two_pi = 2.0 * std::f64::consts::PI;
    Ok(match inp {
        InputDef::Step { amp_rad, t0_s, .. } => Profile::Step {
            a: ctx.finite(&f("amp_rad"), *amp_rad)?,
            t0: ctx.finite(&f("t0_s"), *t0_s)?,
        },
        InputDef::Ramp {
            rate_rad_s,
            t0_s,
            t1_s,
            ..
        } => {
            let (t0, t1) = ctx.window(&f("t0_s"), &f("t1_s"), *t0_s, *t1_s)?;
            Profile::Ramp {
                rate: ctx.finite(&f("rate_rad_s"), *rate_rad_s)?,
                t0,
                t1,
            }
        }
        InputDef::Sine {
            amp_rad,
            freq_hz,
            phase_deg,
            t0_s,
            t1_s,
            ..
        } => {
            let (t0, t1) = ctx.window(&f("t0_s"), &f("t1_s"), *t0_s, *t1_s)?;
            Profile::Sine {
                a: ctx.finite(&f("amp_rad"), *amp_rad)?,
                w: two_pi * ctx.positive(&f("freq_hz"), *freq_hz)?,
                ph: ctx.finite(&f("phase_deg"), *phase_deg)?.to_radians(),
                t0,
                t1,
            }
        }
        InputDef::Wavelet {
            amp_rad,
            freq_hz,
            cycles,
            t0_s,
            ..
        } => Profile::Wavelet {
            a: ctx.finite(&f("amp_rad"), *amp_rad)?,
            w: two_pi * ctx.positive(&f("freq_hz"), *freq_hz)?,
            n: ctx.positive(&f("cycles"), *cycles)?,
            t0: ctx.finite(&f("t0_s"), *t0_s)?,
        },
        InputDef::Table {
            file,
            time_column,
            column,
            ..
        } => {
            let path = base_dir.join(file);
            let (t, v) = read_table(ctx, &f("file"), &path, time_column, column)?;
            Profile::Table { t, v }
        }
    })
}

/// The 1-cosine gust, checked (unit direction).
pub(crate) fn gust_of(ctx: &Ctx, def: Option<&GustDef>) -> Result<Option<Gust>, SimError> {
    Ok(match def {
        None => None,
        Some(g) => {
            let d = Vector3::from(g.direction);
            let n = d.norm();
            if !(n.is_finite() && n > 0.0) {
                return Err(ctx.err("gust.direction", "must be a non-zero finite vector"));
            }
            Some(Gust {
                amp: ctx.finite("gust.amp_m_s", g.amp_m_s)?,
                len: ctx.positive("gust.length_s", g.length_s)?,
                t0: ctx.finite("gust.t0_s", g.t0_s)?,
                dir: d / n,
            })
        }
    })
}

/// Where a simulation sits in a flight: its start's flight time and the trajectory's
/// altitude against flight time (for a wind table against altitude).
#[derive(Debug, Clone)]
pub struct FlightClock {
    /// Flight time at t = 0, s.
    pub start_s: f64,
    /// (t_s, altitude_m) of the trajectory, when it has an altitude column.
    pub altitude: Option<(Vec<f64>, Vec<f64>)>,
    /// (t_s, heading_deg, flight_path_deg) of the trajectory, when it has both
    /// columns (a wind by speed and direction is projected with them).
    pub path_angles: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

/// The trajectory frame's orientation for a wind by speed and direction: the heading
/// ψ (clockwise from north) and flight-path angle γ (above the horizon) of the
/// velocity.
#[derive(Debug, Clone)]
pub(crate) enum PathAngles {
    /// Fixed ψ, γ, deg.
    Fixed(f64, f64),
    /// The trajectory's, at the flight time start + t: (start, t_s, ψ, γ).
    Trajectory(f64, Vec<f64>, Vec<f64>, Vec<f64>),
}

impl PathAngles {
    fn at(&self, t: f64) -> (f64, f64) {
        match self {
            PathAngles::Fixed(h, g) => (*h, *g),
            PathAngles::Trajectory(s, ts, h, g) => (interp(ts, h, s + t), interp(ts, g, s + t)),
        }
    }
}

/// A horizontal wind w = (east, north, 0) in the trajectory frame of a velocity with
/// heading ψ and flight-path angle γ (deg): x_T along the velocity
/// (cos γ sin ψ, cos γ cos ψ, sin γ) in (east, north, up), y_T horizontal to its right
/// (cos ψ, −sin ψ, 0), z_T = x_T × y_T = (sin γ sin ψ, sin γ cos ψ, −cos γ): down at
/// γ = 0, toward the heading when vertical.
pub(crate) fn trajectory_frame_wind(
    east: f64,
    north: f64,
    heading_deg: f64,
    gamma_deg: f64,
) -> Vector3<f64> {
    let (sp, cp) = heading_deg.to_radians().sin_cos();
    let (sg, cg) = gamma_deg.to_radians().sin_cos();
    Vector3::new(
        cg * sp * east + cg * cp * north,
        cp * east - sp * north,
        sg * sp * east + sg * cp * north,
    )
}

/// What a wind table is tabulated against.
#[derive(Debug, Clone)]
pub(crate) enum WindKey {
    /// Time from the start.
    Time,
    /// Flight time (start plus t).
    FlightTime(f64),
    /// The trajectory's altitude at the flight time: (start, t_s, altitude_m).
    Altitude(f64, Vec<f64>, Vec<f64>),
}

/// A tabulated wind profile.
#[derive(Debug, Clone)]
pub(crate) struct Wind {
    pub(crate) key: WindKey,
    pub(crate) x: Vec<f64>,
    /// x, y, z components in the trajectory frame (empty: zero); with `polar`, the
    /// east and north components of the horizontal wind.
    pub(crate) v: [Vec<f64>; 3],
    /// A wind given by speed and direction: the orientation it is projected with.
    pub(crate) polar: Option<PathAngles>,
}

/// Wind components a table may give.
pub(crate) const WIND_COLUMNS: [&str; 3] = ["wind_x_m_s", "wind_y_m_s", "wind_z_m_s"];

impl Wind {
    pub(crate) fn at(&self, t: f64) -> Vector3<f64> {
        let x = match &self.key {
            WindKey::Time => t,
            WindKey::FlightTime(s) => s + t,
            WindKey::Altitude(s, ts, alt) => interp(ts, alt, s + t),
        };
        let c = |v: &Vec<f64>| {
            if v.is_empty() {
                0.0
            } else {
                interp(&self.x, v, x)
            }
        };
        match &self.polar {
            None => Vector3::new(c(&self.v[0]), c(&self.v[1]), c(&self.v[2])),
            Some(p) => {
                let (h, g) = p.at(t);
                trajectory_frame_wind(c(&self.v[0]), c(&self.v[1]), h, g)
            }
        }
    }
}

/// The wind table of `def`, checked; `clock` is the flight a simulation runs in.
pub(crate) fn wind_of(
    ctx: &Ctx,
    def: Option<&WindDef>,
    base_dir: &Path,
    clock: Option<&FlightClock>,
) -> Result<Option<Wind>, SimError> {
    let Some(w) = def else { return Ok(None) };
    let path = base_dir.join(&w.file);
    let shown = path.display().to_string();
    let (names, _) = crate::schema::table::read_columns(&path)
        .map_err(|r| ctx.err("wind.file", r.to_string()))?;
    let Some(first) = names.first() else {
        return Err(ctx.err("wind.file", format!("{shown}: no columns")));
    };
    let key = match (first.as_str(), clock) {
        ("t", _) => WindKey::Time,
        ("t_flight_s", Some(c)) => WindKey::FlightTime(c.start_s),
        ("altitude_m", Some(FlightClock { start_s, altitude: Some((ts, alt)), .. })) => {
            WindKey::Altitude(*start_s, ts.clone(), alt.clone())
        }
        ("altitude_m", Some(_)) => {
            return Err(ctx.err(
                "wind.file",
                format!("{shown}: a wind against altitude_m needs an altitude_m column in the flight's trajectory"),
            ))
        }
        ("t_flight_s" | "altitude_m", None) => {
            return Err(ctx.err(
                "wind.file",
                format!("{shown}: a wind against {first} needs a simulation over a flight (a flight file with start_s); against the time from the start, name the first column t"),
            ))
        }
        (other, _) => {
            return Err(ctx.err(
                "wind.file",
                format!("{shown}: the first column must be t, t_flight_s or altitude_m, not '{other}'"),
            ))
        }
    };
    let mut v: [Vec<f64>; 3] = Default::default();
    let mut x = Vec::new();
    let polar_cols = names[1..]
        .iter()
        .any(|n| POLAR_COLUMNS.contains(&n.as_str()));
    if polar_cols {
        return polar_wind(ctx, w, &path, &names, key, clock);
    }
    for n in &names[1..] {
        let Some(i) = WIND_COLUMNS.iter().position(|c| c == n) else {
            return Err(ctx.err(
                "wind.file",
                format!(
                    "{shown}: unknown column '{n}' (wind columns: {}, or {})",
                    WIND_COLUMNS.join(", "),
                    POLAR_COLUMNS.join(" and ")
                ),
            ));
        };
        let (t, c) = read_table(ctx, "wind.file", &path, first, n)?;
        x = t;
        v[i] = c;
    }
    if x.is_empty() {
        return Err(ctx.err(
            "wind.file",
            format!(
                "{shown}: no wind column ({}, or {})",
                WIND_COLUMNS.join(", "),
                POLAR_COLUMNS.join(" and ")
            ),
        ));
    }
    if w.heading_deg.is_some() || w.flight_path_deg.is_some() {
        return Err(ctx.err(
            "wind.heading_deg",
            format!("{shown} gives trajectory-frame components: heading_deg and flight_path_deg are for a wind by speed and direction"),
        ));
    }
    Ok(Some(Wind {
        key,
        x,
        v,
        polar: None,
    }))
}

/// The columns of a wind by speed and direction.
pub(crate) const POLAR_COLUMNS: [&str; 2] = ["wind_speed_m_s", "wind_from_deg"];

/// A horizontal wind by speed and the direction it blows from (deg clockwise from
/// north), turned into east and north components row by row (so rows interpolate
/// linearly in the components, through north without a jump), projected into the
/// trajectory frame with the definition's heading and flight-path angle, else the
/// flight trajectory's.
fn polar_wind(
    ctx: &Ctx,
    w: &WindDef,
    path: &Path,
    names: &[String],
    key: WindKey,
    clock: Option<&FlightClock>,
) -> Result<Option<Wind>, SimError> {
    let shown = path.display().to_string();
    let first = &names[0];
    if let Some(n) = names[1..]
        .iter()
        .find(|n| !POLAR_COLUMNS.contains(&n.as_str()))
    {
        return Err(ctx.err(
            "wind.file",
            format!(
                "{shown}: '{n}' beside {}: give the wind either by speed and direction or by trajectory-frame components",
                POLAR_COLUMNS.join(" and ")
            ),
        ));
    }
    let (x, speed) = read_table(ctx, "wind.file", path, first, POLAR_COLUMNS[0])?;
    let (_, from) = read_table(ctx, "wind.file", path, first, POLAR_COLUMNS[1])?;
    if let Some(r) = speed.iter().position(|s| *s < 0.0) {
        return Err(ctx.err(
            "wind.file",
            format!(
                "{shown}: row {}: wind_speed_m_s {} is negative",
                r + 2,
                speed[r]
            ),
        ));
    }
    let angles = match (w.heading_deg, w.flight_path_deg) {
        (Some(h), Some(g)) => {
            ctx.finite("wind.heading_deg", h)?;
            if !(g.is_finite() && g.abs() <= 90.0) {
                return Err(ctx.err(
                    "wind.flight_path_deg",
                    format!("must be within ±90 (the angle above the horizon), got {g}"),
                ));
            }
            PathAngles::Fixed(h, g)
        }
        (None, None) => match clock.and_then(|c| c.path_angles.clone().map(|p| (c.start_s, p))) {
            Some((s, (ts, h, g))) => PathAngles::Trajectory(s, ts, h, g),
            None => {
                return Err(ctx.err(
                    "wind.heading_deg",
                    format!("{shown} gives the wind by speed and direction: its projection needs the velocity's heading and flight-path angle, as wind.heading_deg and wind.flight_path_deg or as heading_deg and flight_path_deg columns of the flight's trajectory"),
                ))
            }
        },
        _ => {
            return Err(ctx.err(
                "wind.heading_deg",
                "heading_deg and flight_path_deg go together",
            ))
        }
    };
    // Blowing from χ: toward χ + 180°, so w = −|w| (sin χ, cos χ) in (east, north).
    let east = speed
        .iter()
        .zip(&from)
        .map(|(s, f)| -s * f.to_radians().sin())
        .collect();
    let north = speed
        .iter()
        .zip(&from)
        .map(|(s, f)| -s * f.to_radians().cos())
        .collect();
    Ok(Some(Wind {
        key,
        x,
        v: [east, north, Vec::new()],
        polar: Some(angles),
    }))
}
