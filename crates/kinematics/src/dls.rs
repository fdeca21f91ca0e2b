//! Singularity measures of a Jacobian and the damped least-squares (DLS)
//! solution of `J qdot = v`, both on 6 x 6 stack matrices.
//!
//! With `k = min(6, n)` the Jacobian has `k` singular values
//! `sigma_1 >= .. >= sigma_k`. They come from the eigenvalues of the smaller
//! Gram matrix (`J J^T`, 6 x 6, for `n >= 6`; `J^T J`, padded to 6 x 6, for
//! `n < 6`). Squaring costs accuracy only below `sqrt(eps) sigma_1 ~ 1e-8
//! sigma_1`, far under any sensible damping threshold (hence the lower bound
//! on [`Damping::new`]'s threshold).

use crate::error::KinematicsError;
use nalgebra::{Cholesky, Matrix6, Matrix6xX, Vector6};

/// The smallest singular value the damping schedule may switch at: the Gram
/// matrix resolves singular values to about `1e-8 sigma_1`, so a threshold
/// below `1e-6` would be decided by round-off.
pub const MIN_SIGMA_THRESHOLD: f64 = 1e-6;

/// How close a Jacobian is to a singularity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularityMeasures {
    /// The smallest of the `min(6, n)` singular values; 0 at a singularity.
    pub sigma_min: f64,
    /// Yoshikawa's manipulability, the product of the `min(6, n)` singular
    /// values: `sqrt(det(J J^T))` for `n >= 6`, `sqrt(det(J^T J))` for `n < 6`
    /// (where `det(J J^T)` is identically 0).
    pub manipulability: f64,
}

/// The damping schedule of the DLS solver (the classical form of Nakamura &
/// Hanafusa 1986, Chiaverini 1997), from the smallest singular value:
///
/// ```text
/// lambda^2 = 0                                        if sigma_min >= eps
/// lambda^2 = (1 - (sigma_min / eps)^2) lambda_max^2   if sigma_min <  eps
/// ```
///
/// `lambda` is exactly 0 from the threshold `eps` up (the solution is then the
/// exact least-squares one), grows smoothly below it (`lambda^2` is linear in
/// `sigma_min^2`) and reaches `lambda_max` at the singularity. At `eps` it is
/// continuous, with a corner in `lambda^2`, so the commanded `qdot` is
/// continuous as the arm crosses the threshold.
///
/// **Bound.** The DLS solution is `qdot = sum_i sigma_i / (sigma_i^2 +
/// lambda^2) (u_i . v) v_i`, so `|qdot| <= |v| max_i f(sigma_i)` with
/// `f(s) = s / (s^2 + lambda^2)`. `f` rises to `1 / (2 lambda)` at `s = lambda`
/// and falls after, and every `sigma_i >= sigma_min`, hence
/// `|qdot| <= |v| B(sigma_min)` with
/// `B = sigma_min / (sigma_min^2 + lambda^2)` if `sigma_min >= lambda`, else
/// `1 / (2 lambda)` ([`Damping::gain_bound`]). Over all `sigma_min`, with
/// `r = lambda_max / eps`: `sup B = 1 / eps` when `r >= 1/sqrt(2)`, else
/// `1 / (2 lambda_max sqrt(1 - r^2))` ([`Damping::worst_case_gain`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damping {
    sigma_threshold: f64,
    lambda_max: f64,
}

impl Damping {
    /// A schedule switching on below `sigma_threshold` (`eps`, in the mixed
    /// units of the Jacobian's singular values, `>=` [`MIN_SIGMA_THRESHOLD`])
    /// and reaching `lambda_max > 0` at a singularity.
    pub fn new(sigma_threshold: f64, lambda_max: f64) -> Result<Damping, KinematicsError> {
        if !(sigma_threshold.is_finite() && sigma_threshold >= MIN_SIGMA_THRESHOLD) {
            return Err(KinematicsError::BadParameter {
                parameter: "damping sigma_threshold",
                value: sigma_threshold,
                expected: "finite and >= 1e-6",
            });
        }
        if !(lambda_max.is_finite() && lambda_max > 0.0) {
            return Err(KinematicsError::BadParameter {
                parameter: "damping lambda_max",
                value: lambda_max,
                expected: "finite and > 0",
            });
        }
        Ok(Damping {
            sigma_threshold,
            lambda_max,
        })
    }

    /// `eps`: damping is exactly zero while `sigma_min >= eps`.
    pub fn sigma_threshold(&self) -> f64 {
        self.sigma_threshold
    }

    /// The damping at a singularity.
    pub fn lambda_max(&self) -> f64 {
        self.lambda_max
    }

    /// The same threshold with `lambda_max` times `factor` in `(0, 1]`.
    pub(crate) fn with_lambda_max_scaled(&self, factor: f64) -> Damping {
        debug_assert!(factor > 0.0 && factor <= 1.0);
        Damping {
            lambda_max: self.lambda_max * factor,
            ..*self
        }
    }

    /// The damping `lambda` for a smallest singular value `sigma_min >= 0`.
    pub fn lambda(&self, sigma_min: f64) -> f64 {
        if sigma_min >= self.sigma_threshold {
            0.0
        } else {
            let ratio = sigma_min / self.sigma_threshold;
            self.lambda_max * (1.0 - ratio * ratio).sqrt()
        }
    }

    /// `B(sigma_min)`: the DLS solution at this `sigma_min` obeys
    /// `|qdot| <= B |v|` (derivation in the type's documentation).
    pub fn gain_bound(&self, sigma_min: f64) -> f64 {
        let lambda = self.lambda(sigma_min);
        if sigma_min >= lambda {
            sigma_min / (sigma_min * sigma_min + lambda * lambda)
        } else {
            0.5 / lambda
        }
    }

    /// `sup B` over every `sigma_min`: the largest `|qdot| / |v|` the solver
    /// can return anywhere, singularities included.
    pub fn worst_case_gain(&self) -> f64 {
        let r = self.lambda_max / self.sigma_threshold;
        if r * r >= 0.5 {
            1.0 / self.sigma_threshold
        } else {
            0.5 / (self.lambda_max * (1.0 - r * r).sqrt())
        }
    }
}

impl Default for Damping {
    /// `eps = lambda_max = 0.02`. On the UR5-class arm, whose `sigma_min` has a
    /// median of 0.074 over uniformly random configurations (the smallest
    /// singular value is a linear one, in m/rad), damping acts in about 20% of
    /// them: within about 0.06 rad of the wrist singularity (`q5 = 0`) and 0.12
    /// rad of the elbow one (`q3 = 0`). Everywhere `|qdot| <= 50 |v|`
    /// ([`Damping::worst_case_gain`]); the velocity limits scale it further.
    fn default() -> Damping {
        Damping {
            sigma_threshold: 0.02,
            lambda_max: 0.02,
        }
    }
}

/// What a DLS solve used and saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DlsReport {
    /// The damping `lambda` applied (0 away from singularities).
    pub lambda: f64,
    /// Singularity proximity of the Jacobian.
    pub measures: SingularityMeasures,
}

/// The Gram matrix of `jacobian` on the stack: `J J^T` for `n >= 6`; for
/// `n < 6`, `J^T J` in the top-left block and `pad` on the remaining diagonal,
/// `pad` above every eigenvalue of `J^T J` so the `n` smallest eigenvalues of
/// the padded matrix are those of `J^T J`.
fn gram(jacobian: &Matrix6xX<f64>) -> Matrix6<f64> {
    let n = jacobian.ncols();
    let mut gram = Matrix6::zeros();
    if n >= 6 {
        for column in jacobian.column_iter() {
            let column: Vector6<f64> = column.into_owned();
            gram += column * column.transpose();
        }
    } else {
        for a in 0..n {
            for b in 0..=a {
                let dot = jacobian.column(a).dot(&jacobian.column(b));
                gram[(a, b)] = dot;
                gram[(b, a)] = dot;
            }
        }
        // The trace bounds every eigenvalue of a positive semi-definite matrix.
        let pad = gram.trace() + 1.0;
        for k in n..6 {
            gram[(k, k)] = pad;
        }
    }
    gram
}

fn measures_of_gram(gram: &Matrix6<f64>, n: usize) -> SingularityMeasures {
    let k = n.min(6);
    if k == 0 {
        return SingularityMeasures {
            sigma_min: 0.0,
            manipulability: 0.0,
        };
    }
    let mut eigenvalues: [f64; 6] = gram.symmetric_eigenvalues().into();
    eigenvalues.sort_unstable_by(f64::total_cmp);
    // Round-off can leave an eigenvalue of a singular Gram matrix at -1e-17.
    let product: f64 = eigenvalues[..k].iter().map(|e| e.max(0.0)).product();
    SingularityMeasures {
        sigma_min: eigenvalues[0].max(0.0).sqrt(),
        manipulability: product.sqrt(),
    }
}

fn check_finite_jacobian(jacobian: &Matrix6xX<f64>) -> Result<(), KinematicsError> {
    if jacobian.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(KinematicsError::NonFinite { what: "Jacobian" })
    }
}

/// `sigma_min` and manipulability of a 6 x n Jacobian.
pub fn singularity_measures(
    jacobian: &Matrix6xX<f64>,
) -> Result<SingularityMeasures, KinematicsError> {
    check_finite_jacobian(jacobian)?;
    Ok(measures_of_gram(&gram(jacobian), jacobian.ncols()))
}

/// The damped least-squares solution of `J qdot = v`, written to `qdot`:
/// `qdot = J^T (J J^T + lambda^2 I)^-1 v` (the identical
/// `(J^T J + lambda^2 I)^-1 J^T v` for `n < 6`), `lambda` from `damping` at
/// the Jacobian's `sigma_min`. No limits are applied here; `|qdot|` obeys
/// [`Damping::gain_bound`]. Allocates nothing.
pub fn damped_least_squares(
    jacobian: &Matrix6xX<f64>,
    twist: &Vector6<f64>,
    damping: &Damping,
    qdot: &mut [f64],
) -> Result<DlsReport, KinematicsError> {
    let n = jacobian.ncols();
    if qdot.len() != n {
        return Err(KinematicsError::WrongJointCount {
            expected: n,
            got: qdot.len(),
        });
    }
    check_twist(twist)?;
    check_finite_jacobian(jacobian)?;
    let mut system = gram(jacobian);
    let measures = measures_of_gram(&system, n);
    let lambda = damping.lambda(measures.sigma_min);
    let k = n.min(6);
    for i in 0..k {
        system[(i, i)] += lambda * lambda;
    }
    // Positive definite by construction (lambda > 0 below the threshold,
    // sigma_min >= eps >= 1e-6 above it); a failure means overflowing entries.
    let cholesky = Cholesky::new(system).ok_or(KinematicsError::NonFinite {
        what: "DLS system (Jacobian entries too large)",
    })?;
    if n >= 6 {
        let y = cholesky.solve(twist);
        for (out, column) in qdot.iter_mut().zip(jacobian.column_iter()) {
            *out = column.dot(&y);
        }
    } else {
        let mut rhs = Vector6::zeros();
        for (i, column) in jacobian.column_iter().enumerate() {
            rhs[i] = column.dot(twist);
        }
        let x = cholesky.solve(&rhs);
        qdot.copy_from_slice(&x.as_slice()[..n]);
    }
    Ok(DlsReport { lambda, measures })
}

/// Names of the twist components, in order.
const TWIST_COMPONENTS: [&str; 6] = ["vx", "vy", "vz", "wx", "wy", "wz"];

pub(crate) fn check_twist(twist: &Vector6<f64>) -> Result<(), KinematicsError> {
    match twist.iter().position(|c| !c.is_finite()) {
        Some(i) => Err(KinematicsError::NonFiniteTwist {
            component: TWIST_COMPONENTS[i],
            value: twist[i],
        }),
        None => Ok(()),
    }
}
