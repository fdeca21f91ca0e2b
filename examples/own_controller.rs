//! Plug your own visual-servo law into the sandbox and assert on the result.
//!
//! Run: `cargo run --release --example own_controller`
//!
//! The law below is a plain position-based one written from scratch on the
//! `servo_control::Controller` trait: it turns the camera towards the taught
//! orientation (`w_c = k log R`) and moves it along `x_h` (the taught position
//! seen from the camera, scaled by the unknown plane distance), assuming the
//! camera is the flange. The simulator hands it only a `Measurement` (image
//! points, the vision result, the flange orientation from the encoders).

use servo_control::error_system::rotation_error;
use servo_control::{ControlError, Controller, EndEffectorTwist, Measurement, Validation};
use servo_sim::observe::History;
use servo_sim::{Simulation, StopFlag};

/// A proportional position-based law.
pub struct ProportionalPbvs {
    pub gain: f64,
}

impl Controller for ProportionalPbvs {
    fn name(&self) -> &str {
        "proportional-pbvs"
    }

    fn validate(&self) -> Result<Validation, ControlError> {
        if self.gain.is_finite() && self.gain > 0.0 {
            Ok(Validation::default())
        } else {
            Err(ControlError::InvalidParameter {
                name: "gain",
                value: self.gain,
                requirement: "finite and positive".into(),
            })
        }
    }

    fn compute(&mut self, m: &Measurement) -> Result<EndEffectorTwist, ControlError> {
        m.check()?;
        let w_c = self.gain * rotation_error(&m.motion.rotation);
        let v_c = self.gain * m.motion.x_h;
        Ok(EndEffectorTwist::from_camera_twist_assuming_identity_mount(
            &m.flange_rotation,
            &v_c,
            &w_c,
        ))
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The shipped default scene, noise off (any `--set` override works here too).
    let simulation = Simulation::load("default", &["camera.noise_px=0.0".to_owned()])?;
    let mut law = ProportionalPbvs { gain: 0.4 };
    let mut history = History::default();
    let summary = simulation.run(&mut law, &mut [&mut history], &StopFlag::new())?;
    println!("{}", summary.to_json());
    println!(
        "{} ticks recorded; first true error {:.1} mm, last {:.4} mm",
        history.snapshots.len(),
        history.snapshots[0].true_error.translation_m * 1e3,
        summary.final_error.translation_m * 1e3
    );
    Ok(())
}
