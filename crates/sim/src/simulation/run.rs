//! One run's state: the plant, the camera and the scene it sees. Stage files
//! (`capture.rs`, `perceive.rs`, ...) add methods to [`Run`]; the values they
//! hand each other are in `tick.rs`.

use nalgebra::Isometry3;
use servo_control::{EndEffectorTwist, SoftStart};
use servo_dynamics::{Backstepping, ComputedTorque, IntegralReference};
use servo_kinematics::JointKind;
use servo_scenario::{Mode, TorqueLaw};

use super::error::SimError;
use super::resolved::Simulation;
use crate::plant::torque::{BacksteppingState, JointTorqueLaw, TorquePlant};
use crate::plant::{ArmPlant, FlangePlant, Plant};
use crate::sensor::{self, CameraStream, Delivery, ExposedInstant, Sensor};

/// One run's state. A clone continues exactly as the original would.
#[derive(Clone)]
pub(crate) struct Run {
    /// The resolved scenario (a cheap handle: the robot and the scenario are shared).
    pub sim: Simulation,
    pub plant: Box<dyn Plant + Send>,
    /// The camera: projected points or a rendered image, with the links it sees.
    pub sensor: Box<dyn Sensor>,
    /// The camera's random stream (point effects, then drops).
    pub camera_stream: CameraStream,
    /// Latency and drops between capture and the controller.
    pub delivery: Delivery,
    pub dt: f64,
    pub steps_per_frame: usize,
    pub period: f64,
    /// The twist in force (held on a dropped or rejected frame).
    pub twist: EndEffectorTwist,
    /// The soft start the certificate requires (`command.rs`).
    pub soft_start: SoftStart,
    /// Twists the controller has answered so far (the soft start's clock).
    pub commanded_frames: usize,
    /// Since when sigma_min has been below the singularity threshold.
    pub singular_since: Option<f64>,
    /// Consecutive frames the tracker rejected.
    pub rejected_in_a_row: usize,
    /// Physics steps an exposure spans (`camera.exposure_s`, rounded up).
    pub exposure_steps: usize,
    /// The states of the next frame's exposure so far (`Exposure::during`).
    pub exposure_path: Vec<ExposedInstant>,
}

impl Run {
    pub(crate) fn prepare(sim: &Simulation) -> Result<Run, SimError> {
        let config = sim.config();
        let dt = config.physics.dt_s;
        let plant: Box<dyn Plant + Send> = match config.mode {
            Mode::Dynamic => Box::new(arm_plant(sim)?),
            Mode::Torque => Box::new(torque_plant(sim)?),
            Mode::Kinematic => Box::new(
                FlangePlant::new(sim.chain.chain.clone(), &sim.desired_q).map_err(|e| {
                    SimError::Placement {
                        key: "desired".into(),
                        message: e.to_string(),
                    }
                })?,
            ),
        };
        let steps_per_frame = config.steps_per_frame();
        Ok(Run {
            sim: sim.clone(),
            plant,
            sensor: sensor::for_scenario(config, &sim.robot, sim.tip)?,
            camera_stream: sensor::stream_of(config),
            delivery: Delivery::new(
                config.camera.imperfections.latency_frames,
                config.camera.imperfections.drop_probability,
            ),
            dt,
            steps_per_frame,
            period: steps_per_frame as f64 * dt,
            twist: EndEffectorTwist::default(),
            soft_start: sim.soft_start(),
            commanded_frames: 0,
            singular_since: None,
            rejected_in_a_row: 0,
            // Less a nanosecond's share: 8 ms of 2 ms steps are 4 steps, not 5.
            exposure_steps: ((config.camera.formation.exposure_s / dt - 1e-9)
                .ceil()
                .max(0.0) as usize)
                .min(steps_per_frame),
            exposure_path: Vec::new(),
        })
    }

    /// This run (taught, not yet servoing) continued for `sim`, whose scene
    /// is this run's and whose controller may differ: what the controller
    /// decides, the soft start, is `sim`'s.
    pub(crate) fn for_controller_of(self, sim: &Simulation) -> Run {
        Run {
            sim: sim.clone(),
            soft_start: sim.soft_start(),
            ..self
        }
    }

    /// The true camera pose.
    pub(crate) fn camera_pose(&self) -> Isometry3<f64> {
        self.plant.flange_pose() * self.sim.config().mount
    }
}

fn arm_plant(sim: &Simulation) -> Result<ArmPlant, SimError> {
    let (world, servos) = sim.arm_at_desired()?;
    Ok(ArmPlant::new(world, servos, sim.resolved_rate()?))
}

/// The arm at the torque interface: `[torque]`'s law on the believed model.
fn torque_plant(sim: &Simulation) -> Result<TorquePlant, SimError> {
    let control = sim
        .config()
        .torque
        .expect("validation gives mode = \"torque\" its [torque] settings");
    let law = match control.law {
        TorqueLaw::ComputedTorque => JointTorqueLaw::Computed(
            ComputedTorque::new(sim.believed_dynamics()?, control.tracking_gain_per_s)
                .expect("validation checks the gain"),
        ),
        TorqueLaw::Backstepping => {
            let gains = control
                .backstepping
                .expect("validation gives the backstepping law its gains")
                .gains;
            let config = sim.config();
            let law =
                Backstepping::new(sim.believed_dynamics()?, gains, config.ik).map_err(|e| {
                    SimError::Placement {
                        key: "torque.law".into(),
                        message: e.to_string(),
                    }
                })?;
            JointTorqueLaw::Backstepping(Box::new(BacksteppingState::new(
                law,
                config.camera_period_s(),
                sim.true_dynamics()?,
            )))
        }
    };
    let joints = sim.chain.chain.joints();
    if let Some(joint) = joints.iter().find(|j| j.kind == JointKind::Prismatic) {
        return Err(SimError::Placement {
            key: "mode".into(),
            message: format!(
                "the torque interface drives revolute joints only, and joint `{}` is prismatic; use mode = \"dynamic\" (the velocity interface) for this robot",
                joint.name
            ),
        });
    }
    let integral = IntegralReference::new(control.integral_gain_per_s, joints.len())
        .expect("validation checks the gain");
    Ok(TorquePlant::new(arm_plant(sim)?, law, integral))
}
