//! `scheme = "sobol"`: the Sobol' digits against the published first points, the net
//! property of the scrambled points (which Owen scrambling keeps), replicates, random
//! access, and the error of a mean against plain random sampling.

use flexmc::schema::dispersion::Scheme;
use flexmc::study::dispersion::Sampler;
use flexmc::study::sobol::SobolPoints;

/// Natural-order points 0..8 of the first two dimensions are the set of the classic
/// first eight Sobol' points (0,0) (½,½) (¾,¼) (¼,¾) (⅜,⅜) (⅞,⅞) (⅝,⅛) (⅛,⅝).
#[test]
fn the_first_sobol_points_are_the_published_ones() {
    let p = SobolPoints::new(2, 0).unwrap();
    let mut got: Vec<(f64, f64)> = (0..8)
        .map(|n| {
            let f = |j| p.digits(n, j) as f64 / 4_294_967_296.0;
            (f(0), f(1))
        })
        .collect();
    let mut want = vec![
        (0.0, 0.0),
        (0.5, 0.5),
        (0.75, 0.25),
        (0.25, 0.75),
        (0.375, 0.375),
        (0.875, 0.875),
        (0.625, 0.125),
        (0.125, 0.625),
    ];
    got.sort_by(|a, b| a.partial_cmp(b).unwrap());
    want.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(got, want);
}

/// A sampler of the Greensite study's 13 dispersed parameters with `scheme`.
fn sampler(n: u64, seed: u64, scheme: Scheme) -> Sampler {
    let st = flexmc::Study::load(std::path::Path::new("dispersions/greensite-maxq.toml")).unwrap();
    let d = st.definition();
    Sampler::new(
        "study",
        &st.vehicles[0].nominal,
        &d.dispersions,
        &d.correlations,
        n,
        seed,
        scheme,
    )
    .unwrap()
}

/// 1024 scrambled points: in every dimension exactly one in each of the 1024 equal
/// intervals, and in the first two dimensions exactly one in every elementary box of
/// volume 1/1024 (a (0, 10, 2)-net) — Owen scrambling keeps both.
#[test]
fn scrambled_points_keep_the_net_property() {
    let s = sampler(1024, 7, Scheme::Sobol);
    let u: Vec<Vec<f64>> = (1..=1024).map(|i| s.uniforms(i)).collect();
    for k in 0..13 {
        let mut seen = vec![0u32; 1024];
        for p in &u {
            assert!(p[k] > 0.0 && p[k] < 1.0);
            seen[(p[k] * 1024.0) as usize] += 1;
        }
        assert!(seen.iter().all(|&c| c == 1), "dimension {k}");
    }
    for a in 0..=10 {
        let (nx, ny) = (1usize << a, 1usize << (10 - a));
        let mut seen = vec![0u32; 1024];
        for p in &u {
            let (i, j) = ((p[0] * nx as f64) as usize, (p[1] * ny as f64) as usize);
            seen[i * ny + j] += 1;
        }
        assert!(seen.iter().all(|&c| c == 1), "boxes 2^-{a} x 2^-{}", 10 - a);
    }
}

/// With 4 replicates of 256 points, each replicate (ids ≡ r mod 4) is itself
/// stratified in every dimension, the replicates are different scrambles, and a
/// sample's uniforms do not depend on N (random access: the same on any shard).
#[test]
fn replicates_are_independent_nets_and_a_sample_does_not_depend_on_n() {
    let s = sampler(1024, 3, Scheme::Sobol)
        .with_replicates("study", 4)
        .unwrap();
    for r in 0..4u64 {
        for k in 0..4 {
            let mut seen = vec![0u32; 256];
            for i in (r + 1..=1024).step_by(4) {
                seen[(s.uniforms(i)[k] * 256.0) as usize] += 1;
            }
            assert!(seen.iter().all(|&c| c == 1), "replicate {r} dimension {k}");
        }
    }
    assert_ne!(s.uniforms(1), s.uniforms(2));
    let bigger = sampler(50_000, 3, Scheme::Sobol)
        .with_replicates("study", 4)
        .unwrap();
    for i in [1, 77, 1024] {
        assert_eq!(s.uniforms(i), bigger.uniforms(i));
    }
    let e = sampler(10, 3, Scheme::Random)
        .with_replicates("study", 4)
        .unwrap_err()
        .to_string();
    assert!(e.contains("replicates") && e.contains("sobol"), "{e}");
}

/// The mean of f(u) = Σ u_k² over 5 dimensions (exactly 5/3) from 4096 Sobol' points
/// is far closer than random sampling's standard error σ_f/√N (σ_f² = 5·4/45), and
/// the spread of 16 replicate means bounds the actual error.
#[test]
fn sobol_means_converge_faster_than_random_sampling() {
    let n = 4096u64;
    let s = sampler(n, 11, Scheme::Sobol)
        .with_replicates("study", 16)
        .unwrap();
    let f = |u: &[f64]| u[..5].iter().map(|x| x * x).sum::<f64>();
    let mut rep = vec![(0.0, 0u32); 16];
    let mut total = 0.0;
    for i in 1..=n {
        let y = f(&s.uniforms(i));
        total += y;
        let r = ((i - 1) % 16) as usize;
        rep[r].0 += y;
        rep[r].1 += 1;
    }
    let mean = total / n as f64;
    let err = (mean - 5.0 / 3.0).abs();
    let random_se = (5.0 * 4.0 / 45.0 / n as f64).sqrt();
    let means: Vec<f64> = rep.iter().map(|(s, c)| s / *c as f64).collect();
    let m = means.iter().sum::<f64>() / 16.0;
    let se = (means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 15.0 / 16.0).sqrt();
    println!("error {err:.3e}, replicate SE {se:.3e}, random SE {random_se:.3e}");
    assert!(
        err < 0.05 * random_se,
        "error {err} vs random SE {random_se}"
    );
    assert!(
        se < 0.2 * random_se,
        "replicate SE {se} vs random SE {random_se}"
    );
    assert!(err < 4.0 * se, "error {err} vs replicate SE {se}");
}

/// The replicate standard error: replicate means 1 and 3 (ids 1, 3 and 2, 4 of two
/// replicates) have s = √2, so s/√2 = 1; one replicate, or the nominal alone, gives none.
#[test]
fn the_replicate_standard_error_is_the_spread_of_the_replicate_means() {
    use flexmc::stats::replicate_standard_error as se;
    let v = [(0, 100.0), (1, 1.0), (2, 3.0), (3, 1.0), (4, 3.0)];
    assert!((se(&v, 2).unwrap() - 1.0).abs() < 1e-15);
    assert_eq!(se(&v, 1), None);
    assert_eq!(se(&[(0, 1.0)], 4), None);
}
