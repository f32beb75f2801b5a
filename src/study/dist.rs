//! Distributions of dispersion draws, each sampled by its inverse CDF from a uniform
//! u ∈ (0, 1) — which makes Latin hypercube stratification and the Gaussian copula
//! the same code path for every family.

pub use crate::schema::dispersion::Apply;

/// Standard normal CDF Φ(x).
pub fn norm_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// Standard normal quantile Φ⁻¹(p): Acklam's rational approximation refined by two
/// Halley steps on Φ (full double precision in the body and the tails).
pub fn norm_quantile(p: f64) -> f64 {
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    // Acklam's published coefficients, digit for digit.
    #[allow(clippy::excessive_precision)]
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383577518672690e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let pl = 0.02425;
    let mut x = if p < pl {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - pl {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    for _ in 0..2 {
        // Halley step on Φ(x) − p.
        let e = norm_cdf(x) - p;
        let u = e * (2.0 * std::f64::consts::PI).sqrt() * (x * x / 2.0).exp();
        x -= u / (1.0 + x * u / 2.0);
    }
    x
}

/// ln Q(z), Q(z) = 1 − Φ(z) the upper tail, accurate where Q itself underflows: erfc
/// up to z = 5, beyond it Q = φ(z)·R(z) with the Mills ratio R by its continued
/// fraction R(z) = 1/(z + 1/(z + 2/(z + 3/(z + …)))), evaluated backwards.
pub fn ln_upper_tail(z: f64) -> f64 {
    if z < 5.0 {
        return (0.5 * libm::erfc(z / std::f64::consts::SQRT_2)).ln();
    }
    let mut t = z;
    for k in (1..=120).rev() {
        t = z + k as f64 / t;
    }
    -0.5 * z * z - 0.5 * (2.0 * std::f64::consts::PI).ln() - t.ln()
}

/// The quantile of the standard normal truncated to [a, b] with 0 ≤ a < b at
/// probability u counted from a (or, with `from_top`, from b), by solving
/// ln Q(z) = target with Newton's method in log space, where
/// target = ln Q(a) + ln(1 − u(1 − Q(b)/Q(a))) (from a) or
/// ln Q(a) + ln(Q(b)/Q(a) + u(1 − Q(b)/Q(a))) (from b): exact to rounding however
/// far in the tail (Q(40) ≈ 4e−350 underflows double precision, which made the plain
/// CDF-difference form return the bound or NaN).
fn truncated_upper_quantile(a: f64, b: f64, u: f64, from_top: bool) -> f64 {
    let (la, lb) = (ln_upper_tail(a), ln_upper_tail(b));
    let d = lb - la;
    let target = if from_top {
        // ln(e^d + u(1 − e^d)) as a log-sum-exp.
        let (x, y) = (d, u.ln() + (-d.exp_m1()).ln());
        let m = x.max(y);
        la + m + ((x - m).exp() + (y - m).exp()).ln()
    } else {
        // ln(1 − u(1 − e^d)) without cancellation.
        la + (-u * (-d.exp_m1())).ln_1p()
    };
    // Start: the exponential approximation of the tail.
    let mut z = (a - (target - la) / a.max(1.0)).clamp(a, b);
    for _ in 0..100 {
        // f(z) = ln Q(z) − target, f'(z) = −φ(z)/Q(z).
        let lq = ln_upper_tail(z);
        let dlq = -(-0.5 * z * z - 0.5 * (2.0 * std::f64::consts::PI).ln() - lq).exp();
        let step = (lq - target) / dlq;
        let next = (z - step).clamp(a, b);
        if (next - z).abs() <= 1e-16 * z.abs().max(1.0) {
            return next;
        }
        z = next;
    }
    z
}

/// A distribution of the draw d.
#[derive(Debug, Clone)]
pub enum Dist {
    /// Normal with `sigma` (or `three_sigma`) about `mean` (default 0).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        sigma: Option<f64>,
        /// Three standard deviations (instead of `sigma`).
        three_sigma: Option<f64>,
    },
    /// Normal truncated exactly to [lower, upper] (the truncated law, not clamping).
    TruncatedNormal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        sigma: Option<f64>,
        /// Three standard deviations (instead of `sigma`).
        three_sigma: Option<f64>,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// Uniform on [lower, upper].
    Uniform {
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// Triangular on [lower, upper] with its mode.
    Triangular {
        /// Lower bound.
        lower: f64,
        /// Mode.
        mode: f64,
        /// Upper bound.
        upper: f64,
    },
    /// ln d ~ N(ln median, sigma_ln²).
    Lognormal {
        /// Median.
        median: f64,
        /// σ of ln d.
        sigma_ln: f64,
    },
    /// One of `values`, with optional `weights` (default equal).
    Choice {
        /// The values.
        values: Vec<f64>,
        /// Their weights (empty: equal).
        weights: Vec<f64>,
    },
}

/// Why a distribution's parameters are unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DistError {
    /// Both spreads given.
    #[error("give sigma or three_sigma, not both")]
    SigmaTwice,
    /// No spread given.
    #[error("needs sigma or three_sigma")]
    NoSigma,
    /// A parameter that must be positive is not.
    #[error("{what} must be positive, got {value}")]
    NotPositive {
        /// The parameter.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// A parameter that must be finite is not.
    #[error("{what} must be finite, got {value}")]
    NotFinite {
        /// The parameter.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// Bounds in the wrong order.
    #[error("lower bound {lower} must be below upper bound {upper}")]
    Inverted {
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A triangular mode outside its bounds.
    #[error("need lower ≤ mode ≤ upper with lower < upper, got {lower}, {mode}, {upper}")]
    Triangle {
        /// Lower bound.
        lower: f64,
        /// Mode.
        mode: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A choice among nothing.
    #[error("choice needs at least one value")]
    NoChoices,
    /// Weights and values of different counts.
    #[error("{weights} weights for {values} values")]
    WeightCount {
        /// Number of weights.
        weights: usize,
        /// Number of values.
        values: usize,
    },
    /// Negative weights or a zero sum.
    #[error("weights must be non-negative with a positive sum")]
    BadWeights,
    /// A parameter the distribution needs is missing.
    #[error("{dist} needs {field}")]
    Missing {
        /// The distribution.
        dist: String,
        /// The missing parameter.
        field: &'static str,
    },
    /// An absolute normal dispersion without its mean.
    #[error("an absolute normal dispersion needs its mean")]
    NoMean,
}

impl Dist {
    fn sigma(sigma: Option<f64>, three: Option<f64>) -> Result<f64, DistError> {
        let s = match (sigma, three) {
            (Some(s), None) => s,
            (None, Some(t)) => t / 3.0,
            (Some(_), Some(_)) => return Err(DistError::SigmaTwice),
            (None, None) => return Err(DistError::NoSigma),
        };
        if !(s.is_finite() && s > 0.0) {
            return Err(DistError::NotPositive {
                what: "sigma",
                value: s,
            });
        }
        Ok(s)
    }

    /// Checks the parameters; returns the reason when they are unusable.
    pub fn validate(&self) -> Result<(), DistError> {
        let fin = |x: f64, what: &'static str| {
            if x.is_finite() {
                Ok(())
            } else {
                Err(DistError::NotFinite { what, value: x })
            }
        };
        match self {
            Dist::Normal {
                mean,
                sigma,
                three_sigma,
            } => {
                fin(*mean, "mean")?;
                Self::sigma(*sigma, *three_sigma)?;
            }
            Dist::TruncatedNormal {
                mean,
                sigma,
                three_sigma,
                lower,
                upper,
            } => {
                fin(*mean, "mean")?;
                Self::sigma(*sigma, *three_sigma)?;
                fin(*lower, "lower")?;
                fin(*upper, "upper")?;
                if lower >= upper {
                    return Err(DistError::Inverted {
                        lower: *lower,
                        upper: *upper,
                    });
                }
            }
            Dist::Uniform { lower, upper } => {
                fin(*lower, "lower")?;
                fin(*upper, "upper")?;
                if lower >= upper {
                    return Err(DistError::Inverted {
                        lower: *lower,
                        upper: *upper,
                    });
                }
            }
            Dist::Triangular { lower, mode, upper } => {
                fin(*lower, "lower")?;
                fin(*mode, "mode")?;
                fin(*upper, "upper")?;
                if !(lower < upper && lower <= mode && mode <= upper) {
                    return Err(DistError::Triangle {
                        lower: *lower,
                        mode: *mode,
                        upper: *upper,
                    });
                }
            }
            Dist::Lognormal { median, sigma_ln } => {
                if !(median.is_finite() && *median > 0.0) {
                    return Err(DistError::NotPositive {
                        what: "median",
                        value: *median,
                    });
                }
                if !(sigma_ln.is_finite() && *sigma_ln > 0.0) {
                    return Err(DistError::NotPositive {
                        what: "sigma_ln",
                        value: *sigma_ln,
                    });
                }
            }
            Dist::Choice { values, weights } => {
                if values.is_empty() {
                    return Err(DistError::NoChoices);
                }
                for v in values {
                    fin(*v, "value")?;
                }
                if !weights.is_empty() {
                    if weights.len() != values.len() {
                        return Err(DistError::WeightCount {
                            weights: weights.len(),
                            values: values.len(),
                        });
                    }
                    if weights.iter().any(|w| !w.is_finite() || *w < 0.0)
                        || weights.iter().sum::<f64>() <= 0.0
                    {
                        return Err(DistError::BadWeights);
                    }
                }
            }
        }
        Ok(())
    }

    /// Inverse CDF: the draw for u ∈ (0, 1). Parameters must have been validated.
    pub fn quantile(&self, u: f64) -> f64 {
        match self {
            Dist::Normal {
                mean,
                sigma,
                three_sigma,
            } => mean + Self::sigma(*sigma, *three_sigma).unwrap_or(f64::NAN) * norm_quantile(u),
            Dist::TruncatedNormal {
                mean,
                sigma,
                three_sigma,
                lower,
                upper,
            } => {
                let s = Self::sigma(*sigma, *three_sigma).unwrap_or(f64::NAN);
                let (a, b) = ((lower - mean) / s, (upper - mean) / s);
                let z = if a > 0.0 {
                    truncated_upper_quantile(a, b, u, false)
                } else if b < 0.0 {
                    // Mirrored: u counts from the top of [−b, −a] (no 1 − u rounding).
                    -truncated_upper_quantile(-b, -a, u, true)
                } else {
                    let (fa, fb) = (norm_cdf(a), norm_cdf(b));
                    norm_quantile(fa + u * (fb - fa))
                };
                (mean + s * z).clamp(*lower, *upper)
            }
            Dist::Uniform { lower, upper } => lower + u * (upper - lower),
            Dist::Triangular { lower, mode, upper } => {
                let (a, c, b) = (*lower, *mode, *upper);
                let fc = (c - a) / (b - a);
                if u < fc {
                    a + (u * (b - a) * (c - a)).sqrt()
                } else {
                    b - ((1.0 - u) * (b - a) * (b - c)).sqrt()
                }
            }
            Dist::Lognormal { median, sigma_ln } => median * (sigma_ln * norm_quantile(u)).exp(),
            Dist::Choice { values, weights } => {
                let mut acc = 0.0;
                for (v, p) in values.iter().zip(choice_probs(values, weights)) {
                    acc += p;
                    if u < acc {
                        return *v;
                    }
                }
                *values.last().expect("validated non-empty")
            }
        }
    }

    /// CDF of the draw (for tests and diagnostics).
    pub fn cdf(&self, x: f64) -> f64 {
        match self {
            Dist::Normal {
                mean,
                sigma,
                three_sigma,
            } => norm_cdf((x - mean) / Self::sigma(*sigma, *three_sigma).unwrap_or(f64::NAN)),
            Dist::TruncatedNormal {
                mean,
                sigma,
                three_sigma,
                lower,
                upper,
            } => {
                if x <= *lower {
                    return 0.0;
                }
                if x >= *upper {
                    return 1.0;
                }
                let s = Self::sigma(*sigma, *three_sigma).unwrap_or(f64::NAN);
                let (a, b, z) = ((lower - mean) / s, (upper - mean) / s, (x - mean) / s);
                // In log space in either tail, where Φ differences underflow.
                let frac = |a: f64, b: f64, z: f64| {
                    let (la, lb, lz) = (ln_upper_tail(a), ln_upper_tail(b), ln_upper_tail(z));
                    (lz - la).exp_m1() / (lb - la).exp_m1()
                };
                if a > 0.0 {
                    frac(a, b, z)
                } else if b < 0.0 {
                    1.0 - frac(-b, -a, -z)
                } else {
                    let (fa, fb) = (norm_cdf(a), norm_cdf(b));
                    (norm_cdf(z) - fa) / (fb - fa)
                }
            }
            Dist::Uniform { lower, upper } => ((x - lower) / (upper - lower)).clamp(0.0, 1.0),
            Dist::Triangular { lower, mode, upper } => {
                let (a, c, b) = (*lower, *mode, *upper);
                if x <= a {
                    0.0
                } else if x <= c {
                    (x - a).powi(2) / ((b - a) * (c - a))
                } else if x < b {
                    1.0 - (b - x).powi(2) / ((b - a) * (b - c))
                } else {
                    1.0
                }
            }
            Dist::Lognormal { median, sigma_ln } => {
                if x <= 0.0 {
                    0.0
                } else {
                    norm_cdf((x / median).ln() / sigma_ln)
                }
            }
            Dist::Choice { values, weights } => values
                .iter()
                .zip(choice_probs(values, weights))
                .filter(|(v, _)| **v <= x)
                .map(|(_, p)| p)
                .sum(),
        }
    }
}

/// Probabilities of a discrete choice: the weights normalized (equal when none).
fn choice_probs(values: &[f64], weights: &[f64]) -> Vec<f64> {
    if weights.is_empty() {
        vec![1.0 / values.len() as f64; values.len()]
    } else {
        let total: f64 = weights.iter().sum();
        weights.iter().map(|w| w / total).collect()
    }
}
