//! The ideal kinematic loop: a flange that moves exactly as commanded, a camera
//! rigidly attached to it by the mount `(R_off, t_off)`, features projected
//! analytically, vision run on every frame through the sandbox's own path from
//! pixels to a measurement ([`crate::perception::Perceiver`]), an optional
//! field-of-view check.
//!
//! It checks the theory in isolation from an arm (no dynamics, no IK) and feeds
//! this crate's tests, benches and tables. The sandbox's kinematic mode
//! (`servo-sim`) moves the same ideal flange (the shared piece is
//! `servo_geometry::integrate_world_twist`) but inside the simulator's own
//! loop, so that its camera imperfections, faults and observers are the ones
//! of the dynamic mode. Two timings:
//! - [`Timing::ZeroOrderHold`]: a camera of period `T`; the twist computed from a
//!   frame is held for `T` and the flange pose advanced exactly on SE(3)
//!   (`servo_geometry::integrate_world_twist` is the exact solution for a
//!   constant base-frame twist), one step per frame.
//! - [`Timing::Continuous`]: the continuous-time closed loop of the proof, by the
//!   classical 4th-order Runge-Kutta method on `(p, q)` (flange position and
//!   orientation quaternion, `p' = v_e`, `q' = (0, w_e) q / 2`, the quaternion
//!   normalized after each step); the controller is evaluated at the four stages, so
//!   it must be a function of the measurement (every law in this crate is).
//!   A zero-order hold at a small step is only first-order accurate; the
//!   envelope check needs the continuous solution to 1e-6 relative on `V`.

use nalgebra::{
    Isometry3, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector2, Vector3,
};
use servo_geometry::integrate_world_twist;
use servo_vision::{HomographyTracker, Intrinsics, PlanarMotion};

use crate::evaluator::Truth;
use crate::measurement::{EndEffectorTwist, FeatureObservation, Measurement, ReferenceFeature};
use crate::perception::{Perceiver, PerceptionError};
use crate::{ControlError, Controller};

/// One point of the planar target, in the world (base) frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetPoint {
    /// Feature ID.
    pub id: u32,
    /// Position in the world, m.
    pub position: Point3<f64>,
}

/// The static description of one ideal-loop run.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The planar target (at least 4 coplanar points).
    pub points: Vec<TargetPoint>,
    /// World pose of the desired camera frame F*.
    pub desired_camera: Isometry3<f64>,
    /// Camera pose in the flange frame: `R_off` (rotation) and `t_off` (translation).
    pub mount: Isometry3<f64>,
    /// World pose of the flange at `t = 0`.
    pub start_flange: Isometry3<f64>,
    /// The camera intrinsics `A`.
    pub intrinsics: Intrinsics,
    /// Image size `(width, height)` in pixels: when set, a feature outside
    /// `[-0.5, W - 0.5] x [-0.5, H - 0.5]` ends the run ([`LoopError::FeatureLeftImage`]).
    pub image_size_px: Option<(f64, f64)>,
    /// The feature whose errors the ground truth reports (should match the law's).
    pub truth_reference: ReferenceFeature,
}

/// How time advances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Timing {
    /// A camera of this period; the twist is held between frames.
    ZeroOrderHold {
        /// Camera period `T`, s.
        camera_period_s: f64,
    },
    /// The continuous-time loop, integrated by RK4 with this fixed step.
    Continuous {
        /// Integration step, s.
        step_s: f64,
    },
}

impl Timing {
    /// The step length, s.
    pub fn step_s(&self) -> f64 {
        match *self {
            Timing::ZeroOrderHold { camera_period_s } => camera_period_s,
            Timing::Continuous { step_s } => step_s,
        }
    }
}

/// Where `R`, `x_h`, `n*` and the `alpha_i` of a frame come from.
#[derive(Debug, Clone)]
pub enum Perception {
    /// Computed exactly from the ground truth (isolates the law from vision).
    Exact,
    /// The projected pixels through a [`Perceiver`] with this tracker, the scene's
    /// intrinsics and the desired image: the sandbox's path from pixels to a measurement.
    Vision(Box<HomographyTracker>),
}

/// The loop's own form of [`Perception`].
#[derive(Debug)]
enum Eye {
    Exact,
    Vision(Box<Perceiver>),
}

/// What can end an ideal-loop run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopError {
    /// The scene is unusable.
    #[error("scene: {0}")]
    Scene(String),
    /// A feature left the image (field of view enforced).
    #[error("feature {id} left the image at t = {time_s} s (pixel {u:.1}, {v:.1})")]
    FeatureLeftImage {
        /// Feature ID.
        id: u32,
        /// Time, s.
        time_s: f64,
        /// Pixel column.
        u: f64,
        /// Pixel row.
        v: f64,
    },
    /// A feature is on or behind the camera plane.
    #[error("feature {id} is behind the camera at t = {time_s} s (depth {depth} m)")]
    BehindCamera {
        /// Feature ID.
        id: u32,
        /// Time, s.
        time_s: f64,
        /// Depth, m.
        depth: f64,
    },
    /// The law refused the measurement.
    #[error("controller at t = {time_s} s: {source}")]
    Control {
        /// Time, s.
        time_s: f64,
        /// The law's error.
        source: ControlError,
    },
    /// Perception (the tracker) failed on a frame.
    #[error("perception at t = {time_s} s: {source}")]
    Perception {
        /// Time, s.
        time_s: f64,
        /// The perception error.
        source: PerceptionError,
    },
    /// The law returned a non-finite twist.
    #[error("controller returned a non-finite twist at t = {time_s} s")]
    NonFiniteTwist {
        /// Time, s.
        time_s: f64,
    },
}

/// The state of one step, at the start of the step.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Time at the start of the step, s.
    pub time_s: f64,
    /// Flange pose in the world at `time_s`.
    pub flange: Isometry3<f64>,
    /// Camera pose in the world at `time_s`.
    pub camera: Isometry3<f64>,
    /// What the controller saw at `time_s`.
    pub measurement: Measurement,
    /// The twist commanded from that measurement (the first RK4 stage in continuous timing).
    pub twist: EndEffectorTwist,
    /// Ground truth at `time_s`.
    pub truth: Truth,
}

/// The plane of the target in the world: `normal . x = offset`.
#[derive(Debug, Clone, Copy)]
struct Plane {
    normal: Vector3<f64>,
    offset: f64,
}

/// The ideal loop with a controller `C`.
#[derive(Debug)]
pub struct IdealLoop<C> {
    scene: Scene,
    plane: Plane,
    desired: Vec<(Vector2<f64>, Vector2<f64>)>,
    reference_index: usize,
    timing: Timing,
    eye: Eye,
    controller: C,
    flange: Isometry3<f64>,
    time_s: f64,
}

impl<C: Controller> IdealLoop<C> {
    /// Checks the scene (coplanar target, all points in front of the desired camera
    /// and inside its image when a size is set, a positive step) and the controller
    /// (its `validate`), and places the flange at its start pose.
    pub fn new(
        scene: Scene,
        timing: Timing,
        perception: Perception,
        controller: C,
    ) -> Result<Self, LoopError> {
        if !(timing.step_s().is_finite() && timing.step_s() > 0.0) {
            return Err(LoopError::Scene(format!(
                "step {} s must be finite and positive",
                timing.step_s()
            )));
        }
        controller.validate().map_err(|source| LoopError::Control {
            time_s: 0.0,
            source,
        })?;
        let plane = fit_plane(&scene.points)?;
        let mut desired = Vec::with_capacity(scene.points.len());
        for point in &scene.points {
            let local = scene
                .desired_camera
                .inverse_transform_point(&point.position);
            let pixel = project(&scene, point.id, &local.coords, 0.0)?;
            desired.push((pixel, Vector2::new(local.x / local.z, local.y / local.z)));
        }
        let eye = match perception {
            Perception::Exact => Eye::Exact,
            Perception::Vision(tracker) => {
                let taught: Vec<(u32, Vector2<f64>)> = scene
                    .points
                    .iter()
                    .zip(&desired)
                    .map(|(p, (pixel, _))| (p.id, *pixel))
                    .collect();
                let perceiver =
                    Perceiver::new(scene.intrinsics, &taught, scene.truth_reference, *tracker)
                        .map_err(|e| LoopError::Scene(e.to_string()))?;
                Eye::Vision(Box::new(perceiver))
            }
        };
        let reference_id = scene
            .truth_reference
            .resolve(
                scene
                    .points
                    .iter()
                    .zip(&desired)
                    .map(|(p, (_, m))| (p.id, m)),
            )
            .ok_or_else(|| {
                LoopError::Scene("the truth reference feature is not in the target".into())
            })?;
        let reference_index = scene
            .points
            .iter()
            .position(|p| p.id == reference_id)
            .expect("resolved from these points");
        Ok(Self {
            flange: scene.start_flange,
            scene,
            plane,
            desired,
            reference_index,
            timing,
            eye,
            controller,
            time_s: 0.0,
        })
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The controller.
    pub fn controller(&self) -> &C {
        &self.controller
    }

    /// The perception in its current state (e.g. to reuse an established vision
    /// tracker in another loop).
    pub fn perception(&self) -> Perception {
        match &self.eye {
            Eye::Exact => Perception::Exact,
            Eye::Vision(perceiver) => Perception::Vision(Box::new(perceiver.tracker().clone())),
        }
    }

    /// Current time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Current flange pose.
    pub fn flange(&self) -> &Isometry3<f64> {
        &self.flange
    }

    /// Current camera pose (`flange * mount`).
    pub fn camera(&self) -> Isometry3<f64> {
        self.flange * self.scene.mount
    }

    /// The desired image: `(pixel, normalized)` per target point, in target order.
    pub fn desired_image(&self) -> &[(Vector2<f64>, Vector2<f64>)] {
        &self.desired
    }

    /// Ground truth at the current pose.
    pub fn truth(&self) -> Truth {
        self.truth_at(&self.flange)
    }

    fn truth_at(&self, flange: &Isometry3<f64>) -> Truth {
        Truth::from_poses(
            &(flange * self.scene.mount),
            &self.scene.desired_camera,
            &self.scene.points[self.reference_index].position,
            &self.scene.mount,
        )
    }

    /// The measurement the controller would receive at the current pose and time
    /// (runs the vision tracker, which advances its state).
    pub fn measure(&mut self) -> Result<Measurement, LoopError> {
        let flange = self.flange;
        self.measure_at(&flange, self.time_s)
    }

    fn measure_at(
        &mut self,
        flange: &Isometry3<f64>,
        time_s: f64,
    ) -> Result<Measurement, LoopError> {
        let camera = flange * self.scene.mount;
        let flange_rotation = flange.rotation.to_rotation_matrix();
        let camera_period_s = self.timing.step_s();
        let local = |point: &TargetPoint| camera.inverse_transform_point(&point.position).coords;
        if let Eye::Vision(perceiver) = &mut self.eye {
            let pixels = self
                .scene
                .points
                .iter()
                .map(|point| project(&self.scene, point.id, &local(point), time_s).map(Some))
                .collect::<Result<Vec<_>, _>>()?;
            // The ideal camera has no latency: capture time is the current time.
            return perceiver
                .perceive(&pixels, &flange_rotation, time_s, camera_period_s)
                .map(|perceived| perceived.measurement)
                .map_err(|source| LoopError::Perception { time_s, source });
        }
        let mut current = Vec::with_capacity(self.scene.points.len());
        let mut local_points = Vec::with_capacity(self.scene.points.len());
        for point in &self.scene.points {
            let local = local(point);
            let pixel = project(&self.scene, point.id, &local, time_s)?;
            current.push((pixel, Vector2::new(local.x / local.z, local.y / local.z)));
            local_points.push(local);
        }
        let (motion, alpha) = self.exact_motion(&camera, &local_points);
        let features = self
            .scene
            .points
            .iter()
            .zip(current.iter().zip(&self.desired))
            .zip(alpha)
            .map(|((point, (now, goal)), alpha)| FeatureObservation {
                id: point.id,
                pixel: now.0,
                desired_pixel: goal.0,
                normalized: now.1,
                desired_normalized: goal.1,
                alpha,
            })
            .collect();
        Ok(Measurement {
            features,
            motion,
            flange_rotation,
            time_s,
            camera_period_s,
        })
    }

    /// `(R, x_h, n*)` and `alpha_i` from the true poses.
    fn exact_motion(
        &self,
        camera: &Isometry3<f64>,
        local_points: &[Vector3<f64>],
    ) -> (PlanarMotion, Vec<f64>) {
        let desired = &self.scene.desired_camera;
        let relative = camera.inverse() * desired;
        // n* in F*, towards the plane: n*^T m_bar* = d* > 0 for points on the plane.
        let mut normal = desired.rotation.inverse() * self.plane.normal;
        let mut d_star = self.plane.offset - self.plane.normal.dot(&desired.translation.vector);
        if d_star < 0.0 {
            normal = -normal;
            d_star = -d_star;
        }
        let alpha = self
            .scene
            .points
            .iter()
            .zip(local_points)
            .map(|(p, local)| desired.inverse_transform_point(&p.position).z / local.z)
            .collect();
        (
            PlanarMotion {
                rotation: relative.rotation.to_rotation_matrix(),
                x_h: relative.translation.vector / d_star,
                normal: Unit::new_normalize(normal),
            },
            alpha,
        )
    }

    fn command(
        &mut self,
        flange: &Isometry3<f64>,
        time_s: f64,
    ) -> Result<(Measurement, EndEffectorTwist), LoopError> {
        let measurement = self.measure_at(flange, time_s)?;
        let twist = self
            .controller
            .compute(&measurement)
            .map_err(|source| LoopError::Control { time_s, source })?;
        if !twist.is_finite() {
            return Err(LoopError::NonFiniteTwist { time_s });
        }
        Ok((measurement, twist))
    }

    /// One step: measure, command, advance the flange by one step.
    /// Returns the state at the start of the step.
    pub fn step(&mut self) -> Result<Snapshot, LoopError> {
        let (t, x0) = (self.time_s, self.flange);
        let truth = self.truth_at(&x0);
        let (measurement, twist) = self.command(&x0, t)?;
        let next = match self.timing {
            Timing::ZeroOrderHold { camera_period_s } => {
                integrate_world_twist(&x0, &twist.linear, &twist.angular, camera_period_s)
            }
            Timing::Continuous { step_s: h } => {
                // Classical RK4 on (p, q); stage quaternions stay unnormalized in the
                // linear combinations (the ODE q' = (0, w(q/|q|)) q / 2 on R^4 keeps |q|
                // = 1 exactly), the poses handed to the measurement use them normalized.
                let p0 = x0.translation.vector;
                let q0 = x0.rotation.into_inner();
                let k1 = twist;
                let r1 = quaternion_rate(&k1.angular, &q0);
                let y2 = q0 + r1 * (0.5 * h);
                let k2 = self
                    .command(&pose(p0 + k1.linear * (0.5 * h), y2), t + 0.5 * h)?
                    .1;
                let r2 = quaternion_rate(&k2.angular, &y2);
                let y3 = q0 + r2 * (0.5 * h);
                let k3 = self
                    .command(&pose(p0 + k2.linear * (0.5 * h), y3), t + 0.5 * h)?
                    .1;
                let r3 = quaternion_rate(&k3.angular, &y3);
                let y4 = q0 + r3 * h;
                let k4 = self.command(&pose(p0 + k3.linear * h, y4), t + h)?.1;
                let r4 = quaternion_rate(&k4.angular, &y4);
                let v = (k1.linear + 2.0 * k2.linear + 2.0 * k3.linear + k4.linear) / 6.0;
                let dq = (r1 + r2 * 2.0 + r3 * 2.0 + r4) / 6.0;
                pose(p0 + v * h, q0 + dq * h)
            }
        };
        self.flange = next;
        self.time_s = t + self.timing.step_s();
        Ok(Snapshot {
            time_s: t,
            flange: x0,
            camera: x0 * self.scene.mount,
            measurement,
            twist,
            truth,
        })
    }
}

/// `q' = (0, w) q / 2` for a base-frame angular velocity `w`.
fn quaternion_rate(w: &Vector3<f64>, q: &Quaternion<f64>) -> Quaternion<f64> {
    Quaternion::from_imag(*w) * *q * 0.5
}

/// A pose from a position and a (not necessarily unit) quaternion.
fn pose(p: Vector3<f64>, q: Quaternion<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(p), UnitQuaternion::new_normalize(q))
}

fn project(
    scene: &Scene,
    id: u32,
    local: &Vector3<f64>,
    time_s: f64,
) -> Result<Vector2<f64>, LoopError> {
    let pixel = scene
        .intrinsics
        .project(local)
        .map_err(|_| LoopError::BehindCamera {
            id,
            time_s,
            depth: local.z,
        })?;
    if let Some((w, h)) = scene.image_size_px {
        if !(pixel.x >= -0.5 && pixel.x <= w - 0.5 && pixel.y >= -0.5 && pixel.y <= h - 0.5) {
            return Err(LoopError::FeatureLeftImage {
                id,
                time_s,
                u: pixel.x,
                v: pixel.y,
            });
        }
    }
    Ok(pixel)
}

/// The target plane through the points; refuses fewer than 4 points, duplicate IDs,
/// collinear or non-coplanar targets (relative tolerance 1e-9 of the target's extent).
fn fit_plane(points: &[TargetPoint]) -> Result<Plane, LoopError> {
    if points.len() < 4 {
        return Err(LoopError::Scene(format!(
            "the target has {} points; the homography needs at least 4",
            points.len()
        )));
    }
    for (k, p) in points.iter().enumerate() {
        if points[..k].iter().any(|q| q.id == p.id) {
            return Err(LoopError::Scene(format!(
                "target point id {} appears twice",
                p.id
            )));
        }
        if !p.position.iter().all(|x| x.is_finite()) {
            return Err(LoopError::Scene(format!(
                "target point {} is not finite",
                p.id
            )));
        }
    }
    let n = points.len() as f64;
    let centroid = points
        .iter()
        .map(|p| p.position.coords)
        .sum::<Vector3<f64>>()
        / n;
    let mut scatter = nalgebra::Matrix3::zeros();
    for p in points {
        let d = p.position.coords - centroid;
        scatter += d * d.transpose();
    }
    let eig = scatter.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (smallest, middle, largest) = (
        eig.eigenvalues[order[0]],
        eig.eigenvalues[order[1]],
        eig.eigenvalues[order[2]],
    );
    if !(middle > 1e-12 * largest && largest > 0.0) {
        return Err(LoopError::Scene(
            "the target points are collinear or coincide".into(),
        ));
    }
    if smallest.max(0.0).sqrt() > 1e-9 * largest.sqrt() {
        return Err(LoopError::Scene(format!(
            "the target points are not coplanar (RMS distance to their plane {:.3e} m)",
            (smallest.max(0.0) / n).sqrt()
        )));
    }
    let normal = eig.eigenvectors.column(order[0]).normalize();
    Ok(Plane {
        normal,
        offset: normal.dot(&centroid),
    })
}
