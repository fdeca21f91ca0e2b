//! The layout a recording opens with: the 3D scene and the camera view on the
//! left, the plots grouped on the right (measured errors, true errors,
//! Lyapunov, joints, IK), events below.

use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Spatial2DView, Spatial3DView, Tabs, TextLogView,
    TimeSeriesView, Vertical,
};

use crate::paths;

/// Builds the default blueprint of a servo25d recording.
pub fn default_blueprint() -> Blueprint {
    let scene = Spatial3DView::new("Scene").with_origin(paths::WORLD);
    let camera = Spatial2DView::new("Camera view").with_origin(paths::CAMERA_IMAGE);
    let left = Vertical::new([scene.into(), camera.into()]).with_row_shares([3.0, 2.0]);

    // Measured and true errors apart: they differ in units and in scale.
    let measured = TimeSeriesView::new("Measured errors e_v, e_w (what the controller sees)")
        .with_origin(paths::ERRORS)
        .with_contents(
            [
                paths::ERROR_E_V,
                paths::ERROR_E_V_NORM,
                paths::ERROR_E_W,
                paths::ERROR_E_W_NORM,
            ]
            .map(|path| format!("+ /{path}")),
        );
    let truth = Horizontal::new([
        plot("True translation error (m)", paths::ERROR_TRANSLATION),
        plot("True rotation error (deg)", paths::ERROR_ROTATION),
    ]);
    let lyapunov = plot("Lyapunov V(t) and envelope", paths::LYAPUNOV);
    let joints = Tabs::new([
        plot("Joint positions (rad)", paths::JOINTS_Q),
        plot("Joint limit margins (rad)", paths::JOINTS_LIMIT_MARGIN),
        plot(
            "Joint torques over efforts (torque interface)",
            paths::JOINTS_TORQUE_RATIO,
        ),
        plot(
            "Joint velocities: commanded vs measured (rad/s)",
            paths::JOINTS_QDOT,
        ),
        plot("IK: manipulability, scale, limited_by", paths::IK),
    ]);
    let events = TextLogView::new("Events").with_origin(paths::EVENTS);
    let right = Vertical::new([
        measured.into(),
        truth.into(),
        lyapunov,
        joints.into(),
        events.into(),
    ])
    .with_row_shares([2.5, 1.5, 2.0, 2.5, 1.5]);

    Blueprint::new(Horizontal::new([left.into(), right.into()]).with_column_shares([3.0, 2.0]))
}

/// A time-series view of the subtree at `origin`.
fn plot(name: &str, origin: &str) -> ContainerLike {
    TimeSeriesView::new(name).with_origin(origin).into()
}
