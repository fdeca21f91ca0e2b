//! The pinhole model (eqs. 3-8) and its pixel convention.

use nalgebra::{Matrix3, Vector2, Vector3};
use servo_vision::{Intrinsics, VisionError};

fn skewed() -> Intrinsics {
    Intrinsics::new(812.5, 790.25, 318.2, 241.7, 1.75).unwrap()
}

#[test]
fn pixels_and_normalized_coordinates_round_trip() {
    let a = skewed();
    // A^-1 in closed form is the inverse of A.
    assert!((a.matrix() * a.inverse_matrix() - Matrix3::identity()).norm() < 1e-15);
    for (u, v) in [(0.0, 0.0), (639.0, 479.0), (-0.5, 12.25), (318.2, 241.7)] {
        let p = Vector2::new(u, v);
        let m = a.pixel_to_normalized(&p);
        assert_eq!(m.z, 1.0);
        // m = A^-1 p (eq. 5) computed independently through the matrix.
        let via_matrix = a.inverse_matrix() * Vector3::new(u, v, 1.0);
        assert!((m - via_matrix).norm() < 1e-15);
        // Round-off of a few ulps of |p| ~ 1e3.
        assert!((a.normalized_to_pixel(&m) - p).norm() < 1e-12);
    }
    // The principal point is the optical axis; pixel (0, 0) is the top-left pixel's centre.
    assert_eq!(
        a.pixel_to_normalized(&Vector2::new(318.2, 241.7)),
        Vector3::new(0.0, 0.0, 1.0)
    );
}

#[test]
fn projection_matches_the_matrix_and_rejects_points_behind() {
    let a = skewed();
    let point = Vector3::new(0.2, -0.1, 1.5);
    let p = a.project(&point).unwrap();
    let q = a.matrix() * point;
    assert!((p - Vector2::new(q.x / q.z, q.y / q.z)).norm() < 1e-12);
    assert!(
        matches!(a.project(&Vector3::new(0.1, 0.1, -1.0)), Err(VisionError::BehindCamera { depth }) if depth == -1.0)
    );
    assert!(matches!(
        a.project(&Vector3::new(0.1, 0.1, 0.0)),
        Err(VisionError::BehindCamera { .. })
    ));
    assert!(matches!(
        a.project(&Vector3::new(f64::NAN, 0.1, 1.0)),
        Err(VisionError::BehindCamera { .. })
    ));
}

#[test]
fn pixel_metric_maps_normalized_errors_to_pixel_errors() {
    let a = skewed();
    let (m1, m2) = (Vector3::new(0.1, -0.2, 1.0), Vector3::new(0.13, -0.18, 1.0));
    let dp = a.normalized_to_pixel(&m2) - a.normalized_to_pixel(&m1);
    let dm = Vector2::new(m2.x - m1.x, m2.y - m1.y);
    assert!((a.pixel_metric() * dm - dp).norm() < 1e-12);
}

#[test]
fn invalid_intrinsics_name_the_field() {
    let cases = [
        (Intrinsics::new(0.0, 800.0, 320.0, 240.0, 0.0), "fx"),
        (Intrinsics::new(800.0, -1.0, 320.0, 240.0, 0.0), "fy"),
        (Intrinsics::new(800.0, 800.0, f64::NAN, 240.0, 0.0), "cx"),
        (
            Intrinsics::new(800.0, 800.0, 320.0, f64::INFINITY, 0.0),
            "cy",
        ),
        (
            Intrinsics::new(800.0, 800.0, 320.0, 240.0, f64::NAN),
            "skew",
        ),
        (Intrinsics::new(f64::NAN, 800.0, 320.0, 240.0, 0.0), "fx"),
    ];
    for (result, expected) in cases {
        match result {
            Err(VisionError::InvalidIntrinsics { field, .. }) => assert_eq!(field, expected),
            other => panic!("expected InvalidIntrinsics for {expected}, got {other:?}"),
        }
    }
}
