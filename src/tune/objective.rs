//! The tuning objective: at a candidate design, every requirement of the study on
//! every design plant, judged by the acceptance check itself (the worst value per
//! plant over loops, conditions and flight times that `flexmc check` reads), and every
//! performance goal, as normalized slacks (positive: met with room to spare).

use rayon::prelude::*;

use crate::dataset::run::result_tables;
use crate::dataset::table::{Table, Values};
use crate::frequency::metrics::{lookup, Source};
use crate::schema::study::{Comparator, Requirement};
use crate::schema::tune::{Goal, GoalPlants, TuneFile};
use crate::stats::check::check_tables;
use crate::study::cached::{controller_only_blocker, CachedSample};
use crate::study::definition::Study;
use crate::study::evaluate::{Evaluator, SampleResult, SampleStatus};

use super::params::{study_at, Parameter};
use super::TuneError;

/// The slack of a requirement or goal that has no value on a plant (the sample
/// failed, or every crossing lies in a mode window): clearly violated, finite for the
/// optimizer.
pub const MISSING_SLACK: f64 = -2.0;
/// Slacks are capped here (an infinite margin is no better than a large one).
pub const MAX_SLACK: f64 = 10.0;
/// And floored here (a margin of −∞ is a violation like any large one).
pub const MIN_SLACK: f64 = -1e3;

/// What one slack judges.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    /// The requirement's or goal's name.
    pub name: String,
    /// The metric.
    pub metric: String,
    /// `metric >= bound` or `<=`.
    pub comparator: Comparator,
    /// The bound on the design plants (the requirement's limit with its pad, or the
    /// goal's limit).
    pub bound: f64,
    /// Metric change per unit of slack.
    pub scale: f64,
    /// The plant's label in the tables the check reads: a design sample's id, k + 1 for
    /// the nominal, k + 2 + j for the j-th sample taken from a dataset.
    pub plant: u64,
    /// The plant in words: "the nominal plant", "design sample 5", "dataset sample 812".
    pub plant_name: String,
    /// A goal (true) or a requirement of the study.
    pub goal: bool,
    /// A feasibility constraint (must hold, does not count toward the margin
    /// objective).
    pub hard: bool,
}

impl Constraint {
    fn slack(&self, value: Option<f64>) -> f64 {
        match value {
            None => MISSING_SLACK,
            Some(v) if v.is_nan() => MISSING_SLACK,
            Some(v) => {
                let d = match self.comparator {
                    Comparator::AtLeast => v - self.bound,
                    Comparator::AtMost => self.bound - v,
                };
                // Finite both ways (a checkpoint stores slacks as JSON numbers).
                (d / self.scale).clamp(MIN_SLACK, MAX_SLACK)
            }
        }
    }
}

/// A goal with its bound fixed (a relative goal against the baseline).
#[derive(Debug, Clone)]
struct ResolvedGoal {
    spec: Goal,
    bound: f64,
    scale: f64,
}

/// The objective of one tuning problem.
pub struct Objective {
    study: Study,
    /// Dispersed design samples drawn (ids 1..=k).
    k: u64,
    params: Vec<Parameter>,
    evaluator: Evaluator,
    columns: Vec<String>,
    /// Design sample ids judged (those the baseline does not reject).
    pub plants: Vec<u64>,
    /// Design samples the baseline rejects (their draws make the vehicle invalid
    /// whatever the control): left out, listed in the output.
    pub rejected: Vec<u64>,
    /// Samples of an existing dataset in the design set (their ids there).
    pub dataset_plants: Vec<u64>,
    /// The evaluator of that dataset's draws (its N and seed).
    dataset: Option<Evaluator>,
    reqs: Vec<Requirement>,
    req_scale: Vec<f64>,
    req_hard: Vec<bool>,
    goals: Vec<ResolvedGoal>,
    /// What each slack judges, in slack order.
    pub constraints: Vec<Constraint>,
    /// The plants of [`Objective::order`] assembled once, when the candidates are
    /// evaluated controller-only (empty: every evaluation is a full one).
    cached: Vec<CachedSample>,
    /// Whether a requirement or goal reads the closed-loop eigenvalues (then every
    /// controller-only evaluation computes them too).
    eigen: bool,
    /// How candidates are evaluated, in words (recorded in the output).
    pub evaluation: String,
}

/// The label of the nominal plant in the tables the check reads (the check leaves
/// sample 0, a dataset's nominal, out of its verdicts).
fn nominal_label(k: u64) -> u64 {
    k + 1
}

/// Default metric change per unit of slack: by unit, else the bound's magnitude.
fn default_scale(metric: &str, bound: f64, modes: bool) -> f64 {
    match lookup(metric, modes).map(|m| m.unit) {
        Some("deg") => 10.0,
        Some("dB") => 3.0,
        Some("1/s") => 0.1,
        _ if bound.abs() > 0.0 => bound.abs(),
        _ => 1.0,
    }
}

impl Objective {
    /// The objective of `tune` on `study` (its structural changes applied) with
    /// resolved `params`; evaluates the starting design to leave out plants it
    /// rejects, and `baseline` (the study as its file defines it, at the design's
    /// conditions and times: [`super::Tuning::design_baseline`]) to fix relative goals.
    pub fn new(
        source: &str,
        tune: &TuneFile,
        study: &Study,
        baseline: &Study,
        params: Vec<Parameter>,
    ) -> Result<Objective, TuneError> {
        if baseline.vehicles.len() != study.vehicles.len() {
            return Err(TuneError::Internal(format!(
                "the baseline has {} analysed conditions and times, the design {}: pass Tuning::design_baseline",
                baseline.vehicles.len(),
                study.vehicles.len()
            )));
        }
        let def = study.definition();
        let k = tune.design.samples;
        if def.requirements.is_empty() {
            return Err(TuneError::Field {
                path: source.to_string(),
                field: "study".into(),
                reason: format!("{} states no requirements to tune for", study.path),
            });
        }
        if let Some((i, r)) = def
            .requirements
            .iter()
            .enumerate()
            .find(|(_, r)| r.channel.is_some())
        {
            return Err(TuneError::Field {
                path: source.to_string(),
                field: "study".into(),
                reason: format!(
                    "requirements[{i}] ('{}') is on a time-history channel: tuning judges margins and modes requirements only",
                    r.name
                ),
            });
        }
        let seed = tune.design.seed;
        if seed == def.seed {
            return Err(TuneError::Field {
                path: source.to_string(),
                field: "design.seed".into(),
                reason: format!(
                    "{seed} is the study's own seed: the design set must not be the verification draw"
                ),
            });
        }
        // Margins only: the requirements tuned are margins and modes requirements.
        let evaluator = Evaluator::new(study, k, seed)?.with_simulation(None);
        // The evaluator's samplers already resolved the dispersions.
        let columns = evaluator.columns();
        let mut reqs = def.requirements.clone();
        let mut req_scale = Vec::new();
        for r in &mut reqs {
            let pad = tune.pad.get(&r.metric).copied().unwrap_or(0.0);
            r.limit = match r.comparator {
                Comparator::AtLeast => r.limit + pad,
                Comparator::AtMost => r.limit - pad,
            };
            let scale = tune
                .scale
                .get(&r.metric)
                .copied()
                .unwrap_or_else(|| default_scale(&r.metric, r.limit, r.mode.is_some()));
            req_scale.push(scale);
        }
        let mut obj = Objective {
            study: study.clone(),
            k,
            params,
            evaluator,
            columns,
            plants: (1..=k).collect(),
            rejected: Vec::new(),
            dataset_plants: Vec::new(),
            dataset: None,
            reqs,
            req_scale,
            req_hard: def
                .requirements
                .iter()
                .map(|r| tune.feasibility.contains(&r.metric))
                .collect(),
            goals: Vec::new(),
            constraints: Vec::new(),
            cached: Vec::new(),
            eigen: false,
            evaluation: String::new(),
        };
        let x0: Vec<f64> = obj.params.iter().map(|p| p.initial).collect();
        let base = obj.results(&x0);
        obj.rejected = base
            .iter()
            .filter(|r| r.id <= k && r.status == SampleStatus::Rejected)
            .map(|r| r.id)
            .collect();
        obj.plants.retain(|id| !obj.rejected.contains(id));
        let start = base.last().expect("the nominal result");
        if start.status != SampleStatus::Ok {
            return Err(TuneError::Baseline(start.message.clone()));
        }
        let nominal = &obj.evaluator.evaluate(baseline, 0);
        if nominal.status != SampleStatus::Ok {
            return Err(TuneError::Baseline(nominal.message.clone()));
        }
        obj.goals = resolve_goals(source, tune, nominal, &obj.reqs)?;
        if let Some(dir) = &tune.design.from_dataset {
            let (ev, ids) = worst_of_dataset(source, dir, tune.design.worst, baseline)?;
            obj.dataset = Some(ev);
            obj.dataset_plants = ids;
        }
        obj.constraints = obj.labels();
        obj.eigen = obj.reads_eigenvalues();
        obj.controller_only(&x0)?;
        Ok(obj)
    }

    /// Whether a requirement or goal reads the closed-loop eigenvalue summary.
    fn reads_eigenvalues(&self) -> bool {
        let eig = |metric: &str, modes: bool| {
            lookup(metric, modes).is_some_and(|m| matches!(m.source, Source::Eigen(_)))
        };
        self.reqs.iter().any(|r| eig(&r.metric, r.mode.is_some()))
            || self
                .goals
                .iter()
                .any(|g| eig(&g.spec.metric, g.spec.mode.is_some()))
    }

    /// Switches to controller-only evaluation when the problem allows it (only
    /// control-law numbers are tuned and none is dispersed): assembles every plant of
    /// [`Objective::order`] once and checks that the cached evaluation of the starting
    /// design gives the full evaluation's slacks bit for bit.
    fn controller_only(&mut self, x0: &[f64]) -> Result<(), TuneError> {
        let servo = self.params.iter().flat_map(|p| p.paths.iter()).find(|p| {
            !p.starts_with("control.")
                || (p.contains("actuators") && !(p.ends_with(".delay_s") || p.contains(".mix")))
        });
        let blocker = controller_only_blocker(&self.study).or_else(|| {
            servo.map(|p| {
                format!("'{p}' changes the plant (only control-law numbers are re-evaluated on cached plants)")
            })
        });
        if let Some(why) = blocker {
            self.evaluation = format!("full (every candidate assembles its plants: {why})");
            return Ok(());
        }
        let full = self.slacks(x0)?;
        self.cached = self
            .order()
            .par_iter()
            .map(|(_, ev, id, _)| ev.cache_sample(&self.study, *id))
            .collect();
        let cached = self.slacks(x0)?;
        if let Some(((a, b), c)) = full
            .iter()
            .zip(&cached)
            .zip(&self.constraints)
            .find(|((a, b), _)| a.to_bits() != b.to_bits())
        {
            return Err(TuneError::Internal(format!(
                "the controller-only evaluation of the starting design differs from its full evaluation: '{}' on {} has slack {a} fully evaluated, {b} controller-only",
                c.name, c.plant_name
            )));
        }
        self.evaluation = format!(
            "controller-only ({} plants assembled once{})",
            self.cached.len(),
            if self.eigen {
                "; closed-loop eigenvalues per candidate, a requirement reads them"
            } else {
                ""
            }
        );
        Ok(())
    }

    /// The parameters.
    pub fn params(&self) -> &[Parameter] {
        &self.params
    }

    /// The plants in slack order: (label in the check's tables, evaluator, sample id,
    /// name); the design samples, the dataset's, then the nominal.
    fn order(&self) -> Vec<(u64, &Evaluator, u64, String)> {
        let k = self.k;
        let mut out: Vec<(u64, &Evaluator, u64, String)> = self
            .plants
            .iter()
            .map(|&id| (id, &self.evaluator, id, format!("design sample {id}")))
            .collect();
        if let Some(ev) = &self.dataset {
            for (j, &id) in self.dataset_plants.iter().enumerate() {
                out.push((k + 2 + j as u64, ev, id, format!("dataset sample {id}")));
            }
        }
        out.push((
            nominal_label(k),
            &self.evaluator,
            0,
            "the nominal plant".into(),
        ));
        out
    }

    /// Every constraint's label, in slack order: per requirement, every plant of
    /// [`Objective::order`]; then per goal its plants.
    fn labels(&self) -> Vec<Constraint> {
        let mut out = Vec::new();
        let plants: Vec<(u64, String)> = self
            .order()
            .into_iter()
            .map(|(l, _, _, n)| (l, n))
            .collect();
        for ((r, scale), hard) in self.reqs.iter().zip(&self.req_scale).zip(&self.req_hard) {
            for (p, name) in &plants {
                out.push(Constraint {
                    name: r.name.clone(),
                    metric: r.metric.clone(),
                    comparator: r.comparator,
                    bound: r.limit,
                    scale: *scale,
                    plant: *p,
                    plant_name: name.clone(),
                    goal: false,
                    hard: *hard,
                });
            }
        }
        for g in &self.goals {
            let on: Vec<(u64, String)> = match g.spec.plants {
                GoalPlants::Nominal => plants.last().cloned().into_iter().collect(),
                GoalPlants::All => plants.clone(),
            };
            for (p, name) in on {
                out.push(Constraint {
                    name: g.spec.name.clone(),
                    metric: g.spec.metric.clone(),
                    comparator: g.spec.comparator,
                    bound: g.bound,
                    scale: g.scale,
                    plant: p,
                    plant_name: name,
                    goal: true,
                    hard: !g.spec.margin,
                });
            }
        }
        out
    }

    /// The design plants' results at parameter values `x` (the nominal last, with its
    /// id relabelled for the check), analysed in parallel.
    fn results(&self, x: &[f64]) -> Vec<SampleResult> {
        let st = study_at(&self.study, &self.params, x);
        if !self.cached.is_empty() {
            return self
                .order()
                .par_iter()
                .zip(&self.cached)
                .map(|((label, ev, _, _), cs)| {
                    let mut r = ev.evaluate_cached(&st, cs, self.eigen);
                    r.id = *label;
                    r
                })
                .collect();
        }
        self.order()
            .par_iter()
            .map(|(label, ev, id, _)| {
                let mut r = ev.evaluate(&st, *id);
                r.id = *label;
                r
            })
            .collect()
    }

    /// The slacks at parameter values `x`, in [`Objective::constraints`] order.
    pub fn slacks(&self, x: &[f64]) -> Result<Vec<f64>, TuneError> {
        let results = self.results(x);
        let t = result_tables(&results, &self.columns)?;
        let batch = |t: &Option<Table>| -> Result<Vec<_>, TuneError> {
            Ok(match t {
                Some(t) => vec![t.batch().map_err(|e| TuneError::Internal(e.to_string()))?],
                None => Vec::new(),
            })
        };
        let samples = vec![t
            .samples
            .batch()
            .map_err(|e| TuneError::Internal(e.to_string()))?];
        let verdicts = check_tables(
            &samples,
            &batch(&t.margins)?,
            &batch(&t.modes)?,
            &[],
            &self.reqs,
        )?;
        let n_plants = self.plants.len() + self.dataset_plants.len() + 1;
        let mut out = Vec::with_capacity(self.constraints.len());
        let mut c = self.constraints.iter();
        for v in &verdicts {
            let worst: std::collections::BTreeMap<u64, f64> = v.samples.iter().copied().collect();
            for _ in 0..n_plants {
                let con = c.next().expect("a label per slack");
                out.push(con.slack(worst.get(&con.plant).copied()));
            }
        }
        for con in c {
            let g = self
                .goals
                .iter()
                .find(|g| g.spec.name == con.name)
                .expect("a goal per goal label");
            let r = results.iter().find(|r| r.id == con.plant);
            out.push(con.slack(r.and_then(|r| goal_value(&g.spec, r))));
        }
        Ok(out)
    }

    /// The parameter values at unit coordinates `u`.
    pub fn values(&self, u: &[f64]) -> Vec<f64> {
        self.params
            .iter()
            .zip(u)
            .map(|(p, u)| p.value(*u))
            .collect()
    }
}

/// The tuning file's goals with their bounds fixed: a relative goal against the
/// baseline's nominal result; refused naming the field when the metric or mode is
/// unknown or the bound is not given exactly once.
fn resolve_goals(
    source: &str,
    tune: &TuneFile,
    nominal: &SampleResult,
    reqs: &[Requirement],
) -> Result<Vec<ResolvedGoal>, TuneError> {
    let mut out = Vec::new();
    for (i, g) in tune.goals.iter().enumerate() {
        let field = |f: &str| format!("goals[{i}].{f}");
        let bad = |f: &str, reason: String| TuneError::Field {
            path: source.to_string(),
            field: field(f),
            reason,
        };
        // Slacks, tables and printouts name a goal by its name: one name, one goal.
        if tune.goals[..i].iter().any(|o| o.name == g.name) || reqs.iter().any(|r| r.name == g.name)
        {
            return Err(bad(
                "name",
                format!(
                    "'{}' already names another goal or a requirement of the study",
                    g.name
                ),
            ));
        }
        let modes = g.mode.is_some();
        if lookup(&g.metric, modes).is_none() {
            return Err(bad(
                "metric",
                format!(
                    "'{}' is not a {}-table metric",
                    g.metric,
                    if modes { "modes" } else { "margins" }
                ),
            ));
        }
        if let Some(m) = &g.mode {
            let known = nominal.conditions.iter().any(|c| {
                c.margins
                    .as_ref()
                    .is_some_and(|r| r.modes.iter().any(|x| x.mode == *m || x.kind.as_str() == m))
            });
            if !known {
                return Err(bad(
                    "mode",
                    format!("no mode '{m}' (a mode's name, or elastic or slosh) in the nominal plant's modes table"),
                ));
            }
        }
        let bound = match (g.limit, g.relative) {
            (Some(l), None) => l,
            (None, Some(f)) => {
                let v = goal_value(g, nominal).ok_or_else(|| {
                    bad(
                        "relative",
                        format!("the baseline design has no {} to be relative to", g.metric),
                    )
                })?;
                f * v
            }
            _ => {
                return Err(bad(
                    "limit",
                    "give exactly one of limit and relative".into(),
                ))
            }
        };
        let scale = tune
            .scale
            .get(&g.metric)
            .copied()
            .unwrap_or_else(|| default_scale(&g.metric, bound, modes));
        out.push(ResolvedGoal {
            spec: g.clone(),
            bound,
            scale,
        });
    }
    Ok(out)
}

/// The evaluator of dataset `dir`'s draws (relative to the tuning file `source`) and,
/// per requirement of `study`, the ids of its `n` samples with the worst values, in
/// id order; refused when the dataset is incomplete or of another study.
fn worst_of_dataset(
    source: &str,
    dir: &str,
    n: usize,
    study: &Study,
) -> Result<(Evaluator, Vec<u64>), TuneError> {
    let path = std::path::Path::new(source)
        .parent()
        .unwrap_or(std::path::Path::new("."))
        .join(dir);
    let ds = crate::dataset::integrity::Dataset::open(&path, false)?;
    let m = &ds.manifest;
    if m.study_hash != crate::study::definition::text_hash(&study.text) {
        return Err(TuneError::Field {
            path: source.to_string(),
            field: "design.from_dataset".into(),
            reason: format!(
                "{} is a dataset of another study text than {} (its study hash differs)",
                path.display(),
                study.path
            ),
        });
    }
    let reqs = &study.definition().requirements;
    let verdicts = crate::stats::check::check(&ds, reqs)?;
    let mut ids = Vec::new();
    for (v, r) in verdicts.iter().zip(reqs) {
        let mut s = v.samples.clone();
        match r.comparator {
            Comparator::AtLeast => s.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0))),
            Comparator::AtMost => s.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0))),
        }
        ids.extend(s.iter().take(n).map(|p| p.0));
    }
    ids.sort_unstable();
    ids.dedup();
    let ev = Evaluator::new(study, m.samples, m.seed)?.with_simulation(None);
    Ok((ev, ids))
}

/// A goal's value on one plant's result: the worst over its conditions and loops (the
/// goal's loop only, if it names one); None when the sample failed or has no value.
fn goal_value(g: &Goal, r: &SampleResult) -> Option<f64> {
    if r.status != SampleStatus::Ok {
        return None;
    }
    let mut worst: Option<f64> = None;
    for c in &r.conditions {
        let Some(m) = &c.margins else { continue };
        let t = match &g.mode {
            Some(_) => crate::dataset::tables::modes_table(m),
            None => crate::dataset::tables::margins_table(m),
        };
        let (Some(vals), Some(loops)) = (column_f64(&t, &g.metric), column_str(&t, "loop")) else {
            continue;
        };
        let modes = column_str(&t, "mode").unwrap_or_default();
        let kinds = column_str(&t, "kind").unwrap_or_default();
        for (i, (v, l)) in vals.iter().zip(loops).enumerate() {
            if g.loop_name.as_ref().is_some_and(|n| *n != l) {
                continue;
            }
            if let Some(want) = &g.mode {
                let hit = modes.get(i) == Some(want) || kinds.get(i) == Some(want);
                if !hit {
                    continue;
                }
            }
            let Some(v) = v else { return None };
            worst = Some(match (worst, g.comparator) {
                (None, _) => *v,
                (Some(w), Comparator::AtLeast) => w.min(*v),
                (Some(w), Comparator::AtMost) => w.max(*v),
            });
        }
    }
    worst
}

fn column<'t>(t: &'t Table, name: &str) -> Option<&'t Values> {
    t.columns.iter().find(|c| c.0 == name).map(|c| &c.2)
}

fn column_f64<'t>(t: &'t Table, name: &str) -> Option<&'t Vec<Option<f64>>> {
    match column(t, name)? {
        Values::F64(v) => Some(v),
        _ => None,
    }
}

fn column_str(t: &Table, name: &str) -> Option<Vec<String>> {
    match column(t, name)? {
        Values::Str(v) => Some(v.clone()),
        Values::Runs(r) => Some(
            r.iter()
                .flat_map(|(s, n)| std::iter::repeat_n(s.clone(), *n))
                .collect(),
        ),
        _ => None,
    }
}
