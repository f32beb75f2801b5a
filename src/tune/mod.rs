//! Tuning (`flexmc tune`): fit control-system values, declared by definition path with
//! bounds, so that a study's requirements hold with the most room over a design set of
//! dispersed plants, subject to performance goals; then verify the tuned design on a
//! fresh Monte Carlo of the study (docs/tuning.md).
//!
//! The objective is the smallest normalized slack over every requirement, design plant
//! and goal ([`objective`]), judged by the acceptance check itself; the search is
//! COBYLA on its epigraph from several starts ([`optimize`]).

mod files;
pub mod objective;
pub mod optimize;
pub mod params;

use std::path::{Path, PathBuf};

use crate::dataset::table::{Table, Values};
use crate::schema::tune::TuneFile;
use crate::study::definition::Study;

pub use files::{write_tuned, TunedFiles};
pub use objective::{Constraint, Objective};
pub use optimize::{Outcome, Point, Score, Settings};
pub use params::Parameter;

/// Why a tuning could not be set up or run.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The tuning file or its study could not be read or parsed.
    #[error(transparent)]
    Input(#[from] crate::schema::InputError),
    /// A bad value in the tuning file.
    #[error("{path}: {field}: {reason}")]
    Field {
        /// The tuning file.
        path: String,
        /// The field path.
        field: String,
        /// Why.
        reason: String,
    },
    /// The study's dispersions could not be applied.
    #[error(transparent)]
    Dispersion(#[from] crate::study::dispersion::DispersionError),
    /// The design set's evaluator could not be built.
    #[error(transparent)]
    Evaluate(#[from] crate::study::evaluate::EvaluateError),
    /// The requirements could not be judged.
    #[error(transparent)]
    Check(#[from] crate::stats::check::CheckError),
    /// A table could not be built or written.
    #[error(transparent)]
    Output(#[from] crate::dataset::table::OutputError),
    /// The verification run failed.
    #[error(transparent)]
    Run(#[from] crate::dataset::run::RunError),
    /// The verification dataset could not be read.
    #[error(transparent)]
    Integrity(#[from] crate::dataset::integrity::IntegrityError),
    /// The baseline design's nominal plant cannot be analysed.
    #[error("the baseline design's nominal plant: {0}")]
    Baseline(String),
    /// A tuned file could not be written.
    #[error("{path}: {reason}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// A bug, not an input problem.
    #[error("internal: {0}")]
    Internal(String),
}

/// A loaded tuning problem: the file, its study and the resolved parameters.
#[derive(Debug, Clone)]
pub struct Tuning {
    /// The tuning file, as given.
    pub source: String,
    /// Its definition.
    pub file: TuneFile,
    /// The study it tunes (its file resolved against the tuning file's directory), with
    /// the tuning file's structural changes applied.
    pub study: Study,
    /// The study as its file defines it (the verification's baseline).
    pub baseline: Study,
    /// The resolved parameters, in file order.
    pub params: Vec<Parameter>,
}

impl Tuning {
    /// Reads a tuning file and its study and resolves every parameter against every
    /// analysed vehicle.
    pub fn load(path: &Path) -> Result<Tuning, TuneError> {
        let source = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| crate::schema::InputError::Io {
            path: source.clone(),
            source: e,
        })?;
        let file: TuneFile = crate::schema::parse_toml_as(&text, &source)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let baseline = Study::load(&normalize(&dir.join(&file.study)))?;
        if !baseline.definition().set.is_empty() {
            // The tuned files are written from the vehicle files; a [[set]] kept in the
            // tuned study would then override a tuned parameter it names.
            return Err(TuneError::Field {
                path: source,
                field: "study".into(),
                reason: format!(
                    "{} sets values with [[set]]: write them into its vehicle files before tuning",
                    baseline.path
                ),
            });
        }
        let mut study = baseline.clone();
        let over_flight = study.vehicles.iter().any(|sc| sc.t_s.is_some());
        if over_flight && !file.parameters.is_empty() {
            return Err(TuneError::Field {
                path: source,
                field: "parameters".into(),
                reason: format!(
                    "{} analyses a flight over flight time: tune its gain schedule with [[schedule]] knots and its mass states' control values with [[per_state]]",
                    study.path
                ),
            });
        }
        if !over_flight && !file.schedule.is_empty() {
            return Err(TuneError::Field {
                path: source,
                field: "schedule".into(),
                reason: format!("{} has no flight condition to schedule over", study.path),
            });
        }
        if !over_flight && !file.per_state.is_empty() {
            return Err(TuneError::Field {
                path: source,
                field: "per_state".into(),
                reason: format!("{} has no flight condition with mass states", study.path),
            });
        }
        if file.parameters.is_empty() && file.schedule.is_empty() && file.per_state.is_empty() {
            return Err(TuneError::Field {
                path: source,
                field: "parameters".into(),
                reason: "at least one parameter (or schedule column) is needed".into(),
            });
        }
        if let Some(ts) = &file.design.times_s {
            let want = crate::schema::flight::parse_times(ts).map_err(|e| TuneError::Field {
                path: source.clone(),
                field: "design.times_s".into(),
                reason: e.to_string(),
            })?;
            if let Some(t) = want
                .iter()
                .find(|t| !study.vehicles.iter().any(|sc| sc.t_s == Some(**t)))
            {
                return Err(TuneError::Field {
                    path: source,
                    field: "design.times_s".into(),
                    reason: format!("{t} s is not one of the study's flight times"),
                });
            }
            study
                .vehicles
                .retain(|sc| sc.t_s.is_some_and(|t| want.contains(&t)));
        }
        let o = &file.optimizer;
        let bad = |f: &str, r: &str| TuneError::Field {
            path: source.clone(),
            field: format!("optimizer.{f}"),
            reason: r.into(),
        };
        if !(o.step > 0.0 && o.step <= 1.0) {
            return Err(bad("step", "must be in (0, 1] (a fraction of each range)"));
        }
        if !(o.tolerance > 0.0 && o.tolerance < o.step) {
            return Err(bad("tolerance", "must be positive and below step"));
        }
        if o.max_evaluations == 0 || o.starts == 0 {
            return Err(bad(
                "max_evaluations",
                "max_evaluations and starts must be at least 1",
            ));
        }
        params::apply_structure(&source, &file.structure, &mut study)?;
        let mut params = file
            .parameters
            .iter()
            .enumerate()
            .map(|(i, p)| Parameter::resolve(&source, i, p, &study))
            .collect::<Result<Vec<_>, _>>()?;
        for (i, sp) in file.schedule.iter().enumerate() {
            let group = file.parameters.len() + i;
            params.extend(Parameter::resolve_schedule(&source, i, sp, &study, group)?);
        }
        for (i, sp) in file.per_state.iter().enumerate() {
            let group = file.parameters.len() + file.schedule.len() + i;
            params.extend(Parameter::resolve_per_state(
                &source,
                i,
                sp,
                &study,
                &file.structure,
                group,
            )?);
        }
        Ok(Tuning {
            source,
            file,
            study,
            baseline,
            params,
        })
    }
}

impl Tuning {
    /// The baseline at the design's own conditions and flight times (what relative
    /// goals are measured on, and what [`Objective::new`] takes as its baseline).
    pub fn design_baseline(&self) -> Study {
        let mut baseline = self.baseline.clone();
        baseline.vehicles.retain(|sc| {
            self.study
                .vehicles
                .iter()
                .any(|d| d.t_s == sc.t_s && d.path == sc.path)
        });
        baseline
    }
}

/// What a tuning found.
#[derive(Debug, Clone)]
pub struct TuneResult {
    /// Parameter paths, in order.
    pub paths: Vec<String>,
    /// The starting values.
    pub initial: Vec<f64>,
    /// The tuned values.
    pub tuned: Vec<f64>,
    /// What each slack judges.
    pub constraints: Vec<Constraint>,
    /// The slacks of the starting design.
    pub slacks_initial: Vec<f64>,
    /// The slacks of the tuned design.
    pub slacks_tuned: Vec<f64>,
    /// Every evaluated point (start, parameter values, smallest slack, where).
    pub history: Vec<Point>,
    /// Design samples judged, and those left out (rejected by the baseline).
    pub plants: (Vec<u64>, Vec<u64>),
    /// Samples taken from an existing dataset (their ids there).
    pub dataset_plants: Vec<u64>,
    /// Whether the evaluation budget ran out.
    pub budget_exhausted: bool,
}

impl TuneResult {
    fn hard(&self) -> Vec<bool> {
        self.constraints.iter().map(|c| c.hard).collect()
    }

    /// The score of slacks `s` (one per constraint).
    pub fn score(&self, s: &[f64]) -> Score {
        optimize::score(s, &self.hard())
    }

    /// The tuned design's binding constraint and its slack: the most violated
    /// feasibility constraint, else the smallest margin slack.
    pub fn binding(&self) -> (f64, &Constraint) {
        let sc = self.score(&self.slacks_tuned);
        (self.slacks_tuned[sc.binding], &self.constraints[sc.binding])
    }

    /// Whether every requirement and goal holds on every design plant.
    pub fn feasible(&self) -> bool {
        let sc = self.score(&self.slacks_tuned);
        sc.violation >= 0.0 && sc.margin >= 0.0
    }

    /// The iteration history as a table: one row per evaluated point with its start,
    /// parameter values, smallest slack and the constraint that set it.
    pub fn history_table(&self, objective: &Objective) -> Table {
        let mut t = Table::new();
        let n = self.history.len();
        t.col("evaluation", "", Values::U64((0..n as u64).collect()))
            .col(
                "start",
                "",
                Values::U64(self.history.iter().map(|p| p.start as u64).collect()),
            );
        for (i, path) in self.paths.iter().enumerate() {
            let p = &objective.params()[i];
            t.col(
                path,
                "",
                Values::F64(self.history.iter().map(|h| Some(p.value(h.u[i]))).collect()),
            );
        }
        let hard = self.hard();
        let scores: Vec<Score> = self
            .history
            .iter()
            .map(|p| optimize::score(&p.slacks, &hard))
            .collect();
        let worst: Vec<(f64, usize)> = scores.iter().map(|s| (s.margin, s.binding)).collect();
        t.col(
            "min_slack",
            "",
            Values::F64(scores.iter().map(|s| Some(s.margin)).collect()),
        )
        .col(
            "violation",
            "",
            Values::F64(scores.iter().map(|s| Some(s.violation)).collect()),
        )
        .col(
            "binding",
            "",
            Values::Str(
                worst
                    .iter()
                    .map(|w| self.constraints[w.1].name.clone())
                    .collect(),
            ),
        )
        .col(
            "binding_plant",
            "",
            Values::U64(worst.iter().map(|w| self.constraints[w.1].plant).collect()),
        )
        .col(
            "binding_plant_name",
            "",
            Values::Str(
                worst
                    .iter()
                    .map(|w| self.constraints[w.1].plant_name.clone())
                    .collect(),
            ),
        );
        t
    }
}

/// Progress of a tuning: evaluations done, of at most, and the best smallest slack.
#[derive(Debug, Clone, Copy)]
pub struct TuneProgress {
    /// Evaluations done.
    pub evaluations: usize,
    /// Budget.
    pub max_evaluations: usize,
    /// Smallest margin slack of the best design so far.
    pub best: f64,
    /// Its feasibility violation (0: every feasibility constraint holds).
    pub violation: f64,
}

/// How a search runs: a stop flag, and a checkpoint file to record every evaluation
/// in (and, with `resume`, to replay first).
#[derive(Debug, Default)]
pub struct RunControl<'a> {
    /// Set (by a signal handler) to stop with the best design so far.
    pub cancel: Option<&'a std::sync::atomic::AtomicBool>,
    /// Where every evaluated point is appended (JSON lines of the values' bit patterns
    /// after an identity line).
    pub checkpoint: Option<PathBuf>,
    /// Replay the checkpoint's evaluations before evaluating anything new.
    pub resume: bool,
}

/// The identity line of a checkpoint: the tuning file's definition and the study's
/// text, hashed (a checkpoint of another problem is refused).
fn checkpoint_identity(t: &Tuning) -> Result<String, TuneError> {
    let def = serde_json::to_string(&t.file).map_err(|e| TuneError::Internal(e.to_string()))?;
    Ok(format!(
        "flexmc tune checkpoint {} {}",
        crate::study::definition::text_hash(&def),
        crate::study::definition::text_hash(&t.study.text)
    ))
}

/// The evaluations a checkpoint holds, after checking its identity.
fn read_checkpoint(t: &Tuning, path: &Path) -> Result<Vec<(Vec<f64>, Vec<f64>)>, TuneError> {
    let bad = |reason: String| TuneError::Field {
        path: path.display().to_string(),
        field: "(checkpoint)".into(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let mut lines = text.lines();
    if lines.next() != Some(checkpoint_identity(t)?.as_str()) {
        return Err(bad(format!(
            "is the checkpoint of another tuning problem (the tuning file or its study changed since); tune without resuming to start over, t = {}",
            t.source
        )));
    }
    lines
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            // Bit patterns: a decimal round trip through JSON is not exact for every
            // double, and the replay must match the search's points bit for bit.
            let (u, s) = serde_json::from_str::<(Vec<u64>, Vec<u64>)>(l)
                .map_err(|e| bad(format!("line {}: {e}", i + 2)))?;
            Ok((
                u.into_iter().map(f64::from_bits).collect(),
                s.into_iter().map(f64::from_bits).collect(),
            ))
        })
        .collect()
}

/// Runs the search on `t`'s design set; `run.cancel` set stops it with the best design
/// so far; with a checkpoint, every evaluation is recorded, and a resumed search
/// replays them (the search is deterministic, so it retraces the same points) and goes
/// on where it stopped: the result equals the uninterrupted search's.
pub fn tune(
    t: &Tuning,
    run: &RunControl,
    progress: &mut dyn FnMut(&TuneProgress),
) -> Result<(TuneResult, Objective), TuneError> {
    let cancel = run.cancel;
    let mut replay = match (&run.checkpoint, run.resume) {
        (Some(p), true) => read_checkpoint(t, p)?.into_iter(),
        _ => Vec::new().into_iter(),
    };
    let mut log = match &run.checkpoint {
        Some(p) => {
            use std::io::Write;
            let mut f = std::fs::File::create(p).map_err(|e| TuneError::Write {
                path: p.display().to_string(),
                reason: e.to_string(),
            })?;
            writeln!(f, "{}", checkpoint_identity(t)?).map_err(|e| TuneError::Write {
                path: p.display().to_string(),
                reason: e.to_string(),
            })?;
            Some((f, p.clone()))
        }
        None => None,
    };
    let baseline = t.design_baseline();
    let obj = Objective::new(&t.source, &t.file, &t.study, &baseline, t.params.clone())?;
    let o = &t.file.optimizer;
    let settings = Settings {
        max_evaluations: o.max_evaluations,
        starts: o.starts,
        seed: o.seed,
        step: o.step,
        tolerance: o.tolerance,
    };
    let u0: Vec<f64> = t.params.iter().map(|p| p.unit(p.initial)).collect();
    let hard: Vec<bool> = obj.constraints.iter().map(|c| c.hard).collect();
    let mut best: Option<Score> = None;
    let mut done = 0;
    let outcome = optimize::maximize_min(
        &u0,
        &hard,
        &settings,
        |u| {
            let s = match replay.next() {
                Some((ru, rs)) if ru == u => rs,
                Some(_) => {
                    return Err(TuneError::Internal(
                        "the resumed search left the checkpoint's path (a different build?)".into(),
                    ))
                }
                None => obj.slacks(&obj.values(u))?,
            };
            if let Some((f, p)) = &mut log {
                use std::io::Write;
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
                let line = serde_json::to_string(&(bits(u), bits(&s)))
                    .map_err(|e| TuneError::Internal(e.to_string()))?;
                writeln!(f, "{line}")
                    .and_then(|_| f.flush())
                    .map_err(|e| TuneError::Write {
                        path: p.display().to_string(),
                        reason: e.to_string(),
                    })?;
            }
            Ok(s)
        },
        |p| {
            done += 1;
            let s = optimize::score(&p.slacks, &hard);
            if best.is_none_or(|b| s.better_than(&b)) {
                best = Some(s);
            }
            let b = best.expect("set above");
            progress(&TuneProgress {
                evaluations: done,
                max_evaluations: settings.max_evaluations,
                best: b.margin,
                violation: b.violation,
            });
            !cancel.is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed))
        },
    )?;
    let initial: Vec<f64> = t.params.iter().map(|p| p.initial).collect();
    let tuned = obj.values(&outcome.best.u);
    let result = TuneResult {
        paths: t.params.iter().map(|p| p.path.clone()).collect(),
        initial,
        tuned,
        constraints: obj.constraints.clone(),
        slacks_initial: outcome.history[0].slacks.clone(),
        slacks_tuned: outcome.best.slacks.clone(),
        history: outcome.history,
        plants: (obj.plants.clone(), obj.rejected.clone()),
        dataset_plants: obj.dataset_plants.clone(),
        budget_exhausted: outcome.budget_exhausted,
    };
    Ok((result, obj))
}

/// `p` with `.` and `name/..` components removed (lexically: the tuned files are
/// named beside the study as the user would write it).
fn normalize(p: &Path) -> PathBuf {
    use std::path::Component;
    let mut out: Vec<Component> = Vec::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    out.iter().collect()
}

/// The verification seed: the tuning file's, else one derived from the study's seed
/// that is neither it nor the design seed.
pub fn verification_seed(t: &Tuning) -> u64 {
    if let Some(s) = t.file.verify.seed {
        return s;
    }
    let study = t.study.definition().seed;
    let mut s = study ^ 0x9E37_79B9_7F4A_7C15;
    while s == study || s == t.file.design.seed {
        s = s.wrapping_add(1);
    }
    s
}
