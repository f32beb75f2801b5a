//! Margins of any loop: `flexmc loop-margins` and
//! `frequency::anyloop::margins_of` on state-space, transfer-function and measured
//! frequency-response loops, checked against closed forms derived here, published
//! disk margins, the vehicle analysis of the same loop, an independent dense-grid
//! computation over 1,000 random loops, and closed-loop eigenvalues at the margins.

mod common;

use flexmc::frequency::anyloop::{margins_of, Feedback, LoopOptions, LoopReport};
use flexmc::frequency::margins::{SisoMargins, SkewedDisk};
use flexmc::model::loops::{LoopInput, Rational};
use nalgebra::{Complex, DMatrix};

type C = Complex<f64>;
const TAU: f64 = std::f64::consts::TAU;

fn db(x: f64) -> f64 {
    20.0 * x.log10()
}

/// A SISO loop num/den with an optional delay, analysed with the default options.
fn tf(num: &[f64], den: &[f64], delay_s: f64) -> LoopReport {
    let input = LoopInput::transfer(
        vec!["L".into()],
        vec![vec![Rational::Poly {
            num: num.to_vec(),
            den: den.to_vec(),
        }]],
        vec![delay_s],
        "test",
    )
    .unwrap();
    margins_of(&input, &LoopOptions::default()).unwrap()
}

fn classical(r: &LoopReport) -> &SisoMargins {
    &r.loops[0].classical
}

fn close(what: &str, got: Option<f64>, want: f64, tol: f64) {
    let g = got.unwrap_or_else(|| panic!("{what}: None, want {want}"));
    if want.is_infinite() {
        assert_eq!(g, want, "{what}");
    } else {
        assert!((g - want).abs() <= tol, "{what}: {g} vs {want} (tol {tol})");
    }
}

/// Closed forms, each derived in its comment: first-, second- and third-order loops,
/// no gain crossover, no phase crossover, a conditionally stable loop with both gain
/// limits, an open-loop unstable loop, a pure delay.
#[test]
fn closed_form_loops_have_their_derived_margins() {
    // K/(s + a): |L| = 1 at ω_c = √(K² − a²), phase −atan(ω/a) never reaches −180°.
    let (k, a) = (5.0, 2.0);
    let r = tf(&[k], &[1.0, a], 0.0);
    let wc = (k * k - a * a).sqrt();
    close(
        "1st PM",
        classical(&r).pm_deg,
        180.0 - (wc / a).atan().to_degrees(),
        1e-9,
    );
    close("1st PM freq", classical(&r).pm_freq_hz, wc / TAU, 1e-10);
    close("1st GM", classical(&r).gm_high_db, f64::INFINITY, 0.0);
    assert!(r.eigen.unwrap().stable);

    // K/(s(s + a)): ω_c² = (−a² + √(a⁴ + 4K²))/2, PM = 90° − atan(ω_c/a), no phase crossing.
    let (k, a) = (4.0, 1.5);
    let r = tf(&[k], &[1.0, a, 0.0], 0.0);
    let wc = ((-a * a + (a.powi(4) + 4.0 * k * k).sqrt()) / 2.0).sqrt();
    close(
        "2nd PM",
        classical(&r).pm_deg,
        90.0 - (wc / a).atan().to_degrees(),
        1e-9,
    );
    close("2nd PM freq", classical(&r).pm_freq_hz, wc / TAU, 1e-10);
    close(
        "2nd delay margin",
        classical(&r).delay_margin_s,
        (90.0 - (wc / a).atan().to_degrees()).to_radians() / wc,
        1e-10,
    );
    close("2nd GM low", classical(&r).gm_low_db, f64::INFINITY, 0.0);
    close("2nd GM high", classical(&r).gm_high_db, f64::INFINITY, 0.0);

    // K/(s + 1)³: phase −3 atan ω = −180° at ω = √3 where |L| = K/8: GM = 8/K;
    // |L| = 1 at ω_c = √(K^(2/3) − 1), PM = 180° − 3 atan ω_c.
    let k = 4.0;
    let r = tf(&[k], &[1.0, 3.0, 3.0, 1.0], 0.0);
    let wc = (k.powf(2.0 / 3.0) - 1.0).sqrt();
    close("3rd GM", classical(&r).gm_high_db, db(8.0 / k), 1e-9);
    close(
        "3rd GM freq",
        classical(&r).gm_high_freq_hz,
        3f64.sqrt() / TAU,
        1e-10,
    );
    close(
        "3rd PM",
        classical(&r).pm_deg,
        180.0 - 3.0 * wc.atan().to_degrees(),
        1e-9,
    );
    close("3rd GM low", classical(&r).gm_low_db, f64::INFINITY, 0.0);

    // No gain crossover: 0.5/(s + 1)³ stays below 0 dB; GM = 8/0.5.
    let r = tf(&[0.5], &[1.0, 3.0, 3.0, 1.0], 0.0);
    close("no-crossover PM", classical(&r).pm_deg, f64::INFINITY, 0.0);
    close(
        "no-crossover DM",
        classical(&r).delay_margin_s,
        f64::INFINITY,
        0.0,
    );
    close("no-crossover GM", classical(&r).gm_high_db, db(16.0), 1e-9);
    assert!(classical(&r).gain_crossings.is_empty());

    // No phase crossover: 2/(s + 1): ω_c = √3, PM = 180° − 60°.
    let r = tf(&[2.0], &[1.0, 1.0], 0.0);
    close("no-phase-crossing PM", classical(&r).pm_deg, 120.0, 1e-9);
    close(
        "no-phase-crossing GM",
        classical(&r).gm_any_db,
        f64::INFINITY,
        0.0,
    );
    assert!(classical(&r).phase_crossings.is_empty());

    // Conditionally stable: K (s + 1)² / (s³ (1 + s/p)²). Phase −270° + 2 atan ω −
    // 2 atan(ω/p) = −180° ⇔ tan(atan ω − atan(ω/p)) = 1 ⇔ ω² − (p − 1) ω + p = 0,
    // two crossings; |L| = K (1 + ω²) / (ω³ (1 + ω²/p²)) there: the lower one above
    // 0 dB (a gain-reduction limit), the upper below (a gain-increase limit).
    let (k, p): (f64, f64) = (3.0, 10.0);
    let disc = ((p - 1.0) * (p - 1.0) - 4.0 * p).sqrt();
    let (w1, w2) = (((p - 1.0) - disc) / 2.0, ((p - 1.0) + disc) / 2.0);
    let mag = |w: f64| k * (1.0 + w * w) / (w.powi(3) * (1.0 + w * w / (p * p)));
    // num K (s+1)² p², den s³ (s + p)².
    let r = tf(
        &[k * p * p, 2.0 * k * p * p, k * p * p],
        &[1.0, 2.0 * p, p * p, 0.0, 0.0, 0.0],
        0.0,
    );
    close("cond. GM low", classical(&r).gm_low_db, db(mag(w1)), 1e-9);
    close(
        "cond. GM low freq",
        classical(&r).gm_low_freq_hz,
        w1 / TAU,
        1e-10,
    );
    close(
        "cond. GM high",
        classical(&r).gm_high_db,
        -db(mag(w2)),
        1e-9,
    );
    close(
        "cond. GM high freq",
        classical(&r).gm_high_freq_hz,
        w2 / TAU,
        1e-10,
    );
    assert!(r.eigen.unwrap().stable, "stable between the two limits");
    // Outside either limit the closed loop is unstable.
    let scale = |g: f64| {
        tf(
            &[g * k * p * p, 2.0 * g * k * p * p, g * k * p * p],
            &[1.0, 2.0 * p, p * p, 0.0, 0.0, 0.0],
            0.0,
        )
    };
    assert!(!scale(0.9 / mag(w1)).eigen.unwrap().stable);
    assert!(scale(1.1 / mag(w1)).eigen.unwrap().stable);
    assert!(scale(0.9 / mag(w2)).eigen.unwrap().stable);
    assert!(!scale(1.1 / mag(w2)).eigen.unwrap().stable);

    // Open-loop unstable K/(s − 1), K = 2: L(0) = −K is a phase crossing at ω = 0
    // with |L| > 1 (gain may fall by K before the closed-loop pole 1 − K crosses);
    // |L| = 1 at ω_c = √(K² − 1), phase −180° + atan ω_c: PM = atan √3 = 60°.
    let r = tf(&[2.0], &[1.0, -1.0], 0.0);
    close("unstable GM low", classical(&r).gm_low_db, db(2.0), 1e-9);
    close(
        "unstable GM low freq",
        classical(&r).gm_low_freq_hz,
        0.0,
        0.0,
    );
    close(
        "unstable GM high",
        classical(&r).gm_high_db,
        f64::INFINITY,
        0.0,
    );
    close("unstable PM", classical(&r).pm_deg, 60.0, 1e-9);
    assert!(r.eigen.unwrap().stable);
    // ... and with gain 0.5 the closed loop is unstable: its disk margins are zero.
    let r = tf(&[0.5], &[1.0, -1.0], 0.0);
    close(
        "unstable GM low (below 0 dB)",
        classical(&r).gm_high_db,
        db(2.0),
        1e-9,
    );
    assert!(!r.eigen.unwrap().stable);
    assert_eq!(r.loops[0].disk.alpha, 0.0);

    // Pure delay K e^{−sτ}/s: ω_c = K, PM = 90° − Kτ; phase crossings at
    // ωτ = π/2 + 2πn, the first with GM = ω_p/K; delay margin π/(2K) − τ.
    let (k, tau) = (1.0, 0.2);
    let r = tf(&[k], &[1.0, 0.0], tau);
    let wp = std::f64::consts::FRAC_PI_2 / tau;
    close(
        "delay PM",
        classical(&r).pm_deg,
        90.0 - (k * tau).to_degrees(),
        1e-9,
    );
    close("delay GM", classical(&r).gm_high_db, db(wp / k), 1e-9);
    close(
        "delay GM freq",
        classical(&r).gm_high_freq_hz,
        wp / TAU,
        1e-10,
    );
    close(
        "delay margin",
        classical(&r).delay_margin_s,
        std::f64::consts::FRAC_PI_2 / k - tau,
        1e-10,
    );
    let pc = &classical(&r).phase_crossings;
    assert!(pc.len() >= 3);
    for (n, c) in pc.iter().enumerate() {
        let w = (std::f64::consts::FRAC_PI_2 + TAU * n as f64) / tau;
        assert!(
            (c.freq_rad_s - w).abs() < 1e-9 * w,
            "crossing {n}: {} vs {w}",
            c.freq_rad_s
        );
    }
}

/// Disk-margin conversions published in MATLAB's `dm2gm` documentation: α = 0.5,
/// σ = 0 → GM 1.6667, PM 28.0725°; α = 0.6, σ = 0.75 → [0.6066, 2.2632], ±34.2267°;
/// α = 0.75, σ = −0.5, 0, 0.5 → [0.3684, 1.9231], [0.4545, 2.2000], [0.5200, 2.7143]
/// with ±41.7908° for σ = −0.5.
#[test]
fn skewed_disk_gain_and_phase_ranges_match_published_conversions() {
    let cases = [
        (0.5, 0.0, 1.0 / 1.6667, 1.6667, Some(28.0725)),
        (0.6, 0.75, 0.6066, 2.2632, Some(34.2267)),
        (0.75, -0.5, 0.3684, 1.9231, Some(41.7908)),
        (0.75, 0.0, 0.4545, 2.2000, None),
        (0.75, 0.5, 0.5200, 2.7143, None),
    ];
    for (alpha, sigma, lo, hi, pm) in cases {
        let d = SkewedDisk::from_alpha(alpha, sigma, 1.0);
        println!(
            "α {alpha} σ {sigma}: {:.4} {:.4} ±{:.4}°",
            d.gain_low, d.gain_high, d.phase_deg
        );
        assert!((d.gain_low - lo).abs() < 6e-5, "{d:?}");
        assert!((d.gain_high - hi).abs() < 6e-5, "{d:?}");
        if let Some(pm) = pm {
            assert!((d.phase_deg - pm).abs() < 6e-5, "{d:?}");
        }
    }
}

/// Published: Seiler, Packard & Gahinet, "An Introduction to Disk Margins", IEEE CSM
/// 2020 (and MATLAB's diskmargin documentation; python-control's tests): L =
/// 25/(s³ + 10s² + 10s + 10) has balanced α = 0.46 (MATLAB 0.4581) at 1.94 rad/s,
/// ±4.05 dB, ±25.8°. σ = 1 is the disk of S: α is the smallest distance from the
/// Nyquist curve to −1 (python-control's stability margin); σ = −1 the disk of T, α =
/// 1/max|T| — both computed here by a dense scan. The MIMO case is MATLAB's spinning
/// satellite (diskmargin docs, "Disk Margins of MIMO Feedback Loop"): multi-loop α =
/// 0.3754, ±3.3 dB, ±21.26°.
#[test]
fn published_disk_margins_for_each_skew() {
    let (code, out, err) = common::flexmc(&["loop-margins", "dispersions/loops/seiler-2020.toml"]);
    assert_eq!(code, 0, "{err}");
    println!("{out}");
    let input =
        LoopInput::load(std::path::Path::new("dispersions/loops/seiler-2020.toml")).unwrap();
    let r = margins_of(&input, &LoopOptions::default()).unwrap();
    let d0 = &r.loops[0].disk;
    assert!((d0.alpha - 0.4581).abs() < 1e-4, "{d0:?}");
    assert!((d0.gain_db - 4.05).abs() < 0.005 && (d0.phase_deg - 25.8).abs() < 0.05);
    assert!((d0.freq_hz * TAU - 1.94).abs() < 0.02);
    let l = |w: f64| {
        let s = C::new(0.0, w);
        C::new(25.0, 0.0) / (s * s * s + 10.0 * s * s + 10.0 * s + 10.0)
    };
    let (mut dist, mut tmax) = (f64::INFINITY, 0.0f64);
    for i in 0..=400_000 {
        let w = 10f64.powf(-2.0 + 4.0 * i as f64 / 400_000.0);
        let z = l(w);
        dist = dist.min((C::new(1.0, 0.0) + z).norm());
        tmax = tmax.max((z / (C::new(1.0, 0.0) + z)).norm());
    }
    let by_sigma = |s: f64| {
        r.skewed
            .iter()
            .find(|x| x.loop_name == "seiler" && x.disk.sigma == s)
            .unwrap()
    };
    let s1 = by_sigma(1.0);
    let sm1 = by_sigma(-1.0);
    println!(
        "σ = 1: α {} vs distance to −1 {dist}; σ = −1: α {} vs 1/max|T| {}",
        s1.disk.alpha,
        sm1.disk.alpha,
        1.0 / tmax
    );
    assert!((s1.disk.alpha - dist).abs() < 1e-8);
    assert!((sm1.disk.alpha - 1.0 / tmax).abs() < 1e-8);
    assert!((by_sigma(0.0).disk.alpha - d0.alpha).abs() < 1e-15);
    // The S disk is the classical [1/(1+α), 1/(1−α)], the T disk [1 − α, 1 + α].
    assert!((s1.disk.gain_low - 1.0 / (1.0 + dist)).abs() < 1e-8);
    assert!((sm1.disk.gain_high - (1.0 + 1.0 / tmax)).abs() < 1e-8);

    let input = LoopInput::load(std::path::Path::new(
        "dispersions/loops/spinning-satellite.json",
    ))
    .unwrap();
    let r = margins_of(&input, &LoopOptions::default()).unwrap();
    let m = r.multiloop_disk.unwrap();
    println!("satellite multi-loop: {m:?}");
    assert!(
        m.alpha >= 0.3754 - 1e-4 && m.alpha <= 0.3761 + 1e-4,
        "{}",
        m.alpha
    );
    assert!((m.gain_db - 3.3).abs() < 0.05 && (m.phase_deg - 21.26).abs() < 0.05);
}

/// Positive feedback of L is negative feedback of −L: the same margins, bit for bit.
#[test]
fn positive_feedback_of_l_is_negative_feedback_of_minus_l() {
    let den = [1.0, 3.0, 3.0, 1.0];
    let pos = LoopInput::transfer(
        vec!["L".into()],
        vec![vec![Rational::Poly {
            num: vec![-4.0],
            den: den.to_vec(),
        }]],
        vec![0.0],
        "t",
    )
    .unwrap();
    let neg = LoopInput::transfer(
        vec!["L".into()],
        vec![vec![Rational::Poly {
            num: vec![4.0],
            den: den.to_vec(),
        }]],
        vec![0.0],
        "t",
    )
    .unwrap();
    let rp = margins_of(
        &pos,
        &LoopOptions {
            feedback: Feedback::Positive,
            ..Default::default()
        },
    )
    .unwrap();
    let rn = margins_of(&neg, &LoopOptions::default()).unwrap();
    let js = |r: &LoopReport| {
        serde_json::to_string(&(&r.loops, &r.skewed, &r.multiloop_disk, &r.eigen)).unwrap()
    };
    assert_eq!(js(&rp), js(&rn));
}

/// The heavy-lift broken loop exported by `flexmc linearize --loops`
/// (Padé delays) and fed back through `flexmc loop-margins` gives the margins `flexmc
/// margins --pade` finds on the vehicle: every crossing, gm_any and the *_all margins
/// (the columns without mode windows — a loop file has no vehicle modes), the disk
/// and multi-loop disk margins and the closed-loop eigenvalue summary.
#[test]
fn heavy_lift_exported_loop_gives_the_vehicle_margins() {
    use flexmc::frequency::loops::DelayModel;
    use flexmc::frequency::{analysis::analyze_with_delays, margins::GridOptions};
    let d = common::scratch("loop_margins", "heavy_lift");
    let json = d.join("loops.json");
    let vehicle = "dispersions/vehicles/heavy-lift-maxq.toml";
    let (code, _, err) = common::flexmc(&[
        "linearize",
        vehicle,
        "--loops",
        "--out",
        json.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, out, err) = common::flexmc(&[
        "loop-margins",
        json.to_str().unwrap(),
        "--out",
        d.join("m.parquet").to_str().unwrap(),
        "--all-crossings",
    ]);
    assert_eq!(code, 0, "{err}");
    println!("{out}");
    let v = flexmc::model::vehicle::load(vehicle).unwrap();
    let ctrl = v.control().unwrap().clone();
    let want = analyze_with_delays(
        &v.condition(0).unwrap().with_control(&ctrl),
        flexmc::frequency::loops::BreakAt::Axes,
        &GridOptions::default(),
        DelayModel::Pade(ctrl.pade_order),
    )
    .unwrap();
    let input = LoopInput::load(&json).unwrap();
    let got = margins_of(&input, &LoopOptions::default()).unwrap();
    assert_eq!(got.loops.len(), want.loops.len());
    let mut worst: f64 = 0.0;
    let mut cmp = |what: &str, a: f64, b: f64, tol: f64| {
        let e = if a.is_infinite() || b.is_infinite() {
            assert_eq!(a, b, "{what}");
            0.0
        } else {
            (a - b).abs()
        };
        assert!(e <= tol, "{what}: {a} vs {b}");
        worst = worst.max(e);
    };
    for (g, w) in got.loops.iter().zip(&want.loops) {
        let (gc, wc) = (&g.classical, &w.classical);
        assert_eq!(g.loop_name, w.loop_name);
        assert_eq!(
            gc.gain_crossings.len(),
            wc.gain_crossings.len(),
            "{} gain crossings",
            g.loop_name
        );
        assert_eq!(
            gc.phase_crossings.len(),
            wc.phase_crossings.len(),
            "{} phase crossings",
            g.loop_name
        );
        for (a, b) in gc
            .gain_crossings
            .iter()
            .chain(&gc.phase_crossings)
            .zip(wc.gain_crossings.iter().chain(&wc.phase_crossings))
        {
            if b.freq_rad_s == 0.0 {
                assert_eq!(a.freq_rad_s, 0.0);
            } else {
                cmp(
                    "crossing freq (rel)",
                    a.freq_rad_s / b.freq_rad_s,
                    1.0,
                    1e-9,
                );
            }
            if b.gain_db > -120.0 {
                cmp("crossing gain dB", a.gain_db, b.gain_db, 1e-9);
            } else {
                // A structural zero at round-off level (the roll loop has a phase
                // crossing at 5e-17 = −325 dB): equal in magnitude to 1e-15.
                println!(
                    "{} crossing at {} rad/s: {} vs {} dB",
                    g.loop_name, b.freq_rad_s, a.gain_db, b.gain_db
                );
                let lin = |x: f64| 10f64.powf(x / 20.0);
                assert!((lin(a.gain_db) - lin(b.gain_db)).abs() < 1e-15);
            }
            cmp("crossing phase deg", a.phase_deg, b.phase_deg, 1e-9);
        }
        for (what, a, b) in [
            ("gm_any_db", gc.gm_any_db, wc.gm_any_db),
            ("gm_low_all_db", gc.gm_low_all_db, wc.gm_low_all_db),
            ("gm_high_all_db", gc.gm_high_all_db, wc.gm_high_all_db),
        ] {
            cmp(what, a.unwrap(), b.unwrap(), 1e-9);
        }
        cmp("disk α (rel)", g.disk.alpha / w.disk.alpha, 1.0, 1e-9);
        cmp("disk dB", g.disk.gain_db, w.disk.gain_db, 1e-9);
        cmp("disk deg", g.disk.phase_deg, w.disk.phase_deg, 1e-9);
    }
    let (gm, wm) = (got.multiloop_disk.unwrap(), want.multiloop_disk);
    cmp("multi-loop α (rel)", gm.alpha / wm.alpha, 1.0, 1e-9);
    let (ge, we) = (got.eigen.unwrap(), want.eigen);
    assert_eq!(ge.stable, we.stable);
    assert_eq!(ge.n_states, we.n_states);
    cmp("closed-loop max Re", ge.max_real, we.max_real, 1e-7);
    cmp(
        "closed-loop least damping",
        ge.min_damping,
        we.min_damping,
        1e-9,
    );
    println!(
        "worst difference {worst:.2e} over {} loops",
        got.loops.len()
    );
}

/// A random loop k Π(s − z)/Π(s − p) e^{−sτ} for the sweep.
struct Zpk {
    z: Vec<C>,
    p: Vec<C>,
    k: f64,
    tau: f64,
}

impl Zpk {
    fn eval(&self, w: f64) -> C {
        let s = C::new(0.0, w);
        let mut v = C::new(self.k, 0.0);
        for (i, p) in self.p.iter().enumerate() {
            v /= s - p;
            if let Some(z) = self.z.get(i) {
                v *= s - z;
            }
        }
        v * C::from_polar(1.0, -w * self.tau)
    }

    /// Seeded: 1–12 poles (real or complex, ζ ≥ 0.02, some unstable, some
    /// integrators), fewer zeros (some right-half-plane; a few proper loops), a gain
    /// putting |L| = 1 somewhere in the band, a delay on one loop in five.
    fn random(rng: &mut rand::rngs::StdRng) -> Zpk {
        use rand::RngExt;
        let n = rng.random_range(1..=12usize);
        let logu =
            |rng: &mut rand::rngs::StdRng, a: f64, b: f64| 10f64.powf(rng.random_range(a..b));
        let roots = |rng: &mut rand::rngs::StdRng, n: usize, rhp: f64, integrator: bool| {
            let mut r = Vec::new();
            if integrator && n > 0 {
                r.push(C::new(0.0, 0.0));
            }
            while r.len() < n {
                if r.len() + 2 <= n && rng.random_bool(0.5) {
                    let wn = logu(rng, -1.0, 2.0);
                    let zeta: f64 = if rng.random_bool(rhp) {
                        -rng.random_range(0.02..0.3)
                    } else {
                        rng.random_range(0.02..0.9)
                    };
                    let (re, im) = (-zeta * wn, wn * (1.0 - zeta * zeta).sqrt());
                    r.push(C::new(re, im));
                    r.push(C::new(re, -im));
                } else {
                    let x = logu(rng, -1.0, 2.0);
                    r.push(C::new(
                        if rng.random_bool(rhp) { x.min(3.0) } else { -x },
                        0.0,
                    ));
                }
            }
            r
        };
        let integrator = rng.random_bool(0.2);
        let p = roots(rng, n, 0.1, integrator);
        let proper = rng.random_bool(0.1);
        let m = if proper { n } else { rng.random_range(0..n) };
        let z = roots(rng, m, 0.2, false);
        let tau = if !proper && rng.random_bool(0.2) {
            logu(rng, -3.0, -1.0)
        } else {
            0.0
        };
        let mut l = Zpk { z, p, k: 1.0, tau };
        let w0 = logu(rng, -1.0, 2.0);
        l.k = logu(rng, -1.0, 1.0) / l.eval(w0).norm();
        if rng.random_bool(0.1) {
            l.k = -l.k;
        }
        l
    }

    /// The band flexmc analyses by default: 1e-4 of the slowest corner to 100 times
    /// the fastest.
    fn band(&self) -> (f64, f64) {
        let c: Vec<f64> = self
            .p
            .iter()
            .chain(&self.z)
            .map(|r| r.norm())
            .chain((self.tau > 0.0).then(|| 1.0 / self.tau))
            .filter(|w| *w > 1e-9)
            .collect();
        if c.is_empty() {
            return (1e-2, 1e2); // integrators only: flexmc's documented default band
        }
        let lo = c.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = c.iter().cloned().fold(0.0, f64::max);
        (lo / 1e4, hi * 100.0)
    }

    /// A state space of the rational part as a cascade of first- and second-order
    /// sections (controllable canonical each), written here independently of flexmc.
    fn cascade(&self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, f64) {
        let quad = |r: &[C]| -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
            let mut q: Vec<Vec<f64>> = r
                .iter()
                .filter(|x| x.im > 0.0)
                .map(|x| vec![1.0, -2.0 * x.re, x.norm_sqr()])
                .collect();
            let re: Vec<f64> = r.iter().filter(|x| x.im == 0.0).map(|x| x.re).collect();
            let mut lin = Vec::new();
            for c in re.chunks(2) {
                if c.len() == 2 {
                    q.push(vec![1.0, -(c[0] + c[1]), c[0] * c[1]]);
                } else {
                    lin.push(vec![1.0, -c[0]]);
                }
            }
            (q, lin)
        };
        let (pq, pl) = quad(&self.p);
        let (zq, zl) = quad(&self.z);
        let mut secs: Vec<(Vec<f64>, Vec<f64>)> =
            pq.into_iter().chain(pl).map(|d| (vec![1.0], d)).collect();
        let mut zq = zq.into_iter();
        for s in secs.iter_mut().filter(|s| s.1.len() == 3) {
            if let Some(z) = zq.next() {
                s.0 = z;
            }
        }
        for z in zl {
            secs.iter_mut().find(|s| s.0.len() == 1).unwrap().0 = z;
        }
        let (mut a, mut b, mut c, mut d) = (
            DMatrix::zeros(0, 0),
            DMatrix::zeros(0, 1),
            DMatrix::zeros(1, 0),
            self.k,
        );
        for (num, den) in secs {
            let nd = den.len() - 1;
            let mut nm = vec![0.0; den.len() - num.len()];
            nm.extend(num);
            let d0 = nm[0];
            let sa = DMatrix::from_fn(nd, nd, |i, j| {
                if i + 1 == j {
                    1.0
                } else if i == nd - 1 {
                    -den[nd - j]
                } else {
                    0.0
                }
            });
            let sb = DMatrix::from_fn(nd, 1, |i, _| if i == nd - 1 { 1.0 } else { 0.0 });
            let sc = DMatrix::from_fn(1, nd, |_, j| nm[nd - j] - d0 * den[nd - j]);
            let n0 = a.nrows();
            let mut a2 = DMatrix::zeros(n0 + nd, n0 + nd);
            a2.view_mut((0, 0), (n0, n0)).copy_from(&a);
            a2.view_mut((n0, n0), (nd, nd)).copy_from(&sa);
            a2.view_mut((n0, 0), (nd, n0)).copy_from(&(&sb * &c));
            let mut b2 = DMatrix::zeros(n0 + nd, 1);
            b2.view_mut((0, 0), (n0, 1)).copy_from(&b);
            b2.view_mut((n0, 0), (nd, 1)).copy_from(&(&sb * d));
            let mut c2 = DMatrix::zeros(1, n0 + nd);
            c2.view_mut((0, 0), (1, n0)).copy_from(&(&c * d0));
            c2.view_mut((0, n0), (1, nd)).copy_from(&sc);
            (a, b, c, d) = (a2, b2, c2, d * d0);
        }
        (a, b, c, d)
    }
}

/// Parlett–Reinsch balancing (D⁻¹ A D, powers of 2): nalgebra's eigensolver does not
/// balance, and a cascade with a large loop gain is badly scaled.
fn balance(mut a: DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    loop {
        let mut done = true;
        for i in 0..n {
            let c: f64 = (0..n).filter(|&j| j != i).map(|j| a[(j, i)].abs()).sum();
            let r: f64 = (0..n).filter(|&j| j != i).map(|j| a[(i, j)].abs()).sum();
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let mut f = 1.0;
            let (mut cc, mut rr) = (c, r);
            while cc < rr / 2.0 {
                cc *= 2.0;
                rr /= 2.0;
                f *= 2.0;
            }
            while cc > rr * 2.0 {
                cc /= 2.0;
                rr *= 2.0;
                f /= 2.0;
            }
            if (cc + rr) < 0.95 * (c + r) {
                done = false;
                for j in 0..n {
                    a[(i, j)] /= f;
                    a[(j, i)] *= f;
                }
            }
        }
        if done {
            return a;
        }
    }
}

/// Margins by an independent method: 30,000 log points over the band, every sign
/// change of ln|L| and of Im L (with Re L < 0) bisected to the last bit, plus L(0)
/// when it is finite, real and negative.
fn dense_margins(l: &Zpk) -> (Vec<(f64, f64)>, Vec<(f64, f64)>) {
    let (lo, hi) = l.band();
    let n = 30_000;
    let w: Vec<f64> = (0..n)
        .map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64))
        .collect();
    let v: Vec<C> = w.iter().map(|&w| l.eval(w)).collect();
    let bisect = |f: &dyn Fn(f64) -> f64, mut a: f64, mut b: f64| {
        let fa0 = f(a);
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if m <= a || m >= b {
                break;
            }
            if (f(m) > 0.0) == (fa0 > 0.0) {
                a = m;
            } else {
                b = m;
            }
        }
        0.5 * (a + b)
    };
    let (mut gain, mut phase) = (Vec::new(), Vec::new());
    let has_integrator = l.p.iter().any(|p| p.norm() == 0.0);
    if !has_integrator {
        let l0 = l.eval(0.0);
        if l0.re < 0.0 {
            phase.push((0.0, l0.norm()));
        }
    }
    for i in 0..n - 1 {
        let (g0, g1) = (v[i].norm().ln(), v[i + 1].norm().ln());
        if g0 * g1 < 0.0 {
            let x = bisect(&|w| l.eval(w).norm().ln(), w[i], w[i + 1]);
            gain.push((x, l.eval(x).arg().to_degrees()));
        }
        if v[i].im * v[i + 1].im < 0.0 && (v[i].re < 0.0 || v[i + 1].re < 0.0) {
            let x = bisect(&|w| l.eval(w).im, w[i], w[i + 1]);
            if l.eval(x).re < 0.0 {
                phase.push((x, l.eval(x).norm()));
            }
        }
    }
    (gain, phase)
}

/// 1,000 seeded random SISO loops (orders 1–12, stable and
/// unstable, integrators, right-half-plane zeros, a fifth with delays): flexmc's
/// crossings and margins equal the independent dense-grid computation, and scaling a
/// rational loop by each phase crossing's gain margin puts a closed-loop eigenvalue
/// (of a cascade realization built here) on the imaginary axis within 1e-6 rad/s.
#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn random_loops_match_an_independent_dense_computation() {
    use rand::SeedableRng;
    let mut rng = rand::rngs::StdRng::seed_from_u64(21);
    let (mut worst_w, mut worst_db, mut worst_pm, mut worst_pole) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (mut n_gain, mut n_phase, mut n_delay, mut n_unstable_ol, mut n_poles) = (0, 0, 0, 0, 0);
    for case in 0..1000 {
        let l = Zpk::random(&mut rng);
        let input = LoopInput::transfer(
            vec!["L".into()],
            vec![vec![Rational::Zpk {
                zeros: l.z.clone(),
                poles: l.p.clone(),
                gain: l.k,
            }]],
            vec![l.tau],
            "random",
        )
        .unwrap();
        let r = margins_of(
            &input,
            &LoopOptions {
                sigmas: vec![],
                ..Default::default()
            },
        )
        .unwrap();
        let c = classical(&r);
        let (gain, phase) = dense_margins(&l);
        let what = || {
            format!(
                "case {case}: poles {:?} zeros {:?} k {} τ {}",
                l.p, l.z, l.k, l.tau
            )
        };
        assert_eq!(
            c.gain_crossings.len(),
            gain.len(),
            "gain crossings, {}",
            what()
        );
        if c.phase_crossings.len() != phase.len() {
            let (lo, hi) = l.band();
            println!("band {lo} {hi}");
            for (i, x) in c.phase_crossings.iter().enumerate() {
                println!("flexmc {i} {} {}", x.freq_rad_s, x.gain_db);
            }
            for (i, x) in phase.iter().enumerate() {
                println!("dense {i} {} {}", x.0, db(x.1));
            }
        }
        assert_eq!(
            c.phase_crossings.len(),
            phase.len(),
            "phase crossings, {}",
            what()
        );
        for (x, (w, ph)) in c.gain_crossings.iter().zip(&gain) {
            worst_w = worst_w.max((x.freq_rad_s / w - 1.0).abs());
            let d = (x.phase_deg - ph).rem_euclid(360.0);
            worst_pm = worst_pm.max(d.min(360.0 - d));
        }
        for (x, (w, g)) in c.phase_crossings.iter().zip(&phase) {
            if *w > 0.0 {
                worst_w = worst_w.max((x.freq_rad_s / w - 1.0).abs());
            } else {
                assert_eq!(x.freq_rad_s, 0.0);
            }
            worst_db = worst_db.max((x.gain_db - db(*g)).abs());
        }
        // The summary margins from the independent crossings.
        let gm_low = phase
            .iter()
            .filter(|c| c.1 > 1.0)
            .map(|c| db(c.1))
            .fold(f64::INFINITY, f64::min);
        let gm_high = phase
            .iter()
            .filter(|c| c.1 <= 1.0)
            .map(|c| -db(c.1))
            .fold(f64::INFINITY, f64::min);
        let pm = gain
            .iter()
            .map(|c| {
                let p = (c.1 + 180.0).rem_euclid(360.0);
                if p > 180.0 {
                    p - 360.0
                } else {
                    p
                }
            })
            .fold(f64::INFINITY, f64::min);
        for (name, got, want, tol) in [
            ("gm_low", c.gm_low_db, gm_low, 1e-8),
            ("gm_high", c.gm_high_db, gm_high, 1e-8),
            ("pm", c.pm_deg, pm, 1e-7),
        ] {
            let g = got.unwrap();
            assert!(
                g == want || (g - want).abs() <= tol,
                "{name} {g} vs {want}, {}",
                what()
            );
        }
        n_gain += gain.len();
        n_phase += phase.len();
        n_delay += (l.tau > 0.0) as usize;
        n_unstable_ol += l.p.iter().any(|p| p.re > 0.0) as usize;
        if l.tau == 0.0 {
            let (a, b, cc, d) = l.cascade();
            for x in &c.phase_crossings {
                // k L = −1 there: close u = −k y.
                let k = 10f64.powf(-x.gain_db / 20.0);
                let acl = balance(&a - &b * &cc * (k / (1.0 + k * d)));
                let ev = acl.complex_eigenvalues();
                let target = C::new(0.0, x.freq_rad_s);
                let dist = ev
                    .iter()
                    .map(|e| (e - target).norm())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    dist < 1e-6,
                    "no closed-loop pole at j{} (nearest {dist:e}), {}",
                    x.freq_rad_s,
                    what()
                );
                worst_pole = worst_pole.max(dist);
                n_poles += 1;
            }
        }
    }
    println!(
        "1000 loops ({n_delay} with delays, {n_unstable_ol} open-loop unstable): {n_gain} gain and {n_phase} phase crossings; worst rel. frequency {worst_w:.1e}, gain {worst_db:.1e} dB, phase {worst_pm:.1e} deg; {n_poles} closed-loop poles on the axis, worst distance {worst_pole:.1e} rad/s"
    );
}

/// A frequency response tabulated from a known loop on 2,000
/// log-spaced points over four decades (a CSV as a test rig would write it: freq_hz
/// and re/im, or gain_db/phase_deg) reproduces that loop's margins within the
/// accuracy `frequency::anyloop` states: 1e-7 dB (2e-5 dB on a ζ = 0.05 resonance),
/// 1e-6 degrees, 1e-6 relative in frequency and in disk size.
#[test]
fn measured_response_reproduces_the_known_loop_within_the_stated_accuracy() {
    let d = common::scratch("loop_margins", "frd");
    // (num, den, delay): the Seiler loop; the conditionally stable loop; a loop with a
    // lightly damped (ζ = 0.05) mode at 8 rad/s and a 20 ms delay.
    let cases: Vec<(Vec<f64>, Vec<f64>, f64)> = vec![
        (vec![25.0], vec![1.0, 10.0, 10.0, 10.0], 0.0),
        (
            vec![300.0, 600.0, 300.0],
            vec![1.0, 20.0, 100.0, 0.0, 0.0, 0.0],
            0.0,
        ),
        (
            vec![32.0, 16.0],
            vec![1.0, 0.8 + 1.0, 64.0 + 0.8, 64.0, 0.0],
            0.02,
        ),
    ];
    let (mut e_db, mut e_mode, mut e_deg, mut e_w, mut e_disk) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (ci, (num, den, tau)) in cases.iter().enumerate() {
        let want = tf(num, den, *tau);
        let n = 2000;
        let (f0, f1) = (0.1 / TAU, 1000.0 / TAU);
        let eval = |w: f64| {
            let s = C::new(0.0, w);
            let h = |p: &[f64]| p.iter().fold(C::new(0.0, 0.0), |a, &c| a * s + c);
            h(num) / h(den) * C::from_polar(1.0, -w * tau)
        };
        for polar in [false, true] {
            let mut text = if polar {
                "freq_hz,L_gain_db,L_phase_deg\n".to_string()
            } else {
                "freq_hz,L_re,L_im\n".to_string()
            };
            for i in 0..n {
                let f = f0 * (f1 / f0).powf(i as f64 / (n - 1) as f64);
                let z = eval(TAU * f);
                if polar {
                    text += &format!("{f:e},{:e},{:e}\n", db(z.norm()), z.arg().to_degrees());
                } else {
                    text += &format!("{f:e},{:e},{:e}\n", z.re, z.im);
                }
            }
            let p = d.join(format!("case{ci}-{polar}.csv"));
            std::fs::write(&p, text).unwrap();
            let input = LoopInput::load(&p).unwrap();
            let got = margins_of(&input, &LoopOptions::default()).unwrap();
            assert!(got.eigen.is_none() && got.multiloop_disk.is_none());
            let (g, w) = (classical(&got), classical(&want));
            // Crossings in the tabulated band (the loop's own analysis reaches further).
            let inband = |c: &&flexmc::frequency::margins::Crossing| {
                c.freq_rad_s > TAU * f0 && c.freq_rad_s < TAU * f1
            };
            let wg: Vec<_> = w.gain_crossings.iter().filter(inband).collect();
            let wp: Vec<_> = w.phase_crossings.iter().filter(inband).collect();
            assert_eq!(g.gain_crossings.len(), wg.len(), "case {ci}");
            assert_eq!(g.phase_crossings.len(), wp.len(), "case {ci}");
            for (a, b) in g
                .gain_crossings
                .iter()
                .zip(&wg)
                .chain(g.phase_crossings.iter().zip(&wp))
            {
                e_w = e_w.max((a.freq_rad_s / b.freq_rad_s - 1.0).abs());
                let on_mode = ci == 2 && (b.freq_rad_s / 8.0 - 1.0).abs() < 0.2;
                if on_mode {
                    e_mode = e_mode.max((a.gain_db - b.gain_db).abs());
                } else {
                    e_db = e_db.max((a.gain_db - b.gain_db).abs());
                }
                let dp = (a.phase_deg - b.phase_deg).rem_euclid(360.0);
                e_deg = e_deg.max(dp.min(360.0 - dp));
            }
            e_disk = e_disk.max((got.loops[0].disk.alpha / want.loops[0].disk.alpha - 1.0).abs());
        }
    }
    println!("measured response, 2,000 points over 4 decades: worst {e_db:.1e} dB (on the ζ = 0.05 resonance {e_mode:.1e} dB), {e_deg:.1e} deg, {e_w:.1e} rel. frequency, {e_disk:.1e} rel. disk α");
    assert!(e_db < 1e-7 && e_mode < 2e-5 && e_deg < 1e-6 && e_w < 1e-6 && e_disk < 1e-6);
}

fn loop_error(name: &str, text: &str) -> String {
    let d = common::scratch("loop_margins", "bad");
    let p = d.join(name);
    std::fs::write(&p, text).unwrap();
    let out = d.join("out.parquet");
    let (code, _, err) = common::flexmc(&[
        "loop-margins",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{name}: {err}");
    assert!(!out.exists(), "{name}: an output was written");
    err
}

/// Bad loop files are refused (exit 2) with the file, the field and the reason, and
/// nothing is written.
#[test]
fn bad_loop_files_are_refused_naming_the_field() {
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "dt.toml",
            "Ts = 0.01\n[[loop]]\nname = \"a\"\nnum = [1.0]\nden = [1.0, 1.0]\n",
            &["Ts", "continuous time only"],
        ),
        (
            "improper.toml",
            "[[loop]]\nname = \"a\"\nnum = [1.0, 0.0, 0.0]\nden = [1.0, 1.0]\n",
            &["loop[0].num", "improper"],
        ),
        (
            "conj.toml",
            "[[loop]]\nname = \"a\"\nzeros = []\npoles = [[-1.0, 2.0]]\ngain = 1.0\n",
            &["loop[0].poles[0]", "conjugate"],
        ),
        (
            "both.toml",
            "[[loop]]\nname = \"a\"\nnum = [1.0]\nden = [1.0, 1.0]\npoles = [-1.0]\n",
            &["loop[0]", "num and den, or zeros"],
        ),
        (
            "unknown.toml",
            "[[loop]]\nname = \"a\"\nnum = [1.0]\nden = [1.0, 1.0]\ndelay = 0.1\n",
            &["delay"],
        ),
        (
            "nonsquare.json",
            r#"{"A": [[-1.0]], "B": [[1.0, 1.0]], "C": [[1.0]]}"#,
            &["C", "square"],
        ),
        (
            "shape.json",
            r#"{"A": [[-1.0, 0.0], [0.0]], "B": [[1.0], [1.0]], "C": [[1.0, 1.0]]}"#,
            &["A[1]", "1 entries, expected 2"],
        ),
        (
            "singular-e.json",
            r#"{"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]], "E": [[0.0]]}"#,
            &["E", "singular"],
        ),
        (
            "negative-delay.json",
            r#"{"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]], "delay_s": [-0.1]}"#,
            &["delay_s[0]", "negative"],
        ),
        (
            "names.json",
            r#"{"loops": ["a", "b"], "A": [[-1.0]], "B": [[1.0]], "C": [[1.0]]}"#,
            &["loops", "2 names for 1"],
        ),
        (
            "matrix.toml",
            "transfer = [[{num = [1.0], den = [1.0, 1.0]}, {num = [0.0], den = [1.0]}]]\n",
            &["transfer[0]", "square"],
        ),
        (
            "freq.csv",
            "freq_hz,a_re,a_im\n1.0,1.0,0.0\n0.5,1.0,0.0\n",
            &["freq_hz[1]", "must increase"],
        ),
        (
            "partner.csv",
            "freq_hz,a_re\n1.0,1.0\n2.0,1.0\n",
            &["a_re", "no partner column 'a_im'"],
        ),
        (
            "zero.csv",
            "freq_hz,a_re,a_im\n1.0,0.0,0.0\n2.0,1.0,0.0\n",
            &["a_re[0]", "zero"],
        ),
        (
            "nofreq.csv",
            "f,a_re,a_im\n1.0,1.0,0.0\n",
            &["no frequency column"],
        ),
        ("loop.txt", "", &["expected a state-space"]),
    ];
    for (name, text, needles) in cases {
        let err = loop_error(name, text);
        assert!(err.contains(name), "{name}: {err}");
        for n in *needles {
            assert!(err.contains(n), "{name}: '{n}' not in: {err}");
        }
    }
}

/// The command writes the margins table with the columns of `flexmc margins`, the
/// crossings, the skewed disks and the response as Parquet, and the report as JSON;
/// a transfer matrix in TOML and a measured response are analysed too.
#[test]
fn loop_margins_command_writes_its_tables() {
    let d = common::scratch("loop_margins", "tables");
    let p = |n: &str| d.join(n).to_str().unwrap().to_string();
    let (code, out, err) = common::flexmc(&[
        "loop-margins",
        "dispersions/loops/two-axis.toml",
        "--sigma",
        "-1,-0.5,0,0.5,1",
        "--all-crossings",
        "--out",
        &p("m.parquet"),
        "--crossings",
        &p("c.parquet"),
        "--disks",
        &p("d.parquet"),
        "--response",
        &p("r.parquet"),
        "--json",
        &p("r.json"),
    ]);
    assert_eq!(code, 0, "{err}");
    println!("{out}");
    assert!(out.contains("gain crossing") && out.contains("multi-loop disk margin"));
    let cols = |f: &str| -> Vec<String> {
        let b = flexmc::dataset::table::read_file(std::path::Path::new(&p(f))).unwrap();
        b[0].schema()
            .fields()
            .iter()
            .map(|f| f.name().clone())
            .collect()
    };
    let rows = |f: &str| -> usize {
        flexmc::dataset::table::read_file(std::path::Path::new(&p(f)))
            .unwrap()
            .iter()
            .map(|b| b.num_rows())
            .sum()
    };
    // The margins table has every column `flexmc margins --out` writes.
    let (code, _, err) = common::flexmc(&[
        "margins",
        "dispersions/vehicles/greensite-maxq.toml",
        "--brief",
        "--out",
        &p("vehicle.parquet"),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(cols("m.parquet"), cols("vehicle.parquet"));
    assert_eq!(rows("m.parquet"), 2);
    assert_eq!(
        cols("c.parquet"),
        [
            "loop",
            "kind",
            "freq_hz",
            "gain_db",
            "phase_deg",
            "pm_deg",
            "gm_db"
        ]
    );
    assert_eq!(rows("d.parquet"), 3 * 5, "2 loops and multi-loop × 5 skews");
    assert!(rows("r.parquet") > 4000);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("r.json")).unwrap()).unwrap();
    assert_eq!(json["form"], "transfer");
    assert_eq!(json["loops"].as_array().unwrap().len(), 2);
    // A measured response: no multi-loop or closed-loop columns.
    let mut csv = "freq_rad_s,L_gain_db,L_phase_deg\n".to_string();
    for i in 0..400 {
        let w = 0.1 * 1000f64.powf(i as f64 / 399.0);
        let z = C::new(4.0, 0.0) / (C::new(1.0, w).powi(3));
        csv += &format!("{w},{},{}\n", db(z.norm()), z.arg().to_degrees());
    }
    std::fs::write(d.join("rig.csv"), csv).unwrap();
    let (code, out, err) =
        common::flexmc(&["loop-margins", &p("rig.csv"), "--out", &p("rig.parquet")]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("not known from a measured response"), "{out}");
    let c = cols("rig.parquet");
    assert!(
        c.contains(&"pm_deg".to_string())
            && !c
                .iter()
                .any(|c| c.starts_with("cl_") || c.starts_with("multiloop"))
    );
}

/// The same loop as TOML state space, JSON state space and Parquet frequency response
/// (written with flexmc's own table writer): the TOML and JSON forms give identical
/// reports; the Parquet response reads back as the CSV one does.
#[test]
fn toml_state_space_and_parquet_response_read_like_their_siblings() {
    let d = common::scratch("loop_margins", "forms");
    let toml = "loops = [\"y1\", \"y2\"]\nA = [[0.0, 10.0], [-10.0, 0.0]]\nB = [[1.0, -2.0], [0.0, 1.0]]\nC = [[1.0, 10.0], [-10.0, 1.0]]\n";
    std::fs::write(d.join("sat.toml"), toml).unwrap();
    let a = margins_of(
        &LoopInput::load(&d.join("sat.toml")).unwrap(),
        &LoopOptions::default(),
    )
    .unwrap();
    let b = margins_of(
        &LoopInput::load(std::path::Path::new(
            "dispersions/loops/spinning-satellite.json",
        ))
        .unwrap(),
        &LoopOptions::default(),
    )
    .unwrap();
    let js = |r: &LoopReport| {
        serde_json::to_string(&(&r.loops, &r.skewed, &r.multiloop_disk, &r.eigen)).unwrap()
    };
    assert_eq!(js(&a), js(&b));
    // A response table in Parquet.
    use flexmc::dataset::table::{Table, Values};
    let n = 500;
    let w: Vec<f64> = (0..n)
        .map(|i| 0.1 * 1000f64.powf(i as f64 / (n - 1) as f64))
        .collect();
    let z: Vec<C> = w
        .iter()
        .map(|&w| {
            C::new(25.0, 0.0)
                / (C::new(0.0, w).powi(3)
                    + C::new(0.0, w).powi(2) * 10.0
                    + C::new(0.0, w) * 10.0
                    + 10.0)
        })
        .collect();
    let mut t = Table::new();
    t.col(
        "freq_rad_s",
        "rad/s",
        Values::F64(w.iter().map(|x| Some(*x)).collect()),
    )
    .col(
        "seiler_re",
        "",
        Values::F64(z.iter().map(|x| Some(x.re)).collect()),
    )
    .col(
        "seiler_im",
        "",
        Values::F64(z.iter().map(|x| Some(x.im)).collect()),
    );
    t.write(&d.join("seiler.parquet")).unwrap();
    let mut csv = "freq_rad_s,seiler_re,seiler_im\n".to_string();
    for (w, z) in w.iter().zip(&z) {
        csv += &format!("{w:?},{:?},{:?}\n", z.re, z.im);
    }
    std::fs::write(d.join("seiler.csv"), csv).unwrap();
    let p = margins_of(
        &LoopInput::load(&d.join("seiler.parquet")).unwrap(),
        &LoopOptions::default(),
    )
    .unwrap();
    let c = margins_of(
        &LoopInput::load(&d.join("seiler.csv")).unwrap(),
        &LoopOptions::default(),
    )
    .unwrap();
    assert_eq!(js(&p), js(&c));
    assert!((p.loops[0].disk.alpha - 0.4581).abs() < 1e-4);
}
