//! The NASTRAN punch-file reader against an independent small
//! writer that follows the documented layout (docs/nastran.md: 80-column records, the
//! sequence number in columns 73–80, `$` headers, a `G` record with T1 T2 T3 and a
//! `-CONT-` record with R1 R2 R3 per grid, `S` records for scalar points), and its
//! refusals: complex output, a grid without its continuation, a truncated file, data
//! before any eigenvalue, a duplicated grid, a non-number.

use flexmc::schema::nastran::parse_punch;

mod common;
use common::fem::Writer;

/// Deterministic shapes: mode k, grid g, component c.
fn shape(k: u32, g: u64, c: usize) -> f64 {
    let x = (k as f64 * 1.7 + g as f64 * 0.31 + c as f64 * 2.3).sin();
    x * 10f64.powi((c as i32 % 3) - 1)
}

fn sample() -> (String, Vec<(f64, u32, Vec<(u64, [f64; 6])>)>) {
    let mut w = Writer::new();
    w.header("BEAM FREE-FREE MODES", 1);
    let mut modes = Vec::new();
    for k in 1..=8u32 {
        // Six rigid-body modes near zero (one slightly negative), then elastic ones.
        let lambda = if k <= 2 {
            [-1.2e-6, 3.4e-7][k as usize - 1]
        } else {
            (std::f64::consts::TAU * 1.37 * k as f64).powi(2)
        };
        let grids: Vec<(u64, [f64; 6])> = [101u64, 102, 205, 3001]
            .iter()
            .map(|&g| (g, std::array::from_fn(|c| shape(k, g, c))))
            .collect();
        w.mode(lambda, k, &grids, (k == 3).then_some(9001));
        modes.push((lambda, k, grids));
    }
    (w.out, modes)
}

#[test]
fn punch_reader_reads_what_an_independent_writer_wrote_to_print_precision() {
    let (text, want) = sample();
    let p = parse_punch(&text, "beam.pch").unwrap();
    assert_eq!(p.title, "BEAM FREE-FREE MODES");
    assert_eq!(p.modes.len(), want.len());
    assert_eq!(p.scalar_points_skipped, 1);
    for (m, (lambda, k, grids)) in p.modes.iter().zip(&want) {
        assert_eq!((m.mode, m.subcase), (*k, 1));
        assert!(
            (m.eigenvalue - lambda).abs() <= 1e-6 * lambda.abs(),
            "mode {k}"
        );
        assert_eq!(m.grids.len(), grids.len());
        for (g, v) in grids {
            let got = m.grids[g];
            let big = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            for c in 0..6 {
                assert!(
                    (got[c] - v[c]).abs() <= 1e-6 * big,
                    "mode {k} grid {g} component {c}: {} vs {}",
                    got[c],
                    v[c]
                );
            }
        }
    }
    // √λ / 2π, and a negative rigid-body eigenvalue reads as 0 Hz.
    assert_eq!(p.modes[0].freq_hz(), 0.0);
    assert!((p.modes[4].freq_hz() - 1.37 * 5.0).abs() < 1e-6 * 1.37 * 5.0);
}

#[test]
fn punch_reader_refuses_what_it_cannot_read_naming_the_line() {
    let (text, _) = sample();
    let lines: Vec<&str> = text.lines().collect();
    let join = |l: &[&str]| l.join("\n") + "\n";
    // The line of the first -CONT- record.
    let cont = lines.iter().position(|l| l.starts_with("-CONT-")).unwrap();
    let cases: Vec<(String, &str)> = vec![
        (
            text.replace("$REAL OUTPUT", "$REAL-IMAGINARY OUTPUT"),
            "complex output",
        ),
        (
            join(&[&lines[..cont], &lines[cont + 1..]].concat()),
            "no -CONT- record",
        ),
        (
            join(&lines[..cont]),
            "the file ends before its -CONT- record",
        ),
        (
            join(&[&lines[..6], &lines[8..]].concat()),
            "eigenvector data before any $EIGENVALUE record",
        ),
        (
            join(&[&lines[..cont + 1], &lines[cont - 1..]].concat()),
            "appears twice",
        ),
        (text.replacen("E+", "X+", 1), "is not a number"),
        ("$TITLE = nothing\n".to_string(), "no $EIGENVECTOR data"),
    ];
    for (bad, want) in cases {
        let e = parse_punch(&bad, "bad.pch").unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("bad.pch:"), "{msg}");
        assert!(msg.contains(want), "expected '{want}': {msg}");
    }
    // The line number points at the record: the grid whose continuation is missing.
    let e = parse_punch(
        &join(&[&lines[..cont], &lines[cont + 1..]].concat()),
        "bad.pch",
    )
    .unwrap_err();
    assert_eq!(e.line, cont, "{e}");
}

/// The neutral modal table (CSV) carries the same modes, plus generalized masses and
/// damping; inconsistent or incomplete tables are refused naming the row.
#[test]
fn neutral_table_reads_the_same_modes_and_refuses_inconsistent_rows() {
    use flexmc::schema::nastran::read_neutral;
    let (_, want) = sample();
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("nastran");
    std::fs::create_dir_all(&dir).unwrap();
    let mut csv =
        String::from("# exported modes\nmode,freq_hz,gen_mass,grid,t1,t2,t3,r1,r2,r3,damping\n");
    for (lambda, k, grids) in &want {
        let f = lambda.max(0.0).sqrt() / std::f64::consts::TAU;
        for (g, v) in grids {
            csv.push_str(&format!(
                "{k},{f:e},{:e},{g},{:e},{:e},{:e},{:e},{:e},{:e},0.02\n",
                1.0 + *k as f64,
                v[0],
                v[1],
                v[2],
                v[3],
                v[4],
                v[5]
            ));
        }
    }
    let p = dir.join("modes.csv");
    std::fs::write(&p, &csv).unwrap();
    let m = read_neutral(&p).unwrap();
    assert_eq!(m.modes.len(), want.len());
    for (got, (lambda, k, grids)) in m.modes.iter().zip(&want) {
        assert_eq!(got.mode, *k);
        assert_eq!(got.gen_mass, Some(1.0 + *k as f64));
        assert_eq!(got.damping, Some(0.02));
        let f = lambda.max(0.0).sqrt() / std::f64::consts::TAU;
        assert!((got.freq_hz() - f).abs() <= 1e-12 * f.max(1.0));
        for (g, v) in grids {
            assert_eq!(got.grids[g], *v, "exact: shortest round-trip text");
        }
    }
    let bad = |text: String, want: &str| {
        let p = dir.join("bad.csv");
        std::fs::write(&p, text).unwrap();
        let e = read_neutral(&p).unwrap_err().to_string();
        assert!(e.contains(want), "expected '{want}': {e}");
    };
    bad(csv.replace(",gen_mass,", ",mass,"), "no column 'gen_mass'");
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    lines[3] = format!("1.5{}", &lines[3][1..]); // a fractional mode number
    bad(lines.join("\n"), "is not a whole number");
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    let row: Vec<&str> = lines[3].split(',').collect();
    let changed = format!(
        "{},{}e0,{}",
        row[0],
        2.0 * row[1].parse::<f64>().unwrap() + 1.0,
        row[2..].join(",")
    );
    lines[3] = changed;
    bad(lines.join("\n"), "differ from its first row");
}

/// Wider value fields spread a grid's six values over more continuation records (two
/// per record here, 16 significant digits): the same modes, to the digits printed.
#[test]
fn punch_records_with_wide_fields_spread_over_more_continuations_read_alike() {
    let (text, modes) = sample();
    let mut wide = String::new();
    let mut it = text.lines().peekable();
    while let Some(l) = it.next() {
        let f: Vec<&str> = l[..72.min(l.len())].split_whitespace().collect();
        if f.len() == 5 && f[1] == "G" {
            let c: Vec<&str> = it.next().unwrap()[..72].split_whitespace().collect();
            let v: Vec<f64> = f[2..]
                .iter()
                .chain(&c[1..])
                .map(|x| x.parse().unwrap())
                .collect();
            let e = |x: f64| format!("{x:>24.15E}");
            wide += &format!("{:>10}       G{}{}\n", f[0], e(v[0]), e(v[1]));
            wide += &format!("-CONT-           {}{}\n", e(v[2]), e(v[3]));
            wide += &format!("-CONT-           {}{}\n", e(v[4]), e(v[5]));
        } else {
            wide += l;
            wide.push('\n');
        }
    }
    let (a, b) = (
        parse_punch(&text, "small.pch").unwrap(),
        parse_punch(&wide, "wide.pch").unwrap(),
    );
    assert_eq!(a.modes.len(), modes.len());
    assert_eq!(a.modes, b.modes);
    assert_eq!(a.scalar_points_skipped, b.scalar_points_skipped);
}
