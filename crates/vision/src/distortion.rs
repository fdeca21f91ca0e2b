//! The lens: Brown-Conrady distortion in OpenCV's convention, and the
//! [`CameraModel`] (intrinsics + distortion) that maps pixels to undistorted
//! normalized coordinates and back.
//!
//! The paper's camera is the pinhole `p = A m` (eqs. 5, 7). A real lens bends the
//! ray first: the normalized point `m = (x, y)` of eq. (3) becomes the distorted
//! `m_d = D(m)`, and the pixel is `p = A m_d`. OpenCV's forward model
//! (`cv::projectPoints`), with `r^2 = x^2 + y^2`:
//!
//! ```text
//! x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
//! y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
//! ```
//!
//! Direction: `D` maps the ideal (pinhole) point to where the lens puts it. With
//! `k1 < 0` (barrel) a point at radius `r` is imaged at `r (1 + k1 r^2) < r`,
//! inwards; with `k1 > 0` (pincushion) outwards. Undistortion (`D^-1`, pixel to
//! ray) has no closed form and is solved by Newton's method.

use nalgebra::{Matrix2, Vector2, Vector3};

use crate::{Intrinsics, VisionError};

/// Undistortion stops when `|D(m) - m_d|` is below this (normalized units; at
/// `f = 1000 px` it is `1e-11 px`).
const UNDISTORT_TOLERANCE: f64 = 1e-14;
/// Newton iterations before [`LensError::DidNotConverge`].
const UNDISTORT_MAX_ITERATIONS: usize = 50;

/// Why a lens could not be built or a point not undistorted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LensError {
    /// A distortion coefficient is not finite.
    #[error("distortion: {name} = {value}; allowed: a finite number")]
    InvalidCoefficient {
        /// `k1`, `k2`, `p1`, `p2` or `k3`.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// No ray of the lens's invertible region is imaged at this point: Newton's
    /// method met a fold of `D` (Jacobian determinant `<= 0`) or a ray whose
    /// radial factor `1 + k1 r^2 + k2 r^4 + k3 r^6` is not positive.
    #[error("distorted point ({x}, {y}) (normalized) lies outside the lens model's invertible region (Jacobian determinant {jacobian_determinant:.3e} on the way); no ray is imaged there")]
    OutsideInvertibleRegion {
        /// Distorted normalized x.
        x: f64,
        /// Distorted normalized y.
        y: f64,
        /// `det dD/dm` where the iteration stopped.
        jacobian_determinant: f64,
    },
    /// Newton's method did not reach the tolerance.
    #[error("undistortion of ({x}, {y}) (normalized) did not converge in {iterations} iterations (residual {residual:.3e})")]
    DidNotConverge {
        /// Distorted normalized x.
        x: f64,
        /// Distorted normalized y.
        y: f64,
        /// Iterations run.
        iterations: usize,
        /// `|D(m) - m_d|` at the end.
        residual: f64,
    },
    /// The point to undistort is not finite.
    #[error("point ({x}, {y}) is not finite")]
    NonFinite {
        /// x as given.
        x: f64,
        /// y as given.
        y: f64,
    },
}

/// Brown-Conrady coefficients `(k1, k2, p1, p2, k3)` in OpenCV's order and convention
/// (see the module docs for the forward model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distortion {
    k1: f64,
    k2: f64,
    p1: f64,
    p2: f64,
    k3: f64,
}

impl Default for Distortion {
    fn default() -> Self {
        Self::none()
    }
}

impl Distortion {
    /// Validated coefficients (all finite), in OpenCV's order `k1, k2, p1, p2, k3`.
    ///
    /// # Example
    ///
    /// ```
    /// use nalgebra::Vector2;
    /// use servo_vision::Distortion;
    ///
    /// let barrel = Distortion::new(-0.2, 0.0, 0.0, 0.0, 0.0).unwrap();
    /// let m = Vector2::new(0.3, 0.0);
    /// // Barrel moves the point inwards, to r (1 + k1 r^2).
    /// assert!((barrel.distort(&m).x - 0.3 * (1.0 - 0.2 * 0.09)).abs() < 1e-15);
    /// let back = barrel.undistort(&barrel.distort(&m)).unwrap();
    /// assert!((back - m).norm() < 1e-14);
    /// ```
    pub fn new(k1: f64, k2: f64, p1: f64, p2: f64, k3: f64) -> Result<Self, LensError> {
        for (name, value) in [("k1", k1), ("k2", k2), ("p1", p1), ("p2", p2), ("k3", k3)] {
            if !value.is_finite() {
                return Err(LensError::InvalidCoefficient { name, value });
            }
        }
        Ok(Self { k1, k2, p1, p2, k3 })
    }

    /// The ideal pinhole lens: `D(m) = m`.
    pub const fn none() -> Self {
        Self {
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
            k3: 0.0,
        }
    }

    /// `[k1, k2, p1, p2, k3]`, OpenCV's order.
    pub fn coefficients(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// All coefficients zero.
    pub fn is_none(&self) -> bool {
        self.coefficients().iter().all(|&c| c == 0.0)
    }

    /// Radial factor `1 + k1 s + k2 s^2 + k3 s^3` and its derivative in `s = r^2`.
    fn radial(&self, s: f64) -> (f64, f64) {
        let f = 1.0 + s * (self.k1 + s * (self.k2 + s * self.k3));
        let df = self.k1 + s * (2.0 * self.k2 + 3.0 * s * self.k3);
        (f, df)
    }

    /// The forward model `m_d = D(m)`: where the lens images the ideal normalized
    /// point `m` (module docs; `p = A m_d` then gives the pixel, eq. 5).
    pub fn distort(&self, m: &Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (m.x, m.y);
        let s = x * x + y * y;
        let (f, _) = self.radial(s);
        Vector2::new(
            x * f + 2.0 * self.p1 * x * y + self.p2 * (s + 2.0 * x * x),
            y * f + self.p1 * (s + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// `dD/dm` at `m`, analytic (with `f' = df/d(r^2)`):
    /// `[[f + 2x^2 f' + 2 p1 y + 6 p2 x, 2xy f' + 2 p1 x + 2 p2 y],
    ///   [2xy f' + 2 p1 x + 2 p2 y, f + 2y^2 f' + 6 p1 y + 2 p2 x]]`.
    pub fn jacobian(&self, m: &Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (m.x, m.y);
        let (f, df) = self.radial(x * x + y * y);
        let off = 2.0 * x * y * df + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        Matrix2::new(
            f + 2.0 * x * x * df + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
            off,
            off,
            f + 2.0 * y * y * df + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
        )
    }

    /// Is `m` in the region where `D` is locally invertible and not flipped:
    /// radial factor `> 0` and `det dD/dm > 0`?
    pub fn is_invertible_at(&self, m: &Vector2<f64>) -> bool {
        self.radial(m.norm_squared()).0 > 0.0 && self.jacobian(m).determinant() > 0.0
    }

    /// The ideal normalized point `m` with `D(m) = m_d`, by Newton's method from
    /// `m = m_d` with step halving; the result satisfies `|D(m) - m_d| <= 1e-14`.
    /// A point that no ray of the invertible region reaches (beyond the fold of a
    /// strong barrel, say) is [`LensError::OutsideInvertibleRegion`]; a
    /// stalled iteration is [`LensError::DidNotConverge`].
    pub fn undistort(&self, m_d: &Vector2<f64>) -> Result<Vector2<f64>, LensError> {
        if !(m_d.x.is_finite() && m_d.y.is_finite()) {
            return Err(LensError::NonFinite { x: m_d.x, y: m_d.y });
        }
        let outside = |determinant| LensError::OutsideInvertibleRegion {
            x: m_d.x,
            y: m_d.y,
            jacobian_determinant: determinant,
        };
        let mut m = *m_d;
        let mut residual = self.distort(&m) - m_d;
        for _ in 0..UNDISTORT_MAX_ITERATIONS {
            if residual.norm() <= UNDISTORT_TOLERANCE {
                return if self.radial(m.norm_squared()).0 > 0.0 {
                    Ok(m)
                } else {
                    Err(outside(self.jacobian(&m).determinant()))
                };
            }
            let jacobian = self.jacobian(&m);
            let determinant = jacobian.determinant();
            if !(determinant > 0.0) {
                return Err(outside(determinant));
            }
            let inverse = Matrix2::new(jacobian.m22, -jacobian.m12, -jacobian.m21, jacobian.m11)
                / determinant;
            let step = inverse * residual;
            // Halve the step until the residual drops (at most 30 times).
            let mut scale = 1.0;
            let (mut next, mut next_residual) = (m, residual);
            for _ in 0..30 {
                next = m - step * scale;
                next_residual = self.distort(&next) - m_d;
                if next_residual.norm() < residual.norm() {
                    break;
                }
                scale *= 0.5;
            }
            if !(next_residual.norm() < residual.norm()) {
                break;
            }
            m = next;
            residual = next_residual;
        }
        Err(LensError::DidNotConverge {
            x: m_d.x,
            y: m_d.y,
            iterations: UNDISTORT_MAX_ITERATIONS,
            residual: residual.norm(),
        })
    }
}

/// A calibrated camera: pinhole intrinsics `A` (eq. 5) and lens [`Distortion`].
/// The one place pixels and undistorted normalized coordinates meet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    intrinsics: Intrinsics,
    distortion: Distortion,
}

impl CameraModel {
    /// Intrinsics and a lens.
    ///
    /// # Example
    ///
    /// ```
    /// use nalgebra::{Vector2, Vector3};
    /// use servo_vision::{CameraModel, Distortion, Intrinsics};
    ///
    /// let a = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap();
    /// let lens = Distortion::new(-0.25, 0.08, 0.001, -0.0005, 0.0).unwrap();
    /// let camera = CameraModel::new(a, lens);
    /// let pixel = camera.project(&Vector3::new(0.1, -0.05, 0.5)).unwrap();
    /// // Back to the ideal normalized point (x / z, y / z) in one call.
    /// let m = camera.pixel_to_normalized(&pixel).unwrap();
    /// assert!((m - Vector2::new(0.2, -0.1)).norm() < 1e-12);
    /// ```
    pub fn new(intrinsics: Intrinsics, distortion: Distortion) -> Self {
        Self {
            intrinsics,
            distortion,
        }
    }

    /// The ideal pinhole camera `A` (no distortion).
    pub fn pinhole(intrinsics: Intrinsics) -> Self {
        Self::new(intrinsics, Distortion::none())
    }

    /// The intrinsics `A`.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// The lens.
    pub fn distortion(&self) -> &Distortion {
        &self.distortion
    }

    /// Pixel to ideal (undistorted) normalized coordinates: `m = D^-1(A^-1 p)`
    /// (eqs. 5, 7 with the lens undone).
    pub fn pixel_to_normalized(&self, pixel: &Vector2<f64>) -> Result<Vector2<f64>, LensError> {
        let m_d = self.intrinsics.pixel_to_normalized(pixel).xy();
        if self.distortion.is_none() {
            return Ok(m_d);
        }
        self.distortion.undistort(&m_d)
    }

    /// Ideal normalized coordinates to pixel: `p = A D(m)` (eqs. 5, 7 through the lens).
    pub fn normalized_to_pixel(&self, m: &Vector2<f64>) -> Vector2<f64> {
        self.intrinsics
            .normalized_to_pixel(&self.distortion.distort(m).push(1.0))
    }

    /// Projects a point given in the camera frame: `p = A D(m_bar / z)` (eqs. 3, 5).
    /// A point with `z <= 0` (or not finite) is [`VisionError::BehindCamera`].
    pub fn project(&self, point: &Vector3<f64>) -> Result<Vector2<f64>, VisionError> {
        if !(point.z > 0.0 && point.iter().all(|c| c.is_finite())) {
            return Err(VisionError::BehindCamera { depth: point.z });
        }
        Ok(self.normalized_to_pixel(&(point.xy() / point.z)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn intrinsics() -> Intrinsics {
        Intrinsics::new(800.0, 780.0, 319.5, 239.5, 0.5).unwrap()
    }

    /// A 640 x 480 image's border and interior, every 8 px (corners included).
    fn image_pixels() -> Vec<Vector2<f64>> {
        let mut pixels = Vec::new();
        for j in (0..=480).step_by(8) {
            for i in (0..=640).step_by(8) {
                pixels.push(Vector2::new(i as f64 - 0.5, j as f64 - 0.5));
            }
        }
        pixels
    }

    /// The realistic ranges: every corner of the box k1 in [-0.3, 0.3],
    /// k2 in [-0.1, 0.1], p1, p2 in [-0.002, 0.002], k3 in [-0.02, 0.02], and the centre.
    fn realistic_lenses() -> Vec<Distortion> {
        let mut lenses = vec![Distortion::new(-0.3, 0.1, 0.0, 0.0, 0.0).unwrap()];
        for bits in 0..32u32 {
            let pick = |bit: u32, range: f64| {
                if bits & (1 << bit) == 0 {
                    -range
                } else {
                    range
                }
            };
            lenses.push(
                Distortion::new(
                    pick(0, 0.3),
                    pick(1, 0.1),
                    pick(2, 0.002),
                    pick(3, 0.002),
                    pick(4, 0.02),
                )
                .unwrap(),
            );
        }
        lenses
    }

    #[test]
    fn barrel_moves_a_point_inwards_by_the_closed_form_and_pincushion_outwards() {
        // One point by hand: m = (0.3, 0.4), r^2 = 0.25, k1 = -0.2:
        // m_d = m (1 - 0.2 * 0.25) = 0.95 m = (0.285, 0.38).
        let barrel = Distortion::new(-0.2, 0.0, 0.0, 0.0, 0.0).unwrap();
        let m_d = barrel.distort(&Vector2::new(0.3, 0.4));
        assert!((m_d - Vector2::new(0.285, 0.38)).norm() < 1e-15, "{m_d}");
        // Through the camera: a pixel right of the principal point moves left.
        let camera = CameraModel::new(intrinsics(), barrel);
        let ideal = CameraModel::pinhole(intrinsics());
        let point = Vector3::new(0.3, 0.0, 1.0);
        let (bent, straight) = (
            camera.project(&point).unwrap(),
            ideal.project(&point).unwrap(),
        );
        assert!(
            bent.x < straight.x,
            "barrel must pull {straight} inwards, gave {bent}"
        );
        let pincushion = Distortion::new(0.2, 0.0, 0.0, 0.0, 0.0).unwrap();
        assert!(pincushion.distort(&Vector2::new(0.3, 0.4)).norm() > 0.5);
    }

    #[test]
    fn undistortion_inverts_distortion_to_1e_9_px_over_the_whole_image() {
        let a = intrinsics();
        let mut worst: f64 = 0.0;
        for lens in realistic_lenses() {
            let camera = CameraModel::new(a, lens);
            for pixel in image_pixels() {
                let m = camera
                    .pixel_to_normalized(&pixel)
                    .unwrap_or_else(|e| panic!("{lens:?} at {pixel}: {e}"));
                worst = worst.max((camera.normalized_to_pixel(&m) - pixel).norm());
            }
        }
        assert!(worst < 1e-9, "worst round trip {worst:.3e} px");
    }

    #[test]
    fn the_jacobian_matches_central_differences() {
        let lens = Distortion::new(-0.28, 0.09, 0.0015, -0.0018, 0.015).unwrap();
        let h = 1e-6;
        for m in [
            Vector2::new(0.0, 0.0),
            Vector2::new(0.35, -0.2),
            Vector2::new(-0.4, 0.3),
            Vector2::new(0.1, 0.45),
        ] {
            let analytic = lens.jacobian(&m);
            for (column, e) in [Vector2::x(), Vector2::y()].iter().enumerate() {
                let numeric = (lens.distort(&(m + e * h)) - lens.distort(&(m - e * h))) / (2.0 * h);
                let error = (analytic.column(column) - numeric).norm();
                assert!(error < 1e-9, "column {column} at {m}: error {error:.3e}");
            }
        }
    }

    #[test]
    fn a_point_beyond_the_barrel_fold_is_refused() {
        // k1 = -0.3: r_d = r (1 - 0.3 r^2) peaks at r = 1 / sqrt(0.9), r_d = 0.703.
        let lens = Distortion::new(-0.3, 0.0, 0.0, 0.0, 0.0).unwrap();
        assert!(lens.undistort(&Vector2::new(0.69, 0.0)).is_ok());
        let err = lens.undistort(&Vector2::new(0.72, 0.0)).unwrap_err();
        assert!(
            matches!(
                err,
                LensError::OutsideInvertibleRegion { .. } | LensError::DidNotConverge { .. }
            ),
            "{err}"
        );
        assert!(!lens.is_invertible_at(&Vector2::new(1.1, 0.0)));
    }

    #[test]
    fn coefficients_must_be_finite() {
        let err = Distortion::new(0.0, f64::NAN, 0.0, 0.0, 0.0).unwrap_err();
        assert!(matches!(
            err,
            LensError::InvalidCoefficient { name: "k2", .. }
        ));
        assert!(Distortion::none().is_none());
    }
}
