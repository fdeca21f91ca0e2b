//! Pose IK: joint values that put the tip at a target pose, by iterating the
//! DLS solver from a seed configuration, within the joint position limits;
//! when the seed's basin does not hold a solution, from random restarts drawn
//! deterministically from the seed.

use crate::dls::{damped_least_squares, Damping};
use crate::error::KinematicsError;
use crate::SerialChain;
use nalgebra::{Isometry3, Matrix6xX, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_geometry::{log_rotation, rotation_angle_between};
use thiserror::Error;

/// Below this pose error (`|[dp; dtheta]|`, m and rad) the damping fades in
/// proportion to the error, so the iteration keeps Newton's quadratic
/// convergence at near-singular targets, where full damping would converge
/// only linearly (at a rate `lambda^2 / (sigma^2 + lambda^2)` per step).
pub const DAMPING_FADE_ERROR: f64 = 1e-3;

/// The smallest fraction of `lambda_max` the fade goes down to: keeps
/// `lambda^2 >= 1e-8 lambda_max^2`, well above the Gram matrix's round-off,
/// so the solve stays positive definite at exactly singular targets.
const MIN_DAMPING_FRACTION: f64 = 1e-4;

/// Tolerances and iteration budget of [`PoseIk`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseIkConfig {
    /// Largest accepted distance between the tip origin and the target's, m.
    pub position_tolerance_m: f64,
    /// Largest accepted rotation angle between the tip and target
    /// orientations (DESIGN.md's atan2 metric), rad.
    pub angle_tolerance_rad: f64,
    /// Iterations before giving up.
    pub max_iterations: usize,
    /// The largest change of any joint in one iteration (rad or m): keeps each
    /// step inside the region where the linearisation guides it.
    pub max_step: f64,
    /// The DLS damping schedule far from the target (see [`DAMPING_FADE_ERROR`]).
    pub damping: Damping,
    /// Restarts from random configurations (uniform within the limits, drawn
    /// from a generator seeded by the seed's values) when the seed itself does
    /// not converge; each runs up to `max_iterations`. 0: the seed only.
    pub restarts: usize,
}

impl Default for PoseIkConfig {
    /// 1e-9 m and 1e-9 rad, 200 iterations, steps of at most 0.3 rad, the
    /// default damping, 32 restarts.
    fn default() -> PoseIkConfig {
        PoseIkConfig {
            position_tolerance_m: 1e-9,
            angle_tolerance_rad: 1e-9,
            max_iterations: 200,
            max_step: 0.3,
            damping: Damping::default(),
            restarts: 32,
        }
    }
}

/// A configuration that reaches the target within the tolerances.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseIkSolution {
    /// The joint values, within the limits.
    pub q: Vec<f64>,
    /// Iterations used by the attempt that converged (0 when its start already
    /// reaches the target).
    pub iterations: usize,
    /// Which start converged: 0 the seed, `k >= 1` the k-th random restart.
    pub attempt: usize,
    /// Remaining distance to the target, m.
    pub position_error_m: f64,
    /// Remaining rotation angle to the target, rad.
    pub angle_error_rad: f64,
}

/// Why [`PoseIk::solve`] returned no solution.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PoseIkError {
    /// A bad seed, target or configuration.
    #[error(transparent)]
    Input(#[from] KinematicsError),
    /// The seed violates a joint's position limits.
    #[error("seed value {value} of joint `{joint}` is outside its limits [{lower}, {upper}]")]
    SeedOutsideLimits {
        /// The joint's name.
        joint: String,
        /// The seed's value for it (rad or m).
        value: f64,
        /// Its lower position limit.
        lower: f64,
        /// Its upper position limit.
        upper: f64,
    },
    /// No configuration within the limits was found that reaches the target,
    /// from the seed or from any restart.
    #[error(
        "target not reached within the joint limits from the seed and {restarts} random \
         restarts of {iterations} iterations each: closest tip pose is {position_error_m:.3e} m and {angle_error_rad:.3e} rad away \
         (tolerances {position_tolerance_m:.1e} m, {angle_tolerance_rad:.1e} rad); the target \
         may be out of reach, or need another seed"
    )]
    Unreachable {
        /// The configuration that came closest (in `|[dp; dtheta]|`).
        closest_q: Vec<f64>,
        /// Distance from that configuration's tip origin to the target's, m.
        position_error_m: f64,
        /// Rotation angle between its tip orientation and the target's, rad.
        angle_error_rad: f64,
        /// The position tolerance that was not met, m.
        position_tolerance_m: f64,
        /// The angle tolerance that was not met, rad.
        angle_tolerance_rad: f64,
        /// Iterations of each attempt.
        iterations: usize,
        /// Random restarts tried after the seed.
        restarts: usize,
    },
}

/// The pose IK solver of one chain, with its buffers.
#[derive(Debug, Clone)]
pub struct PoseIk {
    chain: SerialChain,
    config: PoseIkConfig,
    jacobian: Matrix6xX<f64>,
    step: Vec<f64>,
}

impl PoseIk {
    /// A solver for `chain`; the tolerances must be finite and `> 0`,
    /// `max_step` finite and `> 0`, `max_iterations >= 1`.
    pub fn new(chain: SerialChain, config: PoseIkConfig) -> Result<PoseIk, KinematicsError> {
        for (parameter, value) in [
            ("pose IK position_tolerance_m", config.position_tolerance_m),
            ("pose IK angle_tolerance_rad", config.angle_tolerance_rad),
            ("pose IK max_step", config.max_step),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(KinematicsError::BadParameter {
                    parameter,
                    value,
                    expected: "finite and > 0",
                });
            }
        }
        if config.max_iterations == 0 {
            return Err(KinematicsError::BadParameter {
                parameter: "pose IK max_iterations",
                value: 0.0,
                expected: ">= 1",
            });
        }
        let n = chain.dof();
        Ok(PoseIk {
            chain,
            config,
            jacobian: Matrix6xX::zeros(n),
            step: vec![0.0; n],
        })
    }

    /// The chain this solver places.
    pub fn chain(&self) -> &SerialChain {
        &self.chain
    }

    /// Its tolerances, budget and damping.
    pub fn config(&self) -> &PoseIkConfig {
        &self.config
    }

    /// Joint values within the limits whose tip pose is `target` (base frame)
    /// to the configured tolerances, starting from `seed`.
    ///
    /// Each iteration solves `J dq = [p* - p; log(R* R^T)]` (the base-frame
    /// position and rotation-vector errors) by damped least squares (with
    /// `lambda_max` faded by `min(1, |e| / DAMPING_FADE_ERROR)`), shrinks
    /// `dq` uniformly so no joint moves more than `max_step`, and clamps the
    /// result to the position limits. Near the solution the damping is zero and
    /// the iteration is Newton's method on the pose error: quadratic
    /// convergence.
    ///
    /// When the seed converges its solution is returned (attempt 0), whatever
    /// else exists. Otherwise all `restarts` random starts are tried and, of
    /// those that converge, the solution nearest the seed (Euclidean in joint
    /// space) is returned; the starts depend on the seed's values only, so a
    /// solve is reproducible. When none converges the target is
    /// [`PoseIkError::Unreachable`], with the closest configuration found by
    /// any attempt and how far it is.
    pub fn solve(
        &mut self,
        target: &Isometry3<f64>,
        seed: &[f64],
    ) -> Result<PoseIkSolution, PoseIkError> {
        if !(target.translation.vector.iter().all(|c| c.is_finite())
            && target.rotation.coords.iter().all(|c| c.is_finite()))
        {
            return Err(KinematicsError::NonFinite {
                what: "pose IK target",
            }
            .into());
        }
        self.chain.check_positions(seed)?;
        for (joint, &value) in self.chain.joints().iter().zip(seed) {
            if !joint.limits.contains(value) {
                return Err(PoseIkError::SeedOutsideLimits {
                    joint: joint.name.clone(),
                    value,
                    lower: joint.limits.lower,
                    upper: joint.limits.upper,
                });
            }
        }
        let mut closest = Closest {
            distance: f64::INFINITY,
            position_error_m: 0.0,
            angle_error_rad: 0.0,
            q: seed.to_vec(),
        };
        if let Some(solution) = self.attempt(target, seed, 0, &mut closest)? {
            return Ok(solution);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed_bits(seed));
        let mut best: Option<(f64, PoseIkSolution)> = None;
        let mut start = vec![0.0; seed.len()];
        for attempt in 1..=self.config.restarts {
            for ((value, joint), &around) in start.iter_mut().zip(self.chain.joints()).zip(seed) {
                let lower = joint.limits.lower.max(around - std::f64::consts::PI);
                let upper = joint.limits.upper.min(around + std::f64::consts::PI);
                *value = rng.random_range(lower..=upper);
            }
            if let Some(solution) = self.attempt(target, &start, attempt, &mut closest)? {
                let distance = joint_distance(&solution.q, seed);
                if best.as_ref().is_none_or(|(nearest, _)| distance < *nearest) {
                    best = Some((distance, solution));
                }
            }
        }
        match best {
            Some((_, solution)) => Ok(solution),
            None => Err(PoseIkError::Unreachable {
                closest_q: closest.q,
                position_error_m: closest.position_error_m,
                angle_error_rad: closest.angle_error_rad,
                position_tolerance_m: self.config.position_tolerance_m,
                angle_tolerance_rad: self.config.angle_tolerance_rad,
                iterations: self.config.max_iterations,
                restarts: self.config.restarts,
            }),
        }
    }

    /// One damped Newton descent from `start`; `None` when it does not
    /// converge within `max_iterations` (`closest` then holds the nearest pose
    /// seen by this or an earlier attempt).
    fn attempt(
        &mut self,
        target: &Isometry3<f64>,
        start: &[f64],
        attempt: usize,
        closest: &mut Closest,
    ) -> Result<Option<PoseIkSolution>, PoseIkError> {
        let target_rotation = target.rotation.to_rotation_matrix();
        let mut q = start.to_vec();
        for iteration in 0..=self.config.max_iterations {
            let tip = self
                .chain
                .jacobian(&q, &Vector3::zeros(), &mut self.jacobian)?;
            let position_error = target.translation.vector - tip.translation.vector;
            let tip_rotation = tip.rotation.to_rotation_matrix();
            let rotation_error = log_rotation(&(target_rotation * tip_rotation.transpose()));
            let position_error_m = position_error.norm();
            let angle_error_rad = rotation_angle_between(&tip_rotation, &target_rotation);
            if position_error_m <= self.config.position_tolerance_m
                && angle_error_rad <= self.config.angle_tolerance_rad
            {
                return Ok(Some(PoseIkSolution {
                    q,
                    iterations: iteration,
                    attempt,
                    position_error_m,
                    angle_error_rad,
                }));
            }
            let distance = position_error_m.hypot(angle_error_rad);
            if distance < closest.distance {
                *closest = Closest {
                    distance,
                    position_error_m,
                    angle_error_rad,
                    q: q.clone(),
                };
            }
            if iteration == self.config.max_iterations {
                break;
            }
            let error = Vector6::new(
                position_error.x,
                position_error.y,
                position_error.z,
                rotation_error.x,
                rotation_error.y,
                rotation_error.z,
            );
            let fade = (distance / DAMPING_FADE_ERROR).clamp(MIN_DAMPING_FRACTION, 1.0);
            let damping = self.config.damping.with_lambda_max_scaled(fade);
            damped_least_squares(&self.jacobian, &error, &damping, &mut self.step)?;
            let largest = self.step.iter().fold(0.0f64, |m, s| m.max(s.abs()));
            let shrink = (self.config.max_step / largest).min(1.0);
            for ((value, step), joint) in q.iter_mut().zip(&self.step).zip(self.chain.joints()) {
                *value = (*value + shrink * step).clamp(joint.limits.lower, joint.limits.upper);
            }
        }
        Ok(None)
    }
}

/// How often [`PoseIk::reach_rate`] reached its random targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReachRate {
    /// Targets tried.
    pub poses: usize,
    /// Targets solved, each solution's tip pose confirmed by forward
    /// kinematics within the tolerances.
    pub reached: usize,
    /// Solutions that forward kinematics puts outside the tolerances: a defect
    /// of the solver, so 0 unless it is wrong.
    pub false_solutions: usize,
}

impl ReachRate {
    /// `reached / poses`.
    pub fn fraction(&self) -> f64 {
        self.reached as f64 / self.poses as f64
    }
}

impl PoseIk {
    /// Solves `poses` reachable targets from the one `seed`: the tip poses of
    /// configurations drawn uniformly within the joint limits (clipped to
    /// +-pi, 0.05 inside them), from a ChaCha8 generator seeded by
    /// `draw_seed`. A check of a chain, a seed and a configuration together
    /// (issue 11 holds the shipped arm and a UR5 to 99.5% from a far seed).
    /// A seed the solver refuses is an error; an unreached target is a miss.
    pub fn reach_rate(
        &mut self,
        seed: &[f64],
        poses: usize,
        draw_seed: u64,
    ) -> Result<ReachRate, PoseIkError> {
        let mut rng = ChaCha8Rng::seed_from_u64(draw_seed);
        let mut rate = ReachRate {
            poses,
            reached: 0,
            false_solutions: 0,
        };
        let mut q = vec![0.0; self.chain.dof()];
        for _ in 0..poses {
            for (value, joint) in q.iter_mut().zip(self.chain.joints()) {
                let lower = joint.limits.lower.max(-std::f64::consts::PI) + 0.05;
                let upper = joint.limits.upper.min(std::f64::consts::PI) - 0.05;
                *value = if lower < upper {
                    rng.random_range(lower..upper)
                } else {
                    (joint.limits.lower + joint.limits.upper) / 2.0
                };
            }
            let target = self.chain.tip_pose(&q)?;
            match self.solve(&target, seed) {
                Ok(solution) => {
                    let tip = self.chain.tip_pose(&solution.q)?;
                    let confirmed = (tip.translation.vector - target.translation.vector).norm()
                        <= self.config.position_tolerance_m
                        && rotation_angle_between(
                            &tip.rotation.to_rotation_matrix(),
                            &target.rotation.to_rotation_matrix(),
                        ) <= self.config.angle_tolerance_rad;
                    if confirmed {
                        rate.reached += 1;
                    } else {
                        rate.false_solutions += 1;
                    }
                }
                Err(PoseIkError::Unreachable { .. }) => {}
                Err(refused) => return Err(refused),
            }
        }
        Ok(rate)
    }
}

/// The nearest pose any attempt reached, in `|[dp; dtheta]|`.
struct Closest {
    distance: f64,
    position_error_m: f64,
    angle_error_rad: f64,
    q: Vec<f64>,
}

/// The generator's seed: the seed configuration's bits, mixed (FNV-1a).
fn seed_bits(seed: &[f64]) -> u64 {
    seed.iter().fold(0xcbf2_9ce4_8422_2325, |hash, value| {
        value.to_bits().to_le_bytes().iter().fold(hash, |h, &byte| {
            (h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3)
        })
    })
}

fn joint_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}
