//! Tunable parameters: a definition path resolved once against every analysed
//! vehicle of the study, bounds, and the unit-cube coordinates the optimizer works in
//! (linear, or log10 of the value).

use crate::schema::path::{self as defpath, Path as DefPath, Step};
use crate::schema::tune::TuneParameter;
use crate::schema::vehicle::VehicleFile;
use crate::study::definition::Study;

use super::TuneError;

/// One tunable value, resolved.
#[derive(Debug, Clone)]
pub struct Parameter {
    /// The path as written.
    pub path: String,
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
    /// Searched in log10.
    pub log: bool,
    /// The starting value.
    pub initial: f64,
    /// Per analysed vehicle of the study, the numbers the path selects.
    leaves: Vec<Vec<Vec<Step>>>,
    /// Parameters of one group set the same numbers together: the value written at
    /// analysed vehicle k is Σ weight(k) · x over the group (a schedule's knots; a
    /// plain parameter is a group of its own with weight 1).
    pub group: usize,
    /// Per analysed vehicle, this parameter's weight (None: 1 everywhere).
    weights: Option<Vec<f64>>,
    /// For a schedule knot: its flight time, s.
    pub knot_s: Option<f64>,
}

impl Parameter {
    /// Resolves `def` (the `parameters[index]` of `source`) against every analysed
    /// vehicle of `study`: the path must select at least one number in each, bounds
    /// ordered and finite (positive for a log parameter), the start inside them.
    pub fn resolve(
        source: &str,
        index: usize,
        def: &TuneParameter,
        study: &Study,
    ) -> Result<Parameter, TuneError> {
        let field = |f: &str| format!("parameters[{index}].{f}");
        let bad = |f: &str, reason: String| TuneError::Field {
            path: source.to_string(),
            field: field(f),
            reason,
        };
        if !(def.lower.is_finite() && def.upper.is_finite()) {
            return Err(bad("lower", "bounds must be finite".into()));
        }
        if def.lower >= def.upper {
            return Err(bad(
                "upper",
                format!("must be above lower = {}, got {}", def.lower, def.upper),
            ));
        }
        if def.log && def.lower <= 0.0 {
            return Err(bad(
                "lower",
                format!(
                    "a log parameter needs a positive lower bound, got {}",
                    def.lower
                ),
            ));
        }
        let parsed = DefPath::parse(&def.path).map_err(|e| bad("path", e.to_string()))?;
        let mut leaves = Vec::with_capacity(study.vehicles.len());
        let mut first = None;
        for sc in &study.vehicles {
            let root = serde_json::to_value(&sc.nominal)
                .map_err(|e| bad("path", format!("{}: {e}", sc.path)))?;
            let found = defpath::select(&root, &parsed)
                .map_err(|e| bad("path", format!("{} in {}", e, sc.path)))?;
            let mut here = Vec::new();
            for m in &found {
                let nums = defpath::numbers_under(m.value, &m.steps, &m.display)
                    .map_err(|e| bad("path", format!("{} in {}", e, sc.path)))?;
                for steps in nums {
                    if steps.len() != m.steps.len() {
                        return Err(bad(
                            "path",
                            format!(
                                "'{}' is a list of numbers in {}: a tunable parameter is one number (select an element)",
                                m.display, sc.path
                            ),
                        ));
                    }
                    here.push(steps);
                }
            }
            if here.is_empty() {
                return Err(bad(
                    "path",
                    format!("'{}' selects no number in {}", def.path, sc.path),
                ));
            }
            if first.is_none() {
                let mut d = sc.nominal.clone();
                first = defpath::number_at(&mut d, &here[0]).map(|x| *x);
            }
            leaves.push(here);
        }
        let initial = def
            .initial
            .or(first)
            .ok_or_else(|| bad("path", format!("'{}' selects no number", def.path)))?;
        if !(initial >= def.lower && initial <= def.upper) {
            return Err(bad(
                "initial",
                format!(
                    "the starting value {initial} is outside [{}, {}]{}",
                    def.lower,
                    def.upper,
                    if def.initial.is_none() {
                        " (the definition's own value; give `initial` or widen the bounds)"
                    } else {
                        ""
                    }
                ),
            ));
        }
        Ok(Parameter {
            path: def.path.clone(),
            lower: def.lower,
            upper: def.upper,
            log: def.log,
            initial,
            leaves,
            group: index,
            weights: None,
            knot_s: None,
        })
    }

    /// The knots of schedule column `def` (the `schedule[index]` of `source`) as
    /// parameters of group `group`: one per knot, weighted by the hat function of its
    /// knot at each analysed vehicle's flight time (held beyond the ends), starting at
    /// the value the study's own definitions give there (interpolated between its
    /// times).
    pub fn resolve_schedule(
        source: &str,
        index: usize,
        def: &crate::schema::tune::ScheduleParameter,
        study: &Study,
        group: usize,
    ) -> Result<Vec<Parameter>, TuneError> {
        let bad = |f: &str, reason: String| TuneError::Field {
            path: source.to_string(),
            field: format!("schedule[{index}].{f}"),
            reason,
        };
        let k = &def.knots_s;
        if k.is_empty() || !k.iter().all(|t| t.is_finite()) || k.windows(2).any(|w| w[1] <= w[0]) {
            return Err(bad("knots_s", "needs finite, increasing knot times".into()));
        }
        let times: Vec<f64> = study
            .vehicles
            .iter()
            .map(|sc| {
                sc.t_s.ok_or_else(|| {
                    bad(
                        "path",
                        format!(
                            "{} is a vehicle condition: a schedule is over flight time",
                            sc.path
                        ),
                    )
                })
            })
            .collect::<Result<_, _>>()?;
        let (lo, hi) = times
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
                (a.min(*t), b.max(*t))
            });
        if k[0] > lo || k[k.len() - 1] < hi {
            return Err(bad(
                "knots_s",
                format!(
                    "the knots {}..{} s must span the design's flight times {lo}..{hi} s",
                    k[0],
                    k[k.len() - 1]
                ),
            ));
        }
        // The column as a plain parameter gives the leaves and the value at each time.
        let plain = crate::schema::tune::TuneParameter {
            path: def.path.clone(),
            lower: def.lower,
            upper: def.upper,
            log: def.log,
            initial: Some(def.lower),
        };
        let base = Parameter::resolve(source, index, &plain, study).map_err(|e| match e {
            TuneError::Field {
                path,
                field,
                reason,
            } => TuneError::Field {
                path,
                field: field.replace("parameters[", "schedule["),
                reason,
            },
            e => e,
        })?;
        let mut at: Vec<(f64, f64)> = study
            .vehicles
            .iter()
            .zip(&times)
            .map(|(sc, t)| {
                let mut d = sc.nominal.clone();
                let v = base.leaves[0]
                    .first()
                    .and_then(|s| defpath::number_at(&mut d, s).map(|x| *x))
                    .unwrap_or(f64::NAN);
                (*t, v)
            })
            .collect();
        at.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut out = Vec::with_capacity(k.len());
        for (j, &tk) in k.iter().enumerate() {
            let initial = interp(&at, tk).clamp(def.lower, def.upper);
            let weights = times.iter().map(|&t| hat(k, j, t)).collect();
            out.push(Parameter {
                path: format!("{}@{tk}s", def.path),
                lower: def.lower,
                upper: def.upper,
                log: def.log,
                initial,
                leaves: base.leaves.clone(),
                group,
                weights: Some(weights),
                knot_s: Some(tk),
            });
        }
        Ok(out)
    }

    /// The weight of this parameter at analysed vehicle `k`.
    fn weight(&self, k: usize) -> f64 {
        self.weights.as_ref().map_or(1.0, |w| w[k])
    }

    /// The value at unit coordinate `u` (0: lower bound, 1: upper).
    pub fn value(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        if self.log {
            let (a, b) = (self.lower.log10(), self.upper.log10());
            10f64.powf(a + u * (b - a))
        } else {
            self.lower + u * (self.upper - self.lower)
        }
    }

    /// The unit coordinate of value `x`.
    pub fn unit(&self, x: f64) -> f64 {
        let u = if self.log {
            let (a, b) = (self.lower.log10(), self.upper.log10());
            (x.log10() - a) / (b - a)
        } else {
            (x - self.lower) / (self.upper - self.lower)
        };
        u.clamp(0.0, 1.0)
    }

    /// Writes `x` into every number the path selects in analysed vehicle `k`'s
    /// definition.
    pub fn apply(&self, k: usize, def: &mut VehicleFile, x: f64) {
        for steps in &self.leaves[k] {
            // Every leaf was found a number at `resolve`.
            if let Some(slot) = defpath::number_at(def, steps) {
                *slot = x;
            }
        }
    }
}

/// The study with every parameter set to its value in `x` (one per parameter): each
/// group's numbers set to the weighted sum of its parameters at every analysed vehicle.
pub fn study_at(study: &Study, params: &[Parameter], x: &[f64]) -> Study {
    let mut s = study.clone();
    for (k, sc) in s.vehicles.iter_mut().enumerate() {
        let mut done: Vec<usize> = Vec::new();
        for (i, p) in params.iter().enumerate() {
            if done.contains(&p.group) {
                continue;
            }
            done.push(p.group);
            let v: f64 = params
                .iter()
                .zip(x)
                .skip(i)
                .filter(|(q, _)| q.group == p.group)
                .map(|(q, x)| q.weight(k) * x)
                .sum();
            p.apply(k, &mut sc.nominal, v);
        }
    }
    s
}

/// The hat function of knot j of `knots` at t: 1 at the knot, linear to 0 at its
/// neighbours; the end knots hold beyond the ends.
pub fn hat(knots: &[f64], j: usize, t: f64) -> f64 {
    let n = knots.len();
    if n == 1 {
        return 1.0;
    }
    if (j == 0 && t <= knots[0]) || (j == n - 1 && t >= knots[n - 1]) {
        return 1.0;
    }
    if j > 0 && t > knots[j - 1] && t <= knots[j] {
        return (t - knots[j - 1]) / (knots[j] - knots[j - 1]);
    }
    if j + 1 < n && t >= knots[j] && t < knots[j + 1] {
        return (knots[j + 1] - t) / (knots[j + 1] - knots[j]);
    }
    0.0
}

/// Linear interpolation in (t, value) pairs sorted by t, held beyond the ends.
pub(crate) fn interp(at: &[(f64, f64)], t: f64) -> f64 {
    match at.iter().position(|p| p.0 >= t) {
        None => at.last().map_or(f64::NAN, |p| p.1),
        Some(0) => at[0].1,
        Some(i) => {
            let (a, b) = (at[i - 1], at[i]);
            a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
        }
    }
}

/// Applies the tuning file's structural changes to every analysed vehicle of `study`:
/// each path's selections replaced by the change's value, and the changed definition
/// validated as a vehicle (errors name the tuning file's `structure[i]`).
pub fn apply_structure(
    source: &str,
    changes: &[crate::schema::tune::StructureChange],
    study: &mut Study,
) -> Result<(), TuneError> {
    if changes.is_empty() {
        return Ok(());
    }
    for sc in &mut study.vehicles {
        let mut root = serde_json::to_value(&sc.nominal)
            .map_err(|e| TuneError::Internal(format!("{}: {e}", sc.path)))?;
        for (i, ch) in changes.iter().enumerate() {
            let bad = |f: &str, reason: String| TuneError::Field {
                path: source.to_string(),
                field: format!("structure[{i}].{f}"),
                reason,
            };
            let parsed = DefPath::parse(&ch.path).map_err(|e| bad("path", e.to_string()))?;
            let value = serde_json::to_value(&ch.value).map_err(|e| bad("value", e.to_string()))?;
            let steps: Vec<Vec<Step>> = defpath::select(&root, &parsed)
                .map_err(|e| bad("path", format!("{e} in {}", sc.path)))?
                .into_iter()
                .map(|m| m.steps)
                .collect();
            if steps.is_empty() {
                return Err(bad("path", format!("selects nothing in {}", sc.path)));
            }
            for s in steps {
                let mut node = &mut root;
                for st in &s {
                    node = match st {
                        Step::Key(k) => node.get_mut(k.as_str()),
                        Step::Index(j) => node.get_mut(*j),
                    }
                    .ok_or_else(|| TuneError::Internal(format!("{}: lost {:?}", ch.path, st)))?;
                }
                *node = value.clone();
            }
            let def: VehicleFile = serde_json::from_value(root.clone()).map_err(|e| {
                bad(
                    "value",
                    format!(
                        "the changed definition of {} is not a vehicle: {e}",
                        sc.path
                    ),
                )
            })?;
            crate::model::vehicle::Vehicle::new(def, sc.path.clone())
                .map_err(|e| bad("value", format!("the changed vehicle is invalid: {e}")))?;
        }
        sc.nominal = serde_json::from_value(root)
            .map_err(|e| TuneError::Internal(format!("{}: {e}", sc.path)))?;
    }
    Ok(())
}
