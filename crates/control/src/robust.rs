//! The robust 2.5D law of eqs. (39)-(42) and its gain check (eqs. 49-52, with
//! the corrections of DESIGN.md, "The paper, equation by equation").

use nalgebra::Vector2;

use crate::actuator::{
    golden_minimum, servo_loop_limit, soft_start_frames, ServoActuator, TwistHold,
};
use crate::controller::{Controller, Validation};
use crate::error_system::{f_bound, l_v, rho_prime, rotation_error, translation_error};
use crate::measurement::{EndEffectorTwist, Measurement, ReferenceFeature};
use crate::{positive, ControlError};

/// The gains of (39), (40) and (42).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustGains {
    /// `k_v` of (39).
    pub k_v: f64,
    /// `k_w` of (40).
    pub k_w: f64,
    /// `k_n1` of (42), the nonlinear damping gain.
    pub k_n1: f64,
}

/// What the user knows about the unknowns the law must be robust to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustBounds {
    /// `z_max >= z_1*`: a bound on the desired depth of the reference feature, m (eq. 43).
    pub z_max_m: f64,
    /// `theta_0_max`: a bound on the mount rotation angle, rad, below `pi/2` (eq. 64).
    pub theta0_max_rad: f64,
    /// `t_max >= ||t_off||`: a bound on the camera offset from the flange origin, m
    /// (0 is the paper's case; `rho'` of DESIGN.md otherwise).
    pub t_max_m: f64,
}

/// What the sampled-loop condition needs beyond [`RobustBounds`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampledLoop {
    /// The camera period `T`, s: the twist is held this long.
    pub camera_period_s: f64,
    /// `z_min <= z_1*`: a lower bound on the desired depth, m (the loop gain scales with `1/z_1*`).
    pub z_min_m: f64,
    /// A bound on `|m_1*|` (desired normalized coordinates of the reference feature);
    /// the loop gain grows with it. `compute` refuses a measurement outside it.
    pub reference_offset_max: f64,
    /// `d`: whole frames between the capture of an image and the use of the twist
    /// computed from it. The twist from the image captured at frame `k` is held over
    /// `[t_(k+d), t_(k+d+1))`; 0 applies it at once.
    pub latency_frames: usize,
    /// How the plant holds the twist between frames.
    pub hold: TwistHold,
    /// The joint servos between the twist and the arm, when the plant has
    /// them (the velocity interface); `None` takes the twist as the camera's.
    pub servos: Option<ServoActuator>,
}

/// The full configuration of [`Robust25D`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustConfig {
    /// The gains.
    pub gains: RobustGains,
    /// The bounds the gains are certified for.
    pub bounds: RobustBounds,
    /// The camera sampling the gains are checked against; `None` checks only the
    /// continuous-time conditions (for a continuous-time study, not for a camera).
    pub sampled: Option<SampledLoop>,
    /// The feature playing `O_1`.
    pub reference: ReferenceFeature,
}

/// The outcome of the gain check: the certified rates of the proof of Theorem 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Certificate {
    /// `lambda_1 = cos(theta_0_max)`, the bound on the smallest eigenvalue of `(R_off + R_off^T)/2`.
    pub lambda_1: f64,
    /// The derived minimum `1 / (4 lambda_1^2 k_w)` of `k_n1` (replaces the printed (49)).
    pub k_n1_min: f64,
    /// `c_w = lambda_1 k_w - 1 / (4 lambda_1 k_n1)`.
    pub c_w: f64,
    /// `c_v = lambda_1 k_v`.
    pub c_v: f64,
    /// `lambda_4 = max(1/2, z_max/2)` (eq. 51 with the bound `z_max`).
    pub lambda_4: f64,
    /// `lambda_0 = min(c_w, c_v) / lambda_4`: `V(t) <= V(0) exp(-lambda_0 t)` (eq. 61).
    pub lambda_0: f64,
    /// `ln(1e6) / lambda_0`: the time for the certified envelope of `V` to fall by 1e6
    /// (the envelope of `||z||` by 1e3, up to the constant `sqrt(lambda_4/lambda_3)`).
    pub convergence_time_s: f64,
    /// The sampled-loop margins, when a camera period was given.
    pub sampled: Option<SampledMargins>,
    /// What the certificate covers: a proof, a heuristic, or nothing, part by part.
    pub coverage: Coverage,
    /// Near-limit margins.
    pub warnings: Vec<String>,
}

/// How strongly a part of a [`Certificate`] is backed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Claim {
    /// A proof: Theorem 1 (eqs. 53-62) with DESIGN.md's corrections.
    Proof,
    /// A heuristic, not a proof: half the exact stability limit of the frozen linear
    /// sampled loop with this delay ([`delayed_loop_limit`]); the neglected couplings
    /// are what the factor 2 is kept for, unproven.
    Heuristic {
        /// The delay modelled, frames ([`SampledLoop::latency_frames`]).
        latency_frames: usize,
        /// The hold modelled ([`SampledLoop::hold`]).
        hold: TwistHold,
    },
    /// Not covered by any check.
    NotCovered,
}

/// How the servos of a velocity interface are covered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ServoClaim {
    /// No servo model was given (a kinematic or a torque plant, or a
    /// continuous-time study): [`NOT_MODELLED`] names them.
    NotModelled,
    /// A heuristic, not a proof: half the exact stability limit of the frozen
    /// sampled loop with the servos' response (the rate limit ramping each
    /// step over at most `limiter_fraction` of a frame, the PD's transient),
    /// the loop gain below the rate bound, and a soft start.
    Heuristic {
        /// `max(g, k_w) / min_i(a_i / v_i)`.
        limiter_fraction: f64,
        /// The slowest joint's PD lag `I / D`, s.
        lag_s: f64,
        /// Frames of the soft start.
        soft_start_frames: usize,
    },
    /// Modelled, and the gains or the plant leave the model.
    NotCovered {
        /// Why.
        reason: &'static str,
    },
}

/// What a [`Certificate`] covers, so that a summary can say it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coverage {
    /// The continuous-time loop: always [`Claim::Proof`].
    pub continuous_time: Claim,
    /// Sampling, zero-order hold and latency: [`Claim::Heuristic`] when a
    /// [`SampledLoop`] was given, [`Claim::NotCovered`] otherwise.
    pub sampled: Claim,
    /// Dropped frames (the last twist held): always [`Claim::NotCovered`]. A hold can
    /// last arbitrarily long with a positive probability, so no gain bounds it.
    pub drops: Claim,
    /// The joint servos ([`SampledLoop::servos`]).
    pub servos: ServoClaim,
    /// Effects of a real loop the check does not model at all ([`NOT_MODELLED`],
    /// or [`NOT_MODELLED_WITH_SERVOS`] when the servos are modelled): the
    /// certificate promises nothing about them.
    pub not_modelled: &'static [&'static str],
}

/// What the gain check leaves out of its model of the loop. It takes the
/// commanded twist as the camera's twist (no servo response or lag, no joint
/// speed or acceleration limit, no IK damping), every feature as seen (no field
/// of view), and the measurement as exact (no pixel noise).
pub const NOT_MODELLED: [&str; 4] = [
    "servo lag",
    "joint speed and acceleration limits",
    "the field of view",
    "pixel noise",
];

/// What the check leaves out when it models the servos ([`ServoClaim`]): the
/// IK's uniform scaling to the speed limits (a gain below 1 that the frozen
/// loop does not see), its damping near singularities, the Jacobian's and
/// the link inertias' change along the path (the rate bound takes the joint
/// command as the twist's image under a fixed Jacobian; the inertia is read at
/// the taught and start configurations), the coupling between joints through
/// the mass matrix, gravity and the motors' effort limits (the servo model is
/// one decoupled link per joint), the field of view and pixel noise.
pub const NOT_MODELLED_WITH_SERVOS: [&str; 7] = [
    "joint speed limits (the IK's uniform scaling)",
    "the IK's damping near singularities",
    "the Jacobian's and the inertias' change along the path",
    "the joints' coupling through the mass matrix",
    "gravity and the effort limits",
    "the field of view",
    "pixel noise",
];

impl Coverage {
    fn new(sampled: Option<&SampledLoop>, servos: ServoClaim) -> Self {
        Self {
            continuous_time: Claim::Proof,
            sampled: sampled.map_or(Claim::NotCovered, |s| Claim::Heuristic {
                latency_frames: s.latency_frames,
                hold: s.hold,
            }),
            drops: Claim::NotCovered,
            servos,
            not_modelled: if servos == ServoClaim::NotModelled {
                &NOT_MODELLED
            } else {
                &NOT_MODELLED_WITH_SERVOS
            },
        }
    }
}

impl std::fmt::Display for ServoClaim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ServoClaim::NotModelled => write!(f, "not modelled"),
            ServoClaim::Heuristic {
                limiter_fraction,
                lag_s,
                soft_start_frames,
            } => write!(
                f,
                "heuristic (the rate limit ramps each step over at most {:.0}% of a frame, PD lag {:.2} ms, soft start over {soft_start_frames} frames; half the exact limit of the frozen linear loop)",
                100.0 * limiter_fraction,
                1e3 * lag_s
            ),
            ServoClaim::NotCovered { reason } => write!(f, "not covered ({reason})"),
        }
    }
}

impl std::fmt::Display for Claim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Claim::Proof => write!(f, "proof"),
            Claim::Heuristic {
                latency_frames,
                hold,
            } => write!(
                f,
                "heuristic ({latency_frames} frames latency{}, half the exact limit of the frozen linear loop)",
                hold.note()
            ),
            Claim::NotCovered => write!(f, "not covered"),
        }
    }
}

impl std::fmt::Display for Coverage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "continuous time: {}; sampled loop: {}; dropped frames: {}; servos: {}; not modelled: {}",
            self.continuous_time,
            self.sampled,
            self.drops,
            self.servos,
            self.not_modelled.join(", ")
        )
    }
}

/// The sampled-loop quantities of [`check_gains`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampledMargins {
    /// `g = (k_v / f + k_n1 k_w^2 rho'^2) / (3 f z_min)` at the worst admissible `m_1*`, 1/s.
    pub translational_loop_gain: f64,
    /// `k_w`, the rotational loop gain, 1/s.
    pub rotational_loop_gain: f64,
    /// The heuristic bound on `max(g, k_w) T`: `cos((theta_0_max + d pi) / (2d + 1))`,
    /// half of [`delayed_loop_limit`] (`cos(theta_0_max)` without latency).
    pub limit: f64,
    /// `max(g, k_w) T / limit`: must not exceed 1.
    pub utilization: f64,
    /// The servos' part, when [`SampledLoop::servos`] is given.
    pub servos: Option<ServoMargins>,
}

/// The servos' part of the sampled-loop heuristic ([`ServoClaim`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoMargins {
    /// `min_i a_i / v_i`, 1/s.
    pub rate_bound_per_s: f64,
    /// `beta = max(g, k_w) / rate_bound`: the share of a frame over which the
    /// rate limit ramps a step (the model needs `beta <= 1`).
    pub limiter_fraction: f64,
    /// Half the exact limit of the frozen loop with the servos' response, on
    /// `max(g, k_w) T` ([`servo_loop_limit`]); `None` when `beta >= 1`, where
    /// the model does not apply.
    pub limit: Option<f64>,
    /// `max(g, k_w) T / limit`.
    pub utilization: Option<f64>,
    /// The soft start these gains need ([`soft_start_frames`]); `None` when
    /// the loop gain is at or above the rate bound.
    pub soft_start_frames: Option<usize>,
}

/// The largest share of the servos' rate bound that certified gains use: the
/// margin kept in hand, as the sampled loop keeps half its limit.
pub const RATE_FRACTION: f64 = 0.5;

/// The servos' half-limit on `max(g, k_w) T` with the rate limit ramping a
/// step over up to `beta` of a frame ([`servo_loop_limit`]).
fn servo_bound(
    theta0_max_rad: f64,
    sampled: &SampledLoop,
    servos: &ServoActuator,
    beta: f64,
) -> f64 {
    0.5 * servo_loop_limit(
        theta0_max_rad,
        sampled.latency_frames,
        sampled.hold,
        beta,
        &servos.response,
        sampled.camera_period_s,
    )
}

/// The servos' margins at loop gain `worst` = `max(g, k_w)`, and their claim.
fn servo_margins(
    theta0_max_rad: f64,
    sampled: &SampledLoop,
    servos: &ServoActuator,
    worst: f64,
) -> (ServoMargins, ServoClaim) {
    let beta = worst / servos.rate_bound_per_s;
    // Past the rate bound the model does not apply: no limit to compare with.
    let limit = (beta < 1.0).then(|| servo_bound(theta0_max_rad, sampled, servos, beta));
    let utilization = limit.map(|limit| worst * sampled.camera_period_s / limit);
    let frames = soft_start_frames(servos.rate_bound_per_s, worst, sampled.camera_period_s);
    let claim = if beta >= 1.0 {
        ServoClaim::NotCovered {
            reason: "the loop gain is at or above the servos' rate bound min a_i / v_i, so their acceleration limits act",
        }
    } else if utilization.is_some_and(|u| u > 1.0) {
        ServoClaim::NotCovered {
            reason: "the loop gain times the period is above half the exact limit of the frozen loop with the servos' response",
        }
    } else if !servos.soft_start {
        ServoClaim::NotCovered {
            reason: "no soft start: the first command steps past the acceleration limits",
        }
    } else {
        ServoClaim::Heuristic {
            limiter_fraction: beta,
            lag_s: servos.response.lag_s(),
            soft_start_frames: frames.expect("beta < 1"),
        }
    };
    (
        ServoMargins {
            rate_bound_per_s: servos.rate_bound_per_s,
            limiter_fraction: beta,
            limit,
            utilization,
            soft_start_frames: frames,
        },
        claim,
    )
}

/// Fraction of a limit above which the check warns.
const WARN_FRACTION: f64 = 0.9;

/// `1 / (4 lambda_1^2 k_w)`: the derived minimum of `k_n1`.
///
/// DESIGN.md, "(39)-(42), the law": completing the square in (57) bounds the
/// cross term by `||e_w||^2 / (4 lambda_1 k_n1)`, so `c_w > 0` iff
/// `k_n1 > 1/(4 lambda_1^2 k_w)`. The printed (49), `k_n1 > 1/(lambda_1 k_w)`, does not give (59).
pub fn minimum_k_n1(k_w: f64, lambda_1: f64) -> f64 {
    1.0 / (4.0 * lambda_1 * lambda_1 * k_w)
}

/// `c_w, c_v` of `V' <= -c_w ||e_w||^2 - c_v ||e_v||^2` (the corrected (59)).
pub fn decay_coefficients(gains: &RobustGains, lambda_1: f64) -> (f64, f64) {
    let c_w = lambda_1 * gains.k_w - 1.0 / (4.0 * lambda_1 * gains.k_n1);
    (c_w, lambda_1 * gains.k_v)
}

/// Eq. (52) as corrected: `lambda_0 = min(c_w, c_v) / lambda_4`, `lambda_4 = max(1/2, z1/2)`.
pub fn lambda_0(gains: &RobustGains, lambda_1: f64, z1: f64) -> f64 {
    let (c_w, c_v) = decay_coefficients(gains, lambda_1);
    c_w.min(c_v) / lambda_4(z1)
}

/// Eq. (51): `lambda_3 = min(1/2, z_1*/2)`.
pub fn lambda_3(z1_star: f64) -> f64 {
    (0.5f64).min(0.5 * z1_star)
}

/// Eq. (51): `lambda_4 = max(1/2, z_1*/2)`.
pub fn lambda_4(z1_star: f64) -> f64 {
    (0.5f64).max(0.5 * z1_star)
}

/// The exact stability limit of `h` in the frozen sampled loop with `d` frames of delay,
/// `e_(k+1) = e_k - h mu e_(k-d)`, for every eigenvalue `mu` of `R_off^T` (1 and
/// `e^(+-i theta_0)`) and every mount angle `theta_0 <= theta`:
/// `h* = 2 cos((theta + d pi) / (2d + 1)) = 2 sin((pi/2 - theta) / (2d + 1))`.
///
/// Derivation. The characteristic polynomial is `z^(d+1) - z^d + h mu`. For small
/// `h > 0` its roots are near 0 (d of them) and `1 - h mu` (inside the unit circle as
/// `Re mu > 0`), so the loop is stable until a root reaches the unit circle. A root
/// `z = e^(i w)` needs `h mu = z^d (1 - z) = 2 sin(w/2) e^(i ((d + 1/2) w - pi/2))`:
/// `h = 2 sin(w/2)` with `(d + 1/2) w = pi/2 + theta (mod 2 pi)` for `mu = e^(i theta)`
/// (`e^(-i theta)` gives the conjugate roots). The smallest such `h` is at
/// `w = 2 pi - (pi/2 - theta) / (d + 1/2)`, which is `h*`. It falls as `theta` grows, so
/// the worst admissible mount is `theta_0_max`. With `d = 0` it is `2 cos(theta)`.
pub fn delayed_loop_limit(theta_rad: f64, latency_frames: usize) -> f64 {
    let d = latency_frames as f64;
    // This form (not the sine) gives exactly 2 cos(theta) at d = 0.
    2.0 * ((theta_rad + d * std::f64::consts::PI) / (2.0 * d + 1.0)).cos()
}

/// The exact stability limit of `h` in the frozen sampled loop with `d` frames of
/// delay when each new twist is ramped in over one period ([`TwistHold::Ramp`]):
/// `e_(k+1) = e_k - h mu (e_(k-d) + e_(k-d-1)) / 2`, for every eigenvalue `mu` of
/// `R_off^T` and every mount angle `theta_0 <= theta`:
/// `h* = 2 tan((pi/2 - theta) / (2d + 2))`.
///
/// Derivation. The twist applied over `[t_(k+d), t_(k+d+1))` ramps from `u_(k-1)` to
/// `u_k`, so its integral over the period is `T (u_(k-1) + u_k) / 2`. The
/// characteristic polynomial is `z^(d+2) - z^(d+1) + h mu (z + 1) / 2`; as for
/// [`delayed_loop_limit`] the loop is stable for small `h > 0` (roots near 0 and
/// `1 - h mu`) until a root reaches the unit circle. `z = -1` is never a root, and
/// `z = e^(i w)` needs `h mu = 2 z^(d+1) (1 - z) / (1 + z) = 2 tan(w/2)
/// e^(i ((d + 1) w - pi/2))`, so for `w` in `(0, pi)` `h = 2 tan(w/2)` with
/// `(d + 1) w = pi/2 - theta (mod 2 pi)` for `mu = e^(-i theta)` (`w` in `(pi, 2 pi)`
/// gives the conjugates). `tan` rises on `(0, pi/2)`, so the least `h` is at
/// `w = (pi/2 - theta) / (d + 1)`, which is `h*`; it falls as `theta` grows. At
/// `theta = 0, d = 0` it is 2, as without the ramp; the ramp costs less than a
/// frame of latency (`2 tan(x / 2) > 2 sin(x / 3)` for `x = pi/2 - theta` in `(0, pi/2]`).
pub fn ramped_loop_limit(theta_rad: f64, latency_frames: usize) -> f64 {
    let d = latency_frames as f64;
    2.0 * ((std::f64::consts::FRAC_PI_2 - theta_rad) / (2.0 * d + 2.0)).tan()
}

/// The sampled-loop heuristic's bound on `g T`: half the exact limit of the
/// frozen loop at `theta_0_max` for this hold (the margin policy of
/// [`translational_loop_gain`]).
fn sampled_bound(theta0_max_rad: f64, sampled: &SampledLoop) -> f64 {
    0.5 * match sampled.hold {
        TwistHold::ZeroOrder => delayed_loop_limit(theta0_max_rad, sampled.latency_frames),
        TwistHold::Ramp => ramped_loop_limit(theta0_max_rad, sampled.latency_frames),
    }
}

/// The translational loop gain of the sampled-loop condition, 1/s:
/// `g = (k_v / f + k_n1 k_w^2 rho'^2) / (3 f z_min)` at `|m_1*| = offset`, `alpha_1 = 1`.
///
/// Derivation (the exact form checked by [`check_gains`]). Near the goal freeze
/// `m_1 = m_1*`, `alpha_1 = 1`, `L = L_v(m_1*)`, and neglect the rotation (it
/// decays in its own loop, checked below). A zero-order hold keeps the
/// base-frame `v_e` of (39) constant over a period `T`, so (35) gives
/// `e_(k+1) = e_k - h L R_off^T L^T e_k` with `h = T G / z_1*` and
/// `G = k_v/f + k_n1 k_w^2 rho'^2`. With `y = L^T e_k`, (37) and `||L||^2 = 1/(3f)`:
///
/// `||e_(k+1)||^2 <= ||e_k||^2 - h (2 lambda_1 - h / (3f)) ||y||^2`.
///
/// The guaranteed decrease per sample is positive iff `h / (3f) < 2 lambda_1`, and
/// is largest at `h / (3f) = lambda_1`; up to there it is at least half the
/// continuous-time decrease `2 h lambda_1 ||y||^2` over the same interval. The
/// check therefore requires `g T <= lambda_1` with `g = G / (3 f z_min)`, using
/// `z_min <= z_1*`. At `m_1* = 0` this is DESIGN.md's `g = (3 k_v + k_n1 k_w^2 rho^2) / z_min`
/// and `g T < cos(theta_0_max)`; there `L = I` and the eigenvalues of `R_off^T`
/// include `e^(+-i theta_0)`, so `|1 - g T e^(i theta_0)| < 1` iff `g T < 2 cos(theta_0)`:
/// `2 lambda_1` is the exact stability limit of the frozen loop, and the factor 2
/// kept in hand covers the neglected couplings (rotation during the hold, the
/// change of `L_v`, `alpha_1 != 1`). The rotation loop `e_w' = -k_w L_w R_off^T e_w`
/// gives the same condition with `G = k_w`, `L = I`: `k_w T <= lambda_1`.
///
/// With `d` frames of latency the frozen loop is `e_(k+1) = e_k - h M e_(k-d)`, and the
/// same policy keeps half of its exact limit along the eigenvalue directions of
/// `R_off^T`, [`delayed_loop_limit`]: `max(g, k_w) T <= cos((theta_0_max + d pi) / (2d + 1))`,
/// which is the condition above at `d = 0`. This is a heuristic, not a proof: the
/// factor 2 is assumed, not shown, to cover the neglected couplings; for `m_1* != 0`
/// the delayed loop is bounded through `||L||^2` only; and dropped frames (a hold of
/// random length) are not modelled at all ([`Coverage`]).
pub fn translational_loop_gain(
    gains: &RobustGains,
    bounds: &RobustBounds,
    sampled: &SampledLoop,
) -> f64 {
    let m = Vector2::new(sampled.reference_offset_max, 0.0);
    let f = f_bound(&m);
    let rho = rho_prime(&m, bounds.z_max_m, 1.0, bounds.t_max_m);
    (gains.k_v / f + gains.k_n1 * gains.k_w * gains.k_w * rho * rho) / (3.0 * f * sampled.z_min_m)
}

/// Checks the bounds alone: `z_max > 0`, `t_max >= 0`, `0 <= theta_0_max < 90 deg`, and
/// for a camera a positive period, `0 < z_min <= z_max` and `|m_1*|` bound `>= 0`.
fn check_bounds(bounds: &RobustBounds, sampled: Option<&SampledLoop>) -> Result<(), ControlError> {
    positive("z_max_m", bounds.z_max_m)?;
    if !(bounds.t_max_m.is_finite() && bounds.t_max_m >= 0.0) {
        return Err(ControlError::InvalidParameter {
            name: "t_max_m",
            value: bounds.t_max_m,
            requirement: "must be finite and non-negative (0 for a camera at the flange origin)"
                .into(),
        });
    }
    if !(0.0..std::f64::consts::FRAC_PI_2).contains(&bounds.theta0_max_rad) {
        return Err(ControlError::MountBoundTooLarge {
            theta0_max_deg: bounds.theta0_max_rad.to_degrees(),
        });
    }
    if let Some(s) = sampled {
        positive("camera_period_s", s.camera_period_s)?;
        positive("z_min_m", s.z_min_m)?;
        if s.z_min_m > bounds.z_max_m {
            return Err(ControlError::InvalidParameter {
                name: "z_min_m",
                value: s.z_min_m,
                requirement: format!("must not exceed z_max_m = {}", bounds.z_max_m),
            });
        }
        if !(s.reference_offset_max.is_finite() && s.reference_offset_max >= 0.0) {
            return Err(ControlError::InvalidParameter {
                name: "reference_offset_max",
                value: s.reference_offset_max,
                requirement: "must be finite and non-negative".into(),
            });
        }
    }
    Ok(())
}

/// Checks gains and bounds: positive gains, `theta_0_max < 90 deg`,
/// `k_n1 > 1/(4 lambda_1^2 k_w)` (the continuous-time conditions of Theorem 1, a proof),
/// and with a camera the sampled-loop heuristic
/// `max(g, k_w) T <= cos((theta_0_max + d pi) / (2d + 1))` (see [`translational_loop_gain`]).
/// Returns the certificate with its [`Coverage`]; margins within 10% of a limit are warnings.
pub fn check_gains(
    gains: &RobustGains,
    bounds: &RobustBounds,
    sampled: Option<&SampledLoop>,
) -> Result<Certificate, ControlError> {
    positive("k_v", gains.k_v)?;
    positive("k_w", gains.k_w)?;
    positive("k_n1", gains.k_n1)?;
    check_bounds(bounds, sampled)?;
    let theta_max = bounds.theta0_max_rad;
    let lambda_1 = theta_max.cos();
    let k_n1_min = minimum_k_n1(gains.k_w, lambda_1);
    if gains.k_n1 <= k_n1_min {
        return Err(ControlError::DampingGainTooSmall {
            k_n1: gains.k_n1,
            minimum: k_n1_min,
            k_w: gains.k_w,
            theta0_max_deg: theta_max.to_degrees(),
        });
    }
    let mut warnings = Vec::new();
    if gains.k_n1 * WARN_FRACTION < k_n1_min {
        warnings.push(format!(
            "k_n1 = {:.6} is within 10% of its minimum {:.6}: c_w = lambda_1 k_w (1 - k_n1_min/k_n1) \
             is small, so the certified rate lambda_0 is small",
            gains.k_n1, k_n1_min
        ));
    }
    let mut servo_claim = ServoClaim::NotModelled;
    let sampled_margins = match sampled {
        None => None,
        Some(s) => {
            let g = translational_loop_gain(gains, bounds, s);
            let worst = g.max(gains.k_w);
            let product = worst * s.camera_period_s;
            let limit = sampled_bound(theta_max, s);
            if product > limit {
                let which = if g >= gains.k_w {
                    "translational"
                } else {
                    "rotational"
                };
                return Err(ControlError::SampledLoopTooFast {
                    which,
                    loop_gain: worst,
                    camera_period_s: s.camera_period_s,
                    product,
                    limit,
                    theta0_max_deg: theta_max.to_degrees(),
                    latency_frames: s.latency_frames,
                    bound: s.hold.bound_formula(),
                    hold: s.hold.note(),
                    max_period_s: limit / worst,
                });
            }
            if product > WARN_FRACTION * limit {
                warnings.push(format!(
                    "sampled loop: g T = {product:.4} is within 10% of its heuristic bound {limit:.4}"
                ));
            }
            let servos = s.servos.map(|servos| {
                let (margins, claim) = servo_margins(theta_max, s, &servos, worst);
                servo_claim = claim;
                margins
            });
            Some(SampledMargins {
                translational_loop_gain: g,
                rotational_loop_gain: gains.k_w,
                limit,
                utilization: product / limit,
                servos,
            })
        }
    };
    let (c_w, c_v) = decay_coefficients(gains, lambda_1);
    let lambda_4 = lambda_4(bounds.z_max_m);
    let lambda_0 = c_w.min(c_v) / lambda_4;
    Ok(Certificate {
        lambda_1,
        k_n1_min,
        c_w,
        c_v,
        lambda_4,
        lambda_0,
        convergence_time_s: 1e6f64.ln() / lambda_0,
        sampled: sampled_margins,
        coverage: Coverage::new(sampled, servo_claim),
        warnings,
    })
}

/// The largest `k = k_v = k_w` (capped at `k_cap`) with `k_n1 = k_n1_factor * 1/(4 lambda_1^2 k)`
/// that uses at most `fraction` of the sampled-loop bound (`fraction <= 1`).
///
/// With `k_n1 k_w^2 = k_n1_factor k / (4 lambda_1^2)` the loop gain is linear in `k`:
/// `g = k (1/f + k_n1_factor rho'^2 / (4 lambda_1^2)) / (3 f z_min)`, so the answer is closed-form.
pub fn largest_certified_gains(
    k_cap: f64,
    k_n1_factor: f64,
    fraction: f64,
    bounds: &RobustBounds,
    sampled: Option<&SampledLoop>,
) -> Result<RobustGains, ControlError> {
    positive("k_cap", k_cap)?;
    if !(k_n1_factor.is_finite() && k_n1_factor > 1.0) {
        return Err(ControlError::InvalidParameter {
            name: "k_n1_factor",
            value: k_n1_factor,
            requirement: "must be finite and above 1 (k_n1 must exceed its minimum)".into(),
        });
    }
    let lambda_1 = bounds.theta0_max_rad.cos();
    let k = match sampled {
        None => k_cap,
        Some(s) => {
            let unit = RobustGains {
                k_v: 1.0,
                k_w: 1.0,
                k_n1: minimum_k_n1(1.0, lambda_1) * k_n1_factor,
            };
            let g_per_k = translational_loop_gain(&unit, bounds, s).max(1.0);
            let limit = sampled_bound(bounds.theta0_max_rad, s);
            // 1e-12 below the closed form: its round-off may land an ulp above the bound.
            k_cap.min(fraction * limit / (g_per_k * s.camera_period_s) * (1.0 - 1e-12))
        }
    };
    let gains = RobustGains {
        k_v: k,
        k_w: k,
        k_n1: k_n1_factor * minimum_k_n1(k, lambda_1),
    };
    check_gains(&gains, bounds, sampled)?;
    Ok(gains)
}

/// Gains with their certificate, from [`fastest_certified_gains`].
#[derive(Debug, Clone, PartialEq)]
pub struct CertifiedGains {
    /// The gains.
    pub gains: RobustGains,
    /// Their certificate, as [`check_gains`] returns it.
    pub certificate: Certificate,
}

/// Relative margin kept below the sampled-loop bound, so that round-off in the
/// closed form cannot make [`check_gains`] refuse the optimum.
const OPTIMUM_BACKOFF: f64 = 1e-9;

/// The gains with the fastest certified rate `lambda_0` (corrected eq. 52) that the
/// sampled-loop heuristic accepts for these bounds and this camera (period, `z_min`,
/// reference offset, latency), with their certificate. Issue 14, item 6.
///
/// With [`SampledLoop::servos`] the budget `G` below is also at most the
/// servos' half-limit with the rate limit ramping up to half a frame, over
/// `T`, and [`RATE_FRACTION`] of their rate bound: so `beta <= 1/2`, a soft
/// start exists, and the servos are covered ([`ServoClaim::Heuristic`]): the
/// check at the gains' own `beta <= 1/2` evaluates the servos' limit on a
/// subset of the budget's ramp shares ([`servo_loop_limit`]), so it passes.
///
/// Derivation. With `G = bound / T` (the bound of [`check_gains`]) the constraints
/// are `a k_v + b k_n1 k_w^2 <= G` (`g` of [`translational_loop_gain`] is linear in
/// `k_v` and in `k_n1 k_w^2`: `a = 1/(3 f^2 z_min)`, `b = rho'^2 / (3 f z_min)`) and
/// `k_w <= G`. At the optimum `c_v = c_w` (else lowering the faster one frees budget
/// for the slower) and the `g` constraint is active. Write `u = 1/(4 lambda_1 k_n1)`, so
/// `c = lambda_1 k_v = lambda_1 k_w - u`: the constraint becomes
/// `(a/lambda_1) u^2 + (G - a k_w) u - b k_w^2 / (4 lambda_1) >= 0`, whose positive root
/// `u*(k_w)` is the least `u`. The feasible set of `(k_w, u)` is convex (`k_w^2 / u` is
/// jointly convex), so `c(k_w) = lambda_1 k_w - u*(k_w)` is concave on `(0, G]` and a
/// golden-section search finds its maximum. `lambda_0 = c / lambda_4`.
///
/// The optimum lies `1e-9` (relative) inside the bound; the certificate is only as
/// strong as its [`Coverage`] (the sampled part is a heuristic).
pub fn fastest_certified_gains(
    bounds: &RobustBounds,
    sampled: &SampledLoop,
) -> Result<CertifiedGains, ControlError> {
    check_bounds(bounds, Some(sampled))?;
    let mut budget = sampled_bound(bounds.theta0_max_rad, sampled) / sampled.camera_period_s;
    if let Some(servos) = &sampled.servos {
        let servo_limit = servo_bound(bounds.theta0_max_rad, sampled, servos, RATE_FRACTION);
        budget = budget
            .min(servo_limit / sampled.camera_period_s)
            .min(RATE_FRACTION * servos.rate_bound_per_s);
    }
    let gains = fastest_within(budget * (1.0 - OPTIMUM_BACKOFF), bounds, sampled);
    let certificate = check_gains(&gains, bounds, Some(sampled))?;
    Ok(CertifiedGains { gains, certificate })
}

/// The gains with the fastest `lambda_0` whose loop gains stay within
/// `budget` (1/s): [`fastest_certified_gains`]'s optimization.
fn fastest_within(budget: f64, bounds: &RobustBounds, sampled: &SampledLoop) -> RobustGains {
    let lambda_1 = bounds.theta0_max_rad.cos();
    // The coefficients of g, from the formula the check uses.
    let a = translational_loop_gain(
        &RobustGains {
            k_v: 1.0,
            k_w: 0.0,
            k_n1: 0.0,
        },
        bounds,
        sampled,
    );
    let b = translational_loop_gain(
        &RobustGains {
            k_v: 0.0,
            k_w: 1.0,
            k_n1: 1.0,
        },
        bounds,
        sampled,
    );
    let least_u = |k_w: f64| {
        let (qa, qb, qc) = (
            a / lambda_1,
            budget - a * k_w,
            b * k_w * k_w / (4.0 * lambda_1),
        );
        let root = (qb * qb + 4.0 * qa * qc).sqrt();
        // The cancellation-free form of the positive root for either sign of qb.
        if qb >= 0.0 {
            2.0 * qc / (qb + root)
        } else {
            (root - qb) / (2.0 * qa)
        }
    };
    let rate = |k_w: f64| lambda_1 * k_w - least_u(k_w);
    let k_w = golden_minimum(|k_w| -rate(k_w), 0.0, budget);
    RobustGains {
        k_v: rate(k_w) / lambda_1,
        k_w,
        k_n1: 1.0 / (4.0 * lambda_1 * least_u(k_w)),
    }
}

/// The robust 2.5D visual servo law, eqs. (39)-(42):
///
/// `v_e = (1/alpha_1) (k_v / f R_0 L_v^T e_v + R_0 v_R)`, `v_R = k_n1 k_w^2 rho'^2 L_v^T e_v`,
/// `w_e = k_w R_0 e_w`,
///
/// with both parts in the base frame (DESIGN.md, the (34) note), `v_R` as printed in
/// (42) with `k_w^2` (DESIGN.md: (44), (55), (57) show `k_w` where `k_w^2` belongs),
/// `f` in its stable form, and `rho'` (equal to `rho` of (43) when `t_max = 0`).
#[derive(Debug, Clone, PartialEq)]
pub struct Robust25D {
    config: RobustConfig,
    certificate: Certificate,
}

impl Robust25D {
    /// Checks the configuration ([`check_gains`]) and builds the law.
    pub fn new(config: RobustConfig) -> Result<Self, ControlError> {
        let certificate = check_gains(&config.gains, &config.bounds, config.sampled.as_ref())?;
        Ok(Self {
            config,
            certificate,
        })
    }

    /// The law with the fastest certified gains for `bounds` and `sampled`
    /// ([`fastest_certified_gains`]), keeping the certificate of that search's
    /// own gain check.
    pub fn certified(
        bounds: RobustBounds,
        sampled: SampledLoop,
        reference: ReferenceFeature,
    ) -> Result<Self, ControlError> {
        let CertifiedGains { gains, certificate } = fastest_certified_gains(&bounds, &sampled)?;
        Ok(Self {
            config: RobustConfig {
                gains,
                bounds,
                sampled: Some(sampled),
                reference,
            },
            certificate,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &RobustConfig {
        &self.config
    }

    /// The certificate computed at construction.
    pub fn certificate(&self) -> &Certificate {
        &self.certificate
    }

    /// What a torque law needs to dominate this law's coupling
    /// (docs/control-backstepping.md): the reference feature's measured depth
    /// ratio `alpha_1` and `rho'` of (43) at its measured image point and the
    /// user's bounds, `(alpha_1, rho')`.
    pub fn coupling(&self, measurement: &Measurement) -> Result<(f64, f64), ControlError> {
        measurement.check()?;
        let reference = self.config.reference.select(measurement)?;
        let bounds = &self.config.bounds;
        let rho = rho_prime(
            &reference.normalized,
            bounds.z_max_m,
            reference.alpha,
            bounds.t_max_m,
        );
        Ok((reference.alpha, rho))
    }
}

impl Controller for Robust25D {
    fn name(&self) -> &str {
        "robust-2.5d"
    }

    /// The gain check ran once, in [`Robust25D::new`]: its warnings.
    fn validate(&self) -> Result<Validation, ControlError> {
        Ok(Validation {
            warnings: self.certificate.warnings.clone(),
        })
    }

    /// Eqs. (39)-(42).
    fn compute(&mut self, measurement: &Measurement) -> Result<EndEffectorTwist, ControlError> {
        measurement.check()?;
        let reference = self.config.reference.select(measurement)?;
        if let Some(s) = &self.config.sampled {
            // The certificate holds for the camera period and reference offset it was checked for.
            if measurement.camera_period_s > s.camera_period_s * (1.0 + 1e-9) {
                return Err(ControlError::OutsideValidatedConfiguration(format!(
                    "camera period {} s exceeds the {} s the gains were checked for",
                    measurement.camera_period_s, s.camera_period_s
                )));
            }
            let offset = reference.desired_normalized.norm();
            if offset > s.reference_offset_max * (1.0 + 1e-9) + 1e-12 {
                return Err(ControlError::OutsideValidatedConfiguration(format!(
                    "reference feature {} has |m_1*| = {offset} above the bound {} the gains were checked for",
                    reference.id, s.reference_offset_max
                )));
            }
        }
        let gains = &self.config.gains;
        let bounds = &self.config.bounds;
        let m = &reference.normalized;
        let alpha = reference.alpha;
        let e_w = rotation_error(&measurement.motion.rotation); // (17)
        let e_v = translation_error(m, &reference.desired_normalized, alpha); // (21)-(24)
        let lvt_ev = l_v(m).transpose() * e_v;
        let rho = rho_prime(m, bounds.z_max_m, alpha, bounds.t_max_m); // (43), rho'
        let v_r = gains.k_n1 * gains.k_w * gains.k_w * rho * rho * lvt_ev; // (42)
        let r0 = &measurement.flange_rotation;
        let v_e = r0 * ((gains.k_v / f_bound(m)) * lvt_ev + v_r) / alpha; // (39), (41)
        let w_e = gains.k_w * (r0 * e_w); // (40)
        Ok(EndEffectorTwist {
            linear: v_e,
            angular: w_e,
        })
    }
}
