//! Random planar scenes with ground truth, for tests, benchmarks and the
//! accuracy table (and for other crates' ground-truth tests).
//!
//! The distribution of [`random_scene`] (the test distribution):
//! - camera 640 x 480, `fx = fy = 800`, principal point `(320, 240)` (half a pixel
//!   right of and below the image centre `(319.5, 239.5)` of the pixel-centre convention);
//! - plane normal tilted from the desired optical axis by up to 70 deg (uniform
//!   tilt, uniform azimuth); the target centre seen at a random pixel of the
//!   central half of the image at a depth of 0.3-2 m;
//! - points drawn uniformly in a square window of the desired image (half-size
//!   60-240 px) around that pixel, back-projected onto the plane;
//! - relative rotation about a uniformly random axis by an angle uniform in
//!   `[0, 90 deg]`; the current camera looks at the target centre through a
//!   random pixel of the central half of its image, from a depth of 0.3-2 m, so
//!   the camera centre moves by up to about 3.5 m;
//! - rejected and redrawn unless: both cameras on the front side of the plane,
//!   viewing angle (optical axis to normal) under 70 deg in both, every point's
//!   depth in 0.3-2 m in both, every point inside both images (10 px margin),
//!   and for 4-point layouts every triangle at least 4000 px^2 in both images.

use nalgebra::{Matrix3, Rotation3, Unit, Vector2, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;
pub use servo_geometry::sampling::random_unit;
use servo_geometry::vector_angle;

use crate::{Intrinsics, PlanarMotion};

/// Parameters of [`random_scene`]; `Default` is the distribution with 4 points.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneConfig {
    /// Number of points on the plane.
    pub points: usize,
    /// Image width (px), for both cameras.
    pub width: f64,
    /// Image height (px), for both cameras.
    pub height: f64,
    /// Focal length `fx = fy` (px); the principal point is `(width / 2, height / 2)`.
    pub focal: f64,
    /// Minimum triangle area in px^2 in both images, enforced for 4-point layouts.
    pub min_triangle_area_px2: f64,
    /// Maximum angle between an optical axis and the plane normal (rad).
    pub max_view_angle: f64,
    /// Allowed point depths (m) in both cameras.
    pub depth_range: (f64, f64),
    /// Maximum relative rotation angle (rad).
    pub max_rotation: f64,
    /// Points stay this far inside the image border (px).
    pub margin_px: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            points: 4,
            width: 640.0,
            height: 480.0,
            focal: 800.0,
            min_triangle_area_px2: 4000.0,
            max_view_angle: 70f64.to_radians(),
            depth_range: (0.3, 2.0),
            max_rotation: 90f64.to_radians(),
            margin_px: 10.0,
        }
    }
}

impl SceneConfig {
    /// The default distribution with `points` points.
    pub fn with_points(points: usize) -> Self {
        Self {
            points,
            ..Self::default()
        }
    }

    /// The intrinsics of both cameras: `fx = fy = focal`, principal point
    /// `(width / 2, height / 2)`, no skew.
    ///
    /// Panics if `focal` is not finite and `> 0` or the image size is not finite.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::new(
            self.focal,
            self.focal,
            self.width / 2.0,
            self.height / 2.0,
            0.0,
        )
        .expect("a positive focal length and a finite image size")
    }
}

/// A planar scene seen from the desired frame F* and the current frame F.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The intrinsics of both cameras ([`SceneConfig::intrinsics`]).
    pub intrinsics: Intrinsics,
    /// `R`: F* coordinates to F coordinates.
    pub rotation: Rotation3<f64>,
    /// `x_f`: the origin of F* in F, in m (`m_bar = R m_bar* + x_f`, eq. 14: `x_f = x_h d*`).
    pub x_f: Vector3<f64>,
    /// `n*` in F*, `n*^T m_i* > 0`.
    pub normal: Unit<Vector3<f64>>,
    /// `d*`: distance from the origin of F* to the plane (m).
    pub distance: f64,
    /// The points in F* (`m_bar_i*`, eq. 2), in m.
    pub points: Vec<Vector3<f64>>,
    /// Noise-free pixels `p_i*` of the points in the desired image (eq. 7).
    pub desired_px: Vec<Vector2<f64>>,
    /// Noise-free pixels `p_i` of the points in the current image (eq. 5).
    pub current_px: Vec<Vector2<f64>>,
}

impl Scene {
    /// The scene's normal `n*` tilted by `degrees` about `n* x X` (a wrong
    /// belief of it, for tests of the normal's estimation).
    pub fn tilted_normal(&self, degrees: f64) -> Unit<Vector3<f64>> {
        let axis = Unit::new_normalize(self.normal.cross(&Vector3::x()));
        Unit::new_normalize(
            Rotation3::from_axis_angle(&axis, degrees.to_radians()) * self.normal.into_inner(),
        )
    }

    /// `x_h = x_f / d*`.
    pub fn x_h(&self) -> Vector3<f64> {
        self.x_f / self.distance
    }

    /// The true motion.
    pub fn motion(&self) -> PlanarMotion {
        PlanarMotion {
            rotation: self.rotation,
            x_h: self.x_h(),
            normal: self.normal,
        }
    }

    /// The points in F (`m_bar_i = R m_bar_i* + x_f`).
    pub fn current_points(&self) -> Vec<Vector3<f64>> {
        self.points
            .iter()
            .map(|p| self.rotation * p + self.x_f)
            .collect()
    }

    /// `alpha_i = z_i* / z_i` (eq. 10).
    pub fn alpha(&self) -> Vec<f64> {
        self.points
            .iter()
            .zip(self.current_points())
            .map(|(p, q)| p.z / q.z)
            .collect()
    }

    /// Noise-free normalized points `m_i*` of the desired view (eq. 4), third component 1.
    pub fn desired_normalized(&self) -> Vec<Vector3<f64>> {
        self.points.iter().map(|p| p / p.z).collect()
    }
    /// Noise-free normalized points `m_i` of the current view (eq. 3), third component 1.
    pub fn current_normalized(&self) -> Vec<Vector3<f64>> {
        self.current_points().iter().map(|p| p / p.z).collect()
    }

    /// The same target and desired view, with the current camera moved to `(rotation, x_f)`.
    pub fn moved_to(&self, rotation: Rotation3<f64>, x_f: Vector3<f64>) -> Scene {
        let current_px = self
            .points
            .iter()
            .map(|p| self.intrinsics.normalized_to_pixel(&(rotation * p + x_f)))
            .collect();
        Scene {
            rotation,
            x_f,
            current_px,
            ..self.clone()
        }
    }

    /// The current camera centre in F* (`-R^T x_f`).
    pub fn current_centre(&self) -> Vector3<f64> {
        -(self.rotation.inverse() * self.x_f)
    }
}

/// `A^-1 p` for each pixel.
pub fn normalize(intrinsics: &Intrinsics, pixels: &[Vector2<f64>]) -> Vec<Vector3<f64>> {
    pixels
        .iter()
        .map(|p| intrinsics.pixel_to_normalized(p))
        .collect()
}

/// Independent Gaussian noise of standard deviation `sigma_px` on each coordinate.
pub fn add_noise(rng: &mut impl Rng, pixels: &[Vector2<f64>], sigma_px: f64) -> Vec<Vector2<f64>> {
    pixels
        .iter()
        .map(|p| {
            let (du, dv): (f64, f64) = (rng.sample(StandardNormal), rng.sample(StandardNormal));
            p + Vector2::new(du, dv) * sigma_px
        })
        .collect()
}

/// A random scene from `config` (see the module documentation), by rejection.
pub fn random_scene(rng: &mut impl Rng, config: &SceneConfig) -> Scene {
    let intrinsics = config.intrinsics();
    let a_inv = intrinsics.inverse_matrix();
    let (w, h) = (config.width, config.height);
    let (z_min, z_max) = config.depth_range;
    let ray = |p: Vector2<f64>| a_inv * Vector3::new(p.x, p.y, 1.0);
    loop {
        let tilt = rng.random_range(0.0..config.max_view_angle);
        let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
        let normal = Vector3::new(
            tilt.sin() * azimuth.cos(),
            tilt.sin() * azimuth.sin(),
            tilt.cos(),
        );
        let centre_px = Vector2::new(
            rng.random_range(0.25 * w..0.75 * w),
            rng.random_range(0.25 * h..0.75 * h),
        );
        let centre = ray(centre_px) * rng.random_range(z_min..z_max);
        let distance = normal.dot(&centre);
        let half = rng.random_range(60.0..240.0);
        let desired_px: Vec<Vector2<f64>> = (0..config.points)
            .map(|_| {
                centre_px
                    + Vector2::new(rng.random_range(-half..half), rng.random_range(-half..half))
            })
            .collect();
        let points: Vec<Vector3<f64>> = desired_px
            .iter()
            .map(|p| {
                let m = ray(*p);
                m * (distance / normal.dot(&m))
            })
            .collect();

        let angle = rng.random_range(0.0..config.max_rotation);
        let rotation = Rotation3::new(random_unit(rng) * angle);
        let look_px = Vector2::new(
            rng.random_range(0.25 * w..0.75 * w),
            rng.random_range(0.25 * h..0.75 * h),
        );
        let camera_centre =
            centre - rotation.inverse() * ray(look_px) * rng.random_range(z_min..z_max);
        let x_f = -(rotation * camera_centre);
        let scene = Scene {
            intrinsics,
            rotation,
            x_f,
            normal: Unit::new_normalize(normal),
            distance,
            points,
            desired_px,
            current_px: Vec::new(),
        };
        let scene = scene.moved_to(rotation, x_f);
        if acceptable(&scene, config) {
            return scene;
        }
    }
}

fn acceptable(scene: &Scene, config: &SceneConfig) -> bool {
    let (z_min, z_max) = config.depth_range;
    let optical_axis_current = scene.rotation.inverse() * Vector3::z();
    let same_side = scene.normal.dot(&scene.current_centre()) < scene.distance;
    let angles = vector_angle(&Vector3::z(), &scene.normal) < config.max_view_angle
        && vector_angle(&optical_axis_current, &scene.normal) < config.max_view_angle;
    let depths = scene
        .points
        .iter()
        .zip(scene.current_points())
        .all(|(p, q)| (z_min..=z_max).contains(&p.z) && (z_min..=z_max).contains(&q.z));
    let m = config.margin_px;
    let inside = |p: &Vector2<f64>| {
        p.x >= m && p.x <= config.width - 1.0 - m && p.y >= m && p.y <= config.height - 1.0 - m
    };
    let visible = scene.desired_px.iter().all(inside) && scene.current_px.iter().all(inside);
    let triangles = config.points != 4
        || [&scene.desired_px, &scene.current_px]
            .iter()
            .all(|pts| smallest_triangle_px2(pts) >= config.min_triangle_area_px2);
    same_side && angles && depths && visible && triangles
}

/// The smallest triangle area (px^2) among the four triangles of four points.
pub fn smallest_triangle_px2(points: &[Vector2<f64>]) -> f64 {
    [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]
        .iter()
        .map(|t| {
            let (u, v) = (points[t[1]] - points[t[0]], points[t[2]] - points[t[0]]);
            0.5 * (u.x * v.y - u.y * v.x).abs()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The Euclidean homography `R + x_h n*^T` of the true motion (already normalized).
pub fn true_homography(scene: &Scene) -> Matrix3<f64> {
    scene.motion().homography()
}
