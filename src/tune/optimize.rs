//! The max–min driver: maximize the smallest of the soft slacks s_j(u) over the unit
//! cube subject to the hard ones staying non-negative, as COBYLA on the epigraph
//! (maximize t subject to s_j(u) − t ≥ 0 for soft j, s_k(u) ≥ 0 for hard k), from
//! several starts. One evaluation of the slack vector serves the objective and all
//! constraints at a point (COBYLA asks for them one by one).

use std::cell::RefCell;

use rand::{RngExt, SeedableRng};

/// Budget and starts.
#[derive(Debug, Clone)]
pub struct Settings {
    /// Most slack evaluations over all starts.
    pub max_evaluations: usize,
    /// Number of starts (the first from `u0`).
    pub starts: usize,
    /// Seed of the other starts.
    pub seed: u64,
    /// Initial step in unit coordinates.
    pub step: f64,
    /// Final step in unit coordinates.
    pub tolerance: f64,
}

/// One evaluated point.
#[derive(Debug, Clone)]
pub struct Point {
    /// Start it belongs to (0 = the given initial point).
    pub start: usize,
    /// Unit coordinates.
    pub u: Vec<f64>,
    /// The slacks there.
    pub slacks: Vec<f64>,
}

/// How good a slack vector is: the most violated hard slack (0 when all hold), then
/// the smallest soft slack; larger is better, compared in that order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// min(0, smallest hard slack).
    pub violation: f64,
    /// Smallest soft slack.
    pub margin: f64,
    /// The index of the slack that sets the score (the most violated hard one, else
    /// the smallest soft one).
    pub binding: usize,
}

impl Score {
    /// Whether `self` is better than `other`.
    pub fn better_than(&self, other: &Score) -> bool {
        (self.violation, self.margin) > (other.violation, other.margin)
    }
}

/// The score of slacks `s` with mask `hard` (NaN counts as −∞).
pub fn score(s: &[f64], hard: &[bool]) -> Score {
    let fix = |v: f64| if v.is_nan() { f64::NEG_INFINITY } else { v };
    let (mut hv, mut hi) = (0.0, usize::MAX);
    let (mut sm, mut si) = (f64::INFINITY, 0);
    for (j, &v) in s.iter().enumerate() {
        let v = fix(v);
        if hard.get(j).copied().unwrap_or(false) {
            if v < hv {
                (hv, hi) = (v, j);
            }
        } else if v < sm {
            (sm, si) = (v, j);
        }
    }
    Score {
        violation: hv,
        margin: sm,
        binding: if hi != usize::MAX { hi } else { si },
    }
}

/// What the search found.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The best point (largest smallest slack; ties: the first found).
    pub best: Point,
    /// Every evaluated point, in order.
    pub history: Vec<Point>,
    /// Whether the budget ran out before the last start converged.
    pub budget_exhausted: bool,
}

/// Maximizes min over soft j of s_j(u) over u ∈ [0, 1]^n subject to s_k(u) ≥ 0 for
/// hard k (`hard[j]`). `eval(u)` gives the m slacks (the same m every time) or an
/// error that stops the search; `on_point` sees every evaluated point (progress,
/// checkpoints) and may ask to stop by returning false.
pub fn maximize_min<E>(
    u0: &[f64],
    hard: &[bool],
    settings: &Settings,
    mut eval: impl FnMut(&[f64]) -> Result<Vec<f64>, E>,
    mut on_point: impl FnMut(&Point) -> bool,
) -> Result<Outcome, E> {
    let n = u0.len();
    let first = eval(u0)?;
    let m = first.len();
    let p0 = Point {
        start: 0,
        u: u0.to_vec(),
        slacks: first,
    };
    let mut history = vec![p0.clone()];
    let mut stop = !on_point(&p0);
    let mut rng = rand::rngs::ChaCha12Rng::seed_from_u64(settings.seed);
    let starts: Vec<Vec<f64>> = (0..settings.starts.max(1))
        .map(|k| {
            if k == 0 {
                u0.to_vec()
            } else {
                (0..n).map(|_| rng.random::<f64>()).collect()
            }
        })
        .collect();
    let per_start = (settings.max_evaluations / starts.len()).max(n + 3);
    let mut budget_exhausted = false;
    for (k, s0) in starts.iter().enumerate() {
        if stop || history.len() >= settings.max_evaluations {
            budget_exhausted = !stop;
            break;
        }
        let remaining = settings.max_evaluations.saturating_sub(history.len());
        let budget = per_start.min(remaining.max(1));
        let t0 = if k == 0 {
            score(&history[0].slacks, hard).margin
        } else {
            0.0
        };
        let slacks0 = history[0].slacks.clone();
        let state = RefCell::new(State {
            key: Vec::new(),
            slacks: Vec::new(),
            error: None,
            stop: false,
        });
        let slacks_at = |z: &[f64]| -> Vec<f64> {
            let mut st = state.borrow_mut();
            if st.error.is_some() || st.stop {
                return vec![f64::NEG_INFINITY; m];
            }
            let u: Vec<f64> = z[..n].iter().map(|x| x.clamp(0.0, 1.0)).collect();
            if st.key != u {
                let reuse = (k == 0 && u == u0).then(|| slacks0.clone());
                let s = match reuse {
                    Some(s) => s,
                    None => match eval(&u) {
                        Ok(s) if s.len() == m => s,
                        Ok(s) => panic!("slack count changed from {m} to {}", s.len()),
                        Err(e) => {
                            st.error = Some(e);
                            return vec![f64::NEG_INFINITY; m];
                        }
                    },
                };
                let p = Point {
                    start: k,
                    u: u.clone(),
                    slacks: s.clone(),
                };
                if !on_point(&p) {
                    st.stop = true;
                }
                history.push(p);
                st.key = u;
                st.slacks = s;
            }
            st.slacks.clone()
        };
        let slacks_at = RefCell::new(slacks_at);
        let mut z0 = s0.clone();
        z0.push(t0.clamp(-T_BOUND, T_BOUND));
        let mut bounds = vec![(0.0, 1.0); n];
        bounds.push((-T_BOUND, T_BOUND));
        let objective = |z: &[f64], _: &mut ()| {
            // Evaluates (and caches) the slacks at z; the objective is −t.
            let _ = (slacks_at.borrow_mut())(z);
            -z[n]
        };
        let cons: Vec<Box<dyn Fn(&[f64], &mut ()) -> f64 + '_>> = (0..m)
            .map(|j| {
                let f = &slacks_at;
                let h = hard.get(j).copied().unwrap_or(false);
                Box::new(move |z: &[f64], _: &mut ()| {
                    let s = (f.borrow_mut())(z);
                    let v = s[j].clamp(-T_BOUND, T_BOUND);
                    if h {
                        v
                    } else {
                        v - z[n]
                    }
                }) as Box<dyn Fn(&[f64], &mut ()) -> f64 + '_>
            })
            .collect();
        let tol = cobyla::StopTols {
            xtol_abs: vec![settings.tolerance; n + 1],
            ..Default::default()
        };
        let _ = cobyla::minimize(
            objective,
            &z0,
            &bounds,
            &cons,
            (),
            budget,
            cobyla::RhoBeg::All(settings.step),
            Some(tol),
        );
        // The closures borrow `state`; they end here.
        drop(cons);
        let _ = slacks_at;
        let st = state.into_inner();
        if let Some(e) = st.error {
            return Err(e);
        }
        stop |= st.stop;
    }
    let best = history
        .iter()
        .fold(None::<&Point>, |b, p| match b {
            Some(b) if !score(&p.slacks, hard).better_than(&score(&b.slacks, hard)) => Some(b),
            _ => Some(p),
        })
        .cloned()
        .unwrap_or(p0);
    if history.len() >= settings.max_evaluations {
        budget_exhausted = true;
    }
    Ok(Outcome {
        best,
        history,
        budget_exhausted,
    })
}

/// Bound on the epigraph variable t (slacks are clamped to it).
const T_BOUND: f64 = 20.0;

struct State<E> {
    key: Vec<f64>,
    slacks: Vec<f64>,
    error: Option<E>,
    stop: bool,
}
