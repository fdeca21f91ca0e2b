//! The static world: frame conventions, world axes, the feature annotation
//! (colour and label per feature id), the target plate and its features.

use nalgebra::{Isometry3, Vector3};
use rerun::RecordingStream;

use crate::{convert, paths, RecordError};

/// Axis length of the world frame's axes, m (about a third of the arm's reach).
const WORLD_AXIS_LENGTH_M: f32 = 0.25;
/// Axis length of the target frame's axes, m (half the default 0.2 m plate).
const TARGET_AXIS_LENGTH_M: f32 = 0.1;
/// Plate colour: light grey, so the coloured features stand out.
const PLATE_RGBA: [f64; 4] = [0.92, 0.92, 0.9, 1.0];
/// Feature dots on the plate, m.
const FEATURE_RADIUS_M: f32 = 0.006;

/// World frame conventions (z up, ROS REP-103) and axes.
pub(crate) fn log_world(stream: &RecordingStream) -> Result<(), RecordError> {
    stream.log_static(paths::WORLD, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
    stream.log_static(
        paths::WORLD,
        &rerun::TransformAxes3D::new(WORLD_AXIS_LENGTH_M),
    )?;
    Ok(())
}

/// Colour and label of every feature id, for 3D and 2D points alike (an
/// annotation context applies to the whole `world` subtree).
pub(crate) fn log_feature_annotations(
    stream: &RecordingStream,
    feature_count: usize,
) -> Result<(), RecordError> {
    let classes: Vec<rerun::datatypes::AnnotationInfo> = (0..feature_count)
        .map(|id| rerun::datatypes::AnnotationInfo {
            id: id as u16,
            label: Some(format!("F{id}").into()),
            color: Some(feature_color(id).0),
        })
        .collect();
    stream.log_static(paths::WORLD, &rerun::AnnotationContext::new(classes))?;
    Ok(())
}

/// The target frame, the plate (marker face at z = 0, body behind it) and the
/// features on the marker face, in the target frame.
pub(crate) fn log_target(
    stream: &RecordingStream,
    pose_in_world: &Isometry3<f64>,
    size_m: f64,
    thickness_m: f64,
    features_in_target: &[Vector3<f64>],
) -> Result<(), RecordError> {
    stream.log_static(paths::TARGET, &convert::transform(pose_in_world))?;
    stream.log_static(
        paths::TARGET,
        &rerun::TransformAxes3D::new(TARGET_AXIS_LENGTH_M),
    )?;
    stream.log_static(
        paths::TARGET_PLATE,
        &rerun::Boxes3D::from_centers_and_sizes(
            [[0.0, 0.0, -(thickness_m as f32) / 2.0]],
            [[size_m as f32, size_m as f32, thickness_m as f32]],
        )
        .with_colors([convert::color(PLATE_RGBA)])
        .with_fill_mode(rerun::components::FillMode::Solid),
    )?;
    // Just above the face so the dots are not hidden inside the plate.
    let lift = 0.5e-3_f64;
    stream.log_static(
        paths::TARGET_FEATURES,
        &rerun::Points3D::new(
            features_in_target
                .iter()
                .map(|p| [p.x as f32, p.y as f32, (p.z + lift) as f32]),
        )
        .with_class_ids((0..features_in_target.len()).map(|id| id as u16))
        .with_radii([FEATURE_RADIUS_M])
        .with_show_labels(true),
    )?;
    Ok(())
}

/// A distinct, saturated colour per feature id: hues spaced by the golden angle.
pub(crate) fn feature_color(id: usize) -> rerun::Color {
    let hue = (id as f64 * 137.507_764) % 360.0;
    let (r, g, b) = hsv_to_rgb(hue, 0.85, 0.95);
    convert::color([r, g, b, 1.0])
}

fn hsv_to_rgb(hue_deg: f64, saturation: f64, value: f64) -> (f64, f64, f64) {
    let c = value * saturation;
    let h = hue_deg / 60.0;
    let x = c * (1.0 - (h % 2.0 - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = value - c;
    (r + m, g + m, b + m)
}
