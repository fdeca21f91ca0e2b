//! The robust law's gain check with the joint servos (issue 21, item 2;
//! docs/control-servos.md). At the velocity interface the servos stand
//! between the twist and the arm, and their model needs the robot: the speed
//! limits of the URDF, the believed link inertia, and the `[servo]` table. So
//! the check that includes them runs here, where the robot is loaded, and
//! `gains = "certified"` is resolved here for this mode (the scenario layer's
//! camera-only resolution stays for the kinematic and torque interfaces,
//! which have no servos).

use std::sync::Arc;

use servo_control::{LoopTiming, Robust25D, RobustConfig, ServoActuator, ServoResponse, SoftStart};
use servo_scenario::validate::controller_warning;
use servo_scenario::{Law, LawName, Mode};

use super::error::SimError;
use super::resolved::Simulation;

impl Simulation {
    /// The joint servos as the gain check models them, from what the user
    /// states: the `[servo]` gains and acceleration limits, the URDF's speed
    /// limits, and the believed mass matrix's diagonal (the largest at the
    /// taught and the start configurations, which the encoders read before
    /// the run). `soft_start` says whether the plant ramps the twist in.
    pub fn servo_actuator(&self, soft_start: bool) -> Result<ServoActuator, SimError> {
        let servo = &self.config().servo;
        let model = self.believed_dynamics()?;
        let mut inertia = vec![0.0f64; self.chain.chain.dof()];
        for q in [&self.desired_q, &self.initial_q] {
            let m = model.mass_matrix(q).map_err(|e| SimError::Placement {
                key: "dynamics.believed".into(),
                message: e.to_string(),
            })?;
            for (i, slot) in inertia.iter_mut().enumerate() {
                *slot = slot.max(m[(i, i)]);
            }
        }
        let responses: Vec<ServoResponse> = inertia
            .iter()
            .enumerate()
            .map(|(i, &inertia)| ServoResponse {
                inertia,
                stiffness: servo.stiffness_nm_per_rad[i],
                damping: servo.damping_nms_per_rad[i],
            })
            .collect();
        let speed_limits: Vec<f64> = self
            .chain
            .chain
            .joints()
            .iter()
            .map(|j| j.limits.velocity)
            .collect();
        Ok(ServoActuator::of_joints(
            &responses,
            &servo.max_acceleration_rad_s2,
            &speed_limits,
            soft_start,
        )
        .expect("a chain has joints"))
    }

    /// At the velocity interface, the robust law's check again with the
    /// servos in it: certified gains are chosen with them (and get the soft
    /// start they need), given gains are judged by them (never refused: the
    /// summary's coverage says what holds).
    pub(super) fn check_gains_with_servos(&mut self) -> Result<(), SimError> {
        let config = self.config();
        let Law::Robust(law) = &config.controller.law else {
            return Ok(());
        };
        if config.mode != Mode::Dynamic {
            return Ok(());
        }
        let certified = config.controller.certified_gains;
        let mut sampled = law
            .config()
            .sampled
            .expect("a scenario's robust law is checked for its camera");
        sampled.servos = Some(self.servo_actuator(certified)?);
        let law = if certified {
            Robust25D::certified(law.config().bounds, sampled, law.config().reference).map_err(
                |e| SimError::Placement {
                    key: "controller.gains".into(),
                    message: format!("no certified gains with the servos in the check: {e}"),
                },
            )?
        } else {
            Robust25D::new(RobustConfig {
                sampled: Some(sampled),
                ..*law.config()
            })?
        };
        // The warnings of the law checked without the servos give way to this one's.
        let warning = |w: &String| controller_warning(LawName::Robust, w);
        let stale: Vec<String> = self.robust_warnings().iter().map(warning).collect();
        let mut loaded = (*self.loaded).clone();
        loaded.config.warnings.retain(|w| !stale.contains(w));
        loaded
            .config
            .warnings
            .extend(law.certificate().warnings.iter().map(warning));
        loaded.config.controller.law = Law::Robust(law);
        self.loaded = Arc::new(loaded);
        Ok(())
    }

    /// The robust law's own warnings, as its certificate gives them.
    fn robust_warnings(&self) -> Vec<String> {
        match &self.config().controller.law {
            Law::Robust(law) => law.certificate().warnings.clone(),
            _ => Vec::new(),
        }
    }

    /// The soft start the certificate requires of the plant: certified gains
    /// at the velocity interface ramp their twist in; everything else starts
    /// at once.
    pub(crate) fn soft_start(&self) -> SoftStart {
        let frames = match &self.config().controller.law {
            Law::Robust(law) => law
                .config()
                .sampled
                .and_then(|s| s.servos)
                .filter(|servos| servos.soft_start)
                .and_then(|_| law.certificate().sampled)
                .and_then(|margins| margins.servos)
                .and_then(|servos| servos.soft_start_frames),
            _ => None,
        };
        SoftStart {
            frames: frames.unwrap_or(1),
        }
    }

    /// The timing of this run's loop, which the envelope of the true `V(t)`
    /// needs (`LoopTiming`): the camera's period and real latency, the
    /// modelled servos' lag, and the soft start.
    pub(crate) fn loop_timing(&self, period_s: f64) -> LoopTiming {
        let config = self.config();
        let servo_lag_s = match &config.controller.law {
            Law::Robust(law) => law
                .config()
                .sampled
                .and_then(|s| s.servos)
                .map_or(0.0, |servos| servos.response.lag_s()),
            _ => 0.0,
        };
        LoopTiming::sampled(
            period_s,
            config.camera.imperfections.latency_frames,
            servo_lag_s,
            self.soft_start(),
        )
    }
}
