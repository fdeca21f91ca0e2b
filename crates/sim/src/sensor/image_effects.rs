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
                let z = sigma * inverse_normal_cdf((k as f64 + 0.5) / NOISE_TABLE as f64);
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

/// `Phi^-1(p)` for `p` in `(0, 1)`: Acklam's rational approximation (relative
/// error 1.15e-9), far below an 8-bit channel's resolution.
fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e+01,
        2.209460984245205e+02,
        -2.759285104469687e+02,
        1.38357751867269e+02,
        -3.066479806614716e+01,
        2.506628277459239e+00,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e+01,
        1.615858368580409e+02,
        -1.556989798598866e+02,
        6.680131188771972e+01,
        -1.328068155288572e+01,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e+00,
        -2.549732539343734e+00,
        4.374664141464968e+00,
        2.938163982698783e+00,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-03,
        3.224671290700398e-01,
        2.445134137142996e+00,
        3.754408661907416e+00,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}
