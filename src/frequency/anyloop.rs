//! Margins of any loop: a state-space, transfer-function or measured
//! frequency-response loop from outside flexmc through the same margin engine as a
//! vehicle's loops — every crossing refined by root finding, loop-at-a-time
//! classical and disk margins (each loop broken with the others closed), the
//! multi-loop disk margin from the μ upper bound, skewed disk margins, and the
//! closed-loop eigenvalues.
//!
//! Conventions. `L` is the loop from the loop inputs to the loop outputs; with
//! [`Feedback::Negative`] the loop closes as u = −y (critical point −1), with
//! [`Feedback::Positive`] as u = +y (the analysis then works on −L). Continuous time
//! only. A pure delay per loop input is exact (e^{−jωτ}) in the frequency response and
//! a Padé block of [`LoopOptions::pade_order`] in the closed-loop eigenvalues.
//!
//! There is no vehicle here, so no flex or slosh mode windows: the classical margins
//! are over every crossing (a vehicle's `gm_low_db`/`gm_high_db` skip crossings inside
//! coupled mode windows; its `*_all_db` columns do not, and equal these).
//!
//! Frequency-response input is analysed on its own grid: log-gain and unwrapped phase
//! are interpolated by cubic Hermite polynomials in ln ω (three-point slopes), and the
//! crossings and disk-margin peaks are refined on that interpolant. The error is
//! third order in the grid spacing: on 2,000 log-spaced points over four decades
//! (h = 0.0046 in ln ω) the margins come out within 1e-7 dB, 1e-6 degrees and 1e-6
//! relative in frequency and disk size, and within 2e-5 dB on a resonance of ζ = 0.05
//! (about twenty points across its half-power band; `tests/loop_margins.rs` measures
//! it). A lightly damped resonance needs its peak resolved by the measurement grid.
//! A measured response carries no closed-loop stability: its disk margins assume a
//! stable nominal closed loop, and `eigen` is None.

use nalgebra::DMatrix;
use serde::Serialize;

use super::loops::{single_loop, LoopError, C64};
use super::margins::{
    eigen_summary, multiloop_disk_margin_with, multiloop_skewed_margin, siso_disk_margin_with,
    siso_margins_dc, siso_skewed_margin, unwrapped_phase_deg, DiskMargin, EigenSummary,
    GridOptions, LoopMargins, LoopResponse, SkewedDisk, POLE_OFFSETS, TWO_PI,
};
use crate::linalg::kernel::Kernel;
use crate::linalg::lti::Lti;
use crate::model::loops::{LoopInput, LoopModel, Rational};

/// How the loop is closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Feedback {
    /// u = −y: the closed loop is critical where L = −1 (flexmc's and MATLAB's `margin`).
    Negative,
    /// u = +y: critical where L = +1.
    Positive,
}

/// Analysis options for [`margins_of`].
#[derive(Debug, Clone)]
pub struct LoopOptions {
    /// Feedback sign (default negative).
    pub feedback: Feedback,
    /// Skews of the disk margins to report (default −1, 0, 1); any finite σ.
    pub sigmas: Vec<f64>,
    /// Frequency grid; None: the grid the loop file gives, else a log grid from 1e-4
    /// of the loop's slowest pole, zero or delay corner to 100 times its fastest (at
    /// least 2,000 points, 300 a decade; 0.01 to 100 rad/s for a loop of integrators
    /// only), with points around every lightly damped pole, and steps of at most π/8
    /// of phase turn of the longest delay.
    /// A measured response is always analysed on its own frequencies.
    pub grid: Option<GridOptions>,
    /// Padé order of the delays in the closed-loop eigenvalues (default 4, as a
    /// vehicle's `control.pade_order`).
    pub pade_order: usize,
}

impl Default for LoopOptions {
    fn default() -> Self {
        LoopOptions {
            feedback: Feedback::Negative,
            sigmas: vec![-1.0, 0.0, 1.0],
            grid: None,
            pade_order: 4,
        }
    }
}

/// Why a loop could not be analysed.
#[derive(Debug, thiserror::Error)]
pub enum AnyLoopError {
    #[error(transparent)]
    /// Evaluating or closing the loop failed.
    Loop(#[from] LoopError),
    #[error("{0}: {1}")]
    /// An option does not fit this loop.
    Option(String, String),
}

/// One skewed disk margin: of one loop (the others closed) or of all loops at once.
#[derive(Debug, Clone, Serialize)]
pub struct SkewedMargin {
    /// The loop, or `multi-loop`.
    pub loop_name: String,
    /// The disk.
    pub disk: SkewedDisk,
}

/// Everything [`margins_of`] reports.
#[derive(Debug, Clone, Serialize)]
pub struct LoopReport {
    /// Where the loop came from.
    pub source: String,
    /// `state_space`, `transfer` or `response`.
    pub form: String,
    /// The feedback sign analysed.
    pub feedback: Feedback,
    /// Per loop: classical margins over every crossing (the crossing lists included)
    /// and the balanced disk margin.
    pub loops: Vec<LoopMargins>,
    /// Multi-loop balanced disk margin (None for a measured response: it has no
    /// cross-couplings).
    pub multiloop_disk: Option<DiskMargin>,
    /// Per loop and σ, then `multi-loop` per σ.
    pub skewed: Vec<SkewedMargin>,
    /// Closed-loop eigenvalues (None for a measured response).
    pub eigen: Option<EigenSummary>,
    /// Per loop, L on the analysis grid.
    pub responses: Vec<LoopResponse>,
    /// Number of analysis frequencies.
    pub n_grid: usize,
    /// The loop file's descriptive fields.
    pub meta: Vec<(String, String)>,
}

/// Cubic Hermite interpolant of ln|L| and unwrapped phase over ln ω.
struct Interp {
    x: Vec<f64>,
    lg: Vec<f64>,
    ph: Vec<f64>,
    dlg: Vec<f64>,
    dph: Vec<f64>,
}

/// Three-point (second-order) slopes on a non-uniform grid.
fn slopes(x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = x.len();
    let d = |i: usize| (y[i + 1] - y[i]) / (x[i + 1] - x[i]);
    if n == 2 {
        return vec![d(0); 2];
    }
    let mut s = vec![0.0; n];
    for i in 1..n - 1 {
        let (h0, h1) = (x[i] - x[i - 1], x[i + 1] - x[i]);
        s[i] = (h1 * d(i - 1) + h0 * d(i)) / (h0 + h1);
    }
    let (h0, h1) = (x[1] - x[0], x[2] - x[1]);
    s[0] = ((2.0 * h0 + h1) * d(0) - h0 * d(1)) / (h0 + h1);
    let (h0, h1) = (x[n - 2] - x[n - 3], x[n - 1] - x[n - 2]);
    s[n - 1] = ((2.0 * h1 + h0) * d(n - 2) - h1 * d(n - 3)) / (h0 + h1);
    s
}

impl Interp {
    fn new(w: &[f64], v: &[C64]) -> Interp {
        let x: Vec<f64> = w.iter().map(|w| w.ln()).collect();
        let lg: Vec<f64> = v.iter().map(|z| z.norm().ln()).collect();
        let ph: Vec<f64> = unwrapped_phase_deg(v)
            .iter()
            .map(|p| p.to_radians())
            .collect();
        let (dlg, dph) = (slopes(&x, &lg), slopes(&x, &ph));
        Interp {
            x,
            lg,
            ph,
            dlg,
            dph,
        }
    }

    /// The interpolated response at ω (held constant beyond the data).
    fn eval(&self, w: f64) -> C64 {
        let t = w.ln();
        let n = self.x.len();
        let i = self.x.partition_point(|&x| x <= t).clamp(1, n - 1) - 1;
        let h = self.x[i + 1] - self.x[i];
        let u = ((t - self.x[i]) / h).clamp(0.0, 1.0);
        let (h00, h10, h01, h11) = (
            (1.0 + 2.0 * u) * (1.0 - u) * (1.0 - u),
            u * (1.0 - u) * (1.0 - u),
            u * u * (3.0 - 2.0 * u),
            u * u * (u - 1.0),
        );
        let f = |y: &[f64], d: &[f64]| {
            h00 * y[i] + h10 * h * d[i] + h01 * y[i + 1] + h11 * h * d[i + 1]
        };
        C64::from_polar(f(&self.lg, &self.dlg).exp(), f(&self.ph, &self.dph))
    }
}

/// L(jω) in the negative-feedback convention.
enum Eval {
    /// State space through its Schur kernel.
    Kernel {
        k: Kernel,
        delay_s: Vec<f64>,
        sign: f64,
    },
    /// Transfer functions evaluated directly.
    Transfer {
        entries: Vec<Vec<Rational>>,
        delay_s: Vec<f64>,
        sign: f64,
    },
    /// Interpolated measurements, per loop.
    Response { loops: Vec<Interp>, sign: f64 },
}

impl Eval {
    fn matrix(&self, w: f64, name: &str) -> Result<DMatrix<C64>, LoopError> {
        let (mut l, delay_s, sign) = match self {
            Eval::Kernel { k, delay_s, sign } => (
                k.eval(w)
                    .ok_or_else(|| LoopError::Singular(name.to_string(), w))?,
                delay_s,
                *sign,
            ),
            Eval::Transfer {
                entries,
                delay_s,
                sign,
            } => {
                let s = C64::new(0.0, w);
                let n = entries.len();
                (
                    DMatrix::from_fn(n, n, |i, j| entries[i][j].eval(s)),
                    delay_s,
                    *sign,
                )
            }
            Eval::Response { .. } => unreachable!("a measured response has no loop matrix"),
        };
        for (j, tau) in delay_s.iter().enumerate() {
            if *tau > 0.0 {
                let f = C64::from_polar(1.0, -w * tau);
                l.column_mut(j).iter_mut().for_each(|z| *z *= f);
            }
        }
        if sign != 1.0 {
            l.iter_mut().for_each(|z| *z *= sign);
        }
        Ok(l)
    }

    /// Loop k broken, the others closed.
    fn single(&self, w: f64, k: usize, name: &str) -> Result<C64, LoopError> {
        match self {
            Eval::Response { loops, sign } => Ok(loops[k].eval(w) * *sign),
            _ => single_loop(&self.matrix(w, name)?, k)
                .ok_or_else(|| LoopError::Singular(name.to_string(), w)),
        }
    }
}

/// The loop as one state space (negative-feedback convention, delays as Padé blocks
/// of `order` on the loop inputs). A transfer matrix is realized column by column:
/// polynomial entries of one column sharing a denominator share one realization,
/// zeros/poles/gain entries are cascades of their own.
fn realization(model: &LoopModel, order: usize, sign: f64) -> Option<Lti> {
    let (g, delay_s) = match model {
        LoopModel::StateSpace {
            a,
            b,
            c,
            d,
            delay_s,
        } => (
            Lti {
                a: a.clone(),
                b: b.clone(),
                c: c.clone(),
                d: d.clone(),
            },
            delay_s,
        ),
        LoopModel::Transfer { entries, delay_s } => {
            let m = entries.len();
            let mut blocks = Vec::new();
            let (mut in_map, mut out_map) = (Vec::new(), Vec::new());
            for j in 0..m {
                let mut groups: Vec<(Vec<f64>, Vec<usize>)> = Vec::new();
                for (r, row) in entries.iter().enumerate() {
                    match &row[j] {
                        e if e.is_zero() => {}
                        Rational::Poly { den, .. } => {
                            let norm: Vec<f64> = den.iter().map(|x| x / den[0]).collect();
                            match groups.iter_mut().find(|g| g.0 == norm) {
                                Some(g) => g.1.push(r),
                                None => groups.push((norm, vec![r])),
                            }
                        }
                        Rational::Zpk { zeros, poles, gain } => {
                            blocks.push(Lti::from_zpk(zeros, poles, *gain));
                            in_map.push(j);
                            out_map.push(r);
                        }
                    }
                }
                for (den, rows) in groups {
                    let nums: Vec<Vec<f64>> = rows
                        .iter()
                        .map(|&r| match &entries[r][j] {
                            Rational::Poly { num, den: d } => {
                                num.iter().map(|x| x / d[0]).collect()
                            }
                            Rational::Zpk { .. } => unreachable!(),
                        })
                        .collect();
                    blocks.push(Lti::from_tf_column(&nums, &den));
                    in_map.push(j);
                    out_map.extend(rows);
                }
            }
            let k = Lti::block_diag(&blocks);
            let pin = DMatrix::from_fn(
                in_map.len(),
                m,
                |i, j| if in_map[i] == j { 1.0 } else { 0.0 },
            );
            let pout = DMatrix::from_fn(
                m,
                out_map.len(),
                |r, i| if out_map[i] == r { 1.0 } else { 0.0 },
            );
            (
                Lti {
                    b: &k.b * &pin,
                    c: &pout * &k.c,
                    d: &pout * &k.d * &pin,
                    a: k.a,
                },
                delay_s,
            )
        }
        LoopModel::Response { .. } => return None,
    };
    let mut l = if delay_s.iter().any(|t| *t > 0.0) {
        let pade: Vec<Lti> = delay_s.iter().map(|&t| Lti::pade(t, order)).collect();
        Lti::block_diag(&pade).then(&g)
    } else {
        g
    };
    l.c *= sign;
    l.d *= sign;
    Some(l)
}

/// Closed-loop eigenvalues of u = −y around `l`: A − B (I + D)⁻¹ C.
fn closed_loop_poles(l: &Lti, name: &str) -> Result<Vec<C64>, LoopError> {
    let m = l.n_inputs();
    let lhs = DMatrix::<f64>::identity(m, m) + &l.d;
    let sol = lhs
        .lu()
        .solve(&l.c)
        .ok_or_else(|| LoopError::AlgebraicLoop(name.to_string()))?;
    let acl = &l.a - &l.b * sol;
    let d = crate::linalg::lti::balance_scaling(&acl);
    let acl = DMatrix::from_fn(acl.nrows(), acl.ncols(), |i, j| acl[(i, j)] * d[j] / d[i]);
    crate::linalg::eigenvalues(&acl)
        .ok_or_else(|| LoopError::Schur(format!("{name} (closed-loop eigenvalues)")))
}

/// Log grid over `[w0, w1]` (rad/s) plus points at and around every lightly damped
/// pole in it.
fn grid_with_poles(w0: f64, w1: f64, n: usize, poles: &[C64]) -> Vec<f64> {
    let mut grid = crate::frequency::response::log_grid_rad_s(w0 / TWO_PI, w1 / TWO_PI, n);
    for p in poles {
        let wn = p.norm();
        if p.im <= 0.0 || wn == 0.0 {
            continue;
        }
        let zeta = (-p.re / wn).abs();
        if zeta < 0.1 {
            // Not at an undamped pole itself, where L is infinite.
            for k in POLE_OFFSETS
                .into_iter()
                .filter(|k| *k != 0.0 || zeta > 1e-12)
            {
                let w = p.im + k * zeta.max(1e-4) * wn;
                if w > w0 && w < w1 {
                    grid.push(w);
                }
            }
        }
    }
    grid.sort_by(|a, b| a.total_cmp(b));
    grid.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * *b);
    grid
}

/// Margins of a loop brought from elsewhere; see the module documentation for the
/// conventions.
pub fn margins_of(input: &LoopInput, opt: &LoopOptions) -> Result<LoopReport, AnyLoopError> {
    let name = input.source.as_str();
    let bad = |m: String| AnyLoopError::Option(name.to_string(), m);
    check_options(opt, &bad)?;
    let sign = match opt.feedback {
        Feedback::Negative => 1.0,
        Feedback::Positive => -1.0,
    };
    let n = input.n_loops();
    let (form, eval, poles, corners) = evaluator(input, opt, sign, &bad)?;
    let grid = analysis_grid_of(input, opt, &poles, corners, &bad)?;
    let measured = matches!(input.model, LoopModel::Response { .. });
    let dc = (!measured).then(|| 1e-4 * grid[0]);
    let lmats: Option<Vec<DMatrix<C64>>> = if measured {
        None
    } else {
        Some(
            grid.iter()
                .map(|&w| eval.matrix(w, name))
                .collect::<Result<_, _>>()?,
        )
    };
    let eigen = match realization(&input.model, opt.pade_order, sign) {
        Some(l) => Some(eigen_summary(&closed_loop_poles(&l, name)?)),
        None => None,
    };
    // Disk margins measure the distance to instability of a stable closed loop; an
    // unstable one has none (α = 0, as MATLAB's diskmargin reports).
    let unstable = eigen.is_some_and(|e| !e.stable);
    let mut loops = Vec::new();
    let mut responses = Vec::new();
    let mut skewed = Vec::new();
    for k in 0..n {
        let on_grid: Vec<C64> = match &lmats {
            Some(ls) => ls
                .iter()
                .zip(&grid)
                .map(|(l, &w)| {
                    single_loop(l, k).ok_or_else(|| LoopError::Singular(name.to_string(), w))
                })
                .collect::<Result<_, _>>()?,
            None => grid
                .iter()
                .map(|&w| eval.single(w, k, name))
                .collect::<Result<_, _>>()?,
        };
        let mut idx = 0usize;
        let classical = siso_margins_dc(
            |w| {
                while idx < grid.len() && grid[idx] < w {
                    idx += 1;
                }
                if idx < grid.len() && grid[idx] == w {
                    return Ok(on_grid[idx]);
                }
                eval.single(w, k, name)
            },
            &grid,
            dc,
        )?;
        let disk = if unstable {
            DiskMargin::from_alpha(0.0, f64::NAN)
        } else {
            siso_disk_margin_with(|w| eval.single(w, k, name), &grid, Some(&on_grid))?
        };
        for &s in &opt.sigmas {
            let d = if unstable {
                SkewedDisk::from_alpha(0.0, s, f64::NAN)
            } else {
                siso_skewed_margin(|w| eval.single(w, k, name), &grid, &on_grid, s)?
            };
            skewed.push(SkewedMargin {
                loop_name: input.names[k].clone(),
                disk: d,
            });
        }
        responses.push(LoopResponse {
            loop_name: input.names[k].clone(),
            freq_hz: grid.iter().map(|w| w / TWO_PI).collect(),
            gain_db: on_grid.iter().map(|z| 20.0 * z.norm().log10()).collect(),
            phase_deg: unwrapped_phase_deg(&on_grid),
        });
        loops.push(LoopMargins {
            loop_name: input.names[k].clone(),
            classical,
            disk,
        });
    }
    let multiloop_disk = match &lmats {
        None => None,
        Some(_) if unstable => Some(DiskMargin::from_alpha(0.0, f64::NAN)),
        Some(ls) => Some(multiloop_disk_margin_with(
            |w| eval.matrix(w, name),
            &grid,
            Some(ls),
        )?),
    };
    if let Some(ls) = &lmats {
        for &s in &opt.sigmas {
            let d = if unstable {
                SkewedDisk::from_alpha(0.0, s, f64::NAN)
            } else {
                multiloop_skewed_margin(|w| eval.matrix(w, name), &grid, ls, s)?
            };
            skewed.push(SkewedMargin {
                loop_name: "multi-loop".into(),
                disk: d,
            });
        }
    }
    Ok(LoopReport {
        source: input.source.clone(),
        form: form.into(),
        feedback: opt.feedback,
        loops,
        multiloop_disk,
        skewed,
        eigen,
        responses,
        n_grid: grid.len(),
        meta: input.meta.clone(),
    })
}

/// Refuses options no analysis can use: a non-finite skew, a Padé order outside
/// 1..=10, an empty or inverted grid.
fn check_options(
    opt: &LoopOptions,
    bad: &dyn Fn(String) -> AnyLoopError,
) -> Result<(), AnyLoopError> {
    for s in &opt.sigmas {
        if !s.is_finite() {
            return Err(bad(format!("skew σ = {s}: must be a finite number")));
        }
    }
    if !(1..=10).contains(&opt.pade_order) {
        return Err(bad(format!(
            "Padé order {}: expected 1 to 10",
            opt.pade_order
        )));
    }
    if let Some(g) = &opt.grid {
        if !(g.f_min_hz > 0.0
            && g.f_max_hz > g.f_min_hz
            && g.f_max_hz.is_finite()
            && g.n_points >= 2
            && g.n_points <= MAX_GRID_POINTS)
        {
            return Err(bad(format!(
                "grid {} to {} Hz, {} points: expected 0 < f_min < f_max and 2 to {MAX_GRID_POINTS} points",
                g.f_min_hz, g.f_max_hz, g.n_points
            )));
        }
    }
    Ok(())
}

/// The loop's evaluator by form, with its poles and the corner frequencies (poles,
/// zeros, 1/delay) that bound the default grid.
fn evaluator(
    input: &LoopInput,
    opt: &LoopOptions,
    sign: f64,
    bad: &dyn Fn(String) -> AnyLoopError,
) -> Result<(&'static str, Eval, Vec<C64>, Vec<f64>), AnyLoopError> {
    let name = input.source.as_str();
    Ok(match &input.model {
        LoopModel::StateSpace {
            a,
            b,
            c,
            d,
            delay_s,
        } => {
            let k = Kernel::new(&Lti {
                a: a.clone(),
                b: b.clone(),
                c: c.clone(),
                d: d.clone(),
            })
            .ok_or_else(|| LoopError::Schur(name.to_string()))?;
            let poles = k.poles();
            let mut corners: Vec<f64> = poles.iter().map(|p| p.norm()).collect();
            corners.extend(delay_s.iter().filter(|t| **t > 0.0).map(|t| 1.0 / t));
            let eval = Eval::Kernel {
                k,
                delay_s: delay_s.clone(),
                sign,
            };
            ("state_space", eval, poles, corners)
        }
        LoopModel::Transfer { entries, delay_s } => {
            let poles: Vec<C64> = entries.iter().flatten().flat_map(|e| e.poles()).collect();
            let mut corners: Vec<f64> = poles.iter().map(|p| p.norm()).collect();
            corners.extend(
                entries
                    .iter()
                    .flatten()
                    .flat_map(|e| e.zeros())
                    .map(|z| z.norm()),
            );
            corners.extend(delay_s.iter().filter(|t| **t > 0.0).map(|t| 1.0 / t));
            let eval = Eval::Transfer {
                entries: entries.clone(),
                delay_s: delay_s.clone(),
                sign,
            };
            ("transfer", eval, poles, corners)
        }
        LoopModel::Response { freq_rad_s, values } => {
            if opt.grid.is_some() {
                return Err(bad("a measured frequency response is analysed on its own frequencies: no grid options".into()));
            }
            let loops = values.iter().map(|v| Interp::new(freq_rad_s, v)).collect();
            (
                "response",
                Eval::Response { loops, sign },
                Vec::new(),
                Vec::new(),
            )
        }
    })
}

/// The analysis grid, rad/s: a measured response's own frequencies, the options' or
/// the file's grid, or a log grid over the corners; refined where a delay turns the
/// phase by more than π/8 between points.
fn analysis_grid_of(
    input: &LoopInput,
    opt: &LoopOptions,
    poles: &[C64],
    corners: Vec<f64>,
    bad: &dyn Fn(String) -> AnyLoopError,
) -> Result<Vec<f64>, AnyLoopError> {
    let grid: Vec<f64> = match (&input.model, &opt.grid, &input.freq_hz) {
        (LoopModel::Response { freq_rad_s, .. }, _, _) => freq_rad_s.clone(),
        (_, Some(g), _) => {
            grid_with_poles(TWO_PI * g.f_min_hz, TWO_PI * g.f_max_hz, g.n_points, poles)
        }
        (_, None, Some(f)) => f.iter().map(|f| f * TWO_PI).collect(),
        (_, None, None) => {
            let c: Vec<f64> = corners
                .into_iter()
                .filter(|w| *w > 1e-9 && w.is_finite())
                .collect();
            let (lo, hi) = if c.is_empty() {
                (1e-2, 1e2)
            } else {
                let lo = c.iter().cloned().fold(f64::INFINITY, f64::min);
                let hi = c.iter().cloned().fold(0.0, f64::max);
                // Four decades below the slowest corner: a disk margin may peak as
                // ω → 0 (MATLAB's spinning satellite does).
                (lo / 1e4, hi * 100.0)
            };
            let points = ((300.0 * (hi / lo).log10()).ceil() as usize).max(2000);
            grid_with_poles(lo, hi, points, poles)
        }
    };
    // A delay turns the phase by ωτ: where the log grid's steps exceed π/8 of that
    // turn, crossings would slip between points (the grid a file gives is kept).
    let max_delay = match &input.model {
        LoopModel::StateSpace { delay_s, .. } | LoopModel::Transfer { delay_s, .. } => {
            delay_s.iter().cloned().fold(0.0, f64::max)
        }
        LoopModel::Response { .. } => 0.0,
    };
    let grid = if max_delay > 0.0 && !(opt.grid.is_none() && input.freq_hz.is_some()) {
        let step = std::f64::consts::PI / (8.0 * max_delay);
        // Bounded before allocating: a long delay over a wide band is millions of points.
        let (lo, hi) = (
            grid.first().copied().unwrap_or(0.0),
            grid.last().copied().unwrap_or(0.0),
        );
        let estimate = (hi - lo) / step + grid.len() as f64;
        if estimate > MAX_GRID_POINTS as f64 {
            return Err(bad(format!(
                "delay_s = {max_delay} s turns the phase by π/8 every {step:.3e} rad/s: {estimate:.3e} analysis points up to {:.3e} Hz, more than {MAX_GRID_POINTS}; give a grid (f_min_hz, f_max_hz) that ends lower, or check the delay's unit",
                hi / TWO_PI
            )));
        }
        let mut fine = Vec::with_capacity(grid.len());
        for w in grid.windows(2) {
            fine.push(w[0]);
            let k = ((w[1] - w[0]) / step).ceil() as usize;
            for j in 1..k {
                fine.push(w[0] + (w[1] - w[0]) * j as f64 / k as f64);
            }
        }
        fine.extend(grid.last());
        fine
    } else {
        grid
    };
    Ok(grid)
}

/// Most frequencies a loop is analysed at (each a complex solve of the loop's size).
pub const MAX_GRID_POINTS: usize = 1_000_000;
