//! Effects on projected points: what a feature detector's output suffers on
//! a real camera. Each effect is applied to every seen feature's pixel, in the
//! order of the list, drawing from the camera's random stream
//! ([`super::CameraStream`]); only enabled effects are in the list, so an
//! effect that is off draws nothing.

use nalgebra::Vector2;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use servo_scenario::Imperfections;

/// An effect on one measured pixel.
pub trait PointEffect: dyn_clone::DynClone + Send {
    /// The pixel after the effect.
    fn apply(&mut self, pixel: Vector2<f64>, stream: &mut ChaCha8Rng) -> Vector2<f64>;
}

dyn_clone::clone_trait_object!(PointEffect);

/// Zero-mean Gaussian noise of a standard deviation, px, per coordinate.
#[derive(Clone)]
pub struct PixelNoise(Normal<f64>);

impl PixelNoise {
    /// Noise of `sigma_px` (finite, > 0 by the scenario's validation).
    pub fn new(sigma_px: f64) -> Self {
        Self(Normal::new(0.0, sigma_px).expect("a finite non-negative standard deviation"))
    }
}

impl PointEffect for PixelNoise {
    fn apply(&mut self, pixel: Vector2<f64>, stream: &mut ChaCha8Rng) -> Vector2<f64> {
        pixel + Vector2::new(self.0.sample(stream), self.0.sample(stream))
    }
}

/// With a probability, the pixel is displaced uniformly within a disc (a
/// mismatched detection).
#[derive(Clone)]
pub struct Outliers {
    /// Probability per feature and frame.
    pub probability: f64,
    /// Radius of the displacement disc, px.
    pub radius_px: f64,
}

impl PointEffect for Outliers {
    fn apply(&mut self, pixel: Vector2<f64>, stream: &mut ChaCha8Rng) -> Vector2<f64> {
        if stream.random::<f64>() >= self.probability {
            return pixel;
        }
        let angle = stream.random_range(0.0..std::f64::consts::TAU);
        // Uniform in the disc: radius ~ sqrt(u).
        let radius = self.radius_px * stream.random::<f64>().sqrt();
        pixel + Vector2::new(angle.cos(), angle.sin()) * radius
    }
}

/// Rounding to whole pixels.
#[derive(Clone)]
pub struct Quantize;

impl PointEffect for Quantize {
    fn apply(&mut self, pixel: Vector2<f64>, _stream: &mut ChaCha8Rng) -> Vector2<f64> {
        pixel.map(f64::round)
    }
}

/// The effects a scenario's `[camera]` table enables, in their order: noise,
/// outliers, quantization.
pub fn of_imperfections(imperfections: &Imperfections) -> Vec<Box<dyn PointEffect>> {
    let mut effects: Vec<Box<dyn PointEffect>> = Vec::new();
    if imperfections.noise_px > 0.0 {
        effects.push(Box::new(PixelNoise::new(imperfections.noise_px)));
    }
    if imperfections.outlier_probability > 0.0 {
        effects.push(Box::new(Outliers {
            probability: imperfections.outlier_probability,
            radius_px: imperfections.outlier_px,
        }));
    }
    if imperfections.quantize {
        effects.push(Box::new(Quantize));
    }
    effects
}
