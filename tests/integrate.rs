//! Integrator order and error control on problems with known solutions.

use flexmc::sim::integrate::*;

struct Oscillator;
impl Rhs for Oscillator {
    fn dim(&self) -> usize {
        2
    }
    fn eval(
        &mut self,
        _t: f64,
        x: &[f64],
        dx: &mut [f64],
    ) -> Result<(), flexmc::sim::integrate::RhsError> {
        dx[0] = x[1];
        dx[1] = -x[0];
        Ok(())
    }
}

/// ẏ = −2 t y², y(0) = 1: y = 1/(1 + t²).
struct Riccati;
impl Rhs for Riccati {
    fn dim(&self) -> usize {
        1
    }
    fn eval(
        &mut self,
        t: f64,
        x: &[f64],
        dx: &mut [f64],
    ) -> Result<(), flexmc::sim::integrate::RhsError> {
        dx[0] = -2.0 * t * x[0] * x[0];
        Ok(())
    }
}

fn grid(t1: f64, n: usize) -> Vec<f64> {
    (0..=n).map(|i| t1 * i as f64 / n as f64).collect()
}

#[test]
fn rk4_error_falls_as_dt_to_the_fourth() {
    let g = grid(10.0, 10);
    let err = |dt: f64| {
        let mut worst: f64 = 0.0;
        rk4(&mut Oscillator, &[1.0, 0.0], &g, dt, |t, x| {
            worst = worst.max((x[0] - t.cos()).abs())
        })
        .unwrap();
        worst
    };
    let e: Vec<f64> = [0.1, 0.05, 0.025, 0.0125]
        .iter()
        .map(|&dt| err(dt))
        .collect();
    for w in e.windows(2) {
        let order = (w[0] / w[1]).log2();
        println!("RK4 error ratio gives order {order:.3}");
        assert!((order - 4.0).abs() < 0.1, "{order}");
    }
}

#[test]
fn dopri5_honours_its_tolerance() {
    let g = grid(10.0, 50);
    let mut steps = Vec::new();
    for tol in [1e-4, 1e-6, 1e-8, 1e-10] {
        let mut worst: f64 = 0.0;
        let st = dopri5(
            &mut Riccati,
            &[1.0],
            &g,
            Tolerance {
                rtol: tol,
                atol: tol,
                ..Default::default()
            },
            |t, x| {
                worst = worst.max((x[0] - 1.0 / (1.0 + t * t)).abs());
            },
        )
        .unwrap();
        println!(
            "tol {tol:e}: max error {worst:.2e}, {} steps, {} rejected",
            st.steps, st.rejected
        );
        assert!(worst <= 10.0 * tol, "tol {tol}: error {worst}");
        steps.push(st.steps);
    }
    // Tighter tolerances take more steps.
    assert!(
        steps.windows(2).all(|w| w[1] >= w[0]) && steps[3] > steps[0],
        "{steps:?}"
    );
    // Oscillator over 10 periods: energy drift within the tolerance scale.
    let g = grid(20.0 * std::f64::consts::PI, 100);
    let mut worst: f64 = 0.0;
    dopri5(
        &mut Oscillator,
        &[1.0, 0.0],
        &g,
        Tolerance {
            rtol: 1e-10,
            atol: 1e-12,
            ..Default::default()
        },
        |t, x| {
            worst = worst.max((x[0] - t.cos()).abs().max((x[1] + t.sin()).abs()));
        },
    )
    .unwrap();
    assert!(worst < 1e-8, "{worst}");
}

#[test]
fn bad_settings_are_rejected() {
    let g = grid(1.0, 4);
    assert!(rk4(&mut Oscillator, &[1.0, 0.0], &g, 0.0, |_, _| {})
        .unwrap_err()
        .to_string()
        .contains("dt must be positive"));
    assert!(rk4(&mut Oscillator, &[1.0, 0.0], &g, -0.1, |_, _| {}).is_err());
    assert!(rk4(
        &mut Oscillator,
        &[1.0, 0.0],
        &[0.0, f64::INFINITY],
        0.1,
        |_, _| {}
    )
    .unwrap_err()
    .to_string()
    .contains("finite"));
    assert!(dopri5(
        &mut Oscillator,
        &[1.0, 0.0],
        &[0.0, 1.0, 0.5],
        Tolerance::default(),
        |_, _| {}
    )
    .unwrap_err()
    .to_string()
    .contains("increase"));
    assert!(dopri5(
        &mut Oscillator,
        &[1.0, 0.0],
        &g,
        Tolerance {
            rtol: 0.0,
            ..Default::default()
        },
        |_, _| {}
    )
    .is_err());
}
