//! The broken-loop frequency response measured from the nonlinear simulation
//! (sinestream) against the analytic loop-at-a-time response of the linear model
//! (whose agreement with the nonlinear model's Jacobian `tests/nonlinear.rs` checks):
//! at a small injection the two are the same loop, so they agree to the accuracy of
//! the measurement.

mod common;

use flexmc::frequency::loops::{BreakAt, DelayModel, LoopSystem};
use flexmc::model::vehicle::load;
use flexmc::sim::response::{sim_response, SineStream};

/// Greensite max-q pitch loop, 24 frequencies from 0.05 to 5 Hz (the low-frequency
/// gain margin at 0.066 Hz, the rigid crossover at 0.43 Hz, slosh at 0.82 Hz, the
/// high-frequency gain margin at 2.0 Hz, first bending at 3.03 Hz): every point within
/// 0.1 dB and 1° of the analytic L at a 1e-3 rad injection.
#[test]
fn simulated_sinestream_equals_the_analytic_broken_loop_on_greensite() {
    let v = load("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let c = v.condition(0).unwrap();
    let n = 24;
    let freqs: Vec<f64> = (0..n)
        .map(|i| 0.05 * (100f64).powf(i as f64 / (n - 1) as f64))
        .collect();
    let s = SineStream::new(freqs.clone(), 1e-3);
    let got = sim_response(&c, "pitch", &s, "greensite-maxq").unwrap();
    let ls = LoopSystem::build(&c, DelayModel::Exact).unwrap();
    let k = ls.loop_names.iter().position(|n| n == "pitch").unwrap();
    let (mut worst_db, mut worst_deg) = (0.0f64, 0.0f64);
    println!("freq Hz   |L| dB sim  analytic   phase deg sim  analytic");
    for m in &got {
        let w = std::f64::consts::TAU * m.freq_hz;
        let a = ls.loop_response(w, BreakAt::Axes, k).unwrap();
        let meas = nalgebra::Complex::new(m.l_re, m.l_im);
        let r = meas / a;
        let (db, deg) = (20.0 * r.norm().log10(), r.arg().to_degrees());
        println!(
            "{:>7.4} {:>10.4} {:>9.4} {:>12.3} {:>9.3}   ({db:+.4} dB, {deg:+.3} deg, {:.0} s)",
            m.freq_hz,
            20.0 * meas.norm().log10(),
            20.0 * a.norm().log10(),
            meas.arg().to_degrees(),
            a.arg().to_degrees(),
            m.simulated_s
        );
        worst_db = worst_db.max(db.abs());
        worst_deg = worst_deg.max(deg.abs());
    }
    println!("worst: {worst_db:.4} dB, {worst_deg:.3} deg");
    assert!(worst_db < 0.1, "{worst_db} dB");
    assert!(worst_deg < 1.0, "{worst_deg} deg");
}

/// `flexmc sim-response` on Greensite max-q (48 log-spaced frequencies, 0.04–5 Hz)
/// writes the table `flexmc loop-margins` reads, and the margins of that measured
/// response are the linear analysis's: gain margins within 0.25 dB, phase margin
/// within 1° (here within 0.01 dB and 0.01°: the measurement and the interpolation
/// between 48 points).
#[test]
fn loop_margins_of_the_simulated_response_are_the_vehicles_margins() {
    use flexmc::frequency::analysis::analyze;
    use flexmc::frequency::margins::GridOptions;
    let d = common::scratch("sim_response", "cli");
    let p = |n: &str| d.join(n).to_str().unwrap().to_string();
    let f = "dispersions/vehicles/greensite-maxq.toml";
    let (code, out, err) = common::flexmc(&[
        "sim-response",
        f,
        "--loop",
        "pitch",
        "--log-freq-hz",
        "0.04:5:48",
        "--out",
        &p("resp.parquet"),
    ]);
    assert_eq!(code, 0, "{err}");
    println!("{out}");
    let (code, out, err) =
        common::flexmc(&["loop-margins", &p("resp.parquet"), "--json", &p("m.json")]);
    assert_eq!(code, 0, "{err}");
    println!("{out}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("m.json")).unwrap()).unwrap();
    let m = &json["loops"][0]["classical"];
    assert_eq!(json["loops"][0]["loop_name"], "pitch");
    let v = load(f).unwrap();
    let lin = analyze(
        &v.condition(0).unwrap(),
        BreakAt::Axes,
        &GridOptions::default(),
    )
    .unwrap();
    let l = lin.loops.iter().find(|l| l.loop_name == "pitch").unwrap();
    for (what, got, want, tol) in [
        (
            "GM low dB",
            m["gm_low_db"].as_f64().unwrap(),
            l.classical.gm_low_db.unwrap(),
            0.25,
        ),
        (
            "GM high dB",
            m["gm_high_db"].as_f64().unwrap(),
            l.classical.gm_high_db.unwrap(),
            0.25,
        ),
        (
            "PM deg",
            m["pm_deg"].as_f64().unwrap(),
            l.classical.pm_deg.unwrap(),
            1.0,
        ),
    ] {
        println!("{what}: measured {got:.4}, linear {want:.4}");
        assert!((got - want).abs() < tol, "{what}: {got} vs {want}");
    }
    // Bad input names the field.
    let (code, _, err) = common::flexmc(&[
        "sim-response",
        f,
        "--loop",
        "roll",
        "--freq-hz",
        "1",
        "--out",
        &p("x.parquet"),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("no loop 'roll'"), "{err}");
    assert!(!d.join("x.parquet").exists());
}
