//! FEM normal modes into a vehicle. The beam generator's free-free modes of
//! the fin missile, written by independent NASTRAN writers (tests/common/fem.rs) in
//! inches and slinch, in a FEM frame with x aft and z reversed, six rigid-body modes
//! in front — as a punch file (the shipped `dispersions/vehicles/fem/fin-missile.pch`)
//! and as f06 printed output — and imported through `[modal]`, give back the beam
//! vehicle: frequencies and shapes to the print precision (1e-6), the linear model and
//! the margins to 1e-6. Then MAX normalization, rigid-body removal and every refusal.

mod common;

use common::fem::{self, Mode};
use flexmc::dynamics::linear::{assemble, LinearOptions};
use flexmc::frequency::{analysis::analyze, margins::GridOptions};
use flexmc::model::vehicle::{load, parse_toml, Vehicle};
use std::path::{Path, PathBuf};

const BEAM_VEHICLE: &str = "dispersions/vehicles/fin-missile.toml";
const FEM_VEHICLE: &str = "dispersions/vehicles/fin-missile-fem.toml";
const SHIPPED_PUNCH: &str = "dispersions/vehicles/fem/fin-missile.pch";
/// Elastic modes written (the vehicle keeps 6).
const WRITTEN: usize = 10;

const INCH: f64 = 0.0254;

/// kg per slinch (lbf·s²/in), from the definitions of the pound and g.
fn slinch() -> f64 {
    0.453_592_37 * 9.806_65 / INCH
}

/// flexmc axes → the FEM's: x aft, y the same, z reversed (a rotation by π about y).
fn to_fem(v: [f64; 3]) -> [f64; 3] {
    [-v[0], v[1], -v[2]]
}

/// The FEM model's grids: one per beam station (100 + k, on the axis) and one per
/// vehicle gridpoint (its `fem_grid`), rigidly attached to its beam station as the
/// beam vehicle's gridpoints are: (grid ID, station index, position m, flexmc frame).
fn grids() -> (flexmc::model::beam::BeamModes, Vec<(u64, usize, [f64; 3])>) {
    let beam = flexmc::model::beam::load(
        Path::new("dispersions/vehicles/beams/fin-missile.toml"),
        WRITTEN,
    )
    .unwrap();
    let text = |p: &str| std::fs::read_to_string(p).unwrap();
    let (b, f) = (
        parse_toml(&text(BEAM_VEHICLE), BEAM_VEHICLE).unwrap(),
        parse_toml(&text(FEM_VEHICLE), FEM_VEHICLE).unwrap(),
    );
    let mut out: Vec<(u64, usize, [f64; 3])> = beam
        .x_m
        .iter()
        .enumerate()
        .map(|(k, x)| (100 + k as u64, k, [*x, 0.0, 0.0]))
        .collect();
    for (gb, gf) in b.gridpoints.iter().zip(&f.gridpoints) {
        assert_eq!(gb.name, gf.name);
        assert_eq!(gb.position_m, gf.position_m);
        let st = gb.station.as_ref().unwrap();
        let k = beam.station_names.iter().position(|n| n == st).unwrap();
        out.push((gf.fem_grid.unwrap(), k, gf.position_m));
    }
    (beam, out)
}

/// The modes in FEM units and frame: six rigid-body modes (tiny eigenvalues, two
/// negative), then the beam's elastic modes, MASS-normalized in slinch and inches —
/// or MAX-normalized (largest component 1) with their generalized masses.
fn fem_modes(max_norm: bool) -> Vec<Mode> {
    let (beam, grids) = grids();
    let sm = slinch().sqrt();
    let mut modes = Vec::new();
    let rigid_lambda = [-2.1e-9, 1.3e-9, 4.0e-10, -7.7e-10, 2.2e-9, 9.1e-10];
    for (k, lambda) in rigid_lambda.iter().enumerate() {
        let rows = grids
            .iter()
            .map(|(id, _, pos)| {
                let p = to_fem(pos.map(|x| x / INCH));
                let mut v = [0.0; 6];
                if k < 3 {
                    v[k] = 1.0;
                } else {
                    let a = k - 3;
                    let e = [0, 1, 2].map(|i| if i == a { 1.0 } else { 0.0 });
                    let t = [
                        e[1] * p[2] - e[2] * p[1],
                        e[2] * p[0] - e[0] * p[2],
                        e[0] * p[1] - e[1] * p[0],
                    ];
                    v[..3].copy_from_slice(&t);
                    v[3 + a] = 1.0;
                }
                (*id, v)
            })
            .collect();
        modes.push(Mode {
            lambda: *lambda,
            id: 1 + k as u32,
            gen_mass: 1.0,
            grids: rows,
        });
    }
    for (i, bm) in beam.modes.iter().enumerate() {
        let mut rows: Vec<(u64, [f64; 6])> = grids
            .iter()
            .map(|(id, st, pos)| {
                let (f, p) = (bm.phi.column(*st), bm.psi.column(*st));
                let r = [pos[0] - beam.x_m[*st], pos[1], pos[2]];
                let phi = [
                    f[0] + p[1] * r[2] - p[2] * r[1],
                    f[1] + p[2] * r[0] - p[0] * r[2],
                    f[2] + p[0] * r[1] - p[1] * r[0],
                ];
                // φ_FEM = φ_SI √c_M (translation), ψ_FEM = ψ_SI √c_M c_L (rotation): the
                // FEM's modal coordinate is in slinch^½ in.
                let (t, w) = (to_fem(phi), to_fem([p[0], p[1], p[2]]));
                let mut v = [0.0; 6];
                for c in 0..3 {
                    v[c] = t[c] * sm;
                    v[3 + c] = w[c] * sm * INCH;
                }
                (*id, v)
            })
            .collect();
        let mut gen_mass = 1.0;
        if max_norm {
            let big = rows
                .iter()
                .flat_map(|(_, v)| v.iter())
                .fold(0.0f64, |a, x| a.max(x.abs()));
            for (_, v) in &mut rows {
                v.iter_mut().for_each(|x| *x /= big);
            }
            gen_mass = 1.0 / (big * big);
        }
        modes.push(Mode {
            lambda: (std::f64::consts::TAU * bm.freq_hz).powi(2),
            id: 7 + i as u32,
            gen_mass,
            grids: rows,
        });
    }
    modes
}

const TITLE: &str = "FIN MISSILE FREE-FREE NORMAL MODES";

/// A scratch copy of the FEM vehicle whose `[modal]` reads `fem_file` with `edits`
/// (key = value lines replacing the shipped ones, or added).
fn vehicle_with(name: &str, fem_file: &Path, edits: &[(&str, &str)]) -> PathBuf {
    let dir = common::scratch("modal", name);
    let mut text = std::fs::read_to_string(FEM_VEHICLE).unwrap().replace(
        "file = \"fem/fin-missile.pch\"",
        &format!("file = {:?}", fem_file.display().to_string()),
    );
    for (k, v) in edits {
        let start = text.find("[modal]").unwrap();
        let end = start + text[start..].find("\n\n").unwrap();
        let block = &text[start..end];
        let new_block = match block.lines().position(|l| l.starts_with(&format!("{k} ="))) {
            Some(i) => block
                .lines()
                .enumerate()
                .filter_map(|(j, l)| {
                    if j != i {
                        Some(l.to_string())
                    } else if v.is_empty() {
                        None
                    } else {
                        Some(format!("{k} = {v}"))
                    }
                })
                .collect::<Vec<_>>()
                .join("\n"),
            None => format!("{block}\n{k} = {v}"),
        };
        text = text.replacen(block, &new_block, 1);
    }
    let p = dir.join("vehicle.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// Largest differences between two vehicles of the same structure: (frequency
/// relative, shapes relative to each mode's largest entry, linear-model rows
/// relative to their largest entry, margins relative).
fn differences(a: &Vehicle, b: &Vehicle) -> (f64, f64, f64, f64) {
    assert_eq!(a.definition().modes.len(), b.definition().modes.len());
    let df = a
        .definition()
        .modes
        .iter()
        .zip(&b.definition().modes)
        .map(|(x, y)| (x.freq_hz - y.freq_hz).abs() / y.freq_hz)
        .fold(0.0, f64::max);
    let mut ds: f64 = 0.0;
    for k in 0..b.definition().modes.len() {
        let big = b
            .definition()
            .gridpoints
            .iter()
            .flat_map(|g| g.phi.iter().chain(&g.psi).map(move |r| r[k].abs()))
            .fold(0.0, f64::max);
        for (ga, gb) in a
            .definition()
            .gridpoints
            .iter()
            .zip(&b.definition().gridpoints)
        {
            for (ra, rb) in ga.phi.iter().zip(&gb.phi).chain(ga.psi.iter().zip(&gb.psi)) {
                ds = ds.max((ra[k] - rb[k]).abs() / big);
            }
        }
    }
    let (la, lb) = (
        assemble(&a.condition(0).unwrap(), LinearOptions::default()).unwrap(),
        assemble(&b.condition(0).unwrap(), LinearOptions::default()).unwrap(),
    );
    let mut dl: f64 = 0.0;
    for (x, y) in [
        (&la.e, &lb.e),
        (&la.a, &lb.a),
        (&la.b, &lb.b),
        (&la.c, &lb.c),
        (&la.d, &lb.d),
    ] {
        // Each row against its largest entry (rows mix terms of very different size
        // that cancel, so single entries can carry the inputs' rounding amplified).
        for i in 0..y.nrows() {
            let scale = y.row(i).abs().max();
            if scale > 0.0 {
                let d = (x.row(i) - y.row(i)).abs().max();
                dl = dl.max(d / scale);
            }
        }
    }
    let margins = |v: &Vehicle| {
        let ctrl = v.control().unwrap().clone();
        let r = analyze(
            &v.condition(0).unwrap().with_control(&ctrl),
            Default::default(),
            &GridOptions::default(),
        )
        .unwrap();
        let mut out = Vec::new();
        for l in &r.loops {
            out.extend(
                [l.classical.gm_high_all_db, l.classical.pm_deg]
                    .into_iter()
                    .flatten(),
            );
            out.push(l.disk.alpha);
        }
        out.extend(r.modes.iter().map(|m| m.peak_gain_db));
        out
    };
    let (ma, mb) = (margins(a), margins(b));
    assert_eq!(ma.len(), mb.len());
    let dm = ma
        .iter()
        .zip(&mb)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1e-3))
        .fold(0.0, f64::max);
    (df, ds, dl, dm)
}

fn assert_same_vehicle(what: &str, a: &Vehicle, b: &Vehicle) {
    let (df, ds, dl, dm) = differences(a, b);
    println!(
        "{what}: frequencies {df:.1e}, shapes {ds:.1e} of the largest entry, linear model {dl:.1e}, margins {dm:.1e}"
    );
    assert!(
        df <= 1e-6 && ds <= 1e-6 && dl <= 1e-6 && dm <= 1e-6,
        "{what}"
    );
}

/// The shipped punch file is the independent writer's output (re-record with
/// FLEXMC_BLESS=1), and the vehicle that reads it is the beam vehicle again.
#[test]
fn shipped_punch_file_in_inches_and_slinch_x_aft_gives_back_the_beam_vehicle() {
    let text = fem::punch(TITLE, &fem_modes(false));
    if std::env::var_os("FLEXMC_BLESS").is_some() {
        std::fs::write(SHIPPED_PUNCH, &text).unwrap();
    }
    assert_eq!(
        std::fs::read_to_string(SHIPPED_PUNCH).unwrap(),
        text,
        "{SHIPPED_PUNCH} is not the writer's output (FLEXMC_BLESS=1 re-records it)"
    );
    let (beam, fem) = (load(BEAM_VEHICLE).unwrap(), load(FEM_VEHICLE).unwrap());
    assert_same_vehicle("punch, MASS, in/slinch, x aft", &fem, &beam);
    // Not vacuous: the FEM numbers are not SI numbers, and the frame is turned.
    let m = flexmc::schema::nastran::parse_punch(&text, "x.pch").unwrap();
    let imu = m.modes[6].grids[&205];
    let g = &beam.definition().gridpoints[4];
    assert!((imu[2] / g.phi[2][0] + slinch().sqrt()).abs() < 1e-5 * slinch().sqrt());
}

/// f06 printed output of MAX-normalized shapes with their generalized masses, a new
/// page every 4 rows (so every eigenvector table breaks across pages): the same vehicle.
#[test]
fn f06_with_max_normalization_and_page_breaks_inside_tables_gives_back_the_beam_vehicle() {
    let dir = common::scratch("modal", "f06");
    let f06 = dir.join("fin.f06");
    std::fs::write(&f06, fem::f06(TITLE, &fem_modes(true), 4)).unwrap();
    let p = vehicle_with("f06-vehicle", &f06, &[("normalization", "\"max\"")]);
    let (beam, fem) = (load(BEAM_VEHICLE).unwrap(), load(&p).unwrap());
    assert_same_vehicle("f06, MAX, page breaks", &fem, &beam);
    // Kept as delivered: the same dynamics with generalized masses ≠ 1.
    let p = vehicle_with(
        "f06-keep",
        &f06,
        &[("normalization", "\"max\""), ("keep_gen_mass", "true")],
    );
    let kept = load(&p).unwrap();
    assert!(kept
        .definition()
        .modes
        .iter()
        .all(|m| (m.gen_mass - 1.0).abs() > 1e-3));
    let (la, lb) = (
        assemble(&kept.condition(0).unwrap(), LinearOptions::default())
            .unwrap()
            .standard()
            .unwrap(),
        assemble(&beam.condition(0).unwrap(), LinearOptions::default())
            .unwrap()
            .standard()
            .unwrap(),
    );
    // Transfer functions agree (the modal coordinates are scaled, the outputs not).
    let s = nalgebra::Complex::new(0.0, std::f64::consts::TAU * 7.0);
    let tf = |ss: &flexmc::dynamics::linear::StateSpace| {
        let n = ss.a.nrows();
        let m = nalgebra::DMatrix::<nalgebra::Complex<f64>>::identity(n, n) * s
            - ss.a.map(|x| nalgebra::Complex::new(x, 0.0));
        let x = m
            .lu()
            .solve(&ss.b.map(|x| nalgebra::Complex::new(x, 0.0)))
            .unwrap();
        ss.c.map(|x| nalgebra::Complex::new(x, 0.0)) * x
    };
    let (ga, gb) = (tf(&la), tf(&lb));
    let worst = ga
        .iter()
        .zip(gb.iter())
        .map(|(x, y)| (x - y).norm() / gb.iter().map(|z| z.norm()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    println!("keep_gen_mass: transfer functions at 7 Hz differ by {worst:.1e}");
    assert!(worst < 1e-6);
}

/// MAX-normalized shapes in a punch file, generalized masses from the run's f06: the
/// same vehicle as the MASS-normalized punch; without the f06 the import says what is
/// missing.
#[test]
fn max_normalized_punch_rescaled_by_the_f06_generalized_masses_equals_mass_normalized() {
    let dir = common::scratch("modal", "max-punch");
    let (pch, f06) = (dir.join("max.pch"), dir.join("max.f06"));
    let max = fem_modes(true);
    std::fs::write(&pch, fem::punch(TITLE, &max)).unwrap();
    std::fs::write(&f06, fem::f06(TITLE, &max, 1000)).unwrap();
    let p = vehicle_with(
        "max-punch-vehicle",
        &pch,
        &[
            ("normalization", "\"max\""),
            ("gen_mass_file", &format!("{:?}", f06.display().to_string())),
        ],
    );
    let (mass, maxv) = (load(FEM_VEHICLE).unwrap(), load(&p).unwrap());
    assert_same_vehicle("punch MAX + f06 masses vs punch MASS", &maxv, &mass);
    let p = vehicle_with("max-punch-no-f06", &pch, &[("normalization", "\"max\"")]);
    let e = load(&p).unwrap_err().to_string();
    assert!(
        e.contains("mode 7") && e.contains("gen_mass_file") && e.contains("modal.normalization"),
        "{e}"
    );
}

/// Rigid-body modes below the threshold are removed and reported; the selection keeps
/// what it says (count, band, ids).
#[test]
fn rigid_body_modes_are_removed_and_reported_and_selections_keep_what_they_say() {
    let text = std::fs::read_to_string(FEM_VEHICLE).unwrap();
    let mut def = parse_toml(&text, FEM_VEHICLE).unwrap();
    let s = flexmc::model::modal::expand_modal(&mut def, Path::new(FEM_VEHICLE))
        .unwrap()
        .unwrap();
    let rigid: Vec<u32> = s.rigid_removed.iter().map(|r| r.0).collect();
    let mut sorted = rigid.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, vec![1, 2, 3, 4, 5, 6]);
    assert_eq!(
        s.kept.iter().map(|k| k.0).collect::<Vec<_>>(),
        vec![7, 8, 9, 10, 11, 12]
    );
    assert_eq!(s.not_selected, WRITTEN - 6);
    assert!((s.mass_kg - 175.126_835).abs() < 1e-5 && s.length_m == INCH);
    let names: Vec<&str> = def.modes.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["fem7", "fem8", "fem9", "fem10", "fem11", "fem12"]);
    let shipped = Path::new(SHIPPED_PUNCH).canonicalize().unwrap();
    // A band and a list.
    let all = load(FEM_VEHICLE).unwrap();
    let (f3, f6) = (
        all.definition().modes[2].freq_hz,
        all.definition().modes[5].freq_hz,
    );
    let band = format!("[{}, {}]", f3 * 0.999, f6 * 1.001);
    let v = load(vehicle_with(
        "band",
        &shipped,
        &[("count", ""), ("band_hz", &band)],
    ))
    .unwrap();
    assert_eq!(v.definition().modes.len(), 4);
    assert_eq!(v.definition().modes[0].name, all.definition().modes[2].name);
    let v = load(vehicle_with(
        "ids",
        &shipped,
        &[("count", ""), ("ids", "[12, 7]")],
    ))
    .unwrap();
    assert_eq!(
        v.definition()
            .modes
            .iter()
            .map(|m| m.name.as_str())
            .collect::<Vec<_>>(),
        ["fem12", "fem7"]
    );
    // Per-mode damping overrides the one value.
    let v = load(vehicle_with(
        "damping",
        &shipped,
        &[("damping_table", "[[8, 0.03]]")],
    ))
    .unwrap();
    assert_eq!(v.definition().modes[1].damping, 0.03);
    assert_eq!(v.definition().modes[0].damping, 0.01);
}

/// Each refusal names the file and the field, line, grid or mode.
#[test]
fn bad_modal_input_is_refused_naming_what_is_wrong() {
    let dir = common::scratch("modal", "refusals");
    let shipped = Path::new(SHIPPED_PUNCH).canonicalize().unwrap();
    let text = std::fs::read_to_string(&shipped).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let write = |name: &str, body: &str| {
        let p = dir.join(name);
        std::fs::write(&p, body).unwrap();
        p
    };
    // Cut at a record boundary (four grids of the last mode lost) and inside a grid's
    // G / -CONT- pair.
    let truncated = write(
        "truncated.pch",
        &(lines[..lines.len() - 8].join("\n") + "\n"),
    );
    let cut = write("cut.pch", &(lines[..lines.len() - 7].join("\n") + "\n"));
    let complex = write(
        "complex.pch",
        &text.replace("$REAL OUTPUT", "$REAL-IMAGINARY OUTPUT"),
    );
    let f06_complex = write(
        "complex.f06",
        &fem::f06(TITLE, &fem_modes(false), 1000).replace(
            "R E A L   E I G E N V A L U E S",
            "C O M P L E X   E I G E N V A L U E S",
        ),
    );
    let f06_max = write("max.f06", &fem::f06(TITLE, &fem_modes(true), 1000));
    // Two subcases (the second a copy): the import must be told which.
    let two = write(
        "two.pch",
        &(text.clone() + &text.replace("$SUBCASE ID =           1", "$SUBCASE ID =           2")),
    );
    // An elastic mode with a negative eigenvalue (−3.9e4): a mechanism, not a rigid mode.
    let mut neg = fem_modes(false);
    neg[7].lambda = -3.9e4;
    let negative = write("negative.f06", &fem::f06(TITLE, &neg, 1000));
    // Two superelements: the import must be told which.
    let two_se = write(
        "se.f06",
        &(fem::f06_as(
            fem::Vendor::Msc,
            TITLE,
            &fem_modes(false),
            1000,
            1,
            Some(10),
        ) + &fem::f06(TITLE, &fem_modes(false), 1000)),
    );
    let gp = |g: &str| format!("fem_grid = {g}");
    let cases: Vec<(
        PathBuf,
        Vec<(&str, &str)>,
        Option<(&str, String)>,
        Vec<&str>,
    )> = vec![
        (
            truncated,
            vec![],
            None,
            vec![
                "truncated.pch",
                "mode 16 has 18 grid points, mode 1 has 22",
                "missing grids 202, 203, 204, 205",
                "truncated file",
            ],
        ),
        (
            cut,
            vec![],
            None,
            vec!["cut.pch:", "the file ends before its -CONT- record"],
        ),
        (complex, vec![], None, vec!["complex.pch", "complex output"]),
        (
            f06_complex,
            vec![],
            None,
            vec!["complex.f06", "complex eigenvalue output"],
        ),
        (
            f06_max.clone(),
            vec![],
            None,
            vec!["modal.normalization", "mode 7", "not 1"],
        ),
        (
            shipped.clone(),
            vec![],
            Some(("fem_grid = 205", gp("999"))),
            vec![
                "gridpoints[4].fem_grid",
                "grid 999",
                "'imu'",
                "fin-missile.pch",
            ],
        ),
        (
            shipped.clone(),
            vec![("axes", "[\"-x\", \"y\", \"z\"]")],
            None,
            vec!["modal.axes", "reflection"],
        ),
        (
            shipped.clone(),
            vec![("axes", "[\"x\", \"x\", \"z\"]")],
            None,
            vec!["modal.axes", "used twice"],
        ),
        (
            shipped.clone(),
            vec![("length_unit", "\"furlong\"")],
            None,
            vec!["modal.length_unit", "furlong"],
        ),
        (
            shipped.clone(),
            vec![("mass_unit", "\"lbm\"")],
            None,
            vec!["modal.mass_unit", "slinch"],
        ),
        (
            shipped.clone(),
            vec![("damping", "")],
            None,
            vec!["modal.damping", "no damping for mode 7"],
        ),
        (
            shipped.clone(),
            vec![("count", "40")],
            None,
            vec!["modal.count", "10 elastic modes"],
        ),
        (
            shipped.clone(),
            vec![("count", "5")],
            None,
            vec!["modal.count", "degenerate pair"],
        ),
        (
            shipped.clone(),
            vec![("count", ""), ("ids", "[3]")],
            None,
            vec!["modal.ids", "rigid-body mode"],
        ),
        (
            shipped.clone(),
            vec![("count", ""), ("ids", "[77]")],
            None,
            vec!["modal.ids", "mode 77 has no eigenvector"],
        ),
        (
            shipped.clone(),
            vec![("count", "")],
            None,
            vec!["modal", "exactly one of count, band_hz or ids"],
        ),
        (
            shipped.clone(),
            vec![("damping_table", "[[3, 0.02]]")],
            None,
            vec!["modal.damping_table", "mode 3 is not among the kept modes"],
        ),
        (
            two.clone(),
            vec![],
            None,
            vec!["modal.subcase", "subcases [1, 2]: say which one"],
        ),
        (
            negative,
            vec![],
            None,
            vec!["negative.f06", "mode 8", "-3.9e4", "mechanism"],
        ),
        (
            two_se,
            vec![],
            None,
            vec![
                "se.f06",
                "modal.superelement",
                "superelements [0, 10]: say which one",
            ],
        ),
        (
            two.clone(),
            vec![("subcase", "3")],
            None,
            vec!["modal.subcase", "no subcase 3"],
        ),
        (
            write("modes.txt", "x"),
            vec![],
            None,
            vec!["modal.file", ".txt"],
        ),
    ];
    // Told which, it reads that one.
    let v = load(vehicle_with("two-ok", &two, &[("subcase", "2")])).unwrap();
    assert_same_vehicle("subcase 2 of two", &v, &load(FEM_VEHICLE).unwrap());
    for (i, (fem_file, edits, grid_edit, want)) in cases.into_iter().enumerate() {
        let p = vehicle_with(&format!("case{i}"), &fem_file, &edits);
        if let Some((from, to)) = grid_edit {
            let t = std::fs::read_to_string(&p).unwrap().replace(from, &to);
            std::fs::write(&p, t).unwrap();
        }
        let e = load(&p).unwrap_err().to_string();
        for w in &want {
            assert!(e.contains(w), "case {i}: expected '{w}' in: {e}");
        }
    }
}

/// An excerpt in the layout of a real solver's f06, values checked by hand: page
/// headers (`1` in column 1, title, date, `PAGE n`), `0` carriage controls, the
/// eigenvalue table with its two-line column header, and an eigenvector table that
/// breaks across a page with its `EIGENVALUE =` / `CYCLES =` header repeated; a scalar
/// point is skipped.
#[test]
fn f06_reader_reads_a_hand_checked_excerpt_in_a_solver_layout() {
    let text = "\
1    BEAM MODES                                                             DECEMBER  18, 2026  NASTRAN  6/ 1/26   PAGE     9
     FREE-FREE
0                                                                                                            SUBCASE 1
 
                                              R E A L   E I G E N V A L U E S
   MODE    EXTRACTION      EIGENVALUE            RADIANS             CYCLES            GENERALIZED         GENERALIZED
    NO.       ORDER                                                                       MASS              STIFFNESS
        1         1        -3.125000E-08        1.767767E-04        2.813488E-05        1.000000E+00       -3.125000E-08
        2         2         3.947842E+03        6.283185E+01        1.000000E+01        2.500000E+00        9.869604E+03
1    BEAM MODES                                                             DECEMBER  18, 2026  NASTRAN  6/ 1/26   PAGE    10
     FREE-FREE
0                                                                                                            SUBCASE 1
      EIGENVALUE =  3.947842E+03
          CYCLES =  1.000000E+01         R E A L   E I G E N V E C T O R   N O .          2
 
      POINT ID.   TYPE          T1             T2             T3             R1             R2             R3
0           11      G      0.0            1.000000E+00   0.0            0.0            0.0           -2.500000E-02
            12      G      0.0            5.000000E-01   0.0            0.0            0.0           -3.000000E-02
1    BEAM MODES                                                             DECEMBER  18, 2026  NASTRAN  6/ 1/26   PAGE    11
     FREE-FREE
0                                                                                                            SUBCASE 1
      EIGENVALUE =  3.947842E+03
          CYCLES =  1.000000E+01         R E A L   E I G E N V E C T O R   N O .          2
 
      POINT ID.   TYPE          T1             T2             T3             R1             R2             R3
0           13      G      0.0           -7.500000E-01   0.0            0.0            0.0            1.250000E-02
           901      S      4.000000E-01
";
    let m = flexmc::schema::nastran::parse_f06(text, "excerpt.f06").unwrap();
    assert_eq!(m.title, "BEAM MODES");
    assert_eq!(m.modes.len(), 1);
    assert_eq!(m.scalar_points_skipped, 1);
    let md = &m.modes[0];
    assert_eq!((md.mode, md.subcase), (2, 1));
    assert_eq!(md.gen_mass, Some(2.5));
    assert!((md.freq_hz() - 10.0).abs() < 1e-6);
    assert_eq!(md.grids.len(), 3);
    assert_eq!(md.grids[&11], [0.0, 1.0, 0.0, 0.0, 0.0, -0.025]);
    assert_eq!(md.grids[&12], [0.0, 0.5, 0.0, 0.0, 0.0, -0.03]);
    assert_eq!(md.grids[&13], [0.0, -0.75, 0.0, 0.0, 0.0, 0.0125]);
    // A row with a missing component names its line.
    let bad = text.replace("-3.000000E-02\n", "\n");
    let e = flexmc::schema::nastran::parse_f06(&bad, "excerpt.f06").unwrap_err();
    assert_eq!(e.line, 18, "{e}");
    assert!(e.to_string().contains("grid 12"), "{e}");
}

/// `flexmc modes import FILE --map MAP --out OUT` writes [[modes]] and [[gridpoints]]
/// blocks that, in place of the beam, make the beam vehicle again; it reports the
/// rigid-body modes it removed.
#[test]
fn modes_import_writes_blocks_that_make_the_beam_vehicle_again() {
    let dir = common::scratch("modal", "import");
    let fem_text = std::fs::read_to_string(FEM_VEHICLE).unwrap();
    let start = fem_text.find("[modal]").unwrap();
    let end = start + fem_text[start..].find("\n\n").unwrap();
    let modal: String = fem_text[start..end]
        .lines()
        .filter(|l| !l.starts_with("file ="))
        .map(|l| format!("{l}\n"))
        .collect();
    let fem_def = parse_toml(&fem_text, FEM_VEHICLE).unwrap();
    let mut map = modal;
    for g in &fem_def.gridpoints {
        map.push_str(&format!(
            "\n[[gridpoints]]\nname = {:?}\nposition_m = {:?}\nfem_grid = {}\n",
            g.name,
            g.position_m,
            g.fem_grid.unwrap()
        ));
    }
    let map_path = dir.join("map.toml");
    std::fs::write(&map_path, map).unwrap();
    let out = dir.join("modes.toml");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args(["modes", "import", SHIPPED_PUNCH, "--map"])
        .arg(&map_path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{stderr}");
    println!("{stdout}{stderr}");
    assert!(stderr.contains("6 rigid-body modes removed"), "{stderr}");
    assert!(
        stdout.contains("fem7") && stdout.lines().count() == 6,
        "{stdout}"
    );
    #[derive(serde::Deserialize)]
    struct Blocks {
        modes: Vec<flexmc::schema::vehicle::Mode>,
        gridpoints: Vec<flexmc::schema::vehicle::Gridpoint>,
    }
    let blocks: Blocks =
        flexmc::schema::parse_toml_as(&std::fs::read_to_string(&out).unwrap(), "modes.toml")
            .unwrap();
    let mut def = parse_toml(
        &std::fs::read_to_string(BEAM_VEHICLE).unwrap(),
        BEAM_VEHICLE,
    )
    .unwrap();
    def.beam = None;
    def.modes = blocks.modes;
    def.gridpoints = blocks.gridpoints;
    let imported = Vehicle::new(def, "imported").unwrap();
    assert_same_vehicle("modes import", &imported, &load(BEAM_VEHICLE).unwrap());
}

/// The neutral modal table (CSV), for programs whose FEM tool is not NASTRAN, with a
/// damping column the import takes when [modal] gives none: the same vehicle.
#[test]
fn neutral_csv_table_gives_back_the_beam_vehicle() {
    let dir = common::scratch("modal", "neutral");
    let mut csv = String::from("mode,freq_hz,gen_mass,grid,t1,t2,t3,r1,r2,r3,damping\n");
    for m in fem_modes(false) {
        let f = m.lambda.max(0.0).sqrt() / std::f64::consts::TAU;
        for (g, v) in &m.grids {
            csv.push_str(&format!(
                "{},{f:.15e},1,{g},{:.15e},{:.15e},{:.15e},{:.15e},{:.15e},{:.15e},0.01\n",
                m.id, v[0], v[1], v[2], v[3], v[4], v[5]
            ));
        }
    }
    let p = dir.join("modes.csv");
    std::fs::write(&p, csv).unwrap();
    let v = load(vehicle_with("neutral-vehicle", &p, &[("damping", "")])).unwrap();
    let (df, ds, dl, dm) = differences(&v, &load(BEAM_VEHICLE).unwrap());
    println!("neutral CSV (full precision): frequencies {df:.1e}, shapes {ds:.1e}, linear model {dl:.1e}, margins {dm:.1e}");
    assert!(df < 1e-12 && ds < 1e-12 && dl < 1e-9 && dm < 1e-9);
    assert!(v.definition().modes.iter().all(|m| m.damping == 0.01));
}

/// Large-field GRID cards of the FEM grids the vehicle uses, in a CORD2R system turned
/// 90° about basic x (so CP ≠ 0), with the IMU grid's output in that system (CD ≠ 0);
/// the FEM's basic origin lies at `origin` (m, vehicle frame).
fn deck_of_the_fem_grids(origin: [f64; 3]) -> String {
    // System 7: origin A, z along basic y, x along basic x, so y along basic −z;
    // local coordinates of a basic point x are (dx, −dz, dy) with d = x − A.
    let a = [-20.0, 3.0, 0.0];
    let mut d = String::from("BEGIN BULK\n");
    d += &format!(
        "CORD2R*{:>17}{:>16}{:>16}{:>16}\n*       {:>16}{:>16}{:>16}{:>16}\n*       {:>16}{:>16}{:>16}\n",
        7, 0, "-20.", "3.", "0.", "-20.", "4.", "0.", "-19.", "3.", "0."
    );
    let (_, grids) = grids();
    for (id, _, p) in grids.iter().filter(|g| g.0 >= 200) {
        let rel = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
        let x = to_fem(rel).map(|v| v / INCH);
        let dl = [x[0] - a[0], x[1] - a[1], x[2] - a[2]];
        let local = [dl[0], -dl[2], dl[1]];
        let cd = if *id == 205 { 7 } else { 0 };
        let f = |v: f64| format!("{v:>16.9E}");
        d += &format!(
            "GRID*   {id:>16}{:>16}{}{}\n*       {}{cd:>16}\n",
            7,
            f(local[0]),
            f(local[1]),
            f(local[2])
        );
    }
    d + "ENDDATA\n"
}

/// `[modal] bulk`: positions from the deck's GRID cards (CP ≠ 0) and the FEM origin's
/// place give the typed positions, and an eigenvector printed in a grid's output
/// system (CD ≠ 0) is turned into basic: the same vehicle as the shipped one. Leaving
/// a position out without a deck, or typing one the deck contradicts, is refused.
#[test]
fn positions_from_the_bulk_data_give_the_vehicle_with_typed_positions() {
    let origin = [0.5, 0.0, 0.0];
    // The IMU grid's rows printed in system 7: (v_x, −v_z, v_y), exact in print.
    let mut modes = fem_modes(false);
    for m in &mut modes {
        for (g, v) in &mut m.grids {
            if *g == 205 {
                *v = [v[0], -v[2], v[1], v[3], -v[5], v[4]];
            }
        }
    }
    let dir = common::scratch("modal", "deck-files");
    let pch = dir.join("cd.pch");
    std::fs::write(&pch, fem::punch(TITLE, &modes)).unwrap();
    let untyped = |p: &Path| {
        let t = std::fs::read_to_string(p).unwrap();
        let mut out = Vec::new();
        let mut after_grid = false;
        for l in t.lines() {
            if !(after_grid && l.starts_with("position_m")) {
                out.push(l);
            }
            after_grid = l.starts_with("fem_grid");
        }
        std::fs::write(p, out.join("\n") + "\n").unwrap();
    };
    let p = vehicle_with(
        "deck-positions",
        &pch,
        &[("bulk", "\"deck.bdf\""), ("origin_m", "[0.5, 0.0, 0.0]")],
    );
    untyped(&p);
    std::fs::write(p.with_file_name("deck.bdf"), deck_of_the_fem_grids(origin)).unwrap();
    let (deck, typed) = (load(&p).unwrap(), load(FEM_VEHICLE).unwrap());
    for (a, b) in deck
        .definition()
        .gridpoints
        .iter()
        .zip(&typed.definition().gridpoints)
    {
        for k in 0..3 {
            assert!(
                (a.position_m[k] - b.position_m[k]).abs() < 1e-9,
                "{}: {:?} vs {:?}",
                a.name,
                a.position_m,
                b.position_m
            );
        }
    }
    assert_same_vehicle("positions from the deck, CP and CD systems", &deck, &typed);
    // Not vacuous: read without turning CD, the IMU's shapes differ.
    let m = flexmc::schema::nastran::parse_punch(&std::fs::read_to_string(&pch).unwrap(), "cd.pch")
        .unwrap();
    assert_ne!(m.modes[6].grids[&205][1], fem_modes(false)[6].grids[5].1[1]);
    // No deck: the missing positions are refused by name.
    let p = vehicle_with("deck-missing", &pch, &[]);
    untyped(&p);
    let e = load(&p).unwrap_err().to_string();
    assert!(
        e.contains("position_m") && e.contains("missing") && e.contains("bulk"),
        "{e}"
    );
    // A typed position the deck contradicts.
    let p = vehicle_with(
        "deck-contradicted",
        &pch,
        &[("bulk", "\"deck.bdf\""), ("origin_m", "[0.6, 0.0, 0.0]")],
    );
    std::fs::write(p.with_file_name("deck.bdf"), deck_of_the_fem_grids(origin)).unwrap();
    let e = load(&p).unwrap_err().to_string();
    assert!(
        e.contains("gridpoints[0].position_m") && e.contains("bulk data"),
        "{e}"
    );
}

/// `[modal] base_from_gpwg`: the vehicle without `[base]` takes the FEM's mass, CM
/// and inertia, converted from slinch and inches (printed divided by WTMASS), x aft,
/// with the FEM origin placed, equal to the point masses' direct sums turned into the
/// vehicle frame by hand; with `[base]` typed and different, the vehicle warns; a
/// reference point at a grid needs the deck.
#[test]
fn base_from_the_grid_point_weight_generator_is_the_fem_mass_in_the_vehicle_frame() {
    // Point masses in slinch at FEM basic positions (inches, x aft, z reversed).
    let masses = [
        (0.30, [-10.0, 0.5, 0.0]),
        (0.25, [-60.0, 2.0, -1.0]),
        (0.20, [-100.0, 0.0, 3.0]),
        (0.10, [-30.0, -4.0, -1.5]),
    ];
    let (wtmass, origin) = (0.00259, [0.5, 0.0, 0.0]);
    let (block, sums) = fem::gpwg(0, [0.0; 3], &masses, wtmass);
    let dir = common::scratch("modal", "gpwg-files");
    let f06 = dir.join("run.f06");
    let mut text = fem::f06(TITLE, &fem_modes(false), 1000);
    let at = text
        .find("                                              R E A L")
        .unwrap();
    text.insert_str(at, &block);
    std::fs::write(&f06, &text).unwrap();
    let edits = [
        ("base_from_gpwg", format!("{:?}", f06.display().to_string())),
        ("gpwg_wtmass", "0.00259".to_string()),
        ("origin_m", "[0.5, 0.0, 0.0]".to_string()),
    ];
    let edits: Vec<(&str, &str)> = edits.iter().map(|(k, v)| (*k, v.as_str())).collect();
    let without_base = |p: &Path| {
        let t = std::fs::read_to_string(p).unwrap();
        let a = t.find("[base]").unwrap();
        let b = a + t[a..].find("\n\n").unwrap();
        std::fs::write(p, format!("{}{}", &t[..a], &t[b + 2..])).unwrap();
    };
    let p = vehicle_with(
        "gpwg-base",
        Path::new(SHIPPED_PUNCH).canonicalize().unwrap().as_path(),
        &edits,
    );
    without_base(&p);
    let v = load(&p).unwrap();
    let base = &v.definition().base;
    // By hand: kg = slinch × c_M, m = in × 0.0254, flexmc axes = (−x, y, −z) of the FEM's.
    let sign = [-1.0, 1.0, -1.0];
    let (c_m, c_l) = (slinch(), INCH);
    assert!(
        (base.mass_kg - sums.mass * c_m).abs() <= 1e-6 * base.mass_kg,
        "{}",
        base.mass_kg
    );
    for k in 0..3 {
        let want = origin[k] + c_l * sign[k] * sums.cg[k];
        // Print precision: 7 digits of MO's first moments over 100 inches.
        assert!(
            (base.cm_m[k] - want).abs() <= 2e-6 * 100.0 * c_l,
            "cm {:?}",
            base.cm_m
        );
    }
    let big = sums
        .inertia_cg
        .iter()
        .flatten()
        .fold(0.0_f64, |a, x| a.max(x.abs()))
        * c_m
        * c_l
        * c_l;
    for a in 0..3 {
        for b in 0..3 {
            let want = sign[a] * sign[b] * sums.inertia_cg[a][b] * c_m * c_l * c_l;
            assert!(
                (base.inertia_kg_m2[a][b] - want).abs() <= 2e-6 * big,
                "J {:?}",
                base.inertia_kg_m2
            );
        }
    }
    // Typed [base] that the FEM contradicts: kept, and warned about.
    let p = vehicle_with(
        "gpwg-typed",
        Path::new(SHIPPED_PUNCH).canonicalize().unwrap().as_path(),
        &edits,
    );
    let v = load(&p).unwrap();
    assert_eq!(v.definition().base.mass_kg, 144.0);
    assert!(
        v.warnings
            .iter()
            .any(|w| w.contains("[base] differs from the FEM's grid point weight generator")),
        "{:?}",
        v.warnings
    );
    // About a grid, without the deck: refused naming what is needed.
    let (block, _) = fem::gpwg(205, [0.0; 3], &masses, 1.0);
    std::fs::write(&f06, block).unwrap();
    let p = vehicle_with(
        "gpwg-grid",
        Path::new(SHIPPED_PUNCH).canonicalize().unwrap().as_path(),
        &edits,
    );
    without_base(&p);
    let e = load(&p).unwrap_err().to_string();
    assert!(
        e.contains("REFERENCE POINT is grid 205") && e.contains("modal.bulk"),
        "{e}"
    );
    // No [base] and no generator: refused by name.
    let p = vehicle_with(
        "no-base",
        Path::new(SHIPPED_PUNCH).canonicalize().unwrap().as_path(),
        &[],
    );
    without_base(&p);
    let e = load(&p).unwrap_err().to_string();
    assert!(
        e.contains("base") && e.contains("missing") && e.contains("base_from_gpwg"),
        "{e}"
    );
}

const DECK_VEHICLE: &str = "dispersions/vehicles/fin-missile-fem-deck.toml";
const SHIPPED_DECK: &str = "dispersions/vehicles/fem/fin-missile.bdf";
const SHIPPED_F06: &str = "dispersions/vehicles/fem/fin-missile.f06";

/// The FEM files of the shipped deck vehicle, as the independent writers make them:
/// the bulk data (GRID cards of every FEM grid in small, large and free field, the
/// gridpoints' in a CORD2R system) and the run's f06 (the modes, solver blocks around
/// them, and the grid point weight generator of the beam vehicle's base body as six
/// point masses: M/6 at CG ± a_i along each axis, a_i² from the principal inertias).
fn shipped_deck_files() -> (String, String) {
    let beam = parse_toml(
        &std::fs::read_to_string(BEAM_VEHICLE).unwrap(),
        BEAM_VEHICLE,
    )
    .unwrap();
    let (_, grids) = grids();
    // The FEM's basic origin at the nose, x aft.
    let nose = grids.iter().map(|g| g.2[0]).fold(f64::MIN, f64::max);
    let origin = [nose, 0.0, 0.0];
    let fem_pos = |p: [f64; 3]| {
        to_fem([p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]]).map(|v| v / INCH)
    };
    let mut deck =
        String::from("SOL 103\nCEND\nTITLE = FIN MISSILE FREE-FREE NORMAL MODES\nBEGIN BULK\n");
    deck += "$ the gridpoints' grids in system 5: basic turned 90 degrees about x\n";
    deck += "CORD2R*                5               0              0.              0.\n*                     0.              0.              1.              0.\n*                     1.              0.              0.\n";
    for (id, _, p) in &grids {
        let x = fem_pos(*p);
        if *id >= 200 {
            // System 5: z along basic y, x along basic x, so local (x, −z, y).
            let l = [x[0], -x[2], x[1]];
            deck += &format!(
                "GRID*   {id:>16}{:>16}{:>16.9E}{:>16.9E}\n*       {:>16.9E}\n",
                5, l[0], l[1], l[2]
            );
        } else if id % 2 == 0 {
            deck += &format!("GRID,{id},,{:.9E},{:.9E},{:.9E}\n", x[0], x[1], x[2]);
        } else {
            deck += &format!(
                "GRID    {id:>8}        {:>8.4}{:>8}{:>8}\n",
                x[0], "0.", "0."
            );
        }
    }
    deck += "ENDDATA\n";
    let b = &beam.base;
    let m = b.mass_kg / slinch();
    let j = b.inertia_kg_m2;
    let j_fem = [j[0][0], j[1][1], j[2][2]].map(|x| x / (slinch() * INCH * INCH));
    let a2 = [
        1.5 / m * (j_fem[1] + j_fem[2] - j_fem[0]),
        1.5 / m * (j_fem[0] + j_fem[2] - j_fem[1]),
        1.5 / m * (j_fem[0] + j_fem[1] - j_fem[2]),
    ];
    let c = fem_pos(b.cm_m);
    let mut points = Vec::new();
    for k in 0..3 {
        for s in [-1.0, 1.0] {
            let mut p = c;
            p[k] += s * a2[k].sqrt();
            points.push((m / 6.0, p));
        }
    }
    let (block, _) = fem::gpwg(0, [0.0; 3], &points, 1.0);
    let mut f06 = fem::f06(TITLE, &fem_modes(false), 8);
    let at = f06
        .find("                                              R E A L")
        .unwrap();
    f06.insert_str(at, &block);
    f06.push_str(common::solver_blocks::F06_BLOCKS[3].1);
    f06.push_str(common::solver_blocks::F06_BLOCKS[6].1);
    (deck, f06)
}

/// The shipped deck vehicle (`fin-missile-fem-deck.toml`) leaves out `[base]` and every
/// `position_m`: its base comes from the f06's grid point weight generator, its
/// positions from the bulk data, and it is the typed-position FEM vehicle again (base
/// to print precision, positions to 1e-9 m, model and margins to 1e-5).
#[test]
fn shipped_deck_vehicle_takes_base_and_positions_from_the_fem_files() {
    let (deck, f06) = shipped_deck_files();
    if std::env::var_os("FLEXMC_BLESS").is_some() {
        std::fs::write(SHIPPED_DECK, &deck).unwrap();
        std::fs::write(SHIPPED_F06, &f06).unwrap();
    }
    assert_eq!(
        std::fs::read_to_string(SHIPPED_DECK).unwrap(),
        deck,
        "FLEXMC_BLESS=1 re-records it"
    );
    assert_eq!(
        std::fs::read_to_string(SHIPPED_F06).unwrap(),
        f06,
        "FLEXMC_BLESS=1 re-records it"
    );
    let text = std::fs::read_to_string(DECK_VEHICLE).unwrap();
    assert!(!text.contains("[base]") && !text.contains("position_m"));
    let (d, typed) = (load(DECK_VEHICLE).unwrap(), load(FEM_VEHICLE).unwrap());
    let (bd, bt) = (&d.definition().base, &typed.definition().base);
    assert!(
        (bd.mass_kg - bt.mass_kg).abs() <= 1e-6 * bt.mass_kg,
        "{} vs {}",
        bd.mass_kg,
        bt.mass_kg
    );
    for k in 0..3 {
        assert!(
            (bd.cm_m[k] - bt.cm_m[k]).abs() <= 1e-6,
            "{:?} vs {:?}",
            bd.cm_m,
            bt.cm_m
        );
        for l in 0..3 {
            assert!(
                (bd.inertia_kg_m2[k][l] - bt.inertia_kg_m2[k][l]).abs()
                    <= 2e-6 * bt.inertia_kg_m2[1][1]
            );
        }
    }
    for (a, b) in d
        .definition()
        .gridpoints
        .iter()
        .zip(&typed.definition().gridpoints)
    {
        for k in 0..3 {
            assert!(
                (a.position_m[k] - b.position_m[k]).abs() <= 1e-9,
                "{}",
                a.name
            );
        }
    }
    let (df, ds, dl, dm) = differences(&d, &typed);
    println!("deck vehicle: frequencies {df:.1e}, shapes {ds:.1e}, linear model {dl:.1e}, margins {dm:.1e}");
    assert!(df <= 1e-6 && ds <= 1e-6 && dl <= 1e-5 && dm <= 1e-5);
}

/// OP2 binary output of the beam modes (inches and slinch, x aft, 4- and 8-byte words
/// in both byte orders, other tables and a matrix around the modal ones): the same
/// vehicle as the shipped punch file; MAX-normalized shapes take LAMA's generalized
/// masses.
#[test]
fn op2_of_both_byte_orders_and_word_sizes_gives_the_punch_vehicle() {
    let dir = common::scratch("modal", "op2-files");
    let punch = load(FEM_VEHICLE).unwrap();
    for (big, w) in [(false, 4), (true, 4), (false, 8), (true, 8)] {
        let p = dir.join(format!("fin-{}-{w}.op2", if big { "be" } else { "le" }));
        std::fs::write(&p, common::op2::file(&fem_modes(false), big, w)).unwrap();
        let v = load(vehicle_with(&format!("op2-{big}-{w}"), &p, &[])).unwrap();
        assert_same_vehicle(
            &format!("op2, big endian {big}, {w}-byte words"),
            &v,
            &punch,
        );
    }
    let p = dir.join("max.op2");
    std::fs::write(&p, common::op2::file(&fem_modes(true), true, 4)).unwrap();
    let v = load(vehicle_with("op2-max", &p, &[("normalization", "\"max\"")])).unwrap();
    assert_same_vehicle("op2, MAX normalization, LAMA masses", &v, &punch);
}

/// `flexmc modes import` with `base_from_gpwg` (and `bulk`) in the map writes a `[base]`
/// block equal to the deck vehicle's base, and gridpoints placed from the deck.
#[test]
fn modes_import_writes_the_base_from_the_weight_generator_and_positions_from_the_deck() {
    let dir = common::scratch("modal", "import-gpwg");
    let abs = |p: &str| Path::new(p).canonicalize().unwrap().display().to_string();
    let map = format!(
        "[modal]\nbulk = {:?}\nbase_from_gpwg = {:?}\norigin_m = [4.0, 0.0, 0.0]\nlength_unit = \"in\"\nmass_unit = \"slinch\"\naxes = [\"-x\", \"y\", \"-z\"]\ncount = 6\ndamping = 0.01\n\n[[gridpoints]]\nname = \"imu\"\nfem_grid = 205\n",
        abs(SHIPPED_DECK),
        abs(SHIPPED_F06)
    );
    let map_path = dir.join("map.toml");
    std::fs::write(&map_path, map).unwrap();
    let out = dir.join("modes.toml");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args(["modes", "import", SHIPPED_F06, "--map"])
        .arg(&map_path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    #[derive(serde::Deserialize)]
    struct Blocks {
        base: flexmc::schema::vehicle::BaseBody,
        gridpoints: Vec<flexmc::schema::vehicle::Gridpoint>,
    }
    let text = std::fs::read_to_string(&out).unwrap();
    let b: Blocks = toml::from_str(&text).unwrap();
    let deck = load(DECK_VEHICLE).unwrap();
    assert_eq!(
        b.base.mass_kg.to_bits(),
        deck.definition().base.mass_kg.to_bits()
    );
    assert_eq!(b.base.cm_m, deck.definition().base.cm_m);
    let imu = deck
        .definition()
        .gridpoints
        .iter()
        .find(|g| g.name == "imu")
        .unwrap();
    assert_eq!(b.gridpoints[0].position_m, imu.position_m);
}

/// A vehicle file copied away from its beam and FEM files: the error names the vehicle
/// file, the field that referred to the missing file, the path as written there and
/// where it was looked for (relative to the vehicle file's folder).
#[test]
fn a_copied_vehicle_names_the_field_of_its_missing_relative_file() {
    let dir = std::env::temp_dir().join(format!("flexmc-copied-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (src, field, given) in [
        (
            "dispersions/vehicles/heavy-lift-maxq.toml",
            "beam.file",
            "beams/heavy-lift-maxq.toml",
        ),
        (
            "dispersions/vehicles/fin-missile-fem.toml",
            "modal.file",
            "fem/fin-missile.pch",
        ),
    ] {
        let to = dir.join(std::path::Path::new(src).file_name().unwrap());
        std::fs::copy(src, &to).unwrap();
        let e = flexmc::model::vehicle::load(&to).unwrap_err().to_string();
        let looked = dir.join(given).display().to_string();
        for want in [
            &to.display().to_string(),
            field,
            given,
            "no such file",
            &looked,
        ] {
            assert!(e.contains(want), "expected '{want}' in: {e}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
