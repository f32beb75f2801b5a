//! The broken-loop frequency response measured from the nonlinear simulation
//! (sinestream) against the analytic loop-at-a-time response of the linear model
//! (whose agreement with the nonlinear model's Jacobian `tests/nonlinear.rs` checks):
//! at a small injection the two are the same loop, so they agree to the accuracy of
//! the measurement.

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
