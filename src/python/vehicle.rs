//! The Python `Vehicle`: a validated vehicle, its reports and analyses, and its
//! definition edited in memory (`with_values`, `sweep`) through the definition-path
//! engine, validated as a file would be.

use std::path::PathBuf;

use pyo3::prelude::*;

use super::{batch, err, FlexmcError, InputError};
use crate::dataset::table::Table;
use crate::model::vehicle;

/// A validated vehicle.
#[pyclass(module = "flexmc._flexmc", frozen)]
pub struct Vehicle {
    pub(super) v: vehicle::Vehicle,
}

#[pymethods]
impl Vehicle {
    /// Loads a vehicle file, or a flight definition at flight time `t` (s).
    #[staticmethod]
    #[pyo3(signature = (path, t=None))]
    fn load(py: Python<'_>, path: PathBuf, t: Option<f64>) -> PyResult<Vehicle> {
        use crate::model::flight::{load_vehicle_or_flight, VehicleOrFlightError as E};
        let v = py.detach(|| match load_vehicle_or_flight(&path, t) {
            Ok(v) => Ok(v),
            Err(E::NeedsTime { path }) => Err(InputError::new_err(format!(
                "{path} is a flight definition: give the flight time t"
            ))),
            Err(E::TimeForVehicle { path }) => Err(InputError::new_err(format!(
                "t is for flight definitions; {path} is a vehicle file"
            ))),
            Err(E::Input(e)) => Err(err(e)),
        })?;
        Ok(Vehicle { v })
    }

    /// The vehicle's name.
    #[getter]
    fn name(&self) -> String {
        self.v.name().to_string()
    }

    /// The file it was loaded from.
    #[getter]
    fn source(&self) -> String {
        self.v.source.clone()
    }

    /// Flight condition names, in file order.
    #[getter]
    fn conditions(&self) -> Vec<String> {
        self.v.conditions().map(|c| c.name().to_string()).collect()
    }

    /// The `flexmc show` report as text.
    #[pyo3(signature = (condition=None, lock_effectors=false))]
    fn show(&self, condition: Option<&str>, lock_effectors: bool) -> PyResult<String> {
        let k = self.v.condition_index(condition).map_err(err)?;
        let r = crate::frequency::response::plant_report(
            &self.v.condition(k).map_err(err)?,
            crate::dynamics::linear::LinearOptions { lock_effectors },
        )
        .map_err(err)?;
        Ok(r.to_string())
    }

    /// The descriptor model as the JSON text `flexmc linearize` writes.
    #[pyo3(signature = (condition=None, lock_effectors=false))]
    fn linearize_json(&self, condition: Option<&str>, lock_effectors: bool) -> PyResult<String> {
        let k = self.v.condition_index(condition).map_err(err)?;
        let m = crate::dynamics::linear::assemble(
            &self.v.condition(k).map_err(err)?,
            crate::dynamics::linear::LinearOptions { lock_effectors },
        )
        .map_err(err)?;
        serde_json::to_string(&m.to_json()).map_err(|e| FlexmcError::new_err(e.to_string()))
    }

    /// The plant's frequency response C (jωE − A)⁻¹ B + D at each ω (rad/s), as
    /// nested [real, imaginary] lists indexed [ω][output][input].
    #[pyo3(signature = (omega_rad_s, condition=None, lock_effectors=false))]
    #[allow(clippy::type_complexity)]
    fn frequency_response(
        &self,
        py: Python<'_>,
        omega_rad_s: Vec<f64>,
        condition: Option<&str>,
        lock_effectors: bool,
    ) -> PyResult<Vec<Vec<Vec<[f64; 2]>>>> {
        let v = &self.v;
        py.detach(|| {
            let k = v.condition_index(condition).map_err(err)?;
            let m = crate::dynamics::linear::assemble(
                &v.condition(k).map_err(err)?,
                crate::dynamics::linear::LinearOptions { lock_effectors },
            )
            .map_err(err)?;
            omega_rad_s
                .iter()
                .map(|&w| {
                    let h = crate::frequency::response::response(&m, w).map_err(err)?;
                    Ok((0..h.nrows())
                        .map(|i| {
                            (0..h.ncols())
                                .map(|j| [h[(i, j)].re, h[(i, j)].im])
                                .collect()
                        })
                        .collect())
                })
                .collect()
        })
    }

    /// Margins: the margins, modes and response tables of `flexmc margins` as
    /// pyarrow record batches (GIL released during the analysis).
    /// `pade`: None for the exact delays, else the Padé order of the delay blocks (0:
    /// the control file's `pade_order`), as `flexmc margins --pade` analyses.
    #[pyo3(signature = (condition=None, at_actuators=false, pade=None))]
    fn margins(
        &self,
        py: Python<'_>,
        condition: Option<&str>,
        at_actuators: bool,
        pade: Option<usize>,
    ) -> PyResult<(Py<PyAny>, Py<PyAny>, Py<PyAny>)> {
        let v = &self.v;
        let tables = py.detach(|| analysis_tables_with(v, condition, at_actuators, pade))?;
        Ok((
            batch(py, &tables[0])?,
            batch(py, &tables[1])?,
            batch(py, &tables[2])?,
        ))
    }

    /// The broken-loop system L (all loops open, Padé delays of order `pade`, 0: the
    /// control file's) as the JSON `flexmc linearize --loops` writes.
    #[pyo3(signature = (condition=None, at_actuators=false, pade=0))]
    fn loops_json(
        &self,
        py: Python<'_>,
        condition: Option<&str>,
        at_actuators: bool,
        pade: usize,
    ) -> PyResult<String> {
        let v = &self.v;
        py.detach(|| {
            let (k, order, at) = setup(v, condition, at_actuators, pade)?;
            let c = v.condition(k).map_err(err)?;
            let (json, _) =
                crate::frequency::export::broken_loop_json(&c, order, at).map_err(err)?;
            serde_json::to_string(&json).map_err(|e| FlexmcError::new_err(e.to_string()))
        })
    }

    /// This vehicle with each definition path of the JSON object `values_json` set to
    /// its value (a number, or a same-shape array), validated as a file would be.
    fn with_values(&self, py: Python<'_>, values_json: &str) -> PyResult<Vehicle> {
        let sets = parse_values(values_json)?;
        let v = &self.v;
        let v = py.detach(|| v.with_values(sets)).map_err(err)?;
        Ok(Vehicle { v })
    }

    /// The margins, modes and response tables of the vehicle with `path` set to each
    /// of `values` in turn (the work on every core, GIL released), one block per value
    /// in order, each table led by a column named by the path.
    #[pyo3(signature = (path, values, condition=None, at_actuators=false))]
    fn sweep(
        &self,
        py: Python<'_>,
        path: &str,
        values: Vec<f64>,
        condition: Option<&str>,
        at_actuators: bool,
    ) -> PyResult<(Py<PyAny>, Py<PyAny>, Py<PyAny>)> {
        use rayon::prelude::*;
        if values.is_empty() {
            return Err(InputError::new_err(format!(
                "sweep of {path}: no values given"
            )));
        }
        let (v, path, condition) = (
            self.v.clone(),
            path.to_string(),
            condition.map(str::to_string),
        );
        let tables = super::interruptible(py, super::OnInterrupt::Abandon, move |_| {
            let (v, path, condition) = (&v, path.as_str(), condition.as_deref());
            let blocks: Vec<(f64, [Table; 3])> = values
                .par_iter()
                .map(|x| {
                    let one = v
                        .with_values([(path.to_string(), serde_json::json!(x))])
                        .map_err(err)?;
                    Ok((*x, analysis_tables(&one, condition, at_actuators)?))
                })
                .collect::<Result<_, PyErr>>()?;
            let mut all = crate::dataset::tables::stack_blocks(blocks, (path, "")).map_err(err)?;
            for t in &mut all {
                t.meta("sweep_path", path);
            }
            Ok(all)
        })?;
        Ok((
            batch(py, &tables[0])?,
            batch(py, &tables[1])?,
            batch(py, &tables[2])?,
        ))
    }

    /// Seconds of one bare Rust analysis (what `cargo bench --bench margins` times: no
    /// tables, nothing handed to Python), GIL released, for the overhead bench to
    /// alternate with `margins()` call by call in one process.
    fn _analysis_seconds(&self, py: Python<'_>) -> PyResult<f64> {
        let v = &self.v;
        py.detach(|| -> Result<f64, PyErr> {
            if v.control().is_none() {
                return Err(InputError::new_err(format!(
                    "{}: no [control] section",
                    v.source
                )));
            }
            let t = crate::frequency::analysis::time_analysis(
                &v.condition(0).map_err(err)?,
                crate::frequency::loops::BreakAt::Axes,
                1,
            )
            .map_err(err)?;
            Ok(t.median_s)
        })
    }

    /// Nonlinear time simulation (`flexmc simulate`); `inputs` as the CLI's `--input`
    /// strings. Returns the time history as a pyarrow record batch.
    #[pyo3(signature = (duration, inputs=Vec::new(), condition=None, dt=None, output_dt=None, open_loop=false))]
    #[allow(clippy::too_many_arguments)]
    fn simulate(
        &self,
        py: Python<'_>,
        duration: f64,
        inputs: Vec<String>,
        condition: Option<&str>,
        dt: Option<f64>,
        output_dt: Option<f64>,
        open_loop: bool,
    ) -> PyResult<Py<PyAny>> {
        let v = &self.v;
        let t = py.detach(|| -> Result<Table, PyErr> {
            let k = v.condition_index(condition).map_err(err)?;
            let mut def = crate::sim::simulate::SimDef::new(duration);
            if let Some(dt) = dt {
                def.integrator = crate::sim::simulate::IntegratorDef::Rk4 { dt_s: dt };
            }
            if let Some(o) = output_dt {
                def.output_dt_s = o;
            }
            if open_loop {
                def.closed_loop = Some(false);
            }
            for s in &inputs {
                def.inputs.push(
                    crate::schema::simulation::input_from_spec(s)
                        .map_err(|e| InputError::new_err(format!("input {e}")))?,
                );
            }
            let th = crate::sim::simulate::simulate(
                &v.condition(k).map_err(err)?,
                &def,
                "python",
                std::path::Path::new("."),
            )
            .map_err(err)?;
            Ok(crate::dataset::tables::time_history_table(&th))
        })?;
        batch(py, &t)
    }
}

/// The condition index, the Padé order (`pade`, 0: the control file's) and where the
/// loops break; an `InputError` without a control system.
fn setup(
    v: &vehicle::Vehicle,
    condition: Option<&str>,
    at_actuators: bool,
    pade: usize,
) -> Result<(usize, usize, crate::frequency::loops::BreakAt), PyErr> {
    let k = v.condition_index(condition).map_err(err)?;
    let Some(ctrl) = v.control() else {
        return Err(InputError::new_err(format!(
            "{}: no [control] section",
            v.source
        )));
    };
    let at = if at_actuators {
        crate::frequency::loops::BreakAt::Actuators
    } else {
        crate::frequency::loops::BreakAt::Axes
    };
    let order = if pade == 0 { ctrl.pade_order } else { pade };
    Ok((k, order, at))
}

/// The analysis of one condition (exact delays) as the `margins`, `modes` and
/// `response` tables.
fn analysis_tables(
    v: &vehicle::Vehicle,
    condition: Option<&str>,
    at_actuators: bool,
) -> Result<[Table; 3], PyErr> {
    analysis_tables_with(v, condition, at_actuators, None)
}

/// [`analysis_tables`], with Padé delays of order `pade` (0: the file's) when given.
pub(super) fn analysis_tables_with(
    v: &vehicle::Vehicle,
    condition: Option<&str>,
    at_actuators: bool,
    pade: Option<usize>,
) -> Result<[Table; 3], PyErr> {
    use crate::frequency::loops::DelayModel;
    let (k, order, at) = setup(v, condition, at_actuators, pade.unwrap_or(0))?;
    let delays = match pade {
        Some(_) => DelayModel::Pade(order),
        None => DelayModel::Exact,
    };
    let c = v.condition(k).map_err(err)?;
    let r = crate::frequency::analysis::analyze_with_delays(&c, at, &Default::default(), delays)
        .map_err(err)?;
    let (mut m, mut md, mut resp) = crate::dataset::tables::report_tables(&r);
    for t in [&mut m, &mut md, &mut resp] {
        t.meta("vehicle_file", v.source.clone());
    }
    Ok([m, md, resp])
}

/// `[[path, value], …]` (the Python mapping's items, in its order: a later path wins
/// where two select the same number) as pairs; anything else is an `InputError`.
pub(super) fn parse_values(text: &str) -> PyResult<Vec<(String, serde_json::Value)>> {
    let bad = || {
        InputError::new_err(
            "with_values: give a mapping {definition path: number or list of numbers}",
        )
    };
    let v: serde_json::Value = serde_json::from_str(text).map_err(|_| bad())?;
    let serde_json::Value::Array(items) = v else {
        return Err(bad());
    };
    items
        .into_iter()
        .map(|item| match item {
            serde_json::Value::Array(mut kv) if kv.len() == 2 => {
                let x = kv.pop().unwrap_or_default();
                match kv.pop() {
                    Some(serde_json::Value::String(k)) => Ok((k, x)),
                    _ => Err(bad()),
                }
            }
            _ => Err(bad()),
        })
        .collect()
}
