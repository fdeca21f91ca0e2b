//! The recorder: a [`servo_sim`] observer that writes the run to Rerun.

use std::time::{Duration, Instant};

use rerun::RecordingStream;
use servo_kinematics::LimitedBy;
use servo_sim::observe::{Observer, ObserverError, RunInfo, Snapshot, TickEvent};
use servo_sim::scenario::Mode;
use servo_sim::{RunSummary, StopReason};

use crate::columns::{Points2DColumn, ScalarColumn, Segments2DColumn, TransformColumn};
use crate::robot_scene::{self, LinkTree};
use crate::{convert, paths, world_scene, Destination, RecordError};

/// Buffered rows are sent to a live viewer at least this often (wall time), so
/// it lags by no more than this; the content of a recording does not depend on
/// it. A file gets them every [`FLUSH_TICKS`] only: each flush makes one chunk
/// per entity, and chunks, not rows, are what the file writer pays for (IPC
/// schema, compression, manifest entry): wall-time flushes gave a `default`
/// file 455 chunks on a loaded machine (about 10 per entity), and more the
/// slower the machine.
const FLUSH_INTERVAL: Duration = Duration::from_millis(250);
/// Buffered rows are sent when this many ticks are buffered (bounds memory).
const FLUSH_TICKS: usize = 1000;

/// Pixel centres: `vision` puts (0, 0) at the centre of the top-left pixel,
/// Rerun at its top-left corner (a pixel spans [i, i + 1]).
const PIXEL_CENTRE: f64 = 0.5;

/// A `vision` pixel in Rerun's image space.
fn image_point(pixel: &nalgebra::Vector2<f64>) -> [f32; 2] {
    [
        (pixel.x + PIXEL_CENTRE) as f32,
        (pixel.y + PIXEL_CENTRE) as f32,
    ]
}

/// Frustum depth drawn in the 3D view, m.
const IMAGE_PLANE_DISTANCE_M: f32 = 0.08;

/// How often ticks are logged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordOptions {
    /// Log one control tick (= one camera frame) in every `every_n_ticks`; the
    /// first and the final tick are always logged. Default 1: every frame.
    pub every_n_ticks: u64,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self { every_n_ticks: 1 }
    }
}

/// Writes a run to Rerun. Hand it to the simulation as an observer; call
/// [`Recorder::finish`] after the run to flush and close the recording (a
/// dropped recorder flushes too, so a run that panics still leaves its data).
/// An error while recording is returned to the loop at the tick where it
/// happens, which stops the run there (an `observer` fault).
pub struct Recorder {
    stream: RecordingStream,
    options: RecordOptions,
    scene: Option<Scene>,
    /// [`FLUSH_INTERVAL`] for a live viewer, `None` for a file.
    flush_interval: Option<Duration>,
    last_flush: Instant,
    buffered_ticks: usize,
    /// Tick and time of the latest tick seen: untimed events (the summary) go there.
    latest: (u64, f64),
}

/// What `on_start` learns about the run, and the column buffers.
struct Scene {
    robot: Option<RobotScene>,
    joint_names: Vec<String>,
    camera: TransformColumn,
    features_current: Points2DColumn,
    features_error: Segments2DColumn,
    e_v: ScalarColumn,
    e_v_norm: ScalarColumn,
    e_w: ScalarColumn,
    e_w_norm: ScalarColumn,
    translation: ScalarColumn,
    rotation: ScalarColumn,
    lyapunov_v: ScalarColumn,
    lyapunov_z: ScalarColumn,
    q: Vec<ScalarColumn>,
    limit_margin: Vec<ScalarColumn>,
    torque_ratio: Vec<ScalarColumn>,
    qdot: Vec<ScalarColumn>,
    manipulability: ScalarColumn,
    ik_scale: ScalarColumn,
    sigma_min: ScalarColumn,
    ik_damping: ScalarColumn,
    limited_by: LimitedBy,
}

struct RobotScene {
    /// `(joint index, column)` per movable joint, at its child link's entity.
    links: Vec<(usize, TransformColumn)>,
}

impl Recorder {
    /// Opens the destination and sends the blueprint. The scene follows in
    /// `on_start`, when the run knows it.
    pub fn new(
        destination: &Destination,
        recording_name: &str,
        options: RecordOptions,
    ) -> Result<Self, RecordError> {
        if options.every_n_ticks == 0 {
            return Err(RecordError::BadOption {
                option: "every_n_ticks",
                reason: "must be at least 1 (1 logs every camera frame)".to_owned(),
            });
        }
        let stream = destination.open(recording_name, crate::default_blueprint())?;
        let flush_interval = match destination {
            Destination::File(_) => None,
            Destination::Spawn | Destination::Connect(_) => Some(FLUSH_INTERVAL),
        };
        Ok(Self {
            stream,
            options,
            scene: None,
            flush_interval,
            last_flush: Instant::now(),
            buffered_ticks: 0,
            latest: (0, 0.0),
        })
    }

    /// Flushes everything buffered and closes the recording (an `.rrd` file
    /// gets its footer).
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.flush()?;
        self.stream
            .flush_blocking()
            .map_err(|err| RecordError::Flush(err.to_string()))?;
        self.stream.disconnect();
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.last_flush = Instant::now();
        self.buffered_ticks = 0;
        match self.scene.as_mut() {
            Some(scene) => scene.flush(&self.stream),
            None => Ok(()),
        }
    }

    /// A text event at a tick (always timed: an untimed log would be static,
    /// and static entries overwrite each other).
    fn event(
        &self,
        (tick, time): (u64, f64),
        level: &str,
        text: String,
    ) -> Result<(), RecordError> {
        let stream = &self.stream;
        stream.set_time_sequence(paths::TIMELINE_TICK, tick as i64);
        stream.set_duration_secs(paths::TIMELINE_SIM_TIME, time);
        stream.log(
            paths::EVENTS,
            &rerun::TextLog::new(text).with_level(level.to_owned()),
        )?;
        stream.reset_time();
        Ok(())
    }

    fn start(&mut self, info: &RunInfo<'_>) -> Result<Vec<String>, RecordError> {
        let stream = &self.stream;
        world_scene::log_world(stream)?;
        world_scene::log_feature_annotations(stream, info.features_in_target.len())?;
        let target = &info.config.target;
        world_scene::log_target(
            stream,
            &target.pose,
            target.size_m,
            target.thickness_m,
            info.features_in_target,
        )?;
        log_pinhole(stream, paths::CAMERA_IMAGE, info, [255, 200, 0])?;
        stream.log_static(
            paths::TAUGHT_CAMERA,
            &convert::transform(&info.taught_camera_pose),
        )?;
        log_pinhole(stream, paths::TAUGHT_CAMERA_IMAGE, info, [120, 220, 120])?;
        stream.log_static(paths::CAMERA, &rerun::TransformAxes3D::new(0.05))?;
        log_feature_styles(stream, info)?;
        log_series_styles(stream, info)?;

        let mut warnings = Vec::new();
        let robot = if info.config.mode == Mode::Kinematic {
            warnings.push(
                "kinematic mode: no arm is simulated, so the robot is not drawn (the camera pose is integrated exactly)"
                    .to_owned(),
            );
            None
        } else {
            let robot = info.robot;
            let base_link = robot
                .link_index(&info.config.robot.base_link)
                .unwrap_or(robot.root);
            let tree = LinkTree::new(robot);
            warnings.extend(robot_scene::log_robot(stream, robot, base_link, &tree)?);
            let links = robot_scene::link_columns(robot, &tree);
            Some(RobotScene { links })
        };

        let joint_names: Vec<String> = info
            .chain_joints
            .iter()
            .map(|&j| info.robot.joints[j].name.clone())
            .collect();
        let series = |root: &str, width: usize| -> Vec<ScalarColumn> {
            joint_names
                .iter()
                .map(|name| ScalarColumn::new(paths::joint_series(root, name), width))
                .collect()
        };
        self.scene = Some(Scene {
            robot,
            camera: TransformColumn::new(paths::CAMERA),
            features_current: Points2DColumn::new(paths::FEATURES_CURRENT),
            features_error: Segments2DColumn::new(paths::FEATURES_ERROR),
            e_v: ScalarColumn::new(paths::ERROR_E_V, 3),
            e_v_norm: ScalarColumn::new(paths::ERROR_E_V_NORM, 1),
            e_w: ScalarColumn::new(paths::ERROR_E_W, 3),
            e_w_norm: ScalarColumn::new(paths::ERROR_E_W_NORM, 1),
            translation: ScalarColumn::new(paths::ERROR_TRANSLATION, 1),
            rotation: ScalarColumn::new(paths::ERROR_ROTATION, 1),
            lyapunov_v: ScalarColumn::new(paths::LYAPUNOV_V, 2),
            lyapunov_z: ScalarColumn::new(paths::LYAPUNOV_Z, 2),
            q: series(paths::JOINTS_Q, 2),
            limit_margin: series(paths::JOINTS_LIMIT_MARGIN, 1),
            torque_ratio: series(paths::JOINTS_TORQUE_RATIO, 1),
            qdot: series(paths::JOINTS_QDOT, 2),
            manipulability: ScalarColumn::new(paths::IK_MANIPULABILITY, 1),
            ik_scale: ScalarColumn::new(paths::IK_SCALE, 1),
            sigma_min: ScalarColumn::new(paths::IK_SIGMA_MIN, 1),
            ik_damping: ScalarColumn::new(paths::IK_DAMPING, 1),
            limited_by: LimitedBy::Nothing,
            joint_names,
        });
        Ok(warnings)
    }

    fn tick(&mut self, snapshot: &Snapshot) -> Result<(), RecordError> {
        let Some(scene) = self.scene.as_mut() else {
            return Ok(());
        };
        let first = snapshot.tick == 0;
        let wanted = first
            || snapshot.event.is_some()
            || snapshot.tick.is_multiple_of(self.options.every_n_ticks);
        if !wanted {
            return Ok(());
        }
        self.latest = (snapshot.tick, snapshot.time_s);
        if let Some(image) = &snapshot.image {
            if snapshot.tick.is_multiple_of(IMAGE_EVERY_N_TICKS) || snapshot.event.is_some() {
                log_image(&self.stream, (snapshot.tick, snapshot.time_s), image)?;
            }
        }
        let change = scene.push(snapshot);
        self.buffered_ticks += 1;
        if let Some(text) = change {
            self.event((snapshot.tick, snapshot.time_s), "INFO", text)?;
        }
        if let Some(TickEvent::Stopped(reason, fault)) = &snapshot.event {
            let (level, text) = match (reason, fault) {
                (StopReason::Converged, _) => {
                    ("INFO", format!("converged at t = {:.3} s", snapshot.time_s))
                }
                (StopReason::Timeout, _) => (
                    "WARN",
                    format!("timeout at t = {:.3} s: not converged", snapshot.time_s),
                ),
                (StopReason::Interrupted, _) => (
                    "WARN",
                    format!("interrupted (SIGINT) at t = {:.3} s", snapshot.time_s),
                ),
                (StopReason::Fault, Some(fault)) => (
                    "ERROR",
                    format!(
                        "fault `{}` at t = {:.3} s: {} (safe stop)",
                        fault.kind.as_str(),
                        fault.time_s,
                        fault.detail
                    ),
                ),
                (StopReason::Fault, None) => (
                    "ERROR",
                    format!("fault at t = {:.3} s (safe stop)", snapshot.time_s),
                ),
            };
            self.event((snapshot.tick, snapshot.time_s), level, text.clone())?;
            self.event(
                (snapshot.tick, snapshot.time_s),
                level,
                format!(
                    "true error: {:.6} m, {:.6} deg",
                    snapshot.true_error.translation_m, snapshot.true_error.rotation_deg
                ),
            )?;
        }
        let interval_passed = self
            .flush_interval
            .is_some_and(|interval| self.last_flush.elapsed() >= interval);
        if self.buffered_ticks >= FLUSH_TICKS || interval_passed {
            self.flush()?;
        }
        Ok(())
    }
}

impl Observer for Recorder {
    fn name(&self) -> &str {
        "recorder"
    }

    fn on_start(&mut self, info: &RunInfo<'_>) -> Result<(), ObserverError> {
        let warnings = self.start(info)?;
        for warning in warnings {
            self.event((0, 0.0), "WARN", warning)?;
        }
        self.event(
            (0, 0.0),
            "INFO",
            format!(
                "taught: {} features averaged into p*; servoing with `{}` ({} mode)",
                info.desired_pixels.len(),
                info.controller,
                match info.config.mode {
                    Mode::Dynamic => "dynamic",
                    Mode::Torque => "dynamic, torque interface",
                    Mode::Kinematic => "ideal kinematic",
                }
            ),
        )?;
        Ok(())
    }

    fn on_tick(&mut self, snapshot: &Snapshot) -> Result<(), ObserverError> {
        Ok(self.tick(snapshot)?)
    }

    fn on_finish(&mut self, summary: &RunSummary) -> Result<(), ObserverError> {
        self.flush()?;
        let text = format!(
            "summary: stop_reason {:?}, final error {:.6} m / {:.6} deg, window {:.6} m / {:.6} deg, {:.1}x real time",
            summary.stop_reason,
            summary.final_error.translation_m,
            summary.final_error.rotation_deg,
            summary.final_error_window.translation_m,
            summary.final_error_window.rotation_deg,
            summary.real_time_factor,
        );
        self.event(self.latest, "INFO", text)?;
        Ok(())
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // `finish` takes the scene's buffers; after a panic this is the last chance,
        // and a drop has nobody to tell of a failure.
        let _ = self.flush();
    }
}

impl Scene {
    /// Buffers one tick; returns a text event when the IK's limiting factor changed.
    fn push(&mut self, s: &Snapshot) -> Option<String> {
        let (tick, t) = (s.tick as i64, s.time_s);
        if let Some(robot) = &mut self.robot {
            robot.push(tick, t, s);
        }
        self.camera.push(tick, t, &s.camera_pose);
        self.features_current.push(
            tick,
            t,
            s.features
                .iter()
                .filter_map(|f| Some((f.id as u16, image_point(&f.pixel?)))),
        );
        self.features_error.push(
            tick,
            t,
            s.features.iter().filter_map(|f| {
                Some((
                    f.id as u16,
                    [image_point(&f.pixel?), image_point(&f.desired_pixel)],
                ))
            }),
        );
        if let Some(e_v) = s.e_v {
            self.e_v.push(tick, t, e_v.as_slice());
            self.e_v_norm.push(tick, t, &[e_v.norm()]);
        }
        if let Some(e_w) = s.e_w {
            self.e_w.push(tick, t, e_w.as_slice());
            self.e_w_norm.push(tick, t, &[e_w.norm()]);
        }
        self.translation
            .push(tick, t, &[s.true_error.translation_m]);
        self.rotation.push(tick, t, &[s.true_error.rotation_deg]);
        if let Some(l) = &s.lyapunov {
            self.lyapunov_v.push(tick, t, &[l.v, l.v_envelope]);
            self.lyapunov_z.push(tick, t, &[l.z_norm, l.z_envelope]);
        }
        let joints = self.joint_names.len();
        if s.q_measured.len() == joints {
            for (k, column) in self.q.iter_mut().enumerate() {
                let reference = s.q_reference.get(k).copied().unwrap_or(f64::NAN);
                column.push(tick, t, &[s.q_measured[k], reference]);
            }
        }
        // The simulator's margins; a joint without position limits has none to draw.
        for (column, &margin) in self.limit_margin.iter_mut().zip(&s.limit_margins) {
            if margin.is_finite() {
                column.push(tick, t, &[margin]);
            }
        }
        // Only the torque interface has torques to draw.
        for (column, &ratio) in self.torque_ratio.iter_mut().zip(&s.torque_ratios) {
            column.push(tick, t, &[ratio]);
        }
        if s.qdot_commanded.len() == joints && s.qdot_measured.len() == joints {
            for (k, column) in self.qdot.iter_mut().enumerate() {
                column.push(tick, t, &[s.qdot_commanded[k], s.qdot_measured[k]]);
            }
        }
        let mut change = None;
        if let Some(ik) = &s.ik {
            self.manipulability.push(tick, t, &[ik.manipulability]);
            self.ik_scale.push(tick, t, &[ik.scale]);
            self.sigma_min.push(tick, t, &[ik.sigma_min]);
            self.ik_damping.push(tick, t, &[ik.damping]);
            if ik.limited_by != self.limited_by {
                let joint = |k: usize| self.joint_names.get(k).map_or("?", String::as_str);
                change = Some(match ik.limited_by {
                    LimitedBy::Velocity { joint: k } => format!(
                        "IK scaled to {:.3}, limited by the speed limit of {}",
                        ik.scale,
                        joint(k)
                    ),
                    LimitedBy::Position { joint: k } => format!(
                        "IK scaled to {:.3}, limited by a position limit of {}",
                        ik.scale,
                        joint(k)
                    ),
                    LimitedBy::Nothing => "IK no longer scaled".to_owned(),
                });
                self.limited_by = ik.limited_by;
            }
        }
        change
    }

    fn flush(&mut self, stream: &RecordingStream) -> Result<(), RecordError> {
        if let Some(robot) = &mut self.robot {
            for (_, column) in &mut robot.links {
                column.flush(stream)?;
            }
        }
        self.camera.flush(stream)?;
        self.features_current.flush(stream)?;
        self.features_error.flush(stream)?;
        for column in [
            &mut self.e_v,
            &mut self.e_v_norm,
            &mut self.e_w,
            &mut self.e_w_norm,
            &mut self.translation,
            &mut self.rotation,
            &mut self.lyapunov_v,
            &mut self.lyapunov_z,
            &mut self.manipulability,
            &mut self.ik_scale,
            &mut self.sigma_min,
            &mut self.ik_damping,
        ] {
            column.flush(stream)?;
        }
        for column in self
            .q
            .iter_mut()
            .chain(self.qdot.iter_mut())
            .chain(self.limit_margin.iter_mut())
            .chain(self.torque_ratio.iter_mut())
        {
            column.flush(stream)?;
        }
        Ok(())
    }
}

impl RobotScene {
    /// The link transforms of one tick: each movable joint's transform as the
    /// simulator computed it (none in a snapshot without them).
    fn push(&mut self, tick: i64, t: f64, s: &Snapshot) {
        for (joint, column) in &mut self.links {
            if let Some(pose) = s.joint_transforms.get(*joint) {
                column.push(tick, t, pose);
            }
        }
    }
}

/// A rendered camera image is logged on every this many ticks (and on the last):
/// at 31.25 Hz about 6 images per simulated second.
pub const IMAGE_EVERY_N_TICKS: u64 = 5;
/// JPEG quality of the logged camera images (the flat plate and discs compress
/// to about 10-40 KB per 640x480 frame).
const JPEG_QUALITY: u8 = 85;

/// The rendered image, JPEG-encoded, under the camera's pinhole at `(tick, time)`
/// (the features logged there draw over it).
fn log_image(
    stream: &RecordingStream,
    (tick, time): (u64, f64),
    image: &servo_sim::RgbImage,
) -> Result<(), RecordError> {
    let mut bytes = Vec::new();
    let side = |pixels: usize| {
        u16::try_from(pixels).map_err(|_| {
            RecordError::Jpeg(format!(
                "a {}x{} image is too large for JPEG (at most 65535 px a side)",
                image.width, image.height
            ))
        })
    };
    jpeg_encoder::Encoder::new(&mut bytes, JPEG_QUALITY)
        .encode(
            &image.data,
            side(image.width)?,
            side(image.height)?,
            jpeg_encoder::ColorType::Rgb,
        )
        .map_err(|e| RecordError::Jpeg(e.to_string()))?;
    stream.set_time_sequence(paths::TIMELINE_TICK, tick as i64);
    stream.set_duration_secs(paths::TIMELINE_SIM_TIME, time);
    stream.log(
        paths::CAMERA_IMAGE,
        &rerun::EncodedImage::new(bytes).with_media_type(rerun::components::MediaType::jpeg()),
    )?;
    stream.reset_time();
    Ok(())
}

/// The camera intrinsics as a `Pinhole` at `path` (static: they do not change).
fn log_pinhole(
    stream: &RecordingStream,
    path: &str,
    info: &RunInfo<'_>,
    rgb: [u8; 3],
) -> Result<(), RecordError> {
    let camera = &info.config.camera;
    let a = &camera.intrinsics;
    let (fx, fy, cx, cy) = (a.fx(), a.fy(), a.cx(), a.cy());
    let (width, height) = (camera.width_px, camera.height_px);
    stream.log_static(
        path,
        &rerun::Pinhole::from_focal_length_and_resolution(
            [fx as f32, fy as f32],
            [width as f32, height as f32],
        )
        .with_principal_point([(cx + PIXEL_CENTRE) as f32, (cy + PIXEL_CENTRE) as f32])
        .with_camera_xyz(rerun::components::ViewCoordinates::RDF)
        .with_image_plane_distance(IMAGE_PLANE_DISTANCE_M)
        .with_color(rerun::Color::from_rgb(rgb[0], rgb[1], rgb[2])),
    )?;
    Ok(())
}

/// Desired features (static: p* is fixed once taught) and the styles of the
/// per-tick feature entities.
/// Each feature is labelled once, at its current position: the desired dot
/// and the error segment share its colour but not its label.
fn log_feature_styles(stream: &RecordingStream, info: &RunInfo<'_>) -> Result<(), RecordError> {
    // The image border, so that a feature at the edge reads as one.
    let (width, height) = (
        info.config.camera.width_px as f32,
        info.config.camera.height_px as f32,
    );
    stream.log_static(
        paths::IMAGE_BORDER,
        &rerun::LineStrips2D::new([[
            [0.0, 0.0],
            [width, 0.0],
            [width, height],
            [0.0, height],
            [0.0, 0.0],
        ]])
        .with_colors([rerun::Color::from_rgb(128, 128, 128)])
        .with_radii([-1.0])
        .with_draw_order(0.5),
    )?;
    stream.log_static(
        paths::FEATURES_DESIRED,
        &rerun::Points2D::new(info.desired_pixels.iter().map(image_point))
            .with_class_ids((0..info.desired_pixels.len()).map(|id| id as u16))
            .with_radii([-7.0]) // negative: UI points, i.e. screen pixels, not image pixels
            .with_show_labels(false)
            .with_draw_order(1.0),
    )?;
    stream.log_static(
        paths::FEATURES_CURRENT,
        &rerun::Points2D::update_fields()
            .with_radii([-3.5])
            .with_show_labels(true)
            .with_draw_order(3.0),
    )?;
    stream.log_static(
        paths::FEATURES_ERROR,
        &rerun::LineStrips2D::update_fields()
            .with_radii([-1.0])
            .with_show_labels(false)
            .with_draw_order(2.0),
    )?;
    Ok(())
}

/// Series names (and the Lyapunov label that says what V(t) proves in this mode).
fn log_series_styles(stream: &RecordingStream, info: &RunInfo<'_>) -> Result<(), RecordError> {
    let names = |path: &str, names: &[&str]| -> Result<(), RecordError> {
        stream.log_static(
            path,
            &rerun::SeriesLines::new().with_names(names.iter().copied()),
        )?;
        Ok(())
    };
    names(paths::ERROR_E_V, &["e_v x", "e_v y", "e_v z (-ln alpha_1)"])?;
    names(paths::ERROR_E_V_NORM, &["||e_v||"])?;
    names(
        paths::ERROR_E_W,
        &["e_w x (rad)", "e_w y (rad)", "e_w z (rad)"],
    )?;
    names(paths::ERROR_E_W_NORM, &["||e_w|| (rad)"])?;
    names(paths::ERROR_TRANSLATION, &["true translation error (m)"])?;
    names(paths::ERROR_ROTATION, &["true rotation error (deg)"])?;
    let (v_name, z_name) = match info.config.mode {
        Mode::Kinematic => (
            "V(t): theorem check (ideal kinematic mode), must stay under the envelope",
            "||z(t)||: theorem check (ideal kinematic mode)",
        ),
        Mode::Dynamic | Mode::Torque => (
            "V(t): indicator only (dynamic mode: arm dynamics are outside Theorem 1)",
            "||z(t)||: indicator only (dynamic mode)",
        ),
    };
    names(paths::LYAPUNOV_V, &[v_name, "V(0) exp(-lambda_0 t)"])?;
    names(
        paths::LYAPUNOV_Z,
        &[
            z_name,
            "sqrt(lambda_4/lambda_3) ||z(0)|| exp(-lambda_0 t / 2)",
        ],
    )?;
    for &j in info.chain_joints {
        let joint = &info.robot.joints[j].name;
        names(
            &paths::joint_series(paths::JOINTS_Q, joint),
            &[
                format!("{joint} measured").as_str(),
                format!("{joint} servo reference").as_str(),
            ],
        )?;
        names(
            &paths::joint_series(paths::JOINTS_LIMIT_MARGIN, joint),
            &[joint.as_str()],
        )?;
        if info.config.mode == Mode::Torque {
            names(
                &paths::joint_series(paths::JOINTS_TORQUE_RATIO, joint),
                &[format!("{joint} torque / effort").as_str()],
            )?;
        }
        names(
            &paths::joint_series(paths::JOINTS_QDOT, joint),
            &[
                format!("{joint} commanded").as_str(),
                format!("{joint} measured").as_str(),
            ],
        )?;
    }
    names(
        paths::IK_MANIPULABILITY,
        &["manipulability sqrt(det(J J^T))"],
    )?;
    names(paths::IK_SCALE, &["IK scale (1 = unscaled)"])?;
    names(paths::IK_SIGMA_MIN, &["sigma_min(J)"])?;
    names(paths::IK_DAMPING, &["DLS damping"])?;
    Ok(())
}
