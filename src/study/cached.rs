//! A sample's plants assembled once and re-evaluated under many control laws (tuning):
//! the dispersed vehicle, its linear model and the cached plant blend at every flight
//! condition ([`crate::frequency::reeval::PlantCache`]), so each new control law costs
//! only the controller, the loop algebra and the margins — and gives the numbers a
//! full evaluation of the same sample under that law gives.

use crate::dynamics::linear::{assemble_standard, LinearModel, StateSpace};
use crate::frequency::analysis::closed_loop_eigen;
use crate::frequency::loops::{DelayModel, LoopSystem};
use crate::frequency::reeval::PlantCache;
use crate::model::vehicle::Vehicle;
use crate::study::evaluate::{ConditionResult, Evaluator, SampleResult, SampleStatus};
use crate::study::Study;

/// One flight condition of a cached sample.
#[derive(Debug)]
struct CachedCondition {
    vehicle: Vehicle,
    cond: usize,
    name: String,
    t_s: Option<f64>,
    plant: LinearModel,
    ss: StateSpace,
    cache: PlantCache,
}

/// A sample's plants at every flight condition of a study, or why the sample ends.
#[derive(Debug)]
pub struct CachedSample {
    id: u64,
    values: Vec<f64>,
    conditions: Vec<CachedCondition>,
    /// The rejection or failure that ends the sample (its plants are then empty).
    end: Option<(SampleStatus, String)>,
}

impl CachedSample {
    /// The sample id.
    pub fn id(&self) -> u64 {
        self.id
    }
}

/// Whether a study's control laws can be re-evaluated on cached plants: no dispersion
/// may draw a control-system number (the sample's law would then not be the
/// candidate's). `None` when they can, else the reason.
pub fn controller_only_blocker(study: &Study) -> Option<String> {
    study
        .definition()
        .dispersions
        .iter()
        .find(|d| d.target.starts_with("control"))
        .map(|d| {
            format!(
                "the dispersion of '{}' draws a control-system number",
                d.target
            )
        })
}

impl Evaluator {
    /// Sample `id`'s plants at every flight condition of `study` (margins only; the
    /// study's own control law sets the cached blend).
    pub fn cache_sample(&self, study: &Study, id: u64) -> CachedSample {
        let mut out = CachedSample {
            id,
            values: Vec::new(),
            conditions: Vec::new(),
            end: None,
        };
        let end = |mut out: CachedSample, status: SampleStatus, message: String| {
            out.end = Some((status, message));
            out.conditions.clear();
            out
        };
        for (ci, sc) in study.vehicles.iter().enumerate() {
            let applied = self.samplers[ci].apply(&sc.nominal, &sc.path, id);
            if ci == 0 {
                out.values = applied.values.clone();
            }
            let v = match applied.vehicle {
                Ok(v) => v,
                Err(why) => return end(out, SampleStatus::Rejected, why.to_string()),
            };
            let built = (|| {
                let c = v
                    .condition(sc.cond)
                    .map_err(|e| (SampleStatus::Rejected, e.to_string()))?;
                if c.control().is_none() {
                    return Err((SampleStatus::Rejected, "no [control] section".to_string()));
                }
                let failed = |e: String| (SampleStatus::Failed, e);
                let (plant, ss) =
                    assemble_standard(&c, Default::default()).map_err(|e| failed(e.to_string()))?;
                let cache = PlantCache::from_plant(&c, &plant, &ss, &self.grid, self.at)
                    .map_err(|e| failed(e.to_string()))?;
                Ok((plant, ss, cache))
            })();
            match built {
                Ok((plant, ss, cache)) => out.conditions.push(CachedCondition {
                    vehicle: v,
                    cond: sc.cond,
                    name: sc.name.clone(),
                    t_s: sc.t_s,
                    plant,
                    ss,
                    cache,
                }),
                Err((status, message)) => return end(out, status, message),
            }
        }
        out
    }

    /// The margins of a cached sample under the control laws of `study` (the study the
    /// sample was cached from with only control-system numbers changed): what
    /// [`Evaluator::evaluate`] gives on `study`, with the closed-loop eigenvalues
    /// computed only when `eigen` (else the summary carries the Nyquist verdict and NaN
    /// numbers).
    pub fn evaluate_cached(
        &self,
        study: &Study,
        sample: &CachedSample,
        eigen: bool,
    ) -> SampleResult {
        let mut out = SampleResult {
            id: sample.id,
            status: SampleStatus::Ok,
            message: String::new(),
            values: sample.values.clone(),
            conditions: Vec::new(),
        };
        let end = |mut out: SampleResult, status: SampleStatus, message: String| {
            out.status = status;
            out.message = message;
            out.conditions.clear();
            out
        };
        if let Some((status, message)) = &sample.end {
            return end(out, *status, message.clone());
        }
        for (cc, sc) in sample.conditions.iter().zip(&study.vehicles) {
            let Some(def) = &sc.nominal.control else {
                return end(out, SampleStatus::Rejected, "no [control] section".into());
            };
            let ctrl = match cc.vehicle.control_for(def) {
                Ok(c) => c,
                Err(e) => return end(out, SampleStatus::Rejected, e.to_string()),
            };
            let c = match cc.vehicle.condition(cc.cond) {
                Ok(c) => c.with_control(&ctrl),
                Err(e) => return end(out, SampleStatus::Rejected, e.to_string()),
            };
            let analysed = if eigen {
                // The margins, then the eigenvalues of the full analysis's loop system.
                cc.cache.margins(&ctrl, self.responses).and_then(|mut r| {
                    let sys = LoopSystem::build_from(&c, DelayModel::Exact, &cc.plant, &cc.ss)?;
                    r.eigen = closed_loop_eigen(&sys, ctrl.pade_order)?;
                    Ok(r)
                })
            } else {
                cc.cache
                    .evaluate_with(&ctrl, self.responses)
                    .map(|re| re.report)
            };
            match analysed {
                Ok(mut r) => {
                    r.condition = cc.name.clone();
                    if !self.responses {
                        r.responses = Vec::new();
                    }
                    out.conditions.push(ConditionResult {
                        condition: cc.name.clone(),
                        t_s: cc.t_s,
                        margins: Some(r),
                        history: None,
                        sim_margins: None,
                    });
                }
                Err(e) => return end(out, SampleStatus::Failed, e.to_string()),
            }
        }
        out
    }
}
