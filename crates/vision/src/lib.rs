//! Vision: the pinhole camera model (eqs. 3-8), the projective homography of
//! eq. (9), the Euclidean homography of eq. (12) and its decomposition (13).
//!
//! Pure f64 mathematics on nalgebra: no I/O, no physics, no recording.
