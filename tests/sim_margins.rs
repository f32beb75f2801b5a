//! Time-domain margins of the nonlinear closed loop (a gain factor or an added delay
//! at a loop's command, raised until a pulse's response no longer dies out) against
//! the linear analysis's margins. The linear model is the nonlinear model's Jacobian
//! (`tests/nonlinear.rs`), so with no limit acting the two must agree: a gain margin
//! is where a closed-loop pole crosses the imaginary axis as the gain changes, the
//! delay margin PM/ω_c where one crosses as the delay grows. With a rate limit acting
//! at a large excitation they must not: the limit adds lag and lowers the gain.

mod common;

use flexmc::frequency::analysis::analyze;
use flexmc::frequency::loops::BreakAt;
use flexmc::frequency::margins::GridOptions;
use flexmc::model::vehicle::{load, Vehicle};
use flexmc::sim::time_margins::{sim_margins, SimMarginOptions, SimMargins};

/// The linear margins of `loop_name`: (GM low, GM high over every phase crossing, dB;
/// delay margin, s; PM, deg; their frequencies, Hz).
fn linear(v: &Vehicle, loop_name: &str) -> ([f64; 4], [Option<f64>; 3]) {
    let a = analyze(
        &v.condition(0).unwrap(),
        BreakAt::Axes,
        &GridOptions::default(),
    )
    .unwrap();
    let l = a.loops.iter().find(|l| l.loop_name == loop_name).unwrap();
    let c = &l.classical;
    (
        [
            c.gm_low_all_db.unwrap(),
            c.gm_high_all_db.unwrap(),
            c.delay_margin_s.unwrap(),
            c.pm_deg.unwrap(),
        ],
        [c.gm_low_all_freq_hz, c.gm_high_all_freq_hz, c.pm_freq_hz],
    )
}

/// Every margin within the tolerances of the linear one (0.25 dB, 2 % in
/// delay, 1° in the implied phase margin), the linear value inside the bisection's
/// final bracket (widened by its width), and the oscillation at each margin at the
/// linear crossing's frequency (2 %).
fn agrees(m: &SimMargins, lin: ([f64; 4], [Option<f64>; 3]), gain_tol_db: f64, delay_tol: f64) {
    let ([gl, gh, dm, pm], [fl, fh, fp]) = lin;
    println!(
        "{}: GM low {:?} (linear {gl:.4}), GM high {:?} (linear {gh:.4}), DM {:?} (linear {dm:.5}), PM {:?} (linear {pm:.3})",
        m.loop_name,
        m.gm_low_db.as_ref().map(|b| (b.value, b.freq_hz)),
        m.gm_high_db.as_ref().map(|b| (b.value, b.freq_hz)),
        m.delay_margin_s.as_ref().map(|b| (b.value, b.freq_hz)),
        m.pm_deg
    );
    assert!(m.nominal_stable);
    for (what, b, want, f_want, tol, width) in [
        ("GM low", &m.gm_low_db, gl, fl, 0.25, gain_tol_db),
        ("GM high", &m.gm_high_db, gh, fh, 0.25, gain_tol_db),
        ("DM", &m.delay_margin_s, dm, fp, 0.02 * dm, delay_tol * dm),
    ] {
        let b = b.as_ref().unwrap();
        if want.is_infinite() {
            assert!(
                b.value.is_infinite(),
                "{what}: {} where linear has none",
                b.value
            );
            continue;
        }
        assert!(
            (b.value - want).abs() < tol,
            "{what}: {} vs {want}",
            b.value
        );
        assert!(
            b.stable - width <= want && want <= b.unstable + width,
            "{what}: linear {want} outside [{}, {}]",
            b.stable,
            b.unstable
        );
        let (f, fw) = (b.freq_hz.unwrap(), f_want.unwrap());
        assert!((f / fw - 1.0).abs() < 0.02, "{what}: {f} Hz vs {fw} Hz");
    }
    assert!(
        (m.pm_deg.unwrap() - pm).abs() < 1.0,
        "PM {:?} vs {pm}",
        m.pm_deg
    );
}

/// Greensite max-q pitch loop (the defaults: 1 mrad pulse, 8 windows of 40 s): GM low
/// 6.12 dB at 0.066 Hz (the aerodynamically unstable rigid body), GM high 9.34 dB at
/// 2.0 Hz, delay margin 0.208 s at the 0.43 Hz crossover.
#[test]
fn time_domain_margins_equal_the_linear_margins_on_greensite() {
    let v = load("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let o = SimMarginOptions::default();
    let got = sim_margins(&v.condition(0).unwrap(), &["pitch".into()], &o, "test").unwrap();
    agrees(&got[0], linear(&v, "pitch"), o.gain_tol_db, o.delay_tol);
}

/// The fin-stabilized missile at Mach 2.5, every loop (2 s windows: its slowest
/// oscillation near a margin is the 2 Hz roll crossover): no low gain margin (the
/// airframe is stable), GM high 6.36 dB at 8.1 Hz in pitch and 13.65 dB at 7.8 Hz in
/// roll, delay margins 20.6 and 44.2 ms.
#[test]
fn time_domain_margins_equal_the_linear_margins_on_the_fin_missile() {
    let v = load("dispersions/vehicles/fin-missile.toml").unwrap();
    let o = SimMarginOptions {
        window_s: 2.0,
        pulse_s: 0.05,
        ..SimMarginOptions::default()
    };
    let got = sim_margins(&v.condition(0).unwrap(), &[], &o, "test").unwrap();
    assert_eq!(got.len(), 3);
    for m in &got {
        agrees(m, linear(&v, &m.loop_name), o.gain_tol_db, o.delay_tol);
    }
}

/// `v` with every servo rate-limited to `rate` rad/s.
fn rate_limited(v: &Vehicle, rate: f64) -> Vehicle {
    let mut d = v.definition().clone();
    for a in &mut d.control.as_mut().unwrap().actuators {
        a.rate_limit_rad_s = Some(rate);
    }
    Vehicle::new(d, "rate-limited").unwrap()
}

/// The describing function of the ideal rate limiter (|ẏ| ≤ R, y = x whenever it can
/// follow) for x = A sin ωt: the first harmonic of its periodic output over A,
/// computed by marching y toward x by at most R dt per step (20,000 steps a period,
/// the fourth period taken) — independent of the simulation's servo code.
fn rate_limiter_df(a: f64, w: f64, r: f64) -> nalgebra::Complex<f64> {
    let n = 20_000;
    let dt = std::f64::consts::TAU / w / n as f64;
    let (mut y, mut s, mut c) = (0.0f64, 0.0, 0.0);
    for k in 1..=4 * n {
        let t = k as f64 * dt;
        let x = a * (w * t).sin();
        y += (x - y).clamp(-r * dt, r * dt);
        if k > 3 * n {
            s += y * (w * t).sin();
            c += y * (w * t).cos();
        }
    }
    nalgebra::Complex::new(2.0 * s / n as f64, 2.0 * c / n as f64) / a
}

/// (A*, f*) of the describing-function balance L(jω) N(A, ω) = −1 of loop `lp` with
/// the ideal rate limiter at `rate` (Newton on (ln A, ω) from just above the rate
/// onset at `w0`), and (A, f) of the simulation's threshold: the pulse amplitude
/// bisected to 1e-4 between a decaying and a diverging response, and just above it
/// the flattest stretch of the return's peaks (one period apart) before it grows.
fn df_threshold(
    v: &Vehicle,
    lp: &str,
    rate: f64,
    o: &SimMarginOptions,
    w0: f64,
    pulses: (f64, f64),
) -> [f64; 4] {
    use flexmc::frequency::loops::{DelayModel, LoopSystem};
    use flexmc::sim::time_margins::pulse_trial;
    use std::f64::consts::{PI, TAU};
    let c = v.condition(0).unwrap();
    let ls = LoopSystem::build(&c, DelayModel::Exact).unwrap();
    let k = ls.loop_names.iter().position(|n| n == lp).unwrap();
    let res = |la: f64, w: f64| {
        let z = ls.loop_response(w, BreakAt::Axes, k).unwrap() * rate_limiter_df(la.exp(), w, rate);
        let z = z.ln();
        let mut ph = z.im - PI;
        ph -= TAU * (ph / TAU).round();
        [z.re, ph]
    };
    let (mut la, mut w) = ((1.5 * rate / w0).ln(), w0);
    for _ in 0..40 {
        let f = res(la, w);
        let (h1, h2) = (1e-5, 1e-5 * w);
        let (fa, fw) = (res(la + h1, w), res(la, w + h2));
        let j = nalgebra::Matrix2::new(
            (fa[0] - f[0]) / h1,
            (fw[0] - f[0]) / h2,
            (fa[1] - f[1]) / h1,
            (fw[1] - f[1]) / h2,
        );
        let d = j.try_inverse().unwrap() * nalgebra::Vector2::new(f[0], f[1]);
        la -= d[0].clamp(-0.5, 0.5);
        w -= d[1].clamp(-0.3 * w, 0.3 * w);
    }
    let f = res(la, w);
    assert!(
        f[0].abs() < 1e-8 && f[1].abs() < 1e-8,
        "no balance found: {f:?}"
    );
    let (a_df, f_df) = (la.exp(), w / TAU);
    let trial = |p: f64| {
        let o = SimMarginOptions {
            pulse_rad: p,
            ..o.clone()
        };
        pulse_trial(&c, lp, 1.0, 0.0, &o, "test").unwrap()
    };
    let (mut lo, mut hi) = pulses;
    assert!(!trial(lo).unstable, "small pulse unstable");
    let mut above = trial(hi);
    assert!(above.unstable, "large pulse stable");
    while hi / lo > 1.0001 {
        let mid = (lo * hi).sqrt();
        let t = trial(mid);
        if t.unstable {
            (hi, above) = (mid, t);
        } else {
            lo = mid;
        }
    }
    let r = &above.ret;
    let peaks: Vec<(f64, f64)> = (1..r.len() - 1)
        .filter(|&i| r[i].1.abs() >= r[i - 1].1.abs() && r[i].1.abs() > r[i + 1].1.abs())
        .map(|i| (r[i].0, r[i].1.abs()))
        .filter(|p| p.0 > 2.0 * o.pulse_s)
        .collect();
    let flat = |i: usize| (peaks[i + 2].1 / peaks[i].1).ln().abs();
    let best = (0..peaks.len() - 2)
        .min_by(|&i, &j| flat(i).total_cmp(&flat(j)))
        .unwrap();
    // The fundamental's amplitude over that period (the describing function's A:
    // the first harmonic of the limiter's input).
    let (t0, t1) = (peaks[best].0, peaks[best + 2].0);
    let f_sim = 1.0 / (t1 - t0);
    let wr = TAU * f_sim;
    let (mut cs, mut sn) = (0.0, 0.0);
    for p in r.windows(2).filter(|p| p[0].0 >= t0 && p[1].0 <= t1) {
        let (dt, tm, y) = (
            p[1].0 - p[0].0,
            0.5 * (p[0].0 + p[1].0),
            0.5 * (p[0].1 + p[1].1),
        );
        cs += y * (wr * tm).cos() * dt;
        sn += y * (wr * tm).sin() * dt;
    }
    let a_sim = 2.0 * f_sim * cs.hypot(sn);
    println!(
        "{} {lp}, rate limit {rate} rad/s: describing function A* = {a_df:.5} rad at {f_df:.4} Hz \
         (onset R/ω = {:.5}); simulation threshold pulse {lo:.6} rad, plateau A = {a_sim:.5} rad \
         at {f_sim:.4} Hz (t = {:.2} s, peaks a period apart within {:.1e})",
        v.name(),
        rate / w,
        peaks[best].0,
        flat(best)
    );
    [a_df, f_df, a_sim, f_sim]
}

/// A rate-limited loop with adequate linear margins is stable for small
/// disturbances and goes unstable once the oscillation at the loop command reaches
/// the amplitude A* where the describing function balances the loop (the unstable
/// limit cycle a rate limit creates below the crossover): the simulation's threshold
/// amplitude and its frequency within 10 % of the prediction. The fin-stabilized
/// missile's pitch loop (PM 32.6°) with its fin servos limited to 0.5 rad/s.
#[test]
fn a_rate_limited_loop_goes_unstable_at_the_describing_function_amplitude() {
    let rate = 0.5;
    let v = rate_limited(
        &load("dispersions/vehicles/fin-missile.toml").unwrap(),
        rate,
    );
    let o = SimMarginOptions {
        window_s: 2.0,
        pulse_s: 0.2,
        ..SimMarginOptions::default()
    };
    let [a_df, f_df, a_sim, f_sim] = df_threshold(&v, "pitch", rate, &o, 27.6, (1e-3, 0.3));
    assert!((a_sim / a_df - 1.0).abs() < 0.1, "A {a_sim} vs {a_df}");
    assert!((f_sim / f_df - 1.0).abs() < 0.1, "f {f_sim} vs {f_df}");
}

/// Margins depend on the excitation once a limit acts. The fin missile with its fin
/// servos limited to 0.5 rad/s: at a 0.01 rad pulse the limit never acts and the
/// time-domain margins are the linear ones; at 0.03 rad the fins rate-saturate and
/// the added lag leaves far less margin (GM high below 3 dB, the delay margin under
/// half); at 0.05 rad, past the describing-function threshold, the unmodified loop
/// itself diverges.
#[test]
fn with_a_rate_limit_acting_the_time_domain_margins_depend_on_the_amplitude() {
    let fm = load("dispersions/vehicles/fin-missile.toml").unwrap();
    let v = rate_limited(&fm, 0.5);
    let o = |p: f64| SimMarginOptions {
        window_s: 2.0,
        pulse_s: 0.2,
        pulse_rad: p,
        ..SimMarginOptions::default()
    };
    let pitch = ["pitch".to_string()];
    let c = v.condition(0).unwrap();
    let small = &sim_margins(&c, &pitch, &o(0.01), "test").unwrap()[0];
    agrees(small, linear(&fm, "pitch"), 0.05, 0.005);
    let large = &sim_margins(&c, &pitch, &o(0.03), "test").unwrap()[0];
    let (gs, gl) = (
        small.gm_high_db.as_ref().unwrap().value,
        large.gm_high_db.as_ref().unwrap().value,
    );
    let (ds, dl) = (
        small.delay_margin_s.as_ref().unwrap().value,
        large.delay_margin_s.as_ref().unwrap().value,
    );
    println!("GM high {gs:.3} -> {gl:.3} dB, DM {ds:.5} -> {dl:.5} s");
    assert!(
        large.nominal_stable && gl < 3.0 && dl < 0.5 * ds,
        "{large:?}"
    );
    let past = &sim_margins(&c, &pitch, &o(0.05), "test").unwrap()[0];
    assert!(!past.nominal_stable && past.gm_high_db.is_none());
}

/// Heavy-lift max-q pitch loop (263 states; about 4 minutes on 2 cores, so out of
/// the default run: `cargo test --release --test sim_margins -- --ignored`): GM low
/// 5.24 dB at 0.028 Hz, GM high 6.32 dB at 0.49 Hz (in the slosh window), delay
/// margin 0.821 s at 0.12 Hz.
#[test]
#[ignore]
fn time_domain_margins_equal_the_linear_margins_on_heavy_lift_maxq() {
    let v = load("dispersions/vehicles/heavy-lift-maxq.toml").unwrap();
    let o = SimMarginOptions::default();
    let got = sim_margins(&v.condition(0).unwrap(), &["pitch".into()], &o, "test").unwrap();
    agrees(&got[0], linear(&v, "pitch"), o.gain_tol_db, o.delay_tol);
}

/// `flexmc sim-margins` prints the margins and writes one row per loop (the bracket
/// and the frequency of each margin, the implied phase margin); bad settings are
/// refused naming the option, with nothing written.
#[test]
fn the_command_writes_the_margins_table_and_refuses_bad_settings() {
    let d = common::scratch("sim_margins", "cli");
    let out = d.join("m.parquet");
    let o = out.to_str().unwrap();
    let f = "dispersions/vehicles/fin-missile.toml";
    let base = ["sim-margins", f, "--loop", "roll", "--window-s", "2"];
    let (code, text, err) =
        common::flexmc(&[&base[..], &["--pulse-s", "0.05", "--out", o]].concat());
    assert_eq!(code, 0, "{err}");
    println!("{text}");
    assert!(text.contains("roll") && text.contains("13.641"), "{text}");
    let b = &flexmc::dataset::table::read_file(&out).unwrap()[0];
    let col = |n: &str| {
        b.column_by_name(n)
            .unwrap_or_else(|| panic!("no column {n}"))
            .as_any()
            .downcast_ref::<arrow_array::Float64Array>()
            .unwrap()
            .value(0)
    };
    assert_eq!(b.num_rows(), 1);
    assert!(col("gm_low_db").is_infinite());
    assert!((col("gm_high_db") - 13.654).abs() < 0.05);
    assert!(
        col("gm_high_db_stable") < col("gm_high_db")
            && col("gm_high_db") < col("gm_high_db_unstable")
    );
    assert!((col("delay_margin_s") / 0.04419 - 1.0).abs() < 0.02);
    assert!((col("pm_deg") - 32.23).abs() < 1.0);
    assert!((col("gm_high_freq_hz") / 7.803 - 1.0).abs() < 0.02);
    for (extra, field) in [
        (&["--windows", "2", "--pulse-s", "0.05"][..], "windows"),
        (&["--pulse-s", "0.5"][..], "pulse_s"),
        (
            &["--gain-tol-db", "0", "--pulse-s", "0.05"][..],
            "gain_tol_db",
        ),
        (
            &["--delay-start-s", "5", "--pulse-s", "0.05"][..],
            "delay_start_s",
        ),
    ] {
        let bad = d.join("bad.parquet");
        let args = [&base[..], extra, &["--out", bad.to_str().unwrap()]].concat();
        let (code, _, err) = common::flexmc(&args);
        assert_eq!(code, 2, "{extra:?}");
        assert!(err.contains(field), "{extra:?}: {err}");
        assert!(!bad.exists());
    }
    let (code, _, err) = common::flexmc(&["sim-margins", f, "--loop", "bank"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("no loop 'bank'") && err.contains("pitch, yaw, roll"),
        "{err}"
    );
}

/// `[analysis.sim_margins]` in a study: every sample's time-domain margins join the
/// margins table's rows of the loops tested, and requirements may name them. On the
/// fin missile's roll loop (nominal and four dispersed samples), each sample's
/// time-domain GM high and delay margin agree with that sample's own linear
/// analysis (0.25 dB, 2 %) — the dispersions move them, the agreement stays — and
/// the nominal's equal a direct `sim_margins` call bit for bit; pitch and yaw rows
/// have them null. A bad setting is refused before any sample.
#[test]
fn a_study_with_sim_margins_adds_them_to_every_samples_margins() {
    let d = common::scratch("sim_margins", "study");
    let src = std::fs::read_to_string("dispersions/fin-missile.toml").unwrap();
    let veh = std::fs::canonicalize("dispersions/vehicles/fin-missile.toml").unwrap();
    let text = src
        .replace("samples = 300", "samples = 4")
        .replace("\"vehicles/fin-missile.toml\"", &format!("{:?}", veh.display().to_string()))
        .replace(
            "break_at = \"axes\"",
            "break_at = \"axes\"\nsim_margins = { loops = [\"roll\"], window_s = 2.0, pulse_s = 0.05 }",
        );
    let reqs = "\n[[requirements]]\nname = \"time-domain GM high\"\nmetric = \"sim_gm_high_db\"\nloop = \"roll\"\ncomparator = \">=\"\nlimit = 10.0\nprobability = 0.5\nconfidence = 0.5\n";
    let study = d.join("study.toml");
    std::fs::write(&study, format!("{text}{reqs}")).unwrap();
    let out = d.join("ds");
    let (code, _, err) = common::flexmc(&[
        "run",
        study.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let (_, verdict, err) = common::flexmc(&["check", out.to_str().unwrap()]);
    println!("{verdict}{err}");
    let line = verdict
        .lines()
        .find(|l| l.starts_with("time-domain GM high"))
        .unwrap();
    assert!(
        line.contains("sim_gm_high_db >= 10") && line.ends_with("PASS"),
        "{line}"
    );
    use arrow_array::{Array, Float64Array, StringArray, UInt64Array};
    let batches = flexmc::dataset::table::read_parts(&out.join("margins")).unwrap();
    let f64s = |n: &str| -> Vec<Option<f64>> {
        batches
            .iter()
            .flat_map(|b| {
                let a = b.column_by_name(n).unwrap_or_else(|| panic!("{n}"));
                let a = a.as_any().downcast_ref::<Float64Array>().unwrap();
                (0..a.len())
                    .map(|i| a.is_valid(i).then(|| a.value(i)))
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let loops: Vec<String> = batches
        .iter()
        .flat_map(|b| {
            let a = b.column_by_name("loop").unwrap();
            let a = a.as_any().downcast_ref::<StringArray>().unwrap();
            (0..a.len())
                .map(|i| a.value(i).to_string())
                .collect::<Vec<_>>()
        })
        .collect();
    let ids: Vec<u64> = batches
        .iter()
        .flat_map(|b| {
            let a = b.column_by_name("sample_id").unwrap();
            a.as_any()
                .downcast_ref::<UInt64Array>()
                .unwrap()
                .values()
                .to_vec()
        })
        .collect();
    let (sg, sd, lg, ld) = (
        f64s("sim_gm_high_db"),
        f64s("sim_delay_margin_s"),
        f64s("gm_high_all_db"),
        f64s("delay_margin_s"),
    );
    let mut seen = 0;
    for i in 0..loops.len() {
        let (l, id) = (&loops[i], ids[i]);
        if l != "roll" {
            assert!(sg[i].is_none() && sd[i].is_none());
            continue;
        }
        seen += 1;
        let (g, dm) = (sg[i].unwrap(), sd[i].unwrap());
        let (g0, d0) = (lg[i].unwrap(), ld[i].unwrap());
        println!("sample {id}: GM high {g:.3} dB (linear {g0:.3}), DM {dm:.5} s (linear {d0:.5})");
        assert!((g - g0).abs() < 0.25 && (dm / d0 - 1.0).abs() < 0.02);
        if id == 0 {
            let v = load("dispersions/vehicles/fin-missile.toml").unwrap();
            let o = SimMarginOptions {
                window_s: 2.0,
                pulse_s: 0.05,
                ..SimMarginOptions::default()
            };
            let m = &sim_margins(&v.condition(0).unwrap(), &["roll".into()], &o, "t").unwrap()[0];
            assert_eq!(g, m.gm_high_db.as_ref().unwrap().value);
            assert_eq!(dm, m.delay_margin_s.as_ref().unwrap().value);
        }
    }
    assert_eq!(seen, 5);
    let bad = d.join("bad.toml");
    std::fs::write(&bad, text.replace("window_s = 2.0", "window_s = -2.0")).unwrap();
    let (code, _, err) = common::flexmc(&[
        "run",
        bad.to_str().unwrap(),
        "--out",
        d.join("bad").to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("sim_margins") && err.contains("window_s"),
        "{err}"
    );
}
