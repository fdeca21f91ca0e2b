//! Baseline laws behind the same [`Controller`] trait, for comparison with the
//! robust law. All three assume that the camera frame is the flange frame
//! (`R_off = I`, `t_off = 0`) and use a constant best-guess depth: the
//! uncertainty the robust law is designed to survive.

use nalgebra::{DMatrix, DVector, Vector3};

use crate::controller::{Controller, Validation};
use crate::error_system::{l_v_inverse, l_vw, rotation_error, translation_error};
use crate::measurement::{EndEffectorTwist, FeatureObservation, Measurement, ReferenceFeature};
use crate::{positive, ControlError};

fn validate_common(k_v: f64, k_w: f64, z1_guess_m: f64) -> Result<Validation, ControlError> {
    positive("k_v", k_v)?;
    positive("k_w", k_w)?;
    positive("z1_guess_m", z1_guess_m)?;
    Ok(Validation::default())
}

/// The desired depth of every feature from the plane `n*` and a guess of the
/// reference feature's desired depth: `z_i* = d* / (n*^T m_i*)` with
/// `d* = z_1* (n*^T m_1*)` (points on the plane satisfy `n*^T m_bar_i* = d*`).
fn guessed_plane_distance(
    measurement: &Measurement,
    reference: &FeatureObservation,
    z1_guess_m: f64,
) -> Result<f64, ControlError> {
    let along = measurement
        .motion
        .normal
        .dot(&reference.desired_homogeneous());
    if !(along > 0.0) {
        return Err(ControlError::BadMeasurement(format!(
            "plane normal n* has n*^T m_1* = {along} <= 0 for feature {}; the vision result \
             must orient n* towards the plane",
            reference.id
        )));
    }
    Ok(z1_guess_m * along)
}

/// Classic 2.5D visual servoing (Malis-Chaumette style): the camera is assumed to
/// be the flange, the desired depth is a constant best guess `z1_guess`.
///
/// `w_c = k_w e_w` and `v_c = (z1_guess / alpha_1) L_v^-1 (k_v e_v + L_(v,w) w_c)`,
/// which with a correct guess and `R_off = I` gives `e_v' = -k_v e_v` by (29) and
/// `e_w' = -k_w e_w` by (28) and (56). The twist is mapped to the base frame with
/// `R_0` only (eq. 34 with `R_off = I`).
#[derive(Debug, Clone, PartialEq)]
pub struct Classic25D {
    /// Translational gain, 1/s.
    pub k_v: f64,
    /// Rotational gain, 1/s.
    pub k_w: f64,
    /// Best-guess desired depth of the reference feature, m.
    pub z1_guess_m: f64,
    /// The feature playing `O_1`.
    pub reference: ReferenceFeature,
}

impl Controller for Classic25D {
    fn name(&self) -> &str {
        "classic-2.5d"
    }

    fn validate(&self) -> Result<Validation, ControlError> {
        validate_common(self.k_v, self.k_w, self.z1_guess_m)
    }

    fn compute(&mut self, measurement: &Measurement) -> Result<EndEffectorTwist, ControlError> {
        measurement.check()?;
        let reference = self.reference.select(measurement)?;
        let m = &reference.normalized;
        let e_w = rotation_error(&measurement.motion.rotation);
        let e_v = translation_error(m, &reference.desired_normalized, reference.alpha);
        let w_c = self.k_w * e_w;
        let v_c =
            (self.z1_guess_m / reference.alpha) * l_v_inverse(m) * (self.k_v * e_v + l_vw(m) * w_c);
        Ok(EndEffectorTwist::from_camera_twist_assuming_identity_mount(
            &measurement.flange_rotation,
            &v_c,
            &w_c,
        ))
    }
}

/// Where image-based visual servoing evaluates its interaction matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InteractionAt {
    /// Current points and current (estimated) depths.
    Current,
    /// Desired points and desired (estimated) depths: constant over a run.
    Desired,
    /// The mean of the two matrices.
    Mean,
}

/// Image-based visual servoing on all points: `[v_c; w_c] = -diag(k_v, k_w) L^+ (s - s*)`
/// with `s` the stacked normalized coordinates and `L` the stacked point interaction
/// matrices `[[-1/Z, 0, x/Z, xy, -(1+x^2), y], [0, -1/Z, y/Z, 1+y^2, -xy, -x]]`
/// (the first two rows of (30)-(31)). Depths come from the plane `n*`, the `alpha_i`
/// and a guess of the reference feature's desired depth. Separate translational
/// and rotational gains let a comparison share `k_w` with the other laws.
#[derive(Debug, Clone, PartialEq)]
pub struct Ibvs {
    /// Translational gain, 1/s.
    pub k_v: f64,
    /// Rotational gain, 1/s.
    pub k_w: f64,
    /// Best-guess desired depth of the reference feature, m.
    pub z1_guess_m: f64,
    /// The feature the depth guess refers to.
    pub reference: ReferenceFeature,
    /// Where the interaction matrix is evaluated.
    pub interaction: InteractionAt,
}

impl Ibvs {
    fn name_for(interaction: InteractionAt) -> &'static str {
        match interaction {
            InteractionAt::Current => "ibvs-current",
            InteractionAt::Desired => "ibvs-desired",
            InteractionAt::Mean => "ibvs-mean",
        }
    }
}

/// Writes the two rows of a point's interaction matrix into `l` at `row`.
fn point_interaction(l: &mut DMatrix<f64>, row: usize, x: f64, y: f64, depth: f64, weight: f64) {
    let inv = 1.0 / depth;
    let rows = [
        [-inv, 0.0, x * inv, x * y, -(1.0 + x * x), y],
        [0.0, -inv, y * inv, 1.0 + y * y, -x * y, -x],
    ];
    for (r, values) in rows.iter().enumerate() {
        for (c, value) in values.iter().enumerate() {
            l[(row + r, c)] += weight * value;
        }
    }
}

impl Controller for Ibvs {
    fn name(&self) -> &str {
        Self::name_for(self.interaction)
    }

    fn validate(&self) -> Result<Validation, ControlError> {
        validate_common(self.k_v, self.k_w, self.z1_guess_m)
    }

    fn compute(&mut self, measurement: &Measurement) -> Result<EndEffectorTwist, ControlError> {
        measurement.check()?;
        let n = measurement.features.len();
        if n < 3 {
            return Err(ControlError::BadMeasurement(format!(
                "IBVS needs at least 3 points for a 6-DOF twist, got {n}"
            )));
        }
        let reference = self.reference.select(measurement)?;
        let d_star = guessed_plane_distance(measurement, reference, self.z1_guess_m)?;
        let normal = measurement.motion.normal;
        let mut l = DMatrix::<f64>::zeros(2 * n, 6);
        let mut error = DVector::<f64>::zeros(2 * n);
        for (k, f) in measurement.features.iter().enumerate() {
            let along = normal.dot(&f.desired_homogeneous());
            if !(along > 0.0) {
                return Err(ControlError::BadMeasurement(format!(
                    "feature {} lies on the wrong side of the plane n* (n*^T m* = {along})",
                    f.id
                )));
            }
            let z_star = d_star / along;
            let z = z_star / f.alpha;
            let (c, d) = (&f.normalized, &f.desired_normalized);
            match self.interaction {
                InteractionAt::Current => point_interaction(&mut l, 2 * k, c.x, c.y, z, 1.0),
                InteractionAt::Desired => point_interaction(&mut l, 2 * k, d.x, d.y, z_star, 1.0),
                InteractionAt::Mean => {
                    point_interaction(&mut l, 2 * k, c.x, c.y, z, 0.5);
                    point_interaction(&mut l, 2 * k, d.x, d.y, z_star, 0.5);
                }
            }
            error[2 * k] = c.x - d.x;
            error[2 * k + 1] = c.y - d.y;
        }
        let svd = l.svd(true, true);
        let largest = svd.singular_values.max();
        let smallest = svd.singular_values.min();
        if !(smallest > 1e-9 * largest) {
            return Err(ControlError::SingularInteraction {
                condition: largest / smallest,
            });
        }
        let step = svd
            .solve(&error, 1e-12 * largest)
            .map_err(|e| ControlError::BadMeasurement(e.to_string()))?;
        let v_c = -self.k_v * Vector3::new(step[0], step[1], step[2]);
        let w_c = -self.k_w * Vector3::new(step[3], step[4], step[5]);
        Ok(EndEffectorTwist::from_camera_twist_assuming_identity_mount(
            &measurement.flange_rotation,
            &v_c,
            &w_c,
        ))
    }
}

/// Position-based visual servoing from the homography: the goal's position in F
/// is `x_f = d* x_h` (eq. 14) with `d*` from a depth guess; `v_c = k_v x_f` moves
/// the camera centre on a straight line in F* (its position `-R^T x_f` in F* obeys
/// `p' = R^T v_c = -k_v p`), and `w_c = k_w e_w`.
#[derive(Debug, Clone, PartialEq)]
pub struct Pbvs {
    /// Translational gain, 1/s.
    pub k_v: f64,
    /// Rotational gain, 1/s.
    pub k_w: f64,
    /// Best-guess desired depth of the reference feature, m.
    pub z1_guess_m: f64,
    /// The feature the depth guess refers to.
    pub reference: ReferenceFeature,
}

impl Controller for Pbvs {
    fn name(&self) -> &str {
        "pbvs"
    }

    fn validate(&self) -> Result<Validation, ControlError> {
        validate_common(self.k_v, self.k_w, self.z1_guess_m)
    }

    fn compute(&mut self, measurement: &Measurement) -> Result<EndEffectorTwist, ControlError> {
        measurement.check()?;
        let reference = self.reference.select(measurement)?;
        let d_star = guessed_plane_distance(measurement, reference, self.z1_guess_m)?;
        let v_c = self.k_v * d_star * measurement.motion.x_h;
        let w_c = self.k_w * rotation_error(&measurement.motion.rotation);
        Ok(EndEffectorTwist::from_camera_twist_assuming_identity_mount(
            &measurement.flange_rotation,
            &v_c,
            &w_c,
        ))
    }
}
