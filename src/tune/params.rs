//! Tunable parameters: a definition path resolved once against every analysed
//! vehicle of the study, bounds, and the unit-cube coordinates the optimizer works in
//! (linear, or log10 of the value).

use crate::schema::path::{self as defpath, Path as DefPath, Step};
use std::path::Path;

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
    /// For a per-state value: the mass state it belongs to.
    pub state: Option<StateSlot>,
    /// The definition paths this parameter sets (the declaration's `path` and `also`).
    pub paths: Vec<String>,
}

/// Where a per-state parameter lives: mass state `index` (at `t_s`) of the flight
/// file `flight`, and the definition paths it sets there.
#[derive(Debug, Clone)]
pub struct StateSlot {
    /// The flight file, as the study names it joined to its directory.
    pub flight: String,
    /// The mass state's index in the flight file.
    pub index: usize,
    /// The mass state's time, s.
    pub t_s: f64,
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
        let bad = field_error(source, "parameters", index);
        check_bounds(def.lower, def.upper, def.log).map_err(|(f, r)| bad(f, r))?;
        let leaves = Parameter::resolve_leaves(source, index, def, study)?;
        let first = study.vehicles.first().and_then(|sc| {
            let mut d = sc.nominal.clone();
            defpath::number_at(&mut d, &leaves[0][0]).map(|x| *x)
        });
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
            state: None,
            paths: vec![def.path.clone()],
        })
    }

    /// The numbers `def.path` selects in every analysed vehicle (at least one in each,
    /// each a single number).
    fn resolve_leaves(
        source: &str,
        index: usize,
        def: &TuneParameter,
        study: &Study,
    ) -> Result<Vec<Vec<Vec<Step>>>, TuneError> {
        let bad = field_error(source, "parameters", index);
        let parsed = DefPath::parse(&def.path).map_err(|e| bad("path", e.to_string()))?;
        let mut leaves = Vec::with_capacity(study.vehicles.len());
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
            leaves.push(here);
        }
        Ok(leaves)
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
        let bad = field_error(source, "schedule", index);
        check_bounds(def.lower, def.upper, def.log).map_err(|(f, r)| bad(f, r))?;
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
        let paths: Vec<String> = std::iter::once(def.path.clone())
            .chain(def.also.iter().cloned())
            .collect();
        let leaves = union_leaves(source, "schedule", index, &paths, study)?;
        let mut at: Vec<(f64, f64)> = study
            .vehicles
            .iter()
            .zip(&times)
            .map(|(sc, t)| {
                let mut d = sc.nominal.clone();
                let v = leaves[0]
                    .first()
                    .and_then(|s| defpath::number_at(&mut d, s).map(|x| *x))
                    .unwrap_or(f64::NAN);
                (*t, v)
            })
            .collect();
        at.sort_by(|a, b| a.0.total_cmp(&b.0));
        let member = Parameter::member(
            &def.path, def.lower, def.upper, def.log, leaves, group, paths,
        );
        let mut out = Vec::with_capacity(k.len());
        for (j, &tk) in k.iter().enumerate() {
            out.push(Parameter {
                path: format!("{}@{tk}s", def.path),
                initial: interp(&at, tk).clamp(def.lower, def.upper),
                weights: Some(times.iter().map(|&t| hat(k, j, t)).collect()),
                knot_s: Some(tk),
                ..member.clone()
            });
        }
        Ok(out)
    }

    /// The control value `def` (the `per_state[index]` of `source`) as one parameter
    /// per mass state of each flight the study analyses, in group `group`: weighted at
    /// each analysed vehicle by the flight's own interpolation weight of the state
    /// ([`crate::model::flight::Flight::state_weights`]), starting at the state's own value (after the
    /// structural changes). Refused naming the field: a path outside `control`, one
    /// the flight's gain schedule sets, a vehicle condition, a start outside the bounds.
    pub fn resolve_per_state(
        source: &str,
        index: usize,
        def: &crate::schema::tune::StateParameter,
        study: &Study,
        changes: &[crate::schema::tune::StructureChange],
        group: usize,
    ) -> Result<Vec<Parameter>, TuneError> {
        use crate::model::flight::Flight;
        let bad = field_error(source, "per_state", index);
        check_bounds(def.lower, def.upper, def.log).map_err(|(f, r)| bad(f, r))?;
        let paths: Vec<String> = std::iter::once(def.path.clone())
            .chain(def.also.iter().cloned())
            .collect();
        if let Some(p) = paths.iter().find(|p| !p.starts_with("control.")) {
            return Err(bad(
                "path",
                format!("'{p}' is not under `control`: per-state tuning moves each state's control values"),
            ));
        }
        let leaves = union_leaves(source, "per_state", index, &paths, study)?;
        // The flights, in the order the study first analyses them.
        let mut flights: Vec<(String, Flight)> = Vec::new();
        for sc in &study.vehicles {
            if sc.t_s.is_none() {
                return Err(bad(
                    "path",
                    format!(
                        "{} is a vehicle condition: per-state values are a flight's",
                        sc.path
                    ),
                ));
            }
            if !flights.iter().any(|(f, _)| *f == sc.path) {
                flights.push((sc.path.clone(), Flight::load(Path::new(&sc.path))?));
            }
        }
        let member = Parameter::member(
            &def.path,
            def.lower,
            def.upper,
            def.log,
            leaves.clone(),
            group,
            paths.clone(),
        );
        let mut out = Vec::new();
        for (fpath, flight) in &flights {
            let first = study
                .vehicles
                .iter()
                .position(|sc| sc.path == *fpath)
                .unwrap_or(0);
            refuse_scheduled(
                flight,
                &study.vehicles[first].nominal,
                &leaves[first],
                &paths,
            )
            .map_err(|r| bad("path", r))?;
            let weights: Vec<Vec<f64>> = study
                .vehicles
                .iter()
                .map(|sc| match sc.t_s {
                    Some(t) if sc.path == *fpath => flight.state_weights(t),
                    _ => Ok(vec![0.0; flight.states.len()]),
                })
                .collect::<Result<_, _>>()?;
            for (j, own) in flight.own.iter().enumerate() {
                let t_s = flight.states[j].0;
                let mut d = structured(source, changes, own, &flight.states[j].1)?;
                let initial = leaves[first]
                    .first()
                    .and_then(|s| defpath::number_at(&mut d, s).map(|x| *x))
                    .ok_or_else(|| {
                        bad(
                            "path",
                            format!(
                                "'{}' selects no number in the mass state at {t_s} s",
                                def.path
                            ),
                        )
                    })?;
                if !(initial >= def.lower && initial <= def.upper) {
                    return Err(bad(
                        "lower",
                        format!(
                            "the mass state at {t_s} s has {initial}, outside [{}, {}]",
                            def.lower, def.upper
                        ),
                    ));
                }
                out.push(Parameter {
                    path: format!("{}@state{t_s}s", def.path),
                    initial,
                    weights: Some(weights.iter().map(|w| w[j]).collect()),
                    state: Some(StateSlot {
                        flight: fpath.clone(),
                        index: j,
                        t_s,
                    }),
                    ..member.clone()
                });
            }
        }
        Ok(out)
    }

    /// A member of a weighted group (a knot, a mass state's value) before its own
    /// path, start, weights and place are set.
    fn member(
        path: &str,
        lower: f64,
        upper: f64,
        log: bool,
        leaves: Vec<Vec<Vec<Step>>>,
        group: usize,
        paths: Vec<String>,
    ) -> Parameter {
        Parameter {
            path: path.to_string(),
            lower,
            upper,
            log,
            initial: lower,
            leaves,
            group,
            weights: None,
            knot_s: None,
            state: None,
            paths,
        }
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

/// The error naming field `<what>[index].<f>` of tuning file `source`.
fn field_error<'a>(
    source: &'a str,
    what: &'a str,
    index: usize,
) -> impl Fn(&str, String) -> TuneError + 'a {
    move |f, reason| TuneError::Field {
        path: source.to_string(),
        field: format!("{what}[{index}].{f}"),
        reason,
    }
}

/// Bounds finite and ordered, positive for a log parameter: else (field, reason).
fn check_bounds(lower: f64, upper: f64, log: bool) -> Result<(), (&'static str, String)> {
    if !(lower.is_finite() && upper.is_finite()) {
        return Err(("lower", "bounds must be finite".into()));
    }
    if lower >= upper {
        return Err((
            "upper",
            format!("must be above lower = {lower}, got {upper}"),
        ));
    }
    if log && lower <= 0.0 {
        return Err((
            "lower",
            format!("a log parameter needs a positive lower bound, got {lower}"),
        ));
    }
    Ok(())
}

/// The numbers `paths` select at each analysed vehicle of `study` (each path must
/// select at least one number in every vehicle; errors name `<what>[index]`).
fn union_leaves(
    source: &str,
    what: &str,
    index: usize,
    paths: &[String],
    study: &Study,
) -> Result<Vec<Vec<Vec<Step>>>, TuneError> {
    let mut leaves: Vec<Vec<Vec<Step>>> = vec![Vec::new(); study.vehicles.len()];
    for p in paths {
        let plain = TuneParameter {
            path: p.clone(),
            lower: 0.0,
            upper: 1.0,
            log: false,
            initial: None,
        };
        let base =
            Parameter::resolve_leaves(source, index, &plain, study).map_err(|e| match e {
                TuneError::Field {
                    path,
                    field,
                    reason,
                } => TuneError::Field {
                    path,
                    field: field.replace("parameters[", &format!("{what}[")),
                    reason,
                },
                e => e,
            })?;
        for (l, b) in leaves.iter_mut().zip(base) {
            l.extend(b);
        }
    }
    Ok(leaves)
}

/// Sets every number `path` selects in `root` (a vehicle file's table as written) to
/// `x`; the path must select at least one number there.
pub(crate) fn set_number(root: &mut serde_json::Value, path: &str, x: f64) -> Result<(), String> {
    let parsed = DefPath::parse(path).map_err(|e| e.to_string())?;
    let steps: Vec<Vec<Step>> = defpath::select(root, &parsed)
        .map_err(|e| format!("{path}: {e} (the file as written)"))?
        .into_iter()
        .map(|m| m.steps)
        .collect();
    if steps.is_empty() {
        return Err(format!("{path} selects no number in the file as written"));
    }
    for s in steps {
        let mut node = &mut *root;
        for st in &s {
            node = match st {
                Step::Key(k) => node.get_mut(k.as_str()),
                Step::Index(j) => node.get_mut(*j),
            }
            .ok_or_else(|| format!("{path}: lost at {st:?}"))?;
        }
        if !node.is_number() {
            return Err(format!("{path} is not a number in the file as written"));
        }
        *node = serde_json::json!(x);
    }
    Ok(())
}

/// Refuses per-state `paths` (whose numbers in `def` are `leaves`) when the flight's
/// gain schedule sets one of those numbers: the schedule would override the state.
fn refuse_scheduled(
    flight: &crate::model::flight::Flight,
    def: &VehicleFile,
    leaves: &[Vec<Step>],
    paths: &[String],
) -> Result<(), String> {
    let Some((names, _)) = &flight.schedule else {
        return Ok(());
    };
    let root = serde_json::to_value(def).map_err(|e| e.to_string())?;
    for col in names.iter().skip(1) {
        let Ok(parsed) = DefPath::parse(col) else {
            continue;
        };
        let Ok(found) = defpath::select(&root, &parsed) else {
            continue;
        };
        for m in &found {
            if leaves.contains(&m.steps) {
                return Err(format!(
                    "{} sets a number of {} through its gain schedule column '{col}': tune it with [[schedule]] knots",
                    flight.source,
                    paths.join(", ")
                ));
            }
        }
    }
    Ok(())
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

/// Applies the tuning file's structural changes to every analysed vehicle of `study`
/// (see [`change_structure`]), each changed definition validated as a vehicle.
pub fn apply_structure(
    source: &str,
    changes: &[crate::schema::tune::StructureChange],
    study: &mut Study,
) -> Result<(), TuneError> {
    if changes.is_empty() {
        return Ok(());
    }
    for sc in &mut study.vehicles {
        sc.nominal = structured(source, changes, &sc.nominal, &sc.path)?;
    }
    Ok(())
}

/// `def` (named `name` in messages) with the structural changes applied, validated as
/// a vehicle.
pub fn structured(
    source: &str,
    changes: &[crate::schema::tune::StructureChange],
    def: &VehicleFile,
    name: &str,
) -> Result<VehicleFile, TuneError> {
    let mut root =
        serde_json::to_value(def).map_err(|e| TuneError::Internal(format!("{name}: {e}")))?;
    change_structure(source, changes, &mut root, name)?;
    let changed: VehicleFile = serde_json::from_value(root).map_err(|e| TuneError::Field {
        path: source.to_string(),
        field: "structure".into(),
        reason: format!("the changed definition of {name} is not a vehicle: {e}"),
    })?;
    crate::model::vehicle::Vehicle::new(changed.clone(), name.to_string()).map_err(|e| {
        TuneError::Field {
            path: source.to_string(),
            field: "structure".into(),
            reason: format!("the changed vehicle {name} is invalid: {e}"),
        }
    })?;
    Ok(changed)
}

/// Applies each structural change to `root` (a definition in its serialized form, or
/// a vehicle file's table as written): what the path selects replaced by `value`, or
/// `append` pushed onto the list it selects. Errors name `structure[i]`.
pub fn change_structure(
    source: &str,
    changes: &[crate::schema::tune::StructureChange],
    root: &mut serde_json::Value,
    name: &str,
) -> Result<(), TuneError> {
    for (i, ch) in changes.iter().enumerate() {
        let bad = |f: &str, reason: String| TuneError::Field {
            path: source.to_string(),
            field: format!("structure[{i}].{f}"),
            reason,
        };
        let (new, append) = match (&ch.value, &ch.append) {
            (Some(v), None) => (v, false),
            (None, Some(v)) => (v, true),
            _ => {
                return Err(bad(
                    "value",
                    "give exactly one of `value` (replace) and `append` (add to a list)".into(),
                ))
            }
        };
        let parsed = DefPath::parse(&ch.path).map_err(|e| bad("path", e.to_string()))?;
        let value = serde_json::to_value(new).map_err(|e| bad("value", e.to_string()))?;
        let steps: Vec<Vec<Step>> = defpath::select(root, &parsed)
            .map_err(|e| bad("path", format!("{e} in {name}")))?
            .into_iter()
            .map(|m| m.steps)
            .collect();
        if steps.is_empty() {
            return Err(bad("path", format!("selects nothing in {name}")));
        }
        for s in steps {
            let mut node = &mut *root;
            for st in &s {
                node = match st {
                    Step::Key(k) => node.get_mut(k.as_str()),
                    Step::Index(j) => node.get_mut(*j),
                }
                .ok_or_else(|| TuneError::Internal(format!("{}: lost {:?}", ch.path, st)))?;
            }
            if append {
                node.as_array_mut()
                    .ok_or_else(|| {
                        bad(
                            "append",
                            format!(
                                "'{}' is not a list in {name}: nothing to append to",
                                ch.path
                            ),
                        )
                    })?
                    .push(value.clone());
            } else {
                *node = value.clone();
            }
        }
    }
    Ok(())
}
