//! Conversions at the Rapier boundary: Rapier's maths types are glam
//! (`DVec3`, `DQuat`, `DPose3`), the rest of the workspace is nalgebra.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::math::{Pose, Rotation, Vector};

pub(crate) fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

pub(crate) fn rotation(q: &UnitQuaternion<f64>) -> Rotation {
    Rotation::from_xyzw(q.i, q.j, q.k, q.w)
}

pub(crate) fn pose(p: &Isometry3<f64>) -> Pose {
    Pose::from_parts(vector(&p.translation.vector), rotation(&p.rotation))
}

pub(crate) fn na_pose(p: &Pose) -> Isometry3<f64> {
    let q = p.rotation;
    Isometry3::from_parts(
        Translation3::new(p.translation.x, p.translation.y, p.translation.z),
        UnitQuaternion::new_normalize(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trip_is_exact_to_round_off() {
        let p = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.3, -1.1, 2.5),
        );
        let back = na_pose(&pose(&p));
        // new_normalize of an already unit quaternion moves it by a few ulps.
        assert!((back.translation.vector - p.translation.vector).norm() < 1e-15);
        assert!(back.rotation.angle_to(&p.rotation) < 1e-12);
        let x = Vector3::new(0.4, 0.5, -0.6);
        let rapier = pose(&p).transform_point(vector(&x));
        let expected = (p * nalgebra::Point3::from(x)).coords;
        assert!((Vector3::new(rapier.x, rapier.y, rapier.z) - expected).norm() < 1e-15);
    }
}
