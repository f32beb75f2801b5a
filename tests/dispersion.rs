//! Dispersion distributions, sampling schemes, correlation, seeding and targets.

use flexmc::model::vehicle::{parse_toml, VehicleFile};
use flexmc::study::dispersion::*;

fn greensite() -> VehicleFile {
    parse_toml(
        &std::fs::read_to_string("dispersions/vehicles/greensite-maxq.toml").unwrap(),
        "g",
    )
    .unwrap()
}

fn def(target: &str, dist: DistKind, apply: Apply) -> DispersionDef {
    DispersionDef {
        target: target.into(),
        dist,
        apply,
        mean: None,
        sigma: None,
        three_sigma: None,
        lower: None,
        upper: None,
        mode: None,
        median: None,
        sigma_ln: None,
        values: vec![],
        weights: vec![],
        shared: false,
        group: None,
    }
}

/// Kolmogorov–Smirnov statistic of samples against a CDF.
fn ks(mut x: Vec<f64>, cdf: impl Fn(f64) -> f64) -> f64 {
    x.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = x.len() as f64;
    x.iter()
        .enumerate()
        .map(|(i, v)| {
            let f = cdf(*v);
            (f - i as f64 / n).abs().max(((i + 1) as f64 / n - f).abs())
        })
        .fold(0.0, f64::max)
}

const N: usize = 20_000;
/// KS critical value at α = 0.01 for N samples: 1.628/√N.
fn ks_crit() -> f64 {
    1.628 / (N as f64).sqrt()
}

fn draws_of(d: &Dist, seed: u64) -> Vec<f64> {
    use rand::RngExt;
    (1..=N as u64)
        .map(|i| {
            let mut r = sample_rng(seed, i);
            let u: f64 = r.random();
            d.quantile(u.max(f64::MIN_POSITIVE))
        })
        .collect()
}

#[test]
fn every_family_passes_kolmogorov_smirnov_at_alpha_001() {
    let fams = vec![
        (
            "normal σ",
            Dist::Normal {
                mean: 0.3,
                sigma: Some(0.02),
                three_sigma: None,
            },
        ),
        (
            "normal 3σ",
            Dist::Normal {
                mean: 0.0,
                sigma: None,
                three_sigma: Some(0.06),
            },
        ),
        (
            "truncated normal",
            Dist::TruncatedNormal {
                mean: 0.0,
                sigma: Some(1.0),
                three_sigma: None,
                lower: -1.5,
                upper: 2.0,
            },
        ),
        (
            "truncated far tail",
            Dist::TruncatedNormal {
                mean: 0.0,
                sigma: Some(1.0),
                three_sigma: None,
                lower: 2.0,
                upper: 3.0,
            },
        ),
        (
            "uniform",
            Dist::Uniform {
                lower: -0.1,
                upper: 0.25,
            },
        ),
        (
            "triangular",
            Dist::Triangular {
                lower: -1.0,
                mode: 0.2,
                upper: 2.0,
            },
        ),
        (
            "lognormal",
            Dist::Lognormal {
                median: 1.0,
                sigma_ln: 0.4,
            },
        ),
    ];
    for (name, d) in fams {
        let x = draws_of(&d, 7);
        let stat = ks(x.clone(), |v| d.cdf(v));
        println!(
            "{name:<20} KS D = {stat:.5} (critical {:.5}, N = {N}, α = 0.01)",
            ks_crit()
        );
        assert!(stat < ks_crit(), "{name}: D = {stat}");
        // Against an independent reference where one exists: Φ via the error function.
        if let Dist::Normal { mean, .. } = d {
            let s = 0.02; // both normal cases have σ = 0.02
            let stat2 = ks(x, |v| {
                0.5 * libm::erfc(-(v - mean) / (s * std::f64::consts::SQRT_2))
            });
            assert!(stat2 < ks_crit());
        }
    }
}

#[test]
fn truncation_is_exact_and_bounds_never_crossed() {
    let d = Dist::TruncatedNormal {
        mean: 0.0,
        sigma: None,
        three_sigma: Some(3.0),
        lower: -0.5,
        upper: 1.0,
    };
    let x = draws_of(&d, 11);
    assert!(x.iter().all(|v| (-0.5..=1.0).contains(v)));
    // The truncated law, not clamping: no mass piles up at the bounds.
    let at_bounds = x.iter().filter(|v| **v == -0.5 || **v == 1.0).count();
    assert_eq!(at_bounds, 0);
    // Density ratio between the ends follows φ(−0.5)/φ(1.0) = e^{(1 − 0.25)/2}.
    let lo = x.iter().filter(|v| **v < -0.4).count() as f64;
    let hi = x.iter().filter(|v| **v > 0.9).count() as f64;
    let expect = (norm_cdf(-0.4) - norm_cdf(-0.5)) / (norm_cdf(1.0) - norm_cdf(0.9));
    assert!(
        (lo / hi - expect).abs() / expect < 0.12,
        "{} vs {expect}",
        lo / hi
    );
}

#[test]
fn discrete_choice_frequencies_match_weights() {
    let d = Dist::Choice {
        values: vec![0.8, 1.0, 1.2],
        weights: vec![1.0, 2.0, 1.0],
    };
    let x = draws_of(&d, 3);
    for (v, p) in [(0.8, 0.25), (1.0, 0.5), (1.2, 0.25)] {
        let f = x.iter().filter(|y| **y == v).count() as f64 / N as f64;
        let sd = (p * (1.0 - p) / N as f64).sqrt();
        assert!((f - p).abs() < 4.0 * sd, "{v}: {f} vs {p}");
    }
}

#[test]
fn normal_quantile_is_accurate() {
    for p in [
        1e-12,
        1e-6,
        0.00135,
        0.02275,
        0.3,
        0.5,
        0.9,
        0.99865,
        1.0 - 1e-9,
    ] {
        let x = norm_quantile(p);
        assert!(
            (norm_cdf(x) - p).abs() <= 1e-14 * p.max(1e-300).min(1.0 - p).max(1e-16) + 1e-16,
            "p={p}"
        );
    }
    assert!((norm_quantile(0.99865) - 3.0).abs() < 1e-3);
}

#[test]
fn correlated_group_reproduces_its_correlation_matrix() {
    let v = greensite();
    let mut defs = Vec::new();
    for t in ["base.mass_kg", "slosh[fuel].freq_hz", "aero.cn_alpha"] {
        let mut d = def(t, DistKind::Normal, Apply::Relative);
        d.sigma = Some(0.05);
        d.group = Some("g".into());
        defs.push(d);
    }
    let rho = vec![
        vec![1.0, 0.6, -0.3],
        vec![0.6, 1.0, 0.2],
        vec![-0.3, 0.2, 1.0],
    ];
    let corr = vec![CorrelationDef {
        group: "g".into(),
        matrix: rho.clone(),
    }];
    let s = Sampler::new("study", &v, &defs, &corr, N as u64, 42, Scheme::Random).unwrap();
    let draws: Vec<Vec<f64>> = (1..=N as u64).map(|i| s.draws(i).unwrap()).collect();
    let mean = |k: usize| draws.iter().map(|d| d[k]).sum::<f64>() / N as f64;
    let m: Vec<f64> = (0..3).map(mean).collect();
    let cov = |a: usize, b: usize| {
        draws
            .iter()
            .map(|d| (d[a] - m[a]) * (d[b] - m[b]))
            .sum::<f64>()
            / (N as f64 - 1.0)
    };
    for a in 0..3 {
        for b in 0..3 {
            let r = cov(a, b) / (cov(a, a) * cov(b, b)).sqrt();
            // Standard error (1 − ρ²)/√N ≈ 0.007; allow 4×.
            assert!(
                (r - rho[a][b]).abs() < 0.03,
                "ρ[{a}][{b}] = {r} vs {}",
                rho[a][b]
            );
        }
        assert!((cov(a, a).sqrt() - 0.05).abs() < 0.002);
    }
}

#[test]
fn latin_hypercube_strata_hold_one_sample_each() {
    let v = greensite();
    let mut defs = Vec::new();
    for t in [
        "base.mass_kg",
        "modes[*].freq_hz",
        "effectors[engine].thrust_n",
    ] {
        let mut d = def(t, DistKind::Uniform, Apply::Relative);
        d.lower = Some(-0.1);
        d.upper = Some(0.1);
        defs.push(d);
    }
    // Sizes around the keyed permutation's power-of-4 domains (1, 4, 16, 64, … 4096).
    for n in [1u64, 2, 3, 4, 5, 17, 64, 65, 500, 4097] {
        let s = Sampler::new("study", &v, &defs, &[], n, 9, Scheme::LatinHypercube).unwrap();
        assert_eq!(s.dims.len(), 4);
        for k in 0..s.dims.len() {
            let mut seen = vec![false; n as usize];
            for i in 1..=n {
                let u = s.uniforms(i)[k];
                let stratum = (u * n as f64).floor() as usize;
                assert!(
                    !seen[stratum],
                    "N {n}, dimension {k}: stratum {stratum} twice"
                );
                seen[stratum] = true;
            }
            assert!(seen.iter().all(|x| *x));
        }
    }
}

#[test]
fn draws_depend_only_on_seed_and_sample_id() {
    let v = greensite();
    let mut d = def("modes[*].damping", DistKind::Lognormal, Apply::Scale);
    d.sigma_ln = Some(0.3);
    let s = Sampler::new("study", &v, &[d.clone()], &[], 100, 5, Scheme::Random).unwrap();
    let s2 = Sampler::new("study", &v, &[d.clone()], &[], 100, 5, Scheme::Random).unwrap();
    let forward: Vec<_> = (1..=100).map(|i| s.draws(i).unwrap()).collect();
    let backward: Vec<_> = (1..=100).rev().map(|i| s2.draws(i).unwrap()).collect();
    for (i, f) in forward.iter().enumerate() {
        assert_eq!(f, &backward[99 - i]);
    }
    let other = Sampler::new("study", &v, &[d], &[], 100, 6, Scheme::Random).unwrap();
    assert_ne!(other.draws(1), s.draws(1));
    assert!(s.draws(0).is_none(), "sample 0 is the nominal vehicle");
}

#[test]
fn targets_resolve_with_wildcards_sharing_and_conditions() {
    let v = greensite();
    let mk = |t: &str, shared: bool| {
        let mut d = def(t, DistKind::Normal, Apply::Relative);
        d.sigma = Some(0.1);
        d.shared = shared;
        d
    };
    let s = Sampler::new(
        "study",
        &v,
        &[mk("modes[*].freq_hz", false)],
        &[],
        10,
        1,
        Scheme::Random,
    )
    .unwrap();
    assert_eq!(
        s.columns(),
        vec!["modes[bend1_pitch].freq_hz", "modes[bend1_yaw].freq_hz"]
    );
    let s = Sampler::new(
        "study",
        &v,
        &[mk("modes[*].freq_hz", true)],
        &[],
        10,
        1,
        Scheme::Random,
    )
    .unwrap();
    assert_eq!(s.columns(), vec!["modes[*].freq_hz#draw"]);
    let s = Sampler::new(
        "study",
        &v,
        &[mk("aero.cn_alpha", false)],
        &[],
        10,
        1,
        Scheme::Random,
    )
    .unwrap();
    assert_eq!(s.columns(), vec!["conditions[*].aero.cn_alpha"]);
    // A mode-shape row at a gridpoint is one target: every entry scaled by one draw.
    let s = Sampler::new(
        "study",
        &v,
        &[mk("gridpoints[imu].psi[1]", false)],
        &[],
        10,
        1,
        Scheme::Random,
    )
    .unwrap();
    let a = s.apply(&v, "g", 3);
    let veh = a.vehicle.unwrap();
    let nominal = flexmc::model::vehicle::Vehicle::new(v.clone(), "g").unwrap();
    let ratio = veh.sensors[0].psi_y[(1, 0)] / nominal.sensors[0].psi_y[(1, 0)];
    assert!((ratio - (1.0 + s.draws(3).unwrap()[0])).abs() < 1e-12);
    assert_eq!(a.values, vec![s.draws(3).unwrap()[0]]);
    assert_eq!(s.columns(), vec!["gridpoints[imu].psi[1]#draw"]);
}

#[test]
fn applied_samples_recompute_derived_quantities_and_unphysical_ones_are_rejected() {
    let v = greensite();
    let mut d = def("base.cm_m[0]", DistKind::Normal, Apply::Additive);
    d.sigma = Some(0.05);
    let s = Sampler::new("study", &v, &[d], &[], 10, 3, Scheme::Random).unwrap();
    let nominal = flexmc::model::vehicle::Vehicle::new(v.clone(), "g").unwrap();
    let a = s.apply(&v, "g", 4);
    let veh = a.vehicle.unwrap();
    let dx = s.draws(4).unwrap()[0];
    // The integrated CM moves by m_v Δx / m_T.
    let expect = nominal.cm_struct.x + v.base.mass_kg * dx / nominal.m_total;
    assert!((veh.cm_struct.x - expect).abs() < 1e-12);
    assert!((a.values[0] - (v.base.cm_m[0] + dx)).abs() < 1e-12);
    // Sample 0 is the nominal vehicle, bit for bit.
    let a0 = s.apply(&v, "g", 0);
    assert_eq!(a0.values[0], v.base.cm_m[0]);
    // A negative mass is rejected with the validation reason, not clamped.
    let mut bad = def("slosh[fuel].mass_kg", DistKind::Uniform, Apply::Absolute);
    bad.lower = Some(-10.0);
    bad.upper = Some(-1.0);
    let s = Sampler::new("study", &v, &[bad], &[], 10, 3, Scheme::Random).unwrap();
    let r = s.apply(&v, "g", 1).vehicle.unwrap_err().to_string();
    assert!(
        r.contains("slosh[fuel].mass_kg") && r.contains("must be positive"),
        "{r}"
    );
}

#[test]
fn bad_dispersion_input_is_rejected_clearly() {
    let v = greensite();
    let err = |defs: Vec<DispersionDef>, corr: Vec<CorrelationDef>, n: u64| {
        Sampler::new("study.toml", &v, &defs, &corr, n, 1, Scheme::Random)
            .unwrap_err()
            .to_string()
    };
    let mut d = def("base.mass", DistKind::Normal, Apply::Relative);
    d.sigma = Some(0.01);
    let e = err(vec![d.clone()], vec![], 10);
    assert!(
        e.contains("dispersions[0].target") && e.contains("base.mass_kg"),
        "{e}"
    );
    let mut d2 = def("slosh[lox].freq_hz", DistKind::Normal, Apply::Relative);
    d2.sigma = Some(0.01);
    let e = err(vec![d2], vec![], 10);
    assert!(
        e.contains("no element named 'lox'") && e.contains("fuel"),
        "{e}"
    );
    let mut d3 = def("base.mass_kg", DistKind::Normal, Apply::Relative);
    d3.sigma = Some(-0.01);
    let e = err(vec![d3], vec![], 10);
    assert!(e.contains("sigma must be positive"), "{e}");
    let mut d4 = def("base.mass_kg", DistKind::Uniform, Apply::Relative);
    d4.lower = Some(0.1);
    d4.upper = Some(0.1);
    let e = err(vec![d4], vec![], 10);
    assert!(
        e.contains("lower bound") && e.contains("below upper"),
        "{e}"
    );
    let mut a = def("base.mass_kg", DistKind::Normal, Apply::Relative);
    a.sigma = Some(0.01);
    a.group = Some("g".into());
    let mut b = def("slosh[fuel].mass_kg", DistKind::Normal, Apply::Relative);
    b.sigma = Some(0.01);
    b.group = Some("g".into());
    let e = err(
        vec![a.clone(), b.clone()],
        vec![CorrelationDef {
            group: "g".into(),
            matrix: vec![vec![1.0, 1.2], vec![1.2, 1.0]],
        }],
        10,
    );
    assert!(
        e.contains("correlations[0].matrix") && e.contains("not positive definite"),
        "{e}"
    );
    let e = err(vec![d.clone()], vec![], 0);
    assert!(e.contains("samples") && e.contains("at least 1"), "{e}");
}

/// Two-sample KS statistic.
fn ks2(mut a: Vec<f64>, mut b: Vec<f64>) -> f64 {
    a.sort_by(|x, y| x.partial_cmp(y).unwrap());
    b.sort_by(|x, y| x.partial_cmp(y).unwrap());
    let (n, m) = (a.len(), b.len());
    let (mut i, mut j, mut d) = (0, 0, 0.0f64);
    while i < n && j < m {
        if a[i] <= b[j] {
            i += 1;
        } else {
            j += 1;
        }
        d = d.max((i as f64 / n as f64 - j as f64 / m as f64).abs());
    }
    d
}

/// The inverse-CDF draws against independent samplers (rand_distr's ziggurat normal,
/// its log-normal and triangular, and rejection sampling for the truncated normal):
/// two-sample KS at α = 0.01, critical 1.628 √(2/N).
#[test]
fn draws_agree_with_independent_samplers() {
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let crit = 1.628 * (2.0 / N as f64).sqrt();
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(99);
    let normal = rand_distr::Normal::new(0.3, 0.02).unwrap();
    let reference: Vec<f64> = (0..N).map(|_| normal.sample(&mut rng)).collect();
    let ours = draws_of(
        &Dist::Normal {
            mean: 0.3,
            sigma: Some(0.02),
            three_sigma: None,
        },
        21,
    );
    let d = ks2(ours, reference);
    println!("normal vs ziggurat: D = {d:.5} (critical {crit:.5})");
    assert!(d < crit);
    let ln = rand_distr::LogNormal::new(0.0, 0.4).unwrap();
    let reference: Vec<f64> = (0..N).map(|_| ln.sample(&mut rng)).collect();
    let d = ks2(
        draws_of(
            &Dist::Lognormal {
                median: 1.0,
                sigma_ln: 0.4,
            },
            22,
        ),
        reference,
    );
    assert!(d < crit, "lognormal {d}");
    let tri = rand_distr::Triangular::new(-1.0, 2.0, 0.2).unwrap();
    let reference: Vec<f64> = (0..N).map(|_| tri.sample(&mut rng)).collect();
    let d = ks2(
        draws_of(
            &Dist::Triangular {
                lower: -1.0,
                mode: 0.2,
                upper: 2.0,
            },
            23,
        ),
        reference,
    );
    assert!(d < crit, "triangular {d}");
    let std = rand_distr::StandardNormal;
    let mut reference = Vec::new();
    while reference.len() < N {
        let z: f64 = std.sample(&mut rng);
        if (-1.5..=2.0).contains(&z) {
            reference.push(z);
        }
    }
    let d = ks2(
        draws_of(
            &Dist::TruncatedNormal {
                mean: 0.0,
                sigma: Some(1.0),
                three_sigma: None,
                lower: -1.5,
                upper: 2.0,
            },
            24,
        ),
        reference,
    );
    println!("truncated normal vs rejection sampling: D = {d:.5}");
    assert!(d < crit);
    // Closed-form CDF values: triangular at its mode (c − a)/(b − a), Φ(1) = 0.841344746.
    assert!(
        (Dist::Triangular {
            lower: -1.0,
            mode: 0.2,
            upper: 2.0
        }
        .cdf(0.2)
            - 0.4)
            .abs()
            < 1e-15
    );
    assert!((norm_cdf(1.0) - 0.841_344_746_068_542_9).abs() < 1e-15);
}

/// The truncated normal's quantile is exact to 1e-12 relative however far in
/// the tail, against mpmath at 60 digits (tests/reference/truncated_normal_mpmath.json,
/// written by tests/python/truncnorm_reference.py and re-checked against mpmath by
/// tests/python/test_truncnorm_reference.py) — bounds out to 40σ, where Φ underflows
/// (the CDF-difference form returned the bound for every draw, or NaN). The CDF is its
/// inverse there too, and σ = 0.01 on [0.40, 0.41] (the case) draws inside.
#[test]
fn truncated_normal_matches_mpmath_to_1e12_out_to_40_sigma() {
    let text = std::fs::read_to_string("tests/reference/truncated_normal_mpmath.json").unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut worst: f64 = 0.0;
    for c in v["cases"].as_array().unwrap() {
        let (lo, hi, u) = (
            c["lower"].as_f64().unwrap(),
            c["upper"].as_f64().unwrap(),
            c["u"].as_f64().unwrap(),
        );
        let want: f64 = c["z"].as_str().unwrap().parse().unwrap();
        let d = Dist::TruncatedNormal {
            mean: 0.0,
            sigma: Some(1.0),
            three_sigma: None,
            lower: lo,
            upper: hi,
        };
        let z = d.quantile(u);
        let rel = (z - want).abs() / want.abs().max(1.0);
        worst = worst.max(rel);
        assert!(
            rel <= 1e-12,
            "[{lo}, {hi}] u = {u}: {z} vs mpmath {want} ({rel:.2e})"
        );
        // The CDF inverts the quantile to 1e-12 absolute (in log space the
        // difference ln Q(z) − ln Q(a) carries ~1e-15 of rounding).
        let back = d.cdf(z);
        assert!(
            (back - u).abs() <= 1e-12,
            "[{lo}, {hi}] cdf(quantile({u})) = {back}"
        );
    }
    println!("truncated normal vs mpmath: worst relative error {worst:.2e}");
    // σ = 0.01 on [0.40, 0.41] about 0: every draw strictly inside, spread across.
    let d = Dist::TruncatedNormal {
        mean: 0.0,
        sigma: Some(0.01),
        three_sigma: None,
        lower: 0.40,
        upper: 0.41,
    };
    let draws: Vec<f64> = (1..100).map(|k| d.quantile(k as f64 / 100.0)).collect();
    assert!(draws
        .iter()
        .all(|x| x.is_finite() && *x > 0.40 && *x < 0.41));
    assert!(draws.windows(2).all(|w| w[1] > w[0]), "strictly increasing");
}
