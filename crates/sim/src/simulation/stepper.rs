//! A run stepped one camera frame at a time, from inside ([`Simulation::run`])
//! or from any caller: [`Stepper::perceive`] captures and perceives the frame
//! and shows what a controller may see; [`Stepper::act`] takes the answer,
//! then resolves the rates, judges, actuates and hands the tick's snapshot to
//! the observers. The order of the stages is written here once.

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use servo_control::{Evaluation, Evaluator, Measurement, Perceived, Perceiver, Truth};
use servo_vision::{HomographyTracker, RgbImage, TrackerConfig};

use super::convergence::ConvergenceWindow;
use super::error::{SimError, StepError};
use super::judge;
use super::law_checks::RobustChecks;
use super::observer_set::ObserverSet;
use super::resolved::Simulation;
use super::run::Run;
use super::statistics::{RunStatistics, SummaryInputs};
use super::stop_flag::StopFlag;
use super::teach::SharedTeach;
use super::tick::{BeforePhysics, Command, Taught, TickRecord, Verdict, Vision};
use super::total_envelope::TotalEnvelope;
use crate::observe::{LyapunovSample, Observer, RunInfo, Snapshot, TickEvent};
use crate::plant::{BacksteppingStep, StepWatcher};
use crate::summary::{PoseError, RunSummary, SafeStop, StopReason};

/// What a controller may see of one frame: nothing true.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// Index of the tick, from 0.
    pub tick: u64,
    /// The tick's servo time, s: the frame is captured now (and delivered now
    /// when the camera has no latency).
    pub time_s: f64,
    /// The frame's measurement; `None` when the frame was dropped, rejected by
    /// the tracker, or vision failed (the run then stops in [`Stepper::act`]).
    pub measurement: Option<&'a Measurement>,
    /// The rendered image of the delivered frame (rendered feature mode only).
    pub image: Option<&'a RgbImage>,
}

/// What one [`Stepper::act`] did.
#[derive(Debug, Clone, Copy)]
pub struct Tick<'a> {
    /// The tick's snapshot, as the observers got it (true poses included: for
    /// evaluation, never for the controller).
    pub snapshot: &'a Snapshot,
    /// Where the run stands: running, or stopped and why.
    pub verdict: &'a Verdict,
}

/// A frame perceived and waiting for the controller's answer.
struct Pending {
    t_frame: f64,
    record: TickRecord,
    measured: Option<Box<Perceived>>,
    /// Vision's fault: the tick stops the run whatever the answer.
    fault: Option<crate::summary::Fault>,
}

/// How a stopped run ended, for its summary.
struct Ended {
    reason: StopReason,
    fault: Option<crate::summary::Fault>,
    final_error: PoseError,
    safe_stop: Option<SafeStop>,
    wall_time_s: f64,
}

/// Where the truth of the taught scene lives, for the evaluator.
struct TruthModel {
    reference_world: Point3<f64>,
    mount: Isometry3<f64>,
}

impl TruthModel {
    fn at(&self, camera: &Isometry3<f64>, taught: &Isometry3<f64>) -> Truth {
        Truth::from_poses(camera, taught, &self.reference_world, &self.mount)
    }
}

/// What watches the physics steps of a period: the run's statistics, and
/// under the backstepping law its envelope on the truth of the taught scene.
struct PhysicsWatch<'a> {
    stats: &'a mut RunStatistics,
    total: Option<(&'a mut TotalEnvelope, &'a TruthModel, &'a Isometry3<f64>)>,
}

impl StepWatcher for PhysicsWatch<'_> {
    fn after_step(&mut self, q: &[f64], qdot: &[f64]) {
        self.stats.after_step(q, qdot);
    }

    fn after_backstepping_step(&mut self, flange: &Isometry3<f64>, step: &BacksteppingStep) {
        if let Some((envelope, truth, taught)) = &mut self.total {
            let camera = flange * truth.mount;
            envelope.observe(truth.at(&camera, taught).lyapunov(), step);
        }
    }
}

/// A run after teaching, stepped one camera frame at a time.
///
/// # Example
///
/// `default` on the ideal kinematic plant, its own law computed by the caller:
///
/// ```
/// use servo_sim::simulation::{Command, Verdict};
/// use servo_sim::{Simulation, StopFlag, StopReason};
///
/// let sim = Simulation::load("default", &["mode=\"kinematic\"".to_owned()])?;
/// let mut law = sim.controller()?;
/// let mut run = sim.stepper(law.name(), Vec::new(), &StopFlag::new())?;
/// loop {
///     let command = match run.perceive()?.measurement {
///         Some(measurement) => Command::from(law.compute(measurement)),
///         None => Command::Hold,
///     };
///     if run.act(command)?.verdict.is_stopped() {
///         break;
///     }
/// }
/// let summary = run.finish()?;
/// assert_eq!(summary.stop_reason, StopReason::Converged);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Stepper<'o> {
    run: Run,
    taught: Taught,
    perceiver: Perceiver,
    evaluator: Evaluator,
    truth: TruthModel,
    checks: Option<RobustChecks>,
    /// Under the backstepping law, its envelope judged at every physics step.
    total_envelope: Option<TotalEnvelope>,
    observers: ObserverSet<'o>,
    controller: String,
    window: ConvergenceWindow,
    stats: RunStatistics,
    stop: StopFlag,
    /// Wall time of the teach (or of copying a shared one), s.
    teach_wall_time_s: f64,
    wall: Instant,
    frames_total: u64,
    tick: u64,
    time: f64,
    pending: Option<Pending>,
    verdict: Verdict,
    snapshot: Option<Snapshot>,
    ended: Option<Ended>,
}

impl<'o> Stepper<'o> {
    /// Prepares and teaches a run of `sim` (or copies the one `teach` holds)
    /// for the controller named `controller`, with the robust law's `checks`
    /// when the scenario's own law runs; the observers get `on_start`.
    pub(crate) fn start(
        sim: &Simulation,
        controller: &str,
        checks: Option<RobustChecks>,
        observers: Vec<Box<dyn Observer + 'o>>,
        stop: &StopFlag,
        teach: &mut SharedTeach,
    ) -> Result<Self, SimError> {
        let teaching = Instant::now();
        let (mut run, taught) = teach.run_of(sim)?;
        let teach_wall_time_s = teaching.elapsed().as_secs_f64();
        let config = sim.config();
        let vision = &config.vision;
        let tracker = HomographyTracker::from_config(TrackerConfig {
            normal_prior: vision.normal_prior,
            normal_cone: vision.normal_cone_rad,
            noise_px: vision.noise_px,
            ..TrackerConfig::new(vision.normal_prior, *vision.believed.intrinsics())
        })
        .map_err(|e| SimError::Placement {
            key: "vision".into(),
            message: e.to_string(),
        })?;
        let taught_ids: Vec<(u32, Vector2<f64>)> = taught
            .pixels
            .iter()
            .enumerate()
            .map(|(i, p)| (i as u32, *p))
            .collect();
        let perceiver = Perceiver::with_camera(
            vision.believed,
            &taught_ids,
            config.controller.reference,
            tracker,
        )
        .map_err(|e| SimError::Teach(e.to_string()))?;
        let truth = TruthModel {
            reference_world: config.target.pose
                * Point3::from(config.target.features[perceiver.reference_id() as usize]),
            mount: config.mount,
        };
        let evaluator = match &checks {
            Some(c) => Evaluator::for_robust_law(
                &c.gains,
                &c.bounds,
                &truth.at(&run.camera_pose(), &taught.pose),
            )
            .with_timing(sim.loop_timing(run.period)),
            None => Evaluator::without_envelope(),
        };
        let total_envelope = checks
            .as_ref()
            .and_then(|c| TotalEnvelope::of_run(config, c, evaluator.envelope()));
        let mut observers = ObserverSet::new(observers);
        let info = RunInfo {
            scenario: sim.scenario(),
            config,
            robot: sim.robot(),
            chain_joints: &sim.chain().joints,
            controller,
            features_in_target: &config.target.features,
            desired_pixels: &taught.pixels,
            taught_camera_pose: taught.pose,
            camera_period_s: run.period,
        };
        if let Some(message) = observers.each(|o| o.on_start(&info)) {
            return Err(SimError::Observer { message });
        }
        run.plant.start_servoing();
        let frames_total = (config.duration_s / run.period).ceil() as u64;
        let window = ConvergenceWindow::new(config.convergence, run.period);
        let mut stats = RunStatistics::new(sim);
        stats.watch_joints(run.plant.joint_state().as_ref());
        Ok(Stepper {
            run,
            taught,
            perceiver,
            evaluator,
            truth,
            checks,
            total_envelope,
            observers,
            controller: controller.to_owned(),
            window,
            stats,
            stop: stop.clone(),
            teach_wall_time_s,
            wall: Instant::now(),
            frames_total,
            tick: 0,
            time: 0.0,
            pending: None,
            verdict: Verdict::Running,
            snapshot: None,
            ended: None,
        })
    }

    /// The camera period, s: one [`Stepper::act`] advances the arm by it.
    pub fn camera_period_s(&self) -> f64 {
        self.run.period
    }

    /// Where the run stands.
    pub fn verdict(&self) -> &Verdict {
        &self.verdict
    }

    /// The angle between the tracker's plane normal and the true one, in F*
    /// (evaluation only: the truth scores the tracker after the run).
    fn normal_error_deg(&self) -> Option<f64> {
        let estimated = self.perceiver.tracker().normal()?;
        let plate_z = self.run.sim.config().target.pose.rotation * Vector3::z();
        // n* points from the taught camera into the plate; the plate's z
        // points out of it, towards the camera.
        let truth = -(self.taught.pose.rotation.inverse() * plate_z);
        Some(servo_geometry::vector_angle(&estimated, &truth).to_degrees())
    }

    /// The tick at which the duration stops the run (`ceil(duration_s /
    /// camera period)`): a run not stopped before acts on ticks 0 ..= this.
    pub fn frame_budget(&self) -> u64 {
        self.frames_total
    }

    /// The desired image p* taught before servoing, by feature ID.
    pub fn desired_pixels(&self) -> &[Vector2<f64>] {
        &self.taught.pixels
    }

    /// Captures and perceives this tick's frame, once: a second call before
    /// [`Stepper::act`] shows the same frame again.
    pub fn perceive(&mut self) -> Result<Observation<'_>, StepError> {
        if self.verdict.is_stopped() {
            return Err(StepError::Stopped);
        }
        if self.pending.is_none() {
            self.pending = Some(self.capture_and_perceive());
        }
        let pending = self.pending.as_ref().expect("set just above");
        Ok(Observation {
            tick: self.tick,
            time_s: pending.t_frame,
            measurement: pending.measured.as_deref().map(|p| &p.measurement),
            image: pending.record.image.as_deref(),
        })
    }

    /// Takes the controller's answer to the perceived frame, then resolves the
    /// joint rates, judges, steps the period's physics (unless the run stops
    /// here) and hands the snapshot to the observers. A stop by a fault is
    /// followed by the safe stop. After vision failed on this frame the
    /// answer is not used.
    pub fn act(&mut self, command: Command) -> Result<Tick<'_>, StepError> {
        if self.verdict.is_stopped() {
            return Err(StepError::Stopped);
        }
        let Pending {
            t_frame,
            mut record,
            measured,
            mut fault,
        } = self.pending.take().ok_or(StepError::NotPerceived)?;
        let mut fresh_capture = None;
        if fault.is_none() {
            fault = self.run.command(&self.controller, command, t_frame).err();
        }
        if let Some(perceived) = &measured {
            let capture = perceived.measurement.time_s;
            self.window.push(
                capture,
                &perceived.e_w,
                &perceived.measurement.motion.x_h,
                &perceived.pose_information,
            );
            fresh_capture = Some(capture);
        }
        if fault.is_none() {
            match self.run.resolve_rates(t_frame) {
                Ok(rates) => {
                    record.rates = rates;
                    if let Some(rates) = &rates {
                        fault = self.run.check_rates(rates, t_frame).err();
                    }
                }
                Err(e) => fault = Some(e),
            }
        }
        let converged =
            fault.is_none() && fresh_capture.is_some_and(|capture| self.window.converged(capture));
        let before = judge::before_physics(BeforePhysics {
            fault,
            converged,
            budget_spent: self.tick >= self.frames_total,
            stop_requested: self.stop.is_requested(),
        });
        if let Verdict::Stopped(StopReason::Converged, _) = before {
            self.stats.converged_at(t_frame);
        }
        // Not after the stop: the final state is the one measured.
        let verdict = match before {
            Verdict::Running => {
                let mut watch = PhysicsWatch {
                    stats: &mut self.stats,
                    total: self
                        .total_envelope
                        .as_mut()
                        .map(|envelope| (envelope, &self.truth, &self.taught.pose)),
                };
                let physics = self.run.actuate(t_frame, &mut watch);
                self.time = match &physics {
                    Ok(time) => *time,
                    Err(fault) => fault.time_s,
                };
                judge::after_physics(Verdict::Running, physics.map(|_| ()))
            }
            stopped => stopped,
        };
        let truth = self.truth.at(&self.run.camera_pose(), &self.taught.pose);
        let evaluation = self.evaluator.observe(self.time, &truth);
        let tolerance = self.run.sim.config().evaluation;
        let lyapunov_floor =
            truth.lyapunov_at_error(tolerance.translation_m, tolerance.rotation_deg.to_radians());
        let event = match &verdict {
            Verdict::Stopped(reason, fault) => Some(TickEvent::Stopped(*reason, fault.clone())),
            Verdict::Running => None,
        };
        let snapshot = self.run.snapshot(
            self.tick,
            self.time,
            &self.taught,
            record,
            lyapunov_sample(&evaluation),
            event,
        );
        self.stats.observe(&snapshot, &evaluation, lyapunov_floor);
        let failure = self.observers.each(|o| o.on_tick(&snapshot));
        self.verdict = judge::after_observers(verdict, failure, self.time);
        self.snapshot = Some(snapshot);
        match self.verdict.clone() {
            Verdict::Running => self.tick += 1,
            Verdict::Stopped(reason, fault) => self.end(reason, fault),
        }
        Ok(Tick {
            snapshot: self.snapshot.as_ref().expect("set just above"),
            verdict: &self.verdict,
        })
    }

    /// Steps the run to its stop, `answer` giving the command for every
    /// measured frame (a frame without a measurement holds the twist), and
    /// returns the summary: the loop of [`Simulation::run`] for any caller
    /// whose controller is not a [`servo_control::Controller`] (a Python
    /// callable, say, whose exception is a [`Command::Failed`]).
    pub fn drive(
        mut self,
        mut answer: impl FnMut(&Measurement) -> Command,
    ) -> Result<RunSummary, SimError> {
        while !self.verdict.is_stopped() {
            let command = match self.perceive()?.measurement {
                Some(measurement) => answer(measurement),
                None => Command::Hold,
            };
            self.act(command)?;
        }
        self.finish()
    }

    /// The run's summary; the observers get `on_finish`. A run that has not
    /// stopped stops here as `interrupted`, without further physics.
    pub fn finish(mut self) -> Result<RunSummary, SimError> {
        if !self.verdict.is_stopped() {
            self.verdict = Verdict::Stopped(StopReason::Interrupted, None);
            self.end(StopReason::Interrupted, None);
        }
        let ended = self.ended.take().expect("a stopped run has ended");
        let normal_error_deg = self.normal_error_deg();
        let summary = self.stats.summary(SummaryInputs {
            controller: self.controller,
            stop_reason: ended.reason,
            fault: ended.fault,
            final_error: ended.final_error,
            safe_stop: ended.safe_stop,
            sim_time_s: self.time,
            teach_wall_time_s: self.teach_wall_time_s,
            wall_time_s: ended.wall_time_s,
            evaluator: &self.evaluator,
            checks: self.checks,
            drop_probability: self.run.sim.config().camera.imperfections.drop_probability,
            rule: &self.run.sim.config().convergence,
            resolution: self.window.resolution(),
            normal_error_deg,
            max_torque_ratio: self.run.plant.max_torque_ratio(),
            servo_activity: self.run.plant.servo_activity(),
            total_envelope: self
                .total_envelope
                .as_ref()
                .map(|e| e.check(self.run.plant.max_torque_ratio())),
        });
        match self.observers.each(|o| o.on_finish(&summary)) {
            Some(message) => Err(SimError::Observer { message }),
            None => Ok(summary),
        }
    }

    /// Capture and perception of this tick's frame, the statistics of vision
    /// taken, the estimate fed back to the camera.
    fn capture_and_perceive(&mut self) -> Pending {
        let t_frame = self.tick as f64 * self.run.period;
        let Some(frame) = self.run.capture(t_frame) else {
            return Pending {
                t_frame,
                record: TickRecord {
                    frame_dropped: true,
                    features: self.run.unseen_features(&self.taught),
                    ..TickRecord::default()
                },
                measured: None,
                fault: None,
            };
        };
        let seen = self
            .run
            .perceive(frame, t_frame, &mut self.perceiver, &self.taught);
        let mut record = TickRecord {
            features: seen.features,
            capture_time_s: Some(seen.capture_time_s),
            image: seen.image,
            ..TickRecord::default()
        };
        let (measured, fault) = match seen.vision {
            Vision::Measured(perceived) => {
                let rejected = perceived
                    .ids
                    .iter()
                    .zip(&perceived.estimate.inliers)
                    .filter(|(_, inlier)| !**inlier)
                    .count();
                self.stats.rejected_points(rejected);
                self.stats
                    .vision_status(seen.capture_time_s, &perceived.estimate.normal_status);
                record.e_v = Some(perceived.e_v);
                record.e_w = Some(perceived.e_w);
                record.vision = Some(perceived.measurement.motion.clone());
                self.run.feed_back(&perceived);
                (Some(perceived), None)
            }
            Vision::Rejected(fault) => {
                self.stats.rejected_frame();
                record.frame_rejected = true;
                (None, fault)
            }
            Vision::Failed(fault) => (None, Some(fault)),
        };
        Pending {
            t_frame,
            record,
            measured,
            fault,
        }
    }

    /// The run has stopped: the error at the stop, the safe stop after a
    /// fault, the wall time.
    fn end(&mut self, reason: StopReason, fault: Option<crate::summary::Fault>) {
        let final_error = self.stats.final_error();
        let safe_stop = fault.as_ref().map(|f| {
            self.run
                .safe_stop(self.tick, self.time, f, &self.taught, &mut self.observers)
        });
        self.ended = Some(Ended {
            reason,
            fault,
            final_error,
            safe_stop,
            wall_time_s: self.wall.elapsed().as_secs_f64(),
        });
    }
}

/// The evaluator's V(t) against its envelopes, when it has them.
fn lyapunov_sample(evaluation: &Evaluation) -> Option<LyapunovSample> {
    Some(LyapunovSample {
        v: evaluation.lyapunov,
        v_envelope: evaluation.lyapunov_envelope?,
        z_norm: evaluation.z_norm,
        z_envelope: evaluation.z_envelope?,
    })
}
