//! How a hinge of one to three axes turns its effector in the nonlinear model.
//!
//! With hinge axes a_c (unit, orthogonal, in base axes at zero deflection) and hinge
//! angles δ_c, the effector's rotation relative to the base is
//!
//! - `ring`: C = exp(a_1^× δ_1) exp(a_2^× δ_2) exp(a_3^× δ_3): the first axis is the
//!   outer one, fixed in the base; each later axis is carried by the rings before it.
//!   Its angular velocity is s = Σ G_c δ̇_c with G_c = C_{<c} a_c, the axis c as the
//!   rings before it have turned it, so each servo torque τ_c (the generalized force
//!   of δ_c) acts about its own ring axis; Ġ_c = s_{<c} × G_c;
//! - `exp`: C = exp(θ^×), θ = Σ a_c δ_c, with s = J_l(θ) θ̇ (J_l the left Jacobian of
//!   the exponential map) and G_c = J_l(θ) a_c.
//!
//! Both are the paper's ω_G = H δ̇ at zero deflection (G_c = a_c), so the linear model
//! (eqs. 44–53) is the first-order model of either; with one axis they coincide, and
//! with two moving they differ at second order.

use nalgebra::{Rotation3, Vector3};

use crate::schema::vehicle::Gimbal;

/// One hinge: its axes (outer first), the angle held on each axis (added to the
/// state's), and how many of the axes are free coordinates (all, or none when the
/// hinges are locked).
#[derive(Debug, Clone)]
pub(super) struct Hinge {
    pub kind: Gimbal,
    pub axes: Vec<Vector3<f64>>,
    pub held_rad: Vec<f64>,
    pub free: usize,
}

/// The relative motion of one hinge at (δ, δ̇): partial angular velocities G_c of
/// the free axes, the angular velocity s and its rate ṡ at δ̈ = 0.
pub(super) struct HingeMotion {
    pub g: [Vector3<f64>; 3],
    pub s: Vector3<f64>,
    pub s_dot: Vector3<f64>,
}

impl Hinge {
    /// The angle on each axis: held plus the state's (x from offset `at` when free).
    fn angles(&self, x: Option<&[f64]>) -> [f64; 3] {
        let mut d = [0.0; 3];
        for (c, dc) in d.iter_mut().enumerate().take(self.axes.len()) {
            *dc = self.held_rad.get(c).copied().unwrap_or(0.0);
            if c < self.free {
                if let Some(x) = x {
                    *dc += x[c];
                }
            }
        }
        d
    }

    /// θ = Σ a_c δ_c, the first-order rotation vector (hinge springs, aerosurface
    /// forces); `x` the free hinge angles.
    pub fn rotation_vector(&self, x: &[f64]) -> Vector3<f64> {
        let d = self.angles(Some(x));
        self.axes.iter().zip(d).map(|(a, dc)| a * dc).sum()
    }

    /// The rotation C at the free hinge angles `x` (None: at zero deflection, the
    /// held angles ignored too).
    pub fn rotation(&self, x: Option<&[f64]>) -> Rotation3<f64> {
        let d = match x {
            Some(_) => self.angles(x),
            None => [0.0; 3],
        };
        match self.kind {
            Gimbal::Exp => Rotation3::new(
                self.axes
                    .iter()
                    .zip(d)
                    .map(|(a, dc)| a * dc)
                    .sum::<Vector3<f64>>(),
            ),
            Gimbal::Ring => self
                .axes
                .iter()
                .zip(d)
                .fold(Rotation3::identity(), |r, (a, dc)| {
                    r * Rotation3::new(a * dc)
                }),
        }
    }

    /// The motion at angles `x` (None: zero deflection) and free hinge rates `xd`.
    pub fn motion(&self, x: Option<&[f64]>, xd: &[f64]) -> HingeMotion {
        let z = Vector3::zeros();
        let mut m = HingeMotion {
            g: [z; 3],
            s: z,
            s_dot: z,
        };
        let d = match x {
            Some(_) => self.angles(x),
            None => [0.0; 3],
        };
        match self.kind {
            Gimbal::Exp => {
                let th: Vector3<f64> = self.axes.iter().zip(d).map(|(a, dc)| a * dc).sum();
                let mut thd = z;
                for c in 0..self.free {
                    thd += self.axes[c] * xd[c];
                }
                let jl = LeftJacobian::new(&th, &thd);
                for c in 0..self.free {
                    m.g[c] = jl.apply(&self.axes[c]);
                }
                m.s = jl.apply(&thd);
                m.s_dot = jl.rate(&thd);
            }
            Gimbal::Ring => {
                // C_{<c}: the rings outside axis c.
                let mut outer = Rotation3::identity();
                for c in 0..self.free {
                    let gc = outer * self.axes[c];
                    m.s_dot += m.s.cross(&gc) * xd[c];
                    m.g[c] = gc;
                    m.s += gc * xd[c];
                    outer *= Rotation3::new(self.axes[c] * d[c]);
                }
            }
        }
        m
    }
}

/// The left Jacobian of the exponential map, J_l(θ) = I + α θ^× + β θ^×θ^× with
/// α = (1 − cos a)/a², β = (a − sin a)/a³, a = |θ| (so d/dt exp(θ^×) = (J_l θ̇)^×
/// exp(θ^×)), and its rate along θ̇, both applied to vectors (series below 0.1 rad,
/// where the closed forms cancel).
struct LeftJacobian {
    th: Vector3<f64>,
    thd: Vector3<f64>,
    al: f64,
    be: f64,
    /// α̇ and β̇ along θ̇.
    al_dot: f64,
    be_dot: f64,
}

impl LeftJacobian {
    fn new(th: &Vector3<f64>, thd: &Vector3<f64>) -> LeftJacobian {
        let a2 = th.norm_squared();
        // dal, dbe: α'(a)/a and β'(a)/a (α̇ = α'/a · θ·θ̇).
        let (al, be, dal, dbe) = if a2 < 0.01 {
            (
                0.5 - a2 / 24.0 + a2 * a2 / 720.0 - a2 * a2 * a2 / 40320.0,
                1.0 / 6.0 - a2 / 120.0 + a2 * a2 / 5040.0 - a2 * a2 * a2 / 362880.0,
                -1.0 / 12.0 + a2 / 180.0 - a2 * a2 / 6720.0 + a2 * a2 * a2 / 453600.0,
                -1.0 / 60.0 + a2 / 1260.0 - a2 * a2 / 60480.0 + a2 * a2 * a2 / 4989600.0,
            )
        } else {
            let a = a2.sqrt();
            let (s, c) = a.sin_cos();
            (
                (1.0 - c) / a2,
                (a - s) / (a2 * a),
                (a * s - 2.0 * (1.0 - c)) / (a2 * a2),
                ((1.0 - c) - 3.0 * (a - s) / a) / (a2 * a2),
            )
        };
        let r = th.dot(thd);
        LeftJacobian {
            th: *th,
            thd: *thd,
            al,
            be,
            al_dot: dal * r,
            be_dot: dbe * r,
        }
    }

    /// J_l v.
    fn apply(&self, v: &Vector3<f64>) -> Vector3<f64> {
        let tv = self.th.cross(v);
        v + self.al * tv + self.be * self.th.cross(&tv)
    }

    /// J̇_l v.
    fn rate(&self, v: &Vector3<f64>) -> Vector3<f64> {
        let (tv, dv) = (self.th.cross(v), self.thd.cross(v));
        self.al_dot * tv
            + self.al * dv
            + self.be_dot * self.th.cross(&tv)
            + self.be * (self.thd.cross(&tv) + self.th.cross(&dv))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// d/dt exp(θ^×) = (J_l θ̇)^× exp(θ^×) and the rate of J_l, by central differences
    /// along θ̇, at small (series) and large (closed-form) angles.
    #[test]
    fn left_jacobian_is_the_rate_of_the_exponential_map() {
        let h = 1e-6;
        for (th, thd) in [
            (
                Vector3::new(0.01, -0.02, 0.005),
                Vector3::new(0.3, 0.1, -0.2),
            ),
            (Vector3::new(0.4, 0.7, -0.3), Vector3::new(-0.2, 0.5, 0.9)),
            (Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 2.0, 3.0)),
        ] {
            let c = |t: f64| Rotation3::new(th + thd * t).into_inner();
            let cdot = (c(h) - c(-h)) / (2.0 * h);
            let omega = cdot * c(0.0).transpose();
            let s = LeftJacobian::new(&th, &thd).apply(&thd);
            let want = Vector3::new(omega[(2, 1)], omega[(0, 2)], omega[(1, 0)]);
            assert!((s - want).norm() < 1e-8 * want.norm(), "{s} vs {want}");
            let v = Vector3::new(0.3, -1.1, 0.4);
            let jv = |t: f64| LeftJacobian::new(&(th + thd * t), &thd).apply(&v);
            let fd = (jv(h) - jv(-h)) / (2.0 * h);
            let an = LeftJacobian::new(&th, &thd).rate(&v);
            assert!((an - fd).norm() < 1e-8 * (1.0 + fd.norm()), "{an} vs {fd}");
        }
    }
}
