//! A wind given by speed and the direction it blows from, projected into the
//! trajectory frame with the velocity's heading and flight-path angle. The expected
//! components here come from the frame built by rotations (heading about the local
//! down axis, then the flight-path angle about the new right axis, from a level
//! north-east-down frame), not from the closed-form dot products the simulation uses.

use std::path::{Path, PathBuf};

use flexmc::model::flight::Flight;
use flexmc::model::vehicle::load;
use flexmc::schema::simulation::WindDef;
use flexmc::sim::simulate::{simulate, IntegratorDef, SimDef, TimeHistory};
use flexmc::sim::varying::simulate_flight;
use nalgebra::{Matrix3, Rotation3, Vector3};

fn tempdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexmc-wind-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The trajectory frame's axes (columns x_T, y_T, z_T) in (east, north, up): from
/// north-east-down, turned by the heading ψ about down, then by γ about the right
/// axis (nose up).
fn frame(heading_deg: f64, gamma_deg: f64) -> Matrix3<f64> {
    let ned = Matrix3::from_columns(&[
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 0.0, -1.0),
    ]);
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), heading_deg.to_radians())
        * Rotation3::from_axis_angle(&Vector3::y_axis(), gamma_deg.to_radians());
    ned * r.matrix()
}

/// The wind blowing from `from_deg` at `speed` in the trajectory frame.
fn expected(speed: f64, from_deg: f64, heading_deg: f64, gamma_deg: f64) -> Vector3<f64> {
    let f = from_deg.to_radians();
    let enu = Vector3::new(-speed * f.sin(), -speed * f.cos(), 0.0);
    frame(heading_deg, gamma_deg).transpose() * enu
}

fn wind_def(file: &str, angles: Option<(f64, f64)>) -> WindDef {
    WindDef {
        file: file.into(),
        heading_deg: angles.map(|a| a.0),
        flight_path_deg: angles.map(|a| a.1),
    }
}

fn channels(th: &TimeHistory, i: usize) -> Vector3<f64> {
    let c = |n: &str| th.column(n).unwrap()[i];
    Vector3::new(c("wind_x_m_s"), c("wind_y_m_s"), c("wind_z_m_s"))
}

/// Sanity of the rotation-built frame itself: a vertical vehicle heading east sees a
/// west wind (from 270°) of 10 m/s along +z_T (z_T points along the heading when
/// vertical); level flight north in a head wind sees it along −x_T.
#[test]
fn the_rotation_built_frame_has_the_documented_axes() {
    let v = expected(10.0, 270.0, 90.0, 90.0);
    assert!((v - Vector3::new(0.0, 0.0, 10.0)).norm() < 1e-12, "{v}");
    let v = expected(10.0, 0.0, 0.0, 0.0);
    assert!((v - Vector3::new(-10.0, 0.0, 0.0)).norm() < 1e-12, "{v}");
}

/// On a fixed vehicle, a table of speed and direction against time with the heading
/// and flight-path angle in the definition gives the same run as the component
/// table of the rotated wind, channel for channel (to rounding), and the wind
/// channels are the rotated wind.
#[test]
fn a_wind_by_speed_and_direction_equals_its_trajectory_frame_components() {
    let dir = tempdir("fixed");
    let rows = [(0.0, 0.0, 300.0), (2.0, 25.0, 320.0), (4.0, 10.0, 10.0)];
    let (h, g) = (95.0, 60.0);
    let mut polar = "t,wind_speed_m_s,wind_from_deg\n".to_string();
    let mut comp = "t,wind_x_m_s,wind_y_m_s,wind_z_m_s\n".to_string();
    for (t, s, f) in rows {
        polar += &format!("{t},{s},{f}\n");
        let w = expected(s, f, h, g);
        comp += &format!("{t},{:e},{:e},{:e}\n", w.x, w.y, w.z);
    }
    std::fs::write(dir.join("polar.csv"), polar).unwrap();
    std::fs::write(dir.join("comp.csv"), comp).unwrap();
    let v = load("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let c = v.condition(0).unwrap();
    let run = |w: WindDef| {
        let d = SimDef {
            output_dt_s: 0.05,
            wind: Some(w),
            ..SimDef::new(5.0)
        };
        simulate(&c, &d, "wind-test", &dir).unwrap()
    };
    let a = run(wind_def("polar.csv", Some((h, g))));
    let b = run(wind_def("comp.csv", None));
    let mut worst = 0.0f64;
    for (name, (ca, cb)) in a.names.iter().zip(a.columns.iter().zip(&b.columns)) {
        let peak = cb.iter().fold(1e-300f64, |m, x| m.max(x.abs()));
        let e = ca
            .iter()
            .zip(cb)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
            / peak;
        assert!(e < 1e-9, "{name}: {e:e} of peak");
        worst = worst.max(e);
    }
    println!("worst channel difference {worst:.1e} of peak");
    // At the rows the channels are the rotated wind exactly.
    for (t, s, f) in rows {
        let i = a
            .column("t")
            .unwrap()
            .iter()
            .position(|x| (x - t).abs() < 1e-9)
            .unwrap();
        assert!((channels(&a, i) - expected(s, f, h, g)).norm() < 1e-12);
    }
    assert!(a
        .column("pitch_rad")
        .unwrap()
        .iter()
        .any(|p| p.abs() > 1e-4));
}

const TRAJECTORY: &str =
    "t_s,velocity_m_s,dynamic_pressure_pa,altitude_m,heading_deg,flight_path_deg\n\
0,400,20000,1000,80,85\n20,600,30000,9000,100,40\n";

/// Over a flight, the heading and flight-path angle come from the trajectory at the
/// flight time and the table is against altitude: at every output time the wind
/// channels are the rotated wind of the table's east and north components
/// interpolated at the trajectory's altitude, to 1e-9 m/s.
#[test]
fn over_a_flight_the_trajectorys_heading_and_flight_path_angle_project_the_wind() {
    let dir = tempdir("flight");
    let gs = std::fs::canonicalize("dispersions/vehicles/greensite-maxq.toml").unwrap();
    std::fs::write(dir.join("trajectory.csv"), TRAJECTORY).unwrap();
    std::fs::write(
        dir.join("wind.csv"),
        "altitude_m,wind_speed_m_s,wind_from_deg\n1000,5,350\n5000,30,20\n10000,10,200\n",
    )
    .unwrap();
    let mut s = "name = \"wind-flight\"\n[trajectory]\nfile = \"trajectory.csv\"\n".to_string();
    for t in [0.0, 20.0] {
        s += &format!(
            "\n[[mass_states]]\nt_s = {t:?}\nvehicle = {:?}\n",
            gs.display().to_string()
        );
    }
    std::fs::write(dir.join("flight.toml"), s).unwrap();
    let f = Flight::load(&dir.join("flight.toml")).unwrap();
    let d = SimDef {
        output_dt_s: 0.05,
        integrator: IntegratorDef::Rk4 { dt_s: 1e-3 },
        wind: Some(wind_def("wind.csv", None)),
        start_s: Some(2.0),
        param_dt_s: Some(0.5),
        ..SimDef::new(12.0)
    };
    let th = simulate_flight(&f, None, &d, "test", &dir).unwrap();
    let rows = [
        (1000.0, 5.0, 350.0),
        (5000.0, 30.0, 20.0),
        (10000.0, 10.0, 200.0),
    ];
    let lerp = |a: f64, b: f64, w: f64| a + (b - a) * w;
    let mut worst = 0.0f64;
    for (i, tf) in th.column("t_flight_s").unwrap().iter().enumerate() {
        let w = tf / 20.0;
        let (alt, h, g) = (
            lerp(1000.0, 9000.0, w),
            lerp(80.0, 100.0, w),
            lerp(85.0, 40.0, w),
        );
        let k = if alt <= 5000.0 { 0 } else { 1 };
        let (a0, s0, f0) = rows[k];
        let (a1, s1, f1) = rows[k + 1];
        let u = (alt - a0) / (a1 - a0);
        // East and north interpolate; the projection is a rotation, so the rows'
        // rotated winds interpolate the same way.
        let want = expected(s0, f0, h, g) * (1.0 - u) + expected(s1, f1, h, g) * u;
        worst = worst.max((channels(&th, i) - want).norm());
    }
    println!("worst wind channel error {worst:.1e} m/s");
    assert!(worst < 1e-9, "{worst:e}");
}

/// Refusals, each naming the field: no heading and flight-path angle on a vehicle;
/// one without the other; a flight-path angle past 90°; speed-and-direction columns
/// mixed with components; a negative speed.
#[test]
fn a_wind_by_speed_and_direction_needs_its_angles_and_clean_columns() {
    let dir = tempdir("bad");
    let v = load("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let c = v.condition(0).unwrap();
    let err = |csv: &str, w: WindDef| {
        std::fs::write(dir.join("w.csv"), csv).unwrap();
        let d = SimDef {
            wind: Some(w),
            ..SimDef::new(0.1)
        };
        simulate(&c, &d, "wind-test", Path::new(&dir))
            .unwrap_err()
            .to_string()
    };
    let polar = "t,wind_speed_m_s,wind_from_deg\n0,5,10\n1,5,10\n";
    for (csv, w, want) in [
        (polar, wind_def("w.csv", None), "wind.heading_deg"),
        (
            polar,
            WindDef {
                heading_deg: Some(10.0),
                ..wind_def("w.csv", None)
            },
            "go together",
        ),
        (
            polar,
            wind_def("w.csv", Some((10.0, 95.0))),
            "wind.flight_path_deg",
        ),
        (
            "t,wind_speed_m_s,wind_from_deg,wind_z_m_s\n0,5,10,1\n1,5,10,1\n",
            wind_def("w.csv", Some((10.0, 45.0))),
            "either by speed and direction",
        ),
        (
            "t,wind_speed_m_s,wind_from_deg\n0,-5,10\n1,5,10\n",
            wind_def("w.csv", Some((10.0, 45.0))),
            "negative",
        ),
        (
            "t,wind_z_m_s\n0,5\n1,5\n",
            wind_def("w.csv", Some((10.0, 45.0))),
            "heading_deg and flight_path_deg are for a wind by speed",
        ),
    ] {
        let e = err(csv, w);
        assert!(e.contains("wind-test") && e.contains(want), "{want}: {e}");
    }
}
