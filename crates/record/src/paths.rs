//! Entity paths and timeline names of a servo25d recording, in one place so the
//! recorder, the blueprint and the read-back helpers cannot drift apart.

/// Simulated time since the start of servoing, in seconds (teach happens before 0).
pub const TIMELINE_SIM_TIME: &str = "sim_time";
/// Control tick index (one per physics step of the loop, as numbered by the sandbox).
pub const TIMELINE_TICK: &str = "tick";

/// The world frame (robot base frame F_o, z up).
pub const WORLD: &str = "world";
/// Root of the link tree: `world/robot/<base link>/<child link>/...`.
pub const ROBOT: &str = "world/robot";
/// The target plate frame (origin at the plate centre, z along its normal).
pub const TARGET: &str = "world/target";
/// The plate geometry inside the target frame.
pub const TARGET_PLATE: &str = "world/target/plate";
/// The plate's features (3D points in the target frame, class id = feature id).
pub const TARGET_FEATURES: &str = "world/target/features";
/// The true camera pose (Transform3D, per logged tick).
pub const CAMERA: &str = "world/camera";
/// The camera's image space: Pinhole (intrinsics, resolution, RDF) and the rendered image.
pub const CAMERA_IMAGE: &str = "world/camera/image";
/// The border of the image (static).
pub const IMAGE_BORDER: &str = "world/camera/image/border";
/// Current features in pixels (class id = feature id).
pub const FEATURES_CURRENT: &str = "world/camera/image/features/current";
/// Desired (taught) features in pixels.
pub const FEATURES_DESIRED: &str = "world/camera/image/features/desired";
/// A segment from each current feature to its desired position.
pub const FEATURES_ERROR: &str = "world/camera/image/features/error";
/// The taught camera pose (static once taught), with its own frustum.
pub const TAUGHT_CAMERA: &str = "world/taught_camera";
/// The taught camera's image space (Pinhole only).
pub const TAUGHT_CAMERA_IMAGE: &str = "world/taught_camera/image";

/// Root of the error plots.
pub const ERRORS: &str = "errors";
/// e_v of eq. (21)-(24): three components.
pub const ERROR_E_V: &str = "errors/e_v";
/// ||e_v||.
pub const ERROR_E_V_NORM: &str = "errors/e_v_norm";
/// e_w = u theta of eq. (17): three components.
pub const ERROR_E_W: &str = "errors/e_w";
/// ||e_w|| (rad).
pub const ERROR_E_W_NORM: &str = "errors/e_w_norm";
/// True translation error to the taught pose, in metres.
pub const ERROR_TRANSLATION: &str = "errors/translation_m";
/// True rotation error to the taught pose, in degrees.
pub const ERROR_ROTATION: &str = "errors/rotation_deg";

/// Root of the Lyapunov plots.
pub const LYAPUNOV: &str = "lyapunov";
/// V(t) and its envelope V(0) exp(-lambda_0 t) (eq. 48).
pub const LYAPUNOV_V: &str = "lyapunov/V";
/// ||z(t)|| and its envelope (eq. 62 with the corrected exponent).
pub const LYAPUNOV_Z: &str = "lyapunov/z_norm";

/// Root of the joint plots.
pub const JOINTS: &str = "joints";
/// Joint positions: `joints/q/<joint>`.
pub const JOINTS_Q: &str = "joints/q";
/// Distance to the nearer joint limit: `joints/limit_margin/<joint>`.
pub const JOINTS_LIMIT_MARGIN: &str = "joints/limit_margin";
/// Commanded vs measured joint velocity: `joints/qdot/<joint>`.
pub const JOINTS_QDOT: &str = "joints/qdot";
/// At the torque interface, the torque asked over the effort: `joints/torque_ratio/<joint>`.
pub const JOINTS_TORQUE_RATIO: &str = "joints/torque_ratio";

/// Root of the IK plots.
pub const IK: &str = "ik";
/// Yoshikawa manipulability sqrt(det(J J^T)).
pub const IK_MANIPULABILITY: &str = "ik/manipulability";
/// The IK's uniform scale of the commanded twist (1 = unscaled).
pub const IK_SCALE: &str = "ik/scale";
/// Smallest singular value of the Jacobian.
pub const IK_SIGMA_MIN: &str = "ik/sigma_min";
/// Damping factor of the IK's least-squares solve (0 when undamped).
pub const IK_DAMPING: &str = "ik/damping";

/// Text log entries: teach, start, convergence, faults, and every change of
/// what limits the IK scale (`limited_by`, a text, not a number).
pub const EVENTS: &str = "events";

/// Entity path of a joint's series under one of the `joints/...` roots.
pub fn joint_series(root: &str, joint: &str) -> String {
    format!("{root}/{}", sanitize(joint))
}

/// Entity path parts may not contain `/`; URDF names may. Keep everything else
/// readable (Rerun escapes the rest itself).
pub fn sanitize(name: &str) -> String {
    name.replace('/', "_")
}
