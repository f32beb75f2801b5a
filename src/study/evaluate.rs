//! The evaluation of one sample, in memory: draw its parameters, build and validate the
//! dispersed vehicle at every flight condition, run the study's analyses (margins, and
//! the time simulation when the study has one), and return the results as data — no
//! files. The dataset runner maps this over samples in parallel into a sink; tests and
//! bindings call it directly.

use std::path::Path;

use crate::frequency::loops::BreakAt;
use crate::frequency::{
    analysis::analyze_keeping,
    margins::{GridOptions, MarginReport},
};
use crate::sim::simulate::{SimDef, Simulation, TimeHistory};
use crate::sim::time_margins::{sim_margins, SimMarginOptions, SimMargins};
use crate::study::dispersion::{DispersionError, Sampler};
use crate::study::Study;

/// What became of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleStatus {
    /// Every analysis ran.
    Ok,
    /// The dispersed vehicle (or its control system) is unphysical or invalid.
    Rejected,
    /// An analysis failed on a valid vehicle (e.g. a singular loop, a diverging
    /// simulation).
    Failed,
}

impl SampleStatus {
    /// The name stored in the dataset's `status` column.
    pub fn as_str(self) -> &'static str {
        match self {
            SampleStatus::Ok => "ok",
            SampleStatus::Rejected => "rejected",
            SampleStatus::Failed => "failed",
        }
    }
}

/// One flight condition's results of a sample.
#[derive(Debug, Clone)]
pub struct ConditionResult {
    /// The condition's name in its vehicle file (a flight's name at each of its times).
    pub condition: String,
    /// The flight time, for a flight condition.
    pub t_s: Option<f64>,
    /// The margins analysis, when the study runs margins.
    pub margins: Option<MarginReport>,
    /// The time history, when the study has a `[simulation]`.
    pub history: Option<TimeHistory>,
    /// The time-domain margins of the loops tested, when the study's analysis has
    /// `sim_margins`.
    pub sim_margins: Option<Vec<SimMargins>>,
}

/// Everything one sample produced.
#[derive(Debug, Clone)]
pub struct SampleResult {
    /// 0 is the nominal vehicle; 1..=N the dispersed samples.
    pub id: u64,
    /// Ok, rejected or failed.
    pub status: SampleStatus,
    /// Why the sample was rejected or failed (empty when it is ok).
    pub message: String,
    /// The applied value of each dispersed parameter (at the first condition; the
    /// same draws apply at every condition), in [`Sampler::columns`] order.
    pub values: Vec<f64>,
    /// Per condition, in the study's order; empty unless the status is ok.
    pub conditions: Vec<ConditionResult>,
}

/// The per-study state of an evaluation, built once and shared by every sample (and
/// every thread): one sampler per flight condition, the analysis settings.
#[derive(Debug)]
pub struct Evaluator {
    pub(super) samplers: Vec<Sampler>,
    /// Per condition: the sampler of its flight's time-varying simulation (resolved
    /// on the tracked definition at the start, whose mode order every knot shares).
    flight_samplers: Vec<Option<Sampler>>,
    pub(super) at: BreakAt,
    pub(super) grid: GridOptions,
    simulation: Option<SimDef>,
    /// The time-domain margins' settings and loops, when the study has them.
    sim_margins: Option<(SimMarginOptions, Vec<String>)>,
    /// Keep each margins report's open-loop responses (2,000+ points per loop). Off
    /// for dataset runs, which do not store them: a chunk of a study over 161 flight
    /// times would hold 650 MB of them.
    pub(super) responses: bool,
}

/// Why an evaluator could not be built.
#[derive(Debug, thiserror::Error)]
pub enum EvaluateError {
    #[error(transparent)]
    /// A dispersion could not be resolved against the vehicle.
    Dispersion(#[from] DispersionError),
    /// The dispersions resolve to different parameters at two flight conditions
    /// (`where_` says which: `in <file>` or `on the simulated flight <file>`).
    #[error("{study}: the dispersions resolve to different parameters {where_} than in {first} ({columns:?} vs {first_columns:?})")]
    Conditions {
        /// The study file.
        study: String,
        /// The condition that differs.
        where_: String,
        /// The study's first condition.
        first: String,
        /// Its parameters.
        columns: Vec<String>,
        /// The first condition's parameters.
        first_columns: Vec<String>,
    },
    /// The simulated flight's vehicle at the simulation's start cannot be built.
    #[error(transparent)]
    Flight(#[from] crate::schema::InputError),
    /// A setting or loop of `[analysis.sim_margins]` is refused (checked on each
    /// nominal vehicle).
    #[error(transparent)]
    SimMargins(#[from] crate::sim::simulate::SimError),
}

impl Evaluator {
    /// The evaluator of `study` with `n_samples` samples and master seed `seed` (both
    /// define the draws: Latin hypercube strata depend on N).
    pub fn new(study: &Study, n_samples: u64, seed: u64) -> Result<Evaluator, EvaluateError> {
        // Samplers per flight condition: identical dimensions, so one draw per
        // parameter applies at every condition.
        let mut samplers: Vec<Sampler> = Vec::new();
        for sc in &study.vehicles {
            let s = Sampler::new(
                &study.path,
                &sc.nominal,
                &study.definition().dispersions,
                &study.definition().correlations,
                n_samples,
                seed,
                study.definition().scheme,
            )?
            .with_replicates(&study.path, study.definition().replicates)?;
            if let Some(first) = samplers.first() {
                if first.columns() != s.columns() {
                    return Err(EvaluateError::Conditions {
                        study: study.path.clone(),
                        where_: format!("in {}", sc.path),
                        first: study.vehicles[0].path.clone(),
                        columns: s.columns(),
                        first_columns: first.columns(),
                    });
                }
            }
            samplers.push(s);
        }
        let mut flight_samplers = Vec::new();
        for sc in &study.vehicles {
            let s = flight_sampler(study, sc, n_samples, seed)?;
            if let (Some(s), Some(first)) = (&s, samplers.first()) {
                if first.columns() != s.columns() {
                    return Err(EvaluateError::Conditions {
                        study: study.path.clone(),
                        where_: format!("on the simulated flight {}", sc.path),
                        first: study.vehicles[0].path.clone(),
                        columns: s.columns(),
                        first_columns: first.columns(),
                    });
                }
            }
            flight_samplers.push(s);
        }
        let (at, grid) = study.analysis_settings();
        let sim_margins = match &study.definition().analysis.sim_margins {
            None => None,
            Some(d) => {
                let o = SimMarginOptions::from_def(d);
                for sc in &study.vehicles {
                    // An invalid nominal is the run's own refusal; here only the
                    // settings and loop names are judged.
                    let v = crate::model::vehicle::Vehicle::new(sc.nominal.clone(), &sc.path);
                    if let Ok(Ok(c)) = v.as_ref().map(|v| v.condition(sc.cond)) {
                        let source = format!("{} [analysis.sim_margins]", study.path);
                        o.check(&c, &d.loops, &source)?;
                    }
                }
                Some((o, d.loops.clone()))
            }
        };
        Ok(Evaluator {
            sim_margins,
            samplers,
            flight_samplers,
            at,
            grid,
            simulation: study.definition().simulation.clone(),
            responses: false,
        })
    }

    /// The same evaluator with the study's simulation replaced (`None`: margins only),
    /// e.g. every channel at every output time for a re-run.
    pub fn with_simulation(mut self, simulation: Option<SimDef>) -> Evaluator {
        self.simulation = simulation;
        self
    }

    /// The same evaluator keeping (or not) each margins report's open-loop responses.
    pub fn with_responses(mut self, keep: bool) -> Evaluator {
        self.responses = keep;
        self
    }

    /// Names of the dispersed parameters (the `values` of every result).
    pub fn columns(&self) -> Vec<String> {
        self.samplers[0].columns()
    }

    /// Evaluates sample `id` at every flight condition of `study`, in order. The first
    /// condition that rejects or fails the sample ends it: its results are dropped and
    /// the status and message say why.
    pub fn evaluate(&self, study: &Study, id: u64) -> SampleResult {
        self.evaluate_from(study, id, None)
    }

    /// Evaluates the draws `draws` (one per dispersed parameter, as the sampler's
    /// [`Sampler::draws`] gives them) at every flight condition, labelled `id`: a point
    /// the sampler did not draw (a worst-case search's). Margins only: a study's
    /// simulation needs a sample of its own sampler.
    pub fn evaluate_draws(&self, study: &Study, id: u64, draws: &[f64]) -> SampleResult {
        self.evaluate_from(study, id, Some(Given::Draws(draws)))
    }

    /// The sampler of the study's first condition (every condition's has the same
    /// dimensions).
    pub fn sampler(&self) -> &Sampler {
        &self.samplers[0]
    }

    fn evaluate_from(&self, study: &Study, id: u64, given: Option<Given>) -> SampleResult {
        let mut out = SampleResult {
            id,
            status: SampleStatus::Ok,
            message: String::new(),
            values: Vec::new(),
            conditions: Vec::new(),
        };
        let end = |mut out: SampleResult, status: SampleStatus, message: String| {
            out.status = status;
            out.message = message;
            out.conditions.clear();
            out
        };
        let dir = Path::new(&study.path).parent().unwrap_or(Path::new("."));
        for (ci, sc) in study.vehicles.iter().enumerate() {
            let cond = &sc.cond;
            let sampler = &self.samplers[ci];
            let applied = match given {
                None => sampler.apply(&sc.nominal, &sc.path, id),
                Some(Given::Draws(d)) => {
                    sampler.apply_draws(&sc.nominal, &sc.path, Some(d.to_vec()), id)
                }
            };
            if ci == 0 {
                out.values = applied.values.clone();
            }
            let v = match applied.vehicle {
                Ok(v) => v,
                Err(why) => return end(out, SampleStatus::Rejected, why.to_string()),
            };
            let c = match v.condition(*cond) {
                Ok(c) => c,
                Err(e) => return end(out, SampleStatus::Rejected, e.to_string()),
            };
            let condition = sc.name.clone();
            let mut result = ConditionResult {
                condition: condition.clone(),
                t_s: sc.t_s,
                margins: None,
                history: None,
                sim_margins: None,
            };
            if study.definition().analysis.margins {
                if c.control().is_none() {
                    return end(out, SampleStatus::Rejected, "no [control] section".into());
                }
                let exact = crate::frequency::loops::DelayModel::Exact;
                match analyze_keeping(&c, self.at, &self.grid, exact, self.responses) {
                    Ok(mut r) => {
                        r.condition = condition.clone();
                        if !self.responses {
                            r.responses = Vec::new();
                        }
                        result.margins = Some(r)
                    }
                    Err(e) => return end(out, SampleStatus::Failed, e.to_string()),
                }
            }
            if let (Some((o, loops)), None) = (&self.sim_margins, given) {
                match sim_margins(&c, loops, o, &study.path) {
                    Ok(m) => result.sim_margins = Some(m),
                    Err(e) => {
                        return end(
                            out,
                            SampleStatus::Failed,
                            format!("time-domain margins at {condition}: {e}"),
                        )
                    }
                }
            }
            if let (Some(sd), None) = (&self.simulation, given) {
                // Straight to the simulation: the per-file run description that
                // `simulate` serializes is dropped for dataset rows (the study text is
                // the description). A flight condition has one time-varying
                // simulation, at its first time; its other times none.
                let run = match (&sc.sim_flight, &self.flight_samplers[ci], sc.t_s) {
                    (Some(fl), Some(s), _) => {
                        Some(flight_history(study, fl, s, &sc.path, sd, id, dir))
                    }
                    (_, _, None) => Some(
                        Simulation::new(&c, sd, &Default::default(), &study.path, dir)
                            .and_then(|s| s.run(&sd.integrator))
                            .map_err(|e| (SampleStatus::Failed, e.to_string())),
                    ),
                    _ => None,
                };
                match run {
                    None => {}
                    Some(Ok(th)) => result.history = Some(th),
                    Some(Err((status, e))) => {
                        return end(out, status, format!("simulation at {condition}: {e}"))
                    }
                }
            }
            out.conditions.push(result);
        }
        out
    }
}

/// Where a sample's draws come from when they are not its sampler's.
#[derive(Debug, Clone, Copy)]
enum Given<'a> {
    /// Draws, one per dimension.
    Draws(&'a [f64]),
}

/// Evaluates one sample of `study` with the study's own sample count and seed (the
/// draws of `flexmc run` without `--samples`/`--seed`): for notebooks and tests. Builds
/// the samplers on every call; map [`Evaluator::evaluate`] for many samples.
pub fn evaluate_sample(study: &Study, sample_id: u64) -> Result<SampleResult, EvaluateError> {
    let e = Evaluator::new(study, study.definition().samples, study.definition().seed)?
        .with_responses(true);
    Ok(e.evaluate(study, sample_id))
}

/// Checks every dispersion's target, distribution and correlation against each
/// analysed vehicle, as a run would before its first sample, without the sample count
/// (which a run may override): an unknown target is refused when a study is loaded.
pub fn check_dispersions(study: &Study) -> Result<(), DispersionError> {
    let d = study.definition();
    for sc in &study.vehicles {
        Sampler::new(
            &study.path,
            &sc.nominal,
            &d.dispersions,
            &d.correlations,
            1,
            d.seed,
            crate::schema::dispersion::Scheme::Random,
        )?;
    }
    Ok(())
}

/// The sampler of the time-varying simulation of `sc`'s flight, when it has one: built
/// on the flight's tracked definition at the simulation's start.
pub fn flight_sampler(
    study: &Study,
    sc: &crate::study::definition::StudyCondition,
    n_samples: u64,
    seed: u64,
) -> Result<Option<Sampler>, EvaluateError> {
    let (Some(fl), Some(sd)) = (&sc.sim_flight, &study.definition().simulation) else {
        return Ok(None);
    };
    let t0 = sd.start_s.unwrap_or(fl.t_range().0);
    let nominal = fl.tracked_vehicle_at(t0)?;
    Ok(Some(
        Sampler::new(
            &study.path,
            nominal.definition(),
            &study.definition().dispersions,
            &study.definition().correlations,
            n_samples,
            seed,
            study.definition().scheme,
        )?
        .with_replicates(&study.path, study.definition().replicates)?,
    ))
}

/// Sample `id`'s time-varying simulation over `flight`: at every knot the flight's
/// tracked vehicle with the sample's draws applied. Error: the sample's status and
/// why — `Rejected` when the draws make the vehicle invalid at a knot's flight time
/// (as a vehicle study rejects an invalid draw), `Failed` for anything else.
pub fn flight_history(
    study: &Study,
    flight: &crate::model::flight::Flight,
    sampler: &Sampler,
    path: &str,
    sd: &SimDef,
    id: u64,
    dir: &Path,
) -> Result<TimeHistory, (SampleStatus, String)> {
    let rejected = std::cell::Cell::new(false);
    let at: crate::sim::varying::VehicleAt = Box::new(|t| {
        let nominal = flight.tracked_vehicle_at(t)?;
        let v = sampler.apply(nominal.definition(), path, id).vehicle;
        if v.is_err() {
            rejected.set(true);
        }
        Ok(v?)
    });
    crate::sim::varying::flight_system(flight, sd, &study.path, dir, at)
        .and_then(|tv| tv.run(&sd.integrator))
        .map_err(|e| {
            let status = if rejected.get() {
                SampleStatus::Rejected
            } else {
                SampleStatus::Failed
            };
            (status, e.to_string())
        })
}
