//! One run's state and the order of the stages in a tick.

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_control::{
    check_gains, Certificate, ControlError, Controller, EndEffectorTwist, Evaluator, Perceiver,
    RobustBounds, RobustGains, Truth,
};
use servo_scenario::{Config, FeatureMode, Law, Mode};
use servo_vision::{HomographyTracker, TrackerConfig};

use super::judge::{ConvergenceWindow, RunStatistics};
use super::observe::{lyapunov_sample, Observers};
use super::plant::{ArmPlant, FlangePlant, Plant, RateResolution};
use super::{SimError, Simulation, StopFlag};
use crate::camera::{Camera, Sensor};
use crate::link_shapes::LinkShapes;
use crate::observe::{FeatureSample, Observer, RunInfo};
use crate::render::{CameraRenderer, RenderError};
use crate::rendered::RenderedCamera;
use crate::summary::{Fault, FaultKind, RunSummary, StopReason};

/// The robust law's bookkeeping: its gains and bounds, for the ground-truth
/// envelope and assumption checks. Other laws have none.
#[derive(Debug, Clone)]
pub(crate) struct RobustChecks {
    pub gains: RobustGains,
    pub bounds: RobustBounds,
    /// The gain check's result for the scenario's camera.
    pub certificate: Certificate,
}

/// Which checks belong to the law that runs.
pub(crate) struct LawChecks;

impl LawChecks {
    /// The robust law's checks when the scenario runs it.
    pub(crate) fn of_scenario(config: &Config) -> Result<Option<RobustChecks>, ControlError> {
        let Law::Robust { gains, bounds, .. } = config.controller.law else {
            return Ok(None);
        };
        let sampled = config.controller.sampled_loop(
            config.camera_period_s(),
            config.camera.imperfections.latency_frames,
        );
        let certificate = check_gains(&gains, &bounds, sampled.as_ref())?;
        Ok(Some(RobustChecks {
            gains,
            bounds,
            certificate,
        }))
    }
}

/// What teaching established.
#[derive(Debug, Clone)]
pub(crate) struct Taught {
    /// The true camera pose at the last teach frame.
    pub pose: Isometry3<f64>,
    /// The averaged desired image p*, by feature ID.
    pub pixels: Vec<Vector2<f64>>,
}

/// What one tick gathered for its snapshot.
#[derive(Debug, Clone, Default)]
pub(crate) struct TickRecord {
    pub features: Vec<FeatureSample>,
    pub capture_time_s: Option<f64>,
    pub frame_dropped: bool,
    pub frame_rejected: bool,
    pub e_v: Option<Vector3<f64>>,
    pub e_w: Option<Vector3<f64>>,
    pub vision: Option<servo_vision::PlanarMotion>,
    pub image: Option<std::sync::Arc<servo_vision::RgbImage>>,
    pub rates: Option<RateResolution>,
    pub fault: Option<Fault>,
}

/// One run's state.
pub(crate) struct Run<'s> {
    pub sim: &'s Simulation,
    pub config: &'s Config,
    pub plant: Box<dyn Plant>,
    pub camera: Camera,
    /// The links' shapes: occluders of the projected mode, drawn in the rendered one.
    pub links: LinkShapes,
    /// The rendered feature mode's camera (`None`: projected features).
    pub rendered: Option<RenderedCamera>,
    pub features_world: Vec<Vector3<f64>>,
    pub face_normal: Vector3<f64>,
    pub dt: f64,
    pub steps_per_frame: usize,
    pub period: f64,
    /// The twist in force (held on a dropped or rejected frame).
    pub twist: EndEffectorTwist,
    /// Since when sigma_min has been below the singularity threshold.
    pub singular_since: Option<f64>,
    /// Consecutive frames the tracker rejected.
    pub rejected_in_a_row: usize,
}

impl<'s> Run<'s> {
    pub(crate) fn prepare(sim: &'s Simulation) -> Result<Run<'s>, SimError> {
        let config = sim.config();
        let dt = config.physics.dt_s;
        let plant: Box<dyn Plant> = match config.mode {
            Mode::Dynamic => Box::new(arm_plant(sim)?),
            Mode::Kinematic => Box::new(
                FlangePlant::new(sim.chain.chain.clone(), &sim.desired_q).map_err(|e| {
                    SimError::Placement {
                        key: "desired".into(),
                        message: e.to_string(),
                    }
                })?,
            ),
        };
        let c = &config.camera;
        let model = Sensor {
            model: c.model(),
            width: c.width_px,
            height: c.height_px,
        };
        let rendered = match c.features {
            FeatureMode::Projected => None,
            FeatureMode::Rendered => {
                let renderer = CameraRenderer::for_scenario(config)?;
                // Its own stream, so that the noise of the image does not shift
                // the camera's drops.
                let rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x0069_6d61_6765);
                Some(RenderedCamera::new(
                    renderer,
                    config.vision.believed,
                    c.intensity_noise,
                    rng,
                ))
            }
        };
        let steps_per_frame = config.steps_per_frame();
        Ok(Run {
            sim,
            config,
            plant,
            camera: Camera::new(
                model,
                c.imperfections,
                ChaCha8Rng::seed_from_u64(config.seed),
            ),
            links: LinkShapes::seen_by_camera(&sim.robot, sim.tip).map_err(RenderError::from)?,
            rendered,
            features_world: config
                .target
                .features
                .iter()
                .map(|f| (config.target.pose * Point3::from(*f)).coords)
                .collect(),
            face_normal: config.target.pose.rotation * Vector3::z(),
            dt,
            steps_per_frame,
            period: steps_per_frame as f64 * dt,
            twist: EndEffectorTwist::default(),
            singular_since: None,
            rejected_in_a_row: 0,
        })
    }

    /// The true camera pose.
    pub(crate) fn camera_pose(&self) -> Isometry3<f64> {
        self.plant.flange_pose() * self.config.mount
    }

    /// Teaches, servoes, stops safely after a fault, and summarises.
    pub(crate) fn execute(
        mut self,
        controller: &mut dyn Controller,
        checks: Option<RobustChecks>,
        observers: &mut [&mut dyn Observer],
        stop: &StopFlag,
    ) -> Result<RunSummary, SimError> {
        let taught = self.teach()?;
        let vision = &self.config.vision;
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
        let mut perceiver = Perceiver::with_camera(
            vision.believed,
            &taught_ids,
            self.config.controller.reference,
            tracker,
        )
        .map_err(|e| SimError::Teach(e.to_string()))?;

        let reference_world = Point3::from(self.features_world[perceiver.reference_id() as usize]);
        let mount = self.config.mount;
        let truth = move |camera: &Isometry3<f64>, taught: &Isometry3<f64>| -> Truth {
            Truth::from_poses(camera, taught, &reference_world, &mount)
        };
        let mut evaluator = match &checks {
            Some(c) => Evaluator::for_robust_law(
                &c.gains,
                &c.bounds,
                &truth(&self.camera_pose(), &taught.pose),
            ),
            None => Evaluator::without_envelope(),
        };

        let info = RunInfo {
            scenario: self.sim.scenario(),
            config: self.config,
            robot: &self.sim.robot,
            chain_joints: &self.sim.chain.joints,
            controller: controller.name(),
            features_in_target: &self.config.target.features,
            desired_pixels: &taught.pixels,
            taught_camera_pose: taught.pose,
            camera_period_s: self.period,
        };
        let mut observers = Observers::new(observers);
        if let Some(message) = observers.each(|o| o.on_start(&info)) {
            return Err(SimError::Observer { message });
        }
        let controller_name = controller.name().to_owned();

        self.plant.start_servoing();
        let frames_total = (self.config.duration_s / self.period).ceil() as u64;
        let mut window = ConvergenceWindow::new(self.config.convergence, self.period);
        let mut stats = RunStatistics::new(self.sim);
        stats.watch_joints(self.plant.joint_state().as_ref());
        let wall = Instant::now();
        let mut tick: u64 = 0;
        let mut time = 0.0;
        let (stop_reason, fault) = loop {
            let t_frame = tick as f64 * self.period;
            let mut record = TickRecord::default();
            let delivered = self.capture(t_frame);
            let measured = match &delivered {
                Some(frame) => self.perceive(
                    frame,
                    t_frame,
                    &mut perceiver,
                    &taught,
                    &mut record,
                    &mut stats,
                ),
                None => {
                    record.frame_dropped = true;
                    record.features = self.unseen_features(&taught);
                    None
                }
            };
            let mut fresh_capture = None;
            if let Some(perceived) = measured {
                self.command(controller, &perceived, &mut record, t_frame);
                let capture = perceived.measurement.time_s;
                window.push(capture, &perceived.e_v, &perceived.e_w);
                fresh_capture = Some(capture);
            }
            if record.fault.is_none() {
                self.resolve_rates(&mut record, t_frame);
            }
            let converged_now = record.fault.is_none()
                && fresh_capture.is_some_and(|capture| window.converged(capture));
            let outcome = if let Some(fault) = record.fault.clone() {
                Some((StopReason::Fault, Some(fault)))
            } else if converged_now {
                stats.converged_at(t_frame);
                Some((StopReason::Converged, None))
            } else if tick >= frames_total {
                Some((StopReason::Timeout, None))
            } else if stop.is_requested() {
                Some((StopReason::Interrupted, None))
            } else {
                None
            };
            // Not after the stop: the final state is the one measured.
            let outcome = match outcome {
                None => self
                    .actuate(t_frame, &mut time, &mut stats)
                    .map(|fault| (StopReason::Fault, Some(fault))),
                stopped => stopped,
            };
            let evaluation = evaluator.observe(time, &truth(&self.camera_pose(), &taught.pose));
            let snapshot = self.snapshot(
                tick,
                time,
                &taught,
                record,
                lyapunov_sample(&evaluation),
                outcome.as_ref(),
            );
            stats.observe(&snapshot, &evaluation);
            let observed = observers.each(|o| o.on_tick(&snapshot)).map(|detail| {
                (
                    StopReason::Fault,
                    Some(Fault {
                        kind: FaultKind::Observer,
                        time_s: time,
                        detail,
                    }),
                )
            });
            if let Some(outcome) = outcome.or(observed) {
                break outcome;
            }
            tick += 1;
        };
        let final_error = stats.final_error();
        let safe_stop = fault
            .as_ref()
            .map(|f| self.safe_stop(tick, time, f, &taught, &mut observers));
        let wall_time_s = wall.elapsed().as_secs_f64();
        let summary = stats.summary(super::judge::SummaryInputs {
            controller: controller_name,
            stop_reason,
            fault,
            final_error,
            safe_stop,
            sim_time_s: time,
            wall_time_s,
            evaluator: &evaluator,
            checks,
            drop_probability: self.config.camera.imperfections.drop_probability,
        });
        match observers.each(|o| o.on_finish(&summary)) {
            Some(message) => Err(SimError::Observer { message }),
            None => Ok(summary),
        }
    }
}

fn arm_plant(sim: &Simulation) -> Result<ArmPlant, SimError> {
    let (world, servos) = sim.arm_at_desired()?;
    Ok(ArmPlant::new(world, servos, sim.resolved_rate()?))
}

/// Why a controller's error is a fault of one kind or another.
pub(crate) fn controller_fault(name: &str, error: &ControlError, time_s: f64) -> Fault {
    match error {
        ControlError::MissingFeature { id } => Fault {
            kind: FaultKind::FeaturesLost,
            time_s,
            detail: format!("the controller's feature {id} is not visible"),
        },
        e => Fault {
            kind: FaultKind::Controller,
            time_s,
            detail: format!("controller `{name}`: {e}"),
        },
    }
}
