//! The arm at the torque interface: at every physics step a joint-torque law
//! reads the encoders and commands torques on the believed dynamics model,
//! clamped to the URDF's efforts; the joint motors are off. Computed torque
//! tracks the resolved-rate IK's joint velocities for each twist; the
//! backstepping law ramps the twist in over each camera period and resolves
//! it itself, every step (docs/control-backstepping.md). Holding (the settle
//! before servoing, the safe stop) is the velocity servos' position hold,
//! motors on, as in [`super::ArmPlant`].

use nalgebra::{DVector, Isometry3, Rotation3, Vector6};
use servo_control::EndEffectorTwist;
use servo_dynamics::{
    Backstepping, ChainDynamics, ComputedTorque, CouplingWeights, IntegralReference, TwistRamp,
};

use super::{
    ArmPlant, BacksteppingStep, JointState, Plant, RateResolution, StepFault, StepFaultKind,
    StepWatcher,
};

/// A joint-torque law with what it keeps between steps.
#[derive(Clone)]
pub enum JointTorqueLaw {
    /// Computed torque on the IK's joint rates of each twist.
    Computed(ComputedTorque),
    /// Backstepping of the robust law on the ramped twist.
    Backstepping(Box<BacksteppingState>),
}

/// The backstepping law, its ramp and the weights of the last measurement.
#[derive(Clone)]
pub struct BacksteppingState {
    law: Backstepping,
    ramp: TwistRamp,
    /// `None` until the first measurement: the twist is zero until then.
    weights: Option<CouplingWeights>,
    /// The true model, for the evaluation's tracking energy only.
    truth: ChainDynamics,
}

impl BacksteppingState {
    /// `law` with its twist ramped over `camera_period_s`; `truth` (the
    /// simulated arm's own inertias) scores the run and never reaches the law.
    pub fn new(law: Backstepping, camera_period_s: f64, truth: ChainDynamics) -> Self {
        Self {
            law,
            ramp: TwistRamp::new(camera_period_s).expect("the camera period is validated > 0"),
            weights: None,
            truth,
        }
    }
}

/// The Rapier arm driven by joint torques.
#[derive(Clone)]
pub struct TorquePlant {
    /// The arm, its servos (for holding) and its IK.
    arm: ArmPlant,
    law: JointTorqueLaw,
    /// Integral action on the law's joint-velocity reference (gain 0: none).
    integral: IntegralReference,
    /// Per joint: the URDF effort, N m; and speed limit, rad/s.
    efforts: Vec<f64>,
    speed_limits: Vec<f64>,
    servoing: bool,
    /// Servo time since servoing started, s.
    clock_s: f64,
    /// The largest |tau_i| / effort_i the law asked for (before the clamp).
    max_torque_ratio: f64,
    /// The last step's tau_i / effort_i as asked, and the torques applied.
    torque_ratios: Vec<f64>,
    torques: Vec<f64>,
    /// The joint velocities the backstepping law tracked at the last step.
    qdot_reference: Vec<f64>,
}

impl TorquePlant {
    /// `arm` driven by `law` with `integral` action once servoing starts;
    /// holding until then.
    pub fn new(arm: ArmPlant, law: JointTorqueLaw, integral: IntegralReference) -> Self {
        let joints = arm.chain.joints();
        let efforts = joints
            .iter()
            .map(|j| j.limits.effort.unwrap_or(f64::INFINITY))
            .collect();
        let speed_limits = joints.iter().map(|j| j.limits.velocity).collect();
        let dof = joints.len();
        Self {
            arm,
            law,
            integral,
            efforts,
            speed_limits,
            servoing: false,
            clock_s: 0.0,
            max_torque_ratio: 0.0,
            torque_ratios: vec![0.0; dof],
            torques: vec![0.0; dof],
            qdot_reference: vec![0.0; dof],
        }
    }

    /// Back to the servos' position hold at the measured position.
    fn hand_back(&mut self) {
        self.servoing = false;
        self.torques.fill(0.0);
        self.torque_ratios.fill(0.0);
        self.arm.world.apply_joint_torques(&self.torques);
        self.arm.world.set_motors_on(true);
    }

    /// The law's torques at the measured state, and for the evaluation what
    /// the backstepping law's step was; `q_d` moves on with the reference.
    fn law_torques(
        &mut self,
        q: &[f64],
        qdot: &[f64],
        dt: f64,
    ) -> (DVector<f64>, Option<BacksteppingStep>) {
        const FINITE: &str = "encoder readings, twists and IK rates are finite, one per joint";
        match &mut self.law {
            JointTorqueLaw::Computed(law) => {
                let qdot_d = DVector::from_column_slice(&self.arm.qdot_command);
                let (v_r, a_r) = self
                    .integral
                    .shape(q, qdot, &qdot_d, &DVector::zeros(q.len()));
                let torques = law
                    .torques(q, qdot, v_r.as_slice(), a_r.as_slice())
                    .expect(FINITE);
                self.integral.advance(qdot_d.as_slice(), dt);
                (torques, None)
            }
            JointTorqueLaw::Backstepping(state) => {
                // Before the first measurement the twist is zero, and these
                // weights only damp s the more.
                let weights = state
                    .weights
                    .unwrap_or(CouplingWeights::new(1.0, 0.0).expect("valid weights"));
                let (twist, rate) = state.ramp.at(self.clock_s);
                let (qdot_d, qddot_d, ik_damping) =
                    state.law.reference(q, qdot, &twist, &rate).expect(FINITE);
                let (v_r, a_r) = self.integral.shape(q, qdot, &qdot_d, &qddot_d);
                let torques = state
                    .law
                    .tracking_torques(q, qdot, &v_r, &a_r, &weights)
                    .expect(FINITE);
                self.qdot_reference.copy_from_slice(qdot_d.as_slice());
                self.integral.advance(qdot_d.as_slice(), dt);
                let s = DVector::from_column_slice(qdot) - &qdot_d;
                let mass = state.truth.mass_matrix(q).expect(FINITE);
                let evaluation = BacksteppingStep {
                    tracking_energy_j: 0.5 * s.dot(&(mass * &s)),
                    ik_damped: ik_damping > 0.0,
                };
                (torques, Some(evaluation))
            }
        }
    }

    /// One physics step under the law; a joint faster than its limit is a fault.
    fn step_torques(
        &mut self,
        dt: f64,
        watcher: &mut dyn StepWatcher,
    ) -> Result<(), StepFaultKind> {
        let q = self.arm.world.positions();
        let qdot = self.arm.world.velocities();
        if let Some((joint, speed)) = qdot
            .iter()
            .enumerate()
            .find(|&(i, v)| v.abs() > self.speed_limits[i])
        {
            return Err(StepFaultKind::JointSpeed {
                joint,
                speed_rad_s: speed.abs(),
                limit_rad_s: self.speed_limits[joint],
            });
        }
        let (torques, evaluation) = self.law_torques(&q, &qdot, dt);
        let joints = self.torques.iter_mut().zip(&mut self.torque_ratios);
        for (((out, ratio), tau), effort) in joints.zip(torques.iter()).zip(&self.efforts) {
            *ratio = tau / effort;
            self.max_torque_ratio = self.max_torque_ratio.max(ratio.abs());
            *out = tau.clamp(-effort, *effort);
        }
        self.arm.world.apply_joint_torques(&self.torques);
        self.arm.world.step();
        self.clock_s += dt;
        watcher.after_step(&self.arm.world.positions(), &self.arm.world.velocities());
        if let Some(step) = evaluation {
            // The energy of the state the torques were computed at, the pose
            // one physics step later: the envelope check's allowance.
            watcher.after_backstepping_step(&self.arm.flange_pose(), &step);
        }
        Ok(())
    }
}

impl Plant for TorquePlant {
    fn flange_pose(&self) -> Isometry3<f64> {
        self.arm.flange_pose()
    }

    fn measured_flange_rotation(&self) -> Rotation3<f64> {
        self.arm.measured_flange_rotation()
    }

    fn plate_contact(&self) -> Option<usize> {
        self.arm.plate_contact()
    }

    fn resolve_rates(
        &mut self,
        twist: &EndEffectorTwist,
    ) -> Result<Option<RateResolution>, servo_kinematics::KinematicsError> {
        // The IK's report (singularity, limits) for every law; computed
        // torque tracks its rates.
        let resolution = self.arm.resolve_rates(twist)?;
        if let (JointTorqueLaw::Backstepping(state), true) = (&mut self.law, self.servoing) {
            // The IK's uniform scale keeps the joint speeds within their
            // limits over the period; a positive scale of the twist slows
            // the visual loop's decrease but keeps its sign.
            let scale = resolution.map_or(1.0, |r| r.scale);
            let (v, w) = (twist.linear * scale, twist.angular * scale);
            state
                .ramp
                .retarget(self.clock_s, Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z));
        }
        Ok(resolution)
    }

    fn advance(
        &mut self,
        steps: usize,
        dt: f64,
        watcher: &mut dyn StepWatcher,
    ) -> Result<(), StepFault> {
        if !self.servoing {
            return self.arm.advance(steps, dt, watcher);
        }
        for steps_done in 0..steps {
            self.step_torques(dt, watcher)
                .map_err(|kind| StepFault { kind, steps_done })?;
        }
        Ok(())
    }

    fn hold(&mut self) {
        self.hand_back();
        self.arm.hold();
    }

    fn start_servoing(&mut self) {
        self.arm.start_servoing();
        self.arm.world.set_motors_on(false);
        self.servoing = true;
        self.integral.reset(&self.arm.world.positions());
        if let JointTorqueLaw::Backstepping(state) = &mut self.law {
            // From rest: the first twist ramps in from zero.
            state.ramp = TwistRamp::new(state.ramp.period_s()).expect("a valid period");
        }
    }

    fn place(&mut self, q: &[f64]) {
        self.hand_back();
        self.arm.place(q);
    }

    fn joint_state(&self) -> Option<JointState> {
        let mut state = self.arm.joint_state()?;
        if self.servoing {
            // No servo reference while torques drive the arm: the measured q.
            state.q_reference.clone_from(&state.q);
            if let JointTorqueLaw::Backstepping(_) = self.law {
                // The law resolves the ramped twist itself at every step.
                state.qdot_commanded.clone_from(&self.qdot_reference);
            }
        }
        state.torque_ratios.clone_from(&self.torque_ratios);
        Some(state)
    }

    fn link_poses(&self) -> Vec<(usize, Isometry3<f64>)> {
        self.arm.link_poses()
    }

    fn max_torque_ratio(&self) -> Option<f64> {
        Some(self.max_torque_ratio)
    }

    fn measured_coupling(&mut self, weights: CouplingWeights) {
        if let JointTorqueLaw::Backstepping(state) = &mut self.law {
            state.weights = Some(weights);
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::test_support::load;

    struct Unwatched;
    impl StepWatcher for Unwatched {
        fn after_step(&mut self, _q: &[f64], _qdot: &[f64]) {}
    }

    /// `default`'s arm at the torque interface, at its desired configuration,
    /// its believed model exact (the scenario states no error).
    fn plant() -> (TorquePlant, f64) {
        let sim = load("default", &["mode=\"torque\""]);
        let (world, servos) = sim.arm_at_desired().unwrap();
        let arm = ArmPlant::new(world, servos, sim.resolved_rate().unwrap());
        let gain = sim.config().torque.unwrap().tracking_gain_per_s;
        let law = ComputedTorque::new(sim.believed_dynamics().unwrap(), gain).unwrap();
        (
            TorquePlant::new(
                arm,
                JointTorqueLaw::Computed(law),
                IntegralReference::new(0.0, 6).unwrap(),
            ),
            sim.config().physics.dt_s,
        )
    }

    /// `torque-backstepping`'s arm under its law, at its desired configuration.
    fn backstepping_plant() -> (TorquePlant, f64) {
        let sim = load("torque-backstepping", &[]);
        let (world, servos) = sim.arm_at_desired().unwrap();
        let arm = ArmPlant::new(world, servos, sim.resolved_rate().unwrap());
        let config = sim.config();
        let gains = config.torque.unwrap().backstepping.unwrap().gains;
        let law = Backstepping::new(sim.believed_dynamics().unwrap(), gains, config.ik).unwrap();
        let state =
            BacksteppingState::new(law, config.camera_period_s(), sim.true_dynamics().unwrap());
        (
            TorquePlant::new(
                arm,
                JointTorqueLaw::Backstepping(Box::new(state)),
                IntegralReference::new(0.0, 6).unwrap(),
            ),
            config.physics.dt_s,
        )
    }

    fn twist() -> EndEffectorTwist {
        EndEffectorTwist {
            linear: Vector3::new(0.03, -0.02, 0.01),
            angular: Vector3::new(0.0, 0.1, -0.05),
        }
    }

    fn tracking_error(plant: &TorquePlant) -> f64 {
        let state = plant.joint_state().unwrap();
        state
            .qdot
            .iter()
            .zip(&state.qdot_commanded)
            .map(|(v, c)| (v - c).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_joints_track_the_ik_rates_at_the_gain() {
        // From rest onto a twist's joint rates: with an exact model the error
        // falls as e^(-k t) in the inertia metric; after 5 time constants of
        // k = 20 /s (0.25 s) it is under 2% of its start (e^-5 = 0.7%, the
        // rest for the encoders' one-step lag and the URDF's joint damping and
        // friction, which the model leaves out).
        let (mut plant, dt) = plant();
        plant.start_servoing();
        plant.resolve_rates(&twist()).unwrap();
        let start = tracking_error(&plant);
        let steps = (0.25 / dt).round() as usize;
        plant.advance(steps, dt, &mut Unwatched).unwrap();
        let end = tracking_error(&plant);
        assert!(start > 0.01, "a real step: {start} rad/s");
        assert!(end < 0.02 * start, "{end} rad/s left of {start}");
        let ratio = plant.max_torque_ratio().unwrap();
        assert!(ratio > 0.0 && ratio.is_finite(), "{ratio}");
    }

    #[test]
    fn a_joint_past_its_speed_limit_is_a_fault_at_that_step() {
        let (mut plant, dt) = plant();
        plant.speed_limits.fill(0.02);
        plant.start_servoing();
        plant.resolve_rates(&twist()).unwrap();
        let fault = plant.advance(500, dt, &mut Unwatched).unwrap_err();
        let StepFaultKind::JointSpeed {
            joint,
            speed_rad_s,
            limit_rad_s,
        } = fault.kind
        else {
            panic!("{fault:?}")
        };
        assert!(fault.steps_done < 500 && speed_rad_s > limit_rad_s);
        assert!(plant.joint_state().unwrap().qdot[joint].abs() > 0.02);
    }

    #[test]
    fn the_backstepping_law_ramps_in_the_ik_s_scaled_twist_and_keeps_the_speed_limits() {
        // Forty times the test twist asks for more than the joints' 3.14 rad/s:
        // the IK scales it, the law ramps the scaled twist in over the period
        // and tracks it, and no joint passes its limit.
        let (mut plant, dt) = backstepping_plant();
        plant.start_servoing();
        plant.measured_coupling(CouplingWeights::new(1.0, 0.7).unwrap());
        let fast = EndEffectorTwist {
            linear: twist().linear * 40.0,
            angular: twist().angular * 40.0,
        };
        let rates = plant.resolve_rates(&fast).unwrap().unwrap();
        assert!(
            rates.scale < 0.5,
            "the IK scales the twist: {}",
            rates.scale
        );
        let steps = (0.032 / dt).round() as usize;
        plant.advance(steps / 2, dt, &mut Unwatched).unwrap();
        let halfway = plant.joint_state().unwrap().qdot_commanded;
        plant.advance(3 * steps, dt, &mut Unwatched).unwrap();
        let state = plant.joint_state().unwrap();
        let ratio = |v: &[f64]| {
            v.iter()
                .zip(&plant.speed_limits)
                .map(|(v, l)| v.abs() / l)
                .fold(0.0, f64::max)
        };
        // Half way up the ramp (the reference of the last step taken, at
        // 7 of 16 steps), that share of the top, less the arm's motion since;
        // at its end the scaled twist's rates, within the limits.
        let top = ratio(&state.qdot_commanded);
        let share = (steps / 2 - 1) as f64 / steps as f64;
        assert!(
            (ratio(&halfway) / top - share).abs() < 0.02,
            "{} of {top}",
            ratio(&halfway)
        );
        assert!(top > 0.5 && top <= 1.0, "{top}");
        assert!(ratio(&state.qdot) <= 1.0, "measured {}", ratio(&state.qdot));
    }

    #[test]
    fn holding_hands_the_arm_back_to_the_servos() {
        // After torques moved it, a hold stops the arm: under 1e-3 rad/s
        // within a second, the motors on and the torques gone.
        let (mut plant, dt) = plant();
        plant.start_servoing();
        plant.resolve_rates(&twist()).unwrap();
        plant.advance(100, dt, &mut Unwatched).unwrap();
        assert!(tracking_error(&plant) < 0.05);
        plant.hold();
        plant
            .advance((1.0 / dt) as usize, dt, &mut Unwatched)
            .unwrap();
        let fastest = plant
            .joint_state()
            .unwrap()
            .qdot
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(fastest < 1e-3, "still moving at {fastest} rad/s");
    }
}
