//! The ground-truth evaluator: `V(t)` of (53), `lambda_0`, `lambda_3`, `lambda_4`,
//! the exponential envelopes, true pose errors and the law's assumptions.
//!
//! [`Truth`] is deliberately a separate type from
//! [`crate::measurement::Measurement`]: the [`crate::Controller`] trait never
//! receives it, so no law can read the true mount, depths or poses.

use nalgebra::{Isometry3, Point3, Rotation3, Vector2, Vector3};
use servo_geometry::rotation_angle;

use crate::actuator::SoftStart;
use crate::error_system::{rotation_error, translation_error};
use crate::robust::{decay_coefficients, lambda_3, lambda_4, RobustBounds, RobustGains};

/// Ground truth at one instant, as the simulator knows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// The true `R`: maps F* coordinates to F coordinates.
    pub rotation: Rotation3<f64>,
    /// The true `x_f`: the origin of F* in F, m.
    pub x_f: Vector3<f64>,
    /// The reference feature `O_1` in F, `m_bar_1`, m.
    pub reference_point: Vector3<f64>,
    /// The reference feature in F*, `m_bar_1*`, m (so `z_1* = m_bar_1*.z`).
    pub reference_point_desired: Vector3<f64>,
    /// The true mount rotation `R_off` (camera orientation in the flange frame).
    pub r_off: Rotation3<f64>,
    /// The true camera offset `t_off` (camera origin in the flange frame), m.
    pub t_off: Vector3<f64>,
}

impl Truth {
    /// Truth from the world poses of the current and desired camera, the reference
    /// point in the world, and the mount (camera pose in the flange frame).
    pub fn from_poses(
        camera: &Isometry3<f64>,
        desired_camera: &Isometry3<f64>,
        reference_world: &Point3<f64>,
        mount: &Isometry3<f64>,
    ) -> Self {
        let relative = camera.inverse() * desired_camera; // F* expressed in F
        Self {
            rotation: relative.rotation.to_rotation_matrix(),
            x_f: relative.translation.vector,
            reference_point: (camera.inverse() * reference_world).coords,
            reference_point_desired: (desired_camera.inverse() * reference_world).coords,
            r_off: mount.rotation.to_rotation_matrix(),
            t_off: mount.translation.vector,
        }
    }

    /// `z_1*`, m.
    pub fn z1_star(&self) -> f64 {
        self.reference_point_desired.z
    }

    /// The true errors `(e_w, e_v)` of (17) and (21)-(24).
    pub fn errors(&self) -> (Vector3<f64>, Vector3<f64>) {
        let p = &self.reference_point;
        let q = &self.reference_point_desired;
        let m = Vector2::new(p.x / p.z, p.y / p.z);
        let m_star = Vector2::new(q.x / q.z, q.y / q.z);
        let alpha = q.z / p.z;
        (
            rotation_error(&self.rotation),
            translation_error(&m, &m_star, alpha),
        )
    }

    /// Eq. (53): `V = e_w^T e_w / 2 + z_1* e_v^T e_v / 2`.
    pub fn lyapunov(&self) -> f64 {
        let (e_w, e_v) = self.errors();
        0.5 * e_w.norm_squared() + 0.5 * self.z1_star() * e_v.norm_squared()
    }

    /// `V` of (53) at a pose error of `translation_m` and `rotation_rad`, to
    /// first order (`||e_v|| = translation / z_1*`, `||e_w||` the angle):
    /// `rotation^2 / 2 + translation^2 / (2 z_1*)`. A tolerance's `V`: below
    /// it a run is within the tolerance, near enough.
    pub fn lyapunov_at_error(&self, translation_m: f64, rotation_rad: f64) -> f64 {
        0.5 * rotation_rad * rotation_rad + 0.5 * translation_m * translation_m / self.z1_star()
    }

    /// `||z||` of (50).
    pub fn z_norm(&self) -> f64 {
        let (e_w, e_v) = self.errors();
        (e_w.norm_squared() + e_v.norm_squared()).sqrt()
    }

    /// Distance between the current and desired camera centres, m.
    pub fn translation_error_m(&self) -> f64 {
        self.x_f.norm()
    }

    /// Angle between the current and desired camera orientations, rad.
    pub fn rotation_error_rad(&self) -> f64 {
        rotation_angle(&self.rotation)
    }

    /// The mount angle `theta_0` of `R_off`, rad.
    pub fn mount_angle_rad(&self) -> f64 {
        rotation_angle(&self.r_off)
    }
}

/// The true constants of Theorem 1 for a robust law's gains and the true scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// True `lambda_1 = cos(theta_0)` (DESIGN.md: the eigenvalues of
    /// `(R_off + R_off^T)/2` are `cos theta_0` (twice) and 1).
    pub lambda_1: f64,
    /// Eq. (51) with the true `z_1*`.
    pub lambda_3: f64,
    /// Eq. (51) with the true `z_1*`.
    pub lambda_4: f64,
    /// Corrected (52): `min(lambda_1 k_w - 1/(4 lambda_1 k_n1), lambda_1 k_v) / lambda_4`.
    pub lambda_0: f64,
}

impl Envelope {
    /// The constants for `gains` at the true mount angle and desired depth, or `None`
    /// when they give no decay (`cos(theta_0) <= 0` or `c_w <= 0`): then Theorem 1
    /// claims nothing. Never an error: these are true values, which no message may show.
    pub fn new(gains: &RobustGains, mount_angle_rad: f64, z1_star: f64) -> Option<Self> {
        let lambda_1 = mount_angle_rad.cos();
        if !(lambda_1 > 0.0) {
            return None;
        }
        let (c_w, c_v) = decay_coefficients(gains, lambda_1);
        let lambda_4 = lambda_4(z1_star);
        let lambda_0 = c_w.min(c_v) / lambda_4;
        (lambda_0 > 0.0).then_some(Self {
            lambda_1,
            lambda_3: lambda_3(z1_star),
            lambda_4,
            lambda_0,
        })
    }
}

/// Whether the law's premises hold for the true scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Assumptions {
    /// `theta_0 <= theta_0_max`.
    pub mount_angle_within_bound: bool,
    /// `z_max >= z_1*`.
    pub z_max_covers_z1_star: bool,
    /// `||t_off|| <= t_max`.
    pub offset_within_bound: bool,
}

impl Assumptions {
    /// The premises of [`RobustBounds`] checked against the true scene.
    pub fn check(bounds: &RobustBounds, truth: &Truth) -> Self {
        Self {
            mount_angle_within_bound: truth.mount_angle_rad() <= bounds.theta0_max_rad,
            z_max_covers_z1_star: truth.z1_star() <= bounds.z_max_m,
            offset_within_bound: truth.t_off.norm() <= bounds.t_max_m,
        }
    }

    /// All premises hold.
    pub fn all(&self) -> bool {
        self.mount_angle_within_bound && self.z_max_covers_z1_star && self.offset_within_bound
    }
}

/// One evaluated instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// Time since the first observation, s.
    pub time_s: f64,
    /// `V(t)` of (53).
    pub lyapunov: f64,
    /// `V(0) exp(-lambda_0 tau(t))` (eq. 61, `tau` the loop's
    /// [`LoopTiming::decay_time`]), when an envelope is known.
    pub lyapunov_envelope: Option<f64>,
    /// `||z(t)||` of (50).
    pub z_norm: f64,
    /// `sqrt(lambda_4 / lambda_3) ||z(0)|| exp(-lambda_0 tau(t) / 2)` (DESIGN.md, the (48)/(62)
    /// note: the printed exponent lacks the factor 1/2).
    pub z_envelope: Option<f64>,
    /// True camera position error, m.
    pub translation_error_m: f64,
    /// True camera orientation error, rad.
    pub rotation_error_rad: f64,
    /// The premises of the law at this instant, when bounds were given.
    pub assumptions: Option<Assumptions>,
}

/// When a sampled loop's commands reach the camera, which Theorem 1's
/// continuous-time envelope does not know: its decay acts only once the
/// first command has, and at the soft start's share of the twist while it
/// ramps. So a sampled run's envelope is `V(0) exp(-lambda_0 tau(t))`, with
/// `tau(t)` [`LoopTiming::decay_time`] (docs/control-servos.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopTiming {
    /// The camera period `T`, s.
    pub period_s: f64,
    /// From the first image to when its command has acted in full, s:
    /// `(latency_frames + 1) T` and the servos' lag.
    pub dead_time_s: f64,
    /// The ramp of the twist over the first frames of servoing.
    pub soft_start: SoftStart,
}

impl LoopTiming {
    /// Theorem 1's own case: the twist acts at once and in full.
    pub const CONTINUOUS: Self = Self {
        period_s: 0.0,
        dead_time_s: 0.0,
        soft_start: SoftStart { frames: 1 },
    };

    /// A sampled loop of period `period_s` whose images reach the command
    /// `latency_frames` late, through servos of lag `servo_lag_s`.
    pub fn sampled(
        period_s: f64,
        latency_frames: usize,
        servo_lag_s: f64,
        soft_start: SoftStart,
    ) -> Self {
        Self {
            period_s,
            dead_time_s: (latency_frames + 1) as f64 * period_s + servo_lag_s,
            soft_start,
        }
    }

    /// `tau(t) = integral from 0 to t - dead time of s`, where `s` is the
    /// soft start's share of the twist on each frame: with `V' <= -lambda_0 s V`
    /// while the ramp scales the twist by `s`, `V(t) <= V(0) exp(-lambda_0 tau(t))`.
    pub fn decay_time(&self, t: f64) -> f64 {
        let acting = (t - self.dead_time_s).max(0.0);
        let frames = self.soft_start.frames;
        if frames <= 1 || self.period_s <= 0.0 {
            return acting;
        }
        let n = frames as f64;
        let ramp_s = n * self.period_s;
        if acting >= ramp_s {
            // Frames k = 0..N-1 of the ramp act at (k + 1) / N: T (N + 1) / 2 in all.
            return acting - ramp_s + 0.5 * (n + 1.0) * self.period_s;
        }
        let k = (acting / self.period_s).floor();
        self.period_s * k * (k + 1.0) / (2.0 * n) + (acting - k * self.period_s) * (k + 1.0) / n
    }
}

/// Follows one run: remembers `V(0)`, `||z(0)||` and the start time at the first
/// observation and evaluates every later instant against the envelopes.
#[derive(Debug, Clone)]
pub struct Evaluator {
    envelope: Option<Envelope>,
    timing: LoopTiming,
    /// The law's bounds and its premises in the scene at construction.
    bounds: Option<(RobustBounds, Assumptions)>,
    start: Option<(f64, f64, f64)>,
}

impl Evaluator {
    /// An evaluator without envelope (any law): `V`, `||z||` and pose errors only.
    pub fn without_envelope() -> Self {
        Self {
            envelope: None,
            timing: LoopTiming::CONTINUOUS,
            bounds: None,
            start: None,
        }
    }

    /// An evaluator for the robust law with these gains and bounds in this true scene.
    ///
    /// It never decides whether a run may start: a run whose true scene violates the
    /// law's premises is a legitimate experiment. [`Evaluator::assumptions`] says which
    /// premise fails, and the envelope is `None` then (Theorem 1 claims nothing), as
    /// it is when the true constants give no decay.
    pub fn for_robust_law(gains: &RobustGains, bounds: &RobustBounds, truth: &Truth) -> Self {
        let assumptions = Assumptions::check(bounds, truth);
        let envelope = if assumptions.all() {
            Envelope::new(gains, truth.mount_angle_rad(), truth.z1_star())
        } else {
            None
        };
        Self {
            envelope,
            timing: LoopTiming::CONTINUOUS,
            bounds: Some((*bounds, assumptions)),
            start: None,
        }
    }

    /// The same evaluator for a sampled loop of this timing: its envelopes
    /// decay over [`LoopTiming::decay_time`] instead of `t`.
    pub fn with_timing(self, timing: LoopTiming) -> Self {
        Self { timing, ..self }
    }

    /// The loop timing the envelopes assume.
    pub fn timing(&self) -> &LoopTiming {
        &self.timing
    }

    /// The law's premises in the scene the evaluator was built on; `None` for a law
    /// without bounds ([`Evaluator::without_envelope`]).
    pub fn assumptions(&self) -> Option<&Assumptions> {
        self.bounds.as_ref().map(|(_, a)| a)
    }

    /// The true constants, if any.
    pub fn envelope(&self) -> Option<&Envelope> {
        self.envelope.as_ref()
    }

    /// Evaluates one instant; the first call defines `t = 0`.
    pub fn observe(&mut self, time_s: f64, truth: &Truth) -> Evaluation {
        let lyapunov = truth.lyapunov();
        let z_norm = truth.z_norm();
        let (t0, v0, z0) = *self.start.get_or_insert((time_s, lyapunov, z_norm));
        let t = time_s - t0;
        let tau = self.timing.decay_time(t);
        let lyapunov_envelope = self.envelope.map(|e| v0 * (-e.lambda_0 * tau).exp());
        let z_envelope = self
            .envelope
            .map(|e| (e.lambda_4 / e.lambda_3).sqrt() * z0 * (-0.5 * e.lambda_0 * tau).exp());
        let assumptions = self.bounds.map(|(b, _)| Assumptions::check(&b, truth));
        Evaluation {
            time_s: t,
            lyapunov,
            lyapunov_envelope,
            z_norm,
            z_envelope,
            translation_error_m: truth.translation_error_m(),
            rotation_error_rad: truth.rotation_error_rad(),
            assumptions,
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// The ramp's share of the twist at `t` after the first command acted.
    fn share(timing: &LoopTiming, t: f64) -> f64 {
        timing
            .soft_start
            .factor((t / timing.period_s).floor() as usize)
    }

    /// `decay_time` is the integral of the soft start's share from when the
    /// first command acted: against a midpoint sum on 200 000 points (its
    /// error at most `t / 200 000`, the share's jumps adding up to below 1)
    /// over random periods, ramps, dead times and instants in and past the ramp.
    #[test]
    fn the_decay_time_integrates_the_soft_start_after_the_dead_time() {
        let mut rng = ChaCha8Rng::seed_from_u64(61);
        for _ in 0..300 {
            let timing = LoopTiming::sampled(
                rng.random_range(1e-3..0.1),
                rng.random_range(0..4),
                rng.random_range(0.0..0.01),
                SoftStart {
                    frames: rng.random_range(1..200),
                },
            );
            let ramp = timing.soft_start.frames as f64 * timing.period_s;
            let t = rng.random_range(0.0..(timing.dead_time_s + 1.5 * ramp + 0.1));
            let acting = (t - timing.dead_time_s).max(0.0);
            let steps = 200_000;
            let h = acting / steps as f64;
            let sum: f64 = (0..steps)
                .map(|i| share(&timing, (i as f64 + 0.5) * h) * h)
                .sum();
            let tau = timing.decay_time(t);
            assert!(
                (tau - sum).abs() <= acting / steps as f64 + 1e-12,
                "{timing:?} at t = {t}: {tau} against {sum}"
            );
        }
    }

    /// Without a ramp the decay runs at full rate from the dead time on; the
    /// continuous case is Theorem 1's `t` itself.
    #[test]
    fn without_a_ramp_the_decay_time_is_the_time_after_the_dead_time() {
        let timing = LoopTiming::sampled(0.032, 2, 0.0015, SoftStart { frames: 1 });
        assert!((timing.dead_time_s - (3.0 * 0.032 + 0.0015)).abs() < 1e-15);
        assert_eq!(timing.decay_time(0.05), 0.0);
        assert!((timing.decay_time(1.0) - (1.0 - timing.dead_time_s)).abs() < 1e-12);
        assert_eq!(LoopTiming::CONTINUOUS.decay_time(2.5), 2.5);
    }
}
