//! Controller-only re-evaluation against the full analysis, and the generalized
//! Nyquist verdict against the closed-loop eigenvalues.
//!
//! The full analysis and a re-evaluation run the same cascade arithmetic (the cached
//! plant blend, then the law), so their margins must agree bit for bit; the Nyquist
//! count is independent of the eigenvalue solver (a winding number of det(I + L)
//! versus the Schur form of the closed-loop matrix), so agreement there is a check.

use flexmc::frequency::loops::{BreakAt, LoopSystem};
use flexmc::frequency::reeval::PlantCache;
use flexmc::frequency::{
    analysis::analyze,
    margins::{eigen_summary, EigenSummary, GridOptions, MarginReport},
};
use flexmc::model::condition::Condition;
use flexmc::model::control::ControlSystem;
use flexmc::model::vehicle::Vehicle;
use flexmc::schema::control::{ControlDef, Filter};
use rand::{RngExt, SeedableRng};
use serde_json::Value;

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(m) => m
            .iter()
            .for_each(|(k, x)| flatten(&format!("{prefix}.{k}"), x, out)),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, x)| flatten(&format!("{prefix}[{i}]"), x, out)),
        x => out.push((prefix.to_string(), x.clone())),
    }
}

/// Every field of the two reports but the closed-loop summary, compared exactly;
/// panics naming the first that differs.
fn assert_same_margins(full: &MarginReport, re: &MarginReport, what: &str) {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let mut fa = serde_json::to_value(full).unwrap();
    let mut fb = serde_json::to_value(re).unwrap();
    fa.as_object_mut().unwrap().remove("eigen");
    fb.as_object_mut().unwrap().remove("eigen");
    flatten("", &fa, &mut a);
    flatten("", &fb, &mut b);
    assert_eq!(a.len(), b.len(), "{what}: the reports differ in shape");
    for ((ka, va), (kb, vb)) in a.iter().zip(&b) {
        assert_eq!(ka, kb, "{what}");
        assert_eq!(va, vb, "{what}: {ka} differs");
    }
}

fn shipped() -> Vec<Vehicle> {
    [
        "greensite-maxq.toml",
        "greensite-maxq-tuned.toml",
        "heavy-lift-maxq.toml",
        "heavy-lift-liftoff.toml",
        "heavy-lift-prestaging.toml",
        "fin-missile.toml",
        "fin-missile-fem.toml",
    ]
    .iter()
    .map(|f| flexmc::model::vehicle::load(format!("dispersions/vehicles/{f}")).unwrap())
    .collect()
}

/// A random retune of a control definition: gains ×/÷ up to e^1.2, filter
/// frequencies and lags ×/÷ up to e^0.4, loop delays 0–2.5×, sensor blend weights
/// ±20 %.
fn perturbed(def: &ControlDef, rng: &mut rand::rngs::ChaCha8Rng) -> ControlDef {
    let mut d = def.clone();
    let mut f = |lo: f64, hi: f64| rng.random_range(lo..hi);
    for l in &mut d.loops {
        l.kp *= f(-1.2, 1.2).exp();
        l.kd *= f(-1.2, 1.2).exp();
        l.ki *= f(-1.2, 1.2).exp();
        l.delay_s *= f(0.0, 2.5);
        for w in l.attitude.iter_mut().chain(l.rate.iter_mut()) {
            w.weight *= 1.0 + f(-0.2, 0.2);
        }
        for flt in l
            .attitude_filter
            .iter_mut()
            .chain(l.rate_filter.iter_mut())
            .chain(l.command_filter.iter_mut())
        {
            let s = f(-0.4, 0.4).exp();
            match flt {
                Filter::Lag { tau_s } => *tau_s *= s,
                Filter::LeadLag { lead_s, lag_s } => {
                    *lead_s *= s;
                    *lag_s *= f(-0.4, 0.4).exp();
                }
                Filter::Lowpass2 { freq_hz, .. } | Filter::Notch { freq_hz, .. } => *freq_hz *= s,
                Filter::Tf { .. } => {}
            }
        }
    }
    d
}

/// The closed-loop eigenvalues of condition `c` under `ctrl` (delays as Padé blocks
/// of the law's order), as the full analysis computes them, and their summary.
fn eigen(c: &Condition, ctrl: &ControlSystem) -> (Vec<nalgebra::Complex<f64>>, EigenSummary) {
    let cc = c.with_control(ctrl);
    let sys = LoopSystem::build(&cc, flexmc::frequency::loops::DelayModel::Exact).unwrap();
    let (acl, mut poles) = sys.closed_loop_pade_real(ctrl.pade_order).unwrap();
    poles.extend(flexmc::test_support::eigenvalues(&acl).unwrap());
    let s = eigen_summary(&poles);
    (poles, s)
}

#[test]
fn a_controller_only_reevaluation_gives_the_full_analysis_margins_bit_for_bit() {
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(32);
    let mut cases = 0;
    for v in shipped() {
        let def = v.definition().control.clone().unwrap();
        for c in v.conditions() {
            for at in [BreakAt::Axes, BreakAt::Actuators] {
                // The heavy-lift actuator break (ten 10×10 loops) takes a second each.
                let n_retunes = if at == BreakAt::Actuators && v.name().contains("heavy") {
                    1
                } else {
                    4
                };
                let cache = PlantCache::new(&c, &GridOptions::default(), at).unwrap();
                let own = c.control().unwrap().clone();
                let mut ctrls = vec![own];
                for _ in 0..n_retunes {
                    ctrls.push(v.control_for(&perturbed(&def, &mut rng)).unwrap());
                }
                for (i, ctrl) in ctrls.iter().enumerate() {
                    let what = format!(
                        "{} / {} at the {}, controller {i}",
                        v.name(),
                        c.name(),
                        at.as_str()
                    );
                    let full = analyze(&c.with_control(ctrl), at, &GridOptions::default()).unwrap();
                    let re = cache.evaluate(ctrl).unwrap();
                    assert_same_margins(&full, &re.report, &what);
                    // The Nyquist count against the eigenvalues (both see the same
                    // system up to the Padé form of the delays; none is marginal here).
                    let pade = cache.nyquist_pade(ctrl, ctrl.pade_order).unwrap();
                    assert_eq!(
                        pade.stable, full.eigen.stable,
                        "{what}: {pade:?} vs {:?}",
                        full.eigen
                    );
                    if full.eigen.max_real.abs() > 1e-3 {
                        assert_eq!(re.nyquist.stable, full.eigen.stable, "{what}: exact delays");
                    }
                    cases += 1;
                }
            }
        }
    }
    assert!(cases >= 60, "{cases} cases");
}

/// A re-evaluation refuses a control system whose servos differ from the cached ones
/// (they are part of the plant response), naming the actuator.
#[test]
fn a_reevaluation_with_other_servos_is_refused_naming_the_actuator() {
    let v = flexmc::model::vehicle::load("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let c = v.condition(0).unwrap();
    let cache = PlantCache::new(&c, &GridOptions::default(), BreakAt::Axes).unwrap();
    let mut ctrl = c.control().unwrap().clone();
    ctrl.actuators[0].k_a *= 2.0;
    let e = cache.evaluate(&ctrl).unwrap_err().to_string();
    assert!(
        e.contains(&ctrl.actuators[0].name) && e.contains("servo"),
        "{e}"
    );
}

/// Checks the Nyquist verdict (delays as Padé factors, the system the eigenvalues
/// are of) against the closed-loop eigenvalues on `n` random retunes spread over the
/// shipped vehicles; returns (agreements, marginal cases, unstable cases).
fn nyquist_against_eigenvalues(n: usize, seed: u64) -> (usize, usize, usize) {
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(seed);
    let vehicles = shipped();
    let mut caches = Vec::new();
    for v in &vehicles {
        for c in v.conditions() {
            caches.push((
                v,
                c,
                PlantCache::new(&c, &GridOptions::default(), BreakAt::Axes).unwrap(),
            ));
        }
    }
    let (mut agree, mut marginal, mut unstable) = (0, 0, 0);
    for i in 0..n {
        let (v, c, cache) = &caches[i % caches.len()];
        let def = perturbed(v.definition().control.as_ref().unwrap(), &mut rng);
        let ctrl = v.control_for(&def).unwrap();
        let (poles, e) = eigen(c, &ctrl);
        let ny = cache.nyquist_pade(&ctrl, ctrl.pade_order);
        let ny = ny.unwrap_or_else(|err| panic!("case {i} ({}): {err}", v.name()));
        // The verdicts may part by definition only for a pole within 1e-5 s⁻¹ of the
        // axis outside the contour's indentation (the eigen verdict's 1e-6 tolerance)
        // or one inside it off the axis. Drift modes sit at the origin in closed loop
        // too: inside the indentation and at Re ≈ 0, judged alike.
        let near_axis = poles
            .iter()
            .any(|p| p.norm() >= ny.rho_rad_s && p.re.abs() < 1e-5);
        let inside_off_axis = poles.iter().any(|p| p.norm() < ny.rho_rad_s && p.re > 1e-6);
        if near_axis || inside_off_axis {
            marginal += 1;
            continue;
        }
        assert_eq!(
            ny.stable,
            e.stable,
            "case {i} ({} / {}): Nyquist {ny:?}, eigenvalues {e:?}",
            v.name(),
            c.name()
        );
        if !e.stable {
            unstable += 1;
        }
        agree += 1;
    }
    (agree, marginal, unstable)
}

#[test]
fn the_nyquist_count_agrees_with_the_closed_loop_eigenvalues_on_random_retunes() {
    let (agree, marginal, unstable) = nyquist_against_eigenvalues(200, 7);
    println!("{agree} agree ({unstable} unstable), {marginal} marginal");
    assert!(
        unstable >= 10 && agree - unstable >= 10,
        "both verdicts exercised"
    );
}

#[test]
#[ignore = "full tier: 10,000 random retunes (about a minute)"]
fn the_nyquist_count_agrees_with_the_closed_loop_eigenvalues_on_10000_random_retunes() {
    let (agree, marginal, unstable) = nyquist_against_eigenvalues(10_000, 8);
    println!("{agree} agree ({unstable} unstable), {marginal} marginal");
    assert!(agree + marginal == 10_000 && unstable >= 500);
}

/// Over the whole ascent (every flight time the study analyses), for the nominal and
/// two dispersed vehicles: cached plants give a full evaluation's sample result bit
/// for bit (the closed-loop eigenvalues computed too), and without the eigenvalues the
/// Nyquist verdict equals their verdict at every time.
#[test]
fn over_the_ascent_cached_plants_give_the_full_evaluation_and_the_nyquist_verdict_its_stability() {
    let st = flexmc::study::Study::load(std::path::Path::new("dispersions/heavy-lift-ascent.toml"))
        .unwrap();
    let ev = flexmc::study::Evaluator::new(&st, 2000, 2)
        .unwrap()
        .with_simulation(None);
    let (mut times, mut unstable) = (0, 0);
    for id in [0, 17, 1234] {
        let full = ev.evaluate(&st, id);
        let cs = ev.cache_sample(&st, id);
        let cached = ev.evaluate_cached(&st, &cs, true);
        let nyq = ev.evaluate_cached(&st, &cs, false);
        assert_eq!(
            full.status,
            flexmc::study::SampleStatus::Ok,
            "{}",
            full.message
        );
        assert_eq!(
            nyq.status,
            flexmc::study::SampleStatus::Ok,
            "{}",
            nyq.message
        );
        for ((f, c), n) in full
            .conditions
            .iter()
            .zip(&cached.conditions)
            .zip(&nyq.conditions)
        {
            let (f, c, n) = (
                f.margins.as_ref().unwrap(),
                c.margins.as_ref().unwrap(),
                n.margins.as_ref().unwrap(),
            );
            let what = format!("sample {id} at {}", f.condition);
            assert_same_margins(f, c, &what);
            assert_eq!(
                serde_json::to_string(&f.eigen).unwrap(),
                serde_json::to_string(&c.eigen).unwrap(),
                "{what}"
            );
            assert_eq!(
                n.eigen.stable, f.eigen.stable,
                "{what}: Nyquist vs eigenvalues {:?}",
                f.eigen
            );
            times += 1;
            unstable += usize::from(!f.eigen.stable);
        }
    }
    assert_eq!(times, 3 * st.vehicles.len());
    println!("{times} sample-times, {unstable} unstable");
}

#[test]
#[ignore]
fn time_ascent() {
    let st = flexmc::study::Study::load(std::path::Path::new("dispersions/heavy-lift-ascent.toml"))
        .unwrap();
    let ev = flexmc::study::Evaluator::new(&st, 2000, 2)
        .unwrap()
        .with_simulation(None);
    let t = std::time::Instant::now();
    let _ = ev.evaluate(&st, 0);
    let full = t.elapsed().as_secs_f64();
    let cs = ev.cache_sample(&st, 0);
    let t = std::time::Instant::now();
    let _ = ev.evaluate_cached(&st, &cs, true);
    let eig = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let _ = ev.evaluate_cached(&st, &cs, false);
    let nyq = t.elapsed().as_secs_f64();
    let n = st.vehicles.len() as f64;
    println!(
        "per time: full {:.2} ms, cached+eig {:.2} ms, cached+nyquist {:.2} ms",
        1e3 * full / n,
        1e3 * eig / n,
        1e3 * nyq / n
    );
}
