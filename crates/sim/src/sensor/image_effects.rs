//! Effects on the rendered image: what a real sensor adds to the ideal
//! picture. Each effect changes the image in place, drawing from a random
//! stream of its own (never the camera's, so that image noise does not shift
//! the drops of frames). That stream is a xoshiro256++ generator rather than
//! the ChaCha8 of the other streams: noise needs a 16-bit draw for each of the
//! 921 600 channels of a 640 x 480 frame, and ChaCha8 made that 0.65-1.1 ms of
//! a 3 ms frame against xoshiro256++'s 0.26 ms (docs/measurements/rendered-noise.md).
//!
//! `camera.intensity_noise`: the read noise, zero-mean Gaussian noise of that
//! standard deviation added to every 8-bit channel of every pixel, rounded and
//! clamped, seeded from the run's seed.
//!
//! `camera.full_well_e` and `camera.gain_e_per_dn`: shot noise. The rendered
//! value `d` (DN) of a channel is the mean signal; the sensor counts
//! `N ~ Poisson(d g)` electrons (`g` the gain, e-/DN), at most the full well,
//! and reads `N / g` plus the read noise, rounded. From 30 expected electrons
//! on, the Poisson count is drawn as its normal approximation (its skewness
//! `1 / sqrt(30)` = 0.18 and falling), combined with the read noise into one
//! Gaussian of variance `d / g + sigma_read^2`; below, it is drawn exactly.
//!
//! The lens and the exposure (motion blur, defocus, vignetting) come before
//! these, in [`super::formation`]. Not built: a rolling shutter (every row is
//! exposed over the same window, a global shutter).

use rand::{RngCore, SeedableRng};
use rand_distr::{Distribution, Poisson};
use rand_xoshiro::Xoshiro256PlusPlus;
use servo_geometry::statistics::normal_quantile;
use servo_scenario::{CameraConfig, Config, ShotNoise};
use servo_vision::{channel, RgbImage};

/// The generator of the image effects' noise.
pub type NoiseRng = Xoshiro256PlusPlus;

/// An effect on a rendered image.
pub trait ImageEffect: dyn_clone::DynClone + Send {
    /// Changes `image` in place.
    fn apply(&mut self, image: &mut RgbImage);
}

dyn_clone::clone_trait_object!(ImageEffect);

/// The effects a scenario's `[camera]` table enables, drawing from `stream`.
pub fn of_camera(camera: &CameraConfig, stream: NoiseRng) -> Vec<Box<dyn ImageEffect>> {
    let mut effects: Vec<Box<dyn ImageEffect>> = Vec::new();
    match camera.shot_noise {
        Some(shot) => effects.push(Box::new(SensorNoise::new(
            shot,
            camera.intensity_noise,
            stream,
        ))),
        None if camera.intensity_noise > 0.0 => effects.push(Box::new(IntensityNoise::new(
            camera.intensity_noise,
            stream,
        ))),
        None => {}
    }
    effects
}

/// The image effects' random stream of a scenario: its own, so that the
/// noise of the image does not shift the camera's drops.
pub fn stream_of(config: &Config) -> NoiseRng {
    NoiseRng::seed_from_u64(config.seed ^ 0x0069_6d61_6765)
}

/// Entries of the noise table: the inverse normal CDF at `(k + 0.5) / 2^16`.
const NOISE_TABLE: usize = 1 << 16;

/// Gaussian noise on 8-bit channels, by table: each 16-bit uniform draw picks
/// a quantile of the standard normal (exact to the table's resolution, tails cut
/// at 4.3 sigma). A channel holds a whole number, so rounding `c + z` is adding
/// `round(z)`: the table holds the rounded values.
#[derive(Clone)]
pub struct IntensityNoise {
    /// `round(sigma * Phi^-1((k + 0.5) / 2^16))`: indexed by any `u16`.
    table: Box<[i16; NOISE_TABLE]>,
    draws: ChannelDraws,
}

/// A 16-bit uniform draw a channel: each 64-bit output of one stream gives
/// four consecutive channels theirs, low bits first.
#[derive(Clone)]
struct ChannelDraws {
    rng: NoiseRng,
}

impl ChannelDraws {
    fn new(rng: NoiseRng) -> Self {
        Self { rng }
    }

    /// Calls `read(channel, draw, stream)` for every channel of `data`, in
    /// order; `stream` is the same generator, for a channel that needs more
    /// than its draw (it then draws between two groups' outputs).
    fn each(&mut self, data: &mut [u8], mut read: impl FnMut(&mut u8, u16, &mut NoiseRng)) {
        let mut groups = data.chunks_exact_mut(4);
        for group in &mut groups {
            let bits = self.rng.next_u64();
            for (i, c) in group.iter_mut().enumerate() {
                read(c, (bits >> (16 * i)) as u16, &mut self.rng);
            }
        }
        let rest = groups.into_remainder();
        if !rest.is_empty() {
            let bits = self.rng.next_u64();
            for (i, c) in rest.iter_mut().enumerate() {
                read(c, (bits >> (16 * i)) as u16, &mut self.rng);
            }
        }
    }
}

impl IntensityNoise {
    /// Noise of standard deviation `sigma` (8-bit units), drawn from `rng`.
    pub fn new(sigma: f64, rng: NoiseRng) -> Self {
        let table = Box::new(std::array::from_fn(|k| {
            let z = sigma * normal_quantile((k as f64 + 0.5) / NOISE_TABLE as f64);
            z.round().clamp(-255.0, 255.0) as i16
        }));
        Self {
            table,
            draws: ChannelDraws::new(rng),
        }
    }
}

impl ImageEffect for IntensityNoise {
    fn apply(&mut self, image: &mut RgbImage) {
        let table = &*self.table;
        self.draws.each(&mut image.data, |c, k, _| {
            *c = (i16::from(*c) + table[usize::from(k)]).clamp(0, 255) as u8;
        });
    }
}

/// Expected electrons from which the Poisson count is drawn as its normal
/// approximation.
const NORMAL_FROM_ELECTRONS: f64 = 30.0;

/// Shot noise and read noise (see the module docs), drawn as
/// [`IntensityNoise`] draws; a channel counted exactly draws its Poisson
/// count from the stream between two groups' draws.
#[derive(Clone)]
pub struct SensorNoise {
    /// Standard normal quantiles at `(k + 0.5) / 2^16`.
    quantiles: Vec<f32>,
    reading: Reading,
    draws: ChannelDraws,
}

/// How a channel is read: per 8-bit value `d`, the standard deviation
/// `sqrt(d / g + sigma_read^2)` of its reading, or the exact Poisson count
/// where `d g` is below [`NORMAL_FROM_ELECTRONS`].
#[derive(Clone)]
struct Reading {
    /// Per value `d`: the reading's standard deviation, or `None` where the
    /// count is drawn exactly.
    sigma: [Option<f32>; 256],
    gain_e_per_dn: f64,
    read_sigma: f64,
    /// The largest reading: the full well over the gain, at most 255.
    saturation_dn: f64,
}

impl Reading {
    /// The reading of one channel of mean value `d`, `z` its standard
    /// normal draw (the whole reading's, or the read noise's).
    fn read(&self, d: u8, z: f32, rng: &mut NoiseRng) -> u8 {
        let value = match self.sigma[usize::from(d)] {
            Some(sigma) => f64::from(f32::from(d) + sigma * z),
            None => {
                let mean_e = f64::from(d) * self.gain_e_per_dn;
                let electrons = if mean_e > 0.0 {
                    Poisson::new(mean_e)
                        .expect("a positive finite mean")
                        .sample(rng)
                } else {
                    0.0
                };
                electrons / self.gain_e_per_dn + self.read_sigma * f64::from(z)
            }
        };
        channel(value.min(self.saturation_dn))
    }
}

impl SensorNoise {
    /// The noise of a sensor with `shot` statistics and read noise
    /// `read_sigma` (DN), drawn from `rng`.
    pub fn new(shot: ShotNoise, read_sigma: f64, rng: NoiseRng) -> Self {
        let g = shot.gain_e_per_dn;
        let sigma = std::array::from_fn(|d| {
            let d = d as f64;
            (d * g >= NORMAL_FROM_ELECTRONS)
                .then(|| (d / g + read_sigma * read_sigma).sqrt() as f32)
        });
        Self {
            quantiles: (0..NOISE_TABLE)
                .map(|k| normal_quantile((k as f64 + 0.5) / NOISE_TABLE as f64) as f32)
                .collect(),
            reading: Reading {
                sigma,
                gain_e_per_dn: g,
                read_sigma,
                saturation_dn: (shot.full_well_e / g).min(255.0),
            },
            draws: ChannelDraws::new(rng),
        }
    }
}

impl ImageEffect for SensorNoise {
    fn apply(&mut self, image: &mut RgbImage) {
        let (quantiles, reading) = (&self.quantiles, &self.reading);
        self.draws.each(&mut image.data, |c, k, rng| {
            *c = reading.read(*c, quantiles[usize::from(k)], rng);
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(width: usize, height: usize, value: u8) -> RgbImage {
        RgbImage {
            width,
            height,
            data: vec![value; 3 * width * height],
        }
    }

    /// Mean and variance of every channel of a flat `value` image after `effect`.
    fn moments(effect: &mut dyn ImageEffect, value: u8) -> (f64, f64) {
        let mut image = flat(640, 480, value);
        effect.apply(&mut image);
        let n = image.data.len() as f64;
        let mean = image.data.iter().map(|&c| f64::from(c)).sum::<f64>() / n;
        let variance = image
            .data
            .iter()
            .map(|&c| (f64::from(c) - mean).powi(2))
            .sum::<f64>()
            / n;
        (mean, variance)
    }

    fn stream(seed: u64) -> NoiseRng {
        NoiseRng::seed_from_u64(seed)
    }

    /// Asserts `effect` on a flat `value` image keeps the mean (within
    /// `mean_tolerance`) and gives `variance` (within 2%).
    fn assert_moments(effect: &mut dyn ImageEffect, value: u8, mean_tolerance: f64, variance: f64) {
        let (mean, measured) = moments(effect, value);
        assert!(
            (mean - f64::from(value)).abs() < mean_tolerance,
            "{value}: mean {mean}"
        );
        assert!(
            (measured / variance - 1.0).abs() < 0.02,
            "{value}: variance {measured}, expected {variance}"
        );
    }

    // Tolerances: 921 600 samples a flat image, so the mean's standard error
    // is under 0.01 DN and the variance's relative one sqrt(2 / n) = 0.15%;
    // 0.03 DN and 2% are about 4 and 13 of them (the variance of a rounded
    // Gaussian differs from sigma^2 + 1/12 by well under 1% from sigma = 1 on).

    #[test]
    fn read_noise_has_its_standard_deviation() {
        assert_moments(
            &mut IntensityNoise::new(3.0, stream(1)),
            100,
            0.03,
            9.0 + 1.0 / 12.0,
        );
    }

    #[test]
    fn neighbouring_channels_draw_independent_noise() {
        // Four channels share one 64-bit output: a draw reused among them would
        // correlate neighbours. The correlation's standard error at 921 599
        // pairs is 1 / sqrt(n) = 0.001, so 0.01 is 10 of them.
        let mut image = flat(640, 480, 100);
        IntensityNoise::new(3.0, stream(6)).apply(&mut image);
        let noise: Vec<f64> = image.data.iter().map(|&c| f64::from(c) - 100.0).collect();
        let variance = noise.iter().map(|z| z * z).sum::<f64>() / noise.len() as f64;
        for lag in 1..=4 {
            let pairs = noise.len() - lag;
            let covariance: f64 =
                (0..pairs).map(|i| noise[i] * noise[i + lag]).sum::<f64>() / pairs as f64;
            let correlation = covariance / variance;
            assert!(
                correlation.abs() < 0.01,
                "lag {lag}: correlation {correlation}"
            );
        }
    }

    #[test]
    fn shot_noise_grows_with_the_signal_and_adds_to_the_read_noise() {
        let shot = ShotNoise {
            full_well_e: 10_000.0,
            gain_e_per_dn: 10.0,
        };
        for value in [20u8, 100, 200] {
            let expected = f64::from(value) / 10.0 + 4.0 + 1.0 / 12.0;
            assert_moments(
                &mut SensorNoise::new(shot, 2.0, stream(2)),
                value,
                0.03,
                expected,
            );
        }
    }

    #[test]
    fn few_electrons_are_counted_exactly() {
        // 0.5 e-/DN: a value of 40 DN holds 20 electrons, drawn as a Poisson
        // count (below the normal approximation's 30) and read as 2 DN each:
        // variance 20 / 0.5^2 = 80 DN^2, whole readings (no rounding noise).
        let shot = ShotNoise {
            full_well_e: 127.5,
            gain_e_per_dn: 0.5,
        };
        let mut noise = SensorNoise::new(shot, 0.0, stream(3));
        assert!(noise.reading.sigma[40].is_none() && noise.reading.sigma[60].is_some());
        assert_moments(&mut noise, 40, 0.05, 80.0);
    }

    #[test]
    fn the_full_well_saturates_the_reading() {
        // 5 000 e- at 40 e-/DN: nothing reads above 125 DN.
        let shot = ShotNoise {
            full_well_e: 5_000.0,
            gain_e_per_dn: 40.0,
        };
        let mut image = flat(64, 48, 200);
        SensorNoise::new(shot, 1.0, stream(4)).apply(&mut image);
        assert!(image.data.iter().all(|&c| c == 125));
        let mut dark = flat(64, 48, 0);
        SensorNoise::new(shot, 0.0, stream(5)).apply(&mut dark);
        assert!(
            dark.data.iter().all(|&c| c == 0),
            "no signal, no read noise: black"
        );
    }
}
