//! Flight control system: per-axis attitude/rate/integral feedback with sensor
//! blending and filters, a mixing matrix from axis commands to actuator commands,
//! loop delays, and servo actuators τ = K_a(δ_c − δ) − C_a δ̇ acting on the effector
//! hinge of the plant (so load coupling and tail-wags-dog come from the plant).

use nalgebra::DMatrix;

use crate::linalg::lti::{Diagram, Lti, Signal};
use crate::model::parts::{EffectorModel, SensorModel};
use crate::schema::control::LoopDef;
pub use crate::schema::control::{Axis, ControlDef, Criteria, Filter};
use crate::schema::vehicle::SensorKind;

/// A bad value in a `[control]` section (the field error every input shares).
pub use crate::schema::FieldError as ControlError;

/// A validated actuator.
#[derive(Debug, Clone)]
pub struct Actuator {
    /// Actuator name (effector_hinge).
    pub name: String,
    /// Index of the hinge coordinate in the plant's input/δ list.
    pub hinge_index: usize,
    /// Servo stiffness K_a, N m/rad.
    pub k_a: f64,
    /// Servo damping C_a, N m s/rad.
    pub c_a: f64,
    /// First-order command lag, s (0: none).
    pub lag_s: f64,
    /// Pure command delay, s.
    pub delay_s: f64,
    /// Servo limits of the nonlinear simulations (the linear model has none).
    pub limits: ServoLimits,
}

/// An actuator's limits (None: unlimited), applied by the simulations' servo model.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ServoLimits {
    /// The command is held within ±this, rad.
    pub position_rad: Option<f64>,
    /// The rate the servo asks for is held within ±this, rad/s.
    pub rate_rad_s: Option<f64>,
    /// The servo torque is held within ±this, N m.
    pub torque_n_m: Option<f64>,
}

impl ServoLimits {
    /// Whether any limit is set.
    pub fn any(&self) -> bool {
        self.position_rad.is_some() || self.rate_rad_s.is_some() || self.torque_n_m.is_some()
    }
}

/// A validated loop.
#[derive(Debug, Clone)]
pub struct Loop {
    /// The axis the loop controls.
    pub axis: Axis,
    /// (output index in the plant's sensor outputs, weight)
    pub attitude: Vec<(usize, f64)>,
    /// (output index in the plant's sensor outputs, weight) of the rate sensors.
    pub rate: Vec<(usize, f64)>,
    /// Attitude gain.
    pub kp: f64,
    /// Rate gain.
    pub kd: f64,
    /// Integral gain.
    pub ki: f64,
    /// Pure delay of the loop's command, s.
    pub delay_s: f64,
    /// Filter on the blended attitude signal.
    pub attitude_filter: Lti,
    /// Filter on the blended rate signal.
    pub rate_filter: Lti,
    /// Filter on the loop's command.
    pub command_filter: Lti,
    /// The same three filters as their sections' transfer functions, for evaluating
    /// the law per frequency without a state-space solve.
    pub sections: FilterSections,
}

/// A loop's filters as products of rational sections (numerator, denominator;
/// descending powers of s), the same transfer functions as the `Lti` fields.
#[derive(Debug, Clone, Default)]
pub struct FilterSections {
    /// Sections of the attitude filter.
    pub attitude: Vec<(Vec<f64>, Vec<f64>)>,
    /// Sections of the rate filter.
    pub rate: Vec<(Vec<f64>, Vec<f64>)>,
    /// Sections of the command filter.
    pub command: Vec<(Vec<f64>, Vec<f64>)>,
}

/// Π num(s)/den(s) over a filter's sections at s (1 for no section).
pub fn sections_at(
    sections: &[(Vec<f64>, Vec<f64>)],
    s: nalgebra::Complex<f64>,
) -> nalgebra::Complex<f64> {
    let horner = |p: &[f64]| {
        p.iter()
            .fold(nalgebra::Complex::new(0.0, 0.0), |acc, &c| acc * s + c)
    };
    sections
        .iter()
        .fold(nalgebra::Complex::new(1.0, 0.0), |acc, (n, d)| {
            acc * horner(n) / horner(d)
        })
}

/// The poles of a filter's sections (roots of every denominator).
pub fn sections_poles(sections: &[(Vec<f64>, Vec<f64>)]) -> Vec<nalgebra::Complex<f64>> {
    sections.iter().flat_map(|(_, d)| roots(d)).collect()
}

/// The validated flight control system of one vehicle.
#[derive(Debug, Clone)]
pub struct ControlSystem {
    /// The loops, in file order.
    pub loops: Vec<Loop>,
    /// The actuators, in file order.
    pub actuators: Vec<Actuator>,
    /// n_actuators × n_loops.
    pub mixing: DMatrix<f64>,
    /// Mode classification criteria.
    pub criteria: Criteria,
    /// Order of the Padé approximation of each delay in the closed-loop eigenvalues.
    pub pade_order: usize,
}

impl ControlSystem {
    /// Loop names (the axes), in order.
    pub fn loop_names(&self) -> Vec<String> {
        self.loops
            .iter()
            .map(|l| l.axis.name().to_string())
            .collect()
    }
    /// Actuator names, in order.
    pub fn actuator_names(&self) -> Vec<String> {
        self.actuators.iter().map(|a| a.name.clone()).collect()
    }

    /// The control law without its delays: the plant's sensor outputs (`ny`
    /// channels) → one command per loop, c = −F_cmd(k_p F_att θ̂ + k_d F_rate ω̂ +
    /// k_i ∫F_att θ̂). Shared by the loop analysis and the time simulation.
    pub fn law(&self, ny: usize) -> Lti {
        let mut dg = Diagram::new();
        let y: Vec<Signal> = (0..ny).map(|_| dg.input()).collect();
        let mut outs = Vec::new();
        for l in &self.loops {
            let att: Vec<(Signal, f64)> = l.attitude.iter().map(|(i, w)| (y[*i], *w)).collect();
            let rate: Vec<(Signal, f64)> = l.rate.iter().map(|(i, w)| (y[*i], *w)).collect();
            let mut terms = Vec::new();
            if !att.is_empty() {
                let fa = dg.block(l.attitude_filter.clone(), vec![att])[0];
                if l.kp != 0.0 {
                    terms.push((fa, l.kp));
                }
                if l.ki != 0.0 {
                    let integ =
                        dg.block(Lti::from_tf(&[1.0], &[1.0, 0.0]), vec![vec![(fa, 1.0)]])[0];
                    terms.push((integ, l.ki));
                }
            }
            if !rate.is_empty() && l.kd != 0.0 {
                let fr = dg.block(l.rate_filter.clone(), vec![rate])[0];
                terms.push((fr, l.kd));
            }
            let cmd = dg.block(l.command_filter.clone(), vec![terms])[0];
            outs.push(vec![(cmd, -1.0)]);
        }
        // A feed-forward chain of proper blocks has no algebraic loop.
        dg.build(&outs)
            .expect("a feed-forward control law always interconnects")
    }
}

type Ctx<'a> = crate::schema::Ctx<'a, ControlError>;

/// Roots of a polynomial (descending coefficients) from its companion matrix.
fn roots(den: &[f64]) -> Vec<nalgebra::Complex<f64>> {
    let first = den.iter().position(|x| *x != 0.0).unwrap_or(den.len());
    let d = &den[first..];
    let n = d.len().saturating_sub(1);
    if n == 0 {
        return vec![];
    }
    let mut c = DMatrix::zeros(n, n);
    for j in 0..n {
        c[(0, j)] = -d[j + 1] / d[0];
    }
    for i in 1..n {
        c[(i, i - 1)] = 1.0;
    }
    c.complex_eigenvalues().iter().copied().collect()
}

type Sections = Vec<(Vec<f64>, Vec<f64>)>;

fn filter_chain(
    ctx: &Ctx,
    field: &str,
    sections: &[Filter],
) -> Result<(Lti, Sections), ControlError> {
    let mut out = Lti::gain(1.0);
    let mut tf = Vec::new();
    let two_pi = 2.0 * std::f64::consts::PI;
    for (i, f) in sections.iter().enumerate() {
        let fld = format!("{field}[{i}]");
        let (num, den): (Vec<f64>, Vec<f64>) = match f {
            Filter::Lag { tau_s } => {
                let t = ctx.positive(&format!("{fld}.tau_s"), *tau_s)?;
                (vec![1.0], vec![t, 1.0])
            }
            Filter::LeadLag { lead_s, lag_s } => {
                let a = ctx.non_negative(&format!("{fld}.lead_s"), *lead_s)?;
                let b = ctx.positive(&format!("{fld}.lag_s"), *lag_s)?;
                (vec![a, 1.0], vec![b, 1.0])
            }
            Filter::Lowpass2 { freq_hz, damping } => {
                let w = two_pi * ctx.positive(&format!("{fld}.freq_hz"), *freq_hz)?;
                let z = ctx.positive(&format!("{fld}.damping"), *damping)?;
                (vec![w * w], vec![1.0, 2.0 * z * w, w * w])
            }
            Filter::Notch {
                freq_hz,
                damping_num,
                damping_den,
            } => {
                let w = two_pi * ctx.positive(&format!("{fld}.freq_hz"), *freq_hz)?;
                let zn = ctx.non_negative(&format!("{fld}.damping_num"), *damping_num)?;
                let zd = ctx.positive(&format!("{fld}.damping_den"), *damping_den)?;
                (
                    vec![1.0, 2.0 * zn * w, w * w],
                    vec![1.0, 2.0 * zd * w, w * w],
                )
            }
            Filter::Tf { num, den } => {
                for (k, x) in num.iter().enumerate() {
                    ctx.finite(&format!("{fld}.num[{k}]"), *x)?;
                }
                for (k, x) in den.iter().enumerate() {
                    ctx.finite(&format!("{fld}.den[{k}]"), *x)?;
                }
                let deg = |v: &[f64]| v.iter().position(|x| *x != 0.0).map(|p| v.len() - 1 - p);
                let (Some(dn), Some(dd)) = (deg(num), deg(den)) else {
                    return Err(ctx.err(&fld, "numerator and denominator must not be zero"));
                };
                if dn > dd {
                    return Err(ctx.err(&fld, format!("improper transfer function (numerator degree {dn} > denominator degree {dd})")));
                }
                (num.clone(), den.clone())
            }
        };
        let unstable: Vec<_> = roots(&den).into_iter().filter(|r| r.re >= 0.0).collect();
        if !unstable.is_empty() {
            return Err(ctx.err(
                &fld,
                format!(
                    "unstable filter: pole(s) at {} (a filter must have all poles in the open left half-plane)",
                    unstable.iter().map(|r| format!("{:.4}{:+.4}j", r.re, r.im)).collect::<Vec<_>>().join(", ")
                ),
            ));
        }
        out = out.then(&Lti::from_tf(&num, &den));
        tf.push((num, den));
    }
    Ok((out, tf))
}

/// What a control definition is checked against: the vehicle's sensors and effectors
/// (about the integrated CM) and where the definition came from.
pub(crate) struct Parts<'a> {
    pub(crate) source: &'a str,
    pub(crate) sensors: &'a [SensorModel],
    pub(crate) effectors: &'a [EffectorModel],
}

/// Validates a control definition against its vehicle's sensors and effectors
/// ([`crate::model::vehicle::Vehicle::control_for`] is the public entry).
pub(crate) fn validate(v: &Parts, def: &ControlDef) -> Result<ControlSystem, ControlError> {
    let ctx = Ctx::new(v.source);
    if def.loops.is_empty() {
        return Err(ctx.err("control.loops", "at least one loop is required"));
    }
    let mut seen = std::collections::BTreeSet::new();
    let mut loops = Vec::new();
    for (i, l) in def.loops.iter().enumerate() {
        if !seen.insert(l.axis) {
            return Err(ctx.err(
                format!("control.loops[{i}].axis"),
                format!("duplicate loop for axis {}", l.axis.name()),
            ));
        }
        loops.push(validate_loop(v, &ctx, l)?);
    }
    let (actuators, mixing) = validate_actuators(v, &ctx, def, &loops)?;
    check_mixing(&ctx, &mixing, actuators.len(), loops.len())?;
    // 0 would silently drop every delay from the state-space and eigenvalue work.
    if !(1..=10).contains(&def.pade_order) {
        return Err(ctx.err(
            "control.pade_order",
            format!(
                "{}: use 1–10 (0 would drop the delays; above 10 is ill-conditioned)",
                def.pade_order
            ),
        ));
    }
    Ok(ControlSystem {
        loops,
        actuators,
        mixing,
        criteria: def.criteria.clone(),
        pade_order: def.pade_order,
    })
}

/// The plant output index of a sensor's channel on an axis: sensors in order, three
/// channels each; the sensor must exist and be of the kind this path needs.
fn sensor_channel(
    v: &Parts,
    ctx: &Ctx,
    name: &str,
    axis: Axis,
    want: SensorKind,
    field: &str,
) -> Result<usize, ControlError> {
    let (k, s) = v
        .sensors
        .iter()
        .enumerate()
        .find(|(_, s)| s.name == name)
        .ok_or_else(|| {
            ctx.err(
                field,
                format!(
                    "unknown sensor '{name}' (known: {})",
                    v.sensors
                        .iter()
                        .map(|s| s.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )
        })?;
    if s.kind != want {
        return Err(ctx.err(
            field,
            format!(
                "sensor '{name}' is a {:?}, this path needs a {:?}",
                s.kind, want
            ),
        ));
    }
    Ok(3 * k + axis.index())
}

/// One loop: gains, delay, blended sensors and filters.
fn validate_loop(v: &Parts, ctx: &Ctx, l: &LoopDef) -> Result<Loop, ControlError> {
    let f = format!("control.loops[{}]", l.axis.name());
    let kp = ctx.finite(&format!("{f}.kp"), l.kp)?;
    let kd = ctx.finite(&format!("{f}.kd"), l.kd)?;
    let ki = ctx.finite(&format!("{f}.ki"), l.ki)?;
    let delay = ctx.non_negative(&format!("{f}.delay_s"), l.delay_s)?;
    let mut att = Vec::new();
    for (k, sw) in l.attitude.iter().enumerate() {
        let fld = format!("{f}.attitude[{k}]");
        att.push((
            sensor_channel(
                v,
                ctx,
                &sw.sensor,
                l.axis,
                SensorKind::Attitude,
                &format!("{fld}.sensor"),
            )?,
            ctx.finite(&format!("{fld}.weight"), sw.weight)?,
        ));
    }
    let mut rate = Vec::new();
    for (k, sw) in l.rate.iter().enumerate() {
        let fld = format!("{f}.rate[{k}]");
        rate.push((
            sensor_channel(
                v,
                ctx,
                &sw.sensor,
                l.axis,
                SensorKind::RateGyro,
                &format!("{fld}.sensor"),
            )?,
            ctx.finite(&format!("{fld}.weight"), sw.weight)?,
        ));
    }
    if att.is_empty() && rate.is_empty() {
        return Err(ctx.err(
            &f,
            format!(
                "the {} loop has no sensor (give attitude and/or rate sensors)",
                l.axis.name()
            ),
        ));
    }
    if (kp != 0.0 || ki != 0.0) && att.is_empty() {
        return Err(ctx.err(
            format!("{f}.attitude"),
            "kp or ki is set but the loop has no attitude sensor",
        ));
    }
    if kd != 0.0 && rate.is_empty() {
        return Err(ctx.err(
            format!("{f}.rate"),
            "kd is set but the loop has no rate sensor",
        ));
    }
    let (attitude_filter, att_tf) =
        filter_chain(ctx, &format!("{f}.attitude_filter"), &l.attitude_filter)?;
    let (rate_filter, rate_tf) = filter_chain(ctx, &format!("{f}.rate_filter"), &l.rate_filter)?;
    let (command_filter, cmd_tf) =
        filter_chain(ctx, &format!("{f}.command_filter"), &l.command_filter)?;
    Ok(Loop {
        axis: l.axis,
        attitude: att,
        rate,
        kp,
        kd,
        ki,
        delay_s: delay,
        attitude_filter,
        rate_filter,
        command_filter,
        sections: FilterSections {
            attitude: att_tf,
            rate: rate_tf,
            command: cmd_tf,
        },
    })
}

/// The actuators in file order and the mixing matrix (actuators × loops).
fn validate_actuators(
    v: &Parts,
    ctx: &Ctx,
    def: &ControlDef,
    loops: &[Loop],
) -> Result<(Vec<Actuator>, DMatrix<f64>), ControlError> {
    // Hinge coordinates in plant order.
    let mut hinge_names = Vec::new();
    for e in v.effectors {
        for h in &e.hinge_names {
            hinge_names.push((e.name.clone(), h.clone()));
        }
    }
    let mut actuators = Vec::new();
    let mut mixing = DMatrix::zeros(def.actuators.len(), loops.len());
    let mut used = std::collections::BTreeSet::new();
    for (i, a) in def.actuators.iter().enumerate() {
        let f = format!("control.actuators[{}.{}]", a.effector, a.hinge);
        let idx = hinge_names
            .iter()
            .position(|(e, h)| *e == a.effector && *h == a.hinge)
            .ok_or_else(|| {
                ctx.err(
                    format!("control.actuators[{i}]"),
                    format!(
                        "no effector hinge '{}.{}' (known: {})",
                        a.effector,
                        a.hinge,
                        hinge_names
                            .iter()
                            .map(|(e, h)| format!("{e}.{h}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })?;
        if !used.insert(idx) {
            return Err(ctx.err(&f, "a hinge can carry only one actuator"));
        }
        let eff = v
            .effectors
            .iter()
            .find(|e| e.name == a.effector)
            .expect("found above");
        let hk = eff
            .hinge_names
            .iter()
            .position(|h| *h == a.hinge)
            .expect("found above");
        let axis = nalgebra::Vector3::new(eff.axes[(0, hk)], eff.axes[(1, hk)], eff.axes[(2, hk)]);
        let j_axis = axis.dot(&(eff.j_hinge * axis));
        let (k_a, c_a) = match (a.stiffness_n_m_rad, a.damping_n_m_s_rad, a.bandwidth_hz, a.damping_ratio) {
            (Some(k), Some(c), None, None) => (
                ctx.positive(&format!("{f}.stiffness_n_m_rad"), k)?,
                ctx.non_negative(&format!("{f}.damping_n_m_s_rad"), c)?,
            ),
            (None, None, Some(b), Some(z)) => {
                let w = 2.0 * std::f64::consts::PI * ctx.positive(&format!("{f}.bandwidth_hz"), b)?;
                let z = ctx.non_negative(&format!("{f}.damping_ratio"), z)?;
                (j_axis * w * w, 2.0 * z * w * j_axis)
            }
            _ => {
                return Err(ctx.err(
                    &f,
                    "give either stiffness_n_m_rad and damping_n_m_s_rad, or bandwidth_hz and damping_ratio",
                ))
            }
        };
        for (ax, coef) in &a.mix {
            let li = loops.iter().position(|l| l.axis == *ax).ok_or_else(|| {
                ctx.err(
                    format!("{f}.mix.{}", ax.name()),
                    format!("no {} loop to mix from", ax.name()),
                )
            })?;
            mixing[(i, li)] = ctx.finite(&format!("{f}.mix.{}", ax.name()), *coef)?;
        }
        let limit = |name: &str, x: Option<f64>| -> Result<Option<f64>, _> {
            x.map(|x| ctx.positive(&format!("{f}.{name}"), x))
                .transpose()
        };
        let limits = ServoLimits {
            position_rad: limit("position_limit_rad", a.position_limit_rad)?,
            rate_rad_s: limit("rate_limit_rad_s", a.rate_limit_rad_s)?,
            torque_n_m: limit("torque_limit_n_m", a.torque_limit_n_m)?,
        };
        if limits.rate_rad_s.is_some() && c_a <= 0.0 {
            return Err(ctx.err(
                format!("{f}.rate_limit_rad_s"),
                "a rate limit needs servo damping (C_a > 0): the servo's asked-for rate is (K_a/C_a)·(command − deflection)",
            ));
        }
        actuators.push(Actuator {
            name: format!("{}_{}", a.effector, a.hinge),
            hinge_index: idx,
            k_a,
            c_a,
            lag_s: ctx.non_negative(&format!("{f}.lag_s"), a.lag_s)?,
            delay_s: ctx.non_negative(&format!("{f}.delay_s"), a.delay_s)?,
            limits,
        });
    }
    if actuators.is_empty() {
        return Err(ctx.err("control.actuators", "at least one actuator is required"));
    }
    Ok((actuators, mixing))
}

/// Every loop must be able to move the vehicle independently: the mixing matrix has
/// full column rank.
fn check_mixing(
    ctx: &Ctx,
    mixing: &DMatrix<f64>,
    n_actuators: usize,
    n_loops: usize,
) -> Result<(), ControlError> {
    let sv = mixing.clone().svd(false, false).singular_values;
    let smax = sv.max();
    let smin = if sv.len() < n_loops { 0.0 } else { sv.min() };
    if smax == 0.0 || smin <= 1e-9 * smax {
        return Err(ctx.err(
            "control.actuators[*].mix",
            format!(
                "singular mixing matrix ({} actuators × {} loops, rank-deficient: singular values {:?}): some axis command moves no actuator independently",
                n_actuators,
                n_loops,
                sv.iter().map(|x| format!("{x:.3e}")).collect::<Vec<_>>()
            ),
        ));
    }
    Ok(())
}

/// Attitude-sensor channel name for an axis (documentation helper).
pub fn channel_name(sensor: &str, axis: Axis, kind: SensorKind) -> String {
    match kind {
        SensorKind::Attitude => format!("{sensor}_{}_rad", axis.letter()),
        SensorKind::RateGyro => format!("{sensor}_{}_rad_s", axis.letter()),
        SensorKind::Accelerometer => format!("{sensor}_{}_m_s2", axis.letter()),
    }
}
