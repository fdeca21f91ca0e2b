//! Taught views tilted 0-40 deg about random axes converge under the default
//! normal prior ([0, 0, 1]: the plate faces the taught camera) and the default
//! cone: the branch of the first frames is chosen and confirmed from the
//! images alone, never from the simulator's truth.
//!
//! Each case draws a joint configuration of the shipped arm, places the plate
//! 0.45 m in front of the camera there, tilted, and starts from joint values a
//! few hundredths of a radian away, so no pose IK is needed. Kinematic mode
//! (the flange moves exactly as commanded) with `default`'s 0.3 px noise and
//! stop keys: what is tested is vision's branch choice, not the arm.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_sim::{Simulation, StopFlag, StopReason};

const CASES: u64 = 50;
const DISTANCE_M: f64 = 0.45;
const MAX_TILT_DEG: f64 = 40.0;

fn toml_array(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|v| format!("{v:.12}")).collect();
    format!("[{}]", items.join(", "))
}

#[test]
fn tilted_teach_views_converge_under_the_default_prior() {
    let default = Simulation::load("default", &[]).expect("default loads");
    let chain = &default.chain().chain;
    let mount = default.config().mount;
    let (desired, _) = default.configurations();
    let dir = std::env::temp_dir().join(format!("servo-tilted-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut failures = Vec::new();
    let mut worst = (0.0f64, 0.0f64);
    for case in 0..CASES {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + case);
        // A configuration around the shipped desired one, within the limits.
        let q: Vec<f64> = desired
            .iter()
            .zip(chain.joints())
            .map(|(q, j)| (q + rng.random_range(-0.6..0.6)).clamp(j.limits.lower, j.limits.upper))
            .collect();
        let camera = chain.tip_pose(&q).unwrap() * mount;
        // The plate faces the camera (target z against the optical axis), tilted
        // about a random axis in its plane.
        let tilt = rng.random_range(0.0..MAX_TILT_DEG).to_radians();
        let heading = rng.random_range(0.0..std::f64::consts::TAU);
        let axis = Vector3::new(heading.cos(), heading.sin(), 0.0);
        let facing = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let target = camera
            * Translation3::new(0.0, 0.0, DISTANCE_M)
            * facing
            * UnitQuaternion::from_scaled_axis(axis * tilt);
        let (roll, pitch, yaw) = target.rotation.euler_angles();
        let start: Vec<f64> = q
            .iter()
            .zip(chain.joints())
            .map(|(q, j)| (q + rng.random_range(-0.04..0.04)).clamp(j.limits.lower, j.limits.upper))
            .collect();
        let file = dir.join(format!("tilted-{case}.toml"));
        std::fs::write(
            &file,
            format!(
                "base = \"default\"\nname = \"tilted-{case}\"\nmode = \"kinematic\"\nduration_s = 90.0\n\n\
                 [target]\nposition_m = {}\nrpy_deg = {}\n\n\
                 [desired]\njoints_rad = {}\n\n[initial]\njoints_rad = {}\n",
                toml_array(target.translation.vector.as_slice()),
                toml_array(&[roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()]),
                toml_array(&q),
                toml_array(&start),
            ),
        )
        .unwrap();
        let simulation = Simulation::load(file.to_str().unwrap(), &[])
            .unwrap_or_else(|e| panic!("case {case}: {e}"));
        let summary = simulation.run_default(&mut [], &StopFlag::new()).unwrap();
        let window = summary.final_error_window;
        worst = (
            worst.0.max(window.translation_m),
            worst.1.max(window.rotation_deg),
        );
        // The stop keys are default's, judged on measured errors; the truth must
        // agree: under 1 mm and 0.1 deg over the last second.
        if summary.stop_reason != StopReason::Converged
            || window.translation_m > 1e-3
            || window.rotation_deg > 0.1
        {
            failures.push(format!(
                "case {case} (tilt {:.1} deg): {:?}, {:.3} mm, {:.4} deg, vision {:?}",
                tilt.to_degrees(),
                summary.stop_reason,
                window.translation_m * 1e3,
                window.rotation_deg,
                summary.vision
            ));
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
    eprintln!(
        "{CASES} tilted teach views: worst window error {:.3} mm, {:.4} deg",
        worst.0 * 1e3,
        worst.1
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
