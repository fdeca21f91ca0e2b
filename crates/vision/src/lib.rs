//! Vision: the pinhole camera model (eqs. 3-8), the projective homography of
//! eq. (9), the Euclidean homography of eq. (12), its decomposition (13), and
//! solution tracking over a sequence of frames.
//!
//! Pure f64 mathematics on nalgebra: no I/O, no physics, no recording.
//!
//! Conventions (DESIGN.md, "Frames and conventions"): `R` maps F* coordinates
//! to F coordinates, `m_bar = R m_bar* + x_f`, `x_h = x_f / d*`, and the plane
//! normal `n*` is expressed in F* with `n*^T m_i* > 0`.

use nalgebra::{Rotation3, Unit, Vector3};

/// One solution of the decomposition `H = R + x_h n*^T` (eq. 13).
///
/// This is the contract between `vision` and the crates above it: the control
/// crate's measurements carry it, and the tracker returns it every frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarMotion {
    /// `R`: maps coordinates in the desired camera frame F* to the current frame F.
    pub rotation: Rotation3<f64>,
    /// `x_h = x_f / d*`: the origin of F* seen from F, scaled by the unknown plane distance.
    pub x_h: Vector3<f64>,
    /// `n*`: the unit plane normal in F*, oriented so that `n*^T m_i* > 0`.
    pub normal: Unit<Vector3<f64>>,
}
