//! The f06 and punch readers against what a solver writes between and after the modal
//! tables (tests/common/solver_blocks.rs, in both NASTRAN vendors' layouts): every
//! block at every place a solver can put one leaves the imported modes identical, bit
//! for bit, to the clean file's; so do 1,000 seeded random insertions of several
//! blocks. Fatal messages and complex output are refused naming the line; subcases and
//! superelements are told apart.

use flexmc::schema::nastran::{parse_f06, parse_punch, FemModes};
use rand::{RngExt, SeedableRng};

mod common;
use common::fem::{self, Mode, Vendor};
use common::solver_blocks::{F06_BLOCKS, PUNCH_BLOCKS};

/// Eight modes (two rigid, one slightly negative) at five grids, values with every
/// printed digit significant.
fn modes() -> Vec<Mode> {
    (1..=8u32)
        .map(|k| Mode {
            lambda: if k <= 2 {
                [-2.5e-7, 1.5e-6][k as usize - 1]
            } else {
                (std::f64::consts::TAU * 1.37 * k as f64).powi(2)
            },
            id: k,
            gen_mass: 1.0 + 0.1 * k as f64,
            grids: [11u64, 12, 105, 2001, 2002]
                .iter()
                .map(|&g| {
                    let v: [f64; 6] = std::array::from_fn(|c| {
                        (k as f64 * 1.3 + g as f64 * 0.17 + c as f64).sin()
                            * 10f64.powi(c as i32 % 3 - 1)
                    });
                    (g, v)
                })
                .collect(),
        })
        .collect()
}

/// The modes as read, without the title (a block before the first page may carry its
/// own).
fn read(m: FemModes) -> (Vec<flexmc::schema::nastran::FemMode>, usize) {
    (m.modes, m.scalar_points_skipped)
}

/// Lines of an f06 where a solver may print another block: before a page header, after
/// a page header's lines (before the page's first table), and at the end.
fn f06_places(text: &str) -> Vec<usize> {
    let lines: Vec<&str> = text.lines().collect();
    let mut at = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        if l.starts_with('1') {
            at.push(i);
            at.push(i + 3);
        }
    }
    at.push(lines.len());
    at
}

/// Records of a punch file before which a solver may punch another block: every
/// `$TITLE` and the end.
fn punch_places(text: &str) -> Vec<usize> {
    let lines: Vec<&str> = text.lines().collect();
    let mut at: Vec<usize> = (0..lines.len())
        .filter(|&i| lines[i].starts_with("$TITLE"))
        .collect();
    at.push(lines.len());
    at
}

fn insert(text: &str, at: &[(usize, &str)]) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = String::new();
    for i in 0..=lines.len() {
        for (p, b) in at {
            if *p == i {
                out.push_str(b);
            }
        }
        if i < lines.len() {
            out.push_str(lines[i]);
            out.push('\n');
        }
    }
    out
}

fn clean_files() -> Vec<(String, String)> {
    let m = modes();
    vec![
        ("plain.f06".into(), fem::f06("MODES OF THE STACK", &m, 3)),
        (
            "msc.f06".into(),
            fem::f06_as(Vendor::Msc, "MODES OF THE STACK", &m, 2, 1, None),
        ),
        (
            "simcenter.f06".into(),
            fem::f06_as(Vendor::Simcenter, "MODES OF THE STACK", &m, 4, 1, None),
        ),
        (
            "modes.pch".into(),
            fem::punch_per_mode("MODES OF THE STACK", &m, 1),
        ),
    ]
}

fn parse(name: &str, text: &str) -> FemModes {
    if name.ends_with(".pch") {
        parse_punch(text, name).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"))
    } else {
        parse_f06(text, name).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"))
    }
}

#[test]
fn clean_files_of_both_vendors_read_the_written_modes_to_print_precision() {
    for (name, text) in clean_files() {
        let got = parse(&name, &text);
        assert_eq!(got.modes.len(), 8, "{name}");
        for (m, w) in got.modes.iter().zip(modes()) {
            assert_eq!(m.mode, w.id);
            assert_eq!(m.subcase, 1, "{name}");
            assert!(
                (m.eigenvalue - w.lambda).abs() <= 1e-6 * w.lambda.abs(),
                "{name}"
            );
            if name.ends_with(".f06") {
                assert_eq!(m.gen_mass, Some((w.gen_mass * 1e6).round() / 1e6), "{name}");
            }
            for (g, v) in &w.grids {
                for c in 0..6 {
                    let d = (m.grids[g][c] - v[c]).abs();
                    assert!(
                        d <= 5e-7 * v[c].abs() + 1e-300,
                        "{name} mode {} grid {g}",
                        m.mode
                    );
                }
            }
        }
    }
}

#[test]
fn every_block_at_every_place_leaves_the_modes_identical() {
    for (name, text) in clean_files() {
        let want = read(parse(&name, &text));
        let (blocks, places) = if name.ends_with(".pch") {
            (PUNCH_BLOCKS, punch_places(&text))
        } else {
            (F06_BLOCKS, f06_places(&text))
        };
        for (what, b) in blocks {
            for &p in &places {
                let t = insert(&text, &[(p, b)]);
                assert_eq!(
                    read(parse(&name, &t)),
                    want,
                    "{name}: {what} before line {p}"
                );
            }
        }
    }
}

#[test]
fn a_thousand_random_insertions_never_change_the_modes() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x0F06_2026);
    let files = clean_files();
    for trial in 0..1000 {
        let (name, text) = &files[trial % files.len()];
        let want = read(parse(name, text));
        let (blocks, places) = if name.ends_with(".pch") {
            (PUNCH_BLOCKS, punch_places(text))
        } else {
            (F06_BLOCKS, f06_places(text))
        };
        let n = rng.random_range(1..=5);
        let at: Vec<(usize, &str)> = (0..n)
            .map(|_| {
                let p = places[rng.random_range(0..places.len())];
                (p, blocks[rng.random_range(0..blocks.len())].1)
            })
            .collect();
        let t = insert(text, &at);
        assert_eq!(read(parse(name, &t)), want, "trial {trial}, {name}");
    }
}

/// The eigenvector title on a line of its own, before its `EIGENVALUE =` and
/// `CYCLES =` lines: the same modes.
#[test]
fn eigenvector_titles_in_either_form_read_alike() {
    let text = fem::f06_as(
        Vendor::Simcenter,
        "MODES OF THE STACK",
        &modes(),
        3,
        1,
        None,
    );
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if lines[i].trim_start().starts_with("EIGENVALUE =") {
            let (ev, cy) = (lines[i], lines[i + 1]);
            let at = cy.find("R E A L").unwrap();
            out.push(format!("{:>45}{}", "", &cy[at..]));
            out.push(ev.to_string());
            out.push(cy[..at].trim_end().to_string());
            i += 2;
        } else {
            out.push(lines[i].to_string());
            i += 1;
        }
    }
    let swapped = out.join("\n") + "\n";
    assert_ne!(swapped, text);
    assert_eq!(
        read(parse("swapped.f06", &swapped)),
        read(parse("simcenter.f06", &text))
    );
}

#[test]
fn a_fatal_message_anywhere_and_complex_output_are_refused_naming_the_line() {
    let text = fem::f06_as(Vendor::Msc, "MODES OF THE STACK", &modes(), 3, 1, None);
    let places = f06_places(&text);
    for &p in &[places[0], places[places.len() / 2], *places.last().unwrap()] {
        let fatal = " *** USER FATAL MESSAGE 9050 (SEKRRS)\n     RUN TERMINATED DUE TO EXCESSIVE PIVOT RATIOS IN MATRIX KLL.\n";
        let t = insert(&text, &[(p, fatal)]);
        let e = parse_f06(&t, "fatal.f06").unwrap_err();
        assert_eq!(e.line, p + 1, "{e}");
        assert!(e.to_string().contains("USER FATAL MESSAGE 9050"), "{e}");
    }
    let complex = "                                        C O M P L E X   E I G E N V A L U E   S U M M A R Y\n";
    let t = insert(&text, &[(places[1], complex)]);
    let e = parse_f06(&t, "complex.f06").unwrap_err();
    assert_eq!(e.line, places[1] + 1);
    assert!(e.to_string().contains("complex eigenvalue output"), "{e}");
    let pch = fem::punch_per_mode("MODES OF THE STACK", &modes(), 1).replacen(
        "$REAL OUTPUT",
        "$REAL-IMAGINARY OUTPUT",
        1,
    );
    let e = parse_punch(&pch, "complex.pch").unwrap_err();
    assert_eq!(e.line, 5, "{e}");
}

/// Two subcases and two superelements in one file: every mode carries its labels (the
/// vehicle import then asks which one, tests/modal.rs).
#[test]
fn subcases_and_superelements_are_told_apart() {
    let m = modes();
    let two = format!(
        "{}{}",
        fem::f06_as(Vendor::Msc, "T", &m, 3, 1, None),
        fem::f06_as(Vendor::Msc, "T", &m[..4], 3, 2, None)
    );
    let got = parse_f06(&two, "two.f06").unwrap();
    assert_eq!(got.modes.len(), 12);
    assert!(got.modes[..8].iter().all(|x| x.subcase == 1));
    assert!(got.modes[8..]
        .iter()
        .all(|x| x.subcase == 2 && x.gen_mass.is_some()));
    let se = format!(
        "{}{}",
        fem::f06_as(Vendor::Simcenter, "T", &m, 3, 1, Some(10)),
        fem::f06_as(Vendor::Simcenter, "T", &m[2..], 3, 1, None)
    );
    let got = parse_f06(&se, "se.f06").unwrap();
    assert_eq!(got.modes.len(), 14);
    assert!(got.modes[..8]
        .iter()
        .all(|x| x.superelement == 10 && x.gen_mass.is_some()));
    assert!(got.modes[8..]
        .iter()
        .all(|x| x.superelement == 0 && x.gen_mass.is_some()));
    // The same mode twice in one subcase and superelement is refused.
    let dup = format!(
        "{}{}",
        fem::f06_as(Vendor::Msc, "T", &m, 3, 1, None),
        fem::f06_as(Vendor::Msc, "T", &m[..1], 3, 1, None)
    );
    let e = parse_f06(&dup, "dup.f06").unwrap_err();
    assert!(e.to_string().contains("appears twice"), "{e}");
}

/// Point masses with products of inertia, about a basic origin and about a grid: the
/// generator block read at every place of both vendors' f06 gives the directly summed
/// mass, CG and inertia (print precision), and leaves the modes unchanged.
#[test]
fn grid_point_weight_generator_gives_the_summed_mass_properties_anywhere_in_the_file() {
    let masses = [
        (0.30, [-10.0, 0.5, 0.0]),
        (0.25, [-60.0, 2.0, -1.0]),
        (0.20, [-100.0, 0.0, 3.0]),
        (0.10, [-30.0, -4.0, -1.5]),
    ];
    for (reference, ref_pos, wtmass) in [(0u64, [0.0; 3], 1.0), (12, [-40.0, 1.0, 0.5], 0.00259)] {
        let (block, want) = fem::gpwg(reference, ref_pos, &masses, wtmass);
        for (name, text) in clean_files().into_iter().filter(|f| f.0.ends_with(".f06")) {
            let modes = read(parse(&name, &text));
            for p in f06_places(&text) {
                let t = insert(&text, &[(p, &block)]);
                let got = parse_f06(&t, &name).unwrap();
                assert_eq!(read(got.clone()), modes, "{name}: GPWG before line {p}");
                let g = got.gpwg.expect("the block is read");
                assert_eq!(g.reference_point, reference);
                let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= 2e-6 * scale;
                assert!(
                    close(g.mass * wtmass, want.mass, want.mass),
                    "{name}: mass {}",
                    g.mass
                );
                for k in 0..3 {
                    assert!(
                        close(g.cg_from_reference[k], want.cg[k], 100.0),
                        "{name}: cg {:?} vs {:?}",
                        g.cg_from_reference,
                        want.cg
                    );
                }
                let big = want
                    .inertia_cg
                    .iter()
                    .flatten()
                    .fold(0.0_f64, |a, x| a.max(x.abs()));
                for a in 0..3 {
                    for b in 0..3 {
                        assert!(
                            close(
                                g.inertia_cg[a][b] * wtmass,
                                want.inertia_cg[a][b],
                                50.0 * big
                            ),
                            "{name}: J {:?} vs {:?}",
                            g.inertia_cg,
                            want.inertia_cg
                        );
                    }
                }
            }
        }
    }
    // Not vacuous: the products of inertia are there, and a garbled I(S) is refused.
    let (block, want) = fem::gpwg(0, [0.0; 3], &masses, 1.0);
    assert!(want.inertia_cg[0][1].abs() > 1.0 && want.inertia_cg[0][2].abs() > 1.0);
    let lines: Vec<&str> = block.lines().collect();
    let is = lines.iter().position(|l| l.trim() == "I(S)").unwrap();
    let garbled = block.replace(lines[is + 1], &lines[is + 1].replacen("E+0", "E+1", 1));
    let text = clean_files()[1].1.clone() + &garbled;
    let e = parse_f06(&text, "garbled.f06").unwrap_err();
    assert!(e.to_string().contains("I(S)"), "{e}");
}
