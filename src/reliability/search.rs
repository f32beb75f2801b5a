//! The two searches in the standard-normal space ξ ∈ ℝᵈ of a study's sampler, on any
//! limit state g(ξ) (g > 0 safe, g ≤ 0 failed):
//!
//! - **worst case**: min g(ξ) subject to ‖ξ‖ ≤ β (a radius in σ), from several starts;
//! - **FORM design point**: the failure point nearest the origin, min ‖ξ‖ subject to
//!   g(ξ) ≤ 0; its distance is the reliability index β_HL (negative when the origin
//!   itself fails) and Φ(−β_HL) the first-order failure probability; the direction
//!   cosines α = ξ*/β_HL say how much each coordinate drives it.
//!
//! Both are COBYLA (Powell's derivative-free method by linear approximation, the
//! `cobyla` crate), which takes the nonsmooth limit states margins give (a minimum
//! over loops, crossings and flight times) without gradients. Starts run in parallel;
//! results are taken in start order, so they are the same on any thread count.

use rand::{RngExt, SeedableRng};
use rayon::prelude::*;

use crate::study::dispersion::norm_cdf;

/// How a search runs.
#[derive(Debug, Clone)]
pub struct SearchSettings {
    /// The radius β of the worst-case ball, in σ.
    pub radius: f64,
    /// Starting points (e.g. a dataset's worst samples); the origin is always one.
    pub starts: Vec<Vec<f64>>,
    /// Further starts drawn uniformly in the ball with `seed`.
    pub random_starts: usize,
    /// Seed of the random starts.
    pub seed: u64,
    /// Most evaluations of g per start.
    pub evaluations_per_start: usize,
    /// Initial step, σ.
    pub step: f64,
    /// Final step, σ.
    pub tolerance: f64,
}

impl Default for SearchSettings {
    fn default() -> Self {
        SearchSettings {
            radius: 3.0,
            starts: Vec::new(),
            random_starts: 4,
            seed: 1,
            evaluations_per_start: 800,
            step: 0.5,
            tolerance: 1e-5,
        }
    }
}

/// The worst point found.
#[derive(Debug, Clone)]
pub struct WorstPoint {
    /// The point, σ units.
    pub xi: Vec<f64>,
    /// g there.
    pub value: f64,
    /// ‖ξ‖.
    pub norm: f64,
    /// The start it came from (0: the origin, then the given starts, then the random
    /// ones).
    pub start: usize,
    /// Evaluations of g over all starts.
    pub evaluations: usize,
    /// The best value reached from each start (how consistent the starts are).
    pub per_start: Vec<f64>,
    /// Whether each start's search converged (false: it used up its evaluations).
    pub converged: Vec<bool>,
}

impl WorstPoint {
    /// Whether the ball constrains the worst point (‖ξ‖ within 1e-4 σ of β).
    pub fn on_radius(&self, radius: f64) -> bool {
        self.norm >= radius - 1e-4
    }
}

/// The FORM design point.
#[derive(Debug, Clone)]
pub struct DesignPoint {
    /// The point, σ units.
    pub xi: Vec<f64>,
    /// g there (≈ 0).
    pub value: f64,
    /// The Hasofer–Lind reliability index: ‖ξ*‖, negative when g(0) ≤ 0.
    pub beta: f64,
    /// First-order failure probability Φ(−β).
    pub pf: f64,
    /// Direction cosines ξ*/‖ξ*‖ (each coordinate's share of β: Σ α² = 1).
    pub alpha: Vec<f64>,
    /// Evaluations of g over all starts.
    pub evaluations: usize,
    /// Whether the search that found it converged; when it used up its evaluations β
    /// is only an upper bound of the distance to the nearest failure point.
    pub converged: bool,
}

/// The starting points: the origin, the given ones (pulled into the ball), and
/// `random_starts` uniform in the ball.
fn starting_points(d: usize, s: &SearchSettings) -> Vec<Vec<f64>> {
    let mut out = vec![vec![0.0; d]];
    for p in &s.starts {
        let n = norm(p);
        let k = if n > s.radius { s.radius / n } else { 1.0 };
        out.push(p.iter().map(|x| x * k).collect());
    }
    let mut rng = rand::rngs::ChaCha12Rng::seed_from_u64(s.seed);
    for _ in 0..s.random_starts {
        // A Gaussian direction, radius β·U^(1/d): uniform in the ball.
        let dir: Vec<f64> = (0..d)
            .map(|_| {
                let (a, b): (f64, f64) = (rng.random(), rng.random());
                (-2.0 * (1.0 - a).ln()).sqrt() * (std::f64::consts::TAU * b).cos()
            })
            .collect();
        let r = s.radius * rng.random::<f64>().powf(1.0 / d as f64);
        let n = norm(&dir).max(f64::MIN_POSITIVE);
        out.push(dir.iter().map(|x| x * r / n).collect());
    }
    out
}

fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// g with NaN (a rejected or failed point) as +`penalty`: the searches avoid it.
fn guarded(g: &(impl Fn(&[f64]) -> f64 + Sync), x: &[f64], penalty: f64) -> f64 {
    let v = g(x);
    if v.is_finite() {
        v
    } else {
        penalty
    }
}

/// Penalty for points where g has no value (far from any real margin).
const NO_VALUE: f64 = 1e6;

/// The worst case: min g(ξ) over ‖ξ‖ ≤ `settings.radius`, from every start.
pub fn worst_case(
    d: usize,
    g: impl Fn(&[f64]) -> f64 + Sync,
    settings: &SearchSettings,
) -> WorstPoint {
    let r = settings.radius;
    let runs: Vec<(Vec<f64>, f64, usize, bool)> = starting_points(d, settings)
        .par_iter()
        .map(|x0| {
            let count = std::sync::atomic::AtomicUsize::new(0);
            let objective = |x: &[f64], _: &mut ()| {
                count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                guarded(&g, x, NO_VALUE)
            };
            let ball = |x: &[f64], _: &mut ()| r * r - x.iter().map(|v| v * v).sum::<f64>();
            let cons = [&ball as &dyn Fn(&[f64], &mut ()) -> f64];
            let bounds = vec![(-r, r); d];
            let (x, v, converged) = run_cobyla(objective, x0, &bounds, &cons, settings);
            // The best point must lie in the ball (COBYLA may end a hair outside).
            let n = norm(&x);
            let (x, v) = if n > r {
                let x: Vec<f64> = x.iter().map(|v| v * r / n).collect();
                let v = guarded(&g, &x, NO_VALUE);
                count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                (x, v)
            } else {
                (x, v)
            };
            (x, v, count.into_inner(), converged)
        })
        .collect();
    let evaluations = runs.iter().map(|r| r.2).sum();
    let per_start: Vec<f64> = runs.iter().map(|r| r.1).collect();
    let converged = runs.iter().map(|r| r.3).collect();
    let (start, best) =
        runs.iter().enumerate().fold(
            (0, &runs[0]),
            |b, (k, r)| if r.1 < b.1 .1 { (k, r) } else { b },
        );
    WorstPoint {
        xi: best.0.clone(),
        value: best.1,
        norm: norm(&best.0),
        start,
        evaluations,
        per_start,
        converged,
    }
}

/// The FORM design point: min ‖ξ‖² subject to g(ξ) ≤ 0 (or, when the origin fails,
/// subject to g(ξ) ≥ 0, β then negative), from `from` (e.g. the worst case) and the
/// origin, within |ξ_k| ≤ `max_radius`. `None` when no start reaches the limit state.
pub fn design_point(
    d: usize,
    g: impl Fn(&[f64]) -> f64 + Sync,
    from: &[Vec<f64>],
    max_radius: f64,
    settings: &SearchSettings,
) -> Option<DesignPoint> {
    let g0 = guarded(&g, &vec![0.0; d], NO_VALUE);
    let sign = if g0 > 0.0 { 1.0 } else { -1.0 };
    let mut starts = vec![vec![0.0; d]];
    starts.extend(from.iter().cloned());
    let runs: Vec<(Vec<f64>, f64, usize, bool)> = starts
        .par_iter()
        .map(|x0| {
            let count = std::sync::atomic::AtomicUsize::new(0);
            let objective = |x: &[f64], _: &mut ()| x.iter().map(|v| v * v).sum::<f64>();
            // On the other side of the limit state from the origin.
            let side = |x: &[f64], _: &mut ()| {
                count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                -sign * guarded(&g, x, sign * NO_VALUE)
            };
            let cons = [&side as &dyn Fn(&[f64], &mut ()) -> f64];
            let bounds = vec![(-max_radius, max_radius); d];
            let (x, _, converged) = run_cobyla(objective, x0, &bounds, &cons, settings);
            let v = guarded(&g, &x, NO_VALUE);
            let mut n = 1;
            // COBYLA may end a hair on the origin's side: then the point nearest to
            // its end on the far side of the segment from a far-side start.
            let (x, v) = if sign * v > 0.0 {
                let g_start = guarded(&g, x0, sign * NO_VALUE);
                n += 1;
                if sign * g_start <= 0.0 {
                    let (x, v, k) = bisect_far_side(&g, x0, &x, sign);
                    n += k;
                    (x, v)
                } else {
                    (x, v)
                }
            } else {
                (x, v)
            };
            (x, v, count.into_inner() + n, converged)
        })
        .collect();
    let evaluations = runs.iter().map(|r| r.2).sum();
    // The nearest point on the far side of the limit state.
    let best = runs
        .iter()
        .filter(|r| sign * r.1 <= 0.0)
        .min_by(|a, b| norm(&a.0).total_cmp(&norm(&b.0)))?;
    let n = norm(&best.0);
    let beta = sign * n;
    Some(DesignPoint {
        xi: best.0.clone(),
        value: best.1,
        beta,
        pf: norm_cdf(-beta),
        alpha: best
            .0
            .iter()
            .map(|x| sign * x / n.max(f64::MIN_POSITIVE))
            .collect(),
        evaluations,
        converged: best.3,
    })
}

/// On the segment from `far` (sign·g ≤ 0) to `near` (sign·g > 0), the far-side point
/// nearest `near` to 1e-12 of the segment, by bisection: (point, g, evaluations).
fn bisect_far_side(
    g: &(impl Fn(&[f64]) -> f64 + Sync),
    far: &[f64],
    near: &[f64],
    sign: f64,
) -> (Vec<f64>, f64, usize) {
    let at = |t: f64| -> Vec<f64> { far.iter().zip(near).map(|(a, b)| a + t * (b - a)).collect() };
    let (mut lo, mut hi) = (0.0, 1.0);
    let mut v_lo = guarded(g, far, sign * NO_VALUE);
    let mut k = 1;
    while hi - lo > 1e-12 {
        let mid = 0.5 * (lo + hi);
        let v = guarded(g, &at(mid), sign * NO_VALUE);
        k += 1;
        if sign * v <= 0.0 {
            (lo, v_lo) = (mid, v);
        } else {
            hi = mid;
        }
    }
    (at(lo), v_lo, k)
}

/// One COBYLA run from `x0`: the best point and value it returns, and whether it
/// converged (rather than used up its evaluations or failed).
fn run_cobyla(
    objective: impl Fn(&[f64], &mut ()) -> f64,
    x0: &[f64],
    bounds: &[(f64, f64)],
    cons: &[&dyn Fn(&[f64], &mut ()) -> f64],
    s: &SearchSettings,
) -> (Vec<f64>, f64, bool) {
    let tol = cobyla::StopTols {
        xtol_abs: vec![s.tolerance; x0.len()],
        ..Default::default()
    };
    match cobyla::minimize(
        &objective,
        x0,
        bounds,
        cons,
        (),
        s.evaluations_per_start,
        cobyla::RhoBeg::All(s.step),
        Some(tol),
    ) {
        Ok((status, x, v)) => {
            let converged = !matches!(
                status,
                cobyla::SuccessStatus::MaxEvalReached | cobyla::SuccessStatus::MaxTimeReached
            );
            (x, v, converged)
        }
        Err((_, x, v)) => (x, v, false),
    }
}
