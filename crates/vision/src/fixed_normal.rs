//! The 6-parameter fit of `(R, x_h)` with the plane normal `n*` held fixed
//! (reprojection error of `H = R + x_h n*^T`, eq. 13, through the projection of
//! eqs. 3-4 and 9), its information matrix, the observability of the normal,
//! and the residual gate that makes the fit survive outliers.

use nalgebra::{
    Matrix2, Matrix2x3, Matrix3, Matrix6, Rotation3, SMatrix, SVector, Unit, Vector2, Vector3,
};
use servo_geometry::skew;

use crate::optimize::{levenberg_marquardt, LeastSquares, Stopping};
use crate::VisionError;

/// Iteration cap of [`fit_fixed_normal`]: from the previous frame the fit needs
/// 1-4; weakly observable 4-point scenes converge linearly and need tens (as the
/// homography refinement).
pub const MAX_FIT_ITERATIONS: usize = 100;

/// Fewest inliers the gated fit accepts: 6 parameters need 3 points, and a 4th
/// leaves residual degrees of freedom to judge a gate by.
pub const MIN_INLIERS: usize = 4;

/// The median of `|r|` for a 2D residual with i.i.d. `N(0, sigma^2)` coordinates
/// is `sigma sqrt(2 ln 2)` (Rayleigh distribution): the robust scale is
/// `median |r_i| / RAYLEIGH_MEDIAN`.
const RAYLEIGH_MEDIAN: f64 = 1.177_410_022_515_474_7;

/// The result of [`fit_fixed_normal`].
#[derive(Debug, Clone, PartialEq)]
pub struct FixedNormalFit {
    /// The fitted `R`.
    pub rotation: Rotation3<f64>,
    /// The fitted `x_h`.
    pub x_h: Vector3<f64>,
    /// `sum_i |L (pi(H m_i*) - m_i)|^2` at the start.
    pub initial_cost: f64,
    /// The same at the end.
    pub cost: f64,
    /// Levenberg-Marquardt linearizations spent.
    pub iterations: usize,
    /// A stopping rule ended the fit (not the iteration cap, not a non-finite cost).
    pub converged: bool,
}

/// `(R, x_h)` with `n*` held fixed (6 parameters, update `R <- exp(w) R`,
/// `x_h <- x_h + dx`) minimising `sum_i |L (pi((R + x_h n*^T) m_i*) - m_i)|^2`,
/// with `L` the metric of the residuals (identity: normalized units;
/// [`crate::Intrinsics::pixel_metric`]: pixels). Points are image-plane coordinates
/// `(x/z, y/z)`. Never increases the cost; iterates to round-off (at most
/// [`MAX_FIT_ITERATIONS`] linearizations).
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
        inliers: None,
        normal: normal.into_inner(),
        metric: *metric,
    };
    minimize(
        &problem,
        (*rotation, *x_h),
        Stopping::to_round_off(MAX_FIT_ITERATIONS),
    )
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

/// The standard error (rad, largest axis) of the plane normal that one frame
/// determines, with `(R, x_h)` free: `sigma / sqrt(lambda_min(S))` with `S` the
/// Schur complement of the `(R, x_h)` block in the 8x8 information `J^T J` of
/// `(w, dx, dn)` (`dn` in the tangent plane of `n*`), `sigma` the noise per
/// coordinate in the units of `metric`. The normal enters `H` only through
/// `x_h n*^T` (eq. 13), so this grows like `1 / |x_h|`, and is infinite at
/// `x_h = 0` (pure rotation) or with fewer than 4 points.
pub fn normal_standard_error(
    desired: &[Vector2<f64>],
    normal: &Unit<Vector3<f64>>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
    sigma: f64,
) -> f64 {
    let n = normal.into_inner();
    // An orthonormal basis of the tangent plane of the normal.
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let b1 = n.cross(&helper).normalize();
    let b2 = n.cross(&b1);
    let mut information = SMatrix::<f64, 8, 8>::zeros();
    for m_star in desired {
        let p = Projection::of(m_star, &n, rotation, x_h, metric);
        let mut jacobian = SMatrix::<f64, 2, 8>::zeros();
        jacobian
            .fixed_view_mut::<2, 6>(0, 0)
            .copy_from(&p.jacobian());
        // d q / d dn = x_h (m*^T b_k): the normal only enters through x_h n*^T.
        let m = Vector3::new(m_star.x, m_star.y, 1.0);
        for (column, b) in [(6, b1), (7, b2)] {
            jacobian
                .column_mut(column)
                .copy_from(&(p.metric_d_pi * x_h * m.dot(&b)));
        }
        information += jacobian.transpose() * jacobian;
    }
    let motion_block = information.fixed_view::<6, 6>(0, 0).into_owned();
    let cross = information.fixed_view::<6, 2>(0, 6).into_owned();
    let normal_block = information.fixed_view::<2, 2>(6, 6).into_owned();
    let Some(cholesky) = motion_block.cholesky() else {
        return f64::INFINITY;
    };
    let schur = normal_block - cross.transpose() * cholesky.solve(&cross);
    let smallest = schur.symmetric_eigen().eigenvalues.min();
    if smallest > 0.0 {
        sigma / smallest.sqrt()
    } else {
        f64::INFINITY
    }
}

/// Settings of [`gated_fit`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct GateSettings {
    /// The noise scale (units of the metric): the floor of the robust scale.
    pub noise: f64,
    /// The gate in robust standard deviations.
    pub gate: f64,
    /// Iteration cap per fit.
    pub max_iterations: usize,
}

/// A gated fit: the motion (the mask is in the caller's buffer).
#[derive(Debug, Clone)]
pub(crate) struct GatedFit {
    pub rotation: Rotation3<f64>,
    pub x_h: Vector3<f64>,
    /// Linearizations over all rounds.
    pub iterations: usize,
}

/// The fixed-normal fit with a residual gate: fit the points of `inliers`
/// (all at the start), measure every point's reprojection distance `|L r_i|`,
/// take the robust scale `s = max(noise, median |L r_i| / sqrt(2 ln 2))`, then
/// drop the worst inlier beyond `gate * s` and re-admit every rejected point
/// within it; re-fit and repeat until the mask is stable (at most once per
/// point). One point per round: a gross outlier drags the fit, and the largest
/// residual is the most likely culprit. The fit stops once the Gauss-Newton
/// decrement is below `(0.01 noise)^2`, i.e. the remaining step is 1% of a
/// standard deviation of the estimate (in the metric `J^T J / noise^2`).
///
/// `inliers` and `distances` are caller-owned buffers (no allocation per frame);
/// on return they hold the mask and `|L r_i|` of every point (`distances` holds
/// a reordered copy after them, the median's work space).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gated_fit(
    desired: &[Vector2<f64>],
    current: &[Vector2<f64>],
    normal: &Unit<Vector3<f64>>,
    start: (Rotation3<f64>, Vector3<f64>),
    metric: &Matrix2<f64>,
    settings: &GateSettings,
    inliers: &mut Vec<bool>,
    distances: &mut Vec<f64>,
) -> Result<GatedFit, VisionError> {
    let count = desired.len();
    inliers.clear();
    inliers.resize(count, true);
    let stopping = Stopping {
        max_iterations: settings.max_iterations,
        decrement_tolerance: (0.01 * settings.noise).powi(2),
    };
    let mut state = start;
    let mut iterations = 0;
    for _ in 0..=count {
        let problem = FixedNormal {
            desired,
            current,
            inliers: Some(inliers),
            normal: normal.into_inner(),
            metric: *metric,
        };
        let fit = minimize(&problem, state, stopping);
        iterations += fit.iterations;
        if !fit.converged || !fit.cost.is_finite() {
            return Err(VisionError::FitDidNotConverge {
                iterations: fit.iterations,
                cost: fit.cost,
            });
        }
        state = (fit.rotation, fit.x_h);
        problem.distances(&state, distances);
        distances.extend_from_within(..count);
        let scale = settings
            .noise
            .max(median(&mut distances[count..]) / RAYLEIGH_MEDIAN);
        let gate = settings.gate * scale;
        let worst = (0..count)
            .filter(|&k| inliers[k] && distances[k] > gate)
            .max_by(|&a, &b| distances[a].total_cmp(&distances[b]));
        let readmitted: Vec<usize> = (0..count)
            .filter(|&k| !inliers[k] && distances[k] <= gate)
            .collect();
        if worst.is_none() && readmitted.is_empty() {
            return Ok(GatedFit {
                rotation: state.0,
                x_h: state.1,
                iterations,
            });
        }
        for k in readmitted {
            inliers[k] = true;
        }
        if let Some(k) = worst {
            inliers[k] = false;
        }
        let kept = inliers.iter().filter(|&&inlier| inlier).count();
        if kept < MIN_INLIERS {
            return Err(VisionError::TooFewInliers {
                best: kept,
                required: MIN_INLIERS,
            });
        }
    }
    // Each round changes the mask; a mask still moving after one round per
    // point is cycling, and the last converged fit stands.
    Ok(GatedFit {
        rotation: state.0,
        x_h: state.1,
        iterations,
    })
}

/// `sum |L r_i|^2` over the points of `mask` at a motion.
pub(crate) fn masked_cost(
    desired: &[Vector2<f64>],
    current: &[Vector2<f64>],
    mask: &[bool],
    normal: &Unit<Vector3<f64>>,
    state: &(Rotation3<f64>, Vector3<f64>),
    metric: &Matrix2<f64>,
) -> f64 {
    FixedNormal {
        desired,
        current,
        inliers: Some(mask),
        normal: normal.into_inner(),
        metric: *metric,
    }
    .cost(state)
}

/// The median of a non-empty list (reorders it).
fn median(values: &mut [f64]) -> f64 {
    let middle = values.len() / 2;
    let (_, upper, _) = values.select_nth_unstable_by(middle, f64::total_cmp);
    let upper = *upper;
    if values.len() % 2 == 1 {
        upper
    } else {
        let lower = values[..middle]
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lower + upper)
    }
}

fn minimize(
    problem: &FixedNormal<'_>,
    start: (Rotation3<f64>, Vector3<f64>),
    stopping: Stopping,
) -> FixedNormalFit {
    let result = levenberg_marquardt(problem, start, stopping);
    FixedNormalFit {
        rotation: result.state.0,
        x_h: result.state.1,
        initial_cost: result.initial_cost,
        cost: result.cost,
        iterations: result.iterations,
        converged: result.converged,
    }
}

/// One desired point through `H = R + x_h n*^T` and the projection.
struct Projection {
    /// `L pi(H m*)`.
    predicted: Vector2<f64>,
    /// `L d pi / d q` at `q = H m*`.
    metric_d_pi: Matrix2x3<f64>,
    /// `R m*`.
    rotated: Vector3<f64>,
    /// `n*^T m*`.
    depth: f64,
}

impl Projection {
    fn of(
        m_star: &Vector2<f64>,
        normal: &Vector3<f64>,
        rotation: &Rotation3<f64>,
        x_h: &Vector3<f64>,
        metric: &Matrix2<f64>,
    ) -> Self {
        let m = Vector3::new(m_star.x, m_star.y, 1.0);
        let rotated = rotation * m;
        let depth = normal.dot(&m);
        let q = rotated + x_h * depth;
        let w = 1.0 / q.z;
        let (u, v) = (q.x * w, q.y * w);
        let d_pi = Matrix2x3::new(w, 0.0, -u * w, 0.0, w, -v * w);
        Self {
            predicted: metric * Vector2::new(u, v),
            metric_d_pi: metric * d_pi,
            rotated,
            depth,
        }
    }

    /// `d (L pi(H m*)) / d [w; dx]`: `d q / d w = -[R m*]_x` (left perturbation),
    /// `d q / d dx = (n . m*) I`.
    fn jacobian(&self) -> SMatrix<f64, 2, 6> {
        let dq_dw: Matrix3<f64> = -skew(&self.rotated);
        let mut jacobian = SMatrix::<f64, 2, 6>::zeros();
        jacobian
            .fixed_view_mut::<2, 3>(0, 0)
            .copy_from(&(self.metric_d_pi * dq_dw));
        jacobian
            .fixed_view_mut::<2, 3>(0, 3)
            .copy_from(&(self.metric_d_pi * self.depth));
        jacobian
    }
}

/// The prediction `L pi(H m*)` of one desired point and its Jacobian with respect to `[w; dx]`.
pub(crate) fn fixed_normal_point(
    m_star: &Vector2<f64>,
    normal: &Vector3<f64>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
) -> (Vector2<f64>, SMatrix<f64, 2, 6>) {
    let p = Projection::of(m_star, normal, rotation, x_h, metric);
    (p.predicted, p.jacobian())
}

struct FixedNormal<'a> {
    desired: &'a [Vector2<f64>],
    current: &'a [Vector2<f64>],
    /// The points that take part (all when `None`).
    inliers: Option<&'a [bool]>,
    normal: Vector3<f64>,
    metric: Matrix2<f64>,
}

impl FixedNormal<'_> {
    /// The participating `(m_i*, m_i)` pairs.
    fn pairs(&self) -> impl Iterator<Item = (&Vector2<f64>, &Vector2<f64>)> {
        let inliers = self.inliers;
        self.desired
            .iter()
            .zip(self.current)
            .enumerate()
            .filter(move |(k, _)| inliers.is_none_or(|mask| mask[*k]))
            .map(|(_, pair)| pair)
    }

    /// `|L (pi(H m_i*) - m_i)|` of every point, inlier or not, into `out`.
    fn distances(&self, (rotation, x_h): &(Rotation3<f64>, Vector3<f64>), out: &mut Vec<f64>) {
        let h = rotation.matrix() + x_h * self.normal.transpose();
        out.clear();
        out.extend(self.desired.iter().zip(self.current).map(|(s, d)| {
            let q = h * Vector3::new(s.x, s.y, 1.0);
            (self.metric * Vector2::new(q.x / q.z - d.x, q.y / q.z - d.y)).norm()
        }));
    }
}

impl LeastSquares<6> for FixedNormal<'_> {
    type State = (Rotation3<f64>, Vector3<f64>);

    fn cost(&self, (rotation, x_h): &Self::State) -> f64 {
        let h = rotation.matrix() + x_h * self.normal.transpose();
        let mut cost = 0.0;
        for (s, d) in self.pairs() {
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
        for (s, d) in self.pairs() {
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
    use crate::{image_plane, View};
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
            assert!(fit.converged);
            assert!(fit.cost <= fit.initial_cost);
            // Noise-free with the true normal: the truth to round-off.
            assert!(servo_geometry::rotation_angle_between(&fit.rotation, &scene.rotation) < 1e-10);
            assert!((fit.x_h - scene.x_h()).norm() < 1e-10);
        }
    }

    #[test]
    fn the_normal_is_unobservable_without_translation_and_sharpens_with_it() {
        let mut rng = ChaCha8Rng::seed_from_u64(82);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(8));
        let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
        let metric = scene.intrinsics.pixel_metric();
        let error = |x_h: Vector3<f64>| {
            normal_standard_error(&desired, &scene.normal, &scene.rotation, &x_h, &metric, 0.3)
        };
        assert!(error(Vector3::zeros()).is_infinite());
        let (smaller, small) = (error(scene.x_h() * 1e-4), error(scene.x_h() * 1e-3));
        assert!(small.is_finite() && small > 0.0 && error(scene.x_h()) < small);
        // The normal enters H only through x_h n*^T: near x_h = 0 the error scales like 1 / |x_h|.
        assert!(
            (smaller / small - 10.0).abs() < 0.01,
            "ratio {}",
            smaller / small
        );
    }

    #[test]
    fn median_of_odd_and_even_lists() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
    }
}

#[cfg(test)]
mod gate_tests {
    use super::*;
    use crate::synthetic::{add_noise, normalize, random_scene, SceneConfig};
    use crate::{image_plane, View};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_gate_drops_one_gross_outlier_with_the_true_normal() {
        let mut rng = ChaCha8Rng::seed_from_u64(83);
        for _ in 0..50 {
            let scene = random_scene(&mut rng, &SceneConfig::with_points(16));
            let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
            let mut pixels = add_noise(&mut rng, &scene.current_px, 0.3);
            pixels[5] += Vector2::new(12.0, -9.0);
            let current =
                image_plane(View::Current, &normalize(&scene.intrinsics, &pixels)).unwrap();
            let settings = GateSettings {
                noise: 0.3,
                gate: 4.0,
                max_iterations: 50,
            };
            let (mut mask, mut distances) = (Vec::new(), Vec::new());
            gated_fit(
                &desired,
                &current,
                &scene.normal,
                (scene.rotation, scene.x_h()),
                &scene.intrinsics.pixel_metric(),
                &settings,
                &mut mask,
                &mut distances,
            )
            .unwrap();
            let expected: Vec<bool> = (0..16).map(|k| k != 5).collect();
            assert_eq!(mask, expected, "distances {distances:?}");
        }
    }
}
