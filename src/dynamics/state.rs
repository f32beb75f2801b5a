//! Layout of the nonlinear model's state vector x (docs/theory.md): base position,
//! attitude quaternion, then the hinge, slosh and modal coordinates, then the
//! velocities, and why an evaluation of ẋ can fail.

/// Index of the quaternion's scalar part in x.
pub const QUAT: usize = 3;
/// First hinge angle in x (linear index i ≥ 3 maps to i + 4).
pub const Q0: usize = 7;

/// Why the nonlinear right-hand side cannot be evaluated at a state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EvalError {
    /// ẋ came out NaN or infinite.
    #[error("non-finite state derivative")]
    NonFinite,
    /// The configuration-dependent generalized mass (exact fidelity) lost positive
    /// definiteness.
    #[error("the generalized mass is not positive definite at this configuration")]
    MassNotPositiveDefinite,
}
