//! The plane normal set free: gnomonic coordinates `u` on the sphere of
//! normals, the 8-parameter linearization of `(R, x_h, n*)` (eq. 13: the normal
//! enters `H` only through `x_h n*^T`), one frame's information on the normal
//! with the motion free (its Schur complement), the standard error of the
//! normal that a frame determines (the observability of `n*`), and the
//! 8-parameter fit with a Gaussian prior on `u`, which the belief on a
//! branch's constant normal (`belief.rs`) runs once a frame.

use nalgebra::{Matrix2, Rotation3, SMatrix, SVector, Unit, Vector2, Vector3, Vector6};

use super::projection::{data_cost, Projection};
use crate::linalg::{schur_complement, Upper};
use crate::optimize::LeastSquares;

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
    standard_error_over(desired, None, normal, &(*rotation, *x_h), metric, sigma)
}

/// [`normal_standard_error`] over the points of `mask` only.
pub(crate) fn masked_normal_standard_error(
    desired: &[Vector2<f64>],
    mask: &[bool],
    normal: &Unit<Vector3<f64>>,
    state: &(Rotation3<f64>, Vector3<f64>),
    metric: &Matrix2<f64>,
    sigma: f64,
) -> f64 {
    standard_error_over(desired, Some(mask), normal, state, metric, sigma)
}

/// [`normal_standard_error`] over the points of `mask` (all when `None`).
fn standard_error_over(
    desired: &[Vector2<f64>],
    mask: Option<&[bool]>,
    normal: &Unit<Vector3<f64>>,
    (rotation, x_h): &(Rotation3<f64>, Vector3<f64>),
    metric: &Matrix2<f64>,
    sigma: f64,
) -> f64 {
    let (_, information) = frame_normal_information(desired, mask, normal, rotation, x_h, metric);
    information.map_or(f64::INFINITY, |s| standard_error(&s, sigma))
}

/// The gnomonic chart at `normal` and one frame's information on the normal
/// in it (the Schur complement of the 8x8 `J^T J` at `u = 0`, the motion
/// free), over the points of `mask`; `None` when the motion block is singular.
pub(super) fn frame_normal_information(
    desired: &[Vector2<f64>],
    mask: Option<&[bool]>,
    normal: &Unit<Vector3<f64>>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
) -> (NormalChart, Option<Matrix2<f64>>) {
    let chart = NormalChart::at(normal);
    let information = free_normal_information(
        desired,
        mask,
        &chart,
        &(*rotation, *x_h, Vector2::zeros()),
        metric,
    );
    (chart, schur_complement(&information))
}

/// `sigma / sqrt(lambda_min(information))` (rad), infinite when not positive definite.
pub(super) fn standard_error(information: &Matrix2<f64>, sigma: f64) -> f64 {
    let (a, b, c) = (
        information[(0, 0)],
        information[(0, 1)],
        information[(1, 1)],
    );
    let smallest = 0.5 * (a + c) - (0.25 * (a - c).powi(2) + b * b).sqrt();
    if smallest > 0.0 {
        sigma / smallest.sqrt()
    } else {
        f64::INFINITY
    }
}

/// Gnomonic coordinates `u` on the sphere of normals around a reference `n_0`:
/// `n(u) = (n_0 + u_1 b_1 + u_2 b_2) / |n_0 + u_1 b_1 + u_2 b_2|` with `b_1, b_2`
/// an orthonormal basis of the tangent plane at `n_0` (`|u| = tan` of the angle
/// to `n_0`: one chart covers every normal the cone admits).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct NormalChart {
    reference: Vector3<f64>,
    basis: [Vector3<f64>; 2],
}

impl NormalChart {
    /// The chart around `normal` (`u = 0` there).
    pub fn at(normal: &Unit<Vector3<f64>>) -> Self {
        let n = normal.into_inner();
        let helper = if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let b1 = n.cross(&helper).normalize();
        let b2 = n.cross(&b1);
        Self {
            reference: n,
            basis: [b1, b2],
        }
    }

    /// `n(u)` and `d n / d u_j` (`(I - n n^T) b_j / |n_0 + B u|`).
    pub(super) fn normal_and_tangents(
        &self,
        u: &Vector2<f64>,
    ) -> (Vector3<f64>, [Vector3<f64>; 2]) {
        let v = self.reference + self.basis[0] * u.x + self.basis[1] * u.y;
        let length = v.norm();
        let n = v / length;
        let tangent = |b: &Vector3<f64>| (b - n * n.dot(b)) / length;
        (n, [tangent(&self.basis[0]), tangent(&self.basis[1])])
    }

    /// `n(u)`.
    pub fn normal(&self, u: &Vector2<f64>) -> Unit<Vector3<f64>> {
        Unit::new_normalize(self.reference + self.basis[0] * u.x + self.basis[1] * u.y)
    }
}

/// The 8x8 `J^T J` of `(w, dx, u)` at a state, over the points of `mask` (all when `None`).
pub(super) fn free_normal_information(
    desired: &[Vector2<f64>],
    mask: Option<&[bool]>,
    chart: &NormalChart,
    (rotation, x_h, u): &(Rotation3<f64>, Vector3<f64>, Vector2<f64>),
    metric: &Matrix2<f64>,
) -> SMatrix<f64, 8, 8> {
    let (n, tangents) = chart.normal_and_tangents(u);
    let mut information = Upper::<8>::default();
    for (k, m_star) in desired.iter().enumerate() {
        if mask.is_none_or(|mask| mask[k]) {
            let p = Projection::of(m_star, &n, rotation, x_h, metric);
            information.add(&free_normal_rows(&p, x_h, &tangents));
        }
    }
    information.to_matrix()
}

/// The rows of `d e / d (w, dx, u)` of one point: the fixed-normal Jacobian and
/// `d q / d u_j = x_h (m*^T t_j)` (the normal only enters through `x_h n*^T`).
#[inline]
fn free_normal_rows(
    p: &Projection,
    x_h: &Vector3<f64>,
    tangents: &[Vector3<f64>; 2],
) -> [SVector<f64, 8>; 2] {
    let [j0, j1] = p.jacobian();
    let along = [p.point.dot(&tangents[0]), p.point.dot(&tangents[1])];
    let row = |j: Vector6<f64>, a: &Vector3<f64>| {
        let pull = a.dot(x_h);
        SVector::<f64, 8>::from_fn(|i, _| match i {
            i if i < 6 => j[i],
            _ => pull * along[i - 6],
        })
    };
    [row(j0, &p.metric_d_pi[0]), row(j1, &p.metric_d_pi[1])]
}

/// One frame's cost for a branch whose normal is known only to a Gaussian
/// belief (mean `u`, information `prior_information` in `chart`, units of
/// `J^T J`), at its fixed-normal fit `(rotation, x_h)`: the marginal
/// likelihood with the motion profiled out and the normal integrated over
/// the belief, as a cost in the metric's units squared,
/// `C - g^T (S + Lambda)^-1 g + sigma^2 ln det(I + Lambda^-1 S)`, with `C` the
/// fixed-normal cost, `S` the frame's information on the normal (the Schur
/// complement, the motion free), `g` the Schur-reduced gradient of `C / 2` in
/// `u`. A branch is then not charged for the pixels that its normal's own
/// uncertainty explains (a far camera magnifies a small normal error into
/// pixels), and pays for how much that freedom buys (the log-determinant).
/// `None` when the motion block or the sum is singular.
#[allow(clippy::too_many_arguments)]
pub(super) fn marginal_cost(
    desired: &[Vector2<f64>],
    current: &[Vector2<f64>],
    mask: &[bool],
    chart: &NormalChart,
    u: &Vector2<f64>,
    prior_information: &Matrix2<f64>,
    (rotation, x_h): &(Rotation3<f64>, Vector3<f64>),
    metric: &Matrix2<f64>,
    sigma: f64,
) -> Option<f64> {
    let (n, tangents) = chart.normal_and_tangents(u);
    let (mut cost, mut upper, mut jtr) = (0.0, Upper::<8>::default(), SVector::<f64, 8>::zeros());
    for (k, (s, d)) in desired.iter().zip(current).enumerate() {
        if mask[k] {
            let p = Projection::of(s, &n, rotation, x_h, metric);
            let r = p.predicted - metric * d;
            cost += r.norm_squared();
            let rows = free_normal_rows(&p, x_h, &tangents);
            upper.add(&rows);
            jtr += rows[0] * r.x + rows[1] * r.y;
        }
    }
    let information = upper.to_matrix();
    let motion = information
        .fixed_view::<6, 6>(0, 0)
        .into_owned()
        .cholesky()?;
    let cross = information.fixed_view::<6, 2>(0, 6).into_owned();
    let reduced = cross.transpose() * motion.solve(&cross);
    let schur = information.fixed_view::<2, 2>(6, 6).into_owned() - reduced;
    let gradient = jtr.fixed_rows::<2>(6).into_owned()
        - cross.transpose() * motion.solve(&jtr.fixed_rows::<6>(0).into_owned());
    let posterior = schur + prior_information;
    let explained = gradient.dot(&posterior.cholesky()?.solve(&gradient));
    let occam = (posterior.determinant() / prior_information.determinant()).ln();
    occam
        .is_finite()
        .then_some(cost - explained + sigma * sigma * occam)
}

/// The 8-parameter fit of `(w, dx, u)` over the points of `mask`, with a
/// Gaussian prior on `u` (mean `prior_mean`, information `prior_information`,
/// in `chart`): the cost `sum_i |L r_i|^2 + (u - mean)^T Lambda (u - mean)`
/// (the problem of the belief's update).
pub(super) struct FreeNormal<'a> {
    pub desired: &'a [Vector2<f64>],
    pub current: &'a [Vector2<f64>],
    pub mask: &'a [bool],
    pub metric: Matrix2<f64>,
    pub chart: &'a NormalChart,
    pub prior_mean: Vector2<f64>,
    pub prior_information: Matrix2<f64>,
}

impl FreeNormal<'_> {
    fn prior_cost(&self, u: &Vector2<f64>) -> f64 {
        let d = u - self.prior_mean;
        d.dot(&(self.prior_information * d))
    }
}

impl LeastSquares<8> for FreeNormal<'_> {
    type State = (Rotation3<f64>, Vector3<f64>, Vector2<f64>);

    fn cost(&self, (rotation, x_h, u): &Self::State) -> f64 {
        let n = self.chart.normal(u).into_inner();
        data_cost(
            self.desired,
            self.current,
            Some(self.mask),
            &n,
            &(*rotation, *x_h),
            &self.metric,
        ) + self.prior_cost(u)
    }

    fn linearize(
        &mut self,
        (rotation, x_h, u): &Self::State,
    ) -> (f64, SMatrix<f64, 8, 8>, SVector<f64, 8>) {
        let (n, tangents) = self.chart.normal_and_tangents(u);
        let mut cost = self.prior_cost(u);
        let mut upper = Upper::<8>::default();
        let mut jtr = SVector::<f64, 8>::zeros();
        for (k, (s, d)) in self.desired.iter().zip(self.current).enumerate() {
            if self.mask[k] {
                let p = Projection::of(s, &n, rotation, x_h, &self.metric);
                let r = p.predicted - self.metric * d;
                cost += r.norm_squared();
                let rows = free_normal_rows(&p, x_h, &tangents);
                upper.add(&rows);
                jtr += rows[0] * r.x + rows[1] * r.y;
            }
        }
        let mut jtj = upper.to_matrix();
        let lambda = self.prior_information;
        let offset = lambda * (u - self.prior_mean);
        let mut block = jtj.fixed_view_mut::<2, 2>(6, 6);
        block += lambda;
        let mut tail = jtr.fixed_rows_mut::<2>(6);
        tail += offset;
        (cost, jtj, jtr)
    }

    fn retract(&self, (rotation, x_h, u): &Self::State, delta: &SVector<f64, 8>) -> Self::State {
        let w = Vector3::new(delta[0], delta[1], delta[2]);
        let dx = Vector3::new(delta[3], delta[4], delta[5]);
        (
            Rotation3::new(w) * rotation,
            x_h + dx,
            u + Vector2::new(delta[6], delta[7]),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{random_scene, SceneConfig};
    use crate::{image_plane, View};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The marginal cost without its log-determinant (`sigma = 0`) is the
    /// minimum of the data cost plus the belief's prior over the motion and
    /// the normal: the 8-parameter fit with the prior, run to round-off, from
    /// the fixed-normal fit at a normal 5 deg off the scene's. And a belief
    /// that knows the normal exactly leaves the fixed-normal cost.
    #[test]
    fn the_marginal_cost_is_the_fit_with_the_normal_free_under_its_belief() {
        use crate::fit::fit_fixed_normal;
        use crate::optimize::{levenberg_marquardt, Stopping};
        let mut rng = ChaCha8Rng::seed_from_u64(87);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(8));
        let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
        let current = image_plane(View::Current, &scene.current_normalized()).unwrap();
        let metric = scene.intrinsics.pixel_metric();
        let mask = vec![true; desired.len()];
        let off = scene.tilted_normal(5.0);
        let fixed = fit_fixed_normal(
            &desired,
            &current,
            &off,
            &scene.rotation,
            &scene.x_h(),
            &metric,
        );
        let state = (fixed.rotation, fixed.x_h);
        assert!(
            fixed.cost > 0.05,
            "5 deg off costs pixels here: {}",
            fixed.cost
        );
        let (chart, frame) =
            frame_normal_information(&desired, None, &off, &state.0, &state.1, &metric);
        let belief = frame.unwrap();
        let marginal = |information: &Matrix2<f64>, sigma: f64| {
            marginal_cost(
                &desired,
                &current,
                &mask,
                &chart,
                &Vector2::zeros(),
                information,
                &state,
                &metric,
                sigma,
            )
            .unwrap()
        };
        let mut problem = FreeNormal {
            desired: &desired,
            current: &current,
            mask: &mask,
            metric,
            chart: &chart,
            prior_mean: Vector2::zeros(),
            prior_information: belief,
        };
        let fitted = levenberg_marquardt(
            &mut problem,
            (state.0, state.1, Vector2::zeros()),
            Stopping::to_round_off(100),
        );
        // The fit sees the curvature the linearization leaves out, of the
        // order of the angle (0.09 rad) relative: within 1% of the cost.
        let linearized = marginal(&belief, 0.0);
        assert!(
            (linearized - fitted.cost).abs() < 1e-2 * fixed.cost,
            "{linearized} vs {} (fixed {})",
            fitted.cost,
            fixed.cost
        );
        // Noise-free, the frame's whole cost is the normal's offset; a belief
        // as informed as the frame takes half of it (the prior and the data
        // weigh the same): 0.49998 measured.
        assert!(
            (linearized - 0.5 * fixed.cost).abs() < 1e-3 * fixed.cost,
            "{linearized} vs half of {}",
            fixed.cost
        );
        let certain = marginal(&(Matrix2::identity() * 1e15), 0.3);
        assert!(
            (certain - fixed.cost).abs() < 1e-6 * fixed.cost,
            "{certain} vs {}",
            fixed.cost
        );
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
    fn free_normal_jacobian_matches_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(85);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(6));
        let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
        let metric = scene.intrinsics.pixel_metric();
        let chart = NormalChart::at(&scene.normal);
        let (rotation, x_h, u) = (scene.rotation, scene.x_h(), Vector2::new(0.05, -0.08));
        let (n, tangents) = chart.normal_and_tangents(&u);
        let step = 1e-7;
        for m in &desired {
            let rows = free_normal_rows(
                &Projection::of(m, &n, &rotation, &x_h, &metric),
                &x_h,
                &tangents,
            );
            let predict = |d: &SVector<f64, 8>| {
                let w = Vector3::new(d[0], d[1], d[2]);
                let normal = chart.normal(&(u + Vector2::new(d[6], d[7])));
                Projection::of(
                    m,
                    &normal,
                    &(Rotation3::new(w) * rotation),
                    &(x_h + Vector3::new(d[3], d[4], d[5])),
                    &metric,
                )
                .predicted
            };
            for k in 0..8 {
                let mut delta = SVector::<f64, 8>::zeros();
                delta[k] = step;
                let fd = (predict(&delta) - predict(&-delta)) / (2.0 * step);
                let analytic = Vector2::new(rows[0][k], rows[1][k]);
                assert!(
                    (fd - analytic).norm() < 1e-5,
                    "column {k}: {fd} vs {analytic}"
                );
            }
        }
    }
}
