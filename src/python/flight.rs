//! The Python `Flight`: a flight definition (mass states over flight time, tracked
//! modes, trajectory, gain schedule), its vehicle at a flight time, and its margins at
//! many flight times in one call (the work on every core), as `flexmc margins FLIGHT
//! --times` writes them.

use std::path::PathBuf;
use std::sync::Arc;

use pyo3::prelude::*;

use super::vehicle::{analysis_tables_with, Vehicle};
use super::{batch, err, InputError};
use crate::dataset::table::{Table, Values};

/// A loaded flight definition.
#[pyclass(module = "flexmc._flexmc", frozen)]
pub struct Flight {
    f: Arc<crate::model::flight::Flight>,
}

#[pymethods]
impl Flight {
    /// Loads a flight definition (its mass-state vehicle files and tables).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Flight> {
        if !crate::model::flight::is_flight_file(&path) {
            return Err(InputError::new_err(format!(
                "{}: not a flight definition (mass states over flight time): load a vehicle file with Vehicle.load",
                path.display()
            )));
        }
        let f = py
            .detach(|| crate::model::flight::Flight::load(&path))
            .map_err(err)?;
        Ok(Flight { f: Arc::new(f) })
    }

    /// The flight's name.
    #[getter]
    fn name(&self) -> String {
        self.f.name.clone()
    }

    /// The flight file.
    #[getter]
    fn source(&self) -> String {
        self.f.source.clone()
    }

    /// The flight times of the mass states, s.
    #[getter]
    fn state_times(&self) -> Vec<f64> {
        self.f.states.iter().map(|s| s.0).collect()
    }

    /// The vehicle at flight time `t` (s): mass states interpolated, modes tracked.
    fn vehicle(&self, py: Python<'_>, t: f64) -> PyResult<Vehicle> {
        let f = &self.f;
        let v = py.detach(|| f.vehicle_at(t)).map_err(err)?;
        Ok(Vehicle { v })
    }

    /// The margins, modes and response tables at each flight time of `times` (s), in
    /// that order, each led by a `t_s` column: `flexmc margins FLIGHT --times`, with
    /// the times spread over the cores. `pade` as in `Vehicle.margins`.
    #[pyo3(signature = (times, condition=None, at_actuators=false, pade=None))]
    fn margins(
        &self,
        py: Python<'_>,
        times: Vec<f64>,
        condition: Option<&str>,
        at_actuators: bool,
        pade: Option<usize>,
    ) -> PyResult<(Py<PyAny>, Py<PyAny>, Py<PyAny>)> {
        use rayon::prelude::*;
        if times.is_empty() {
            return Err(InputError::new_err("times: no flight time given"));
        }
        if let Some(t) = times.iter().find(|t| !t.is_finite()) {
            return Err(InputError::new_err(format!(
                "times: {t} is not a finite flight time"
            )));
        }
        let (f, condition) = (self.f.clone(), condition.map(str::to_string));
        let tables = super::interruptible(py, super::OnInterrupt::Abandon, move |_| {
            let (f, condition) = (&f, condition.as_deref());
            let blocks: Vec<(f64, [Table; 3])> = times
                .par_iter()
                .map(|&t| {
                    let v = f.vehicle_at(t).map_err(err)?;
                    let mut ts = analysis_tables_with(&v, condition, at_actuators, pade)?;
                    for tb in &mut ts {
                        tb.metadata.remove("vehicle_file");
                        tb.meta("flight_file", f.source.clone());
                    }
                    Ok((t, ts))
                })
                .collect::<Result<_, PyErr>>()?;
            crate::dataset::tables::stack_blocks(blocks, ("t_s", "s")).map_err(err)
        })?;
        Ok((
            batch(py, &tables[0])?,
            batch(py, &tables[1])?,
            batch(py, &tables[2])?,
        ))
    }
}

/// A flight time's table led by its `t_s` column, as the datasets and `flexmc margins
/// FLIGHT --times` have it.
pub(super) fn lead_t_s(tb: &mut Table, t: f64) {
    let n = tb.n_rows();
    tb.columns
        .insert(0, ("t_s".into(), "s".into(), Values::F64(vec![Some(t); n])));
}

/// `a:step:b` (both ends included when on the grid) or `a,b,c`, as the CLI's `--times`.
#[pyfunction]
pub fn parse_times(s: &str) -> PyResult<Vec<f64>> {
    crate::schema::flight::parse_times(s).map_err(|e| InputError::new_err(format!("times {e}")))
}
