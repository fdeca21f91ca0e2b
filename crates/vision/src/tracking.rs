//! Solution tracking over a sequence of frames (DESIGN.md, selection policy):
//! the first frame is decomposed freely and chosen by a normal prior with a
//! cone; afterwards `n*` is held fixed and `(R, x_h)` (6 parameters) is
//! estimated by minimising the reprojection error, which stays well defined at
//! `H ~ I` where a free decomposition under noise often has no valid candidate.

use nalgebra::{
    Matrix2, Matrix2x3, Matrix3, Matrix6, Rotation3, SMatrix, SVector, Unit, Vector2, Vector3,
};
use servo_geometry::{log_rotation, skew};

use crate::decomposition::{decompose, euclidean_homography, select_by_prior};
use crate::homography::{estimate_homography, validate_correspondences, Method};
use crate::optimize::{levenberg_marquardt, LeastSquares};
use crate::{image_plane, Intrinsics, PlanarMotion, View, VisionError};

/// Iteration cap of the fixed-normal fit; from the previous frame it needs 1-4.
const MAX_FIT_ITERATIONS: usize = 50;

/// One frame's estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameEstimate {
    /// `R`, `x_h` and the (fixed after the first frame) `n*`.
    pub motion: PlanarMotion,
    /// `alpha_i = 1 / (H m_i*)_3` with `H = R + x_h n*^T`, one per point (eqs. 10-11).
    pub alpha: Vec<f64>,
    /// `u theta = log(R)` (eqs. 17-19, 25-26), robust at 0 and pi.
    pub theta_u: Vector3<f64>,
    /// RMS reprojection distance `|pi(H m_i*) - m_i|` in normalized units.
    pub reprojection_rms: f64,
    /// The same in pixels, when the tracker knows the intrinsics.
    pub reprojection_rms_px: Option<f64>,
    /// `true` for the frame that established `n*` (free decomposition and prior selection).
    pub initial: bool,
    /// Levenberg-Marquardt iterations spent on this frame.
    pub iterations: usize,
}

/// Tracks `(R, x_h, n*)` over a sequence of frames with the same desired image.
#[derive(Debug, Clone, PartialEq)]
pub struct HomographyTracker {
    prior: Unit<Vector3<f64>>,
    cone: f64,
    intrinsics: Option<Intrinsics>,
    state: Option<PlanarMotion>,
}

impl HomographyTracker {
    /// A tracker whose first frame picks the candidate with its normal within
    /// `cone` (rad, in `(0, pi)`) of `prior` (the plane normal expected in F*).
    pub fn new(prior: Unit<Vector3<f64>>, cone: f64) -> Result<Self, VisionError> {
        if !prior.iter().all(|c| c.is_finite()) {
            return Err(VisionError::InvalidParameter {
                name: "normal prior",
                value: f64::NAN,
                requirement: "the normal prior must be a finite unit vector",
            });
        }
        if !(cone > 0.0 && cone < std::f64::consts::PI) {
            return Err(VisionError::InvalidParameter {
                name: "prior cone (rad)",
                value: cone,
                requirement: "the cone half-angle must lie in (0, pi)",
            });
        }
        Ok(Self {
            prior,
            cone,
            intrinsics: None,
            state: None,
        })
    }

    /// Minimise reprojection errors in pixels (exactly: on `z = 1` pixels are an
    /// affine image of normalized coordinates) and report them in px too.
    pub fn with_intrinsics(mut self, intrinsics: Intrinsics) -> Self {
        self.intrinsics = Some(intrinsics);
        self
    }

    /// The established plane normal `n*`, once a first frame succeeded.
    pub fn normal(&self) -> Option<Unit<Vector3<f64>>> {
        self.state.as_ref().map(|s| s.normal)
    }

    /// The last estimate of `(R, x_h, n*)`.
    pub fn motion(&self) -> Option<&PlanarMotion> {
        self.state.as_ref()
    }

    /// Forgets `n*` and the last motion: the next frame is a first frame again.
    pub fn reset(&mut self) {
        self.state = None;
    }

    /// Processes one frame: normalized points `m_i*` (desired) and `m_i`
    /// (current), third component 1 (any positive third component is divided
    /// out), in corresponding order.
    ///
    /// A failed first frame (ambiguous, no solution in the cone, degenerate
    /// points) leaves the tracker unestablished; a failed later frame keeps the
    /// last good state.
    pub fn update(
        &mut self,
        desired: &[Vector3<f64>],
        current: &[Vector3<f64>],
    ) -> Result<FrameEstimate, VisionError> {
        let desired_2d = image_plane(View::Desired, desired)?;
        let current_2d = image_plane(View::Current, current)?;
        validate_correspondences(&desired_2d, &current_2d)?;
        let desired_m: Vec<Vector3<f64>> = desired_2d
            .iter()
            .map(|p| Vector3::new(p.x, p.y, 1.0))
            .collect();
        let metric = self
            .intrinsics
            .map_or_else(Matrix2::identity, |a| a.pixel_metric());
        let (motion, iterations, initial) = match &self.state {
            None => {
                let (h, iterations) = match &self.intrinsics {
                    Some(a) => {
                        let to_px =
                            |m: &Vector2<f64>| a.normalized_to_pixel(&Vector3::new(m.x, m.y, 1.0));
                        let src: Vec<_> = desired_2d.iter().map(to_px).collect();
                        let dst: Vec<_> = current_2d.iter().map(to_px).collect();
                        let g = estimate_homography(&src, &dst, Method::Refined)?;
                        (euclidean_homography(&g.matrix, a), g.iterations)
                    }
                    None => {
                        let h = estimate_homography(&desired_2d, &current_2d, Method::Refined)?;
                        (h.matrix, h.iterations)
                    }
                };
                let current_m: Vec<Vector3<f64>> = current_2d
                    .iter()
                    .map(|p| Vector3::new(p.x, p.y, 1.0))
                    .collect();
                let decomposition = decompose(&h, &desired_m, &current_m)?;
                let selection = select_by_prior(&decomposition, &self.prior, self.cone)?;
                (selection.motion, iterations, true)
            }
            Some(last) => {
                let fit = fit_fixed_normal(
                    &desired_2d,
                    &current_2d,
                    &last.normal,
                    &last.rotation,
                    &last.x_h,
                    &metric,
                );
                let motion = PlanarMotion {
                    rotation: fit.rotation,
                    x_h: fit.x_h,
                    normal: last.normal,
                };
                (motion, fit.iterations, false)
            }
        };
        let h = motion.homography();
        for (index, m) in desired_m.iter().enumerate() {
            let value = (h.row(2) * m)[0];
            if !(value > 0.0) {
                return Err(VisionError::PointBehindCurrent { index, value });
            }
        }
        let alpha = crate::decomposition::depth_ratios(&h, &desired_m);
        let (mut square, mut square_px) = (0.0, 0.0);
        for (m_star, m) in desired_m.iter().zip(&current_2d) {
            let q = h * m_star;
            let r = Vector2::new(q.x / q.z - m.x, q.y / q.z - m.y);
            square += r.norm_squared();
            square_px += (metric * r).norm_squared();
        }
        let count = desired.len() as f64;
        let estimate = FrameEstimate {
            theta_u: log_rotation(&motion.rotation),
            alpha,
            reprojection_rms: (square / count).sqrt(),
            reprojection_rms_px: self.intrinsics.map(|_| (square_px / count).sqrt()),
            initial,
            iterations,
            motion: motion.clone(),
        };
        self.state = Some(motion);
        Ok(estimate)
    }
}

/// The result of [`fit_fixed_normal`].
#[derive(Debug, Clone, PartialEq)]
pub struct FixedNormalFit {
    pub rotation: Rotation3<f64>,
    pub x_h: Vector3<f64>,
    /// `sum_i |L (pi(H m_i*) - m_i)|^2` before and after.
    pub initial_cost: f64,
    pub cost: f64,
    pub iterations: usize,
}

/// `(R, x_h)` with `n*` held fixed (6 parameters, update `R <- exp(w) R`,
/// `x_h <- x_h + dx`) minimising `sum_i |L (pi((R + x_h n*^T) m_i*) - m_i)|^2`,
/// with `L` the metric of the residuals (identity: normalized units;
/// [`Intrinsics::pixel_metric`]: pixels). Points are image-plane coordinates
/// `(x/z, y/z)`. Never increases the cost.
pub fn fit_fixed_normal(
    desired: &[Vector2<f64>],
    current: &[Vector2<f64>],
    normal: &Unit<Vector3<f64>>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
) -> FixedNormalFit {
    let problem = FixedNormal {
        desired,
        current,
        normal: normal.into_inner(),
        metric: *metric,
    };
    let result = levenberg_marquardt(&problem, (*rotation, *x_h), MAX_FIT_ITERATIONS);
    FixedNormalFit {
        rotation: result.state.0,
        x_h: result.state.1,
        initial_cost: result.initial_cost,
        cost: result.cost,
        iterations: result.iterations,
    }
}

/// `J^T J` of the fixed-normal fit at `(rotation, x_h)` (tangent order
/// `[w; dx]`): with residual noise of standard deviation `sigma` (in the units
/// of `metric`) per coordinate, the estimate's covariance is about
/// `sigma^2 (J^T J)^-1`.
pub fn fixed_normal_information(
    desired: &[Vector2<f64>],
    normal: &Unit<Vector3<f64>>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
) -> Matrix6<f64> {
    let mut information = Matrix6::zeros();
    for m in desired {
        let (_, jacobian) = fixed_normal_point(m, &normal.into_inner(), rotation, x_h, metric);
        information += jacobian.transpose() * jacobian;
    }
    information
}

/// The prediction `L pi(H m*)` of one desired point and its Jacobian with respect to `[w; dx]`.
pub(crate) fn fixed_normal_point(
    m_star: &Vector2<f64>,
    normal: &Vector3<f64>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
) -> (Vector2<f64>, SMatrix<f64, 2, 6>) {
    let m = Vector3::new(m_star.x, m_star.y, 1.0);
    let rm = rotation * m;
    let depth = normal.dot(&m);
    let q = rm + x_h * depth;
    let w = 1.0 / q.z;
    let (u, v) = (q.x * w, q.y * w);
    let d_pi = Matrix2x3::new(w, 0.0, -u * w, 0.0, w, -v * w);
    // d q / d w = -[R m*]_x (left perturbation), d q / d dx = (n . m*) I.
    let dq_dw: Matrix3<f64> = -skew(&rm);
    let mut jacobian = SMatrix::<f64, 2, 6>::zeros();
    jacobian
        .fixed_view_mut::<2, 3>(0, 0)
        .copy_from(&(metric * d_pi * dq_dw));
    jacobian
        .fixed_view_mut::<2, 3>(0, 3)
        .copy_from(&(metric * d_pi * depth));
    (metric * Vector2::new(u, v), jacobian)
}

struct FixedNormal<'a> {
    desired: &'a [Vector2<f64>],
    current: &'a [Vector2<f64>],
    normal: Vector3<f64>,
    metric: Matrix2<f64>,
}

impl LeastSquares<6> for FixedNormal<'_> {
    type State = (Rotation3<f64>, Vector3<f64>);

    fn cost(&self, (rotation, x_h): &Self::State) -> f64 {
        let h = rotation.matrix() + x_h * self.normal.transpose();
        let mut cost = 0.0;
        for (s, d) in self.desired.iter().zip(self.current) {
            let q = h * Vector3::new(s.x, s.y, 1.0);
            let r = self.metric * Vector2::new(q.x / q.z - d.x, q.y / q.z - d.y);
            cost += r.norm_squared();
        }
        if cost.is_finite() {
            cost
        } else {
            f64::INFINITY
        }
    }

    fn linearize(&self, (rotation, x_h): &Self::State) -> (f64, Matrix6<f64>, SVector<f64, 6>) {
        let (mut cost, mut jtj, mut jtr) = (0.0, Matrix6::zeros(), SVector::<f64, 6>::zeros());
        for (s, d) in self.desired.iter().zip(self.current) {
            let (predicted, jacobian) =
                fixed_normal_point(s, &self.normal, rotation, x_h, &self.metric);
            let r = predicted - self.metric * d;
            cost += r.norm_squared();
            jtj += jacobian.transpose() * jacobian;
            jtr += jacobian.transpose() * r;
        }
        (cost, jtj, jtr)
    }

    fn retract(&self, (rotation, x_h): &Self::State, delta: &SVector<f64, 6>) -> Self::State {
        let w = Vector3::new(delta[0], delta[1], delta[2]);
        let dx = Vector3::new(delta[3], delta[4], delta[5]);
        (Rotation3::new(w) * rotation, x_h + dx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{random_scene, SceneConfig};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn jacobian_matches_finite_differences_on_the_manifold() {
        let mut rng = ChaCha8Rng::seed_from_u64(80);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(6));
        let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
        let metric = scene.intrinsics.pixel_metric();
        let (rotation, x_h, normal) = (scene.rotation, scene.x_h(), scene.normal.into_inner());
        let step = 1e-7;
        for m in &desired {
            let (_, jacobian) = fixed_normal_point(m, &normal, &rotation, &x_h, &metric);
            for k in 0..6 {
                let mut delta = SVector::<f64, 6>::zeros();
                delta[k] = step;
                let moved = |d: SVector<f64, 6>| {
                    let w = Vector3::new(d[0], d[1], d[2]);
                    let dx = Vector3::new(d[3], d[4], d[5]);
                    fixed_normal_point(
                        m,
                        &normal,
                        &(Rotation3::new(w) * rotation),
                        &(x_h + dx),
                        &metric,
                    )
                    .0
                };
                let fd = (moved(delta) - moved(-delta)) / (2.0 * step);
                // Pixels ~1e3 per unit: truncation ~1e3 * step^2, round-off ~1e3 * 1e-16 / step.
                assert!(
                    (fd - jacobian.column(k)).norm() < 1e-5,
                    "column {k}: {fd} vs {}",
                    jacobian.column(k)
                );
            }
        }
    }

    #[test]
    fn fixed_normal_fit_recovers_the_truth_from_a_perturbed_start() {
        let mut rng = ChaCha8Rng::seed_from_u64(81);
        for _ in 0..200 {
            let scene = random_scene(&mut rng, &SceneConfig::with_points(4));
            let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
            let current = image_plane(View::Current, &scene.current_normalized()).unwrap();
            let start = Rotation3::new(Vector3::new(0.03, -0.02, 0.05)) * scene.rotation;
            let fit = fit_fixed_normal(
                &desired,
                &current,
                &scene.normal,
                &start,
                &(scene.x_h() * 1.05),
                &Matrix2::identity(),
            );
            assert!(fit.cost <= fit.initial_cost);
            // Noise-free with the true normal: the truth to round-off.
            assert!(servo_geometry::rotation_angle_between(&fit.rotation, &scene.rotation) < 1e-10);
            assert!((fit.x_h - scene.x_h()).norm() < 1e-10);
        }
    }
}
