//! The 6-parameter fit of `(R, x_h)` with the plane normal `n*` held fixed
//! (reprojection error of `H = R + x_h n*^T`, eq. 13, through the projection of
//! eqs. 3-4 and 9) and its information matrix. Each linearization keeps every
//! point's row, which the residual gate (`gate.rs`) reads after the fit.

use nalgebra::{Matrix2, Matrix6, Rotation3, SVector, Unit, Vector2, Vector3, Vector6};

use super::projection::{data_cost, Projection};
use crate::linalg::Upper;
use crate::optimize::{levenberg_marquardt, LeastSquares, Stopping};

/// Iteration cap of [`fit_fixed_normal`]: from the previous frame the fit needs
/// 1-4; weakly observable 4-point scenes converge linearly and need tens (as the
/// homography refinement).
pub const MAX_FIT_ITERATIONS: usize = 100;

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
    let mut rows = Vec::with_capacity(desired.len());
    let mut problem = FixedNormal::new(desired, current, None, normal, metric, &mut rows);
    let result = levenberg_marquardt(
        &mut problem,
        (*rotation, *x_h),
        Stopping::to_round_off(MAX_FIT_ITERATIONS),
    );
    FixedNormalFit {
        rotation: result.state.0,
        x_h: result.state.1,
        initial_cost: result.initial_cost,
        cost: result.cost,
        iterations: result.iterations,
        converged: result.converged,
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
    let mut information = Upper::<6>::default();
    for m in desired {
        let p = Projection::of(m, normal, rotation, x_h, metric);
        information.add(&p.jacobian());
    }
    information.to_matrix()
}

/// `tr(P_a P_b)`, with `P` the orthogonal projector onto the span of one
/// fixed-normal fit's 6 residual Jacobian columns over the points of `mask`
/// (in the metric's units): how much of the noise two fits absorb in common.
/// `tr(A_a^-1 X A_b^-1 X^T)` with `A = J^T J` and `X = J_a^T J_b`; 6 when
/// the spans agree, 0 when they are orthogonal; `None` when either `A` is
/// singular.
pub(crate) fn absorbed_in_common(
    desired: &[Vector2<f64>],
    mask: &[bool],
    (normal_a, state_a): (&Unit<Vector3<f64>>, &MotionState),
    (normal_b, state_b): (&Unit<Vector3<f64>>, &MotionState),
    metric: &Matrix2<f64>,
) -> Option<f64> {
    let (mut a, mut b, mut cross) = (Matrix6::zeros(), Matrix6::zeros(), Matrix6::zeros());
    for (m, _) in desired.iter().zip(mask).filter(|(_, &keep)| keep) {
        let ja = Projection::of(m, normal_a, &state_a.0, &state_a.1, metric).jacobian();
        let jb = Projection::of(m, normal_b, &state_b.0, &state_b.1, metric).jacobian();
        for (ra, rb) in ja.iter().zip(&jb) {
            a += ra * ra.transpose();
            b += rb * rb.transpose();
            cross += ra * rb.transpose();
        }
    }
    let (a_inv, b_inv) = (a.try_inverse()?, b.try_inverse()?);
    Some((a_inv * cross * b_inv * cross.transpose()).trace())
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
    data_cost(
        desired,
        current,
        Some(mask),
        &normal.into_inner(),
        state,
        metric,
    )
}

/// One point's linearization: `e = L (pi(H m*) - m)` and the rows of `d e / d [w; dx]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct PointRow {
    pub residual: Vector2<f64>,
    pub jacobian: [Vector6<f64>; 2],
}

/// `(R, x_h)`.
type MotionState = (Rotation3<f64>, Vector3<f64>);

/// The fixed-normal problem; each linearization keeps every point's row (the
/// gate's input) and `J^T J` of the participating points.
pub(super) struct FixedNormal<'a> {
    desired: &'a [Vector2<f64>],
    current: &'a [Vector2<f64>],
    /// The points that take part (all when `None`).
    pub inliers: Option<&'a [bool]>,
    normal: Vector3<f64>,
    metric: Matrix2<f64>,
    pub rows: &'a mut Vec<PointRow>,
    /// The state of the last linearization, and its `J^T J`.
    linearized: Option<(MotionState, Matrix6<f64>)>,
}

impl<'a> FixedNormal<'a> {
    /// The problem over the points of `inliers` (all when `None`), its rows kept in `rows`.
    pub fn new(
        desired: &'a [Vector2<f64>],
        current: &'a [Vector2<f64>],
        inliers: Option<&'a [bool]>,
        normal: &Unit<Vector3<f64>>,
        metric: &Matrix2<f64>,
        rows: &'a mut Vec<PointRow>,
    ) -> Self {
        Self {
            desired,
            current,
            inliers,
            normal: normal.into_inner(),
            metric: *metric,
            rows,
            linearized: None,
        }
    }

    /// `J^T J` at `state`, the rows holding that linearization.
    pub fn information_at(&mut self, state: &(Rotation3<f64>, Vector3<f64>)) -> Matrix6<f64> {
        match &self.linearized {
            Some((at, information)) if at == state => *information,
            _ => self.linearize(state).1,
        }
    }
}

impl LeastSquares<6> for FixedNormal<'_> {
    type State = (Rotation3<f64>, Vector3<f64>);

    fn cost(&self, state: &Self::State) -> f64 {
        data_cost(
            self.desired,
            self.current,
            self.inliers,
            &self.normal,
            state,
            &self.metric,
        )
    }

    fn linearize(&mut self, state: &Self::State) -> (f64, Matrix6<f64>, SVector<f64, 6>) {
        let (rotation, x_h) = state;
        let (mut cost, mut jtj, mut jtr) = (0.0, Upper::<6>::default(), Vector6::zeros());
        self.rows.clear();
        for (k, (s, d)) in self.desired.iter().zip(self.current).enumerate() {
            let p = Projection::of(s, &self.normal, rotation, x_h, &self.metric);
            let row = PointRow {
                residual: p.predicted - self.metric * d,
                jacobian: p.jacobian(),
            };
            if self.inliers.is_none_or(|mask| mask[k]) {
                let r = row.residual;
                cost += r.norm_squared();
                jtj.add(&row.jacobian);
                jtr += row.jacobian[0] * r.x + row.jacobian[1] * r.y;
            }
            self.rows.push(row);
        }
        let jtj = jtj.to_matrix();
        self.linearized = Some((*state, jtj));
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
    use nalgebra::SMatrix;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The prediction `L pi(H m*)` of one desired point and its Jacobian with respect to `[w; dx]`.
    fn fixed_normal_point(
        m_star: &Vector2<f64>,
        normal: &Vector3<f64>,
        rotation: &Rotation3<f64>,
        x_h: &Vector3<f64>,
        metric: &Matrix2<f64>,
    ) -> (Vector2<f64>, SMatrix<f64, 2, 6>) {
        let p = Projection::of(m_star, normal, rotation, x_h, metric);
        let [j0, j1] = p.jacobian();
        (
            p.predicted,
            SMatrix::<f64, 2, 6>::from_rows(&[j0.transpose(), j1.transpose()]),
        )
    }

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
    fn the_noise_two_fits_absorb_in_common_is_the_trace_of_their_projectors() {
        use nalgebra::DMatrix;
        let mut rng = ChaCha8Rng::seed_from_u64(82);
        for _ in 0..100 {
            let scene = random_scene(&mut rng, &SceneConfig::with_points(8));
            let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
            let metric = scene.intrinsics.pixel_metric();
            let own = (scene.rotation, scene.x_h());
            // A rival: another normal and motion, as the false branch has.
            let other_normal =
                Unit::new_normalize(scene.normal.into_inner() + Vector3::new(0.3, -0.2, 0.1));
            let other = (
                Rotation3::new(Vector3::new(0.02, 0.01, -0.03)) * own.0,
                own.1 * 1.3,
            );
            let mask: Vec<bool> = (0..desired.len()).map(|k| k != 3).collect();
            // The projectors built explicitly from the stacked Jacobians.
            let projector = |normal: &Unit<Vector3<f64>>, state: &MotionState| {
                let mut rows = Vec::new();
                for (m, _) in desired.iter().zip(&mask).filter(|(_, &keep)| keep) {
                    let (_, jacobian) = fixed_normal_point(m, normal, &state.0, &state.1, &metric);
                    rows.push(jacobian.row(0).into_owned());
                    rows.push(jacobian.row(1).into_owned());
                }
                let j = DMatrix::from_fn(rows.len(), 6, |r, c| rows[r][c]);
                let inverse = (j.transpose() * &j).try_inverse().unwrap();
                &j * inverse * j.transpose()
            };
            let (pa, pb) = (
                projector(&scene.normal, &own),
                projector(&other_normal, &other),
            );
            let explicit = (&pa * &pb).trace();
            let computed = absorbed_in_common(
                &desired,
                &mask,
                (&scene.normal, &own),
                (&other_normal, &other),
                &metric,
            )
            .unwrap();
            assert!(
                (computed - explicit).abs() < 1e-8,
                "{computed} vs {explicit}"
            );
            assert!(computed > 0.0 && computed < 6.0);
            // A fit shares all of its own span.
            let same = absorbed_in_common(
                &desired,
                &mask,
                (&scene.normal, &own),
                (&scene.normal, &own),
                &metric,
            )
            .unwrap();
            assert!((same - 6.0).abs() < 1e-9, "{same}");
        }
    }
}
