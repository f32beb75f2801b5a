//! Tuning (`flexmc tune`): fit control-system values, declared by definition path with
//! bounds, so that a study's requirements hold with the most room over a design set of
//! dispersed plants, subject to performance goals; then verify the tuned design on a
//! fresh Monte Carlo of the study (docs/tuning.md).
//!
//! The objective is the smallest normalized slack over every requirement, design plant
//! and goal ([`objective`]), judged by the acceptance check itself; the search is
//! COBYLA on its epigraph from several starts ([`optimize`]).

pub mod objective;
pub mod optimize;
pub mod params;

use std::path::{Path, PathBuf};

use crate::dataset::table::{Table, Values};
use crate::schema::tune::TuneFile;
use crate::study::definition::Study;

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
        let mut study = baseline.clone();
        if let Some(sc) = study.vehicles.iter().find(|sc| sc.t_s.is_some()) {
            return Err(TuneError::Field {
                path: source,
                field: "study".into(),
                reason: format!(
                    "{} analyses the flight {} over flight time: tuning a flight's states and gain schedule is not supported yet (tune a study of vehicle conditions)",
                    study.path, sc.path
                ),
            });
        }
        if file.parameters.is_empty() {
            return Err(TuneError::Field {
                path: source,
                field: "parameters".into(),
                reason: "at least one parameter is needed".into(),
            });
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
        let params = file
            .parameters
            .iter()
            .enumerate()
            .map(|(i, p)| Parameter::resolve(&source, i, p, &study))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Tuning {
            source,
            file,
            study,
            baseline,
            params,
        })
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

/// Runs the search on `t`'s design set; `cancel` set stops it with the best design so
/// far.
pub fn tune(
    t: &Tuning,
    cancel: Option<&std::sync::atomic::AtomicBool>,
    progress: &mut dyn FnMut(&TuneProgress),
) -> Result<(TuneResult, Objective), TuneError> {
    let obj = Objective::new(&t.source, &t.file, &t.study, &t.baseline, t.params.clone())?;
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
        |u| obj.slacks(&obj.values(u)),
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
        budget_exhausted: outcome.budget_exhausted,
    };
    Ok((result, obj))
}

/// Files a tuning writes beside the study: the tuned vehicle files and the tuned study
/// that runs them.
#[derive(Debug, Clone)]
pub struct TunedFiles {
    /// The tuned study file.
    pub study: PathBuf,
    /// The tuned vehicle files.
    pub vehicles: Vec<PathBuf>,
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

/// `<stem>-tuned.toml` beside `p`.
fn tuned_name(p: &Path) -> PathBuf {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    p.with_file_name(format!("{stem}-tuned.toml"))
}

/// Writes the tuned design: each vehicle file the study names, with the tuned values,
/// as `<vehicle>-tuned.toml` beside it, and the study as `<study>-tuned.toml` beside
/// it naming those (every other relative path of the study still resolves). Each file
/// is written to a temporary name and renamed, so none is left half-written.
pub fn write_tuned(t: &Tuning, values: &[f64]) -> Result<TunedFiles, TuneError> {
    let study_path = PathBuf::from(&t.study.path);
    let dir = study_path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let wr = |p: &Path, e: String| TuneError::Write {
        path: p.display().to_string(),
        reason: e,
    };
    let tuned = params::study_at(&t.study, &t.params, values);
    let text = std::fs::read_to_string(&study_path).map_err(|e| wr(&study_path, e.to_string()))?;
    let mut st: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| wr(&study_path, e.to_string()))?;
    let mut vehicles = Vec::new();
    let conds = st
        .get_mut("conditions")
        .and_then(|c| c.as_array_mut())
        .ok_or_else(|| wr(&study_path, "no [[conditions]]".into()))?;
    for c in conds.iter_mut() {
        let Some(rel) = c
            .get("vehicle")
            .and_then(|v| v.as_str())
            .map(str::to_string)
        else {
            continue;
        };
        let src = dir.join(&rel);
        let sc = tuned
            .vehicles
            .iter()
            .find(|sc| Path::new(&sc.path) == src)
            .ok_or_else(|| wr(&src, "not among the study's analysed vehicles".into()))?;
        let out = tuned_name(&src);
        if !vehicles.contains(&out) {
            let mut def = sc.nominal.clone();
            def.name = format!("{}-tuned", def.name);
            let body = toml::to_string(&def).map_err(|e| wr(&out, e.to_string()))?;
            let mut head = format!("# {rel} tuned by `flexmc tune {}`:\n", t.source);
            for ch in &t.file.structure {
                head.push_str(&format!("#   {} replaced (structure)\n", ch.path));
            }
            for (p, v) in t.params.iter().zip(values) {
                head.push_str(&format!("#   {} = {v}\n", p.path));
            }
            write_atomic(&out, &(head + &body)).map_err(|e| wr(&out, e.to_string()))?;
            vehicles.push(out.clone());
        }
        let new_rel = tuned_name(Path::new(&rel));
        c.as_table_mut()
            .ok_or_else(|| wr(&study_path, "a [[conditions]] entry is not a table".into()))?
            .insert(
                "vehicle".into(),
                toml::Value::String(new_rel.to_string_lossy().into_owned()),
            );
    }
    if let Some(n) = st.get("name").and_then(|n| n.as_str()).map(str::to_string) {
        st.insert("name".into(), toml::Value::String(format!("{n}-tuned")));
    }
    let out = tuned_name(&study_path);
    let body = toml::to_string(&st).map_err(|e| wr(&out, e.to_string()))?;
    let head = format!(
        "# The study {} with the design tuned by `flexmc tune {}`.\n",
        study_path.display(),
        t.source
    );
    write_atomic(&out, &(head + &body)).map_err(|e| wr(&out, e.to_string()))?;
    Ok(TunedFiles {
        study: out,
        vehicles,
    })
}

fn write_atomic(p: &Path, text: &str) -> std::io::Result<()> {
    let tmp = p.with_extension("toml.tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, p).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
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
