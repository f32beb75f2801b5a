//! `scheme = "saltelli"`: the design's block structure (A, B, and A with one
//! dimension from B, per base row), its refusals, and its Sobol' indices on the
//! Greensite study against the given-data indices of an independent random study.

use flexmc::schema::dispersion::Scheme;
use flexmc::study::dispersion::Sampler;
use std::process::Command;

/// The Greensite study's 13 dispersions without their correlation group.
fn independent() -> (
    flexmc::Study,
    Vec<flexmc::schema::dispersion::DispersionDef>,
) {
    let st = flexmc::Study::load(std::path::Path::new("dispersions/greensite-maxq.toml")).unwrap();
    let mut defs = st.definition().dispersions.clone();
    for d in &mut defs {
        d.group = None;
    }
    (st, defs)
}

#[test]
fn a_saltelli_block_is_a_b_and_a_with_each_dimension_from_b() {
    let (st, defs) = independent();
    let d = 13;
    let s = Sampler::new(
        "study",
        &st.vehicles[0].nominal,
        &defs,
        &[],
        15 * 40,
        3,
        Scheme::Saltelli,
    )
    .unwrap();
    for row in [0u64, 7, 39] {
        let id = |k: u64| row * (d + 2) + k + 1;
        let (a, b) = (s.uniforms(id(0)), s.uniforms(id(1)));
        assert!(
            a.iter().zip(&b).all(|(x, y)| x != y),
            "A and B are independent draws"
        );
        for j in 0..d as usize {
            let ab = s.uniforms(id(2 + j as u64));
            for k in 0..d as usize {
                assert_eq!(
                    ab[k],
                    if k == j { b[k] } else { a[k] },
                    "row {row}, A_B^{j}, dimension {k}"
                );
            }
            assert_eq!(s.saltelli_place(id(2 + j as u64)), Some((row, 2 + j)));
        }
    }
    // A sample does not depend on the design's size (shards and resumed runs agree).
    let big = Sampler::new(
        "study",
        &st.vehicles[0].nominal,
        &defs,
        &[],
        15 * 400,
        3,
        Scheme::Saltelli,
    )
    .unwrap();
    assert_eq!(big.uniforms(100), s.uniforms(100));
}

#[test]
fn saltelli_refuses_a_sample_count_off_its_blocks_and_correlated_dispersions() {
    let (st, defs) = independent();
    let e = Sampler::new(
        "s.toml",
        &st.vehicles[0].nominal,
        &defs,
        &[],
        1000,
        3,
        Scheme::Saltelli,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("s.toml")
            && e.contains("samples")
            && e.contains("d + 2 = 15")
            && e.contains("take 990 or 1005"),
        "{e}"
    );
    let d = st.definition();
    let e = Sampler::new(
        "s.toml",
        &st.vehicles[0].nominal,
        &d.dispersions,
        &d.correlations,
        1005,
        3,
        Scheme::Saltelli,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("correlations") && e.contains("independent dispersions"),
        "{e}"
    );
}

/// The Greensite study without correlations, as `scheme` with `samples`, written to `dir`.
fn study(dir: &std::path::Path, scheme: &str, samples: u64, seed: u64) -> std::path::PathBuf {
    let text = std::fs::read_to_string("dispersions/greensite-maxq.toml").unwrap();
    let vehicle = std::fs::canonicalize("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let mut out = String::new();
    let mut skip = false;
    for line in text.lines() {
        if line.starts_with("[[correlations]]") {
            skip = true;
            continue;
        }
        if skip && line.starts_with('[') {
            skip = false;
        }
        if skip || line.starts_with("group") {
            continue;
        }
        let line = match line.split(" = ").next() {
            Some("samples") => format!("samples = {samples}"),
            Some("seed") => format!("seed = {seed}"),
            Some("scheme") => format!("scheme = \"{scheme}\""),
            Some("vehicle") => format!("vehicle = {:?}", vehicle.display().to_string()),
            _ => line.to_string(),
        };
        out.push_str(&line);
        out.push('\n');
    }
    let p = dir.join(format!("{scheme}.toml"));
    std::fs::write(&p, out).unwrap();
    p
}

fn flexmc(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

/// `parameter S [lo, hi]` entries of the summary line of `pitch / pm_deg`.
fn line_of<'a>(summary: &'a str, key: &str) -> &'a str {
    summary
        .lines()
        .find(|l| l.contains(key))
        .unwrap_or_else(|| panic!("no '{key}' in\n{summary}"))
}

/// (name, value, lo, hi) after `name S` (Saltelli) or `name` (given data).
fn estimate(line: &str, name: &str, tag: &str) -> (f64, f64, f64) {
    let at = line
        .find(&format!("{name} {tag}"))
        .unwrap_or_else(|| panic!("{name} not in {line}"))
        + name.len()
        + 1
        + tag.len();
    let rest = &line[at..];
    let nums: Vec<f64> = rest
        .split([' ', '[', ']', ','])
        .filter(|s| !s.is_empty())
        .take(3)
        .map(|s| s.parse().unwrap())
        .collect();
    (nums[0], nums[1], nums[2])
}

#[test]
fn saltelli_indices_of_greensite_agree_with_the_given_data_indices_of_an_independent_random_study()
{
    let dir = std::env::temp_dir().join(format!("flexmc-saltelli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = study(&dir, "saltelli", 15 * 300, 11);
    let r = study(&dir, "random", 4000, 12);
    let (ds, dr) = (dir.join("ds"), dir.join("dr"));
    flexmc(&["run", s.to_str().unwrap(), "--out", ds.to_str().unwrap()]);
    flexmc(&["run", r.to_str().unwrap(), "--out", dr.to_str().unwrap()]);
    let sal = flexmc(&[
        "summary",
        ds.to_str().unwrap(),
        "--metrics",
        "pm_deg",
        "--top",
        "13",
    ]);
    let giv = flexmc(&[
        "summary",
        dr.to_str().unwrap(),
        "--metrics",
        "pm_deg",
        "--top",
        "13",
    ]);
    assert!(
        sal.contains("Sobol' indices of the Saltelli design"),
        "{sal}"
    );
    let (ls, lg) = (
        line_of(&sal, "pitch / pm_deg"),
        line_of(&giv, "pitch / pm_deg"),
    );
    // The four parameters that carry the phase margin: the two estimates, from
    // different samples and estimators, agree within their combined 90 % intervals,
    // and the total index is not below the first-order one's interval (the margin is
    // nearly additive in them: S ≈ ST).
    for name in [
        "conditions[*].aero.cp_m[0]",
        "base.inertia_kg_m2[1][1]",
        "conditions[*].aero.cn_alpha",
        "effectors[engine].thrust_n",
    ] {
        let (s1, lo, hi) = estimate(ls, name, "S ");
        let (g, glo, ghi) = estimate(lg, name, "");
        let (st, _, _) = estimate(
            &ls[ls.find(name).unwrap()..],
            name,
            &format!("S {s1:.3} [{lo:.3}, {hi:.3}] ST "),
        );
        let gap = (s1 - g).abs();
        assert!(
            gap <= (hi - lo) / 2.0 + (ghi - glo) / 2.0,
            "{name}: Saltelli {s1} [{lo}, {hi}], given data {g} [{glo}, {ghi}]"
        );
        assert!(st >= lo, "{name}: ST {st} below S {s1} [{lo}, {hi}]");
        assert!(s1 > 0.03, "{name} carries the margin: S = {s1}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
