//! Why a simulation cannot be built or run, and the validation context of a
//! simulation definition.

use crate::dynamics::linear::ModelError;
use crate::sim::integrate::IntegrateError;

#[derive(Debug, thiserror::Error)]
/// Why a simulation could not be built or run.
pub enum SimError {
    /// A bad setting: where it came from, the field, the reason.
    #[error(transparent)]
    Input(#[from] crate::schema::FieldError),
    #[error(transparent)]
    /// The plant model could not be built.
    Model(#[from] ModelError),
    /// A knot of a time-varying simulation could not be built or does not fit the
    /// others.
    #[error("at flight time {t_s} s: {msg}")]
    Knot {
        /// The knot's flight time, s.
        t_s: f64,
        /// Why.
        msg: String,
    },
    #[error("simulation failed: {0}")]
    /// The integration failed.
    Integrate(#[from] IntegrateError),
}

/// The validation context of a simulation definition, with its time windows.
pub(crate) type Ctx<'a> = crate::schema::Ctx<'a, SimError>;

impl Ctx<'_> {
    /// A time window [t0, t1) with t1 optional (open-ended).
    pub(crate) fn window(
        &self,
        f0: &str,
        f1: &str,
        t0: f64,
        t1: Option<f64>,
    ) -> Result<(f64, f64), SimError> {
        let t0 = self.finite(f0, t0)?;
        match t1 {
            Some(t1) if !(t1.is_finite() && t1 > t0) => Err(self.err(
                f1,
                format!("must be finite and after {f0} = {t0}, got {t1}"),
            )),
            Some(t1) => Ok((t0, t1)),
            None => Ok((t0, f64::INFINITY)),
        }
    }
}
