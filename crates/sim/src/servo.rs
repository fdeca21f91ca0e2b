//! Joint servos: the velocity interface of a real arm (DESIGN.md, "Simulation model").
//!
//! Each physics step the commanded joint velocity is rate-limited (an
//! acceleration limit, one scale for all joints so the direction is kept), integrated into a reference position clamped to the
//! joint limits, and tracked by a stiff PD through the joint's Rapier motor
//! (`ForceBased`, max force = URDF effort). The motor receives the reference
//! from the start of the step: Rapier's motor aims at `target + dt * velocity`,
//! so passing the advanced reference would put the joint a step ahead.
//! While a joint's estimated PD force saturates in the direction the
//! reference is running, the reference stops integrating (anti-windup), so the
//! arm never jumps when the load comes off. "Saturates" is judged on the
//! spring term `K (q_ref - q) >= effort`. A safe stop holds the measured q.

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
    holding: bool,
}

impl JointServos {
    /// Servos holding `q` (the reference starts at the measured position).
    pub fn new(params: ServoParams, q: &[f64]) -> Self {
        let n = q.len();
        Self {
            params,
            reference: q.to_vec(),
            reference_velocity: vec![0.0; n],
            holding: true,
        }
    }

    /// Restarts the reference at the measured `q`, at rest.
    pub fn restart(&mut self, q: &[f64]) {
        self.reference.copy_from_slice(q);
        self.reference_velocity.fill(0.0);
        self.holding = false;
    }

    /// Safe stop: hold the measured `q` from now on; later commands are ignored.
    pub fn hold(&mut self, q: &[f64]) {
        self.reference.copy_from_slice(q);
        self.reference_velocity.fill(0.0);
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
        let mut worst: Option<FollowingError> = None;
        for i in 0..n {
            let mut velocity =
                self.reference_velocity[i] + (desired(i) - self.reference_velocity[i]) / excess;
            // Anti-windup: the reference has run ahead by more than the effort can pull
            // (the spring term alone; the damping term would freeze a joint at rest that
            // is just being asked to move).
            let spring = p.stiffness[i] * (self.reference[i] - q[i]);
            let saturated = spring.abs() >= p.effort[i] && spring * velocity > 0.0;
            if saturated {
                velocity = 0.0;
            }
            // Clamp the reference to the limits over this step.
            let next = self.reference[i] + velocity * dt;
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
        servos.restart(&q);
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
        servos.restart(&q);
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
        servos.restart(&q);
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
    fn saturated_joint_stops_integrating() {
        let q = [0.0, 0.0];
        let mut servos = JointServos::new(params(), &q);
        servos.restart(&q);
        let mut commands = Vec::new();
        // The joint does not move at all: the reference runs ahead until the
        // PD force would exceed the effort, then freezes.
        for _ in 0..5000 {
            servos.step(&[0.5, 0.5], &q, 1e-3, &mut commands);
        }
        // The spring force k (q_ref - q) reaches the effort after the reference has run
        // ahead by effort / k; from then on it is frozen there (within one step's advance,
        // at most 0.5 rad/s * 1 ms).
        for (i, effort) in [(0, 150.0), (1, 28.0)] {
            let reference = servos.reference()[i];
            assert!(
                reference >= effort / 1e5 && reference <= effort / 1e5 + 0.5e-3,
                "joint {i}: {reference}"
            );
        }
        // ... and its velocity never builds up past one acceleration step (10 rad/s^2 * 1 ms).
        assert!(servos
            .reference_velocity()
            .iter()
            .all(|v| *v <= 0.01 + 1e-15));
    }

    #[test]
    fn following_error_is_reported_for_the_worst_joint() {
        let mut servos = JointServos::new(params(), &[0.0, 0.0]);
        servos.restart(&[0.0, 0.0]);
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
        servos.restart(&[0.0, 0.0]);
        servos.hold(&[0.2, 0.1]);
        let mut commands = Vec::new();
        for _ in 0..100 {
            servos.step(&[1.0, 1.0], &[0.2, 0.1], 1e-3, &mut commands);
        }
        assert_eq!(servos.reference(), &[0.2, 0.1]);
        assert_eq!(commands[0], (0.2, 0.0, 1e5, 2e3));
    }
}
