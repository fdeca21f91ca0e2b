//! The convergence rule on measured errors (DESIGN.md, "The convergence
//! rule"). Each delivered frame brings the tracker's pose estimate
//! `p = [log R; x_h]` and the information `J^T J` of its fit, so that the
//! stated pixel noise `sigma` gives the frame's covariance
//! `C = sigma^2 (J^T J)^-1`. Converged means that for some window of the last
//! `hold_s`, `2 hold_s`, ... up to `hold_max_s` of frames:
//! - the camera is still: the means of the window's halves agree (a drift or a
//!   slow orbit fails, chi-square on 6 degrees of freedom at 0.999), and the
//!   frames scatter no more than `C` predicts (a chattering loop fails,
//!   chi-square on `6 (n - 1)`);
//! - the mean estimate's confidence bound lies within the tolerance: for the
//!   rotation and the translation blocks apart, `|mean| + sqrt(chi2_3(conf)
//!   lambda_max(B))` under `true_rotation_deg` and `true_translation`, where
//!   `B = mean(C) (1/n + 1/teach_frames + 2 s_q^2 / sigma^2)` holds the
//!   window's averaged noise, the taught image's noise (a bias for the whole
//!   run) and the rounding error of the current and the taught pixels
//!   (`s_q = quantization_px / sqrt(12)`, which does not average).
//!
//! The window holds the frames captured less than `hold_max_s` before the
//! newest one; a window of length L is full when its frames cover L of camera
//! time (the oldest at least `L - T` old), and the rule is judged only on a
//! tick that delivered a new frame. Sums are kept cumulatively, so a window's
//! sums are two lookups and a check costs the same at any length.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use servo_geometry::statistics::chi_square_quantile;
use servo_scenario::ConvergenceRule;

/// Slack on time comparisons: servo times are sums of physics steps.
pub(crate) const TIME_SLACK_S: f64 = 1e-9;

/// Motion below this fraction of the tolerance counts as still: the arm's
/// servos move the camera by some hundredths of a millimetre, which the best
/// measured directions (the depth, the roll about the optical axis) resolve
/// but no tolerance cares about. The stillness tests add it to each frame's
/// covariance, and the bound adds it to the mean.
const MOTION_FRACTION: f64 = 0.1;

/// The false-alarm level of the stillness tests: a still camera fails them in
/// one window of a thousand.
const STILLNESS_LEVEL: f64 = 0.999;

/// Cumulative sums over the frames up to and including one.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sums {
    frames: f64,
    /// Frames whose information could not be inverted.
    unresolved: f64,
    p: Vector6<f64>,
    /// Of the estimates (the stated noise through the fits).
    covariance: Matrix6<f64>,
    /// Of the estimates and the motion the rule tolerates.
    covariance_still: Matrix6<f64>,
    /// The inverse of `covariance_still`.
    weight: Matrix6<f64>,
    weighted_p: Vector6<f64>,
    weighted_square: f64,
}

impl Sums {
    fn zero() -> Sums {
        Sums {
            frames: 0.0,
            unresolved: 0.0,
            p: Vector6::zeros(),
            covariance: Matrix6::zeros(),
            covariance_still: Matrix6::zeros(),
            weight: Matrix6::zeros(),
            weighted_p: Vector6::zeros(),
            weighted_square: 0.0,
        }
    }

    fn minus(&self, earlier: &Sums) -> Sums {
        Sums {
            frames: self.frames - earlier.frames,
            unresolved: self.unresolved - earlier.unresolved,
            p: self.p - earlier.p,
            covariance: self.covariance - earlier.covariance,
            covariance_still: self.covariance_still - earlier.covariance_still,
            weight: self.weight - earlier.weight,
            weighted_p: self.weighted_p - earlier.weighted_p,
            weighted_square: self.weighted_square - earlier.weighted_square,
        }
    }
}

/// One frame: its capture time and the sums up to it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    time_s: f64,
    sums: Sums,
}

/// The uncertainty part of the bound the rule reached, for the summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resolution {
    /// `sqrt(chi2_3(conf) lambda_max(B))` of the rotation block, rad.
    pub rotation_rad: f64,
    /// The same of the translation block (`|x_h|` units).
    pub translation: f64,
}

/// The pose estimates of the last `hold_max_s` of frames, as cumulative sums.
#[derive(Debug, Clone)]
pub struct ConvergenceWindow {
    rule: ConvergenceRule,
    period_s: f64,
    sigma_sq: f64,
    /// The tolerated motion's covariance, `MOTION_FRACTION` of the
    /// tolerance in each block.
    motion: Matrix6<f64>,
    /// `1 / teach_frames + 2 s_q^2 / sigma^2`: the part of `B / mean(C)` that
    /// no window averages down.
    floor: f64,
    bound_sq: f64,
    /// The sums before the oldest frame kept.
    base: Sums,
    frames: VecDeque<Frame>,
    best: Option<Resolution>,
}

impl ConvergenceWindow {
    /// An empty window for `rule` and a camera of period `period_s`.
    pub fn new(rule: ConvergenceRule, period_s: f64) -> Self {
        // Validation keeps the stated noise positive (a noise-free scenario
        // states its round-off, 1e-9 px).
        let sigma = rule.noise_px;
        let quantization_sq = rule.quantization_px.powi(2) / 12.0;
        Self {
            rule,
            period_s,
            sigma_sq: sigma * sigma,
            motion: Matrix6::from_diagonal(&Vector6::new(
                (MOTION_FRACTION * rule.true_rotation_rad).powi(2),
                (MOTION_FRACTION * rule.true_rotation_rad).powi(2),
                (MOTION_FRACTION * rule.true_rotation_rad).powi(2),
                (MOTION_FRACTION * rule.true_translation).powi(2),
                (MOTION_FRACTION * rule.true_translation).powi(2),
                (MOTION_FRACTION * rule.true_translation).powi(2),
            )),
            floor: 1.0 / rule.teach_frames.max(1) as f64 + 2.0 * quantization_sq / (sigma * sigma),
            bound_sq: chi_square_quantile(3.0, rule.confidence),
            base: Sums::zero(),
            frames: VecDeque::new(),
            best: None,
        }
    }

    /// Adds a frame's estimate (`e_w = log R`, `x_h`) and its fit's
    /// information `J^T J` (px^-2) at its capture time, forgetting frames
    /// older than the longest window.
    pub fn push(
        &mut self,
        capture_time_s: f64,
        e_w: &Vector3<f64>,
        x_h: &Vector3<f64>,
        information: &Matrix6<f64>,
    ) {
        let p = Vector6::new(e_w.x, e_w.y, e_w.z, x_h.x, x_h.y, x_h.z);
        let covariance = (information / self.sigma_sq)
            .cholesky()
            .map(|c| c.inverse())
            .filter(|c| c.iter().all(|x| x.is_finite()));
        let still = covariance.and_then(|c| {
            let still = c + self.motion;
            still.cholesky().map(|s| (c, still, s.inverse()))
        });
        let last = self.frames.back().map_or(self.base, |f| f.sums);
        let sums = match still {
            Some((covariance, still, weight)) => Sums {
                frames: last.frames + 1.0,
                unresolved: last.unresolved,
                p: last.p + p,
                covariance: last.covariance + covariance,
                covariance_still: last.covariance_still + still,
                weight: last.weight + weight,
                weighted_p: last.weighted_p + weight * p,
                weighted_square: last.weighted_square + p.dot(&(weight * p)),
            },
            _ => Sums {
                frames: last.frames + 1.0,
                unresolved: last.unresolved + 1.0,
                ..last
            },
        };
        self.frames.push_back(Frame {
            time_s: capture_time_s,
            sums,
        });
        while self
            .frames
            .front()
            .is_some_and(|f| capture_time_s - f.time_s >= self.rule.hold_max_s - TIME_SLACK_S)
        {
            self.base = self.frames.pop_front().expect("a front frame").sums;
        }
    }

    /// The sums of the frames from index `from` (oldest first) to the newest.
    fn sums_from(&self, from: usize) -> Sums {
        let before = if from == 0 {
            self.base
        } else {
            self.frames[from - 1].sums
        };
        let newest = self.frames.back().expect("a frame").sums;
        newest.minus(&before)
    }

    /// The rule's verdict on the windows whose newest frame was captured at
    /// `capture_time_s` (the frame just delivered).
    pub fn converged(&mut self, capture_time_s: f64) -> bool {
        let Some(newest) = self.frames.back() else {
            return false;
        };
        if (newest.time_s - capture_time_s).abs() >= TIME_SLACK_S {
            return false;
        }
        let steps = (self.rule.hold_max_s / self.rule.hold_s + TIME_SLACK_S).floor() as usize;
        let mut converged = false;
        for step in 1..=steps.max(1) {
            let length = self.rule.hold_s * step as f64;
            // The frames captured less than `length` before the newest.
            let from = self
                .frames
                .partition_point(|f| capture_time_s - f.time_s >= length - TIME_SLACK_S);
            let oldest = self.frames[from].time_s;
            if capture_time_s - oldest < length - self.period_s - TIME_SLACK_S {
                break; // not full, nor is any longer window
            }
            if self.window_holds(from) {
                converged = true;
                break;
            }
        }
        converged
    }

    /// Whether the frames from `from` to the newest pass the rule.
    fn window_holds(&mut self, from: usize) -> bool {
        let all = self.sums_from(from);
        if all.unresolved > 0.0 || all.frames < 2.0 {
            return false;
        }
        let n = all.frames;
        let mean = all.p / n;
        let bound = all.covariance / n * (1.0 / n + self.floor);
        let resolution = Resolution {
            rotation_rad: (self.bound_sq
                * largest_eigenvalue(&bound.fixed_view::<3, 3>(0, 0).into_owned()))
            .sqrt(),
            translation: (self.bound_sq
                * largest_eigenvalue(&bound.fixed_view::<3, 3>(3, 3).into_owned()))
            .sqrt(),
        };
        self.best = Some(match self.best {
            Some(best) => Resolution {
                rotation_rad: best.rotation_rad.min(resolution.rotation_rad),
                translation: best.translation.min(resolution.translation),
            },
            None => resolution,
        });
        let within = mean.fixed_rows::<3>(0).norm() + resolution.rotation_rad
            <= (1.0 - MOTION_FRACTION) * self.rule.true_rotation_rad
            && mean.fixed_rows::<3>(3).norm() + resolution.translation
                <= (1.0 - MOTION_FRACTION) * self.rule.true_translation;
        within && self.scatter_as_predicted(&all, &mean) && self.halves_agree(from, &all)
    }

    /// The frames scatter about their mean as their covariances predict:
    /// `sum (p_k - mean)^T W_k (p_k - mean)` within chi-square on `6 (n - 1)`.
    fn scatter_as_predicted(&self, all: &Sums, mean: &Vector6<f64>) -> bool {
        let scatter =
            all.weighted_square - 2.0 * mean.dot(&all.weighted_p) + mean.dot(&(all.weight * mean));
        scatter <= chi_square_quantile(6.0 * (all.frames - 1.0), STILLNESS_LEVEL)
    }

    /// The older and the newer half of the window have the same mean, within
    /// their covariances: chi-square on 6 degrees of freedom.
    fn halves_agree(&self, from: usize, all: &Sums) -> bool {
        let middle = from + (self.frames.len() - from) / 2;
        let newer = self.sums_from(middle);
        let older = all.minus(&newer);
        if older.frames < 1.0 || newer.frames < 1.0 {
            return false;
        }
        let difference = older.p / older.frames - newer.p / newer.frames;
        let variance = older.covariance_still / older.frames.powi(2)
            + newer.covariance_still / newer.frames.powi(2);
        variance.cholesky().is_some_and(|c| {
            difference.dot(&c.solve(&difference)) <= chi_square_quantile(6.0, STILLNESS_LEVEL)
        })
    }

    /// The smallest uncertainty of the bound any full window reached: what
    /// the stated measurement resolves, `None` before a full window.
    pub fn resolution(&self) -> Option<Resolution> {
        self.best
    }

    /// Frames in the window.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the window holds no frame.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

fn largest_eigenvalue(m: &Matrix3<f64>) -> f64 {
    m.symmetric_eigenvalues().max()
}
