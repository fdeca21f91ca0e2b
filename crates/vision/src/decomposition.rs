//! The Euclidean homography `H = A^-1 G A` (eq. 12), its normalization, its
//! decomposition `H = R + x_h n*^T` (eq. 13), physical validity, the depth
//! ratios `alpha_i` (eqs. 10-11) and the choice among the solutions.
//!
//! Decomposition method (closed form, Faugeras-style, on the eigenvectors of
//! `H^T H`): with `H` scaled so its middle singular value is 1,
//! `S = H^T H - I = y n^T + n y^T + |y|^2 n n^T` with `y = R^T x_h`. `S` has
//! eigenvalues `l+ >= 0 = l0 >= l-` (eigenvectors `v+`, `v0`, `v-`), and the two
//! normals are `n = (sqrt(l+) v+ +- sqrt(-l-) v-) / sqrt(l+ - l-)`. For each,
//! `y` follows from `S n = y + (n.y + |y|^2) n`, and `R = H (I + y n^T)^-1 =
//! H (I - y n^T / (1 + n.y))` (Sherman-Morrison; `1 + n.y = det H > 0` when both
//! cameras are on the same side of the plane). Each gives the pair
//! `(R, x_h, n)` and `(R, -x_h, -n)`: four candidates, at most two valid.
//! A symmetric eigensolver is backward stable, so unlike the analytic formulas
//! built on square roots of 2x2 minors, accuracy does not drop when the normal
//! or the translation has a (near) zero component.

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use servo_geometry::vector_angle;

use crate::{Intrinsics, PlanarMotion, VisionError};

/// Below this value of `l+ - l-` (relative to `|H|^2 = O(1)`) `H` is a rotation to
/// round-off: `x_h = 0` and the normal is unobservable.
const PURE_ROTATION: f64 = 64.0 * f64::EPSILON;

/// `H = A^-1 G A` (eq. 12), any scale.
pub fn euclidean_homography(g: &Matrix3<f64>, intrinsics: &Intrinsics) -> Matrix3<f64> {
    intrinsics.inverse_matrix() * g * intrinsics.matrix()
}

/// `G = A H A^-1`, the inverse of [`euclidean_homography`].
pub fn projective_homography(h: &Matrix3<f64>, intrinsics: &Intrinsics) -> Matrix3<f64> {
    intrinsics.matrix() * h * intrinsics.inverse_matrix()
}

/// One candidate of eq. (13).
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// `R` (proper rotation, F* to F).
    pub rotation: Rotation3<f64>,
    /// `x_h = x_f / d*`.
    pub x_h: Vector3<f64>,
    /// `n*` in F*, or `None` when `H` is a pure rotation (`x_h = 0`: `H` carries no normal).
    pub normal: Option<Unit<Vector3<f64>>>,
    /// All points in front of both cameras: `n*^T m_i* > 0`, `(R n*)^T m_i > 0`,
    /// `(H m_i*)_3 > 0` and `1 + n*^T R^T x_h > 0` (same side of the plane).
    pub valid: bool,
}

impl Candidate {
    /// The motion with this candidate's normal, or `normal_if_unobservable` for a pure rotation.
    pub fn motion(&self, normal_if_unobservable: &Unit<Vector3<f64>>) -> PlanarMotion {
        PlanarMotion {
            rotation: self.rotation,
            x_h: self.x_h,
            normal: self.normal.unwrap_or(*normal_if_unobservable),
        }
    }
}

/// All solutions of eq. (13) for one normalized Euclidean homography.
#[derive(Debug, Clone, PartialEq)]
pub struct Decomposition {
    /// `H` scaled by its middle singular value and signed so that `sum_i (H m_i*)_3 > 0`.
    pub homography: Matrix3<f64>,
    /// Four candidates, or one when `H` is a pure rotation.
    pub candidates: Vec<Candidate>,
}

impl Decomposition {
    /// Indices of the physically valid candidates.
    pub fn valid(&self) -> Vec<usize> {
        (0..self.candidates.len())
            .filter(|&k| self.candidates[k].valid)
            .collect()
    }

    /// `alpha_i = 1 / (H m_i*)_3` (eqs. 10-11) for the normalized `H`.
    pub fn alpha(&self, desired: &[Vector3<f64>]) -> Vec<f64> {
        depth_ratios(&self.homography, desired)
    }
}

/// `alpha_i = z_i* / z_i = 1 / (H m_i*)_3` (eqs. 10-11) for `H` normalized
/// (middle singular value 1, points in front).
pub fn depth_ratios(h: &Matrix3<f64>, desired: &[Vector3<f64>]) -> Vec<f64> {
    desired.iter().map(|m| 1.0 / (h.row(2) * m)[0]).collect()
}

/// Decomposes a Euclidean homography (any scale and sign) into all solutions of
/// `H = R + x_h n*^T` (eq. 13) and marks the physically valid ones using the
/// normalized points `m_i*` (desired) and `m_i` (current), third component 1.
///
/// # Example
///
/// From the pixels of a synthetic scene to `G` (eq. 9), `H = A^-1 G A`
/// (eq. 12), and its decomposition: one valid candidate is the true motion.
///
/// ```
/// use rand::SeedableRng;
/// use rand_chacha::ChaCha8Rng;
/// use servo_vision::synthetic::{random_scene, SceneConfig};
/// use servo_vision::{decompose, estimate_homography, euclidean_homography, Method};
///
/// let mut rng = ChaCha8Rng::seed_from_u64(7);
/// let scene = random_scene(&mut rng, &SceneConfig::default());
/// let g = estimate_homography(&scene.desired_px, &scene.current_px, Method::Exact4)?.matrix;
/// let h = euclidean_homography(&g, &scene.intrinsics);
/// let (desired, current) = (scene.desired_normalized(), scene.current_normalized());
///
/// let decomposition = decompose(&h, &desired, &current)?;
/// let valid = decomposition.valid();
/// assert!(!valid.is_empty() && valid.len() <= 2);
/// let truth = scene.motion();
/// let is_truth = |c: &servo_vision::Candidate| {
///     (c.rotation.matrix() - truth.rotation.matrix()).norm() < 1e-9
///         && (c.x_h - truth.x_h).norm() < 1e-9
///         && c.normal.is_some_and(|n| (n.into_inner() - truth.normal.into_inner()).norm() < 1e-9)
/// };
/// assert!(valid.iter().any(|&k| is_truth(&decomposition.candidates[k])));
/// for (alpha, exact) in decomposition.alpha(&desired).iter().zip(scene.alpha()) {
///     assert!((alpha - exact).abs() < 1e-9 * exact); // alpha_i = z_i* / z_i (eq. 10)
/// }
/// # Ok::<(), servo_vision::VisionError>(())
/// ```
pub fn decompose(
    h: &Matrix3<f64>,
    desired: &[Vector3<f64>],
    current: &[Vector3<f64>],
) -> Result<Decomposition, VisionError> {
    if desired.len() != current.len() {
        return Err(VisionError::CountMismatch {
            desired: desired.len(),
            current: current.len(),
        });
    }
    if !h.iter().all(|v| v.is_finite()) {
        return Err(VisionError::InvalidParameter {
            name: "homography entry",
            value: f64::NAN,
            requirement: "every entry of H must be finite",
        });
    }
    let (eigenvalues, eigenvectors) = symmetric_eigen3(&(h.transpose() * h));
    // Sort the eigenpairs: mu_1 >= mu_2 >= mu_3 (the squared singular values).
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigenvalues[b].total_cmp(&eigenvalues[a]));
    let mu = order.map(|k| eigenvalues[k]);
    if !(mu[1] > 0.0) {
        return Err(VisionError::IllConditioned {
            rcond: 0.0,
            threshold: 0.0,
        });
    }
    let v_plus = eigenvectors.column(order[0]).into_owned();
    let v_minus = eigenvectors.column(order[2]).into_owned();
    let mut homography = h / mu[1].sqrt();
    let third: f64 = desired.iter().map(|m| (homography.row(2) * m)[0]).sum();
    if third < 0.0 {
        homography = -homography;
    }
    let l_plus = (mu[0] / mu[1] - 1.0).max(0.0);
    let l_minus = (mu[2] / mu[1] - 1.0).min(0.0);
    let in_front_of_current = desired.iter().all(|m| (homography.row(2) * m)[0] > 0.0);

    if l_plus - l_minus <= PURE_ROTATION {
        let rotation = nearest_rotation(&homography);
        return Ok(Decomposition {
            homography,
            candidates: vec![Candidate {
                rotation,
                x_h: Vector3::zeros(),
                normal: None,
                valid: in_front_of_current,
            }],
        });
    }

    let s = homography.transpose() * homography - Matrix3::identity();
    let determinant = homography.determinant();
    let gap = (l_plus - l_minus).sqrt();
    let mut candidates = Vec::with_capacity(4);
    for sign in [1.0, -1.0] {
        let n = (v_plus * l_plus.sqrt() + v_minus * (sign * (-l_minus).sqrt())) / gap;
        let n = n.normalize();
        let sn = s * n;
        let c = n.dot(&sn);
        let y_perp = sn - n * c;
        let b2 = y_perp.norm_squared();
        // a = n.y solves a^2 + 2a + (b^2 - c) = 0, and 1 + a = det H picks the root
        // (the positive one, written without cancellation, when both cameras are
        // on the same side of the plane; the other one makes R proper otherwise).
        let root = (1.0 + c - b2).max(0.0).sqrt();
        let a = if determinant > 0.0 {
            (c - b2) / (1.0 + root)
        } else {
            -1.0 - root
        };
        let y = y_perp + n * a;
        let r = homography * (Matrix3::identity() - y * n.transpose() / (1.0 + a));
        let rotation = Rotation3::from_matrix_unchecked(r);
        let x_h = rotation * y;
        for flip in [1.0, -1.0] {
            let normal = n * flip;
            let x = x_h * flip;
            let rn = rotation * normal;
            let valid = in_front_of_current
                && 1.0 + normal.dot(&(rotation.transpose() * x)) > 0.0
                && desired.iter().all(|m| normal.dot(m) > 0.0)
                && current.iter().all(|m| rn.dot(m) > 0.0);
            candidates.push(Candidate {
                rotation,
                x_h: x,
                normal: Some(Unit::new_unchecked(normal)),
                valid,
            });
        }
    }
    Ok(Decomposition {
        homography,
        candidates,
    })
}

/// Eigenvalues and eigenvectors (columns) of a symmetric 3x3 matrix by cyclic
/// Jacobi rotations (Rutishauser's stable form): backward stable like the QR
/// algorithm, and several times faster than a general solver at this size.
fn symmetric_eigen3(m: &Matrix3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
    let mut a = *m;
    let mut v = Matrix3::identity();
    let scale = m.norm();
    for _ in 0..16 {
        let off = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
        if !(off > (f64::EPSILON * 1e-3 * scale).powi(2)) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            let apq = a[(p, q)];
            if apq == 0.0 {
                continue;
            }
            let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // a <- J^T a J with J the rotation in the (p, q) plane.
            for k in 0..3 {
                let (akp, akq) = (a[(k, p)], a[(k, q)]);
                a[(k, p)] = c * akp - s * akq;
                a[(k, q)] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[(p, k)], a[(q, k)]);
                a[(p, k)] = c * apk - s * aqk;
                a[(q, k)] = s * apk + c * aqk;
            }
            for k in 0..3 {
                let (vkp, vkq) = (v[(k, p)], v[(k, q)]);
                v[(k, p)] = c * vkp - s * vkq;
                v[(k, q)] = s * vkp + c * vkq;
            }
        }
    }
    (Vector3::new(a[(0, 0)], a[(1, 1)], a[(2, 2)]), v)
}

/// The rotation closest to `m` in Frobenius norm (polar factor by SVD).
fn nearest_rotation(m: &Matrix3<f64>) -> Rotation3<f64> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Matrix3::identity();
    d[(2, 2)] = (u * v_t).determinant().signum();
    Rotation3::from_matrix_unchecked(u * d * v_t)
}

/// The outcome of choosing among the candidates.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Index into [`Decomposition::candidates`].
    pub index: usize,
    /// The chosen motion (a pure rotation takes the prior as its normal).
    pub motion: PlanarMotion,
}

/// Chooses the valid candidate whose normal lies within `cone` (rad) of `prior`
/// (DESIGN.md, selection policy): two inside is [`VisionError::Ambiguous`],
/// none is [`VisionError::NoSolutionInCone`] (or [`VisionError::NoValidSolution`]
/// when no candidate is valid at all). A pure rotation is accepted with the
/// prior as its (unobservable) normal.
pub fn select_by_prior(
    decomposition: &Decomposition,
    prior: &Unit<Vector3<f64>>,
    cone: f64,
) -> Result<Selection, VisionError> {
    let valid = decomposition.valid();
    if valid.is_empty() {
        return Err(VisionError::NoValidSolution {
            candidates: decomposition.candidates.len(),
        });
    }
    let angle = |k: usize| {
        decomposition.candidates[k]
            .normal
            .map_or(0.0, |n| vector_angle(&n, prior))
    };
    let inside: Vec<usize> = valid
        .iter()
        .copied()
        .filter(|&k| angle(k) <= cone)
        .collect();
    match inside.as_slice() {
        [index] => Ok(Selection {
            index: *index,
            motion: decomposition.candidates[*index].motion(prior),
        }),
        [first, second, ..] => Err(VisionError::Ambiguous {
            angles_deg: [angle(*first).to_degrees(), angle(*second).to_degrees()],
            cone_deg: cone.to_degrees(),
        }),
        [] => Err(VisionError::NoSolutionInCone {
            closest_deg: valid
                .iter()
                .map(|&k| angle(k))
                .fold(f64::INFINITY, f64::min)
                .to_degrees(),
            cone_deg: cone.to_degrees(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_eigen_decomposes_symmetric_matrices() {
        let cases = [
            Matrix3::new(2.0, 0.3, -0.1, 0.3, 1.0, 0.2, -0.1, 0.2, 0.5),
            Matrix3::identity(),
            Matrix3::new(1.0, 1e-9, 0.0, 1e-9, 1.0, 0.0, 0.0, 0.0, 3.0),
            Matrix3::new(4.0, 2.0, 2.0, 2.0, 4.0, 2.0, 2.0, 2.0, 4.0),
        ];
        for m in cases {
            let (values, vectors) = symmetric_eigen3(&m);
            // Orthonormal vectors and M V = V diag(values), to round-off of |M| ~ 10.
            assert!((vectors.transpose() * vectors - Matrix3::identity()).norm() < 1e-14);
            assert!(
                (m * vectors - vectors * Matrix3::from_diagonal(&values)).norm() < 1e-14 * 10.0
            );
        }
    }
}
