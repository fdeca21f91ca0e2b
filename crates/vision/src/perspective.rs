//! Where a projected disc's centroid lies: the perspective bias of a marker's
//! centroid, in closed form, its inverse for callers that know the pose, and the
//! exact image moments of a disc through any [`CameraModel`] by quadrature.
//!
//! # The bias (pinhole, exact)
//!
//! A disc of radius `r`, centre `C` (camera frame, depth `z = C_z`) on a plane
//! with unit normal `n` is the set `C + X u + Y v`, `X^2 + Y^2 <= r^2`, with
//! `(u, v, n)` orthonormal. The map from plane coordinates `(X, Y, 1)` to
//! homogeneous normalized image points (eq. 3) is the homography `H = [u v C]`,
//! so the boundary circle `Q = diag(1, 1, -r^2)` is imaged as the conic
//! `Q' = H^-T Q H^-1`. The image region is the ellipse inside `Q'`, and its
//! area centroid is the ellipse centre, the pole of the line at infinity
//! `l = (0, 0, 1)`: `e ~ Q'^-1 l = H Q^-1 H^T l`. With `H^T l = (u_z, v_z, C_z)`
//! and `u u^T + v v^T = I - n n^T`:
//!
//! ```text
//! e ~ C - (r^2 / z) (e_z - n_z n)                                   (P1)
//! ```
//!
//! so the centroid is the projection of a point moved off the centre. With
//! `c = C_xy / z` (the projected centre), `rho = r / z`, `s^2 = 1 - n_z^2 =
//! sin^2 beta` (`beta` the tilt between the plane normal and the optical axis):
//!
//! ```text
//! m_e = (c + rho^2 n_z n_xy) / (1 - rho^2 s^2)                      (P2)
//! m_e - c = rho^2 (n_z n_xy + s^2 c) / (1 - rho^2 s^2)              (P3)
//! ```
//!
//! To first order in `rho^2` the bias in pixels is `(rho_px^2 / f) sin beta
//! (cos beta + |c| sin beta)` in size, `rho_px = f r / z` the marker's image
//! radius: a 20 px marker at `f = 800 px` tilted 45 degrees on the optical axis
//! is off by 0.25 px, a 5 px marker by 0.016 px. It vanishes for a fronto-parallel
//! plate (`n_xy = 0`, `s = 0`) and grows with size squared and with tilt. (P2) is
//! linear in `c`, so it inverts exactly ([`centre_from_centroid`]) when the caller
//! knows `n` and `z` (a pose estimate); the detector does not, and reports the
//! centroid.
//!
//! With lens distortion the image is no longer a conic; [`projected_disc`]
//! integrates the exact moments numerically.

use nalgebra::{Isometry3, Matrix2, Unit, Vector2, Vector3};

use crate::CameraModel;

/// Radial Gauss-Legendre nodes of [`projected_disc`].
const RADIAL_NODES: usize = 24;
/// Angular (trapezoid, spectrally accurate for periodic integrands) nodes.
const ANGULAR_NODES: usize = 128;

/// A disc in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscInCamera {
    /// Centre `C`, m, camera frame.
    pub centre: Vector3<f64>,
    /// Unit normal `n` of the disc's plane (either orientation), camera frame.
    pub normal: Unit<Vector3<f64>>,
    /// Radius `r`, m.
    pub radius: f64,
}

impl DiscInCamera {
    /// The disc of radius `radius` centred at `centre` on the plate's `z = 0` plane,
    /// seen from a camera whose pose in the plate frame is `camera_pose` (it maps
    /// camera coordinates to plate coordinates).
    pub fn seen_from(camera_pose: &Isometry3<f64>, centre: &Vector2<f64>, radius: f64) -> Self {
        let inverse = camera_pose.inverse();
        Self {
            centre: inverse.transform_point(&centre.push(0.0).into()).coords,
            normal: Unit::new_normalize(inverse.rotation * Vector3::z()),
            radius,
        }
    }

    /// `(u, v)`: an orthonormal basis of the disc's plane.
    fn plane_basis(&self) -> (Vector3<f64>, Vector3<f64>) {
        let n = self.normal.into_inner();
        let helper = if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let u = n.cross(&helper).normalize();
        (u, n.cross(&u))
    }

    /// The ideal (pinhole) normalized projection of the centre, `c = C_xy / C_z` (eq. 3).
    pub fn projected_centre(&self) -> Vector2<f64> {
        self.centre.xy() / self.centre.z
    }

    /// The centroid of the disc's ideal (pinhole) image in normalized coordinates,
    /// exact: (P2) of the module docs. Needs the whole disc in front of the camera
    /// (`z > r sin beta`); `None` otherwise.
    pub fn centroid(&self) -> Option<Vector2<f64>> {
        let z = self.centre.z;
        let n = self.normal.into_inner();
        let rho2 = (self.radius / z).powi(2);
        let denominator = 1.0 - rho2 * (1.0 - n.z * n.z);
        (z > 0.0 && denominator > 0.0)
            .then(|| (self.projected_centre() + rho2 * n.z * n.xy()) / denominator)
    }

    /// The perspective bias `m_e - c` (P3), normalized units; multiply by the
    /// intrinsics' [`crate::Intrinsics::pixel_metric`] for pixels.
    pub fn perspective_bias(&self) -> Option<Vector2<f64>> {
        Some(self.centroid()? - self.projected_centre())
    }
}

/// The projected centre `c` from a measured ideal-image centroid `m_e` (normalized,
/// undistorted), the plane normal `n` in the camera frame and `rho = r / z` (disc
/// radius over the depth of its centre): (P2) solved for `c`,
/// `c = (1 - rho^2 sin^2 beta) m_e - rho^2 n_z n_xy`. Exact for the pinhole.
///
/// # Example
///
/// ```
/// use nalgebra::{Unit, Vector2, Vector3};
/// use servo_vision::{centre_from_centroid, DiscInCamera};
///
/// let disc = DiscInCamera {
///     centre: Vector3::new(0.05, -0.02, 0.4),
///     normal: Unit::new_normalize(Vector3::new(0.5, 0.2, -1.0)),
///     radius: 0.01,
/// };
/// let centroid = disc.centroid().unwrap();
/// let centre = centre_from_centroid(&centroid, &disc.normal, disc.radius / disc.centre.z);
/// assert!((centre - disc.projected_centre()).norm() < 1e-15);
/// ```
pub fn centre_from_centroid(
    centroid: &Vector2<f64>,
    normal: &Unit<Vector3<f64>>,
    radius_over_depth: f64,
) -> Vector2<f64> {
    let rho2 = radius_over_depth * radius_over_depth;
    let n = normal.into_inner();
    centroid * (1.0 - rho2 * (1.0 - n.z * n.z)) - rho2 * n.z * n.xy()
}

/// The image of a disc through a [`CameraModel`], by quadrature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectedDisc {
    /// Image area, px^2.
    pub area_px: f64,
    /// Area centroid of the image region, px.
    pub centroid_px: Vector2<f64>,
    /// Second central moments of the image region (covariance), px^2.
    pub covariance_px: Matrix2<f64>,
    /// The projection of the disc's centre, px.
    pub centre_px: Vector2<f64>,
}

/// Gauss-Legendre nodes and weights on `[0, 1]` (Newton on `P_n`).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut derivative = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                derivative = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let step = p1 / derivative;
                x -= step;
                if step.abs() < 1e-16 {
                    break;
                }
            }
            let weight = 2.0 / ((1.0 - x * x) * derivative * derivative);
            ((1.0 + x) / 2.0, weight / 2.0)
        })
        .collect()
}

/// The exact area, centroid and second moments of a disc's image through `camera`
/// (distortion included), integrating over the disc in polar coordinates (24 Gauss
/// nodes in radius, 128 in angle) with the area element `|det d p / d(X, Y)|`;
/// independent of any raster, so it is the reference the detector is measured
/// against. `None` when part of the disc is behind the camera or outside the lens's
/// invertible region.
pub fn projected_disc(camera: &CameraModel, disc: &DiscInCamera) -> Option<ProjectedDisc> {
    let (u, v) = disc.plane_basis();
    let metric = camera.intrinsics().pixel_metric().determinant();
    let lens = camera.distortion();
    let mut samples = Vec::with_capacity(RADIAL_NODES * ANGULAR_NODES);
    for (s, w_s) in gauss_legendre(RADIAL_NODES) {
        let radius = s * disc.radius;
        for k in 0..ANGULAR_NODES {
            let theta = std::f64::consts::TAU * k as f64 / ANGULAR_NODES as f64;
            let point = disc.centre + radius * (theta.cos() * u + theta.sin() * v);
            if !(point.z > 0.0) {
                return None;
            }
            let m = point.xy() / point.z;
            if !lens.is_invertible_at(&m) {
                return None;
            }
            // d m / d(X, Y): columns (u_xy - m u_z) / z and (v_xy - m v_z) / z.
            let dm = Matrix2::from_columns(&[
                (u.xy() - m * u.z) / point.z,
                (v.xy() - m * v.z) / point.z,
            ]);
            let area_element = (metric * lens.jacobian(&m).determinant() * dm.determinant()).abs();
            samples.push((camera.normalized_to_pixel(&m), w_s * radius * area_element));
        }
    }
    let scale = disc.radius * std::f64::consts::TAU / ANGULAR_NODES as f64;
    let area: f64 = samples.iter().map(|(_, w)| w).sum();
    let centroid = samples.iter().map(|(p, w)| p * *w).sum::<Vector2<f64>>() / area;
    let covariance = samples
        .iter()
        .map(|(p, w)| (p - centroid) * (p - centroid).transpose() * *w)
        .sum::<Matrix2<f64>>()
        / area;
    Some(ProjectedDisc {
        area_px: area * scale,
        centroid_px: centroid,
        covariance_px: covariance,
        centre_px: camera.normalized_to_pixel(&disc.projected_centre()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Distortion, Intrinsics};

    fn tilted_disc(tilt_deg: f64, radius: f64) -> DiscInCamera {
        let beta = tilt_deg.to_radians();
        DiscInCamera {
            centre: Vector3::new(0.06, -0.04, 0.5),
            normal: Unit::new_normalize(Vector3::new(
                beta.sin() * 0.8,
                beta.sin() * 0.6,
                -beta.cos(),
            )),
            radius,
        }
    }

    #[test]
    fn the_closed_form_centroid_matches_the_quadrature_of_the_pinhole_image() {
        let a = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap();
        let camera = CameraModel::pinhole(a);
        for tilt in [0.0, 20.0, 45.0, 70.0] {
            for radius in [0.003, 0.0125] {
                let disc = tilted_disc(tilt, radius);
                let exact = projected_disc(&camera, &disc).unwrap();
                let closed = a.normalized_to_pixel(&disc.centroid().unwrap().push(1.0));
                let error = (exact.centroid_px - closed).norm();
                assert!(error < 1e-9, "tilt {tilt}, r {radius}: {error:.3e} px");
                // An ellipse's area is 4 pi sqrt(det Sigma).
                let ellipse_area =
                    4.0 * std::f64::consts::PI * exact.covariance_px.determinant().sqrt();
                assert!((ellipse_area / exact.area_px - 1.0).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn the_bias_grows_with_size_squared_and_vanishes_when_fronto_parallel() {
        let flat = DiscInCamera {
            normal: Unit::new_normalize(-Vector3::z()),
            ..tilted_disc(0.0, 0.01)
        };
        // Fronto-parallel: the image is a circle around the projected centre.
        assert!(flat.perspective_bias().unwrap().norm() < 1e-18);
        let small = tilted_disc(45.0, 0.005).perspective_bias().unwrap();
        let large = tilted_disc(45.0, 0.01).perspective_bias().unwrap();
        assert!((large.norm() / small.norm() - 4.0).abs() < 1e-3);
        // First order: |bias| ~ rho^2 (n_z |n_xy| + s^2 |c|) on the disc's own direction.
        let disc = tilted_disc(45.0, 0.01);
        let rho2 = (0.01f64 / 0.5).powi(2);
        let n = disc.normal.into_inner();
        let first_order = rho2 * (n.z * n.xy() + (1.0 - n.z * n.z) * disc.projected_centre());
        assert!((large - first_order).norm() < 1e-3 * first_order.norm());
    }

    #[test]
    fn the_quadrature_integrates_through_the_lens() {
        // Distortion magnifies by det dD/dm near the centre: the area follows it.
        let a = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap();
        let lens = Distortion::new(0.3, 0.0, 0.0, 0.0, 0.0).unwrap();
        let disc = tilted_disc(0.0, 0.002);
        let ideal = projected_disc(&CameraModel::pinhole(a), &disc).unwrap();
        let bent = projected_disc(&CameraModel::new(a, lens), &disc).unwrap();
        let magnification = lens.jacobian(&disc.projected_centre()).determinant();
        assert!((bent.area_px / ideal.area_px / magnification - 1.0).abs() < 1e-4);
        assert!(
            (bent.centre_px
                - CameraModel::new(a, lens).normalized_to_pixel(&disc.projected_centre()))
            .norm()
                < 1e-12
        );
    }
}
