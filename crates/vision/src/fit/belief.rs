//! The running estimate of one branch's constant plane normal over frames: an
//! information filter on `n*`, each frame an 8-parameter fit of `(R, x_h, n*)`
//! with the frames before as a Gaussian prior on the normal.

use nalgebra::{Matrix2, Rotation3, Unit, Vector2, Vector3};

use super::free_normal::{
    frame_normal_information, free_normal_information, marginal_cost, standard_error, FreeNormal,
    NormalChart,
};
use crate::linalg::schur_complement;
use crate::optimize::{levenberg_marquardt, Stopping};

/// What the frames seen so far say about one branch's constant normal `n*`: a
/// Gaussian in the gnomonic chart around the branch's first-frame normal, with
/// mean `u` and information `Lambda` (cost units, px^2 per unit of `u`: the
/// quadratic approximation of those frames' cost as a function of `n*` with each
/// frame's motion re-fitted).
///
/// The recursion is an information filter on a constant: frame `k` is fitted in
/// the 8 parameters `(w, dx, u)` with the belief as a Gaussian prior on `u`,
/// minimising `C_k(R, x_h, n(u)) + (u - u_(k-1))^T Lambda_(k-1) (u - u_(k-1))`,
/// and `Lambda_k = Lambda_(k-1) + S_k` with `S_k` the Schur complement of the
/// frame's 8x8 `J^T J` at the optimum. For a linear model this is exactly the
/// batch fit of one normal over all frames (each with its own motion); here it
/// is its Gauss-Newton approximation, relinearized every frame (an iterated
/// extended information filter).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct NormalBelief {
    chart: NormalChart,
    mean: Vector2<f64>,
    information: Matrix2<f64>,
}

/// A motion with its normal, as the belief updates it.
pub(crate) type FreeState = (Rotation3<f64>, Vector3<f64>, Unit<Vector3<f64>>);

impl NormalBelief {
    /// The belief of one frame, decomposed freely: centred on its normal, with
    /// the frame's information (the inlier points `desired`).
    pub fn from_frame(
        desired: &[Vector2<f64>],
        normal: &Unit<Vector3<f64>>,
        rotation: &Rotation3<f64>,
        x_h: &Vector3<f64>,
        metric: &Matrix2<f64>,
    ) -> Self {
        let (chart, information) =
            frame_normal_information(desired, None, normal, rotation, x_h, metric);
        Self {
            chart,
            mean: Vector2::zeros(),
            information: information.unwrap_or_else(Matrix2::zeros),
        }
    }

    /// The running estimate of `n*`.
    pub fn normal(&self) -> Unit<Vector3<f64>> {
        self.chart.normal(&self.mean)
    }

    /// One frame's cost for the branch of this belief at its fixed-normal fit
    /// `state`, the normal integrated over the belief
    /// ([`super::free_normal::marginal_cost`]); `None` when singular.
    pub fn marginal_cost(
        &self,
        desired: &[Vector2<f64>],
        current: &[Vector2<f64>],
        mask: &[bool],
        state: &(Rotation3<f64>, Vector3<f64>),
        metric: &Matrix2<f64>,
        sigma: f64,
    ) -> Option<f64> {
        marginal_cost(
            desired,
            current,
            mask,
            &self.chart,
            &self.mean,
            &self.information,
            state,
            metric,
            sigma,
        )
    }

    /// The standard error of the running estimate (rad, largest axis), for
    /// noise `sigma` per coordinate in the units of the metric.
    pub fn standard_error(&self, sigma: f64) -> f64 {
        standard_error(&self.information, sigma)
    }

    /// The belief after one more frame: the 8-parameter fit of `(R, x_h, n*)` on
    /// the points of `mask` with this belief as the prior on `n*`, from a start
    /// whose normal is this belief's estimate. `None` if the fit does not converge.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &self,
        desired: &[Vector2<f64>],
        current: &[Vector2<f64>],
        mask: &[bool],
        start: (Rotation3<f64>, Vector3<f64>),
        metric: &Matrix2<f64>,
        stopping: Stopping,
    ) -> Option<(FreeState, NormalBelief, usize)> {
        let mut problem = FreeNormal {
            desired,
            current,
            mask,
            metric: *metric,
            chart: &self.chart,
            prior_mean: self.mean,
            prior_information: self.information,
        };
        let result = levenberg_marquardt(&mut problem, (start.0, start.1, self.mean), stopping);
        if !result.converged || !result.cost.is_finite() {
            return None;
        }
        let information =
            free_normal_information(desired, Some(mask), &self.chart, &result.state, metric);
        let belief = NormalBelief {
            chart: self.chart.clone(),
            mean: result.state.2,
            information: self.information + schur_complement(&information)?,
        };
        let (rotation, x_h, _) = result.state;
        Some(((rotation, x_h, belief.normal()), belief, result.iterations))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{random_scene, Scene, SceneConfig};
    use crate::{image_plane, View};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use servo_geometry::{log_rotation, vector_angle};

    fn current_2d(scene: &Scene) -> Vec<Vector2<f64>> {
        image_plane(View::Current, &scene.current_normalized()).unwrap()
    }

    /// The scene's camera a fraction `s` of the way from the goal.
    fn towards_goal(scene: &Scene, s: f64) -> Scene {
        let rotation = Rotation3::new(log_rotation(&scene.rotation) * s);
        scene.moved_to(rotation, -(rotation * (scene.current_centre() * s)))
    }

    #[test]
    fn the_belief_averages_a_wrong_first_normal_away_like_an_information_filter() {
        let mut rng = ChaCha8Rng::seed_from_u64(86);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(16));
        let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
        let metric = scene.intrinsics.pixel_metric();
        let mask = vec![true; desired.len()];
        // A first belief 3 deg off, with the information of the first frame.
        let wrong = scene.tilted_normal(3.0);
        let mut belief =
            NormalBelief::from_frame(&desired, &wrong, &scene.rotation, &scene.x_h(), &metric);
        let mut state = (scene.rotation, scene.x_h());
        let initial_error = vector_angle(&belief.normal(), &scene.normal);
        let mut error = initial_error;
        let mut standard_error = belief.standard_error(0.3);
        for k in 1..=9 {
            // Noise-free frames close to the first: each carries about the first
            // frame's information, so the first frame's error is averaged down
            // to about 1 / (k + 1) of itself.
            let frame = towards_goal(&scene, 1.0 - 0.01 * k as f64);
            // The gate's stopping rule at 0.3 px of noise.
            let stopping = Stopping {
                max_iterations: 100,
                decrement_tolerance: (0.01 * 0.3f64).powi(2),
            };
            let ((rotation, x_h, normal), next, _) = belief
                .update(
                    &desired,
                    &current_2d(&frame),
                    &mask,
                    state,
                    &metric,
                    stopping,
                )
                .expect("converges");
            assert_eq!(normal, next.normal());
            assert!(next.standard_error(0.3) < standard_error);
            let next_error = vector_angle(&normal, &scene.normal);
            assert!(next_error < error, "frame {k}: {next_error} >= {error}");
            standard_error = next.standard_error(0.3);
            (belief, state, error) = (next, (rotation, x_h), next_error);
        }
        assert!(
            error < 0.15 * initial_error && error > 0.05 * initial_error,
            "after 10 frames: {:.4} deg of {:.4}",
            error.to_degrees(),
            initial_error.to_degrees()
        );
    }
}
