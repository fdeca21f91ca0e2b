//! The plant: what the loop drives. One interface, so that no stage of the
//! tick matches on the kind of plant (ViSP's `vpRobot::setVelocity` is the model).
//!
//! - [`ArmPlant`]: the Rapier arm, its joint servos and the resolved-rate IK.
//! - [`FlangePlant`]: the ideal flange of the kinematic mode, moved exactly as
//!   commanded (the base-frame twist integrated on SE(3) over each physics
//!   step); no dynamics, no IK, no occlusion.
//!
//! - [`torque::TorquePlant`]: the same arm driven by joint torques.
//!
//! The arm's pieces live beside it: [`world`] (the Rapier multibody world) and
//! [`servo`] (the velocity-interface joint servos).

pub mod servo;
pub mod torque;
pub mod world;

use nalgebra::{Isometry3, Rotation3, Vector6};
use servo_control::EndEffectorTwist;
use servo_dynamics::CouplingWeights;
use servo_kinematics::{LimitedBy, ResolvedRate, SerialChain};

use servo::{FollowingError, JointServos, MotorCommand};
use world::ArmWorld;

/// What the resolved-rate IK did with one twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateResolution {
    /// Uniform scale applied to the joint velocities (1 = unscaled).
    pub scale: f64,
    /// The limit that set the scale.
    pub limited_by: LimitedBy,
    /// Smallest singular value of the Jacobian.
    pub sigma_min: f64,
    /// sqrt(det(J J^T)).
    pub manipulability: f64,
    /// Damping of the least-squares solve (0 when undamped).
    pub damping: f64,
}

/// Measured joint state, base first.
#[derive(Debug, Clone, PartialEq)]
pub struct JointState {
    /// Encoder positions, rad.
    pub q: Vec<f64>,
    /// Encoder velocities, rad/s.
    pub qdot: Vec<f64>,
    /// The servo reference, rad.
    pub q_reference: Vec<f64>,
    /// The commanded velocities (IK output), rad/s.
    pub qdot_commanded: Vec<f64>,
    /// At the torque interface, each joint's last torque as the law asked
    /// for it, over its effort (beyond +-1 the effort clamped it); empty for
    /// a plant without torques.
    pub torque_ratios: Vec<f64>,
}

/// What stopped a physics step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepFaultKind {
    /// The servos lost the arm: the joint and its following error.
    Following(FollowingError),
    /// At the torque interface, a joint faster than its URDF speed limit.
    JointSpeed {
        /// Index of the joint in the chain.
        joint: usize,
        /// Its measured |qdot|, rad/s.
        speed_rad_s: f64,
        /// Its limit, rad/s.
        limit_rad_s: f64,
    },
}

/// A physics step failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepFault {
    /// What failed.
    pub kind: StepFaultKind,
    /// Physics steps completed before it, in this call.
    pub steps_done: usize,
}

/// What the evaluation learns of one step of the backstepping law
/// ([`torque::TorquePlant`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BacksteppingStep {
    /// `s^T M s / 2` on the true inertias, J.
    pub tracking_energy_j: f64,
    /// The law's IK was damped (near a singularity): outside the proof's case.
    pub ik_damped: bool,
}

/// Watches every physics step's measured joints (statistics of a run).
pub trait StepWatcher {
    /// Called after each physics step with the measured positions and velocities.
    fn after_step(&mut self, q: &[f64], qdot: &[f64]);

    /// Called after each physics step under the backstepping law, after
    /// [`StepWatcher::after_step`], with the true flange pose and the
    /// tracking energy on the true inertias: what the envelope of `V_total`
    /// is judged on. Evaluation only; the law never sees either.
    fn after_backstepping_step(&mut self, _flange: &Isometry3<f64>, _step: &BacksteppingStep) {}
}

/// The loop's view of the thing it moves. A clone is the same plant in the
/// same state, stepped on by itself (a teach shared between runs).
pub trait Plant: dyn_clone::DynClone {
    /// True flange pose in the world.
    fn flange_pose(&self) -> Isometry3<f64>;

    /// R_0 as a real controller knows it: the encoders through forward
    /// kinematics for the arm; exact for the ideal flange, which has no encoders.
    fn measured_flange_rotation(&self) -> Rotation3<f64>;

    /// The robot link (index) of a plant body that touches the plate, if any.
    fn plate_contact(&self) -> Option<usize>;

    /// Turns a base-frame twist into the command the next period follows;
    /// `None` for a plant that takes the twist as it is.
    fn resolve_rates(
        &mut self,
        twist: &EndEffectorTwist,
    ) -> Result<Option<RateResolution>, servo_kinematics::KinematicsError>;

    /// Advances `steps` physics steps of `dt` under the current command.
    fn advance(
        &mut self,
        steps: usize,
        dt: f64,
        watcher: &mut dyn StepWatcher,
    ) -> Result<(), StepFault>;

    /// Safe stop: from now on hold the measured position (the arm) or stand
    /// still (the flange); later commands are ignored.
    fn hold(&mut self);

    /// Servoing starts: the servos follow commands from where they hold the arm.
    fn start_servoing(&mut self);

    /// Places the plant at joint positions `q`, at rest, held there.
    fn place(&mut self, q: &[f64]);

    /// Measured joint state; `None` for a plant without joints.
    fn joint_state(&self) -> Option<JointState>;

    /// True poses of the simulated robot links, `(robot link index, pose)`.
    fn link_poses(&self) -> Vec<(usize, Isometry3<f64>)>;

    /// The largest |tau_i| / effort_i a torque law asked for so far; `None`
    /// for a plant without one.
    fn max_torque_ratio(&self) -> Option<f64> {
        None
    }

    /// How the velocity servos tracked the commands so far; `None` for a
    /// plant whose commands do not go through them while servoing.
    fn servo_activity(&self) -> Option<servo::ServoActivity> {
        None
    }

    /// The robust law's coupling weights at the latest measurement, for a
    /// torque law that dominates that coupling (backstepping); a plant whose
    /// law does not use them has nothing to do with them.
    fn measured_coupling(&mut self, _weights: CouplingWeights) {}
}

dyn_clone::clone_trait_object!(Plant);

/// The Rapier arm behind its joint servos and the resolved-rate IK.
#[derive(Clone)]
pub struct ArmPlant {
    world: Box<ArmWorld>,
    servos: JointServos,
    ik: ResolvedRate,
    chain: SerialChain,
    qdot_command: Vec<f64>,
    motor_commands: Vec<MotorCommand>,
}

impl ArmPlant {
    /// An arm world with its servos and IK, holding its current position.
    pub fn new(world: ArmWorld, servos: JointServos, ik: ResolvedRate) -> Self {
        let dof = world.dof();
        let chain = ik.chain().clone();
        Self {
            world: Box::new(world),
            servos,
            ik,
            chain,
            qdot_command: vec![0.0; dof],
            motor_commands: Vec::with_capacity(dof),
        }
    }
}

impl Plant for ArmPlant {
    fn flange_pose(&self) -> Isometry3<f64> {
        self.world.tip_pose()
    }

    fn measured_flange_rotation(&self) -> Rotation3<f64> {
        self.chain
            .tip_pose(&self.world.positions())
            .expect("the world is built from this chain: the joint counts agree")
            .rotation
            .to_rotation_matrix()
    }

    fn plate_contact(&self) -> Option<usize> {
        self.world.plate_contact()
    }

    fn resolve_rates(
        &mut self,
        twist: &EndEffectorTwist,
    ) -> Result<Option<RateResolution>, servo_kinematics::KinematicsError> {
        let (v, w) = (twist.linear, twist.angular);
        let twist6 = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
        let solution = self.ik.solve(&self.world.positions(), &twist6)?;
        self.qdot_command.copy_from_slice(solution.qdot);
        Ok(Some(RateResolution {
            scale: solution.scale,
            limited_by: solution.limited_by,
            sigma_min: solution.measures.sigma_min,
            manipulability: solution.measures.manipulability,
            damping: solution.lambda,
        }))
    }

    fn advance(
        &mut self,
        steps: usize,
        dt: f64,
        watcher: &mut dyn StepWatcher,
    ) -> Result<(), StepFault> {
        for steps_done in 0..steps {
            let q = self.world.positions();
            if let Some(error) =
                self.servos
                    .step(&self.qdot_command, &q, dt, &mut self.motor_commands)
            {
                return Err(StepFault {
                    kind: StepFaultKind::Following(error),
                    steps_done,
                });
            }
            self.world.set_motors(&self.motor_commands);
            self.world.step();
            watcher.after_step(&self.world.positions(), &self.world.velocities());
        }
        Ok(())
    }

    fn servo_activity(&self) -> Option<servo::ServoActivity> {
        Some(self.servos.activity())
    }

    fn hold(&mut self) {
        self.servos.hold(&self.world.positions());
        self.qdot_command.fill(0.0);
    }

    fn start_servoing(&mut self) {
        self.servos.release(&self.world.positions());
    }

    fn place(&mut self, q: &[f64]) {
        self.world.set_positions(q);
        self.servos.hold(q);
        self.qdot_command.fill(0.0);
    }

    fn joint_state(&self) -> Option<JointState> {
        Some(JointState {
            q: self.world.positions(),
            qdot: self.world.velocities(),
            q_reference: self.servos.reference().to_vec(),
            qdot_commanded: self.qdot_command.clone(),
            torque_ratios: Vec::new(),
        })
    }

    fn link_poses(&self) -> Vec<(usize, Isometry3<f64>)> {
        self.world.link_poses()
    }
}

/// The ideal flange of the kinematic mode.
#[derive(Clone)]
pub struct FlangePlant {
    chain: SerialChain,
    flange: Isometry3<f64>,
    twist: EndEffectorTwist,
    holding: bool,
}

impl FlangePlant {
    /// The flange at the chain's tip pose for `q`.
    pub fn new(chain: SerialChain, q: &[f64]) -> Result<Self, servo_kinematics::KinematicsError> {
        let flange = chain.tip_pose(q)?;
        Ok(Self {
            chain,
            flange,
            twist: EndEffectorTwist::default(),
            holding: true,
        })
    }
}

impl Plant for FlangePlant {
    fn flange_pose(&self) -> Isometry3<f64> {
        self.flange
    }

    fn measured_flange_rotation(&self) -> Rotation3<f64> {
        self.flange.rotation.to_rotation_matrix()
    }

    fn plate_contact(&self) -> Option<usize> {
        None
    }

    fn resolve_rates(
        &mut self,
        twist: &EndEffectorTwist,
    ) -> Result<Option<RateResolution>, servo_kinematics::KinematicsError> {
        if !self.holding {
            self.twist = *twist;
        }
        Ok(None)
    }

    fn advance(
        &mut self,
        steps: usize,
        dt: f64,
        _watcher: &mut dyn StepWatcher,
    ) -> Result<(), StepFault> {
        for _ in 0..steps {
            self.flange = servo_geometry::integrate_world_twist(
                &self.flange,
                &self.twist.linear,
                &self.twist.angular,
                dt,
            );
        }
        Ok(())
    }

    fn hold(&mut self) {
        self.twist = EndEffectorTwist::default();
        self.holding = true;
    }

    fn start_servoing(&mut self) {
        self.holding = false;
    }

    fn place(&mut self, q: &[f64]) {
        self.flange = self
            .chain
            .tip_pose(q)
            .expect("placements are checked against this chain when the simulation is set up");
        self.twist = EndEffectorTwist::default();
        self.holding = true;
    }

    fn joint_state(&self) -> Option<JointState> {
        None
    }

    fn link_poses(&self) -> Vec<(usize, Isometry3<f64>)> {
        Vec::new()
    }
}
