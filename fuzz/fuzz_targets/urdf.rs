//! A URDF document as a user might write it: loading must never panic, and a
//! robot that loads must give its default chain or a typed error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use servo_robot::{LoadOptions, MeshLoading, Robot};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let options = LoadOptions::default().with_meshes(MeshLoading::Skip);
    if let Ok(robot) = Robot::from_urdf_str(text, "fuzz.urdf", std::path::Path::new("."), &options) {
        let _ = robot.chain(None, None);
    }
});
