//! How the image forms beyond the pinhole, between the renderer's view of an
//! instant and the sensor's noise ([`super::image_effects`]): the
//! [`Imager`] of a rendered camera.
//!
//! 1. **Exposure** (`camera.exposure_s`): the image integrates the scene over
//!    the exposure that ends at the capture. The run hands the sensor every
//!    physics state of that window ([`Exposure::during`]); the imager renders
//!    `n` sub-frames at the window's `n` equal slices' midpoints, poses
//!    interpolated between physics states (translation linearly, rotation by
//!    slerp), and averages them. `n` grows with the image motion: the plate's
//!    corners may move at most [`SUBFRAME_STEP_PX`] between sub-frames, up
//!    to [`MAX_SUBFRAMES`] (a blur longer than 8 px is then sampled more
//!    coarsely). A camera at rest renders once.
//! 2. **Defocus** (`camera.aperture_mm`, `camera.focus_distance_m`): a thin
//!    lens images a point at depth `z` as a disc of diameter
//!    `c = fx * aperture * |1/z - 1/focus|` pixels (the focal length's
//!    share of the distance `focus` neglected), from the depth at each
//!    pixel's own ray, so a tilted plate blurs more where it is farther from
//!    focus; [`servo_vision::blur`] draws it (a box of the disc's variance,
//!    constant cost in the blur). Diameters are capped at [`MAX_BLUR_PX`].
//! 3. **Vignetting** (`camera.corner_illumination`): the image is multiplied
//!    by `1 - (1 - corner) (r / r_max)^2`, `r` the distance from the
//!    principal point and `r_max` its largest value at a pixel centre.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector2};
use servo_scenario::{Config, Defocus};
use servo_vision::blur::blur_by_discs;
use servo_vision::RgbImage;

use super::image_effects::{self, ImageEffect};
use super::interface::{ExposedInstant, Exposure};
use crate::sensor::link_shapes::LinkShapes;
use crate::sensor::render::{CameraRenderer, RenderError};

/// The largest motion of the plate's image between two sub-frames, px.
pub const SUBFRAME_STEP_PX: f64 = 0.5;
/// Sub-frames an exposure is rendered in at most.
pub const MAX_SUBFRAMES: usize = 16;
/// The largest defocus blur diameter drawn, px.
pub const MAX_BLUR_PX: f64 = 48.0;

/// A rendered camera's imaging chain: the scene over the exposure, the lens,
/// then the sensor's effects. A clone is the same chain in the same state
/// (its effects' random streams included).
#[derive(Clone)]
pub struct Imager {
    renderer: CameraRenderer,
    links: LinkShapes,
    exposure_s: f64,
    defocus: Option<Defocus>,
    /// Per pixel, row-major, in units of 2^-16; empty without vignetting.
    vignetting: Vec<u32>,
    effects: Vec<Box<dyn ImageEffect>>,
}

impl Imager {
    /// The chain of `config`'s camera (`[camera]` and `[lighting]`) seeing
    /// `links`, its effects drawing from the scenario's image stream.
    pub fn for_scenario(config: &Config, links: LinkShapes) -> Result<Self, RenderError> {
        let renderer = CameraRenderer::for_scenario(config)?;
        let formation = &config.camera.formation;
        let vignetting = vignetting_gains(&renderer, formation.corner_illumination);
        Ok(Self {
            renderer,
            links,
            exposure_s: formation.exposure_s,
            defocus: formation.defocus,
            vignetting,
            effects: image_effects::of_camera(&config.camera, image_effects::stream_of(config)),
        })
    }

    /// The renderer (the instant's view).
    pub fn renderer(&self) -> &CameraRenderer {
        &self.renderer
    }

    /// The links it draws.
    pub fn links(&self) -> &LinkShapes {
        &self.links
    }

    /// The image the sensor reads out for `exposure`: motion blur, defocus,
    /// vignetting, then the effects (noise), in order.
    pub fn image(&mut self, exposure: &Exposure<'_>) -> RgbImage {
        let end = ExposedInstant {
            time_s: exposure.capture_time_s,
            camera_pose: exposure.camera_pose,
            link_poses: exposure.link_poses.to_vec(),
        };
        self.formed(&end, exposure.during)
    }

    /// The image of a still camera at `camera_pose` (world) with the links at
    /// `link_poses`: no motion blur, the rest of the chain as in a run.
    pub fn still(
        &mut self,
        camera_pose: &Isometry3<f64>,
        link_poses: &[(usize, Isometry3<f64>)],
    ) -> RgbImage {
        let end = ExposedInstant {
            time_s: 0.0,
            camera_pose: *camera_pose,
            link_poses: link_poses.to_vec(),
        };
        self.formed(&end, &[])
    }

    /// The chain for the exposure that ends in `end` after the states `during`.
    fn formed(&mut self, end: &ExposedInstant, during: &[ExposedInstant]) -> RgbImage {
        let mut image = self.exposed(end, during);
        if let Some(defocus) = &self.defocus {
            let depth = self
                .renderer
                .depth(&end.camera_pose, &self.links.at(&end.link_poses));
            let fx = self.renderer.camera().intrinsics().fx();
            image = defocused(&image, &depth, defocus, fx);
        }
        if !self.vignetting.is_empty() {
            // In fixed point: the gain within 2^-16, the product rounded half up.
            for (pixel, gain) in image.data.chunks_exact_mut(3).zip(&self.vignetting) {
                for c in pixel {
                    *c = ((u32::from(*c) * gain + (1 << 15)) >> 16) as u8;
                }
            }
        }
        for effect in &mut self.effects {
            effect.apply(&mut image);
        }
        image
    }

    /// The scene integrated over the exposure (module docs, 1).
    fn exposed(&self, end: &ExposedInstant, during: &[ExposedInstant]) -> RgbImage {
        let start_s = end.time_s - self.exposure_s;
        let at_start = match during.first() {
            Some(first) if self.exposure_s > 0.0 => {
                interpolated(during, end, start_s.max(first.time_s))
            }
            _ => return self.render(end),
        };
        let shift = self.plate_shift_px(&at_start.camera_pose, &end.camera_pose);
        let subframes = ((shift / SUBFRAME_STEP_PX).ceil() as usize).clamp(1, MAX_SUBFRAMES);
        if subframes == 1 {
            return self.render(end);
        }
        let slice = self.exposure_s / subframes as f64;
        let mut sum = vec![0u16; 3 * self.renderer.width() * self.renderer.height()];
        for k in 0..subframes {
            let instant = interpolated(during, end, start_s + (k as f64 + 0.5) * slice);
            for (total, c) in sum.iter_mut().zip(self.render(&instant).data) {
                *total += u16::from(c);
            }
        }
        let n = subframes as u16;
        RgbImage {
            width: self.renderer.width(),
            height: self.renderer.height(),
            data: sum.iter().map(|&s| ((s + n / 2) / n) as u8).collect(),
        }
    }

    fn render(&self, instant: &ExposedInstant) -> RgbImage {
        self.renderer
            .render(&instant.camera_pose, &self.links.at(&instant.link_poses))
    }

    /// The largest image motion of the plate's corners between two camera
    /// poses (world), px, through the true camera; infinite where a corner
    /// is behind either.
    fn plate_shift_px(&self, from: &Isometry3<f64>, to: &Isometry3<f64>) -> f64 {
        let camera = self.renderer.camera();
        let half = self.renderer.plate().size / 2.0;
        let pixel = |pose: &Isometry3<f64>, corner: &Point3<f64>| {
            let p = pose.inverse() * (self.renderer.plate_pose() * corner);
            (p.z > 0.0).then(|| camera.normalized_to_pixel(&(p.coords.xy() / p.z)))
        };
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .iter()
            .map(|&(sx, sy)| {
                let corner = Point3::new(sx * half.x, sy * half.y, 0.0);
                match (pixel(from, &corner), pixel(to, &corner)) {
                    (Some(a), Some(b)) => (a - b).norm(),
                    _ => f64::INFINITY,
                }
            })
            .fold(0.0, f64::max)
    }
}

/// The state at `time_s`, interpolated between the physics states `during`
/// (oldest first) and `end` (the capture), clamped to their span.
fn interpolated(during: &[ExposedInstant], end: &ExposedInstant, time_s: f64) -> ExposedInstant {
    let states: Vec<&ExposedInstant> = during.iter().chain(std::iter::once(end)).collect();
    let after = states
        .iter()
        .position(|s| s.time_s >= time_s)
        .unwrap_or(states.len() - 1);
    if after == 0 {
        return states[0].clone();
    }
    let (a, b) = (states[after - 1], states[after]);
    let t = ((time_s - a.time_s) / (b.time_s - a.time_s)).clamp(0.0, 1.0);
    let blend = |p: &Isometry3<f64>, q: &Isometry3<f64>| {
        Isometry3::from_parts(
            p.translation.vector.lerp(&q.translation.vector, t).into(),
            UnitQuaternion::slerp(&p.rotation, &q.rotation, t),
        )
    };
    ExposedInstant {
        time_s,
        camera_pose: blend(&a.camera_pose, &b.camera_pose),
        link_poses: a
            .link_poses
            .iter()
            .zip(&b.link_poses)
            .map(|((link, p), (_, q))| (*link, blend(p, q)))
            .collect(),
    }
}

/// Per pixel, the vignetting gain (module docs, 3) in units of 2^-16, at
/// most 2^16; empty for `corner = 1`.
fn vignetting_gains(renderer: &CameraRenderer, corner: f64) -> Vec<u32> {
    if corner >= 1.0 {
        return Vec::new();
    }
    let (w, h) = (renderer.width(), renderer.height());
    let intrinsics = renderer.camera().intrinsics();
    let centre = Vector2::new(intrinsics.cx(), intrinsics.cy());
    let squared = |i: usize, j: usize| (Vector2::new(i as f64, j as f64) - centre).norm_squared();
    let farthest = [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)]
        .iter()
        .map(|&(i, j)| squared(i, j))
        .fold(0.0, f64::max);
    (0..h)
        .flat_map(|j| (0..w).map(move |i| (i, j)))
        .map(|(i, j)| {
            let gain = 1.0 - (1.0 - corner) * squared(i, j) / farthest;
            (gain * 65536.0).round() as u32
        })
        .collect()
}

/// `image` blurred by `defocus` at each pixel's `depth` (module docs, 2).
pub fn defocused(image: &RgbImage, depth: &[f32], defocus: &Defocus, fx_px: f64) -> RgbImage {
    let inverse_focus = 1.0 / defocus.focus_distance_m;
    let diameters: Vec<f32> = depth
        .iter()
        .map(|&z| {
            let c = fx_px * defocus.aperture_m * (1.0 / f64::from(z) - inverse_focus).abs();
            c.min(MAX_BLUR_PX) as f32
        })
        .collect();
    blur_by_discs(image, &diameters)
}

#[cfg(test)]
mod formation_tests;
