//! Actuate and advance: the period's physics steps, each one a servo update
//! (the commanded joint velocities rate-limited and integrated into the
//! reference the joint motors track) followed by a Rapier step. A following
//! error stops the period at the step where it appears, as a fault; a link
//! touching the plate at the end of the period is a `collision` fault.

use super::run::Run;
use crate::plant::{StepFault, StepFaultKind, StepWatcher};
use crate::sensor::ExposedInstant;
use crate::summary::{Fault, FaultKind};

impl Run {
    /// Advances the camera period that starts at `t_frame`, each physics step
    /// shown to `watcher`. Returns the servo time after the last step, or the
    /// fault that cut the period short (or the collision at its end), whose
    /// time is the servo time it stopped at.
    pub(crate) fn actuate(
        &mut self,
        t_frame: f64,
        watcher: &mut dyn StepWatcher,
    ) -> Result<f64, Fault> {
        let result = self.advance_exposing(t_frame, watcher);
        let steps = match &result {
            Ok(()) => self.steps_per_frame,
            Err(fault) => fault.steps_done,
        };
        let time = t_frame + steps as f64 * self.dt;
        let Err(fault) = result else {
            return match self.plant.plate_contact() {
                None => Ok(time),
                Some(link) => Err(Fault {
                    kind: FaultKind::Collision,
                    time_s: time,
                    detail: format!(
                        "link `{}` touches the target plate",
                        self.sim.robot.links[link].name
                    ),
                }),
            };
        };
        let name = |joint: usize| &self.sim.chain.chain.joints()[joint].name;
        Err(match fault.kind {
            StepFaultKind::Following(error) => Fault {
                kind: FaultKind::FollowingError,
                time_s: time,
                detail: format!(
                    "joint `{}`: |q_ref - q| = {:.4} rad above {}",
                    name(error.joint),
                    error.error_rad,
                    self.sim.config().servo.following_error_rad
                ),
            },
            StepFaultKind::JointSpeed {
                joint,
                speed_rad_s,
                limit_rad_s,
            } => Fault {
                kind: FaultKind::JointSpeed,
                time_s: time,
                detail: format!(
                    "joint `{}`: |qdot| = {speed_rad_s:.4} rad/s above its limit {limit_rad_s} rad/s",
                    name(joint)
                ),
            },
        })
    }

    /// The period's physics steps, keeping in `exposure_path` the states of
    /// the next frame's exposure, which ends with the period: from the last
    /// state at or before its start to the one before the capture. The steps
    /// are the same with and without an exposure (the plant steps one at a
    /// time either way).
    fn advance_exposing(
        &mut self,
        t_frame: f64,
        watcher: &mut dyn StepWatcher,
    ) -> Result<(), StepFault> {
        self.exposure_path.clear();
        let steps = self.steps_per_frame;
        if self.exposure_steps == 0 {
            return self.plant.advance(steps, self.dt, watcher);
        }
        let first = steps - self.exposure_steps;
        let mut done = 0;
        while done < steps {
            let n = if done < first { first - done } else { 1 };
            if done >= first {
                self.exposure_path.push(ExposedInstant {
                    time_s: t_frame + done as f64 * self.dt,
                    camera_pose: self.camera_pose(),
                    link_poses: self.plant.link_poses(),
                });
            }
            self.plant
                .advance(n, self.dt, watcher)
                .map_err(|mut fault| {
                    fault.steps_done += done;
                    fault
                })?;
            done += n;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;
    use servo_control::EndEffectorTwist;

    use super::super::teach::Unwatched;
    use super::*;

    #[test]
    fn an_exposure_keeps_its_window_s_states_and_leaves_the_steps_unchanged() {
        let sim = crate::test_support::load("rendered", &["camera.exposure_s=0.008"]);
        let mut exposing = Run::prepare(&sim).unwrap();
        assert_eq!(exposing.exposure_steps, 4, "8 ms of 2 ms steps");
        let mut instant = exposing.clone();
        instant.exposure_steps = 0;
        let mut stepped = exposing.clone();
        let twist = EndEffectorTwist {
            linear: Vector3::new(0.02, -0.01, 0.01),
            angular: Vector3::new(0.0, 0.05, 0.02),
        };
        for run in [&mut exposing, &mut instant, &mut stepped] {
            run.plant.start_servoing();
            run.plant.resolve_rates(&twist).unwrap();
        }
        exposing.actuate(0.0, &mut Unwatched).unwrap();
        instant.actuate(0.0, &mut Unwatched).unwrap();
        assert_eq!(
            exposing.camera_pose(),
            instant.camera_pose(),
            "the same steps"
        );
        assert!(instant.exposure_path.is_empty());
        // 16 steps: the exposure ends at 32 ms; its states from 24 ms (the
        // window's start) to 30 ms, the capture's being the run's own.
        let times: Vec<f64> = exposing.exposure_path.iter().map(|s| s.time_s).collect();
        assert_eq!(times.len(), 4);
        for (t, expected) in times.iter().zip([0.024, 0.026, 0.028, 0.030]) {
            assert!((t - expected).abs() < 1e-12, "{times:?}");
        }
        stepped
            .plant
            .advance(12, stepped.dt, &mut Unwatched)
            .unwrap();
        assert_eq!(exposing.exposure_path[0].camera_pose, stepped.camera_pose());
        assert_eq!(
            exposing.exposure_path[0].link_poses,
            stepped.plant.link_poses()
        );
        assert_ne!(
            exposing.exposure_path[0].camera_pose,
            exposing.camera_pose(),
            "the camera moved meanwhile"
        );
    }

    /// Servoing starts where the servos held the arm: taught and settled at
    /// the start, a zero twist leaves it still. Restarting the reference at
    /// the measured position dropped the spring's offset against gravity, and
    /// the shoulder sagged at 0.03 rad/s over the first frames (tried).
    #[test]
    fn servoing_starts_from_the_held_arm_without_a_sag() {
        let sim = crate::test_support::load("default", &[]);
        let mut run = Run::prepare(&sim).unwrap();
        run.teach().unwrap();
        let still = run.plant.joint_state().unwrap().qdot;
        assert!(still.iter().all(|v| v.abs() < 1e-6), "{still:?}");
        run.plant.start_servoing();
        run.plant
            .resolve_rates(&EndEffectorTwist::default())
            .unwrap();
        let mut fastest = 0.0f64;
        for frame in 0..5 {
            run.actuate(frame as f64 * run.period, &mut Unwatched)
                .unwrap();
            let qdot = run.plant.joint_state().unwrap().qdot;
            fastest = qdot.iter().fold(fastest, |m, v| m.max(v.abs()));
        }
        assert!(fastest < 1e-5, "the arm moved at {fastest} rad/s");
    }
}
