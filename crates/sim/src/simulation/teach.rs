//! Teaching: settle at the desired configuration, average `teach_frames`
//! noisy frames into p* (noise would otherwise become a permanent bias of the
//! final pose), take the true camera pose as the taught pose, then place the
//! arm at the initial configuration and settle again.
//!
//! The average is robust, as a user teaching a real camera would make it: per
//! feature, the samples farther than [`TEACH_GATE`] robust standard deviations
//! from their median are left out (the camera's outliers), then the rest are
//! averaged.
//!
//! Teaching reads nothing of the law: the runs of one scene with different
//! controllers (a sweep case's laws, a tuning's candidates) teach the same p*
//! and start from the same state, so they may share one teach
//! ([`SharedTeach`]).

use nalgebra::Vector2;
use servo_geometry::statistics::{median, rayleigh_scale};

use super::error::SimError;
use super::resolved::Simulation;
use super::run::Run;
use super::tick::Taught;
use crate::plant::{StepFaultKind, StepWatcher};

/// Gate of the taught average, in robust standard deviations: an inlier of
/// Gaussian noise is left out with probability exp(-g^2 / 2) = 3.4e-4 (Rayleigh).
pub const TEACH_GATE: f64 = 4.0;

/// The robust mean of one feature's samples: the median, then the mean of the
/// samples within [`TEACH_GATE`] robust standard deviations of it (the scale
/// from the median distance to it, a Rayleigh median: sigma sqrt(2 ln 2)).
fn robust_mean(samples: &[Vector2<f64>]) -> Vector2<f64> {
    let centre = Vector2::new(
        median(&mut samples.iter().map(|p| p.x).collect::<Vec<_>>()),
        median(&mut samples.iter().map(|p| p.y).collect::<Vec<_>>()),
    );
    let sigma = rayleigh_scale(
        &mut samples
            .iter()
            .map(|p| (p - centre).norm())
            .collect::<Vec<_>>(),
    );
    let kept: Vec<&Vector2<f64>> = samples
        .iter()
        .filter(|p| (*p - centre).norm() <= TEACH_GATE * sigma)
        .collect();
    kept.iter().copied().sum::<Vector2<f64>>() / kept.len() as f64
}

/// Watches nothing: teaching and settling are not part of the run's statistics.
pub(crate) struct Unwatched;

impl StepWatcher for Unwatched {
    fn after_step(&mut self, _q: &[f64], _qdot: &[f64]) {}
}

impl Run {
    /// Holds the plant still for `steps` physics steps.
    fn hold_for(&mut self, steps: usize) -> Result<(), SimError> {
        self.plant
            .advance(steps, self.dt, &mut Unwatched)
            .map_err(|fault| match fault.kind {
                StepFaultKind::Following(error) => SimError::Teach(format!(
                    "the servos cannot hold the arm still: joint {} strays {:.4} rad from its reference (stiffen servo.stiffness_nm_per_rad or raise servo.following_error_rad)",
                    error.joint, error.error_rad
                )),
                StepFaultKind::JointSpeed { .. } => {
                    unreachable!("a held arm is driven by its servos, not by torques")
                }
            })
    }

    fn settle(&mut self) -> Result<(), SimError> {
        let steps = (self.sim.config().servo.settle_s / self.dt).round() as usize;
        self.hold_for(steps)
    }

    pub(crate) fn teach(&mut self) -> Result<Taught, SimError> {
        self.settle()?;
        let n = self.sim.config().target.features.len();
        let frames = self.sim.config().teach_frames;
        let mut samples = vec![Vec::with_capacity(frames); n];
        for _ in 0..frames {
            self.hold_for(self.steps_per_frame)?;
            let pixels = self
                .expose(0.0, |sensor, exposure, stream| {
                    sensor.teach_frame(exposure, stream)
                })
                .map_err(SimError::Teach)?;
            for (feature, pixel) in samples.iter_mut().zip(pixels) {
                feature.push(pixel);
            }
        }
        let taught = Taught {
            pose: self.camera_pose(),
            pixels: samples.iter().map(|s| robust_mean(s)).collect(),
        };
        self.sensor.taught(&taught.pixels);
        let initial = self.sim.initial_q.clone();
        self.plant.place(&initial);
        self.settle()?;
        self.delivery.reset();
        Ok(taught)
    }
}

/// One teach kept for the runs of a scene that follow: a run whose scenario
/// equals the taught one apart from `[controller]` starts from a copy of the
/// taught state (the arm settled at the initial configuration, the camera and
/// its random streams where teaching left them, p*), so its numbers are those
/// of a run that taught by itself. Any other run teaches afresh, and its teach
/// is kept instead.
#[derive(Default)]
pub struct SharedTeach {
    kept: Option<(Run, Taught)>,
    teaches: usize,
}

impl SharedTeach {
    /// Nothing taught yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// A run of `sim`, taught: a copy of the kept one when `sim` is its scene.
    pub(crate) fn run_of(&mut self, sim: &Simulation) -> Result<(Run, Taught), SimError> {
        if let Some((run, taught)) = &self.kept {
            if same_scene(run.sim.config(), sim.config()) {
                return Ok((run.clone().for_controller_of(sim), taught.clone()));
            }
        }
        let mut run = Run::prepare(sim)?;
        let taught = run.teach()?;
        self.teaches += 1;
        self.kept = Some((run.clone(), taught.clone()));
        Ok((run, taught))
    }

    /// How many runs taught for themselves (the others started from a copy).
    pub fn teaches(&self) -> usize {
        self.teaches
    }
}

/// Whether two configurations differ at most in their controller (the law,
/// its gains, its belief of the depth) and the warnings of its validation:
/// what teaching never reads.
fn same_scene(taught: &servo_scenario::Config, next: &servo_scenario::Config) -> bool {
    let mut next = next.clone();
    next.controller = taught.controller.clone();
    next.warnings = taught.warnings.clone();
    *taught == next
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulation::StopFlag;
    use crate::test_support::{load, without_timing};

    /// Runs `second` alone, then `first` and `second` from one [`SharedTeach`];
    /// asserts that the two runs of `second` agree in every number and
    /// returns how many of the shared runs taught.
    fn teaches_sharing(first: &Simulation, second: &Simulation) -> usize {
        let (mut teach, stop) = (SharedTeach::new(), StopFlag::new());
        let alone = second.run_default(&mut [], &stop).unwrap();
        assert!(
            alone.sim_time_s > 1.0,
            "the run servoes: {:?}",
            alone.stop_reason
        );
        first
            .run_default_sharing(&mut teach, &mut [], &stop)
            .unwrap();
        let shared = second
            .run_default_sharing(&mut teach, &mut [], &stop)
            .unwrap();
        assert_eq!(without_timing(&shared), without_timing(&alone));
        teach.teaches()
    }

    /// The scene's random streams all run: pixel noise, outliers and drops
    /// during teaching and after it, on the Rapier arm.
    const NOISY: [&str; 4] = [
        "duration_s=6.0",
        "camera.outlier_probability=0.05",
        "camera.drop_probability=0.1",
        "camera.latency_frames=1",
    ];

    fn with_law<'a>(law: &[&'a str]) -> Vec<&'a str> {
        NOISY.iter().copied().chain(law.iter().copied()).collect()
    }

    #[test]
    fn a_law_started_from_another_laws_teach_runs_as_if_it_had_taught() {
        let classic = load(
            "default",
            &with_law(&["controller.name=\"classic\"", "controller.z_guess_m=0.5"]),
        );
        let robust = load("default", &with_law(&["controller.k_v=0.5"]));
        assert_eq!(
            teaches_sharing(&classic, &robust),
            1,
            "robust starts from classic's teach"
        );
    }

    /// The certified gains soft-start their twist; a law taught after them
    /// must not inherit the ramp (before, every law of a map case after the
    /// certified one ran with its 40-frame soft start).
    #[test]
    fn a_law_started_from_a_certified_laws_teach_keeps_its_own_start() {
        let certified = load("default", &with_law(&["controller.gains=\"certified\""]));
        let given = load("default", &with_law(&[]));
        assert!(certified.soft_start().frames > 1 && given.soft_start().frames == 1);
        assert_eq!(teaches_sharing(&certified, &given), 1);
        assert_eq!(teaches_sharing(&given, &certified), 1);
    }

    #[test]
    fn a_rendered_camera_started_from_a_shared_teach_runs_as_if_it_had_taught() {
        let first = load("rendered", &["duration_s=1.5", "controller.k_w=0.5"]);
        let second = load("rendered", &["duration_s=1.5"]);
        assert_eq!(teaches_sharing(&first, &second), 1);
    }

    #[test]
    fn another_scene_teaches_for_itself() {
        let first = load("default", &with_law(&[]));
        let turned = load("default", &with_law(&["mount.angle_deg=30.0"]));
        assert_eq!(
            teaches_sharing(&first, &turned),
            2,
            "a mount the first run did not have is taught again"
        );
    }
}
