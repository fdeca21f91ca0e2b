//! Solution tracking over a sequence of frames with one desired image
//! (DESIGN.md, selection policy).
//!
//! The decomposition of eq. (13) has two physically valid branches. The true
//! `n*` is the same in every frame, while the false branch's normal moves as the
//! camera moves, so the branch is told by asking which branch's data are
//! explained by one constant normal:
//!
//! 1. **Establishing.** A frame is decomposed freely: the homography in pixels
//!    (DLT + refinement on every point, or RANSAC, [`Method::Robust`], when a
//!    point lies beyond the inlier threshold of that fit), `H = A^-1 G A` (eq.
//!    12), decomposition (eq. 13). Every physically valid candidate whose normal
//!    lies within the cone of the prior becomes a hypothesis, nearest the prior
//!    first (the leader); none is [`VisionError::NoSolutionInCone`] (or
//!    [`VisionError::NoValidSolution`]). While the normal is unobservable
//!    (`x_h ~ 0`: at the goal, pure rotation; criterion: the leader's
//!    [`crate::normal_standard_error`] above [`MAX_NORMAL_STANDARD_ERROR_DEG`])
//!    the prior is used as `n*`, `(R, x_h)` is fitted with it, the status is
//!    [`NormalStatus::Prior`], and the next frame is decomposed again.
//! 2. **Tentative.** Each hypothesis carries a belief on its constant normal (a
//!    Gaussian, formed from the first frame's information). Each later frame
//!    fits every hypothesis with its normal held at the belief's estimate
//!    (gated, warm-started from its own last state: the 6-parameter fit of
//!    [`crate::fit_fixed_normal`]), adds the cost difference on their common
//!    inliers to the evidence, then refines the belief with the frame (the
//!    8-parameter fit of `R`, `x_h` and `n*` with the belief as prior: an
//!    information filter on the constant `n*`). The loop is given the
//!    leader's estimate.
//! 3. **Confirmed** once the evidence rejects the rival, or **Revised** (the
//!    estimate jumps to the rival's branch in that frame) when it rejects the
//!    leader; from then on one hypothesis, its normal frozen at its running
//!    estimate, the 6-parameter update only.
//!
//! The branch test is Wald's sequential probability ratio test. Frame `k`'s
//! predictive log-likelihood of a branch, with Gaussian noise of variance
//! `sigma^2` per coordinate and `(R, x_h)` fitted in that frame, is
//! `-C_k / (2 sigma^2)` with `C_k` the branch's marginal cost (px^2) on the
//! frame's common inliers: its normal integrated over the belief from the
//! frames before (the normal is not fitted to the frame it is judged on, and a
//! far camera, which magnifies a normal known to a degree into pixels, does
//! not charge the branch for its belief's own uncertainty; the belief's
//! log-determinant term pays for that freedom). The evidence is
//! the accumulated log-likelihood ratio
//! `Lambda = sum_k (C_k(rival) - C_k(leader)) / (2 sigma^2)`, and the leader is
//! confirmed once `Lambda >= ln(1 / alpha)`, the rival taken once
//! `Lambda <= -ln(1 / alpha)`, with `alpha` = [`BRANCH_TEST_ERROR`]. For two
//! simple hypotheses `exp(Lambda)` is a non-negative martingale of mean 1 under
//! the one it argues against, so by Ville's inequality a wrong decision has
//! probability at most `alpha` over a run of any length (no per-frame tail to
//! multiply by the frame count). Here the hypotheses are composite, which
//! makes the bound approximate: each branch's normal is predicted from the past
//! frames, and each fits its own 6 nuisance parameters `(R, x_h)` per frame.
//! Both have the same dimension, so the fits bias neither branch, but they
//! absorb the noise in different subspaces (the motion's tangent spaces differ
//! with the normal), which adds a zero-mean random walk to `Lambda`, of order
//! one nat per frame, whether or not the frame says anything about the normal.
//! A frame that does not observe the normal (its standard error above
//! [`MAX_NORMAL_STANDARD_ERROR_DEG`] for either branch, the criterion that forms
//! the hypotheses: near the goal, where both branches give the same `H`) is
//! therefore left out of the evidence; otherwise a camera holding at the goal
//! would eventually cross any bound. A frame that does observe it still adds
//! the walk: with `P` the projector onto the span of a fit's 6 Jacobian
//! columns, the
//! cost difference of pure noise is `e^T (P_leader - P_rival) e`, whose
//! variance in nats is `6 - tr(P_leader P_rival)`. A fast camera on a slow loop
//! repeats nearly the same view for many frames, and the walk then crosses
//! Wald's bound before the pixels decide (a 125 Hz camera on certified gains
//! revised to a false normal, more than 5 deg off, in 17 of 95 runs, 22 deg in
//! the case followed, and the loop, reading its motion through it, converged
//! to a quarter of the true error). So the decision also waits for `|Lambda|`
//! to clear a bound on that walk at the same `alpha`: Robbins' normal mixture
//! over its accumulated variance (`Evidence::threshold`), time-uniform for
//! Gaussian increments; these are quadratic forms of Gaussian noise
//! (sub-exponential), so the bound is an approximation, and a union bound
//! keeps a wrong decision within about `2 alpha`. A false normal that the data cannot tell
//! apart (a straight approach, see `DESIGN.md`) adds little to `Lambda`: the
//! hypotheses then stay tentative, both explaining the frames. `sigma^2`
//! is the configured noise variance, or the better branch's residual variance
//! over the frames so far when larger (which absorbs real noise above the
//! configured one, and the model error of a normal known only to its standard
//! error).

use nalgebra::{Rotation3, Unit, Vector2, Vector3};
use servo_geometry::{log_rotation, vector_angle};

use crate::decomposition::{decompose, euclidean_homography, Decomposition};
use crate::fit::{
    absorbed_in_common, gated_fit, masked_cost, masked_normal_standard_error, GateSettings,
    GateWork, NormalBelief, MAX_FIT_ITERATIONS,
};
use crate::homography::{
    estimate_homography, refined_homography, transfer, validate_with_known_source,
    HomographyEstimate, Method, RobustOptions,
};
use crate::{Intrinsics, PlanarMotion, View, VisionError};

/// Default half-angle of the normal-prior cone (deg). A taught view may look at
/// the plate up to about 40 deg obliquely (beyond that, features foreshorten
/// badly), and a normal at the observability limit is within 2 standard errors,
/// `2 * MAX_NORMAL_STANDARD_ERROR_DEG = 20` deg, of the truth with probability
/// `1 - exp(-2) = 86%` (more for better-conditioned first frames): 40 + 20 = 60 deg. A wide cone costs nothing but a second hypothesis, which
/// the branch test resolves.
pub const DEFAULT_NORMAL_CONE_DEG: f64 = 60.0;

/// Default noise scale (px, standard deviation per coordinate of the current
/// image points): above pixel quantization (`1 / sqrt(12) = 0.29` px) and
/// sub-pixel corner noise. The robust scale raises it when the residuals show more.
pub const DEFAULT_NOISE_PX: f64 = 0.5;

/// Default outlier gate, in robust standard deviations: an inlier's 2D residual
/// exceeds `g sigma` with probability `exp(-g^2 / 2)` (Rayleigh), `3.4e-4` at `g = 4`.
pub const DEFAULT_OUTLIER_GATE: f64 = 4.0;

/// The normal is taken as observable, and hypotheses are formed, once the
/// leading candidate's [`crate::normal_standard_error`] is at most this (deg):
/// a normal known to 10 deg still separates the branches, whose normals differ
/// by tens of degrees unless the camera moves along the normal (where both give
/// nearly the same motion); a worse one is closer to a guess than the prior.
pub const MAX_NORMAL_STANDARD_ERROR_DEG: f64 = 10.0;

/// Error probability `alpha` of the sequential branch test, per direction and
/// per run (Wald's bound `ln(1 / alpha)` on the accumulated log-likelihood
/// ratio, see the module documentation): the same figure as the per-frame
/// tail the test used before, now bounding the whole run.
pub const BRANCH_TEST_ERROR: f64 = 1e-6;

/// Seed of the first frame's RANSAC sampler (the tracker is deterministic).
const RANSAC_SEED: u64 = 0x5eed;

/// How the tracker is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerConfig {
    /// The plane normal expected in F* (the user's prior; `(0, 0, 1)`: the plate faces the taught camera).
    pub normal_prior: Unit<Vector3<f64>>,
    /// Half-angle (rad, in `(0, pi)`) of the cone around the prior that
    /// admits candidates ([`DEFAULT_NORMAL_CONE_DEG`]).
    pub normal_cone: f64,
    /// The camera: residuals are minimised and gated in pixels.
    pub intrinsics: Intrinsics,
    /// Standard deviation of the image noise per coordinate (px, > 0): the floor
    /// of the robust scale, the RANSAC threshold's unit and the branch test's
    /// noise ([`DEFAULT_NOISE_PX`]).
    pub noise_px: f64,
    /// Residual gate in robust standard deviations ([`DEFAULT_OUTLIER_GATE`]).
    pub outlier_gate: f64,
    /// Iteration cap of each fixed-normal fit; reaching it is
    /// [`VisionError::FitDidNotConverge`] ([`MAX_FIT_ITERATIONS`]).
    pub max_fit_iterations: usize,
}

impl TrackerConfig {
    /// The defaults around a prior and a camera.
    pub fn new(normal_prior: Unit<Vector3<f64>>, intrinsics: Intrinsics) -> Self {
        Self {
            normal_prior,
            normal_cone: DEFAULT_NORMAL_CONE_DEG.to_radians(),
            intrinsics,
            noise_px: DEFAULT_NOISE_PX,
            outlier_gate: DEFAULT_OUTLIER_GATE,
            max_fit_iterations: MAX_FIT_ITERATIONS,
        }
    }
}

/// Where the tracker stands on the plane normal, reported every frame.
#[derive(Debug, Clone, PartialEq)]
pub enum NormalStatus {
    /// `n*` is not observable yet (`x_h ~ 0`): the estimate uses the prior as
    /// `n*`, and the next frame is decomposed again.
    Prior,
    /// Two branches still fit; the estimate is the leader's (nearest the prior
    /// when formed).
    Tentative {
        /// The other branch's normal in F* (its running estimate).
        rival: Unit<Vector3<f64>>,
        /// The accumulated log-likelihood ratio of the leader over the rival,
        /// `sum_k (C_k(rival) - C_k(leader)) / (2 sigma^2)` over the frames since
        /// the hypotheses were formed (0 on the frame that formed them).
        evidence: f64,
        /// Wald's bound `ln(1 / alpha)` that `|evidence|` must reach to decide
        /// (`alpha` = [`BRANCH_TEST_ERROR`]).
        threshold: f64,
    },
    /// One branch: the rival was rejected (or none was valid inside the cone).
    Confirmed,
    /// This frame the leader was rejected and the rival's branch taken: the
    /// estimate jumps (`R`, `x_h` and `n*` all change). Confirmed from here on.
    Revised {
        /// The normal of the branch given up.
        rejected: Unit<Vector3<f64>>,
    },
}

/// One frame's estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameEstimate {
    /// `R`, `x_h` and `n*` of the leading branch.
    pub motion: PlanarMotion,
    /// `alpha_i = 1 / (H m_i*)_3` with `H = R + x_h n*^T`, one per input point (eqs. 10-11).
    pub alpha: Vec<f64>,
    /// `u theta = log(R)` (eqs. 17-19, 25-26), robust at 0 and pi.
    pub theta_u: Vector3<f64>,
    /// RMS over the inliers of the reprojection distance `|pi(H m_i*) - m_i|`, normalized units.
    pub reprojection_rms: f64,
    /// The same in pixels.
    pub reprojection_rms_px: f64,
    /// Which input points the estimate used (same order as the input): the
    /// residual gate's mask (on a decomposed frame, RANSAC's, or all points when the plain fit kept every point within its threshold).
    pub inliers: Vec<bool>,
    /// The branch state of `n*`.
    pub normal_status: NormalStatus,
    /// `true` when this frame was decomposed freely (first frame, or the normal still unobservable).
    pub initial: bool,
    /// Levenberg-Marquardt iterations spent on this frame.
    pub iterations: usize,
}

/// One branch: a normal and its last motion.
#[derive(Debug, Clone, PartialEq)]
struct Hypothesis {
    normal: Unit<Vector3<f64>>,
    rotation: Rotation3<f64>,
    x_h: Vector3<f64>,
}

impl Hypothesis {
    fn motion(&self) -> PlanarMotion {
        PlanarMotion {
            rotation: self.rotation,
            x_h: self.x_h,
            normal: self.normal,
        }
    }
}

/// A hypothesis while the branch is undecided: its last motion (with the
/// belief's normal) and the belief on its constant normal.
#[derive(Debug, Clone, PartialEq)]
struct Contender {
    hypothesis: Hypothesis,
    belief: NormalBelief,
}

/// The sequential test's sums over the frames since the hypotheses were formed.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Evidence {
    /// `sum_k C_k(rival) - C_k(leader)` (px^2).
    difference: f64,
    /// `sum_k C_k(leader)`, `sum_k C_k(rival)` (px^2).
    leader_cost: f64,
    rival_cost: f64,
    /// `sum_k (2 n_k - 6)`, `n_k` the frame's common inliers.
    freedom: usize,
    /// `sum_k (6 - tr(P_leader P_rival))`: the variance, in nats^2, of the
    /// random walk the two fits' own motions add to `Lambda`.
    nuisance_variance: f64,
}

impl Evidence {
    /// The noise variance of the test: the configured one, or the better
    /// branch's residual variance when larger.
    fn variance(&self, noise2: f64) -> f64 {
        if self.freedom == 0 {
            noise2
        } else {
            noise2.max(self.leader_cost.min(self.rival_cost) / self.freedom as f64)
        }
    }

    /// `Lambda`, the leader's log-likelihood over the rival's.
    fn log_likelihood_ratio(&self, noise2: f64) -> f64 {
        self.difference / (2.0 * self.variance(noise2))
    }

    /// The bound `|Lambda|` must reach: Wald's `ln(1 / alpha)` for the
    /// pixels' evidence plus a time-uniform bound at the same `alpha` on the
    /// nuisance walk, Robbins' normal mixture
    /// `sqrt((V + rho) ln((V + rho) / (rho alpha^2)))` with `V` its variance
    /// so far and `rho` = [`NUISANCE_MIXTURE_VARIANCE`].
    fn threshold(&self) -> f64 {
        let v = self.nuisance_variance + NUISANCE_MIXTURE_VARIANCE;
        let walk =
            (v * (v / NUISANCE_MIXTURE_VARIANCE).ln() + 2.0 * v * decision_threshold()).sqrt();
        decision_threshold() + walk
    }
}

/// `rho` of [`Evidence::threshold`]'s mixture bound (nats^2), about one
/// frame's walk: it sets where the bound comes closest to the oracle
/// `sqrt(2 V ln(1 / alpha))` (at `V` of some tens of `rho` at this `alpha`).
const NUISANCE_MIXTURE_VARIANCE: f64 = 1.0;

/// Two branches and the evidence between them.
#[derive(Debug, Clone, PartialEq)]
struct Contest {
    leader: Contender,
    rival: Contender,
    evidence: Evidence,
}

#[derive(Debug, Clone, PartialEq)]
enum Branch {
    /// Nothing seen yet, or the normal not observable yet (the last motion with the prior).
    Establishing(Option<Hypothesis>),
    /// Two hypotheses, undecided.
    Tentative(Box<Contest>),
    /// One hypothesis, its normal fixed.
    Confirmed(Hypothesis),
}

/// Per-frame buffers, kept to avoid allocating in the update.
#[derive(Debug, Clone, Default, PartialEq)]
struct Scratch {
    desired: Vec<Vector2<f64>>,
    current: Vec<Vector2<f64>>,
    /// A decomposed frame's points in pixels, and its inliers as `(x, y, 1)`.
    desired_px: Vec<Vector2<f64>>,
    current_px: Vec<Vector2<f64>>,
    desired_inliers: Vec<Vector3<f64>>,
    current_inliers: Vec<Vector3<f64>>,
    /// The decomposed frame's desired inliers as image-plane points.
    desired_inliers_2d: Vec<Vector2<f64>>,
    /// The last desired image that passed validation.
    validated_desired: Vec<Vector2<f64>>,
    rival_inliers: Vec<bool>,
    common_inliers: Vec<bool>,
    work: GateWork,
}

/// Tracks `(R, x_h, n*)` over a sequence of frames with the same desired image
/// (see the module documentation for the branch rule).
#[derive(Debug, Clone, PartialEq)]
pub struct HomographyTracker {
    config: TrackerConfig,
    branch: Branch,
    scratch: Scratch,
}

impl HomographyTracker {
    /// A tracker, once the configuration is checked (finite unit prior, cone in
    /// `(0, pi)`, noise and gate finite and > 0, at least one iteration).
    pub fn from_config(config: TrackerConfig) -> Result<Self, VisionError> {
        let prior = config.normal_prior;
        if !(prior.iter().all(|c| c.is_finite()) && (prior.norm() - 1.0).abs() < 1e-9) {
            return Err(VisionError::InvalidParameter {
                name: "normal prior",
                value: prior.norm(),
                requirement: "the normal prior must be a finite unit vector",
            });
        }
        let checks = [
            (
                "prior cone (rad)",
                config.normal_cone,
                config.normal_cone > 0.0 && config.normal_cone < std::f64::consts::PI,
                "the cone half-angle must lie in (0, pi)",
            ),
            (
                "noise (px)",
                config.noise_px,
                config.noise_px > 0.0 && config.noise_px.is_finite(),
                "the noise scale must be finite and > 0",
            ),
            (
                "outlier gate (sigmas)",
                config.outlier_gate,
                config.outlier_gate > 0.0 && config.outlier_gate.is_finite(),
                "the gate must be finite and > 0",
            ),
            (
                "max fit iterations",
                config.max_fit_iterations as f64,
                config.max_fit_iterations > 0,
                "at least one iteration",
            ),
        ];
        for (name, value, ok, requirement) in checks {
            if !ok {
                return Err(VisionError::InvalidParameter {
                    name,
                    value,
                    requirement,
                });
            }
        }
        Ok(Self {
            config,
            branch: Branch::Establishing(None),
            scratch: Scratch::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// The leading branch's normal once hypotheses are formed (its running
    /// estimate while tentative; `None` while the normal is unobservable or
    /// before the first frame).
    pub fn normal(&self) -> Option<Unit<Vector3<f64>>> {
        match &self.branch {
            Branch::Tentative(contest) => Some(contest.leader.hypothesis.normal),
            Branch::Confirmed(leader) => Some(leader.normal),
            Branch::Establishing(_) => None,
        }
    }

    /// The last estimate of `(R, x_h, n*)` (the prior as `n*` while unobservable).
    pub fn motion(&self) -> Option<PlanarMotion> {
        match &self.branch {
            Branch::Tentative(contest) => Some(contest.leader.hypothesis.motion()),
            Branch::Confirmed(leader) => Some(leader.motion()),
            Branch::Establishing(last) => last.as_ref().map(Hypothesis::motion),
        }
    }

    /// Forgets the hypotheses and the last motion: the next frame is a first frame again.
    pub fn reset(&mut self) {
        self.branch = Branch::Establishing(None);
    }

    /// Processes one frame: normalized points `m_i*` (desired) and `m_i`
    /// (current), third component 1 (any positive third component is divided
    /// out), in corresponding order.
    ///
    /// Any error leaves the tracker's state as it was (a failed first frame
    /// leaves it unestablished): degenerate points, no candidate in the cone,
    /// fewer than 4 inliers, a fit that does not converge
    /// ([`VisionError::FitDidNotConverge`]), or a point put behind the camera.
    pub fn update(
        &mut self,
        desired: &[Vector3<f64>],
        current: &[Vector3<f64>],
    ) -> Result<FrameEstimate, VisionError> {
        let mut scratch = std::mem::take(&mut self.scratch);
        let result = self.process(desired, current, &mut scratch);
        self.scratch = scratch;
        result
    }

    fn process(
        &mut self,
        desired: &[Vector3<f64>],
        current: &[Vector3<f64>],
        scratch: &mut Scratch,
    ) -> Result<FrameEstimate, VisionError> {
        to_image_plane(View::Desired, desired, &mut scratch.desired)?;
        to_image_plane(View::Current, current, &mut scratch.current)?;
        // The desired image is the same frame after frame: its own checks
        // (finite, distinct) are not repeated while it is unchanged.
        let desired_known_valid = scratch.validated_desired == scratch.desired;
        validate_with_known_source(&scratch.desired, &scratch.current, desired_known_valid)?;
        if !desired_known_valid {
            scratch.validated_desired.clone_from(&scratch.desired);
        }
        let mut inliers = Vec::with_capacity(desired.len());
        let (branch, status, iterations, initial) = match &self.branch {
            Branch::Establishing(last) => {
                let (branch, status, iterations) =
                    match self.establish(last.as_ref(), scratch, &mut inliers) {
                        Ok(established) => established,
                        // While unobservable, a frame without a usable decomposition
                        // is fitted with the prior from the last motion.
                        Err(
                            VisionError::NoSolutionInCone { .. }
                            | VisionError::NoValidSolution { .. },
                        ) if last.is_some() => {
                            let last = last.as_ref().expect("checked");
                            self.fit_prior(last.rotation, last.x_h, scratch, &mut inliers)?
                        }
                        Err(error) => return Err(error),
                    };
                (branch, status, iterations, true)
            }
            Branch::Tentative(contest) => {
                let (branch, status, iterations) = self.contest(contest, scratch, &mut inliers)?;
                (branch, status, iterations, false)
            }
            Branch::Confirmed(leader) => {
                let (leader, iterations) = self.fit(leader, scratch, &mut inliers)?;
                (
                    Branch::Confirmed(leader),
                    NormalStatus::Confirmed,
                    iterations,
                    false,
                )
            }
        };
        let motion = match &branch {
            Branch::Tentative(contest) => contest.leader.hypothesis.motion(),
            Branch::Confirmed(leader) => leader.motion(),
            Branch::Establishing(last) => last
                .as_ref()
                .expect("an unobservable frame keeps its motion")
                .motion(),
        };
        let estimate = self.estimate(motion, inliers, status, initial, iterations, scratch)?;
        self.branch = branch;
        Ok(estimate)
    }

    /// A frame decomposed freely: hypotheses, or the prior while unobservable.
    fn establish(
        &self,
        last: Option<&Hypothesis>,
        scratch: &mut Scratch,
        inliers: &mut Vec<bool>,
    ) -> Result<(Branch, NormalStatus, usize), VisionError> {
        let config = &self.config;
        let a = &config.intrinsics;
        let g = self.free_homography(scratch)?;
        inliers.clone_from(&g.inliers);
        let decomposition = decompose_inliers(&g, a, scratch)?;
        let (inside, inside_count) = self.candidates_in_cone(&decomposition)?;
        let inside = &inside[..inside_count];
        let prior = config.normal_prior;
        scratch.desired_inliers_2d.clear();
        scratch.desired_inliers_2d.reserve(scratch.desired.len());
        scratch.desired_inliers_2d.extend(
            scratch
                .desired
                .iter()
                .zip(&g.inliers)
                .filter(|(_, &inlier)| inlier)
                .map(|(p, _)| *p),
        );
        let inlier_desired = &scratch.desired_inliers_2d;
        let metric = a.pixel_metric();
        let hypothesis = |k: usize| {
            let candidate = &decomposition.candidates[k];
            Hypothesis {
                normal: candidate.normal.unwrap_or(prior),
                rotation: candidate.rotation,
                x_h: candidate.x_h,
            }
        };
        let contender = |k: usize| {
            let hypothesis = hypothesis(k);
            let belief = NormalBelief::from_frame(
                inlier_desired,
                &hypothesis.normal,
                &hypothesis.rotation,
                &hypothesis.x_h,
                &metric,
            );
            Contender { hypothesis, belief }
        };
        let leader = contender(inside[0]);
        // The belief's information is this frame's, with (R, x_h) free: its
        // standard error is the leader's normal_standard_error.
        let observable = decomposition.candidates[inside[0]].normal.is_some()
            && leader.belief.standard_error(config.noise_px)
                <= MAX_NORMAL_STANDARD_ERROR_DEG.to_radians();
        if !observable {
            let (branch, status, iterations) =
                self.fit_unobservable(last, &leader.hypothesis, scratch, inliers)?;
            return Ok((branch, status, g.iterations + iterations));
        }
        Ok(match inside.get(1) {
            Some(&k) => {
                let rival = contender(k);
                let status = NormalStatus::Tentative {
                    rival: rival.hypothesis.normal,
                    evidence: 0.0,
                    threshold: decision_threshold(),
                };
                let contest = Contest {
                    leader,
                    rival,
                    evidence: Evidence::default(),
                };
                (Branch::Tentative(Box::new(contest)), status, g.iterations)
            }
            None => (
                Branch::Confirmed(leader.hypothesis),
                NormalStatus::Confirmed,
                g.iterations,
            ),
        })
    }

    /// The frame's homography `G` in pixels, on every point or by RANSAC.
    ///
    /// The plain fit on every point first: when each point lies within
    /// RANSAC's inlier threshold of it, the full set is a consensus set and is
    /// what RANSAC's local optimisation converges to from it (the refined fit
    /// on all points), so RANSAC, 5x the cost at 16 points, runs only when
    /// some point is beyond the threshold (or the plain fit fails). (The points
    /// are validated: the estimator need not check them again, and the
    /// refinement stops at 1% of a standard deviation, as the fits do.)
    fn free_homography(&self, scratch: &mut Scratch) -> Result<HomographyEstimate, VisionError> {
        let config = &self.config;
        let a = &config.intrinsics;
        let to_px = |m: &Vector2<f64>| a.normalized_to_pixel(&Vector3::new(m.x, m.y, 1.0));
        let Scratch {
            desired,
            current,
            desired_px: src,
            current_px: dst,
            ..
        } = &mut *scratch;
        src.clear();
        src.extend(desired.iter().map(to_px));
        dst.clear();
        dst.extend(current.iter().map(to_px));
        let threshold = config.outlier_gate * config.noise_px;
        let resolution = self.gate_settings().stopping().decrement_tolerance;
        let plain = refined_homography(src, dst, resolution).ok().filter(|g| {
            src.iter()
                .zip(dst.iter())
                .all(|(s, d)| (transfer(&g.matrix, s) - d).norm() < threshold)
        });
        match plain {
            Some(g) => Ok(g),
            None => estimate_homography(
                src,
                dst,
                Method::Robust(RobustOptions::new(threshold, RANSAC_SEED)),
            ),
        }
    }

    /// The indices of the valid candidates whose normal lies inside the
    /// prior's cone, nearest the prior first (the first `count` of at most 4);
    /// none valid is [`VisionError::NoValidSolution`], none inside
    /// [`VisionError::NoSolutionInCone`].
    fn candidates_in_cone(
        &self,
        decomposition: &Decomposition,
    ) -> Result<([usize; 4], usize), VisionError> {
        let config = &self.config;
        let prior = config.normal_prior;
        // The valid candidates (at most 4) with their angles to the prior, on the stack.
        let mut valid = [(0usize, 0.0f64); 4];
        let mut valid_count = 0;
        for (k, candidate) in decomposition.candidates.iter().enumerate() {
            if candidate.valid && valid_count < valid.len() {
                let angle = candidate.normal.map_or(0.0, |n| vector_angle(&n, &prior));
                valid[valid_count] = (k, angle);
                valid_count += 1;
            }
        }
        let valid = &valid[..valid_count];
        if valid.is_empty() {
            return Err(VisionError::NoValidSolution {
                candidates: decomposition.candidates.len(),
            });
        }
        let mut inside = [0usize; 4];
        let mut inside_count = 0;
        for &(k, angle) in valid {
            if angle <= config.normal_cone {
                inside[inside_count] = k;
                inside_count += 1;
            }
        }
        if inside_count == 0 {
            return Err(VisionError::NoSolutionInCone {
                closest_deg: valid
                    .iter()
                    .map(|&(_, angle)| angle)
                    .fold(f64::INFINITY, f64::min)
                    .to_degrees(),
                cone_deg: config.normal_cone.to_degrees(),
            });
        }
        let angle_of = |k: &usize| valid.iter().find(|(j, _)| j == k).map_or(0.0, |v| v.1);
        inside[..inside_count].sort_by(|a, b| angle_of(a).total_cmp(&angle_of(b)));
        Ok((inside, inside_count))
    }

    /// A frame that does not observe the normal: `(R, x_h)` with the prior as
    /// `n*`, from the last such frame or this frame's candidate, whichever
    /// fits better.
    fn fit_unobservable(
        &self,
        last: Option<&Hypothesis>,
        candidate: &Hypothesis,
        scratch: &Scratch,
        inliers: &mut Vec<bool>,
    ) -> Result<(Branch, NormalStatus, usize), VisionError> {
        let prior = self.config.normal_prior;
        let metric = self.config.intrinsics.pixel_metric();
        let start = last
            .map(|h| (h.rotation, h.x_h))
            .into_iter()
            .chain([(candidate.rotation, candidate.x_h)])
            .min_by(|a, b| {
                let cost = |s| {
                    masked_cost(
                        &scratch.desired,
                        &scratch.current,
                        inliers,
                        &prior,
                        s,
                        &metric,
                    )
                };
                cost(a).total_cmp(&cost(b))
            })
            .expect("at least the candidate");
        self.fit_prior(start.0, start.1, scratch, inliers)
    }

    /// `(R, x_h)` with the prior as the (unobservable) normal, gated, from a start.
    fn fit_prior(
        &self,
        rotation: Rotation3<f64>,
        x_h: Vector3<f64>,
        scratch: &Scratch,
        inliers: &mut Vec<bool>,
    ) -> Result<(Branch, NormalStatus, usize), VisionError> {
        let prior = self.config.normal_prior;
        let mut work = GateWork::default();
        let fit = gated_fit(
            &scratch.desired,
            &scratch.current,
            &prior,
            (rotation, x_h),
            &self.config.intrinsics.pixel_metric(),
            &self.gate_settings(),
            inliers,
            &mut work,
        )?;
        let hypothesis = Hypothesis {
            normal: prior,
            rotation: fit.rotation,
            x_h: fit.x_h,
        };
        Ok((
            Branch::Establishing(Some(hypothesis)),
            NormalStatus::Prior,
            fit.iterations,
        ))
    }

    /// One hypothesis fitted to this frame with its normal fixed (gated, from its last state).
    fn fit(
        &self,
        hypothesis: &Hypothesis,
        scratch: &mut Scratch,
        inliers: &mut Vec<bool>,
    ) -> Result<(Hypothesis, usize), VisionError> {
        let fit = gated_fit(
            &scratch.desired,
            &scratch.current,
            &hypothesis.normal,
            (hypothesis.rotation, hypothesis.x_h),
            &self.config.intrinsics.pixel_metric(),
            &self.gate_settings(),
            inliers,
            &mut scratch.work,
        )?;
        let moved = Hypothesis {
            normal: hypothesis.normal,
            rotation: fit.rotation,
            x_h: fit.x_h,
        };
        Ok((moved, fit.iterations))
    }

    /// A contender's belief refined with this frame (on the gate's mask), from
    /// its fitted motion; when the 8-parameter fit does not converge, the
    /// fitted motion with the belief as it was.
    fn refine(
        &self,
        contender: &Contender,
        fitted: Hypothesis,
        scratch: &Scratch,
        mask: &[bool],
    ) -> (Contender, usize) {
        let refined = contender.belief.update(
            &scratch.desired,
            &scratch.current,
            mask,
            (fitted.rotation, fitted.x_h),
            &self.config.intrinsics.pixel_metric(),
            self.gate_settings().stopping(),
        );
        match refined {
            Some(((rotation, x_h, normal), belief, iterations)) => (
                Contender {
                    hypothesis: Hypothesis {
                        normal,
                        rotation,
                        x_h,
                    },
                    belief,
                },
                iterations,
            ),
            None => (
                Contender {
                    hypothesis: fitted,
                    belief: contender.belief.clone(),
                },
                0,
            ),
        }
    }

    /// A tentative frame: both hypotheses fitted at their running normals, the
    /// evidence accumulated, the sequential test, the beliefs refined.
    fn contest(
        &self,
        contest: &Contest,
        scratch: &mut Scratch,
        inliers: &mut Vec<bool>,
    ) -> Result<(Branch, NormalStatus, usize), VisionError> {
        let Contest {
            leader,
            rival,
            evidence,
        } = contest;
        let leader_fit = self.fit(&leader.hypothesis, scratch, inliers);
        let mut rival_inliers = std::mem::take(&mut scratch.rival_inliers);
        let rival_fit = self.fit(&rival.hypothesis, scratch, &mut rival_inliers);
        scratch.rival_inliers = rival_inliers;
        let (leader_fit, rival_fit) = match (leader_fit, rival_fit) {
            (Ok(l), Ok(r)) => (l, r),
            // A branch that cannot explain the frame is given up for one that can.
            (Ok((fitted, spent)), Err(_)) => {
                let (branch, iterations) = self.settle(leader, fitted, scratch, inliers, spent);
                return Ok((branch, NormalStatus::Confirmed, iterations));
            }
            (Err(_), Ok((fitted, spent))) => {
                inliers.clone_from(&scratch.rival_inliers);
                let (branch, iterations) = self.settle(rival, fitted, scratch, inliers, spent);
                let rejected = leader.hypothesis.normal;
                return Ok((branch, NormalStatus::Revised { rejected }, iterations));
            }
            (Err(error), Err(_)) => return Err(error),
        };
        let spent = leader_fit.1 + rival_fit.1;
        let (leader_moved, rival_moved) = (leader_fit.0, rival_fit.0);
        let evidence = self.weigh(
            evidence,
            (&leader.belief, &leader_moved),
            (&rival.belief, &rival_moved),
            scratch,
            inliers,
        );
        let ratio = evidence.log_likelihood_ratio(self.config.noise_px.powi(2));
        let threshold = evidence.threshold();
        let scratch = &*scratch;
        Ok(if ratio >= threshold {
            let (branch, iterations) = self.settle(leader, leader_moved, scratch, inliers, spent);
            (branch, NormalStatus::Confirmed, iterations)
        } else if ratio <= -threshold {
            let rejected = leader.hypothesis.normal;
            inliers.clone_from(&scratch.rival_inliers);
            let (branch, iterations) = self.settle(rival, rival_moved, scratch, inliers, spent);
            (branch, NormalStatus::Revised { rejected }, iterations)
        } else {
            let (leader, leader_iterations) = self.refine(leader, leader_moved, scratch, inliers);
            let (rival, rival_iterations) =
                self.refine(rival, rival_moved, scratch, &scratch.rival_inliers);
            let status = NormalStatus::Tentative {
                rival: rival.hypothesis.normal,
                evidence: ratio,
                threshold,
            };
            let contest = Contest {
                leader,
                rival,
                evidence,
            };
            (
                Branch::Tentative(Box::new(contest)),
                status,
                spent + leader_iterations + rival_iterations,
            )
        })
    }

    /// The surviving branch, refined with this frame, confirmed (with the
    /// iterations `spent` so far and the refinement's).
    fn settle(
        &self,
        contender: &Contender,
        fitted: Hypothesis,
        scratch: &Scratch,
        mask: &[bool],
        spent: usize,
    ) -> (Branch, usize) {
        let (kept, iterations) = self.refine(contender, fitted, scratch, mask);
        (Branch::Confirmed(kept.hypothesis), spent + iterations)
    }

    /// The evidence with this frame's added: both costs over the common
    /// inliers, at each branch's own fit with its normal as the frames before
    /// estimated it.
    fn weigh(
        &self,
        evidence: &Evidence,
        (leader_belief, leader): (&NormalBelief, &Hypothesis),
        (rival_belief, rival): (&NormalBelief, &Hypothesis),
        scratch: &mut Scratch,
        inliers: &[bool],
    ) -> Evidence {
        let metric = self.config.intrinsics.pixel_metric();
        let Scratch {
            desired,
            current,
            rival_inliers,
            common_inliers,
            ..
        } = &mut *scratch;
        common_inliers.clear();
        common_inliers.extend(inliers.iter().zip(rival_inliers.iter()).map(|(l, r)| l & r));
        // Each branch's predictive cost with its normal integrated over its
        // belief: a far camera magnifies a normal known to a degree into
        // pixels, which is the belief's uncertainty, not evidence against it.
        let cost = |belief: &NormalBelief, h: &Hypothesis| {
            belief
                .marginal_cost(
                    desired,
                    current,
                    common_inliers,
                    &(h.rotation, h.x_h),
                    &metric,
                    self.config.noise_px,
                )
                .unwrap_or_else(|| {
                    masked_cost(
                        desired,
                        current,
                        common_inliers,
                        &h.normal,
                        &(h.rotation, h.x_h),
                        &metric,
                    )
                })
        };
        let (leader_cost, rival_cost) = (cost(leader_belief, leader), cost(rival_belief, rival));
        let shared = common_inliers.iter().filter(|&&c| c).count();
        let freedom = (2 * shared).saturating_sub(6);
        // A frame that does not observe the normals (the criterion that forms
        // the hypotheses) only adds noise: each branch's motion absorbs the
        // noise in its own subspace, a zero-mean random walk that would
        // eventually cross any bound while the camera holds at the goal.
        let observes = |h: &Hypothesis| {
            masked_normal_standard_error(
                desired,
                common_inliers,
                &h.normal,
                &(h.rotation, h.x_h),
                &metric,
                self.config.noise_px,
            ) <= MAX_NORMAL_STANDARD_ERROR_DEG.to_radians()
        };
        let mut evidence = *evidence;
        if freedom > 0 && observes(leader) && observes(rival) {
            let in_common = absorbed_in_common(
                desired,
                common_inliers,
                (&leader.normal, &(leader.rotation, leader.x_h)),
                (&rival.normal, &(rival.rotation, rival.x_h)),
                &metric,
            )
            .unwrap_or(0.0);
            evidence.nuisance_variance += (6.0 - in_common).max(0.0);
            evidence.difference += rival_cost - leader_cost;
            evidence.leader_cost += leader_cost;
            evidence.rival_cost += rival_cost;
            evidence.freedom += freedom;
        }
        evidence
    }

    fn gate_settings(&self) -> GateSettings {
        GateSettings {
            noise: self.config.noise_px,
            gate: self.config.outlier_gate,
            max_iterations: self.config.max_fit_iterations,
        }
    }

    /// The reported estimate of a motion: `alpha` (eqs. 10-11), `u theta`, residuals.
    fn estimate(
        &self,
        motion: PlanarMotion,
        inliers: Vec<bool>,
        normal_status: NormalStatus,
        initial: bool,
        iterations: usize,
        scratch: &Scratch,
    ) -> Result<FrameEstimate, VisionError> {
        let h = motion.homography();
        let metric = self.config.intrinsics.pixel_metric();
        let mut alpha = Vec::with_capacity(scratch.desired.len());
        let (mut square, mut square_px, mut count) = (0.0, 0.0, 0usize);
        for (index, ((m_star, m), &inlier)) in scratch
            .desired
            .iter()
            .zip(&scratch.current)
            .zip(&inliers)
            .enumerate()
        {
            let q = h * Vector3::new(m_star.x, m_star.y, 1.0);
            if !(q.z > 0.0) {
                return Err(VisionError::PointBehindCurrent { index, value: q.z });
            }
            alpha.push(1.0 / q.z);
            if inlier {
                let r = Vector2::new(q.x / q.z - m.x, q.y / q.z - m.y);
                square += r.norm_squared();
                square_px += (metric * r).norm_squared();
                count += 1;
            }
        }
        let count = count.max(1) as f64;
        Ok(FrameEstimate {
            theta_u: log_rotation(&motion.rotation),
            alpha,
            reprojection_rms: (square / count).sqrt(),
            reprojection_rms_px: (square_px / count).sqrt(),
            inliers,
            normal_status,
            initial,
            iterations,
            motion,
        })
    }
}

/// Wald's bound `ln(1 / alpha)` on the log-likelihood ratio, `alpha` = [`BRANCH_TEST_ERROR`].
fn decision_threshold() -> f64 {
    -BRANCH_TEST_ERROR.ln()
}

/// The decomposition (eq. 13) of `g`'s Euclidean homography `H = A^-1 G A`
/// (eq. 12), on `g`'s inliers (kept in the scratch buffers as `(x, y, 1)`).
fn decompose_inliers(
    g: &HomographyEstimate,
    a: &Intrinsics,
    scratch: &mut Scratch,
) -> Result<Decomposition, VisionError> {
    let Scratch {
        desired,
        current,
        desired_inliers,
        current_inliers,
        ..
    } = &mut *scratch;
    for (points, out) in [
        (&*desired, &mut *desired_inliers),
        (&*current, current_inliers),
    ] {
        out.clear();
        out.reserve(points.len());
        out.extend(
            points
                .iter()
                .zip(&g.inliers)
                .filter(|(_, &inlier)| inlier)
                .map(|(p, _)| Vector3::new(p.x, p.y, 1.0)),
        );
    }
    decompose(
        &euclidean_homography(&g.matrix, a),
        desired_inliers,
        current_inliers,
    )
}

/// Normalized points into image-plane coordinates in a reused buffer (see [`crate::image_plane`]).
fn to_image_plane(
    view: View,
    points: &[Vector3<f64>],
    out: &mut Vec<Vector2<f64>>,
) -> Result<(), VisionError> {
    out.clear();
    out.reserve(points.len());
    for (index, m) in points.iter().enumerate() {
        let p = Vector2::new(m.x / m.z, m.y / m.z);
        if !(m.z > 0.0 && p.x.is_finite() && p.y.is_finite()) {
            return Err(VisionError::NonFinite { view, index });
        }
        out.push(p);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_desired_image_is_validated_again() {
        use crate::synthetic::{random_scene, SceneConfig};
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(87);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(8));
        let (desired, current) = (scene.desired_normalized(), scene.current_normalized());
        // Noise-free points (the tracker told so), the true normal as the prior
        // and a narrow cone: confirmed on the first frame, so the next ones
        // take the fixed-normal path.
        let mut tracker = HomographyTracker::from_config(TrackerConfig {
            normal_cone: 0.1,
            noise_px: 0.01,
            ..TrackerConfig::new(scene.normal, scene.intrinsics)
        })
        .unwrap();
        tracker.update(&desired, &current).unwrap();
        let second = tracker.update(&desired, &current).unwrap();
        assert_eq!(second.normal_status, NormalStatus::Confirmed);
        assert!(!second.initial);
        let mut repeated = desired.clone();
        repeated[3] = repeated[1];
        let refused = tracker.update(&repeated, &current).unwrap_err();
        assert!(
            matches!(
                refused,
                VisionError::DuplicatePoints {
                    view: View::Desired,
                    first: 1,
                    second: 3,
                    ..
                }
            ),
            "{refused:?}"
        );
        let mut broken = desired.clone();
        broken[2].x = f64::NAN;
        let refused = tracker.update(&broken, &current).unwrap_err();
        assert!(
            matches!(
                refused,
                VisionError::NonFinite {
                    view: View::Desired,
                    index: 2
                }
            ),
            "{refused:?}"
        );
    }
}
