//! Time-varying simulation, against independent references: with constant
//! parameters it is the time-invariant simulation bit for bit; a rigid vehicle in a
//! tabulated dynamic-pressure ramp follows its closed-form planar equations integrated
//! here; small inputs on the time-varying nonlinear model follow a linear time-varying
//! simulation built from the analytic linear model at every step.

mod common;

use std::path::{Path, PathBuf};

use common::linear::{linear_closed_loop, wavelet, wavelet_u};
use flexmc::model::flight::Flight;
use flexmc::model::vehicle::load;
use flexmc::schema::simulation::InputDef;
use flexmc::sim::integrate::{rk4, Rhs};
use flexmc::sim::simulate::{simulate, IntegratorDef, SimDef, TimeHistory};
use flexmc::sim::varying::simulate_flight;
use flexmc::Lti;
use nalgebra::DVector;

const GREENSITE: &str = "dispersions/vehicles/greensite-maxq.toml";

fn tempdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexmc-varying-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A flight file over (t, vehicle file) states, with an optional trajectory table.
fn flight_file(dir: &Path, states: &[(f64, PathBuf)], trajectory: Option<&str>) -> PathBuf {
    let mut s = "name = \"test-flight\"\n".to_string();
    if let Some(csv) = trajectory {
        std::fs::write(dir.join("trajectory.csv"), csv).unwrap();
        s.push_str("[trajectory]\nfile = \"trajectory.csv\"\n");
    }
    for (t, p) in states {
        s.push_str(&format!(
            "\n[[mass_states]]\nt_s = {t:?}\nvehicle = {:?}\n",
            std::fs::canonicalize(p).unwrap().display().to_string()
        ));
    }
    let p = dir.join("flight.toml");
    std::fs::write(&p, s).unwrap();
    p
}

fn def(duration_s: f64, integrator: IntegratorDef, inputs: Vec<InputDef>) -> SimDef {
    SimDef {
        output_dt_s: 0.01,
        integrator,
        inputs,
        ..SimDef::new(duration_s)
    }
}

fn run_flight(f: &Flight, start_s: f64, d: &SimDef) -> TimeHistory {
    run_knots(f, start_s, 0.1, d, Path::new("."))
}

fn run_knots(f: &Flight, start_s: f64, param_dt_s: f64, d: &SimDef, dir: &Path) -> TimeHistory {
    let mut d = d.clone();
    d.start_s = Some(start_s);
    d.param_dt_s = Some(param_dt_s);
    simulate_flight(f, None, &d, "test", dir).expect("time-varying run")
}

/// Issue check 3a: a flight whose two mass states are the same Greensite file is the
/// fixed vehicle at every time, so the time-varying closed-loop run (knots every 0.1 s,
/// blended) equals `simulate` on the vehicle in every channel, bit for bit, with RK4
/// and with the adaptive integrator; `t_flight_s` is the start plus `t`.
#[test]
fn constant_parameters_equal_the_time_invariant_simulation_bit_for_bit() {
    let dir = tempdir("constant");
    let g = PathBuf::from(GREENSITE);
    let f = Flight::load(&flight_file(&dir, &[(0.0, g.clone()), (10.0, g)], None)).unwrap();
    let v = load(GREENSITE).unwrap();
    for integ in [
        IntegratorDef::Rk4 { dt_s: 1e-3 },
        IntegratorDef::Dopri5 {
            rtol: 1e-8,
            atol: 1e-10,
            max_step_s: 0.0,
        },
    ] {
        let d = def(3.0, integ, vec![wavelet(0.5f64.to_radians())]);
        let lti = simulate(&v.condition(0).unwrap(), &d, "test", Path::new(".")).unwrap();
        let tv = run_flight(&f, 4.25, &d);
        assert_eq!(tv.stats.steps, lti.stats.steps);
        let mut n = 0;
        for (name, col) in lti.names.iter().zip(&lti.columns) {
            let other = tv.column(name).unwrap_or_else(|| panic!("{name} missing"));
            assert_eq!(other.len(), col.len());
            for (i, (a, b)) in col.iter().zip(other).enumerate() {
                assert_eq!(
                    a.to_bits(),
                    b.to_bits(),
                    "{name} row {i}: LTI {a:e} vs time-varying {b:e}"
                );
            }
            n += 1;
        }
        let t = tv.column("t").unwrap();
        for (tf, t) in tv.column("t_flight_s").unwrap().iter().zip(t) {
            assert_eq!(*tf, 4.25 + t);
        }
        let peak = lti
            .column("q_rad_s")
            .unwrap()
            .iter()
            .fold(0.0f64, |m, x| m.max(x.abs()));
        eprintln!(
            "{n} channels x {} rows equal; peak q {peak:.3e} rad/s",
            t.len()
        );
        assert!(peak > 1e-3, "the run must move");
    }
}

/// A rigid body (CM at the origin) with normal-force aerodynamics: no thrust, no
/// effectors.
const RIGID: &str = r#"
name = "rigid"
[base]
mass_kg = 70000.0
cm_m = [0.0, 0.0, 0.0]
inertia_kg_m2 = [[3.0e5, 0.0, 0.0], [0.0, 3.0e6, 0.0], [0.0, 0.0, 3.0e6]]
[[conditions]]
name = "c"
velocity_m_s = 900.0
dynamic_pressure_pa = 20000.0
axial_force_other_n = 0.0
[conditions.aero]
cn_alpha = 1.3
ref_area_m2 = 10.0
cp_m = [-4.0, 0.0, 0.0]
"#;

/// Dynamic pressure rising from 10 to 40 kPa over 6 s, then falling to 20 kPa at 20 s.
const RAMP: &str = "t_s,velocity_m_s,dynamic_pressure_pa\n0,900,10000\n6,900,40000\n20,900,20000\n";

fn q_dyn(t: f64) -> f64 {
    if t <= 6.0 {
        10_000.0 + 30_000.0 * t / 6.0
    } else {
        40_000.0 - 20_000.0 * (t - 6.0) / 14.0
    }
}

/// The planar pitch equations of a rigid body in body axes (u forward, w down, pitch
/// rate q, pitch θ) with the normal force Z = −q̄ S C_Nα (θ + w/V) at the centre of
/// pressure l = x_cp − x_cm ahead of the CM:
/// m(u̇ + q w) = 0, m(ẇ − q u) = Z, J q̇ = −l Z, θ̇ = q.
fn planar(t_flight: f64, s: &[f64; 4]) -> [f64; 4] {
    planar_in_wind(t_flight, s, 0.0)
}

/// [`planar`] in a wind g along the trajectory frame's z (down): the air-relative
/// body velocity is v − C_BT g, so w_air = w − g cos θ (u_air does not enter Z).
fn planar_in_wind(t_flight: f64, s: &[f64; 4], g: f64) -> [f64; 4] {
    let (m, j, sref, cn, vel, l) = (70_000.0, 3.0e6, 10.0, 1.3, 900.0, -4.0);
    let [u, w, q, th] = *s;
    let z = -q_dyn(t_flight) * sref * cn * (th + (w - g * th.cos()) / vel);
    [-q * w, q * u + z / m, -l * z / j, q]
}

/// RK4 at about `h` between the grid times of `grid` (from flight time `start`).
fn reference<F: Fn(f64, &[f64; 4]) -> [f64; 4]>(
    f: F,
    start: f64,
    grid: &[f64],
    s0: [f64; 4],
    h: f64,
) -> Vec<[f64; 4]> {
    let mut s = s0;
    let mut out = vec![s];
    let mut t = 0.0;
    let add = |a: &[f64; 4], b: &[f64; 4], c: f64| {
        [
            a[0] + c * b[0],
            a[1] + c * b[1],
            a[2] + c * b[2],
            a[3] + c * b[3],
        ]
    };
    for k in 1..grid.len() {
        let n = ((grid[k] - grid[k - 1]) / h).round() as usize;
        let hh = (grid[k] - grid[k - 1]) / n as f64;
        for _ in 0..n {
            let k1 = f(start + t, &s);
            let k2 = f(start + t + hh / 2.0, &add(&s, &k1, hh / 2.0));
            let k3 = f(start + t + hh / 2.0, &add(&s, &k2, hh / 2.0));
            let k4 = f(start + t + hh, &add(&s, &k3, hh));
            for i in 0..4 {
                s[i] += hh / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            t += hh;
        }
        out.push(s);
    }
    out
}

/// Worst difference of the four planar channels from `refs`, relative to each peak.
fn planar_error(th: &TimeHistory, refs: &[[f64; 4]]) -> f64 {
    let mut worst = 0.0f64;
    for (i, name) in ["vt_x_m_s", "vt_z_m_s", "q_rad_s", "pitch_rad"]
        .iter()
        .enumerate()
    {
        let col = th.column(name).unwrap();
        let peak = refs.iter().fold(0.0f64, |m, r| m.max(r[i].abs()));
        let err = col
            .iter()
            .zip(refs)
            .fold(0.0f64, |m, (a, r)| m.max((a - r[i]).abs()));
        eprintln!(
            "{name}: peak {peak:.4e}, worst difference {err:.2e} ({:.1e} of peak)",
            err / peak
        );
        worst = worst.max(err / peak);
    }
    worst
}

/// Issue check 3b: a rigid vehicle through a tabulated dynamic-pressure ramp (with a
/// breakpoint inside the window, at 6 s), released with a pitch rate of 0.05 rad/s at
/// 2 s, follows its closed-form planar equations integrated here by RK4 at 25 µs to
/// 1e-10 of each channel's peak, with knots every 0.1 s or every 5 s; the same vehicle frozen at the start's dynamic
/// pressure is off by more than 10 %.
#[test]
fn rigid_vehicle_in_a_dynamic_pressure_ramp_follows_its_planar_equations() {
    let dir = tempdir("rigid");
    let veh = dir.join("rigid.toml");
    std::fs::write(&veh, RIGID).unwrap();
    let f = Flight::load(&flight_file(
        &dir,
        &[(0.0, veh.clone()), (20.0, veh)],
        Some(RAMP),
    ))
    .unwrap();
    let mut d = def(8.0, IntegratorDef::Rk4 { dt_s: 1e-4 }, vec![]);
    d.initial.insert("q_rad_s".into(), 0.05);
    let tv = run_flight(&f, 2.0, &d);
    // The reference: RK4 at 25 µs on the planar equations.
    let grid = tv.column("t").unwrap();
    let refs = reference(planar, 2.0, grid, [0.0, 0.0, 0.05, 0.0], 2.5e-5);
    let worst = planar_error(&tv, &refs);
    assert!(worst < 1e-10, "worst {worst:e} of peak");
    // The right-hand side is affine in the dynamic pressure and the table is linear
    // between its rows, so knots 5 s apart (plus the 6-s breakpoint, always a knot)
    // give the same history to rounding.
    let coarse = run_knots(&f, 2.0, 5.0, &d, Path::new("."));
    let (a, b) = (
        coarse.column("q_rad_s").unwrap(),
        tv.column("q_rad_s").unwrap(),
    );
    let diff = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    eprintln!("knots every 5 s instead of 0.1 s: q differs by {diff:.1e} rad/s");
    assert!(diff < 1e-13);
    // The ramp matters: frozen at 2 s the pitch history is far off.
    let v0 = f.vehicle_at(2.0).unwrap();
    let frozen = simulate(&v0.condition(0).unwrap(), &d, "test", Path::new(".")).unwrap();
    let (a, b) = (
        frozen.column("pitch_rad").unwrap(),
        tv.column("pitch_rad").unwrap(),
    );
    let peak = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let off = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    eprintln!("frozen at 2 s: pitch off by {:.2} of its peak", off / peak);
    assert!(off > 0.1 * peak);
}

/// The Greensite vehicle 10 s later, lighter and stiffer: base mass −20 %, pitch/yaw
/// inertia −25 %, slosh mass −40 % at +25 % frequency, bending +15 %.
fn greensite_later(dir: &Path) -> PathBuf {
    let mut v: toml::Table = std::fs::read_to_string(GREENSITE).unwrap().parse().unwrap();
    let scale = |t: &mut toml::Table, k: &str, f: f64| {
        let x = t[k].as_float().unwrap();
        t.insert(k.into(), toml::Value::Float(x * f));
    };
    let base = v["base"].as_table_mut().unwrap();
    scale(base, "mass_kg", 0.8);
    let inertia = base["inertia_kg_m2"].as_array_mut().unwrap();
    for i in 1..3 {
        let row = inertia[i].as_array_mut().unwrap();
        let x = row[i].as_float().unwrap();
        row[i] = toml::Value::Float(x * 0.75);
    }
    for s in v["slosh"].as_array_mut().unwrap() {
        let s = s.as_table_mut().unwrap();
        scale(s, "mass_kg", 0.6);
        scale(s, "freq_hz", 1.25);
    }
    for m in v["modes"].as_array_mut().unwrap() {
        scale(m.as_table_mut().unwrap(), "freq_hz", 1.15);
    }
    let p = dir.join("greensite-later.toml");
    std::fs::write(&p, toml::to_string(&v).unwrap()).unwrap();
    p
}

/// ẋ = A(t) x + B(t) u(t): the analytic closed loop of the flight's vehicle at every
/// evaluation time (rebuilt from the interpolated vehicle file, cached per time).
struct Ltv<'a> {
    flight: &'a Flight,
    start_s: f64,
    amp_rad: f64,
    cache: Vec<(f64, Lti)>,
    builds: usize,
}

impl Ltv<'_> {
    fn at(&mut self, t: f64) -> &Lti {
        if let Some(i) = self.cache.iter().position(|(s, _)| *s == t) {
            return &self.cache[i].1;
        }
        let v = self.flight.tracked_vehicle_at(self.start_s + t).unwrap();
        let (sys, _) = linear_closed_loop(&v, 6);
        self.builds += 1;
        if self.cache.len() == 3 {
            self.cache.remove(0);
        }
        self.cache.push((t, sys));
        &self.cache.last().unwrap().1
    }
}

impl Rhs for Ltv<'_> {
    fn dim(&self) -> usize {
        self.cache[0].1.n_states()
    }
    fn eval(
        &mut self,
        t: f64,
        x: &[f64],
        dx: &mut [f64],
    ) -> Result<(), flexmc::sim::integrate::RhsError> {
        let u = DVector::from_vec(wavelet_u(self.amp_rad, t));
        let sys = self.at(t);
        let r = &sys.a * DVector::from_column_slice(x) + &sys.b * u;
        dx.copy_from_slice(r.as_slice());
        Ok(())
    }
}

/// Issue check 3c: a 0.1° gimbal wavelet through the closed loop while the vehicle
/// lightens and stiffens and the dynamic pressure climbs from 60 to 95 kPa (and the
/// speed from 800 to 1000 m/s) over 10 s, simulated from 3 to 6 s on the nonlinear
/// time-varying model, matches a linear time-varying simulation whose matrices are
/// the analytic closed loop (Padé order 6 for the 20-ms loop delays) rebuilt from the
/// vehicle at every evaluation time, to 1e-4 of each in-plane channel's peak. The
/// linear model frozen at 3 s misses by more than 5 times that in some channel.
#[test]
fn small_inputs_on_the_time_varying_model_match_the_linear_time_varying_model() {
    let dir = tempdir("ltv");
    let later = greensite_later(&dir);
    let traj = "t_s,velocity_m_s,dynamic_pressure_pa\n0,800,60000\n10,1000,95000\n";
    let f = Flight::load(&flight_file(
        &dir,
        &[(0.0, PathBuf::from(GREENSITE)), (10.0, later)],
        Some(traj),
    ))
    .unwrap();
    let (start, dur, amp) = (3.0, 3.0, 0.1f64.to_radians());
    let d = def(dur, IntegratorDef::Rk4 { dt_s: 5e-4 }, vec![wavelet(amp)]);
    let nl = run_flight(&f, start, &d);
    let free = run_flight(
        &f,
        start,
        &def(dur, IntegratorDef::Rk4 { dt_s: 5e-4 }, vec![]),
    );
    let grid = nl.column("t").unwrap().to_vec();
    // The linear time-varying run at 1 ms steps.
    let mut ltv = Ltv {
        flight: &f,
        start_s: start,
        amp_rad: amp,
        cache: Vec::new(),
        builds: 0,
    };
    let names = linear_closed_loop(&f.tracked_vehicle_at(start).unwrap(), 6).1;
    ltv.at(0.0);
    let x0 = vec![0.0; ltv.dim()];
    let mut xs: Vec<Vec<f64>> = Vec::new();
    rk4(&mut ltv, &x0, &grid, 1e-3, |_, x| xs.push(x.to_vec())).unwrap();
    let mut lin = vec![Vec::new(); names.len()];
    for (t, x) in grid.iter().zip(&xs) {
        let u = DVector::from_vec(wavelet_u(amp, *t));
        let sys = ltv.at(*t);
        let y = &sys.c * DVector::from_column_slice(x) + &sys.d * u;
        for (o, v) in lin.iter_mut().zip(y.iter()) {
            o.push(*v);
        }
    }
    eprintln!("linear time-varying run: {} closed-loop builds", ltv.builds);
    // The frozen linear model at 3 s.
    let (sys0, _) = linear_closed_loop(&f.tracked_vehicle_at(start).unwrap(), 6);
    let mut frozen_sim = Ltv {
        flight: &f,
        start_s: start,
        amp_rad: amp,
        cache: vec![(f64::NAN, sys0.clone())],
        builds: 0,
    };
    struct Frozen<'a, 'b>(&'a mut Ltv<'b>);
    impl Rhs for Frozen<'_, '_> {
        fn dim(&self) -> usize {
            self.0.cache[0].1.n_states()
        }
        fn eval(
            &mut self,
            t: f64,
            x: &[f64],
            dx: &mut [f64],
        ) -> Result<(), flexmc::sim::integrate::RhsError> {
            let u = DVector::from_vec(wavelet_u(self.0.amp_rad, t));
            let sys = &self.0.cache[0].1;
            let r = &sys.a * DVector::from_column_slice(x) + &sys.b * u;
            dx.copy_from_slice(r.as_slice());
            Ok(())
        }
    }
    let mut fx: Vec<Vec<f64>> = Vec::new();
    rk4(&mut Frozen(&mut frozen_sim), &x0, &grid, 1e-3, |_, x| {
        fx.push(x.to_vec())
    })
    .unwrap();
    let frozen: Vec<Vec<f64>> = (0..names.len())
        .map(|i| {
            grid.iter()
                .zip(&fx)
                .map(|(t, x)| {
                    let u = DVector::from_vec(wavelet_u(amp, *t));
                    (sys0.c.row(i) * DVector::from_column_slice(x) + sys0.d.row(i) * u)[0]
                })
                .collect()
        })
        .collect();
    let mut worst = (String::new(), 0.0);
    let mut frozen_worst = (String::new(), 0.0f64);
    let mut checked = 0;
    for ((name, l), fr) in names.iter().zip(&lin).zip(&frozen) {
        if name == "vt_x_m_s" || name == "acc_x_m_s2" {
            continue; // no first-order axial response
        }
        let a = nl.column(name).unwrap_or_else(|| panic!("channel {name}"));
        let z = free.column(name).unwrap();
        let peak = l.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if peak == 0.0 {
            continue; // out-of-plane
        }
        let err = a
            .iter()
            .zip(z)
            .zip(l)
            .fold(0.0f64, |m, ((a, z), l)| m.max((a - z - l).abs()));
        let ferr = a
            .iter()
            .zip(z)
            .zip(fr)
            .fold(0.0f64, |m, ((a, z), l)| m.max((a - z - l).abs()));
        let rel = err / peak;
        assert!(
            rel < 1e-4,
            "{name}: {err:e} is {rel:e} of the peak {peak:e}"
        );
        if rel > worst.1 {
            worst = (name.clone(), rel);
        }
        if ferr / peak > frozen_worst.1 {
            frozen_worst = (name.clone(), ferr / peak);
        }
        checked += 1;
    }
    eprintln!(
        "{checked} in-plane channels; worst {} at {:.2e} of peak; frozen at 3 s: worst {} at {:.2e}",
        worst.0, worst.1, frozen_worst.0, frozen_worst.1
    );
    assert!(checked >= 12);
    assert!(frozen_worst.1 > 1e-2, "the variation must matter");
}

/// The knot blend is second order in the knot spacing where a parameter enters
/// non-affinely (mass and inertia through M⁻¹): on the lightening Greensite flight the
/// difference from knots every 1/32 s falls about fourfold per halving of the spacing
/// from 1 s.
#[test]
fn knot_spacing_converges_at_second_order() {
    let dir = tempdir("knots");
    let later = greensite_later(&dir);
    let f = Flight::load(&flight_file(
        &dir,
        &[(0.0, PathBuf::from(GREENSITE)), (10.0, later)],
        None,
    ))
    .unwrap();
    let d = def(
        4.0,
        IntegratorDef::Rk4 { dt_s: 1e-3 },
        vec![wavelet(0.5f64.to_radians())],
    );
    let run = |dt: f64| run_knots(&f, 2.0, dt, &d, Path::new("."));
    let fine = run(1.0 / 32.0);
    let diff = |th: &TimeHistory| {
        ["q_rad_s", "pitch_rad", "fuel_z_m", "bend1_pitch_eta"]
            .iter()
            .map(|n| {
                let (a, b) = (th.column(n).unwrap(), fine.column(n).unwrap());
                let peak = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                a.iter()
                    .zip(b)
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
                    / peak
            })
            .fold(0.0, f64::max)
    };
    let errs: Vec<f64> = [1.0, 0.5, 0.25].iter().map(|dt| diff(&run(*dt))).collect();
    eprintln!("knots every 1, 1/2, 1/4 s: relative difference from 1/32 s {errs:?}");
    for w in errs.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (3.0..5.5).contains(&ratio),
            "ratio {ratio} (errors {errs:?})"
        );
    }
}

/// The trajectory climbing from 1 to 9 km over 20 s (altitude column) with the ramp's
/// dynamic pressure.
const CLIMB: &str = "t_s,velocity_m_s,dynamic_pressure_pa,altitude_m\n0,900,10000,1000\n6,900,40000,3400\n20,900,20000,9000\n";

/// A wind shear against altitude: zero at 1 km, 20 m/s down at 5 km, zero at 10 km.
const SHEAR: &str = "altitude_m,wind_z_m_s\n1000,0\n5000,20\n10000,0\n";

fn shear_at(t_flight: f64) -> f64 {
    let alt = if t_flight <= 6.0 {
        1000.0 + 2400.0 * t_flight / 6.0
    } else {
        3400.0 + 5600.0 * (t_flight - 6.0) / 14.0
    };
    if alt <= 5000.0 {
        20.0 * (alt - 1000.0) / 4000.0
    } else {
        20.0 * (10_000.0 - alt) / 5000.0
    }
}

/// A wind table against altitude on a flight: the rigid vehicle of the ramp test,
/// climbing through a shear (the trajectory's altitude at each flight time looked up
/// in the wind table), follows the planar equations with the air-relative velocity to
/// 1e-10 of each channel's peak, and its flow angle α (and α_total, q̄ α_total) is the
/// reference solution's air-relative velocity angle to 1e-9 of the peak; the wind
/// channel is the table's value. Against
/// altitude without a flight the table is refused, naming the field.
#[test]
fn a_wind_table_against_altitude_follows_the_planar_equations_in_wind() {
    let dir = tempdir("wind");
    let veh = dir.join("rigid.toml");
    std::fs::write(&veh, RIGID).unwrap();
    std::fs::write(dir.join("shear.csv"), SHEAR).unwrap();
    let f = Flight::load(&flight_file(
        &dir,
        &[(0.0, veh.clone()), (20.0, veh)],
        Some(CLIMB),
    ))
    .unwrap();
    let mut d = def(10.0, IntegratorDef::Rk4 { dt_s: 1e-4 }, vec![]);
    d.wind = Some(flexmc::schema::simulation::WindDef {
        file: "shear.csv".into(),
        heading_deg: None,
        flight_path_deg: None,
    });
    let tv = run_knots(&f, 2.0, 0.1, &d, &dir);
    let grid = tv.column("t").unwrap();
    let refs = reference(
        |t, s| planar_in_wind(t, s, shear_at(t)),
        2.0,
        grid,
        [0.0; 4],
        2.5e-5,
    );
    let worst = planar_error(&tv, &refs);
    assert!(worst < 1e-10, "worst {worst:e} of peak");
    // The flow angle from the reference solution: the air-relative body velocity
    // (V cos θ + u + g sin θ, w + V sin θ − g cos θ) in the pitch plane; q_α with the
    // trajectory's q̄ at that flight time.
    let t_flight = tv.column("t_flight_s").unwrap();
    let alpha_ref: Vec<f64> = refs
        .iter()
        .zip(t_flight)
        .map(|([u, w, _, th], t)| {
            let g = shear_at(*t);
            (w + 900.0 * th.sin() - g * th.cos()).atan2(900.0 * th.cos() + u + g * th.sin())
        })
        .collect();
    let a_peak = alpha_ref.iter().fold(0.0f64, |m, a| m.max(a.abs()));
    let err = |name: &str, want: &dyn Fn(usize) -> f64| {
        let col = tv.column(name).unwrap();
        (0..col.len()).fold(0.0f64, |m, i| m.max((col[i] - want(i)).abs()))
    };
    let e_alpha = err("alpha_rad", &|i| alpha_ref[i]) / a_peak;
    let e_total = err("alpha_total_rad", &|i| alpha_ref[i].abs()) / a_peak;
    let e_beta = err("beta_rad", &|_| 0.0);
    let e_qa = err("q_alpha_pa_rad", &|i| {
        q_dyn(t_flight[i]) * alpha_ref[i].abs()
    }) / (40_000.0 * a_peak);
    eprintln!(
        "flow angle: peak α {a_peak:.4e} rad; α {e_alpha:.1e}, total {e_total:.1e}, q α {e_qa:.1e} of peak, β {e_beta:.1e} rad"
    );
    assert!(a_peak > 5e-3, "the shear must tilt the flow");
    assert!(e_alpha < 1e-9 && e_total < 1e-9 && e_qa < 1e-9 && e_beta < 1e-15);
    let wz = tv.column("wind_z_m_s").unwrap();
    for (t, w) in tv.column("t_flight_s").unwrap().iter().zip(wz) {
        assert!((w - shear_at(*t)).abs() < 1e-9, "wind at {t} s: {w}");
    }
    let peak = tv
        .column("pitch_rad")
        .unwrap()
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()));
    eprintln!(
        "peak wind {:.2} m/s, peak pitch {peak:.3e} rad",
        wz.iter().fold(0.0f64, |m, x| m.max(*x))
    );
    assert!(peak > 1e-3, "the shear must move the vehicle");
    // Without a flight an altitude has no meaning.
    let v = load(veh_path(&dir)).unwrap();
    let e = simulate(&v.condition(0).unwrap(), &d, "wind-test", &dir)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("wind-test")
            && e.contains("wind.file")
            && e.contains("needs a simulation over a flight"),
        "{e}"
    );
}

fn veh_path(dir: &Path) -> PathBuf {
    dir.join("rigid.toml")
}

/// The study text shared by the vehicle and the flight form of the check below.
const STUDY_TAIL: &str = r#"
samples = 6
seed = 7
scheme = "latin_hypercube"

[analysis]
margins = false

[[dispersions]]
target = "base.mass_kg"
dist = "normal"
three_sigma = 0.05
apply = "relative"

[[dispersions]]
target = "slosh[fuel].freq_hz"
dist = "normal"
three_sigma = 0.2
apply = "relative"

[[dispersions]]
target = "modes[*].freq_hz"
dist = "normal"
three_sigma = 0.1
apply = "relative"
shared = true
"#;

const STUDY_SIM: &str = r#"
duration_s = 2.0
integrator = { method = "rk4", dt_s = 0.001 }
inputs = [{ type = "wavelet", actuator = "engine_pitch", amp_rad = 0.01, freq_hz = 1.0, cycles = 2.0, t0_s = 0.1 }]
keep = ["pitch_rad", "q_rad_s", "engine_pitch_rad", "fuel_z_m", "bend1_pitch_eta"]
"#;

/// A study's `[simulation]` over a flight applies each sample's draws at every knot:
/// on a flight whose mass states are all the Greensite file, every dispersed sample's
/// time history equals (bit for bit) the time-invariant simulation of the same study
/// on the vehicle file — the same draws, a different path (sampler on each knot's
/// tracked definition, blended knot systems). The flight form needs start_s, and a
/// window outside the mass states is refused naming it.
#[test]
fn a_study_simulation_over_a_flight_applies_the_draws_at_every_knot() {
    let dir = tempdir("study");
    let g = std::fs::canonicalize(GREENSITE).unwrap();
    let f = flight_file(&dir, &[(0.0, g.clone()), (10.0, g.clone())], None);
    let vehicle_study = dir.join("vehicle.toml");
    std::fs::write(
        &vehicle_study,
        format!(
            "name = \"v\"\n{STUDY_TAIL}\n[[conditions]]\nvehicle = {:?}\n\n[simulation]\n{STUDY_SIM}",
            g.display().to_string()
        ),
    )
    .unwrap();
    let flight_study = |extra: &str| {
        let p = dir.join("flight-study.toml");
        std::fs::write(
            &p,
            format!(
                "name = \"f\"\n{STUDY_TAIL}\n[[conditions]]\nflight = {:?}\n\n[simulation]\n{extra}{STUDY_SIM}",
                f.display().to_string()
            ),
        )
        .unwrap();
        p
    };
    use flexmc::study::{evaluate_sample, SampleStatus, Study};
    let sv = Study::load(&vehicle_study).unwrap();
    let sf = Study::load(&flight_study("start_s = 5.5\nparam_dt_s = 0.25\n")).unwrap();
    let mut moved = 0.0f64;
    for id in 0..=6 {
        let a = evaluate_sample(&sv, id).unwrap();
        let b = evaluate_sample(&sf, id).unwrap();
        assert_eq!(a.status, SampleStatus::Ok);
        assert_eq!(b.status, SampleStatus::Ok, "{}", b.message);
        assert_eq!(a.values, b.values, "sample {id}: the same draws");
        let (ha, hb) = (
            a.conditions[0].history.as_ref().unwrap(),
            b.conditions[0].history.as_ref().unwrap(),
        );
        for (name, col) in ha.names.iter().zip(&ha.columns) {
            let other = hb.column(name).unwrap();
            assert!(
                col.iter()
                    .zip(other)
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "sample {id}: {name} differs"
            );
        }
        assert_eq!(hb.column("t_flight_s").unwrap()[0], 5.5);
        if id > 0 {
            let nominal = evaluate_sample(&sv, 0).unwrap();
            let h0 = nominal.conditions[0].history.as_ref().unwrap();
            let (x, y) = (
                h0.column("fuel_z_m").unwrap(),
                ha.column("fuel_z_m").unwrap(),
            );
            moved = moved.max(
                x.iter()
                    .zip(y)
                    .fold(0.0f64, |m, (x, y)| m.max((x - y).abs())),
            );
        }
    }
    assert!(
        moved > 1e-6,
        "the dispersions must change the histories ({moved:e})"
    );
    let e = Study::load(&flight_study("")).unwrap_err().to_string();
    assert!(e.contains("simulation.start_s"), "{e}");
    let e = Study::load(&flight_study("start_s = 9.0\n"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("start_s") && e.contains("outside the flight"),
        "{e}"
    );
}

/// A draw that makes the vehicle invalid part-way through a simulation over a flight
/// rejects the sample, as an invalid draw does in a vehicle study (it is not a failed
/// computation): the base mass falls from 69,800 kg to 55,840 kg over 10 s, and an
/// additive −60,500…−60,000 kg leaves it positive at the 5.5 s start (62,122 kg
/// nominal) and negative by the window's end at 7.5 s (59,330 kg), so every dispersed
/// sample is rejected naming the knot's flight time and the field, while the nominal
/// runs.
#[test]
fn a_draw_invalid_at_a_later_knot_rejects_the_sample() {
    let dir = tempdir("reject");
    let g = std::fs::canonicalize(GREENSITE).unwrap();
    let later = greensite_later(&dir);
    let f = flight_file(&dir, &[(0.0, g), (10.0, later)], None);
    let p = dir.join("reject-study.toml");
    std::fs::write(
        &p,
        format!(
            "name = \"r\"\nsamples = 4\nseed = 3\n\n[analysis]\nmargins = false\n\n\
             [[dispersions]]\ntarget = \"base.mass_kg\"\ndist = \"uniform\"\nlower = -60500.0\nupper = -60000.0\napply = \"additive\"\n\n\
             [[conditions]]\nflight = {:?}\n\n[simulation]\nstart_s = 5.5\nparam_dt_s = 0.25\n{STUDY_SIM}",
            f.display().to_string()
        ),
    )
    .unwrap();
    use flexmc::study::{evaluate_sample, SampleStatus, Study};
    let s = Study::load(&p).unwrap();
    let nominal = evaluate_sample(&s, 0).unwrap();
    assert_eq!(nominal.status, SampleStatus::Ok, "{}", nominal.message);
    for id in 1..=4 {
        let r = evaluate_sample(&s, id).unwrap();
        eprintln!("sample {id}: {:?} {}", r.status, r.message);
        assert_eq!(
            r.status,
            SampleStatus::Rejected,
            "sample {id}: {}",
            r.message
        );
        assert!(
            r.message.contains("at flight time") && r.message.contains("mass_kg"),
            "{}",
            r.message
        );
    }
}

/// A loop delay that differs between mass states cannot be simulated over a window
/// (the delay line's length is fixed): refused naming the loop, both delays and the
/// flight file that sets them.
#[test]
fn a_delay_that_varies_along_the_window_is_refused_naming_the_flight_and_the_loop() {
    let dir = tempdir("delay-varies");
    let text = std::fs::read_to_string(GREENSITE).unwrap();
    let later = dir.join("later.toml");
    std::fs::write(&later, text.replacen("delay_s = 0.02", "delay_s = 0.03", 1)).unwrap();
    let f = flight_file(
        &dir,
        &[(0.0, PathBuf::from(GREENSITE)), (10.0, later)],
        None,
    );
    let flight = Flight::load(&f).unwrap();
    let mut d = def(1.0, IntegratorDef::Rk4 { dt_s: 0.005 }, vec![]);
    d.start_s = Some(0.0);
    d.param_dt_s = Some(0.5);
    let e = simulate_flight(&flight, None, &d, "test", &dir)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("loop 0 delay") && e.contains("0.02 s") && e.contains("flight.toml"),
        "{e}"
    );
}
