//! One flight condition of a validated vehicle: what the linear assembly (eqs. 48–53),
//! the loop analysis and the nonlinear simulation take, with the model fidelity and the
//! control system they use.

use super::control::ControlSystem;
use super::vehicle::{Fidelity, Vehicle, VehicleError};
use crate::schema::vehicle::{Aero, FlightCondition};

/// How a flight condition is chosen: by its index in the file or by its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConditionSel<'s> {
    /// Position in the file's `[[conditions]]`, from 0.
    Index(usize),
    /// The condition's `name`.
    Name(&'s str),
}

impl From<usize> for ConditionSel<'_> {
    fn from(k: usize) -> Self {
        ConditionSel::Index(k)
    }
}

impl<'s> From<&'s str> for ConditionSel<'s> {
    fn from(n: &'s str) -> Self {
        ConditionSel::Name(n)
    }
}

impl<'s> From<&'s String> for ConditionSel<'s> {
    fn from(n: &'s String) -> Self {
        ConditionSel::Name(n)
    }
}

/// A validated vehicle at one of its flight conditions
/// ([`Vehicle::condition`], [`Vehicle::conditions`]).
#[derive(Debug, Clone, Copy)]
pub struct Condition<'a> {
    vehicle: &'a Vehicle,
    index: usize,
    cond: &'a FlightCondition,
    fidelity: Fidelity,
    control: Option<&'a ControlSystem>,
}

impl<'a> Condition<'a> {
    pub(crate) fn new(vehicle: &'a Vehicle, index: usize, cond: &'a FlightCondition) -> Self {
        Condition {
            vehicle,
            index,
            cond,
            fidelity: vehicle.fidelity(),
            control: vehicle.control(),
        }
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &'a Vehicle {
        self.vehicle
    }

    /// Position of the condition in the vehicle's list.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Condition name.
    pub fn name(&self) -> &'a str {
        &self.cond.name
    }

    /// Airspeed, m/s.
    pub fn velocity_m_s(&self) -> f64 {
        self.cond.velocity_m_s
    }

    /// Dynamic pressure, Pa.
    pub fn dynamic_pressure_pa(&self) -> f64 {
        self.cond.dynamic_pressure_pa
    }

    /// Air density, kg/m³, when the condition gives it.
    pub fn density_kg_m3(&self) -> Option<f64> {
        self.cond.density_kg_m3
    }

    /// Axial force not produced by the effectors, N along +x.
    pub fn axial_force_other_n(&self) -> f64 {
        self.cond.axial_force_other_n
    }

    /// Rigid-body aerodynamics (None: a vacuum condition).
    pub fn aero(&self) -> Option<&'a Aero> {
        self.cond.aero.as_ref()
    }

    /// Model fidelity of the assembly and simulation.
    pub fn fidelity(&self) -> Fidelity {
        self.fidelity
    }

    /// This condition at another fidelity (the vehicle is unchanged).
    pub fn with_fidelity(mut self, fidelity: Fidelity) -> Self {
        self.fidelity = fidelity;
        self
    }

    /// The control system the loops are closed with: the vehicle's own, or the one set
    /// by [`Condition::with_control`].
    pub fn control(&self) -> Option<&'a ControlSystem> {
        self.control
    }

    /// This condition with another validated control system (a retuned law; validate
    /// it with [`Vehicle::control_for`]).
    pub fn with_control(mut self, control: &'a ControlSystem) -> Self {
        self.control = Some(control);
        self
    }
}

impl Vehicle {
    /// One flight condition, by index or by name.
    pub fn condition<'s>(
        &self,
        sel: impl Into<ConditionSel<'s>>,
    ) -> Result<Condition<'_>, VehicleError> {
        let k = match sel.into() {
            ConditionSel::Index(k) if k < self.n_conditions() => k,
            ConditionSel::Index(k) => {
                return Err(crate::schema::Ctx::<VehicleError>::new(&self.source).err(
                    "conditions",
                    format!(
                        "no flight condition {k} (the vehicle has {})",
                        self.n_conditions()
                    ),
                ))
            }
            ConditionSel::Name(n) => self.condition_index(Some(n))?,
        };
        Ok(Condition::new(self, k, &self.definition().conditions[k]))
    }

    /// Every flight condition, in file order.
    pub fn conditions(&self) -> impl Iterator<Item = Condition<'_>> {
        self.definition()
            .conditions
            .iter()
            .enumerate()
            .map(|(k, d)| Condition::new(self, k, d))
    }
}
