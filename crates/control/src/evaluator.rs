//! The ground-truth evaluator: `V(t)` of (53), `lambda_0`, `lambda_3`, `lambda_4`,
//! the exponential envelopes, true pose errors and the law's assumptions.
//!
//! [`Truth`] is deliberately a separate type from
//! [`crate::measurement::Measurement`]: the [`crate::Controller`] trait never
//! receives it, so no law can read the true mount, depths or poses.

use nalgebra::{Isometry3, Point3, Rotation3, Vector2, Vector3};
use servo_geometry::rotation_angle;

use crate::error_system::{rotation_error, translation_error};
use crate::robust::{decay_coefficients, lambda_3, lambda_4, RobustBounds, RobustGains};

/// Ground truth at one instant, as the simulator knows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// The true `R`: maps F* coordinates to F coordinates.
    pub rotation: Rotation3<f64>,
    /// The true `x_f`: the origin of F* in F, m.
    pub x_f: Vector3<f64>,
    /// The reference feature `O_1` in F, `m_bar_1`, m.
    pub reference_point: Vector3<f64>,
    /// The reference feature in F*, `m_bar_1*`, m (so `z_1* = m_bar_1*.z`).
    pub reference_point_desired: Vector3<f64>,
    /// The true mount rotation `R_off` (camera orientation in the flange frame).
    pub r_off: Rotation3<f64>,
    /// The true camera offset `t_off` (camera origin in the flange frame), m.
    pub t_off: Vector3<f64>,
}

impl Truth {
    /// Truth from the world poses of the current and desired camera, the reference
    /// point in the world, and the mount (camera pose in the flange frame).
    pub fn from_poses(
        camera: &Isometry3<f64>,
        desired_camera: &Isometry3<f64>,
        reference_world: &Point3<f64>,
        mount: &Isometry3<f64>,
    ) -> Self {
        let relative = camera.inverse() * desired_camera; // F* expressed in F
        Self {
            rotation: relative.rotation.to_rotation_matrix(),
            x_f: relative.translation.vector,
            reference_point: (camera.inverse() * reference_world).coords,
            reference_point_desired: (desired_camera.inverse() * reference_world).coords,
            r_off: mount.rotation.to_rotation_matrix(),
            t_off: mount.translation.vector,
        }
    }

    /// `z_1*`, m.
    pub fn z1_star(&self) -> f64 {
        self.reference_point_desired.z
    }

    /// The true errors `(e_w, e_v)` of (17) and (21)-(24).
    pub fn errors(&self) -> (Vector3<f64>, Vector3<f64>) {
        let p = &self.reference_point;
        let q = &self.reference_point_desired;
        let m = Vector2::new(p.x / p.z, p.y / p.z);
        let m_star = Vector2::new(q.x / q.z, q.y / q.z);
        let alpha = q.z / p.z;
        (
            rotation_error(&self.rotation),
            translation_error(&m, &m_star, alpha),
        )
    }

    /// Eq. (53): `V = e_w^T e_w / 2 + z_1* e_v^T e_v / 2`.
    pub fn lyapunov(&self) -> f64 {
        let (e_w, e_v) = self.errors();
        0.5 * e_w.norm_squared() + 0.5 * self.z1_star() * e_v.norm_squared()
    }

    /// `V` of (53) at a pose error of `translation_m` and `rotation_rad`, to
    /// first order (`||e_v|| = translation / z_1*`, `||e_w||` the angle):
    /// `rotation^2 / 2 + translation^2 / (2 z_1*)`. A tolerance's `V`: below
    /// it a run is within the tolerance, near enough.
    pub fn lyapunov_at_error(&self, translation_m: f64, rotation_rad: f64) -> f64 {
        0.5 * rotation_rad * rotation_rad + 0.5 * translation_m * translation_m / self.z1_star()
    }

    /// `||z||` of (50).
    pub fn z_norm(&self) -> f64 {
        let (e_w, e_v) = self.errors();
        (e_w.norm_squared() + e_v.norm_squared()).sqrt()
    }

    /// Distance between the current and desired camera centres, m.
    pub fn translation_error_m(&self) -> f64 {
        self.x_f.norm()
    }

    /// Angle between the current and desired camera orientations, rad.
    pub fn rotation_error_rad(&self) -> f64 {
        rotation_angle(&self.rotation)
    }

    /// The mount angle `theta_0` of `R_off`, rad.
    pub fn mount_angle_rad(&self) -> f64 {
        rotation_angle(&self.r_off)
    }
}

/// The true constants of Theorem 1 for a robust law's gains and the true scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// True `lambda_1 = cos(theta_0)` (DESIGN.md: the eigenvalues of
    /// `(R_off + R_off^T)/2` are `cos theta_0` (twice) and 1).
    pub lambda_1: f64,
    /// Eq. (51) with the true `z_1*`.
    pub lambda_3: f64,
    /// Eq. (51) with the true `z_1*`.
    pub lambda_4: f64,
    /// Corrected (52): `min(lambda_1 k_w - 1/(4 lambda_1 k_n1), lambda_1 k_v) / lambda_4`.
    pub lambda_0: f64,
}

impl Envelope {
    /// The constants for `gains` at the true mount angle and desired depth, or `None`
    /// when they give no decay (`cos(theta_0) <= 0` or `c_w <= 0`): then Theorem 1
    /// claims nothing. Never an error: these are true values, which no message may show.
    pub fn new(gains: &RobustGains, mount_angle_rad: f64, z1_star: f64) -> Option<Self> {
        let lambda_1 = mount_angle_rad.cos();
        if !(lambda_1 > 0.0) {
            return None;
        }
        let (c_w, c_v) = decay_coefficients(gains, lambda_1);
        let lambda_4 = lambda_4(z1_star);
        let lambda_0 = c_w.min(c_v) / lambda_4;
        (lambda_0 > 0.0).then_some(Self {
            lambda_1,
            lambda_3: lambda_3(z1_star),
            lambda_4,
            lambda_0,
        })
    }
}

/// Whether the law's premises hold for the true scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Assumptions {
    /// `theta_0 <= theta_0_max`.
    pub mount_angle_within_bound: bool,
    /// `z_max >= z_1*`.
    pub z_max_covers_z1_star: bool,
    /// `||t_off|| <= t_max`.
    pub offset_within_bound: bool,
}

impl Assumptions {
    /// The premises of [`RobustBounds`] checked against the true scene.
    pub fn check(bounds: &RobustBounds, truth: &Truth) -> Self {
        Self {
            mount_angle_within_bound: truth.mount_angle_rad() <= bounds.theta0_max_rad,
            z_max_covers_z1_star: truth.z1_star() <= bounds.z_max_m,
            offset_within_bound: truth.t_off.norm() <= bounds.t_max_m,
        }
    }

    /// All premises hold.
    pub fn all(&self) -> bool {
        self.mount_angle_within_bound && self.z_max_covers_z1_star && self.offset_within_bound
    }
}

/// One evaluated instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// Time since the first observation, s.
    pub time_s: f64,
    /// `V(t)` of (53).
    pub lyapunov: f64,
    /// `V(0) exp(-lambda_0 t)` (eq. 61), when an envelope is known.
    pub lyapunov_envelope: Option<f64>,
    /// `||z(t)||` of (50).
    pub z_norm: f64,
    /// `sqrt(lambda_4 / lambda_3) ||z(0)|| exp(-lambda_0 t / 2)` (DESIGN.md, the (48)/(62)
    /// note: the printed exponent lacks the factor 1/2).
    pub z_envelope: Option<f64>,
    /// True camera position error, m.
    pub translation_error_m: f64,
    /// True camera orientation error, rad.
    pub rotation_error_rad: f64,
    /// The premises of the law at this instant, when bounds were given.
    pub assumptions: Option<Assumptions>,
}

/// Follows one run: remembers `V(0)`, `||z(0)||` and the start time at the first
/// observation and evaluates every later instant against the envelopes.
#[derive(Debug, Clone)]
pub struct Evaluator {
    envelope: Option<Envelope>,
    /// The law's bounds and its premises in the scene at construction.
    bounds: Option<(RobustBounds, Assumptions)>,
    start: Option<(f64, f64, f64)>,
}

impl Evaluator {
    /// An evaluator without envelope (any law): `V`, `||z||` and pose errors only.
    pub fn without_envelope() -> Self {
        Self {
            envelope: None,
            bounds: None,
            start: None,
        }
    }

    /// An evaluator for the robust law with these gains and bounds in this true scene.
    ///
    /// It never decides whether a run may start: a run whose true scene violates the
    /// law's premises is a legitimate experiment. [`Evaluator::assumptions`] says which
    /// premise fails, and the envelope is `None` then (Theorem 1 claims nothing), as
    /// it is when the true constants give no decay.
    pub fn for_robust_law(gains: &RobustGains, bounds: &RobustBounds, truth: &Truth) -> Self {
        let assumptions = Assumptions::check(bounds, truth);
        let envelope = if assumptions.all() {
            Envelope::new(gains, truth.mount_angle_rad(), truth.z1_star())
        } else {
            None
        };
        Self {
            envelope,
            bounds: Some((*bounds, assumptions)),
            start: None,
        }
    }

    /// The law's premises in the scene the evaluator was built on; `None` for a law
    /// without bounds ([`Evaluator::without_envelope`]).
    pub fn assumptions(&self) -> Option<&Assumptions> {
        self.bounds.as_ref().map(|(_, a)| a)
    }

    /// The true constants, if any.
    pub fn envelope(&self) -> Option<&Envelope> {
        self.envelope.as_ref()
    }

    /// Evaluates one instant; the first call defines `t = 0`.
    pub fn observe(&mut self, time_s: f64, truth: &Truth) -> Evaluation {
        let lyapunov = truth.lyapunov();
        let z_norm = truth.z_norm();
        let (t0, v0, z0) = *self.start.get_or_insert((time_s, lyapunov, z_norm));
        let t = time_s - t0;
        let lyapunov_envelope = self.envelope.map(|e| v0 * (-e.lambda_0 * t).exp());
        let z_envelope = self
            .envelope
            .map(|e| (e.lambda_4 / e.lambda_3).sqrt() * z0 * (-0.5 * e.lambda_0 * t).exp());
        let assumptions = self.bounds.map(|(b, _)| Assumptions::check(&b, truth));
        Evaluation {
            time_s: t,
            lyapunov,
            lyapunov_envelope,
            z_norm,
            z_envelope,
            translation_error_m: truth.translation_error_m(),
            rotation_error_rad: truth.rotation_error_rad(),
            assumptions,
        }
    }
}
