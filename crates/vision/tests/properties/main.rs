//! Property tests of the vision crate on random planar scenes (fixed seeds,
//! the distribution of `servo_vision::synthetic`), one test binary.

mod branches;
mod camera;
mod degenerate;
mod noise_free;
mod refinement;
mod robust;
mod tracking;

use nalgebra::{Unit, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use servo_geometry::{rotation_angle_between, rotation_from_axis_angle, vector_angle};
use servo_vision::synthetic::{random_unit, Scene};
use servo_vision::{Candidate, PlanarMotion};

/// Scenes per configuration, as the issue asks.
pub const SCENES: usize = 1000;

/// The true normal turned by an angle uniform in `[0, max_angle]` about a random
/// axis perpendicular to it.
pub fn perturbed_prior(
    rng: &mut ChaCha8Rng,
    normal: &Unit<Vector3<f64>>,
    max_angle: f64,
) -> Unit<Vector3<f64>> {
    let axis = normal.cross(&random_unit(rng));
    let rotation =
        rotation_from_axis_angle(&axis, rng.random_range(0.0..=max_angle)).expect("a random axis");
    Unit::new_normalize(rotation * normal.into_inner())
}

/// Errors of an estimated motion against a scene's truth.
#[derive(Debug, Clone, Copy)]
pub struct MotionError {
    pub rotation: f64,
    pub x_h: f64,
    pub normal: f64,
}

pub fn motion_error(estimate: &PlanarMotion, scene: &Scene) -> MotionError {
    MotionError {
        rotation: rotation_angle_between(&estimate.rotation, &scene.rotation),
        x_h: (estimate.x_h - scene.x_h()).norm(),
        normal: vector_angle(&estimate.normal, &scene.normal),
    }
}

/// The candidate closest to the truth (by rotation, then normal).
pub fn closest_candidate<'a>(candidates: &'a [Candidate], scene: &Scene) -> &'a Candidate {
    candidates
        .iter()
        .min_by(|a, b| {
            let score = |c: &Candidate| {
                rotation_angle_between(&c.rotation, &scene.rotation)
                    + (c.x_h - scene.x_h()).norm()
                    + c.normal.map_or(0.0, |n| vector_angle(&n, &scene.normal))
            };
            score(a).total_cmp(&score(b))
        })
        .expect("at least one candidate")
}
