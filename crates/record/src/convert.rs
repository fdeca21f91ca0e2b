//! nalgebra and robot-model values to Rerun's (f32, sRGB u8) types.

use nalgebra::Isometry3;

/// Translation and xyzw quaternion of a pose, in Rerun's f32.
pub(crate) fn pose_parts(pose: &Isometry3<f64>) -> ([f32; 3], [f32; 4]) {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    (
        [t.x as f32, t.y as f32, t.z as f32],
        [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
    )
}

/// A static `Transform3D` for a pose (child frame in parent frame).
pub(crate) fn transform(pose: &Isometry3<f64>) -> rerun::Transform3D {
    let (translation, quaternion) = pose_parts(pose);
    rerun::Transform3D::from_translation_rotation(
        translation,
        rerun::Quaternion::from_xyzw(quaternion),
    )
}

/// A colour from RGBA in [0, 1]. URDF colours are used as display colours, as
/// RViz does (no gamma conversion).
pub(crate) fn color(rgba: [f64; 4]) -> rerun::Color {
    let byte = |c: f64| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
    rerun::Color::from_unmultiplied_rgba(byte(rgba[0]), byte(rgba[1]), byte(rgba[2]), byte(rgba[3]))
}
