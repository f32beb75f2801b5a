//! The time simulation against independent references: a linear closed-loop
//! simulation built from the analytic linear model (small inputs), exact time shift of
//! a pure delay, a tabulated input against its closed form, and the CLI's bad-input
//! handling.

use std::path::Path;
use std::process::Command;

use flexmc::model::vehicle::{load, Vehicle};
use flexmc::schema::simulation::InputDef;
use flexmc::sim::integrate::{rk4, Rhs};
use flexmc::sim::simulate::{simulate, IntegratorDef, SimDef, TimeHistory};
use flexmc::Lti;
use nalgebra::DVector;

mod common;
use common::linear::{linear_closed_loop, wavelet, wavelet_u};

const GREENSITE: &str = "dispersions/vehicles/greensite-maxq.toml";

fn greensite() -> Vehicle {
    load(GREENSITE).expect("shipped vehicle loads")
}

fn def(duration_s: f64, inputs: Vec<InputDef>) -> SimDef {
    SimDef {
        output_dt_s: 0.01,
        integrator: IntegratorDef::Rk4 { dt_s: 5e-4 },
        inputs,
        ..SimDef::new(duration_s)
    }
}

fn run(v: &Vehicle, d: &SimDef) -> TimeHistory {
    simulate(&v.condition(0).unwrap(), d, "test", Path::new(".")).expect("simulation runs")
}

/// ẋ = A x + B u(t) with u the actuator commands.
struct LinearSim<F: Fn(f64) -> Vec<f64>> {
    sys: Lti,
    u: F,
}

impl<F: Fn(f64) -> Vec<f64>> Rhs for LinearSim<F> {
    fn dim(&self) -> usize {
        self.sys.n_states()
    }
    fn eval(
        &mut self,
        t: f64,
        x: &[f64],
        dx: &mut [f64],
    ) -> Result<(), flexmc::sim::integrate::RhsError> {
        let r = &self.sys.a * DVector::from_column_slice(x)
            + &self.sys.b * DVector::from_vec((self.u)(t));
        dx.copy_from_slice(r.as_slice());
        Ok(())
    }
}

/// Linear response on `grid`, one Vec per output.
fn linear_response(v: &Vehicle, amp_rad: f64, grid: &[f64]) -> (Vec<Vec<f64>>, Vec<String>) {
    let (sys, names) = linear_closed_loop(v, 8);
    let prof = move |t: f64| wavelet_u(amp_rad, t);
    let (c, d) = (sys.c.clone(), sys.d.clone());
    let mut sim = LinearSim { sys, u: prof };
    let mut out = vec![Vec::new(); names.len()];
    let x0 = vec![0.0; sim.dim()];
    rk4(&mut sim, &x0, grid, 5e-4, |t, x| {
        let y = &c * DVector::from_column_slice(x) + &d * DVector::from_vec(prof(t));
        for (o, yv) in out.iter_mut().zip(y.iter()) {
            o.push(*yv);
        }
    })
    .expect("linear simulation");
    (out, names)
}

/// Issue check 4: a 0.1° gimbal wavelet through the closed loop (20 ms loop delays,
/// exact in the simulation, Padé order 8 in the linear model) matches the linear
/// simulation to 1e-3 of each channel's peak. The nonlinear response is taken
/// relative to the unforced run (the trim specific force a_B on acc_x). Axial
/// channels (vt_x, acc_x) have no first-order response at all; they must be second
/// order in the amplitude instead.
#[test]
fn small_wavelet_matches_linear_closed_loop() {
    let v = greensite();
    let amp = 0.1f64.to_radians();
    let nl = run(&v, &def(6.0, vec![wavelet(amp)]));
    let free = run(&v, &def(6.0, vec![]));
    let grid = nl.column("t").unwrap().to_vec();
    let (lin, names) = linear_response(&v, amp, &grid);
    let mut worst = (String::new(), 0.0);
    let mut checked = 0;
    for (name, l) in names.iter().zip(&lin) {
        if name == "vt_x_m_s" || name == "acc_x_m_s2" {
            continue;
        }
        let a = nl.column(name).unwrap_or_else(|| panic!("channel {name}"));
        let f = free.column(name).unwrap();
        let peak = l.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let err = a
            .iter()
            .zip(f)
            .zip(l)
            .fold(0.0f64, |m, ((a, f), l)| m.max((a - f - l).abs()));
        if peak == 0.0 {
            // Out-of-plane channels: exactly zero in both.
            assert!(
                err < 1e-14,
                "{name}: linear response zero, nonlinear {err:e}"
            );
            continue;
        }
        let rel = err / peak;
        assert!(
            rel < 1e-3,
            "{name}: error {err:e} is {rel:e} of the peak {peak:e}"
        );
        if rel > worst.1 {
            worst = (name.clone(), rel);
        }
        checked += 1;
    }
    eprintln!(
        "{checked} in-plane channels; worst {} at {:.3e} of peak",
        worst.0, worst.1
    );
    assert!(checked >= 12);
    // Second-order axial response: doubling the amplitude quadruples it.
    let nl2 = run(&v, &def(6.0, vec![wavelet(2.0 * amp)]));
    let peak = |th: &TimeHistory, n: &str| {
        th.column(n)
            .unwrap()
            .iter()
            .zip(free.column(n).unwrap())
            .fold(0.0f64, |m, (a, f)| m.max((a - f).abs()))
    };
    let ratio = peak(&nl2, "vt_x_m_s") / peak(&nl, "vt_x_m_s");
    eprintln!("axial velocity peak ratio for 2x amplitude: {ratio:.5}");
    assert!((ratio - 4.0).abs() < 0.01, "ratio {ratio}");
}

/// Issue check 4, large input: a 5° wavelet on a vehicle rolling at 1 rad/s. The
/// linear model has no gyroscopic or kinematic roll coupling, so its yaw-plane
/// response is identically zero; the nonlinear one is about a fifth of the pitch
/// response (measured 0.23: peak q 9.10e-2 rad/s, peak r 2.13e-2 rad/s).
#[test]
fn large_wavelet_with_roll_rate_differs_from_linear() {
    let v = greensite();
    let mut d = def(3.0, vec![wavelet(5f64.to_radians())]);
    d.initial.insert("p_rad_s".into(), 1.0);
    let nl = run(&v, &d);
    let max = |n: &str| {
        nl.column(n)
            .unwrap()
            .iter()
            .fold(0.0f64, |m, x| m.max(x.abs()))
    };
    let (q, r) = (max("q_rad_s"), max("r_rad_s"));
    eprintln!(
        "5 deg wavelet at p = 1 rad/s: peak q {q:.4e} rad/s, peak r {r:.4e} rad/s (linear r: 0)"
    );
    assert!(r > 0.1 * q, "yaw rate {r:e} vs pitch rate {q:e}");
    // The roll rate is kept (no roll control, no roll torque from a pitch gimbal).
    let p_end = *nl.column("p_rad_s").unwrap().last().unwrap();
    assert!((p_end - 1.0).abs() < 0.05, "p at end {p_end}");
}

fn with_actuator_delay(v: &Vehicle, delay_s: f64) -> Vehicle {
    let mut def = v.definition().clone();
    let c = def.control.as_mut().unwrap();
    for a in &mut c.actuators {
        a.delay_s = delay_s;
    }
    Vehicle::new(def, "delayed").expect("valid")
}

/// A pure actuator delay d shifts the open-loop response by exactly d (the plant
/// starts in equilibrium, so the response is time invariant).
#[test]
fn actuator_delay_is_an_exact_time_shift() {
    let v = greensite();
    let mut d = def(2.0, vec![wavelet(0.01)]);
    d.closed_loop = Some(false);
    let base = run(&with_actuator_delay(&v, 0.0), &d);
    let late = run(&with_actuator_delay(&v, 0.05), &d);
    let shift = 5; // 0.05 s at 0.01 s per row
    for n in [
        "q_rad_s",
        "engine_pitch_rad",
        "bend1_pitch_eta",
        "fuel_z_m",
        "engine_pitch_torque_n_m",
    ] {
        let (a, b) = (base.column(n).unwrap(), late.column(n).unwrap());
        let peak = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(peak > 0.0);
        for k in 0..shift {
            assert!(
                b[k].abs() <= 1e-12 * peak,
                "{n} moved before the delay: {}",
                b[k]
            );
        }
        let err = (shift..a.len()).fold(0.0f64, |m, k| m.max((b[k] - a[k - shift]).abs()));
        assert!(
            err <= 1e-6 * peak,
            "{n}: shifted response differs by {err:e} (peak {peak:e})"
        );
    }
}

/// A tabulated ramp (CSV and Parquet) gives the same history as the ramp profile.
#[test]
fn table_input_equals_closed_form_ramp() {
    let v = greensite();
    let dir = tempdir("table");
    std::fs::write(
        dir.join("cmd.csv"),
        "t,delta\n# ramp then hold\n0,0\n0.5,0\n1.5,0.002\n3,0.002\n",
    )
    .unwrap();
    let mut t = flexmc::dataset::table::Table::new();
    t.col(
        "t",
        "s",
        flexmc::dataset::table::Values::F64(vec![Some(0.0), Some(0.5), Some(1.5), Some(3.0)]),
    );
    t.col(
        "delta",
        "rad",
        flexmc::dataset::table::Values::F64(vec![Some(0.0), Some(0.0), Some(0.002), Some(0.002)]),
    );
    t.write(&dir.join("cmd.parquet")).unwrap();
    let ramp = InputDef::Ramp {
        actuator: "engine_pitch".into(),
        rate_rad_s: 0.002,
        t0_s: 0.5,
        t1_s: Some(1.5),
    };
    let reference = run(&v, &def(2.0, vec![ramp]));
    for file in ["cmd.csv", "cmd.parquet"] {
        let table = InputDef::Table {
            actuator: "engine_pitch".into(),
            file: file.into(),
            time_column: "t".into(),
            column: "delta".into(),
        };
        let th = simulate(
            &v.condition(0).unwrap(),
            &def(2.0, vec![table]),
            "test",
            &dir,
        )
        .expect("runs");
        for n in ["q_rad_s", "pitch_rad", "engine_pitch_cmd_rad"] {
            let (a, b) = (reference.column(n).unwrap(), th.column(n).unwrap());
            let peak = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let err = a
                .iter()
                .zip(b)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(err <= 1e-9 * peak, "{file} {n}: {err:e} vs peak {peak:e}");
        }
    }
}

/// RK4 and Dormand–Prince agree on the closed loop (different integrators, same
/// trajectory) to the expected accuracy.
#[test]
fn rk4_and_dopri5_agree() {
    let v = greensite();
    let mut d = def(4.0, vec![wavelet(0.01)]);
    let a = run(&v, &d);
    d.integrator = IntegratorDef::Dopri5 {
        rtol: 1e-10,
        atol: 1e-12,
        max_step_s: 0.0,
    };
    let b = run(&v, &d);
    for n in [
        "q_rad_s",
        "engine_pitch_rad",
        "fuel_z_m",
        "bend1_pitch_eta_rate",
    ] {
        let (x, y) = (a.column(n).unwrap(), b.column(n).unwrap());
        let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = x
            .iter()
            .zip(y)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        eprintln!("{n}: RK4 vs DP5 {:.2e} of peak", err / peak);
        assert!(err < 1e-4 * peak, "{n}: {err:e} of {peak:e}");
    }
}

fn tempdir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("flexmc-sim-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn cli(args: &[&str]) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args(args)
        .output()
        .expect("binary runs");
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Issue check 7: bad input is refused with a clear message and no file.
#[test]
fn cli_bad_input_clear_error_no_file() {
    let dir = tempdir("bad");
    std::fs::write(dir.join("back.csv"), "t,d\n0,0\n1,0.1\n0.5,0\n").unwrap();
    let back = format!(
        "table:actuator=engine_pitch,file={},column=d",
        dir.join("back.csv").display()
    );
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "--duration",
                "1",
                "--input",
                "step:actuator=nozzle9,amp_rad=0.01",
            ],
            "unknown actuator 'nozzle9'",
        ),
        (
            vec!["--duration", "1", "--init", "warp_rad=1"],
            "unknown channel 'warp_rad'",
        ),
        (
            vec!["--duration", "1", "--input", &back],
            "must increase strictly",
        ),
        (vec!["--duration", "1", "--dt", "0"], "integrator.dt_s"),
        (vec!["--duration", "1", "--dt=-0.001"], "integrator.dt_s"),
        (vec!["--duration", "inf"], "duration_s"),
        (vec!["--duration", "NaN"], "duration_s"),
        (
            vec!["--duration", "1", "--input", "chirp:actuator=engine_pitch"],
            "unknown variant `chirp`",
        ),
        (
            vec!["--duration", "1", "--input", "step:actuator=engine_pitch"],
            "missing field `amp_rad`",
        ),
        (
            vec!["--duration", "1", "--dt", "0.05"],
            "shortest loop/actuator delay",
        ),
    ];
    for (i, (extra, want)) in cases.iter().enumerate() {
        let out = dir.join(format!("th{i}.parquet"));
        let mut args = vec!["simulate", GREENSITE];
        args.extend(extra.iter().copied());
        let o = out.display().to_string();
        args.extend(["--out", &o]);
        let (code, err) = cli(&args);
        assert_eq!(code, 2, "{extra:?}: exit {code}, stderr {err}");
        assert!(
            err.contains(want),
            "{extra:?}: stderr lacks '{want}': {err}"
        );
        assert!(!out.exists(), "{extra:?} left a file");
    }
    // And the good case writes one.
    let out = dir.join("ok.parquet");
    let (code, err) = cli(&[
        "simulate",
        "dispersions/greensite-maxq.toml",
        "--duration",
        "0.5",
        "--input",
        "wavelet:actuator=engine_pitch,amp_rad=0.001745,freq_hz=2,cycles=1",
        "--out",
        &out.display().to_string(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.exists());
}

/// The flow-angle channels against their definitions in closed form, at t = 0 where the
/// state is the one set: the nominal airspeed V = 937.7 m/s along the trajectory x axis,
/// the Greensite vehicle yawed by ψ then pitched by θ (3-2-1) sees the air at α = θ,
/// β = −ψ and a total angle acos(cos θ cos ψ) (spherical trigonometry: the body axis
/// is (cos ψ cos θ, sin ψ cos θ, −sin θ) in the trajectory frame); a velocity
/// perturbation v_T at level attitude gives α = atan(v_z / V), β = asin(v_y / |v|); a
/// vehicle moving with a steady wind, v_T = w, sees no flow at all; q_α is the
/// condition's q̄ = 80 kPa times the total angle.
/// With the condition's air density ρ, q̄ α uses the air-relative speed: a velocity
/// perturbation v_T = (0, v_y, v_z) at level attitude makes |v_air|² = V² + v_y² + v_z²
/// and q_α = ½ ρ |v_air|² α_total (the condition's q̄ without a density).
#[test]
fn q_alpha_uses_the_air_relative_speed_with_a_density() {
    let mut d = greensite().definition().clone();
    let rho = 0.3;
    d.conditions[0].density_kg_m3 = Some(rho);
    let v = Vehicle::new(d, "greensite with density").unwrap();
    let vel = 937.7;
    let (vy, vz) = (12.0, -30.0);
    let mut s = def(0.01, vec![]);
    s.closed_loop = Some(false);
    s.initial.insert("vt_y_m_s".into(), vy);
    s.initial.insert("vt_z_m_s".into(), vz);
    let th = simulate(&v.condition(0).unwrap(), &s, "test", Path::new(".")).unwrap();
    let (t, qa) = (
        th.column("alpha_total_rad").unwrap()[0],
        th.column("q_alpha_pa_rad").unwrap()[0],
    );
    let want = 0.5 * rho * (vel * vel + vy * vy + vz * vz) * t;
    assert!((qa - want).abs() <= 1e-13 * want.abs(), "{qa} vs {want}");
    // Not the condition's q̄ (80 kPa) any more.
    assert!((qa - 80_000.0 * t).abs() > 1e-3 * want.abs());
    let mut bad = greensite().definition().clone();
    bad.conditions[0].density_kg_m3 = Some(-1.0);
    let e = Vehicle::new(bad, "bad").unwrap_err().to_string();
    assert!(e.contains("density_kg_m3"), "{e}");
}

#[test]
fn flow_angles_equal_their_closed_forms() {
    let v = greensite();
    let (vel, qbar) = (937.7, 80_000.0);
    let first = |d: &SimDef, dir: &Path| -> [f64; 4] {
        let th = simulate(&v.condition(0).unwrap(), d, "test", dir).expect("simulation runs");
        ["alpha_rad", "beta_rad", "alpha_total_rad", "q_alpha_pa_rad"]
            .map(|c| th.column(c).expect("flow-angle channel")[0])
    };
    let close = |what: &str, got: f64, want: f64| {
        assert!(
            (got - want).abs() <= 1e-14 * want.abs().max(1.0),
            "{what}: {got} vs {want}"
        )
    };
    for (theta, psi) in [(0.1, 0.2), (-0.3, 0.05), (0.7, -0.9), (1e-7, 0.0)] {
        let mut d = def(0.01, vec![]);
        d.closed_loop = Some(false);
        d.initial.insert("pitch_rad".into(), theta);
        d.initial.insert("yaw_rad".into(), psi);
        let [a, b, t, qa] = first(&d, Path::new("."));
        let total = (theta.cos() * psi.cos()).acos();
        eprintln!("θ {theta} ψ {psi}: α {a} β {b} total {t} (closed form {total})");
        close("alpha", a, theta);
        close("beta", b, -psi);
        // acos loses digits near 1: compare where it still has them.
        if total > 1e-3 {
            close("total", t, total);
        } else {
            close("total", t, theta.hypot(psi));
        }
        close("q alpha", qa, qbar * t);
    }
    let (vy, vz) = (12.0, -30.0);
    let mut d = def(0.01, vec![]);
    d.closed_loop = Some(false);
    d.initial.insert("vt_y_m_s".into(), vy);
    d.initial.insert("vt_z_m_s".into(), vz);
    let [a, b, _, _] = first(&d, Path::new("."));
    close("alpha of v_T", a, (vz / vel).atan());
    close(
        "beta of v_T",
        b,
        (vy / (vel * vel + vy * vy + vz * vz).sqrt()).asin(),
    );
    let dir = tempdir("flow");
    std::fs::write(
        dir.join("wind.csv"),
        "t,wind_y_m_s,wind_z_m_s\n0,12,-30\n1,12,-30\n",
    )
    .unwrap();
    d.wind = Some(flexmc::schema::simulation::WindDef {
        file: "wind.csv".into(),
        heading_deg: None,
        flight_path_deg: None,
    });
    let [a, b, t, qa] = first(&d, &dir);
    assert!(a.abs() < 1e-15 && b.abs() < 1e-15 && t.abs() < 1e-15 && qa.abs() < 1e-10);
    d.initial.clear();
    let [a, b, _, _] = first(&d, &dir);
    close("alpha in wind", a, (-vz / vel).atan());
    close(
        "beta in wind",
        b,
        (-vy / (vel * vel + vy * vy + vz * vz).sqrt()).asin(),
    );
}
