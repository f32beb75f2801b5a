//! The OP2 reader against an independent writer (tests/common/op2.rs, from the
//! documented record layout): both byte orders and word sizes, other data blocks
//! (tables and a matrix) before, between and after the modal ones, records split into
//! segments; and its refusals, each naming the record: a truncated file at any cut,
//! foreign eigenvector tables (statics, complex), a file that is not OP2.

use flexmc::schema::nastran::read_op2;

mod common;
use common::fem::Mode;
use common::op2::{self, Op2};

fn modes() -> Vec<Mode> {
    (1..=5u32)
        .map(|k| Mode {
            lambda: if k == 1 {
                -3.0e-6
            } else {
                (std::f64::consts::TAU * 2.1 * k as f64).powi(2)
            },
            id: k,
            gen_mass: 0.5 + k as f64,
            grids: [11u64, 12, 305]
                .iter()
                .map(|&g| {
                    (
                        g,
                        std::array::from_fn(|c| {
                            ((k * 7 + g as u32) as f64 * 0.37 + c as f64).cos()
                        }),
                    )
                })
                .collect(),
        })
        .collect()
}

#[test]
fn both_byte_orders_and_word_sizes_read_the_written_modes() {
    for (big, w) in [(false, 4), (true, 4), (false, 8), (true, 8)] {
        let got = read_op2(&op2::file(&modes(), big, w), "x.op2")
            .unwrap_or_else(|e| panic!("{big} {w}: {e}"));
        assert_eq!(got.modes.len(), 5);
        // f32 words keep 7 digits; f64 words are exact.
        let tol = if w == 4 { 1e-7 } else { 0.0 };
        for (m, want) in got.modes.iter().zip(modes()) {
            assert_eq!((m.mode, m.subcase), (want.id, 1));
            assert!(
                (m.eigenvalue - want.lambda).abs() <= tol * want.lambda.abs(),
                "{big} {w}"
            );
            assert!((m.gen_mass.unwrap() - want.gen_mass).abs() <= tol * want.gen_mass);
            for (g, v) in &want.grids {
                for c in 0..6 {
                    assert!(
                        (m.grids[g][c] - v[c]).abs() <= tol * v[c].abs().max(1.0),
                        "{big} {w} grid {g}"
                    );
                }
            }
        }
        assert_eq!(got.scalar_points_skipped, 5);
    }
}

#[test]
fn a_truncated_file_is_refused_at_every_cut_naming_the_record() {
    let full = op2::file(&modes(), false, 4);
    let mut cuts = 0;
    for cut in (1..full.len()).step_by(97) {
        let e = read_op2(&full[..cut], "cut.op2").unwrap_err();
        let t = e.to_string();
        assert!(
            t.contains("cut.op2") && t.contains("record"),
            "cut {cut}: {t}"
        );
        cuts += 1;
    }
    assert!(cuts > 20);
    // Cut exactly at a block boundary after the eigenvectors: still complete.
    let mut o = Op2::new(false, 4);
    o.header("XXXXXXXX");
    let u = o.oug(&modes(), 1);
    o.table("OUGV1", &u, 1000);
    assert_eq!(read_op2(&o.out, "no-end.op2").unwrap().modes.len(), 5);
}

#[test]
fn foreign_eigenvector_tables_and_non_op2_files_are_refused_naming_the_record() {
    let write = |acode: i64, format: i64| {
        let mut o = Op2::new(true, 4);
        o.header("XXXXXXXX");
        let mut recs = o.oug(&modes(), 1);
        recs[2] = o.ident((acode, 7), (1, 2, 100.0), (format, 8));
        o.table("OUGV1", &recs, 1000);
        o.end();
        o.out
    };
    let e = read_op2(&write(11, 1), "statics.op2").unwrap_err();
    assert!(
        e.to_string()
            .contains("approach code 1 is not real eigenvalues"),
        "{e}"
    );
    assert!(
        e.line > 10 && e.to_string().contains(&format!("record {}", e.line)),
        "{e}"
    );
    let e = read_op2(&write(21, 2), "complex.op2").unwrap_err();
    assert!(e.to_string().contains("format code 2"), "{e}");
    let e = read_op2(b"not an op2 file at all", "text.op2").unwrap_err();
    assert!(e.to_string().contains("not an OP2 file"), "{e}");
    // Record markers that disagree.
    let mut bad = op2::file(&modes(), false, 4);
    let n = bad.len();
    bad[n - 5] ^= 0x40;
    let e = read_op2(&bad, "damaged.op2").unwrap_err();
    assert!(
        e.to_string().contains("record markers disagree") || e.to_string().contains("truncated"),
        "{e}"
    );
    // No eigenvector table at all.
    let mut o = Op2::new(false, 8);
    o.header("XXXXXXXX");
    let l = o.lama(&modes());
    o.table("LAMA", &l, 1000);
    o.end();
    let e = read_op2(&o.out, "lama-only.op2").unwrap_err();
    assert!(e.to_string().contains("no eigenvector table"), "{e}");
}

/// With OUGV1 (output systems) and BOUGV1 (basic) both in the file, BOUGV1's modes are
/// read and marked as basic components (no output-system rotation from a deck).
#[test]
fn bougv1_in_basic_is_preferred_over_ougv1() {
    let basic = modes();
    let mut other = modes();
    for m in &mut other {
        for (_, v) in &mut m.grids {
            v[0] += 1.0;
        }
    }
    let mut o = Op2::new(false, 4);
    o.header("XXXXXXXX");
    let u = o.oug(&other, 1);
    o.table("OUGV1", &u, 1000);
    let b = o.oug(&basic, 1);
    o.table("BOUGV1", &b, 1000);
    o.end();
    let got = read_op2(&o.out, "both.op2").unwrap();
    assert!(got.in_basic);
    assert_eq!(
        got.modes[2].grids[&12][0],
        basic[2].grids[1].1[0] as f32 as f64
    );
    let only = read_op2(&op2::file(&modes(), false, 4), "ougv1.op2").unwrap();
    assert!(!only.in_basic);
}

/// Files without the tape header (written by `PARAM,POST,-2` in some versions) and
/// with a Simcenter label read alike.
#[test]
fn files_with_another_label_or_no_header_read_alike() {
    let want = read_op2(&op2::file(&modes(), true, 4), "msc.op2")
        .unwrap()
        .modes;
    for header in [Some("NX2306"), None] {
        let mut o = Op2::new(true, 4);
        if let Some(l) = header {
            o.header(l);
        }
        let l = o.lama(&modes());
        o.table("LAMA", &l, 1000);
        let u = o.oug(&modes(), 1);
        o.table("OUGV1", &u, 37);
        o.end();
        assert_eq!(
            read_op2(&o.out, "nx.op2").unwrap().modes,
            want,
            "{header:?}"
        );
    }
}

/// Hostile bytes: 3,000 seeded mutations of a valid file (flipped bytes, cut and
/// spliced ranges) never panic or hang; each either reads or is refused naming a
/// record.
#[test]
fn mutated_files_are_read_or_refused_never_a_panic() {
    use rand::{RngExt, SeedableRng};
    let full = op2::file(&modes(), true, 8);
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x0B2);
    for _ in 0..3000 {
        let mut b = full.clone();
        match rng.random_range(0..3) {
            0 => {
                for _ in 0..rng.random_range(1..8) {
                    let i = rng.random_range(0..b.len());
                    b[i] = rng.random();
                }
            }
            1 => {
                let i = rng.random_range(0..b.len());
                let j = rng.random_range(i..b.len());
                b.drain(i..j);
            }
            _ => {
                let i = rng.random_range(0..b.len());
                let piece: Vec<u8> = full[rng.random_range(0..full.len() / 2)..][..64].to_vec();
                b.splice(i..i, piece);
            }
        }
        if let Err(e) = read_op2(&b, "m.op2") {
            assert!(e.to_string().starts_with("m.op2:"), "{e}");
        }
    }
}
