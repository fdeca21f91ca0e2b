//! Effects on the rendered image: what a real sensor adds to the ideal
//! picture. Each effect changes the image in place, drawing from a random
//! stream of its own (never the camera's, so that image noise does not shift
//! the drops of frames).
//!
//! `camera.intensity_noise`: zero-mean Gaussian noise of that standard deviation
//! added to every 8-bit channel of every pixel, rounded and clamped, seeded from
//! the run's seed. Not built: motion blur and rolling shutter (the frame is
//! an instantaneous global-shutter exposure).

use rand::RngCore;
use rand_chacha::ChaCha8Rng;
use servo_geometry::statistics::normal_quantile;
use servo_scenario::CameraConfig;
use servo_vision::RgbImage;

/// An effect on a rendered image.
pub trait ImageEffect: dyn_clone::DynClone + Send {
    /// Changes `image` in place.
    fn apply(&mut self, image: &mut RgbImage);
}

dyn_clone::clone_trait_object!(ImageEffect);

/// The effects a scenario's `[camera]` table enables, drawing from `stream`.
pub fn of_camera(camera: &CameraConfig, stream: ChaCha8Rng) -> Vec<Box<dyn ImageEffect>> {
    let mut effects: Vec<Box<dyn ImageEffect>> = Vec::new();
    if camera.intensity_noise > 0.0 {
        effects.push(Box::new(IntensityNoise::new(
            camera.intensity_noise,
            stream,
        )));
    }
    effects
}

/// Entries of the noise table: the inverse normal CDF at `(k + 0.5) / 2^16`.
const NOISE_TABLE: usize = 1 << 16;

/// Gaussian noise on 8-bit channels, by table: each 16-bit uniform draw picks
/// a quantile of the standard normal (exact to the table's resolution, tails cut
/// at 4.3 sigma). A channel holds a whole number, so rounding `c + z` is adding
/// `round(z)`: the table holds the rounded values.
#[derive(Clone)]
pub struct IntensityNoise {
    /// `round(sigma * Phi^-1((k + 0.5) / 2^16))`.
    table: Vec<i16>,
    rng: ChaCha8Rng,
}

impl IntensityNoise {
    /// Noise of standard deviation `sigma` (8-bit units), drawn from `rng`.
    pub fn new(sigma: f64, rng: ChaCha8Rng) -> Self {
        let table = (0..NOISE_TABLE)
            .map(|k| {
                let z = sigma * normal_quantile((k as f64 + 0.5) / NOISE_TABLE as f64);
                z.round().clamp(-255.0, 255.0) as i16
            })
            .collect();
        Self { table, rng }
    }
}

impl ImageEffect for IntensityNoise {
    fn apply(&mut self, image: &mut RgbImage) {
        let mut chunks = image.data.chunks_exact_mut(2);
        for pair in &mut chunks {
            let draw = self.rng.next_u32();
            for (c, bits) in pair.iter_mut().zip([draw & 0xffff, draw >> 16]) {
                *c = (i16::from(*c) + self.table[bits as usize]).clamp(0, 255) as u8;
            }
        }
        for c in chunks.into_remainder() {
            let bits = self.rng.next_u32() & 0xffff;
            *c = (i16::from(*c) + self.table[bits as usize]).clamp(0, 255) as u8;
        }
    }
}
