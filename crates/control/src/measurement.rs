//! What a controller receives every camera frame, and what it returns.
//!
//! A [`Measurement`] holds only what a real eye-in-hand controller can measure:
//! image points (pixels and normalized coordinates, with IDs), the vision
//! result (`R`, `x_h`, `n*`, every `alpha_i`), the flange orientation from the
//! joint encoders, the time and the camera period. Ground truth lives in
//! [`crate::evaluator::Truth`], a separate type that no controller receives.

use nalgebra::{Rotation3, Vector2, Vector3};
use servo_vision::PlanarMotion;

use crate::ControlError;

/// One tracked feature in the current and in the desired image.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureObservation {
    /// The feature's identity (the same physical point in both images).
    pub id: u32,
    /// Current image point `(u_i, v_i)` in pixels (eq. 6).
    pub pixel: Vector2<f64>,
    /// Desired image point `(u_i*, v_i*)` in pixels (eq. 8).
    pub desired_pixel: Vector2<f64>,
    /// Current normalized coordinates `(x_i/z_i, y_i/z_i)` = first two entries of `A^-1 p_i` (eq. 5).
    pub normalized: Vector2<f64>,
    /// Desired normalized coordinates `(x_i*/z_i*, y_i*/z_i*)` (eq. 7).
    pub desired_normalized: Vector2<f64>,
    /// Depth ratio `alpha_i = z_i* / z_i` (eq. 10), from the homography (eq. 11).
    pub alpha: f64,
}

impl FeatureObservation {
    /// `m_i = (x, y, 1)` as a homogeneous vector.
    pub fn current_homogeneous(&self) -> Vector3<f64> {
        self.normalized.push(1.0)
    }

    /// `m_i* = (x*, y*, 1)` as a homogeneous vector.
    pub fn desired_homogeneous(&self) -> Vector3<f64> {
        self.desired_normalized.push(1.0)
    }
}

/// Everything a controller may use in one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    /// The features seen in this frame, each paired with its desired image point.
    pub features: Vec<FeatureObservation>,
    /// The vision result: `R`, `x_h` and `n*` of `H = R + x_h n*^T` (eq. 13).
    pub motion: PlanarMotion,
    /// `R_0`: the flange orientation in the base frame, from joint encoders and FK.
    pub flange_rotation: Rotation3<f64>,
    /// Time of the frame in seconds.
    pub time_s: f64,
    /// Period of the camera in seconds (the twist is held for this long).
    pub camera_period_s: f64,
}

impl Measurement {
    /// Checks that every number is finite, every `alpha_i` positive, IDs are unique,
    /// and the period is positive: the laws divide by `alpha_1` and take its logarithm.
    pub fn check(&self) -> Result<(), ControlError> {
        if self.features.is_empty() {
            return Err(ControlError::BadMeasurement(
                "no features: a frame needs at least the reference feature".into(),
            ));
        }
        for (k, f) in self.features.iter().enumerate() {
            let finite = f.pixel.iter().all(|x| x.is_finite())
                && f.desired_pixel.iter().all(|x| x.is_finite())
                && f.normalized.iter().all(|x| x.is_finite())
                && f.desired_normalized.iter().all(|x| x.is_finite());
            if !finite {
                return Err(ControlError::BadMeasurement(format!(
                    "feature {} has a non-finite coordinate",
                    f.id
                )));
            }
            if !(f.alpha.is_finite() && f.alpha > 0.0) {
                return Err(ControlError::BadMeasurement(format!(
                    "feature {} has depth ratio alpha = {}; it must be finite and positive \
                     (the point must be in front of the camera)",
                    f.id, f.alpha
                )));
            }
            if self.features[..k].iter().any(|g| g.id == f.id) {
                return Err(ControlError::BadMeasurement(format!(
                    "feature id {} appears twice",
                    f.id
                )));
            }
        }
        let motion_finite = self.motion.rotation.matrix().iter().all(|x| x.is_finite())
            && self.motion.x_h.iter().all(|x| x.is_finite())
            && self.motion.normal.iter().all(|x| x.is_finite());
        if !motion_finite || !self.flange_rotation.matrix().iter().all(|x| x.is_finite()) {
            return Err(ControlError::BadMeasurement(
                "non-finite rotation, x_h, normal or flange orientation".into(),
            ));
        }
        if !(self.camera_period_s.is_finite() && self.camera_period_s > 0.0) {
            return Err(ControlError::BadMeasurement(format!(
                "camera period {} s must be finite and positive",
                self.camera_period_s
            )));
        }
        Ok(())
    }

    /// The feature with the given ID.
    pub fn feature(&self, id: u32) -> Result<&FeatureObservation, ControlError> {
        self.features
            .iter()
            .find(|f| f.id == id)
            .ok_or(ControlError::MissingFeature { id })
    }
}

/// Which image point plays the role of `O_1` in (21)-(24).
///
/// The choice changes `f` (41), `rho` (43) and hence the certified gains, so it
/// is explicit. The default is the feature whose desired image point is nearest
/// the principal point (smallest `|m_1*|`; ties go to the lowest ID): it
/// minimises `1 / f` and `rho` at the goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReferenceFeature {
    /// The feature with the smallest `|m_i*|`, lowest ID on ties.
    #[default]
    NearestDesiredPrincipalPoint,
    /// A fixed feature ID.
    Id(u32),
}

impl ReferenceFeature {
    /// Resolves the choice on a set of features given by `(id, desired normalized)` pairs.
    pub fn resolve<'a, I>(&self, features: I) -> Option<u32>
    where
        I: IntoIterator<Item = (u32, &'a Vector2<f64>)>,
    {
        match *self {
            ReferenceFeature::Id(id) => features
                .into_iter()
                .any(|(candidate, _)| candidate == id)
                .then_some(id),
            ReferenceFeature::NearestDesiredPrincipalPoint => features
                .into_iter()
                .min_by(|a, b| {
                    a.1.norm_squared()
                        .total_cmp(&b.1.norm_squared())
                        .then(a.0.cmp(&b.0))
                })
                .map(|(id, _)| id),
        }
    }

    /// Resolves the choice on a measurement and returns that feature.
    pub fn select<'m>(
        &self,
        measurement: &'m Measurement,
    ) -> Result<&'m FeatureObservation, ControlError> {
        let id = self
            .resolve(
                measurement
                    .features
                    .iter()
                    .map(|f| (f.id, &f.desired_normalized)),
            )
            .ok_or(match *self {
                ReferenceFeature::Id(id) => ControlError::MissingFeature { id },
                ReferenceFeature::NearestDesiredPrincipalPoint => {
                    ControlError::BadMeasurement("no features".into())
                }
            })?;
        measurement.feature(id)
    }
}

/// The commanded end-effector twist, both parts in the robot base frame F_o
/// (DESIGN.md, "Twists" and the (34) note): `linear` is the velocity of the
/// flange origin, `angular` the angular velocity of the flange.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EndEffectorTwist {
    /// `v_e`: velocity of the flange origin in the base frame, m/s.
    pub linear: Vector3<f64>,
    /// `w_e`: angular velocity in the base frame, rad/s.
    pub angular: Vector3<f64>,
}

impl EndEffectorTwist {
    /// The twist of a frame rigidly attached to the flange with orientation
    /// `R_0` whose camera-frame twist is `(v_c, w_c)`, under the assumption that
    /// camera and flange coincide (what every law that ignores `R_off`, `t_off` does):
    /// `v_e = R_0 v_c`, `w_e = R_0 w_c` (eq. 34 with `R_off = I`).
    pub fn from_camera_twist_assuming_identity_mount(
        flange_rotation: &Rotation3<f64>,
        v_c: &Vector3<f64>,
        w_c: &Vector3<f64>,
    ) -> Self {
        Self {
            linear: flange_rotation * v_c,
            angular: flange_rotation * w_c,
        }
    }

    /// Whether both parts are finite.
    pub fn is_finite(&self) -> bool {
        self.linear
            .iter()
            .chain(self.angular.iter())
            .all(|x| x.is_finite())
    }
}
