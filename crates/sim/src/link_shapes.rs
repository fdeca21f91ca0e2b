//! The arm's collision shapes at their poses, as a query-only structure: the
//! camera's occlusion rays, a renderer's rays, and the plate-contact check.
//!
//! The arm's bodies can touch nothing but the plate (self-contacts are off),
//! so they carry no Rapier colliders: a Rapier collider costs its broad and
//! narrow phase every physics step (DESIGN.md, "Rapier 0.36 notes"), where
//! these queries run once per camera frame. A link that reaches the plate ends
//! the run as a `collision` fault instead of pushing against it.

use nalgebra::{Isometry3, Vector3};
use parry3d_f64::math::Pose;
use parry3d_f64::query::{intersection_test, Ray};
use parry3d_f64::shape::SharedShape;

use crate::convert;

/// One body's shapes (a compound of its links' URDF collision shapes) at its pose.
#[derive(Clone)]
pub struct BodyShape {
    /// The robot links the body carries (robot link indices), the first the body's own.
    pub links: Vec<usize>,
    shape: SharedShape,
    pose: Pose,
    /// The body that carries the camera: it never occludes its own view.
    carries_camera: bool,
}

/// Where a ray first meets a link shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Distance along the (unit) ray direction, m.
    pub distance_m: f64,
    /// Index of the body hit in [`LinkShapes::bodies`].
    pub body: usize,
}

/// The arm's shapes at one instant, and the plate's.
#[derive(Clone)]
pub struct LinkShapes {
    bodies: Vec<BodyShape>,
    plate: SharedShape,
    plate_pose: Pose,
}

impl LinkShapes {
    /// Shapes of `bodies` (`(robot links, compound shape, pose, carries the
    /// camera)`), and the plate's cuboid at its pose.
    pub(crate) fn new(
        bodies: Vec<(Vec<usize>, SharedShape, Pose, bool)>,
        plate: SharedShape,
        plate_pose: Pose,
    ) -> Self {
        Self {
            bodies: bodies
                .into_iter()
                .map(|(links, shape, pose, carries_camera)| BodyShape {
                    links,
                    shape,
                    pose,
                    carries_camera,
                })
                .collect(),
            plate,
            plate_pose,
        }
    }

    /// The bodies, base first.
    pub fn bodies(&self) -> &[BodyShape] {
        &self.bodies
    }

    /// Moves body `index` to `pose` (world frame).
    pub(crate) fn set_pose(&mut self, index: usize, pose: Pose) {
        self.bodies[index].pose = pose;
    }

    /// The first link shape along the ray from `origin` in the unit direction
    /// `direction`, within `max_distance_m`; the camera's own body included
    /// only when `with_camera_body`.
    pub fn cast_ray(
        &self,
        origin: &Vector3<f64>,
        direction: &Vector3<f64>,
        max_distance_m: f64,
        with_camera_body: bool,
    ) -> Option<RayHit> {
        let ray = Ray::new(convert::vector(origin), convert::vector(direction));
        let mut best: Option<RayHit> = None;
        for (index, body) in self.bodies.iter().enumerate() {
            if body.carries_camera && !with_camera_body {
                continue;
            }
            let limit = best.map_or(max_distance_m, |b| b.distance_m);
            if let Some(distance_m) = body.shape.cast_ray(&body.pose, &ray, limit, true) {
                best = Some(RayHit {
                    distance_m,
                    body: index,
                });
            }
        }
        best
    }

    /// Is the segment from `from` to `to` blocked by a link shape other than
    /// the camera's own body? (The plate is not an obstacle: features lie on it.)
    pub fn segment_blocked(&self, from: &Vector3<f64>, to: &Vector3<f64>) -> bool {
        let direction = to - from;
        let length = direction.norm();
        if length <= 0.0 {
            return false;
        }
        // Stop just short of the end point: a feature lies on the plate surface.
        self.cast_ray(from, &(direction / length), length - 1e-6, false)
            .is_some()
    }

    /// The first body (index in [`LinkShapes::bodies`]) whose shapes intersect
    /// the plate, if any: one parry intersection test per body.
    pub fn plate_contact(&self) -> Option<usize> {
        self.bodies.iter().position(|body| {
            intersection_test(&body.pose, &*body.shape, &self.plate_pose, &*self.plate)
                .is_ok_and(|hit| hit.intersecting)
        })
    }

    /// The pose of body `index` in the world.
    pub fn pose(&self, index: usize) -> Isometry3<f64> {
        convert::na_pose(&self.bodies[index].pose)
    }
}
