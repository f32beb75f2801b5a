//! A flight of mass states. A family of fin-missile states is
//! generated here by burning "propellant" out of the mid-body beam stations (mass
//! falling linearly in time; the beam re-solved per state): at a mass state's own time
//! the flight *is* that state's vehicle (bit for bit); between states the linear
//! interpolation converges at second order to the vehicle generated directly at that
//! time; mode tracking undoes permuted and sign-flipped mode files exactly and refuses
//! a mixed mode, naming both states and the mode.

mod common;

use flexmc::dynamics::linear::{assemble, LinearOptions};
use flexmc::frequency::{analysis::analyze, margins::GridOptions};
use flexmc::model::flight::Flight;
use flexmc::model::vehicle::{load, load_definition, Vehicle};
use std::path::{Path, PathBuf};

const VEHICLE: &str = "dispersions/vehicles/fin-missile.toml";
const BEAM: &str = "dispersions/vehicles/beams/fin-missile.toml";
/// Stations that lose mass, and the fraction left at t = 10 s.
const BURN_X: (f64, f64) = (1.0, 3.0);
const LEFT_AT_10: f64 = 0.55;

/// The missile at flight time t (s): mid-body station masses fall linearly to
/// LEFT_AT_10 at 10 s, the base mass by the same amount; every beam station is also a
/// gridpoint (so modes can be compared on the vehicle file alone). Returns the vehicle
/// file.
fn state(dir: &Path, t: f64) -> PathBuf {
    let f = 1.0 - (1.0 - LEFT_AT_10) * t / 10.0;
    let mut beam: toml::Table = std::fs::read_to_string(BEAM).unwrap().parse().unwrap();
    let mut lost = 0.0;
    let mut stations = Vec::new();
    for s in beam["stations"].as_array_mut().unwrap() {
        let s = s.as_table_mut().unwrap();
        let x = s["x_m"].as_float().unwrap();
        stations.push((s["name"].as_str().unwrap().to_string(), x));
        if x >= BURN_X.0 && x <= BURN_X.1 {
            let m = s["mass_kg"].as_float().unwrap();
            lost += m * (1.0 - f);
            s.insert("mass_kg".into(), toml::Value::Float(m * f));
        }
    }
    let tag = format!("t{:07.3}", t);
    let beam_file = dir.join(format!("beam-{tag}.toml"));
    std::fs::write(&beam_file, toml::to_string(&beam).unwrap()).unwrap();
    let mut v: toml::Table = std::fs::read_to_string(VEHICLE).unwrap().parse().unwrap();
    let bt = v["beam"].as_table_mut().unwrap();
    bt.insert(
        "file".into(),
        toml::Value::String(beam_file.display().to_string()),
    );
    // Two bending pairs: the third pair and the torsion mode trade places as the
    // mid-body lightens (a change of the kept set, which tracking refuses).
    bt.insert("modes".into(), toml::Value::Integer(4));
    let base = v["base"].as_table_mut().unwrap();
    let m = base["mass_kg"].as_float().unwrap();
    base.insert("mass_kg".into(), toml::Value::Float(m - lost));
    let gps = v["gridpoints"].as_array_mut().unwrap();
    for (name, x) in stations {
        let mut g = toml::Table::new();
        g.insert("name".into(), toml::Value::String(format!("st_{name}")));
        g.insert("station".into(), toml::Value::String(name));
        g.insert(
            "position_m".into(),
            toml::Value::Array(vec![x.into(), 0.0.into(), 0.0.into()]),
        );
        gps.push(toml::Value::Table(g));
    }
    let p = dir.join(format!("missile-{tag}.toml"));
    std::fs::write(&p, toml::to_string(&v).unwrap()).unwrap();
    p
}

/// A flight file over the given (t, vehicle file) states.
fn flight_file(dir: &Path, name: &str, states: &[(f64, PathBuf)]) -> PathBuf {
    let mut s = format!("name = \"{name}\"\n");
    for (t, p) in states {
        s.push_str(&format!(
            "\n[[mass_states]]\nt_s = {t:?}\nvehicle = {:?}\n",
            p.display().to_string()
        ));
    }
    let p = dir.join(format!("flight-{name}.toml"));
    std::fs::write(&p, s).unwrap();
    p
}

/// Every margin the analysis reports (loops, disk, mode peaks), in order.
fn margins(v: &Vehicle) -> Vec<f64> {
    let ctrl = v.control().unwrap().clone();
    let r = analyze(
        &v.condition(0).unwrap().with_control(&ctrl),
        Default::default(),
        &GridOptions::default(),
    )
    .unwrap();
    let mut out = Vec::new();
    for l in &r.loops {
        let c = &l.classical;
        out.extend(
            [
                c.gm_high_all_db,
                c.pm_deg,
                c.pm_freq_hz,
                c.gm_high_all_freq_hz,
            ]
            .into_iter()
            .flatten(),
        );
        out.extend([l.disk.alpha, l.disk.freq_hz]);
    }
    // Mode peaks by (loop, mode): a degenerate pitch/yaw pair may be listed in either
    // order.
    let mut modes: Vec<_> = r.modes.iter().collect();
    modes.sort_by(|a, b| (&a.loop_name, &a.mode).cmp(&(&b.loop_name, &b.mode)));
    out.extend(modes.iter().flat_map(|m| [m.freq_hz, m.peak_gain_db]));
    out
}

#[test]
fn at_a_mass_state_time_the_flight_is_that_state_bit_for_bit() {
    let dir = common::scratch("flight", "exact-at-states");
    let states: Vec<(f64, PathBuf)> = [0.0, 4.0, 10.0]
        .iter()
        .map(|&t| (t, state(&dir, t)))
        .collect();
    let f = Flight::load(&flight_file(&dir, "three", &states)).unwrap();
    println!("tracking MAC per state: {:?}", f.tracking_mac);
    for (t, p) in &states {
        let (a, b) = (f.vehicle_at(*t).unwrap(), load(p).unwrap());
        let (la, lb) = (
            assemble(&a.condition(0).unwrap(), LinearOptions::default()).unwrap(),
            assemble(&b.condition(0).unwrap(), LinearOptions::default()).unwrap(),
        );
        // The same matrices up to the sign of a modal coordinate (tracking aligns each
        // state's mode signs with the first state's), bit for bit in magnitude.
        let abs =
            |m: &nalgebra::DMatrix<f64>| m.iter().map(|x| x.abs().to_bits()).collect::<Vec<_>>();
        for (x, y) in [
            (&la.a, &lb.a),
            (&la.b, &lb.b),
            (&la.c, &lb.c),
            (&la.d, &lb.d),
            (&la.e, &lb.e),
        ] {
            assert_eq!(abs(x), abs(y), "t = {t}");
        }
        let (ma, mb) = (margins(&a), margins(&b));
        assert_eq!(
            ma.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            mb.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "t = {t}"
        );
    }
    // Between states it is neither: the mass moves linearly.
    let mid = f.vehicle_at(2.0).unwrap();
    let (m0, m4) = (
        load(&states[0].1).unwrap().m_total,
        load(&states[1].1).unwrap().m_total,
    );
    assert!((mid.m_total - 0.5 * (m0 + m4)).abs() < 1e-9 * m0);
    // Outside the states: refused.
    let e = f.vehicle_at(10.5).unwrap_err().to_string();
    assert!(e.contains("outside the mass states' 0..10 s"), "{e}");
}

/// The vehicle between two states against the vehicle generated directly at that time:
/// the error of linear interpolation falls as h² when the state spacing h halves.
#[test]
fn interpolation_between_states_converges_at_second_order() {
    let dir = common::scratch("flight", "convergence");
    let t_mid = 5.0;
    let truth = margins(&load(state(&dir, t_mid)).unwrap());
    let mut errs = Vec::new();
    for h in [4.0, 2.0, 1.0] {
        let (a, b) = (t_mid - h / 2.0, t_mid + h / 2.0);
        let f = Flight::load(&flight_file(
            &dir,
            &format!("h{h}"),
            &[(a, state(&dir, a)), (b, state(&dir, b))],
        ))
        .unwrap();
        let m = margins(&f.vehicle_at(t_mid).unwrap());
        let e = m
            .iter()
            .zip(&truth)
            .map(|(x, y)| (x - y).abs() / y.abs().max(1e-3))
            .fold(0.0, f64::max);
        errs.push(e);
    }
    let change = {
        let (m0, m1) = (
            margins(&load(state(&dir, 3.0)).unwrap()),
            margins(&load(state(&dir, 7.0)).unwrap()),
        );
        m0.iter()
            .zip(&m1)
            .map(|(x, y)| (x - y).abs() / y.abs().max(1e-3))
            .fold(0.0, f64::max)
    };
    println!(
        "margins at t = 5 s, interpolated vs generated: h = 4 s {:.2e}, 2 s {:.2e}, 1 s {:.2e} (ratios {:.2}, {:.2}); change between the h = 4 s states {change:.2e}",
        errs[0],
        errs[1],
        errs[2],
        errs[0] / errs[1],
        errs[1] / errs[2]
    );
    assert!(
        errs[0] < change,
        "interpolation error above the change between the states"
    );
    for k in 0..2 {
        let r = errs[k] / errs[k + 1];
        assert!(r > 3.0 && r < 5.5, "order: ratio {r} (second order: 4)");
    }
}

/// The definition of `p` with its modes permuted and some signs flipped, written out
/// as explicit [[modes]] / gridpoint rows.
fn scrambled(
    p: &Path,
    out: &Path,
    perm: &[usize],
    flip: &[usize],
    mix: Option<(usize, usize)>,
) -> PathBuf {
    let mut d = load_definition(p).unwrap();
    let modes = d.modes.clone();
    d.modes = perm.iter().map(|&j| modes[j].clone()).collect();
    for g in &mut d.gridpoints {
        g.station = None;
        for rows in [&mut g.phi, &mut g.psi] {
            for row in rows.iter_mut() {
                let old = row.clone();
                *row = perm
                    .iter()
                    .map(|&j| {
                        let s = if flip.contains(&j) { -1.0 } else { 1.0 };
                        let x = match mix {
                            Some((a, b)) if j == a => {
                                (old[a] + old[b]) * std::f64::consts::FRAC_1_SQRT_2
                            }
                            _ => old[j],
                        };
                        s * x
                    })
                    .collect();
            }
        }
    }
    std::fs::write(out, toml::to_string(&d).unwrap()).unwrap();
    out.to_path_buf()
}

#[test]
fn mode_tracking_undoes_permuted_and_sign_flipped_modes_and_refuses_a_mixed_one() {
    let dir = common::scratch("flight", "tracking");
    let (a, b) = (state(&dir, 0.0), state(&dir, 10.0));
    let plain = Flight::load(&flight_file(
        &dir,
        "plain",
        &[(0.0, a.clone()), (10.0, b.clone())],
    ))
    .unwrap();
    let perm = [3, 0, 1, 2];
    let s = scrambled(&b, &dir.join("scrambled.toml"), &perm, &[0, 2], None);
    let f = Flight::load(&flight_file(
        &dir,
        "scrambled",
        &[(0.0, a.clone()), (10.0, s)],
    ))
    .unwrap();
    println!("MAC, beam stations: {:?}", plain.tracking_mac);
    println!(
        "MAC, gridpoints of the scrambled file: {:?}",
        f.tracking_mac
    );
    // Between the states (and in the tracked form of the last one, which the
    // interpolation uses; at its own time each state is its file, in its file's order)
    // the scrambled flight is the plain one, bit for bit.
    let tracked = |fl: &Flight| fl.states[1].2.clone();
    for t in [0.0, 3.3, 9.99, 10.0] {
        let (x, y) = if t == 10.0 {
            (tracked(&plain), tracked(&f))
        } else {
            (plain.definition_at(t).unwrap(), f.definition_at(t).unwrap())
        };
        assert_eq!(
            serde_json::to_string(&x.modes).unwrap(),
            serde_json::to_string(&y.modes).unwrap(),
            "t = {t}"
        );
        for (g, h) in x.gridpoints.iter().zip(&y.gridpoints) {
            assert_eq!((&g.phi, &g.psi), (&h.phi, &h.psi), "t = {t}, {}", g.name);
        }
    }
    // Two modes mixed 45°: neither matches well; refused naming the states and the mode.
    let bad = scrambled(
        &b,
        &dir.join("mixed.toml"),
        &[0, 1, 2, 3],
        &[],
        Some((0, 2)),
    );
    let e = Flight::load(&flight_file(
        &dir,
        "mixed",
        &[(0.0, a.clone()), (10.0, bad)],
    ))
    .unwrap_err()
    .to_string();
    println!("{e}");
    assert!(
        e.contains("missile-t000.000.toml (t = 0 s)")
            && e.contains("mixed.toml (t = 10 s)")
            && e.contains("no partner with MAC"),
        "{e}"
    );
    // A state that differs in more than numbers.
    let mut d = load_definition(&b).unwrap();
    let k = d
        .gridpoints
        .iter()
        .position(|g| g.name == "st_x100")
        .unwrap();
    d.gridpoints[k].name = "renamed".into();
    for g in &mut d.gridpoints {
        g.station = None;
    }
    let r = dir.join("renamed.toml");
    std::fs::write(&r, toml::to_string(&d).unwrap()).unwrap();
    let e = Flight::load(&flight_file(&dir, "renamed", &[(0.0, a), (10.0, r)]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(&format!("gridpoints[{k}].name")) && e.contains("more than numbers"),
        "{e}"
    );
}

/// `flexmc margins FLIGHT --times a:step:b --out` writes one block per time with a
/// t_s column; `show --t` names the time; a vehicle file refuses --t.
#[test]
fn margins_over_flight_times_from_the_command_line() {
    let dir = common::scratch("flight", "cli");
    let states: Vec<(f64, PathBuf)> = [0.0, 10.0].iter().map(|&t| (t, state(&dir, t))).collect();
    let f = flight_file(&dir, "cli", &states);
    let out = dir.join("m.parquet");
    let run = |args: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexmc"))
            .args(args)
            .output()
            .unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).to_string(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let fs = f.display().to_string();
    let (ok, so, se) = run(&[
        "margins",
        &fs,
        "--times",
        "0:2.5:10",
        "--brief",
        "--out",
        &out.display().to_string(),
    ]);
    assert!(ok, "{se}");
    assert_eq!(so.matches("== t = ").count(), 5, "{so}");
    // Three loops per time.
    assert!(se.contains("m.parquet (15 rows)"), "{se}");
    let (ok, so, se) = run(&["show", &fs, "--t", "7.5"]);
    assert!(ok && so.contains("@ t = 7.5 s"), "{so}{se}");
    let (ok, _, se) = run(&["show", &fs]);
    assert!(!ok && se.contains("give the flight time with --t"), "{se}");
    let (ok, _, se) = run(&["show", VEHICLE, "--t", "3"]);
    assert!(!ok && se.contains("--t is for flight definitions"), "{se}");
}

/// `[trajectory]`: the flight condition against time from a table. Between rows the
/// columns are linear in time; at a mass state's time the vehicle is that state's file
/// with its condition set to the table's row, bit for bit; a misspelt column, a time
/// outside the table and a non-increasing time column are refused.
#[test]
fn a_trajectory_table_sets_the_condition_at_every_time() {
    let dir = common::scratch("flight", "trajectory");
    let (a, b) = (state(&dir, 0.0), state(&dir, 10.0));
    let rows = [
        (0.0, 700.0, 200e3, -3000.0, 9.0, 1.90),
        (5.0, 800.0, 266e3, -4000.0, 10.0, 1.94),
        (10.0, 900.0, 240e3, -4500.0, 10.5, 1.98),
    ];
    let write_table = |name: &str, header: &str, rows: &[(f64, f64, f64, f64, f64, f64)]| {
        let mut csv = format!("{header}\n");
        for r in rows {
            csv.push_str(&format!(
                "{},{},{},{},{},{}\n",
                r.0, r.1, r.2, r.3, r.4, r.5
            ));
        }
        let p = dir.join(name);
        std::fs::write(&p, csv).unwrap();
        p
    };
    let header = "t_s,velocity_m_s,dynamic_pressure_pa,axial_force_other_n,cn_alpha,cp_x_m";
    let flight = |name: &str, table: &Path| {
        let mut s = format!(
            "name = \"{name}\"\n[trajectory]\nfile = {:?}\n",
            table.display().to_string()
        );
        for (t, p) in [(0.0, &a), (10.0, &b)] {
            s.push_str(&format!(
                "\n[[mass_states]]\nt_s = {t:?}\nvehicle = {:?}\n",
                p.display().to_string()
            ));
        }
        let p = dir.join(format!("flight-{name}.toml"));
        std::fs::write(&p, s).unwrap();
        p
    };
    let table = write_table("traj.csv", header, &rows);
    let f = Flight::load(&flight("traj", &table)).unwrap();
    let v = f.vehicle_at(2.5).unwrap();
    assert_eq!(v.definition().conditions.len(), 1);
    let c = &v.definition().conditions[0];
    let aero = c.aero.as_ref().unwrap();
    assert_eq!(
        (c.velocity_m_s, c.dynamic_pressure_pa, c.axial_force_other_n),
        (750.0, 233e3, -3500.0)
    );
    assert_eq!(
        (aero.cn_alpha, aero.cp_m.unwrap()[0]),
        (Some(9.5), 0.5 * (1.90 + 1.94))
    );
    // At a mass state: its file with the row's condition, bit for bit.
    let mut d = load_definition(&a).unwrap();
    let c0 = &mut d.conditions[0];
    c0.name = "t=0s".into();
    c0.velocity_m_s = 700.0;
    c0.dynamic_pressure_pa = 200e3;
    c0.axial_force_other_n = -3000.0;
    let ae = c0.aero.as_mut().unwrap();
    ae.cn_alpha = Some(9.0);
    ae.cp_m = Some([1.90, ae.cp_m.unwrap()[1], ae.cp_m.unwrap()[2]]);
    d.conditions.truncate(1);
    let want = Vehicle::new(d, "edited").unwrap();
    let got = f.vehicle_at(0.0).unwrap();
    assert_eq!(
        margins(&got)
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>(),
        margins(&want)
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    );
    // Refusals.
    let bad = write_table("alpha.csv", &header.replace("cp_x_m", "alpha_deg"), &rows);
    let e = Flight::load(&flight("alpha", &bad))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("alpha_deg") && e.contains("unknown trajectory column"),
        "{e}"
    );
    let bad = write_table("mach.csv", &header.replace("cp_x_m", "mach"), &rows);
    let e = Flight::load(&flight("mach", &bad)).unwrap_err().to_string();
    assert!(e.contains("mach") && e.contains("[aero_table]"), "{e}");
    let mut back = rows;
    back[2].0 = 4.0;
    let bad = write_table("back.csv", header, &back);
    let e = Flight::load(&flight("back", &bad)).unwrap_err().to_string();
    assert!(
        e.contains("t_s") && e.contains("strictly increasing"),
        "{e}"
    );
    let short = write_table("short.csv", header, &rows[..2]);
    let e = Flight::load(&flight("short", &short))
        .unwrap()
        .vehicle_at(7.0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("outside the trajectory's 0..5 s"), "{e}");
    // A density column reaches the condition, linear in time like the others; a
    // non-positive density is refused naming the row.
    let dens = write_table(
        "density.csv",
        &header.replace("cp_x_m", "density_kg_m3"),
        &rows.map(|r| (r.0, r.1, r.2, r.3, r.4, 0.5 - 0.04 * r.0)),
    );
    let v = Flight::load(&flight("density", &dens))
        .unwrap()
        .vehicle_at(2.5)
        .unwrap();
    let c = &v.definition().conditions[0];
    assert_eq!(c.density_kg_m3, Some(0.5 - 0.04 * 2.5));
    assert_eq!(v.condition(0).unwrap().density_kg_m3(), Some(0.4));
    let mut neg = rows.map(|r| (r.0, r.1, r.2, r.3, r.4, 0.3));
    neg[1].5 = 0.0;
    let bad = write_table(
        "density0.csv",
        &header.replace("cp_x_m", "density_kg_m3"),
        &neg,
    );
    let e = Flight::load(&flight("density0", &bad))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("density_kg_m3") && e.contains("row 3") && e.contains("positive"),
        "{e}"
    );
}

/// Studies over flight time: `[[conditions]] flight = …, times_s = "0,5,10"` analyses
/// every sample at every time with the same draws. At the mass states' own times the
/// margins rows equal, bit for bit, those of a study over the states' vehicle files
/// with the same dispersions and seed (the draws of a sample are the same at every
/// time); the dataset's margins_envelopes (count, min, max, mean per loop, metric and
/// time) equal the statistics computed here from the margins table; a requirement with
/// `t_range_s` judges each sample on its worst value over those times only.
#[test]
fn a_study_over_flight_times_is_the_state_studies_at_their_times() {
    use arrow_array::cast::AsArray;
    use arrow_array::types::{Float64Type, UInt64Type};
    use arrow_array::Array;
    let dir = common::scratch("flight", "study");
    let states: Vec<(f64, PathBuf)> = [0.0, 10.0].iter().map(|&t| (t, state(&dir, t))).collect();
    let f = flight_file(&dir, "ascent", &states);
    let disp = r#"
[analysis]
margins = true

[output]
chunk_samples = 8

[[dispersions]]
target = "base.mass_kg"
dist = "normal"
three_sigma = 0.03
apply = "relative"

[[dispersions]]
target = "modes[bend_pitch1].freq_hz"
dist = "uniform"
lower = -0.05
upper = 0.05
apply = "relative"

[[requirements]]
name = "pm-late"
metric = "pm_deg"
comparator = ">="
limit = 20.0
probability = 0.9
confidence = 0.9
t_range_s = [5.0, 10.0]
"#;
    let flight_study = dir.join("flight-study.toml");
    std::fs::write(
        &flight_study,
        format!(
            "name = \"fs\"\nsamples = 20\nseed = 7\n\n[[conditions]]\nflight = {:?}\ntimes_s = \"0:5:10\"\n{disp}",
            f.display().to_string()
        ),
    )
    .unwrap();
    let mut conds = String::new();
    for (_, p) in &states {
        conds.push_str(&format!(
            "\n[[conditions]]\nvehicle = {:?}\n",
            p.display().to_string()
        ));
    }
    let plain_study = dir.join("plain-study.toml");
    std::fs::write(
        &plain_study,
        format!(
            "name = \"ps\"\nsamples = 20\nseed = 7\n{conds}{}",
            disp.replace("t_range_s = [5.0, 10.0]\n", "")
        ),
    )
    .unwrap();
    let (fo, po) = (dir.join("fds"), dir.join("pds"));
    for (s, o) in [(&flight_study, &fo), (&plain_study, &po)] {
        let (ok, _, se) = common::flexmc_run(&[s.to_str().unwrap(), "--out", o.to_str().unwrap()]);
        assert!(ok, "{se}");
    }
    let read = |d: &Path, t: &str| flexmc::dataset::table::read_parts(&d.join(t)).unwrap();
    let fm = read(&fo, "margins");
    let pm = read(&po, "margins");
    // Rows as (sample, t or condition index, loop) → pm_deg, gm_high_all_db, disk_alpha.
    let metrics = ["pm_deg", "gm_high_all_db", "disk_alpha", "cl_max_real_1_s"];
    let rows = |bs: &[arrow_array::RecordBatch], timed: bool| {
        let mut out = Vec::new();
        for b in bs {
            let id = b
                .column_by_name("sample_id")
                .unwrap()
                .as_primitive::<UInt64Type>();
            let lp = b.column_by_name("loop").unwrap().as_string::<i32>();
            let key: Vec<f64> = if timed {
                let t = b
                    .column_by_name("t_s")
                    .unwrap()
                    .as_primitive::<Float64Type>();
                (0..b.num_rows()).map(|r| t.value(r)).collect()
            } else {
                // The plain study's two conditions (both named as the file's) are the
                // 0-s and 10-s states, in order: three loop rows each per sample.
                (0..b.num_rows())
                    .map(|r| if r % 6 < 3 { 0.0 } else { 10.0 })
                    .collect()
            };
            for r in 0..b.num_rows() {
                let vals: Vec<Option<f64>> = metrics
                    .iter()
                    .map(|m| {
                        let c = b.column_by_name(m).unwrap().as_primitive::<Float64Type>();
                        (!c.is_null(r)).then(|| c.value(r))
                    })
                    .collect();
                out.push((id.value(r), key[r], lp.value(r).to_string(), vals));
            }
        }
        out
    };
    let fr = rows(&fm, true);
    let pr = rows(&pm, false);
    assert_eq!(
        fr.len(),
        21 * 3 * 3,
        "21 samples (nominal included) × 3 times × 3 loops"
    );
    let at_states: Vec<_> = fr.iter().filter(|r| r.1 != 5.0).cloned().collect();
    assert_eq!(at_states.len(), pr.len());
    let mut compared = 0;
    for (a, b) in at_states.iter().zip(&pr) {
        assert_eq!((a.0, a.1, &a.2), (b.0, b.1, &b.2));
        for (x, y) in a.3.iter().zip(&b.3) {
            assert_eq!(x.map(f64::to_bits), y.map(f64::to_bits), "{a:?} vs {b:?}");
            compared += 1;
        }
    }
    println!("{compared} margins values at the mass-state times equal bit for bit");
    // Envelopes against the margins table (dispersed samples only).
    let env = read(&fo, "margins_envelopes");
    let mut checked = 0;
    for b in &env {
        let lp = b.column_by_name("loop").unwrap().as_string::<i32>();
        let metric = b.column_by_name("metric").unwrap().as_string::<i32>();
        let t = b
            .column_by_name("t_s")
            .unwrap()
            .as_primitive::<Float64Type>();
        let count = b
            .column_by_name("count")
            .unwrap()
            .as_primitive::<UInt64Type>();
        let col = |n: &str| {
            b.column_by_name(n)
                .unwrap()
                .as_primitive::<Float64Type>()
                .clone()
        };
        let (mn, mx, mean) = (col("min"), col("max"), col("mean"));
        for r in 0..b.num_rows() {
            let Some(k) = metrics.iter().position(|m| *m == metric.value(r)) else {
                continue;
            };
            let vals: Vec<f64> = fr
                .iter()
                .filter(|x| x.0 > 0 && x.1 == t.value(r) && x.2 == lp.value(r))
                .filter_map(|x| x.3[k])
                .filter(|v| v.is_finite())
                .collect();
            assert_eq!(
                count.value(r),
                vals.len() as u64,
                "{} {} {}",
                lp.value(r),
                metric.value(r),
                t.value(r)
            );
            if vals.is_empty() {
                continue;
            }
            let lo = vals.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let m = vals.iter().sum::<f64>() / vals.len() as f64;
            assert_eq!(mn.value(r), lo);
            assert_eq!(mx.value(r), hi);
            assert!((mean.value(r) - m).abs() <= 1e-12 * m.abs().max(1.0));
            checked += 1;
        }
    }
    assert!(checked >= 3 * 3 * 3, "{checked}");
    // t_range_s = [5, 10]: each sample's worst PM over those times, not over 0 s.
    let ds = flexmc::dataset::integrity::Dataset::open(&fo, false).unwrap();
    let (_, sf) = flexmc::stats::check::load(&ds, None).unwrap();
    let v = flexmc::stats::check::check(&ds, &sf.requirements).unwrap();
    let worst_late: Vec<(u64, f64)> = (1..=20)
        .map(|id| {
            let w = fr
                .iter()
                .filter(|x| x.0 == id && x.1 >= 5.0)
                .filter_map(|x| x.3[0])
                .fold(f64::INFINITY, f64::min);
            (id, w)
        })
        .collect();
    let mut got = v[0].samples.clone();
    got.sort_by_key(|s| s.0);
    assert_eq!(got, worst_late);
    // summary: one value per sample (its smallest PM over all times), and the flight
    // time of the smallest of them.
    let rep = flexmc::stats::check::summary_report(&ds, &["pm_deg".to_string()], 3).unwrap();
    for m in &rep.metrics {
        let rows: Vec<_> = fr
            .iter()
            .filter(|x| x.0 > 0 && x.2 == m.loop_name)
            .collect();
        let per_sample = |id: u64| {
            rows.iter()
                .filter(|x| x.0 == id)
                .filter_map(|x| x.3[0].map(|v| (v, x.1)))
                .fold(
                    (f64::INFINITY, f64::NAN),
                    |a, b| if b.0 < a.0 { b } else { a },
                )
        };
        let worst: Vec<(f64, f64)> = (1..=20).map(per_sample).collect();
        assert_eq!(m.summary.count, 20);
        let lo = worst.iter().fold(
            (f64::INFINITY, f64::NAN),
            |a, b| if b.0 < a.0 { *b } else { a },
        );
        assert_eq!(m.summary.min, lo.0);
        assert_eq!(m.worst_t_s, Some(lo.1), "{}", m.loop_name);
    }
    // A flight condition without times, and with a repeated time: refused.
    let refused = |name: &str, times: &str| {
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(
            &p,
            format!(
                "name = \"b\"\nsamples = 2\nseed = 1\n\n[[conditions]]\nflight = {:?}\n{times}\n{disp}",
                f.display().to_string()
            ),
        )
        .unwrap();
        let out = dir.join(format!("{name}-ds"));
        let (ok, _, se) =
            common::flexmc_run(&[p.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(!ok, "{name} ran");
        se
    };
    let se = refused("no-times", "");
    assert!(se.contains("conditions[0].times_s"), "{se}");
    let se = refused("twice", "times_s = \"0,5,5\"");
    assert!(se.contains("times must increase"), "{se}");
}

/// `[schedule]`: gains against flight time or dynamic pressure. At t = 5 s between
/// rows at 0 and 10 s the pitch kp is the rows' midpoint, and the margins equal those
/// of the unscheduled flight's vehicle with that kp written in by hand (bit for bit);
/// a schedule on dynamic pressure reads the vehicle's condition; an unknown parameter
/// column and a wrong first column are refused, naming them.
#[test]
fn a_gain_schedule_sets_the_gains_at_every_time() {
    let dir = common::scratch("flight", "schedule");
    let states: Vec<(f64, PathBuf)> = [0.0, 10.0].iter().map(|&t| (t, state(&dir, t))).collect();
    let plain = flight_file(&dir, "plain", &states);
    let base = Flight::load(&plain).unwrap();
    let v5 = base.vehicle_at(5.0).unwrap();
    let kp0 = v5.definition().control.as_ref().unwrap().loops[0].kp;
    let axis = format!(
        "{:?}",
        v5.definition().control.as_ref().unwrap().loops[0].axis
    )
    .to_lowercase();
    let (ka, kb) = (0.8 * kp0, 1.3 * kp0);
    let with_schedule = |name: &str, table: &str| {
        let csv = dir.join(format!("{name}.csv"));
        std::fs::write(&csv, table).unwrap();
        let text = std::fs::read_to_string(&plain).unwrap();
        let f = dir.join(format!("flight-{name}.toml"));
        std::fs::write(
            &f,
            format!(
                "{text}\n[schedule]\nfile = {:?}\n",
                csv.display().to_string()
            ),
        )
        .unwrap();
        Flight::load(&f)
    };
    let fl = with_schedule(
        "t",
        &format!("t_s,control.loops[{axis}].kp\n0.0,{ka:?}\n10.0,{kb:?}\n"),
    )
    .unwrap();
    let v = fl.vehicle_at(5.0).unwrap();
    assert_eq!(
        v.definition().control.as_ref().unwrap().loops[0].kp,
        0.5 * ka + 0.5 * kb
    );
    let mut by_hand = v5.definition().clone();
    by_hand.control.as_mut().unwrap().loops[0].kp = 0.5 * ka + 0.5 * kb;
    let by_hand = Vehicle::new(by_hand, "by hand".to_string()).unwrap();
    let (a, b) = (margins(&v), margins(&by_hand));
    assert_eq!(a, b);
    assert_ne!(a, margins(&v5), "the schedule changed the margins");
    // On dynamic pressure: the condition's q (constant here) at the rows' midpoint.
    let q = v5.definition().conditions[0].dynamic_pressure_pa;
    let fq = with_schedule(
        "q",
        &format!(
            "dynamic_pressure_pa,control.loops[{axis}].kp\n{:?},{ka:?}\n{:?},{kb:?}\n",
            q - 100.0,
            q + 100.0
        ),
    )
    .unwrap();
    let kq = fq
        .vehicle_at(5.0)
        .unwrap()
        .definition()
        .control
        .as_ref()
        .unwrap()
        .loops[0]
        .kp;
    assert!((kq - 0.5 * (ka + kb)).abs() <= 1e-12 * kq.abs(), "{kq}");
    let e = with_schedule("bad", "t_s,control.loops[sideways].kp\n0,1\n10,2\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("control.loops[sideways].kp") && e.contains("no element named 'sideways'"),
        "{e}"
    );
    let e = with_schedule("bad2", "time,control.loops[0].kp\n0,1\n10,2\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("time") && e.contains("t_s or dynamic_pressure_pa"),
        "{e}"
    );
    let short = with_schedule(
        "short",
        &format!("t_s,control.loops[{axis}].kp\n0.0,1.0\n4.0,2.0\n"),
    )
    .unwrap();
    let e = short.vehicle_at(5.0).unwrap_err().to_string();
    assert!(e.contains("outside the schedule"), "{e}");
}

/// `[aero_table]`: aero coefficients against Mach, the trajectory giving Mach against
/// time: at 2.5 s (Mach 0.875, between the table's 0.5 and 1.0 rows) and 5 s (Mach
/// 1.25, between 1.0 and 3.0) the condition has the hand-interpolated coefficients; a
/// coefficient in both tables, a Mach outside the table and an unknown column are
/// refused.
#[test]
fn aero_coefficients_follow_mach_along_the_trajectory() {
    let dir = common::scratch("flight", "aero_table");
    let (a, b) = (state(&dir, 0.0), state(&dir, 10.0));
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let traj = write(
        "traj.csv",
        "t_s,velocity_m_s,dynamic_pressure_pa,mach\n0,700,200000,0.5\n10,900,240000,2.0\n",
    );
    let flight = |name: &str, traj: &Path, aero: &Path| {
        let mut s = format!(
            "name = \"{name}\"\n[trajectory]\nfile = {:?}\n[aero_table]\nfile = {:?}\n",
            traj.display().to_string(),
            aero.display().to_string()
        );
        for (t, p) in [(0.0, &a), (10.0, &b)] {
            s.push_str(&format!(
                "\n[[mass_states]]\nt_s = {t:?}\nvehicle = {:?}\n",
                p.display().to_string()
            ));
        }
        let p = dir.join(format!("flight-{name}.toml"));
        std::fs::write(&p, s).unwrap();
        Flight::load(&p)
    };
    let aero = write(
        "aero.csv",
        "mach,cn_alpha,cp_x_m\n0.5,8,1.8\n1.0,12,1.9\n3.0,10,2.0\n",
    );
    let f = flight("ok", &traj, &aero).unwrap();
    for (t, cn, cp) in [(2.5, 11.0, 1.875), (5.0, 11.75, 1.9125)] {
        let v = f.vehicle_at(t).unwrap();
        let ae = v.definition().conditions[0].aero.clone().unwrap();
        let (got_cn, got_cp) = (ae.cn_alpha.unwrap(), ae.cp_m.unwrap()[0]);
        println!("t = {t} s: cn_alpha {got_cn} (by hand {cn}), cp_x {got_cp} (by hand {cp})");
        assert!((got_cn - cn).abs() <= 1e-12 * cn && (got_cp - cp).abs() <= 1e-12 * cp);
    }
    let both = write(
        "both.csv",
        "t_s,velocity_m_s,dynamic_pressure_pa,mach,cn_alpha\n0,700,200000,0.5,9\n10,900,240000,2.0,9\n",
    );
    let e = flight("both", &both, &aero).unwrap_err().to_string();
    assert!(e.contains("cn_alpha is given by both"), "{e}");
    let narrow = write("narrow.csv", "mach,cn_alpha\n0.5,8\n1.5,12\n");
    let e = flight("narrow", &traj, &narrow)
        .unwrap()
        .vehicle_at(8.0)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("Mach 1.7") && e.contains("outside the table's 0.5..1.5"),
        "{e}"
    );
    let odd = write("odd.csv", "mach,cl_beta\n0.5,8\n1.5,12\n");
    let e = flight("odd", &traj, &odd).unwrap_err().to_string();
    assert!(
        e.contains("cl_beta") && e.contains("unknown aero column"),
        "{e}"
    );
}

/// `interpolate_in = "propellant"`: with the vehicle mass falling as (t/10)² (a
/// throttle-up), at 5 s a quarter of the propellant between the states is burnt, so the
/// vehicle is the time-interpolated one at 2.5 s (every number to 1e-12); the
/// trajectory's mass must match each state's total mass, and a mass column without
/// propellant interpolation is refused.
#[test]
fn interpolation_in_propellant_consumed_follows_the_burnt_mass() {
    let dir = common::scratch("flight", "propellant");
    let (a, b) = (state(&dir, 0.0), state(&dir, 10.0));
    let (ma, mb) = (load(&a).unwrap().m_total, load(&b).unwrap().m_total);
    let mut csv = String::from("t_s,velocity_m_s,dynamic_pressure_pa,mass_kg\n");
    for i in 0..=10 {
        let t = i as f64;
        csv.push_str(&format!(
            "{t:?},800.0,266000.0,{:?}\n",
            ma - (ma - mb) * (t / 10.0).powi(2)
        ));
    }
    let traj = dir.join("traj.csv");
    std::fs::write(&traj, &csv).unwrap();
    let flight = |name: &str, extra: &str, traj: &Path| {
        let mut s = format!(
            "name = \"{name}\"\n{extra}\n[trajectory]\nfile = {:?}\n",
            traj.display().to_string()
        );
        for (t, p) in [(0.0, &a), (10.0, &b)] {
            s.push_str(&format!(
                "\n[[mass_states]]\nt_s = {t:?}\nvehicle = {:?}\n",
                p.display().to_string()
            ));
        }
        let p = dir.join(format!("flight-{name}.toml"));
        std::fs::write(&p, s).unwrap();
        Flight::load(&p)
    };
    let fp = flight("p", "interpolate_in = \"propellant\"", &traj).unwrap();
    let by_time = flight_file(&dir, "time", &[(0.0, a.clone()), (10.0, b.clone())]);
    let ft = Flight::load(&by_time).unwrap();
    let numbers = |d: &flexmc::schema::vehicle::VehicleFile| {
        let mut out = Vec::new();
        fn walk(v: &serde_json::Value, out: &mut Vec<f64>) {
            match v {
                serde_json::Value::Number(n) => out.push(n.as_f64().unwrap()),
                serde_json::Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
                serde_json::Value::Object(m) => m.values().for_each(|x| walk(x, out)),
                _ => {}
            }
        }
        walk(&serde_json::to_value(d).unwrap(), &mut out);
        out
    };
    let (p5, t25) = (
        fp.definition_at(5.0).unwrap(),
        ft.definition_at(2.5).unwrap(),
    );
    let (x, y) = (numbers(&p5), numbers(&t25));
    assert_eq!(x.len(), y.len());
    let worst = x
        .iter()
        .zip(&y)
        .map(|(p, q)| (p - q).abs() / q.abs().max(1e-300).max(1.0))
        .fold(0.0, f64::max);
    println!("propellant at 5 s vs time at 2.5 s: largest difference {worst:.1e}");
    assert!(worst <= 1e-12, "{worst}");
    assert_ne!(
        numbers(&ft.definition_at(5.0).unwrap()),
        x,
        "time interpolation differs"
    );
    // The trajectory's mass must be the states' own.
    let off = dir.join("off.csv");
    std::fs::write(
        &off,
        csv.replacen(&format!("{ma:?}"), &format!("{:?}", ma * 1.01), 1),
    )
    .unwrap();
    let e = flight("off", "interpolate_in = \"propellant\"", &off)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("mass_states[0]") && e.contains("must agree"),
        "{e}"
    );
    let e = flight("plain", "", &traj).unwrap_err().to_string();
    assert!(e.contains("mass_kg") && e.contains("propellant"), "{e}");
}

/// Trajectory columns for thrust and the eq. (36) matrices: a `throttle` fraction
/// scales every effector's thrust, a definition-path column (`effectors[engine].
/// thrust_n`, `conditions[0].aero.k_tr[2][1]`) sets that number. Half-way between rows
/// the Greensite flight's margins equal, bit for bit, those of the Greensite file
/// edited by hand to the same numbers; a path that names nothing is refused, naming
/// the column.
#[test]
fn trajectory_columns_set_the_thrust_and_the_aero_matrices() {
    let dir = common::scratch("flight", "thrust-columns");
    let text = std::fs::read_to_string("dispersions/vehicles/greensite-maxq.toml").unwrap();
    // Matrix-form aero needs its moment reference (here the centre of pressure).
    let zero = "k_tr = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]\nmoment_ref_m = [20.23, 0.0, 0.0]";
    let text = text.replace(
        "cp_m = [20.23, 0.0, 0.0]",
        &format!("cp_m = [20.23, 0.0, 0.0]\n{zero}"),
    );
    assert!(text.contains(zero));
    let veh = dir.join("greensite-ktr.toml");
    std::fs::write(&veh, &text).unwrap();
    let flight = |name: &str, csv: &str| {
        std::fs::write(dir.join(format!("{name}.csv")), csv).unwrap();
        let mut s = format!("name = \"{name}\"\n[trajectory]\nfile = \"{name}.csv\"\n");
        for t in [0.0, 10.0] {
            s.push_str(&format!(
                "\n[[mass_states]]\nt_s = {t:?}\nvehicle = {:?}\n",
                veh.display().to_string()
            ));
        }
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(&p, s).unwrap();
        Flight::load(&p)
    };
    // By hand: the file with the thrust and k_tr[2][1] of t = 5 s.
    let by_hand = |thrust: f64, k21: f64| {
        let mut d = load_definition(&veh).unwrap();
        d.effectors[0].thrust_n = Some(thrust);
        d.conditions[0]
            .aero
            .as_mut()
            .unwrap()
            .k_tr
            .as_mut()
            .unwrap()[2][1] = k21;
        Vehicle::new(d, "by hand").unwrap()
    };
    let bits = |v: &Vehicle| margins(v).iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let f = flight(
        "throttle",
        "t_s,velocity_m_s,dynamic_pressure_pa,axial_force_other_n,throttle,conditions[0].aero.k_tr[2][1]\n\
         0,937.7,80000,190000,1.0,0\n10,937.7,80000,190000,0.5,2.0e5\n",
    )
    .unwrap();
    let v = f.vehicle_at(5.0).unwrap();
    assert_eq!(v.definition().effectors[0].thrust_n, Some(1.52e6 * 0.75));
    assert_eq!(bits(&v), bits(&by_hand(1.52e6 * 0.75, 1.0e5)));
    // Both columns matter: without either number the margins differ.
    assert_ne!(bits(&v), bits(&by_hand(1.52e6 * 0.75, 0.0)));
    assert_ne!(bits(&v), bits(&by_hand(1.52e6, 1.0e5)));
    let f = flight(
        "thrust",
        "t_s,velocity_m_s,dynamic_pressure_pa,axial_force_other_n,effectors[engine].thrust_n\n\
         0,937.7,80000,190000,1.5e6\n10,937.7,80000,190000,1.0e6\n",
    )
    .unwrap();
    assert_eq!(
        bits(&f.vehicle_at(5.0).unwrap()),
        bits(&by_hand(1.25e6, 0.0))
    );
    let e = flight(
        "bad",
        "t_s,velocity_m_s,dynamic_pressure_pa,effectors[booster].thrust_n\n0,900,8e4,1e6\n10,900,8e4,1e6\n",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("effectors[booster].thrust_n") && e.contains("booster"),
        "{e}"
    );
}

/// Mass states as inline overrides: a state without a vehicle file takes the previous
/// state's file with its `set` paths (numbers and arrays) applied. At its time the
/// flight is, bit for bit, the Greensite file edited by hand to those values; half-way
/// its margins are those of the hand-edited file with each overridden number
/// interpolated. A negative mass, a path to nothing and a first state without a file
/// are refused, naming the state and the field.
#[test]
fn mass_states_given_as_inline_overrides_of_the_previous_file() {
    let dir = common::scratch("flight", "inline-states");
    let g = std::fs::canonicalize("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let write = |name: &str, second: &str| {
        let s = format!(
            "name = \"{name}\"\n\n[[mass_states]]\nt_s = 0.0\nvehicle = {:?}\n\n[[mass_states]]\nt_s = 10.0\n{second}",
            g.display().to_string()
        );
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(&p, s).unwrap();
        p
    };
    let set = "[mass_states.set]\n\"base.mass_kg\" = 55840.0\n\"slosh[fuel].freq_hz\" = 1.0\n\
               \"modes[bend1_pitch].freq_hz\" = 3.4\n\"effectors[engine].thrust_n\" = 1.4e6\n\
               \"gridpoints[imu].phi\" = [[0.0, 0.0], [0.0, 0.9], [0.9, 0.0]]\n";
    let f = Flight::load(&write("inline", set)).unwrap();
    let by_hand = |w: f64| {
        let mut d = load_definition(&g).unwrap();
        let mix = |a: f64, b: f64| if a == b { a } else { (1.0 - w) * a + w * b };
        d.base.mass_kg = mix(d.base.mass_kg, 55840.0);
        d.slosh[0].freq_hz = mix(d.slosh[0].freq_hz, 1.0);
        d.modes[0].freq_hz = mix(d.modes[0].freq_hz, 3.4);
        d.effectors[0].thrust_n = Some(mix(d.effectors[0].thrust_n.unwrap(), 1.4e6));
        let imu = d.gridpoints.iter_mut().find(|p| p.name == "imu").unwrap();
        imu.phi[1][1] = mix(imu.phi[1][1], 0.9);
        imu.phi[2][0] = mix(imu.phi[2][0], 0.9);
        Vehicle::new(d, "by hand").unwrap()
    };
    let bits = |v: &Vehicle| margins(v).iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&f.vehicle_at(10.0).unwrap()), bits(&by_hand(1.0)));
    assert_eq!(bits(&f.vehicle_at(5.0).unwrap()), bits(&by_hand(0.5)));
    assert_ne!(bits(&by_hand(0.5)), bits(&by_hand(0.0)));
    let e = Flight::load(&write(
        "neg",
        "[mass_states.set]\n\"base.mass_kg\" = -1.0\n",
    ))
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("mass_states[1].set") && e.contains("base.mass_kg"),
        "{e}"
    );
    let e = Flight::load(&write(
        "nothing",
        "[mass_states.set]\n\"slosh[lox].mass_kg\" = 1.0\n",
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("mass_states[1].set.slosh[lox].mass_kg"), "{e}");
    let p = dir.join("first.toml");
    std::fs::write(
        &p,
        "name = \"first\"\n[[mass_states]]\nt_s = 0.0\n[[mass_states]]\nt_s = 1.0\n",
    )
    .unwrap();
    let e = Flight::load(&p).unwrap_err().to_string();
    assert!(e.contains("mass_states[0].vehicle"), "{e}");
}
