//! Joint servos: the velocity interface of a real arm (DESIGN.md, "Simulation model").
//!
//! Each physics step the commanded joint velocity is rate-limited (an
//! acceleration limit, one scale for all joints so the direction is kept), integrated into a reference position clamped to the
//! joint limits, and tracked by a stiff PD through the joint's Rapier motor
//! (`ForceBased`, max force = URDF effort). The motor receives the reference
//! from the start of the step: Rapier's motor aims at `target + dt * velocity`,
//! so passing the advanced reference would put the joint a step ahead.
//!
//! Anti-windup: while the reference leads the measured position by the
//! effort's worth of spring, `K |q_ref - q| >= effort`, in the direction it is
//! running, it advances no faster than the joint did over the last step, so
//! the lead does not grow: a blocked joint's reference waits within
//! `effort / K` plus one step's advance of it, and the arm never jumps when
//! the load comes off. The rate-limited velocity state is kept and still
//! reaches the motor as its target velocity.
//!
//! Why this rule (docs/measurements/anti-windup.md has the figures): the earlier
//! one zeroed that velocity instead, so the limiter restarted it from rest;
//! with one solver iteration at 500 Hz the solver's own lag on a light wrist
//! link (2.3e-4 rad at rest against effort / K = 1.4e-4 rad) reads as
//! saturation, and the joint stalled (`near-singularity`: wrist 1 frozen
//! 9.7 deg from the goal). Holding the reference still while the lead is past
//! the bound let it move, but slower; bounding `q_ref + v dt` within
//! `q +- effort / K` acts in ordinary motion at 500 Hz (one step at 0.1 rad/s
//! is 2e-4 rad) and moved `default` and `mount-80` away from their 1 kHz
//! outcomes, which this rule reproduces. The impulse the motor applied would
//! judge saturation better, but Rapier 0.36 writes none back for multibody
//! joints. A safe stop holds the measured q.

use servo_kinematics::Joint;
use servo_scenario::ServoConfig;

/// Per-joint servo parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoParams {
    /// Spring on q_ref - q, N m/rad (N/m for a prismatic joint).
    pub stiffness: Vec<f64>,
    /// Damper on the velocity error, N m s/rad.
    pub damping: Vec<f64>,
    /// The reference's acceleration limit, rad/s^2.
    pub max_acceleration: Vec<f64>,
    /// Lower position limit the reference is clamped to, rad.
    pub lower: Vec<f64>,
    /// Upper position limit, rad.
    pub upper: Vec<f64>,
    /// Largest motor force (the URDF effort), N m.
    pub effort: Vec<f64>,
    /// |q_ref - q| above this is reported as a following error, rad.
    pub following_error: f64,
}

impl ServoParams {
    /// The scenario's servos on the chain's `joints`: their gains and
    /// acceleration limits from `servo`, position limits and efforts from the
    /// robot (a joint without an effort limit never saturates).
    pub fn from_config(servo: &ServoConfig, joints: &[Joint]) -> Self {
        ServoParams {
            stiffness: servo.stiffness_nm_per_rad.clone(),
            damping: servo.damping_nms_per_rad.clone(),
            max_acceleration: servo.max_acceleration_rad_s2.clone(),
            lower: joints.iter().map(|j| j.limits.lower).collect(),
            upper: joints.iter().map(|j| j.limits.upper).collect(),
            effort: joints
                .iter()
                .map(|j| j.limits.effort.unwrap_or(f64::INFINITY))
                .collect(),
            following_error: servo.following_error_rad,
        }
    }
}

/// A motor command for one joint: `(target position, target velocity, stiffness, damping)`.
pub type MotorCommand = (f64, f64, f64, f64);

/// A following error: the joint, and |q_ref - q|.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowingError {
    /// Index of the joint in the chain.
    pub joint: usize,
    /// |q_ref - q|, rad.
    pub error_rad: f64,
}

/// The servo state of all joints.
#[derive(Debug, Clone)]
pub struct JointServos {
    params: ServoParams,
    reference: Vec<f64>,
    reference_velocity: Vec<f64>,
    /// The measured q of the previous step (the joints' own advance, for the anti-windup).
    previous_q: Vec<f64>,
    holding: bool,
    activity: ServoActivity,
}

/// How often the servos tracked a command, and how often their acceleration
/// limit shaped it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServoActivity {
    /// Physics steps out of a hold (tracking a command).
    pub steps: u64,
    /// Of them, steps whose command change the acceleration limit cut.
    pub rate_limited_steps: u64,
}

impl JointServos {
    /// Servos holding `q` (the reference starts at the measured position).
    pub fn new(params: ServoParams, q: &[f64]) -> Self {
        let n = q.len();
        Self {
            params,
            reference: q.to_vec(),
            reference_velocity: vec![0.0; n],
            previous_q: q.to_vec(),
            holding: true,
            activity: ServoActivity::default(),
        }
    }

    /// Steps tracked and steps rate-limited so far.
    pub fn activity(&self) -> ServoActivity {
        self.activity
    }

    /// Leaves the hold and tracks commands from the reference held so far,
    /// at rest: the spring keeps the offset it holds the arm against gravity
    /// with, so the arm does not sag when servoing starts (restarting at the
    /// measured `q` would drop that offset: on `default` at 125 Hz the
    /// shoulder then moved at 0.03 rad/s over the first frames, raising V
    /// before any command acted).
    pub fn release(&mut self, q: &[f64]) {
        self.reference_velocity.fill(0.0);
        self.previous_q.copy_from_slice(q);
        self.holding = false;
    }

    /// Safe stop: hold the measured `q` from now on; later commands are ignored.
    pub fn hold(&mut self, q: &[f64]) {
        self.reference.copy_from_slice(q);
        self.reference_velocity.fill(0.0);
        self.previous_q.copy_from_slice(q);
        self.holding = true;
    }

    /// Whether the servos are in a safe stop (or have not started).
    pub fn is_holding(&self) -> bool {
        self.holding
    }

    /// The reference position q_ref.
    pub fn reference(&self) -> &[f64] {
        &self.reference
    }

    /// The rate-limited reference velocity.
    pub fn reference_velocity(&self) -> &[f64] {
        &self.reference_velocity
    }

    /// One physics step of `dt`: returns the motor commands for this step
    /// (the reference at its start) and advances the reference. `qdot_cmd` is
    /// ignored while holding. A following error is reported, not acted on:
    /// the caller decides (it is a fault).
    // One index walks the parameters, the reference and q together: clearer than a seven-way zip.
    #[allow(clippy::needless_range_loop)]
    pub fn step(
        &mut self,
        qdot_cmd: &[f64],
        q: &[f64],
        dt: f64,
        commands: &mut Vec<MotorCommand>,
    ) -> Option<FollowingError> {
        commands.clear();
        let p = &self.params;
        let n = self.reference.len();
        let holding = self.holding;
        let desired = |i: usize| if holding { 0.0 } else { qdot_cmd[i] };
        // One scale for every joint's velocity change, so that the joint
        // velocity moves straight from the old command to the new one and the
        // arm keeps the commanded direction while it accelerates.
        let excess = (0..n)
            .map(|i| (desired(i) - self.reference_velocity[i]).abs() / (p.max_acceleration[i] * dt))
            .fold(1.0, f64::max);
        if !holding {
            self.activity.steps += 1;
            // The limit binds when the change exceeds a step's worth (beyond round-off).
            self.activity.rate_limited_steps += u64::from(excess > 1.0 + 1e-9);
        }
        let mut worst: Option<FollowingError> = None;
        for i in 0..n {
            let mut velocity =
                self.reference_velocity[i] + (desired(i) - self.reference_velocity[i]) / excess;
            // Anti-windup: while the reference leads by the effort's worth of spring
            // (the spring term alone; the damping term would freeze a joint at rest that
            // is just being asked to move), it advances no faster than the joint did over
            // the last step, so the lead does not grow; its velocity state runs on.
            let spring = p.stiffness[i] * (self.reference[i] - q[i]);
            let saturated = spring.abs() >= p.effort[i] && spring * velocity > 0.0;
            let mut advance = velocity * dt;
            if saturated {
                let joint_advance = q[i] - self.previous_q[i];
                advance = if velocity > 0.0 {
                    advance.min(joint_advance.max(0.0))
                } else {
                    advance.max(joint_advance.min(0.0))
                };
            }
            let next = self.reference[i] + advance;
            // Clamp the reference to the limits over this step: at a limit it stops.
            let clamped = next.clamp(p.lower[i], p.upper[i]);
            if clamped != next {
                velocity = (clamped - self.reference[i]) / dt;
            }
            commands.push((self.reference[i], velocity, p.stiffness[i], p.damping[i]));
            self.reference_velocity[i] = velocity;
            self.reference[i] = clamped;

            let error = (self.reference[i] - q[i]).abs();
            if error > p.following_error && worst.is_none_or(|w| error > w.error_rad) {
                worst = Some(FollowingError {
                    joint: i,
                    error_rad: error,
                });
            }
        }
        self.previous_q.copy_from_slice(q);
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ServoParams {
        ServoParams {
            stiffness: vec![1e5, 1e5],
            damping: vec![2e3, 2e3],
            max_acceleration: vec![10.0, 10.0],
            lower: vec![-1.0, -1.0],
            upper: vec![1.0, 0.5],
            effort: vec![150.0, 28.0],
            following_error: 0.05,
        }
    }

    #[test]
    fn reference_starts_at_measured_q_and_is_rate_limited() {
        let q = [0.3, -0.2];
        let mut servos = JointServos::new(params(), &q);
        servos.release(&q);
        let mut commands = Vec::new();
        servos.step(&[1.0, -1.0], &q, 1e-3, &mut commands);
        // The motor gets the reference at the start of the step: the measured q.
        assert_eq!(commands[0].0, 0.3);
        assert_eq!(commands[1].0, -0.2);
        // One step of acceleration 10 rad/s^2 over 1 ms: 0.01 rad/s, not the commanded 1 rad/s.
        assert!((commands[0].1 - 0.01).abs() < 1e-15);
        assert!((commands[1].1 + 0.01).abs() < 1e-15);
        assert!((servos.reference()[0] - (0.3 + 0.01e-3)).abs() < 1e-15);
    }

    #[test]
    fn acceleration_limit_keeps_the_direction_of_the_joint_velocity() {
        let q = [0.0, 0.0];
        let mut servos = JointServos::new(params(), &q);
        servos.release(&q);
        let mut commands = Vec::new();
        // Joint 0 is asked for 4x joint 1's speed: both ramp together, at 10 rad/s^2 and 2.5 rad/s^2.
        for k in 1..=100 {
            // Perfect tracking, so that anti-windup stays out of it.
            let qm = servos.reference().to_vec();
            servos.step(&[2.0, 0.5], &qm, 1e-3, &mut commands);
            let v = servos.reference_velocity();
            assert!((v[0] - 4.0 * v[1]).abs() < 1e-12, "{v:?}");
            assert!((v[0] - 0.01 * k as f64).abs() < 1e-12, "{v:?}");
        }
    }

    #[test]
    fn reference_never_leaves_the_limits() {
        let q = [0.99, 0.49];
        let mut servos = JointServos::new(params(), &q);
        servos.release(&q);
        let mut commands = Vec::new();
        let mut qm = q;
        for _ in 0..2000 {
            servos.step(&[1.0, 1.0], &qm, 1e-3, &mut commands);
            // Track perfectly so that anti-windup does not intervene.
            qm = [servos.reference()[0], servos.reference()[1]];
            assert!(servos.reference()[0] <= 1.0 && servos.reference()[1] <= 0.5);
        }
        assert_eq!(servos.reference(), &[1.0, 0.5]);
        assert_eq!(servos.reference_velocity(), &[0.0, 0.0]);
    }

    #[test]
    fn a_blocked_joints_reference_stays_within_the_efforts_lead_of_it() {
        let q = [0.0, 0.0];
        let mut servos = JointServos::new(params(), &q);
        servos.release(&q);
        let mut commands = Vec::new();
        // The joint does not move at all: the reference runs ahead until the
        // spring force k (q_ref - q) reaches the effort, after a lead of effort / k;
        // from then on it waits there (within one step's advance, at most
        // 0.5 rad/s * 1 ms). Without anti-windup it would run on to the limits.
        for _ in 0..5000 {
            servos.step(&[0.5, 0.5], &q, 1e-3, &mut commands);
        }
        for (i, effort) in [(0, 150.0), (1, 28.0)] {
            let reference = servos.reference()[i];
            assert!(
                reference >= effort / 1e5 && reference <= effort / 1e5 + 0.5e-3,
                "joint {i}: {reference}"
            );
        }
        // The velocity state is not reset: it has reached the command, and the
        // motor is still asked for it (its force is capped at the effort).
        assert_eq!(servos.reference_velocity(), &[0.5, 0.5]);
        assert!(commands.iter().all(|c| c.1 == 0.5), "{commands:?}");
    }

    #[test]
    fn a_joint_that_lags_past_the_effort_bound_but_moves_keeps_its_speed() {
        // At 500 Hz with one solver iteration a light wrist link lags its
        // reference by more than effort / K while it moves normally (the
        // solver's lag, not saturation). Model: each joint moves at its motor's
        // target velocity, 4e-4 rad behind its reference: past joint 1's bound
        // (28 N m / 1e5 N m/rad = 2.8e-4 rad), within joint 0's (1.5e-3 rad).
        let dt = 2e-3;
        let reference = [0.0, 0.0];
        let mut q = [-4e-4, -4e-4];
        let mut servos = JointServos::new(params(), &reference);
        servos.release(&reference);
        let mut commands = Vec::new();
        let steps = 500;
        for _ in 0..steps {
            servos.step(&[0.4, 0.4], &q, dt, &mut commands);
            for (qi, c) in q.iter_mut().zip(&commands) {
                *qi += c.1 * dt;
            }
        }
        // The rate limiter's travel over 1 s: a ramp of 0.04 s at 10 rad/s^2 to
        // 0.4 rad/s, then 0.96 s at 0.4 rad/s: 0.392 rad. The old rule (zero the
        // velocity while the spring term reads saturated) left joint 1 at rest,
        // and joint 0 short (0.385 rad: one acceleration scale for both).
        for (i, qi) in q.iter().enumerate() {
            let travel = qi + 4e-4;
            assert!((travel - 0.392).abs() < 1e-3, "joint {i}: {travel} rad");
        }
    }

    #[test]
    fn following_error_is_reported_for_the_worst_joint() {
        let mut servos = JointServos::new(params(), &[0.0, 0.0]);
        servos.release(&[0.0, 0.0]);
        let mut commands = Vec::new();
        let fault = servos.step(&[0.0, 0.0], &[0.06, -0.2], 1e-3, &mut commands);
        assert_eq!(
            fault,
            Some(FollowingError {
                joint: 1,
                error_rad: 0.2
            })
        );
        assert_eq!(
            servos.step(&[0.0, 0.0], &[0.01, -0.01], 1e-3, &mut commands),
            None
        );
    }

    #[test]
    fn holding_ignores_commands_and_keeps_the_measured_q() {
        let mut servos = JointServos::new(params(), &[0.0, 0.0]);
        servos.release(&[0.0, 0.0]);
        servos.hold(&[0.2, 0.1]);
        let mut commands = Vec::new();
        for _ in 0..100 {
            servos.step(&[1.0, 1.0], &[0.2, 0.1], 1e-3, &mut commands);
        }
        assert_eq!(servos.reference(), &[0.2, 0.1]);
        assert_eq!(commands[0], (0.2, 0.0, 1e5, 2e3));
    }
}
