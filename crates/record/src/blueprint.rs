//! The layout a recording opens with: the 3D scene and the camera view on the
//! left, the plots grouped on the right (errors, Lyapunov, joints, IK), events below.

use rerun::blueprint::{
    Blueprint, Horizontal, Spatial2DView, Spatial3DView, Tabs, TextLogView, TimeSeriesView,
    Vertical,
};

use crate::paths;

/// Builds the default blueprint of a servo25d recording.
pub fn default_blueprint() -> Blueprint {
    let scene = Spatial3DView::new("Scene").with_origin(paths::WORLD);
    let camera = Spatial2DView::new("Camera view").with_origin(paths::CAMERA_IMAGE);
    let left = Vertical::new([scene.into(), camera.into()]).with_row_shares([3.0, 2.0]);

    let errors =
        TimeSeriesView::new("Errors: e_v, e_w and the true pose error").with_origin(paths::ERRORS);
    let lyapunov = TimeSeriesView::new("Lyapunov V(t) and envelope").with_origin(paths::LYAPUNOV);
    let joints = Tabs::new([
        TimeSeriesView::new("Joint positions (rad)")
            .with_origin(paths::JOINTS_Q)
            .into(),
        TimeSeriesView::new("Joint limit margins (rad)")
            .with_origin(paths::JOINTS_LIMIT_MARGIN)
            .into(),
        TimeSeriesView::new("Joint velocities: commanded vs measured (rad/s)")
            .with_origin(paths::JOINTS_QDOT)
            .into(),
        TimeSeriesView::new("IK: manipulability, scale, limited_by")
            .with_origin(paths::IK)
            .into(),
    ]);
    let events = TextLogView::new("Events").with_origin(paths::EVENTS);
    let right = Vertical::new([errors.into(), lyapunov.into(), joints.into(), events.into()])
        .with_row_shares([3.0, 2.0, 3.0, 1.0]);

    Blueprint::new(Horizontal::new([left.into(), right.into()]).with_column_shares([3.0, 2.0]))
}
