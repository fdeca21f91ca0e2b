//! The pinhole camera: intrinsics `A` and the maps between pixels `p` and
//! normalized coordinates `m` (eqs. 3-8).
//!
//! Pixel convention: `(u, v) = (0, 0)` is the centre of the top-left pixel, `u`
//! grows to the right and `v` downwards (the optical frame has x right, y down,
//! z forward). The pixel in column `i` and row `j` has its centre at `(i, j)`, so
//! a `W x H` image covers `u` in `[-0.5, W - 0.5]` and `v` in `[-0.5, H - 0.5]`.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use crate::VisionError;

/// Pinhole intrinsics: `A = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]` (eq. 5), in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    skew: f64,
}

impl Intrinsics {
    /// Validated intrinsics: focal lengths finite and `> 0`, the rest finite.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, skew: f64) -> Result<Self, VisionError> {
        for (field, value) in [("fx", fx), ("fy", fy)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(VisionError::InvalidIntrinsics {
                    field,
                    value,
                    requirement: "a focal length in pixels must be finite and > 0",
                });
            }
        }
        for (field, value) in [("cx", cx), ("cy", cy), ("skew", skew)] {
            if !value.is_finite() {
                return Err(VisionError::InvalidIntrinsics {
                    field,
                    value,
                    requirement: "must be finite",
                });
            }
        }
        Ok(Self {
            fx,
            fy,
            cx,
            cy,
            skew,
        })
    }

    /// Focal length along `u` (`A_11`), in pixels.
    pub fn fx(&self) -> f64 {
        self.fx
    }
    /// Focal length along `v` (`A_22`), in pixels.
    pub fn fy(&self) -> f64 {
        self.fy
    }
    /// Principal point `u` coordinate (`A_13`), in pixels (pixel-centre convention).
    pub fn cx(&self) -> f64 {
        self.cx
    }
    /// Principal point `v` coordinate (`A_23`), in pixels (pixel-centre convention).
    pub fn cy(&self) -> f64 {
        self.cy
    }
    /// Skew (`A_12`), in pixels; 0 for rectangular pixels.
    pub fn skew(&self) -> f64 {
        self.skew
    }

    /// The matrix `A` of eq. (5).
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        )
    }

    /// `A^-1`, in closed form (A is upper triangular).
    pub fn inverse_matrix(&self) -> Matrix3<f64> {
        let (fx, fy, s) = (self.fx, self.fy, self.skew);
        Matrix3::new(
            1.0 / fx,
            -s / (fx * fy),
            (s * self.cy - fy * self.cx) / (fx * fy),
            0.0,
            1.0 / fy,
            -self.cy / fy,
            0.0,
            0.0,
            1.0,
        )
    }

    /// The upper-left 2x2 block of `A`: on the plane `z = 1` the map `m -> p` is
    /// affine, so a normalized-coordinate error `dm` is the pixel error `L dm`.
    pub fn pixel_metric(&self) -> Matrix2<f64> {
        Matrix2::new(self.fx, self.skew, 0.0, self.fy)
    }

    /// `m = A^-1 p` (eqs. 5, 7), third component 1.
    pub fn pixel_to_normalized(&self, p: &Vector2<f64>) -> Vector3<f64> {
        let y = (p.y - self.cy) / self.fy;
        let x = (p.x - self.cx - self.skew * y) / self.fx;
        Vector3::new(x, y, 1.0)
    }

    /// `p = A m` for a normalized point (eqs. 5, 7); `m` is first scaled to
    /// third component 1, so any ray direction with `m_z != 0` is accepted.
    pub fn normalized_to_pixel(&self, m: &Vector3<f64>) -> Vector2<f64> {
        let (x, y) = (m.x / m.z, m.y / m.z);
        Vector2::new(self.fx * x + self.skew * y + self.cx, self.fy * y + self.cy)
    }

    /// Projects a point `m_bar` given in the camera frame (eqs. 3, 5).
    /// A point with `z <= 0` (or a non-finite point) is an error.
    pub fn project(&self, point: &Vector3<f64>) -> Result<Vector2<f64>, VisionError> {
        if !(point.z > 0.0 && point.iter().all(|c| c.is_finite())) {
            return Err(VisionError::BehindCamera { depth: point.z });
        }
        Ok(self.normalized_to_pixel(point))
    }
}
