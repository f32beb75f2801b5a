//! Grid positions from NASTRAN bulk data: `GRID` cards in small, large and free field
//! with continuations, implicit exponents, `GRDSET` defaults and an `INCLUDE`, in
//! `CORD2R` systems (one defined in another) and a `CORD1R` system on three grids,
//! resolved into the basic system and compared with positions computed by hand from
//! the definition of the cards (origin A, z towards B, x–z plane through C).

use flexmc::schema::nastran::read_bulk;

mod common;

/// A small-field card: 8-column fields (name, then data), one line.
fn small(fields: &[&str]) -> String {
    let mut s: String = fields.iter().map(|f| format!("{f:>8}")).collect();
    s.replace_range(0..8, &format!("{:<8}", fields[0]));
    s + "\n"
}

/// A large-field card: the name with `*`, then four 16-column fields per line, each
/// continuation line starting with `*`.
fn large(name: &str, fields: &[&str]) -> String {
    let mut s = format!("{:<8}", format!("{name}*"));
    for (i, f) in fields.iter().enumerate() {
        if i > 0 && i % 4 == 0 {
            s.push_str("\n*       ");
        }
        s.push_str(&format!("{f:>16}"));
    }
    s + "\n"
}

/// The deck: executive and case control, then mixed-format cards.
fn deck() -> String {
    let mut d = String::from("SOL 103\nCEND\nTITLE = POSITIONS\nBEGIN BULK\n");
    d += "$ system 1: basic shifted by 10 in x\n";
    d += &small(&[
        "CORD2R", "1", "0", "10.", "0.", "0.", "10.", "0.", "1.", "+C1",
    ]);
    d += &small(&["+C1", "11.", "0.", "0."]);
    d += "$ system 2, defined in system 1: x along basic y, z along basic z\n";
    d += "CORD2R,2,1,0.,0.,0.,0.,0.,1.,+\n+,0.,1.,0.\n";
    d += "$ system 4: z = (0, .6, .8), x = basic x, origin (1, 2, 3)\n";
    d += &large(
        "CORD2R",
        &[
            "4", "0", "1.", "2.", "3.", "1.", "2.6", "3.8", "2.", "2.", "3.",
        ],
    );
    d += "$ system 3 on grids 1, 2, 3: z along basic y, x along basic x\n";
    d += &small(&["CORD1R", "3", "1", "2", "3"]);
    d += &small(&["GRDSET", "", "0", "", "", "", "2"]);
    d += &small(&["GRID", "1", "0", "0.", "0.", "0.", "0"]);
    d += "GRID,2,0,0.,5.,0.,0\n";
    d += &large("GRID", &["3", "0", "3.", "0.", "0.", "0"]);
    d += &small(&["GRID", "10", "2", "1.5", "2.", "-3.25", "0"]);
    d += &large("GRID", &["11", "3", "1.", "2.", "3.", "0"]);
    d += &small(&["GRID", "12", "1", "1.5+1", "-2.5-1", ".25", "0"]);
    d += &small(&["GRID", "13", "1", "1.", "1.", "1."]);
    d += &small(&["GRID", "16", "4", "2.", "5.", "10.", "0"]);
    d += &small(&["CORD2C", "20", "0", "0.", "0.", "0.", "0.", "0.", "1."]);
    d += &small(&["+", "1.", "0.", "0."]);
    d += &small(&["GRID", "30", "20", "1.", "90.", "0.", "0"]);
    d += "INCLUDE 'more-grids.bdf'\nENDDATA\n";
    d
}

const MORE: &str = "\
$ an include file is all bulk data
GRID          14       4      0.      0.      0.       0
";

#[test]
fn grid_positions_in_basic_equal_the_hand_computed_ones() {
    let dir = common::scratch("bulk", "positions");
    let deck = deck();
    std::fs::write(dir.join("deck.bdf"), &deck).unwrap();
    let line30 = deck
        .lines()
        .position(|l| l.starts_with("GRID          30"))
        .unwrap()
        + 1;
    std::fs::write(dir.join("more-grids.bdf"), MORE).unwrap();
    let b = read_bulk(&dir.join("deck.bdf")).unwrap();
    // Hand-computed: system 2 maps (a, b, c) to (10 − b, a, c); system 3 to (a, c, −b);
    // system 4 to (1, 2, 3) + a (1, 0, 0) + b (0, .8, −.6) + c (0, .6, .8).
    let want: &[(u64, [f64; 3])] = &[
        (1, [0.0, 0.0, 0.0]),
        (2, [0.0, 5.0, 0.0]),
        (3, [3.0, 0.0, 0.0]),
        (10, [8.0, 1.5, -3.25]),
        (11, [1.0, 3.0, -2.0]),
        (12, [25.0, -0.25, 0.25]),
        (13, [11.0, 1.0, 1.0]),
        (16, [3.0, 2.0 + 4.0 + 6.0, 3.0 - 3.0 + 8.0]),
        (14, [1.0, 2.0, 3.0]),
    ];
    for (id, p) in want {
        let g = b.grid(*id).unwrap();
        for k in 0..3 {
            assert!(
                (g.basic[k] - p[k]).abs() <= 1e-12,
                "grid {id}: {:?} vs {p:?}",
                g.basic
            );
        }
    }
    // GRDSET's CD for a blank field; an explicit 0 stays 0.
    assert_eq!(b.grid(13).unwrap().cd, 2);
    assert_eq!(b.grid(10).unwrap().cd, 0);
    // Output system 2 turns printed components into basic: x₂ is basic y, y₂ is −x.
    let v = b
        .to_basic_components(13, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
        .unwrap();
    let w = [-2.0, 1.0, 3.0, -5.0, 4.0, 6.0];
    for k in 0..6 {
        assert!((v[k] - w[k]).abs() <= 1e-12, "{v:?}");
    }
    // A cylindrical system is refused only where it is used, naming the card.
    let e = b.grid(30).unwrap_err();
    assert!(
        e.contains("GRID 30")
            && e.contains("not rectangular")
            && e.contains(&format!("deck.bdf:{line30}")),
        "{e}"
    );
}

#[test]
fn bad_bulk_data_is_refused_naming_file_line_and_field() {
    let dir = common::scratch("bulk", "refusals");
    let cases: &[(&str, &str, &[&str])] = &[
        ("GRID           1       0      0.     abc      0.\n", "", &["bad.bdf:1", "GRID", "X2", "'abc'"]),
        (
            "GRID           1       0      0.      0.      0.\nGRID           1       0      1.      0.      0.\n",
            "",
            &["bad.bdf:2", "grid 1 defined twice", "bad.bdf:1"],
        ),
        ("CORD2R         5       0      0.      0.      0.      0.      0.      0.\n+             1.      0.      0.\n", "", &["bad.bdf:1", "A and B coincide"]),
        ("INCLUDE 'missing.bdf'\n", "", &["missing.bdf", "cannot read"]),
        ("INCLUDE 'loop.bdf'\n", "INCLUDE 'bad.bdf'\n", &["nested more than 20"]),
        ("+       1.\n", "", &["bad.bdf:1", "continuation line before any card"]),
        ("GRID           1       0     é5.      0.      0.\n", "", &["bad.bdf:1", "X1", "not a number"]),
    ];
    for (deck, other, want) in cases {
        std::fs::write(dir.join("bad.bdf"), deck).unwrap();
        std::fs::write(dir.join("loop.bdf"), other).unwrap();
        let e = read_bulk(&dir.join("bad.bdf")).unwrap_err().to_string();
        for w in *want {
            assert!(e.contains(w), "expected '{w}' in: {e}");
        }
    }
    // A grid whose CP system is never defined: refused when it is used.
    std::fs::write(
        dir.join("bad.bdf"),
        "GRID           1       7      0.      0.      0.\n",
    )
    .unwrap();
    let b = read_bulk(&dir.join("bad.bdf")).unwrap();
    let e = b.grid(1).unwrap_err();
    assert!(e.contains("system 7") && e.contains("not defined"), "{e}");
}
