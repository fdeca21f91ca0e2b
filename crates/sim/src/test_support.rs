//! Fixtures shared by the crate's unit tests.

use servo_robot::{LoadOptions, MeshLoading, Robot, RobotChain};

use crate::simulation::Simulation;
use crate::summary::RunSummary;

/// The shipped arm with its meshes, and its chain from `base_link` to `flange`.
pub(crate) fn shipped_arm() -> (Robot, RobotChain) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../urdf/servo_arm.urdf");
    let robot = Robot::from_file(
        path,
        &LoadOptions::default().with_meshes(MeshLoading::Required),
    )
    .expect("the shipped arm loads");
    let chain = robot
        .chain(None, Some("flange"))
        .expect("base_link -> flange");
    (robot, chain)
}

/// A shipped scenario with `--set` overrides.
pub(crate) fn load(scenario: &str, overrides: &[&str]) -> Simulation {
    let overrides: Vec<String> = overrides.iter().map(|s| (*s).to_owned()).collect();
    Simulation::load(scenario, &overrides).expect("a shipped scenario loads")
}

/// Everything but the wall-clock fields, which no two runs share.
pub(crate) fn without_timing(summary: &RunSummary) -> serde_json::Value {
    let mut value = serde_json::to_value(summary).unwrap();
    let object = value.as_object_mut().unwrap();
    for field in crate::summary::WALL_CLOCK_FIELDS {
        object.remove(field).unwrap();
    }
    value
}
