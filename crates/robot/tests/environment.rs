//! `LoadOptions::from_env` reads ROS_PACKAGE_PATH. A test binary of its own:
//! setting a variable while other test threads read the environment is a data race.

use std::path::PathBuf;

use servo_robot::{LoadOptions, MeshLoading};

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

#[test]
fn ros_package_path_is_read_from_the_environment() {
    std::env::set_var(
        "ROS_PACKAGE_PATH",
        format!("/nonexistent/share:{}", fixtures().display()),
    );
    let options = LoadOptions::from_env();
    std::env::remove_var("ROS_PACKAGE_PATH");
    assert_eq!(
        options.ros_package_path,
        vec![PathBuf::from("/nonexistent/share"), fixtures()]
    );
    assert_eq!(options.meshes, MeshLoading::BestEffort);
}
