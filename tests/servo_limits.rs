//! Servo position, rate and torque limits in the nonlinear simulation, against closed
//! forms: a nozzle on a base too massive to move (1e12 kg, 1e14 kg m²) so that its
//! hinge obeys J δ̈ = τ alone. The servo is τ = K_a (r − δ) − C_a δ̇ = C_a (v − δ̇)
//! with v = (K_a/C_a)(r − δ); with K_a = J ω², C_a = 2ζωJ a rate limit R held on v
//! gives, from rest, δ̇ = R (1 − e^(−t/τ)), τ = J/C_a = 1/(2ζω), until
//! v = R, i.e. δ = A − R·2ζ/ω.

use std::collections::BTreeMap;
use std::path::Path;

use flexmc::model::vehicle::Vehicle;
use flexmc::schema::control::{ActuatorDef, Axis, ControlDef, Criteria, LoopDef, SensorWeight};
use flexmc::schema::simulation::InputDef;
use flexmc::schema::vehicle::{Sensor, SensorKind};
use flexmc::sim::simulate::{simulate, IntegratorDef, SimDef, TimeHistory};

mod common;

const BW_HZ: f64 = 10.0;
const ZETA: f64 = 0.7;

fn vehicle(limits: (Option<f64>, Option<f64>, Option<f64>)) -> Vehicle {
    let mut def = common::rigid(1e12, 1e14, 10.0, 500.0, 1.0, 100.0, 0.0);
    def.sensors.push(Sensor {
        name: "ins".into(),
        kind: SensorKind::Attitude,
        gridpoint: "g".into(),
        position_m: None,
    });
    def.control = Some(ControlDef {
        loops: vec![LoopDef {
            axis: Axis::Pitch,
            attitude: vec![SensorWeight {
                sensor: "ins".into(),
                weight: 1.0,
            }],
            rate: vec![SensorWeight {
                sensor: "rg".into(),
                weight: 1.0,
            }],
            kp: 1.0,
            kd: 0.1,
            ki: 0.0,
            delay_s: 0.0,
            attitude_filter: vec![],
            rate_filter: vec![],
            command_filter: vec![],
        }],
        actuators: vec![ActuatorDef {
            effector: "n1".into(),
            hinge: "pitch".into(),
            stiffness_n_m_rad: None,
            damping_n_m_s_rad: None,
            bandwidth_hz: Some(BW_HZ),
            damping_ratio: Some(ZETA),
            lag_s: 0.0,
            delay_s: 0.0,
            position_limit_rad: limits.0,
            rate_limit_rad_s: limits.1,
            torque_limit_n_m: limits.2,
            mix: BTreeMap::from([(Axis::Pitch, 1.0)]),
        }],
        criteria: Criteria::default(),
        pade_order: 4,
    });
    common::build(def)
}

/// Open loop, a step of `amp` on the servo command at 0.1 s, Dormand–Prince.
fn step(v: &Vehicle, amp: f64, duration_s: f64) -> TimeHistory {
    let input = InputDef::Step {
        actuator: "n1_pitch".into(),
        amp_rad: amp,
        t0_s: 0.1,
    };
    sim(v, input, duration_s)
}

/// The same with the command ramped to `amp` over 10 ms from 0.1 s: an unlimited
/// servo's torque jumps with a step command, which no error control steps across at
/// these tolerances; a rate-limited one's jumps by C_a·R only.
fn fast_ramp(v: &Vehicle, amp: f64, duration_s: f64) -> TimeHistory {
    let input = InputDef::Ramp {
        actuator: "n1_pitch".into(),
        rate_rad_s: amp / 0.01,
        t0_s: 0.1,
        t1_s: Some(0.11),
    };
    sim(v, input, duration_s)
}

fn sim(v: &Vehicle, input: InputDef, duration_s: f64) -> TimeHistory {
    let d = SimDef {
        output_dt_s: 1e-3,
        integrator: IntegratorDef::Dopri5 {
            rtol: 1e-11,
            atol: 1e-14,
            max_step_s: 0.0,
        },
        inputs: vec![input],
        closed_loop: Some(false),
        ..SimDef::new(duration_s)
    };
    simulate(&v.condition(0).unwrap(), &d, "test", Path::new(".")).expect("simulation runs")
}

fn col<'a>(th: &'a TimeHistory, name: &str) -> &'a [f64] {
    th.column(name)
        .unwrap_or_else(|| panic!("no channel {name} in {:?}", th.names))
}

/// The deflection channel of the nozzle's pitch hinge.
fn deflection(th: &TimeHistory) -> &[f64] {
    let name = th
        .names
        .iter()
        .find(|n| {
            n.contains("n1") && n.contains("pitch") && n.ends_with("_rad") && !n.contains("cmd")
        })
        .unwrap_or_else(|| panic!("no hinge channel in {:?}", th.names));
    col(th, name)
}

#[test]
fn a_rate_limited_step_is_the_closed_form_ramp() {
    let (amp, rate) = (0.05, 0.2);
    let th = step(&vehicle((None, Some(rate), None)), amp, 0.6);
    let w = 2.0 * std::f64::consts::PI * BW_HZ;
    let tau = 1.0 / (2.0 * ZETA * w);
    let d_exit = amp - rate * 2.0 * ZETA / w;
    let t = col(&th, "t");
    let d = deflection(&th);
    let sat = col(&th, "n1_pitch_rate_sat");
    // The closed form while the limit holds (slope → R, lag τ), to integrator precision.
    let mut checked = 0;
    let mut t_exit = None;
    for k in 0..t.len() {
        let s = t[k] - 0.1;
        if s <= 0.0 {
            assert_eq!(d[k].abs(), 0.0, "moved before the step at t = {}", t[k]);
            continue;
        }
        let want = rate * (s - tau * (1.0 - (-s / tau).exp()));
        if want < d_exit - 1e-4 {
            assert!(
                (d[k] - want).abs() <= 1e-9 * amp,
                "t = {}: {} vs {want}",
                t[k],
                d[k]
            );
            assert_eq!(sat[k], 1.0, "t = {}", t[k]);
            checked += 1;
        } else if t_exit.is_none() && sat[k] == 0.0 {
            t_exit = Some(t[k]);
        }
    }
    assert!(checked > 200, "{checked} points on the ramp");
    // It leaves the limit where v = R, at the closed form's time (to the output step),
    // and settles on the command.
    let mut lo = 0.0;
    let mut hi = 1.0;
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if rate * (m - tau * (1.0 - (-m / tau).exp())) < d_exit {
            lo = m;
        } else {
            hi = m;
        }
    }
    let t_exit = t_exit.expect("the limit released");
    assert!(
        (t_exit - (0.1 + lo)).abs() <= 1.5e-3,
        "{t_exit} vs {}",
        0.1 + lo
    );
    assert!((d[d.len() - 1] - amp).abs() < 1e-6 * amp);
    assert!(th.stats.steps < 20_000, "{} steps", th.stats.steps);
    eprintln!(
        "rate-limited step: {} accepted, {} rejected steps, {} evaluations",
        th.stats.steps, th.stats.rejected, th.stats.evaluations
    );
}

#[test]
fn a_position_limited_step_settles_at_the_limit() {
    let (amp, limit) = (0.08, 0.05);
    let th = fast_ramp(&vehicle((Some(limit), None, None)), amp, 1.0);
    let d = deflection(&th);
    let sat = col(&th, "n1_pitch_position_sat");
    assert!(
        (d[d.len() - 1] - limit).abs() <= 1e-9 * limit,
        "{}",
        d[d.len() - 1]
    );
    // Never beyond the servo's own overshoot of the limited command (ζ = 0.7: 4.6 %).
    let overshoot = (-std::f64::consts::PI * ZETA / (1.0 - ZETA * ZETA).sqrt()).exp();
    let peak = d.iter().fold(0.0f64, |m, x| m.max(*x));
    assert!(peak <= limit * (1.0 + overshoot) * (1.0 + 1e-6), "{peak}");
    assert!(peak > limit, "the servo's overshoot shows: {peak}");
    assert_eq!(sat[sat.len() - 1], 1.0);
    // Unlimited, the same step goes to the command.
    let free = fast_ramp(&vehicle((None, None, None)), amp, 1.0);
    let df = deflection(&free);
    assert!((df[df.len() - 1] - amp).abs() <= 1e-9 * amp);
}

#[test]
fn a_torque_limited_servo_holds_its_torque_at_the_limit() {
    let amp = 0.05;
    let free = fast_ramp(&vehicle((None, None, None)), amp, 0.5);
    let peak = col(&free, "n1_pitch_torque_n_m")
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()));
    let limit = 0.3 * peak;
    let th = fast_ramp(&vehicle((None, None, Some(limit))), amp, 0.5);
    let tq = col(&th, "n1_pitch_torque_n_m");
    let sat = col(&th, "n1_pitch_torque_sat");
    let mut held = 0;
    for (x, s) in tq.iter().zip(sat) {
        assert!(x.abs() <= limit * (1.0 + 1e-12), "{x} > {limit}");
        if *s == 1.0 {
            assert!((x.abs() - limit).abs() <= 1e-12 * limit);
            held += 1;
        }
    }
    assert!(held > 5, "{held}");
    let d = deflection(&th);
    assert!((d[d.len() - 1] - amp).abs() < 1e-6 * amp);
}

#[test]
fn limits_that_never_act_change_nothing_and_the_linear_model_has_none() {
    let free = vehicle((None, None, None));
    let wide = vehicle((Some(10.0), Some(1e3), Some(1e12)));
    let (a, b) = (fast_ramp(&free, 0.01, 0.4), fast_ramp(&wide, 0.01, 0.4));
    for n in &a.names {
        let (x, y) = (col(&a, n), col(&b, n));
        assert!(
            x.iter().zip(y).all(|(x, y)| x.to_bits() == y.to_bits()),
            "{n} differs"
        );
    }
    for s in [
        "n1_pitch_position_sat",
        "n1_pitch_rate_sat",
        "n1_pitch_torque_sat",
    ] {
        assert!(col(&b, s).iter().all(|x| *x == 0.0), "{s}");
        assert!(a.column(s).is_none(), "{s} without a limit");
    }
    // The linear analysis is the small-signal one: the same margins, bit for bit.
    let grid = flexmc::frequency::margins::GridOptions::default();
    let at = flexmc::BreakAt::Axes;
    let ma = flexmc::frequency::analysis::analyze(&free.condition(0).unwrap(), at, &grid).unwrap();
    let mb = flexmc::frequency::analysis::analyze(&wide.condition(0).unwrap(), at, &grid).unwrap();
    // Debug prints every float as its shortest exact representation.
    assert_eq!(format!("{ma:?}"), format!("{mb:?}"));
}

#[test]
fn bad_limits_are_refused_naming_the_field() {
    let mut def = common::rigid(1e12, 1e14, 10.0, 500.0, 1.0, 100.0, 0.0);
    let base = vehicle((None, None, None));
    def.sensors = base.definition().sensors.clone();
    for (i, (lim, field)) in [
        ((Some(-0.1), None, None), "position_limit_rad"),
        ((None, Some(0.0), None), "rate_limit_rad_s"),
        ((None, None, Some(f64::NAN)), "torque_limit_n_m"),
    ]
    .into_iter()
    .enumerate()
    {
        let mut d = def.clone();
        d.control = vehicle((None, None, None)).definition().control.clone();
        let a = &mut d.control.as_mut().unwrap().actuators[0];
        (a.position_limit_rad, a.rate_limit_rad_s, a.torque_limit_n_m) = lim;
        let e = Vehicle::new(d, "t.toml").err().map(|e| e.to_string());
        let e = e.unwrap_or_else(|| panic!("case {i} accepted"));
        assert!(e.contains(field), "{e}");
    }
    // A rate limit needs servo damping.
    let mut d = def.clone();
    d.control = vehicle((None, None, None)).definition().control.clone();
    let a = &mut d.control.as_mut().unwrap().actuators[0];
    (a.bandwidth_hz, a.damping_ratio) = (None, None);
    (a.stiffness_n_m_rad, a.damping_n_m_s_rad) = (Some(1e5), Some(0.0));
    a.rate_limit_rad_s = Some(0.5);
    let e = match Vehicle::new(d, "t.toml") {
        Ok(_) => panic!("a rate limit without damping accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("rate_limit_rad_s") && e.contains("damping"),
        "{e}"
    );
}

/// An adaptive run through a saturating wind shear: the heavy-lift ascent flown
/// from 60 to 100 s through its design shear (gimbal angles to 18.4 mrad) with every
/// servo limited to 17 mrad and 6 mrad/s (fictitious, tighter than the shear asks),
/// by DP5(4) at rtol 1e-7. Both limits hold for part of the run (about 6 % and 14 %
/// of the time), the angle stays at its command limit, and the run completes with
/// step and rejection counts close to the unlimited run's: the clamps are continuous
/// in the state, so the error control meets no discontinuity to shrink its steps
/// against. (Tighter still, 5 mrad/s, and the rate limit's lag costs the loop its
/// control in the shear: the describing-function loss of control of
/// `tests/sim_margins.rs`.)
#[test]
fn an_adaptive_run_through_a_saturating_wind_shear_completes_without_step_collapse() {
    use flexmc::model::flight::Flight;
    use flexmc::sim::varying::simulate_flight;
    let dir = common::scratch("servo_limits", "shear");
    common::copy_ascent(&dir);
    let veh = dir.join("vehicles/heavy-lift-ascent");
    let run = |limited: bool| {
        if limited {
            for e in std::fs::read_dir(&veh).unwrap() {
                let p = e.unwrap().path();
                if p.extension().is_some_and(|x| x == "toml") {
                    let s = std::fs::read_to_string(&p).unwrap();
                    let s = s
                        .replace(
                            "position_limit_rad = 0.13962634015954636",
                            "position_limit_rad = 0.017",
                        )
                        .replace(
                            "rate_limit_rad_s = 0.2617993877991494",
                            "rate_limit_rad_s = 0.006",
                        );
                    std::fs::write(&p, s).unwrap();
                }
            }
        }
        let f = Flight::load(&veh.join("flight.toml")).unwrap();
        let d = SimDef {
            output_dt_s: 0.05,
            integrator: IntegratorDef::Dopri5 {
                rtol: 1e-7,
                atol: 1e-10,
                max_step_s: 0.0,
            },
            wind: Some(flexmc::schema::simulation::WindDef {
                file: "wind.csv".into(),
                heading_deg: None,
                flight_path_deg: None,
            }),
            start_s: Some(60.0),
            param_dt_s: Some(0.5),
            ..SimDef::new(40.0)
        };
        simulate_flight(&f, None, &d, "shear", &veh).unwrap()
    };
    let free = run(false);
    let lim = run(true);
    let frac = |th: &TimeHistory, n: &str| {
        let c = th.column(n).unwrap();
        c.iter().sum::<f64>() / c.len() as f64
    };
    let (fp, fr) = (
        frac(&lim, "e_center_pitch_position_sat"),
        frac(&lim, "e_center_pitch_rate_sat"),
    );
    let peak = |th: &TimeHistory, n: &str| {
        th.column(n)
            .unwrap()
            .iter()
            .fold(0.0f64, |m, x| m.max(x.abs()))
    };
    println!(
        "unlimited: {:?}, peak gimbal {:.4} rad, rate {:.4} rad/s; limited: {:?}, peak gimbal {:.4} rad, rate {:.4} rad/s, position-limited {:.1} % and rate-limited {:.1} % of the time",
        free.stats,
        peak(&free, "e_center_pitch_rad"),
        peak(&free, "e_center_pitch_rate_rad_s"),
        lim.stats,
        peak(&lim, "e_center_pitch_rad"),
        peak(&lim, "e_center_pitch_rate_rad_s"),
        100.0 * fp,
        100.0 * fr
    );
    assert_eq!(frac(&free, "e_center_pitch_rate_sat"), 0.0);
    assert!(fp > 0.0 && fr > 0.0, "the limits must act");
    // The position limit is a command limiter: the angle settles at it, within the
    // servo's overshoot.
    assert!(peak(&lim, "e_center_pitch_rad") < 0.017 * 1.05);
    let (sf, sl) = (free.stats.steps as f64, lim.stats.steps as f64);
    assert!(sl < 1.25 * sf, "steps {sl} against {sf} unlimited");
    let ratio = |s: &flexmc::sim::integrate::Stats| s.rejected as f64 / s.steps as f64;
    assert!(
        ratio(&lim.stats) < 1.25 * ratio(&free.stats),
        "{:?}",
        lim.stats
    );
}
