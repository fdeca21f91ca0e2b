//! The velocity servos between the commanded and the measured joint velocity,
//! as the robust law's sampled-loop heuristic models them (issue 21, item 2;
//! docs/control-servos.md).
//!
//! A servo integrates its commanded joint velocity into a reference whose
//! acceleration is limited to `a_i`, and a PD (`K`, `D`) drives the link
//! inertia `I` after it. In the linearized loop the command changes once per
//! frame by at most `g T v_i` on joint `i` (`g` the loop gain, `v_i` the speed
//! limit the IK keeps), so the rate limiter turns each step into a ramp over
//! at most `beta = g / min_i(a_i / v_i)` of the frame; the PD then lags the
//! reference by a transient whose position error returns to zero. Both make
//! the displacement of a frame a weighted sum of the commands of this frame
//! and the ones before it ([`displacement_weights`]), and the frozen sampled
//! loop with those weights has an exact stability limit ([`mixed_loop_limit`]).

use std::f64::consts::{PI, TAU};

use nalgebra::{Complex, Matrix5, Vector5};

/// How the twist reaches the plant between camera frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TwistHold {
    /// Held constant from the frame it is applied at (the velocity interface).
    #[default]
    ZeroOrder,
    /// Ramped linearly over one period from the twist in force to the new one
    /// (the backstepping law's first-order hold, so that its reference is
    /// differentiable); [`crate::ramped_loop_limit`].
    Ramp,
}

impl TwistHold {
    /// The heuristic's bound on `g T` for this hold, as a formula.
    pub fn bound_formula(self) -> &'static str {
        match self {
            TwistHold::ZeroOrder => "cos((theta_0_max + d pi)/(2d + 1))",
            TwistHold::Ramp => "tan((pi/2 - theta_0_max)/(2d + 2))",
        }
    }

    /// How a description of the sampled loop names the hold: nothing for
    /// the zero-order hold every velocity-level law has.
    pub fn note(self) -> &'static str {
        match self {
            TwistHold::ZeroOrder => "",
            TwistHold::Ramp => ", the twist ramped in over a period",
        }
    }
}

/// One joint servo's linear response: the PD on the reference position and
/// velocity, driving the link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoResponse {
    /// The believed link inertia about the joint, kg m^2 (the diagonal of the
    /// mass matrix at a configuration).
    pub inertia: f64,
    /// The PD's stiffness, N m / rad.
    pub stiffness: f64,
    /// The PD's damping, N m s / rad.
    pub damping: f64,
}

impl ServoResponse {
    /// `I / D`, s: the position lag, per unit of a velocity step, that the
    /// PD's transient opens before it closes again (at `K / D`).
    pub fn lag_s(&self) -> f64 {
        self.inertia / self.damping
    }
}

/// What the gain check knows of the servos, all from what a user states: the
/// `[servo]` table, the robot's speed limits and its believed inertia.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoActuator {
    /// The slowest joint's response (the largest [`ServoResponse::lag_s`]).
    pub response: ServoResponse,
    /// `min_i a_i / v_i`, 1/s: a loop gain below it changes a command within
    /// the speed limits by less than the acceleration limit allows in a frame.
    pub rate_bound_per_s: f64,
    /// Whether the plant ramps the twist in over the first frames
    /// ([`SoftStart`]), so that the start steps within the acceleration
    /// limits too. Without it the first command jumps by up to `v_i`.
    pub soft_start: bool,
}

impl ServoActuator {
    /// The actuator of joints with these responses, acceleration limits
    /// `a_i` (rad/s^2) and speed limits `v_i` (rad/s).
    pub fn of_joints(
        responses: &[ServoResponse],
        max_acceleration: &[f64],
        speed_limits: &[f64],
        soft_start: bool,
    ) -> Option<Self> {
        let response = responses
            .iter()
            .copied()
            .max_by(|a, b| a.lag_s().total_cmp(&b.lag_s()))?;
        let rate_bound_per_s = max_acceleration
            .iter()
            .zip(speed_limits)
            .map(|(a, v)| a / v)
            .fold(f64::INFINITY, f64::min);
        Some(Self {
            response,
            rate_bound_per_s,
            soft_start,
        })
    }
}

/// The soft start: the twist scaled by `min(1, (k + 1) / frames)` on the
/// `k`-th frame of servoing, so that the command rises to its first value in
/// steps the acceleration limits allow ([`soft_start_frames`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SoftStart {
    /// Frames over which the twist rises to its full value (1: no ramp).
    pub frames: usize,
}

impl SoftStart {
    /// The scale of the twist commanded on frame `k` (0 the first) of servoing.
    pub fn factor(self, frame: usize) -> f64 {
        ((frame + 1) as f64 / self.frames.max(1) as f64).min(1.0)
    }
}

/// The frames a soft start needs at loop gain `g` (1/s) and period `T`:
/// `ceil(1 / (T (r - g)))` with `r = min_i a_i / v_i`, `None` when `g >= r`.
///
/// Derivation. On frame `k` the ramp commands `s_k q_k`, `s_k = (k + 1) / N`,
/// with `|q_(k,i)| <= v_i` and `|q_(k,i) - q_(k-1,i)| <= g T v_i` in the
/// linearized loop, so the command changes by at most
/// `|s_k - s_(k-1)| v_i + s_k g T v_i <= v_i (1/N + g T)`. That is within the
/// `a_i T` a frame allows when `1/N <= T (a_i / v_i - g)` for every joint.
pub fn soft_start_frames(rate_bound_per_s: f64, loop_gain: f64, period_s: f64) -> Option<usize> {
    let slack = rate_bound_per_s - loop_gain;
    (slack > 0.0).then(|| (1.0 / (period_s * slack) - 1e-9).ceil().max(1.0) as usize)
}

/// The share of a command's displacement that the PD may still owe when its
/// transient is cut: a soft servo (`soft-servos`: 3 /s of decay) would
/// otherwise carry a thousand weights at 125 Hz, each costing the limit's
/// search a term at every point.
pub const TAIL_TOLERANCE: f64 = 1e-7;

/// A ramp over less of a frame than this is a step (a shorter one would
/// divide by nearly nothing).
const MIN_RAMP_SHARE: f64 = 1e-9;

/// Longest tail of the PD's transient followed, frames.
const MAX_TAIL_FRAMES: usize = 4000;

/// The joint's displacement over the frames after one unit command, as a
/// fraction of the period: `w_j` for the frame `j` after the command starts
/// (`sum w_j = 1`). The command is held as `hold` says; `limiter_fraction`
/// (`beta` in `[0, 1]`) of each zero-order step is ramped by the servos'
/// rate limit; `servo` is the PD after it (`None`: the joint follows its
/// reference exactly).
///
/// Without a servo the weights are the hold's own: `[1 - beta/2, beta/2]` for
/// a zero-order hold ramped over `beta T` (`[1]` at `beta = 0`), `[1/2, 1/2]`
/// for the ramp. With one, the reference and the PD's response are
/// integrated exactly (a matrix exponential per segment of constant
/// reference acceleration) until the transient is below [`TAIL_TOLERANCE`] of
/// the command, the rest of it added to the last weight (so the limit is
/// right to about that fraction).
pub fn displacement_weights(
    hold: TwistHold,
    limiter_fraction: f64,
    servo: Option<&ServoResponse>,
    period_s: f64,
) -> Vec<f64> {
    let beta = limiter_fraction.clamp(0.0, 1.0);
    let Some(servo) = servo else {
        return hold_weights(hold, beta);
    };
    let profile = Profile::of_unit_command(hold, beta, period_s);
    let (i, k, d) = (servo.inertia, servo.stiffness, servo.damping);
    // x = [r, r', q, q', r'']: the reference, the joint, the reference's acceleration.
    let mut a = Matrix5::zeros();
    a[(0, 1)] = 1.0;
    a[(1, 4)] = 1.0;
    a[(2, 3)] = 1.0;
    a[(3, 0)] = k / i;
    a[(3, 1)] = d / i;
    a[(3, 2)] = -k / i;
    a[(3, 3)] = -d / i;
    let mut x = Vector5::zeros();
    let mut t = 0.0;
    // Runs the profile from `t` to `until`, breakpoint by breakpoint.
    let run_to = |x: &mut Vector5<f64>, t: &mut f64, until: f64| {
        let mut points: Vec<f64> = profile
            .breakpoints()
            .filter(|&p| p > *t + profile.tolerance && p < until - profile.tolerance)
            .collect();
        points.sort_by(f64::total_cmp);
        points.push(until);
        for p in points {
            x[1] += profile.jump_at(*t);
            x[4] = profile.acceleration_at(*t);
            *x = (a * (p - *t)).exp() * *x;
            *t = p;
        }
    };
    let mut weights = Vec::new();
    let mut q_at_frame = 0.0;
    for frame in 1..=MAX_TAIL_FRAMES {
        run_to(&mut x, &mut t, frame as f64 * period_s);
        weights.push((x[2] - q_at_frame) / period_s);
        q_at_frame = x[2];
        let settled =
            (x[0] - x[2]).abs() < TAIL_TOLERANCE * period_s && x[3].abs() < TAIL_TOLERANCE;
        if t >= profile.end() - profile.tolerance && settled {
            break;
        }
    }
    // What the transient still owes, so that the weights sum to the command's
    // whole displacement (one period's worth).
    if let Some(last) = weights.last_mut() {
        *last += (x[0] - x[2]) / period_s;
    }
    weights
}

/// The reference velocity of a unit command: jumps and segments of constant
/// acceleration, times in seconds from the frame the command starts.
struct Profile {
    /// `(time, velocity change)`.
    jumps: Vec<(f64, f64)>,
    /// `(start, end, acceleration)`.
    ramps: Vec<(f64, f64, f64)>,
    /// Times closer than this are one.
    tolerance: f64,
}

impl Profile {
    fn of_unit_command(hold: TwistHold, beta: f64, period_s: f64) -> Self {
        let (jumps, ramps) = match hold {
            TwistHold::Ramp => (
                vec![],
                vec![
                    (0.0, period_s, 1.0 / period_s),
                    (period_s, 2.0 * period_s, -1.0 / period_s),
                ],
            ),
            TwistHold::ZeroOrder if beta <= MIN_RAMP_SHARE => {
                (vec![(0.0, 1.0), (period_s, -1.0)], vec![])
            }
            TwistHold::ZeroOrder => {
                let ramp = beta * period_s;
                (
                    vec![],
                    vec![
                        (0.0, ramp, 1.0 / ramp),
                        (period_s, period_s + ramp, -1.0 / ramp),
                    ],
                )
            }
        };
        Self {
            jumps,
            ramps,
            tolerance: 1e-12 * period_s,
        }
    }

    fn breakpoints(&self) -> impl Iterator<Item = f64> + '_ {
        self.jumps
            .iter()
            .map(|j| j.0)
            .chain(self.ramps.iter().flat_map(|r| [r.0, r.1]))
    }

    /// When the reference velocity is back at rest.
    fn end(&self) -> f64 {
        self.breakpoints().fold(0.0, f64::max)
    }

    fn jump_at(&self, t: f64) -> f64 {
        self.jumps
            .iter()
            .filter(|j| (j.0 - t).abs() <= self.tolerance)
            .map(|j| j.1)
            .sum()
    }

    /// The acceleration in force just after `t`.
    fn acceleration_at(&self, t: f64) -> f64 {
        self.ramps
            .iter()
            .filter(|r| r.0 <= t + self.tolerance && t + self.tolerance < r.1)
            .map(|r| r.2)
            .sum()
    }
}

/// Ramp shares at which [`servo_loop_limit`] evaluates the loop: `k / 16`.
const SHARE_STEPS: usize = 16;

/// The exact limit of the frozen loop with the servos' response when the rate
/// limit ramps each step over any share of a frame up to `limiter_fraction`:
/// the least [`mixed_loop_limit`] over the shares `k / 16` up to `beta`
/// rounded up onto that grid, with
/// the PD of `servo` and without one. The share varies from frame to frame
/// with the command's change, and the joints' inertias lie between none and
/// the slowest joint's; the limit is not monotone in either (a little mixing
/// raises it at small angles, lowers it at large ones), so the least over
/// both ends of the range is the one that holds for all of them (tested on
/// finer grids of shares and inertias).
pub fn servo_loop_limit(
    theta_rad: f64,
    latency_frames: usize,
    hold: TwistHold,
    limiter_fraction: f64,
    servo: &ServoResponse,
    period_s: f64,
) -> f64 {
    let beta = limiter_fraction.clamp(0.0, 1.0);
    // A fixed grid of shares up to `beta` rounded up onto it: a larger `beta`
    // only adds shares, so the limit never rises with `beta`.
    let top = (beta * SHARE_STEPS as f64 - 1e-9).ceil().max(0.0) as usize;
    (0..=top)
        .map(|k| k as f64 / SHARE_STEPS as f64)
        .flat_map(|share| {
            [Some(servo), None]
                .map(|pd| displacement_weights(hold, share, pd, period_s))
                .map(|weights| mixed_loop_limit(theta_rad, latency_frames, &weights))
        })
        .fold(f64::INFINITY, f64::min)
}

/// The hold's own weights, the joint following its reference exactly.
fn hold_weights(hold: TwistHold, beta: f64) -> Vec<f64> {
    match hold {
        TwistHold::Ramp => vec![0.5, 0.5],
        TwistHold::ZeroOrder if beta <= MIN_RAMP_SHARE => vec![1.0],
        TwistHold::ZeroOrder => vec![1.0 - 0.5 * beta, 0.5 * beta],
    }
}

/// Grid points per unit of the polynomial's degree on the unit circle.
const GRID_PER_DEGREE: usize = 64;

/// The exact stability limit of `h` in the frozen sampled loop
/// `e_(k+1) = e_k - h mu sum_j w_j e_(k-d-j)` for every eigenvalue `mu` of
/// `R_off^T` (1 and `e^(+-i theta_0)`) and every mount angle
/// `theta_0 <= theta`: [`crate::delayed_loop_limit`] for `w = [1]`,
/// [`crate::ramped_loop_limit`] for `w = [1/2, 1/2]`.
///
/// Derivation. With `m = d + n - 1` (`n` weights) the characteristic
/// polynomial is `z^m (z - 1) + h mu W(z)`, `W(z) = sum_j w_j z^(n-1-j)`. For
/// small `h > 0` its roots are near 0 and `1 - h mu` (`W(1) = 1`, `Re mu > 0`),
/// so the loop is stable until a root reaches the unit circle, at
/// `h mu = F(w) = z^m (1 - z) / W(z)`, `z = e^(i w)`. As the weights are real,
/// `F(2 pi - w)` is the conjugate of `F(w)`, so the conjugate eigenvalues need
/// no second scan: the limit is the least `|F(w)|` over `w` in `(0, 2 pi)` with
/// `arg F(w)` in `[0, theta]`. It is found on a grid and refined by bisection
/// where `arg F` crosses an end of the range, or by golden section at an
/// interior minimum of `|F|`. Returns infinity if no `w` qualifies.
pub fn mixed_loop_limit(theta_rad: f64, latency_frames: usize, weights: &[f64]) -> f64 {
    let n = weights.len();
    let m = latency_frames + n - 1;
    let boundary = |w: f64| -> Complex<f64> {
        let z = Complex::from_polar(1.0, w);
        let mut sum = Complex::new(0.0, 0.0);
        for &weight in weights {
            sum = sum * z + weight;
        }
        z.powu(m as u32) * (Complex::new(1.0, 0.0) - z) / sum
    };
    let wrap = |angle: f64| (angle + PI).rem_euclid(TAU) - PI;
    let in_range = |phase: f64| phase.rem_euclid(TAU) <= theta_rad;
    // The grid runs from just after 0 to just before 2 pi, where |F| -> 0 and
    // the crossings of a bound near 90 deg lie; the phase of F is unwrapped
    // along it (it turns by less than pi between neighbours: F's phase grows
    // about m + n per radian).
    let count = GRID_PER_DEGREE * (m + n + 2);
    let (first, last) = (1e-9, TAU - 1e-9);
    let mut samples: Vec<(f64, Complex<f64>, f64)> = Vec::with_capacity(count);
    for i in 0..count {
        let w = first + (last - first) * i as f64 / (count - 1) as f64;
        let f = boundary(w);
        let phase = match samples.last() {
            Some(&(_, previous, unwrapped)) => unwrapped + wrap(f.arg() - previous.arg()),
            None => f.arg(),
        };
        samples.push((w, f, phase));
    }
    let mut best = f64::INFINITY;
    for pair in samples.windows(2) {
        let ((wa, fa, pa), (wb, fb, pb)) = (pair[0], pair[1]);
        if !(fa.norm().is_finite() && fb.norm().is_finite()) {
            continue;
        }
        if in_range(pa) {
            best = best.min(fa.norm());
        }
        // Crossings of either end of the range, `end + 2 pi k`, by bisection
        // on the phase unwrapped from the interval's start.
        let (low, high) = (pa.min(pb), pa.max(pb));
        for end in [0.0, theta_rad] {
            let mut level = end + TAU * ((low - end) / TAU).ceil();
            while level <= high {
                let phase_at = |w: f64| pa + wrap(boundary(w).arg() - fa.arg());
                let rising = pb > pa;
                let (mut lo, mut hi) = (wa, wb);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if (phase_at(mid) < level) == rising {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                best = best.min(boundary(0.5 * (lo + hi)).norm());
                level += TAU;
            }
        }
    }
    // Interior minima of |F| inside the range, refined between the grid's neighbours.
    for triple in samples.windows(3) {
        let (w0, (_, f1, p1), w2) = (triple[0].0, triple[1], triple[2].0);
        let (n0, n1, n2) = (triple[0].1.norm(), f1.norm(), triple[2].1.norm());
        if in_range(p1) && n1 <= n0 && n1 <= n2 {
            let w = golden_minimum(|w| boundary(w).norm(), w0, w2);
            let f = boundary(w);
            if in_range(f.arg()) {
                best = best.min(f.norm());
            }
        }
    }
    best
}

/// The minimum of a unimodal `f` on `[lo, hi]`, by golden section (100
/// steps: the bracket shrinks by 0.618^100, below round-off).
pub(crate) fn golden_minimum(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..100 {
        let (x1, x2) = (hi - ratio * (hi - lo), lo + ratio * (hi - lo));
        if f(x1) < f(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    0.5 * (lo + hi)
}
