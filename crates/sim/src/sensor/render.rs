//! The camera's view of the world: an RGB8 image and a depth image from the
//! TRUE camera pose, through the TRUE camera model (intrinsics, Brown-Conrady
//! lens, resolution), of the target plate with its marker discs and of the
//! arm's links.
//!
//! How a frame is made (deterministic; every row independent of the others):
//! 1. The plate and its discs come from the vision crate's coverage-weighted
//!    renderer ([`servo_vision::raster`]): the plate is intersected analytically
//!    through the plane-induced homography, never ray cast, and disc edges are
//!    supersampled so that sub-pixel centroids are possible.
//! 2. The links are the query structure built once per tick,
//!    [`PosedLinks`] ([`crate::sensor::link_shapes`]): the parry shape of every link at
//!    the pose the world reports, with its world bounding box. Each box is clipped to the space in front of the camera and
//!    projected to a rectangle of normalized image coordinates (the projection of
//!    a convex polytope lies in the hull of its vertices' projections), and a ray
//!    is cast only through pixels whose centre ray falls in one of these
//!    rectangles. A hit nearer than the plate along the same ray paints the pixel
//!    with the link's URDF colour under simple shading (ambient plus Lambert
//!    towards the camera); link edges get one sample per pixel (no
//!    anti-aliasing: a marker a link cuts is partly hidden anyway).
//! 3. Under a `[lighting]` table the plate's pixels are multiplied by the
//!    light at the point their ray meets ([`CameraRenderer::lit_by`]):
//!    ambient, a distant light and a light at the camera, whose `cos / r^2`
//!    varies the plate's grey across the image. The links keep their shading.
//! 4. The shapes are [`LinkShapes::seen_by_camera`]: the links' visual
//!    geometry where it is loaded, else their collision shapes, in the visual's
//!    material colour (grey without one), without the camera's own body.
//!
//! The same [`PosedLinks`] answers the occlusion rays of the projected feature
//! mode ([`PosedLinks::segment_blocked`]), so both feature modes see the same
//! occluders.

use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use parry3d_f64::query::Ray;
use servo_scenario::Lighting;
use servo_vision::apriltag::{tag36h11_cells, AprilTagError, TAG36H11_BLACK_WIDTH};
use servo_vision::perspective::{projected_disc, DiscInCamera, ProjectedDisc};
use servo_vision::raster::{Disc, Plate, RasterError, RenderOptions, Renderer, Tag};
use servo_vision::{channel, CameraModel, RgbImage, PALETTE};

use crate::convert;
#[cfg(doc)]
use crate::sensor::link_shapes::LinkShapes;
use crate::sensor::link_shapes::{PosedLinks, ShapeError};

/// Light reaching a surface facing away from the camera, as a fraction of its colour.
const AMBIENT: f64 = 0.35;
/// Added for a surface facing the camera: `AMBIENT + DIFFUSE |n . d|`.
const DIFFUSE: f64 = 0.65;
/// Bounding boxes are clipped to `z >= NEAR_M` in the camera frame.
const NEAR_M: f64 = 1e-3;
/// The plate's colour (neutral, as the detector requires).
pub const PLATE_COLOUR: [u8; 3] = [225, 225, 225];
/// Where neither plate nor link is seen (neutral).
pub const BACKGROUND: [u8; 3] = [40, 40, 40];
/// A tag's black cells (printed black reflects a little); its white cells are
/// the plate's.
pub const TAG_BLACK: [u8; 3] = [25, 25, 25];

/// Why a renderer could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// The plate renderer refused the camera or the plate.
    #[error("camera view: {0}")]
    Raster(#[from] RasterError),
    /// A link's geometry cannot be drawn.
    #[error(transparent)]
    Shape(#[from] ShapeError),
    /// A tag the family does not have.
    #[error("target tags: {0}")]
    Tag(#[from] AprilTagError),
    /// More markers than palette colours.
    #[error("{count} markers; the palette identifies at most {max}")]
    TooManyMarkers {
        /// Markers asked for.
        count: usize,
        /// `PALETTE.len()`.
        max: usize,
    },
}

/// The camera's renderer: the plate layer and the pixel-centre rays, built once
/// per run for the true camera model and resolution.
#[derive(Clone)]
pub struct CameraRenderer {
    plate_renderer: Renderer,
    plate: Plate,
    /// The target frame in the world.
    plate_pose: Isometry3<f64>,
    /// Undistorted normalized coordinates of every pixel centre, row-major; NaN
    /// where the lens images no ray.
    rays: Vec<Vector2<f64>>,
    /// Per row: the range of its rays' `y`, and whether its rays' `x` increase
    /// along the row (then a column range is found by bisection).
    rows: Vec<RowRays>,
    /// How the plate is lit; evenly, at its own colour, without.
    lighting: Option<Lighting>,
}

#[derive(Debug, Clone, Copy)]
struct RowRays {
    y_min: f64,
    y_max: f64,
    x_increasing: bool,
}

/// A shape's footprint this frame: a rectangle of normalized coordinates.
struct Footprint {
    item: usize,
    low: Vector2<f64>,
    high: Vector2<f64>,
}

impl CameraRenderer {
    /// The renderer of a scenario's camera: the true model and resolution, the
    /// target plate with a disc of `target.marker_radius_m` at each feature,
    /// or its tags (`target.markers = "apriltag"`), under its lighting.
    pub fn for_scenario(config: &servo_scenario::Config) -> Result<Self, RenderError> {
        let (c, t) = (&config.camera, &config.target);
        let discs: Vec<Vector2<f64>> = match &t.tags {
            None => t.features.iter().map(|f| f.xy()).collect(),
            Some(_) => Vec::new(),
        };
        let mut renderer = Self::new(
            c.model(),
            c.width_px as usize,
            c.height_px as usize,
            t.pose,
            t.size_m,
            &discs,
            t.marker_radius_m,
        )?
        .lit_by(config.lighting);
        if let Some(layout) = &t.tags {
            renderer.plate.tags = layout
                .tags
                .iter()
                .map(|&(id, centre)| {
                    Ok(Tag {
                        centre,
                        cell: layout.side_m / TAG36H11_BLACK_WIDTH as f64,
                        cells: tag36h11_cells(id)?,
                        white: PLATE_COLOUR,
                        black: TAG_BLACK,
                    })
                })
                .collect::<Result<_, AprilTagError>>()?;
        }
        Ok(renderer)
    }

    /// The same renderer with the plate under `lighting` (`None`: evenly lit).
    pub fn lit_by(self, lighting: Option<Lighting>) -> Self {
        Self { lighting, ..self }
    }

    /// A renderer of `width x height` images through the true `camera`, of a
    /// square plate of side `plate_size_m` at `plate_pose` (the target frame in
    /// the world, z out of the marker face) carrying one disc of `marker_radius_m`
    /// at each of `markers` (target frame), marker `k` in `PALETTE[k]`.
    pub fn new(
        camera: CameraModel,
        width: usize,
        height: usize,
        plate_pose: Isometry3<f64>,
        plate_size_m: f64,
        markers: &[Vector2<f64>],
        marker_radius_m: f64,
    ) -> Result<Self, RenderError> {
        if markers.len() > PALETTE.len() {
            return Err(RenderError::TooManyMarkers {
                count: markers.len(),
                max: PALETTE.len(),
            });
        }
        let options = RenderOptions {
            background: BACKGROUND,
            ..RenderOptions::default()
        };
        let plate_renderer = Renderer::new(camera, width, height, options)?;
        let plate = Plate {
            size: Vector2::repeat(plate_size_m),
            colour: PLATE_COLOUR,
            discs: markers
                .iter()
                .zip(PALETTE)
                .map(|(centre, colour)| Disc {
                    centre: *centre,
                    radius: marker_radius_m,
                    colour,
                })
                .collect(),
            tags: Vec::new(),
        };
        let mut rays = Vec::with_capacity(width * height);
        let mut rows = Vec::with_capacity(height);
        for j in 0..height {
            let start = rays.len();
            for i in 0..width {
                let pixel = Vector2::new(i as f64, j as f64);
                rays.push(
                    camera
                        .pixel_to_normalized(&pixel)
                        .unwrap_or(Vector2::repeat(f64::NAN)),
                );
            }
            let row = &rays[start..];
            rows.push(RowRays {
                y_min: row.iter().map(|m| m.y).fold(f64::INFINITY, f64::min),
                y_max: row.iter().map(|m| m.y).fold(f64::NEG_INFINITY, f64::max),
                x_increasing: row.windows(2).all(|w| w[0].x < w[1].x),
            });
        }
        Ok(Self {
            plate_renderer,
            plate,
            plate_pose,
            rays,
            rows,
            lighting: None,
        })
    }

    /// Image columns.
    pub fn width(&self) -> usize {
        self.plate_renderer.width()
    }

    /// Image rows.
    pub fn height(&self) -> usize {
        self.plate_renderer.height()
    }

    /// The true camera model.
    pub fn camera(&self) -> &CameraModel {
        self.plate_renderer.camera()
    }

    /// The plate as drawn (its discs in marker order).
    pub fn plate(&self) -> &Plate {
        &self.plate
    }

    /// The target frame in the world.
    pub fn plate_pose(&self) -> &Isometry3<f64> {
        &self.plate_pose
    }

    /// Each marker's true image area, px^2, with the camera at `camera_in_plate`
    /// (its pose in the target frame), through the true lens; the smallest
    /// positive area for a disc that does not project. The truth: for teaching
    /// and for benchmarks, never for the loop (`sensor::rendered_camera`, "Expected areas").
    pub fn true_areas_px(&self, camera_in_plate: &Isometry3<f64>) -> Vec<f64> {
        self.projected_discs(camera_in_plate)
            .map(|p| p.map_or(f64::MIN_POSITIVE, |p| p.area_px))
            .collect()
    }

    /// Each disc's exact image through the true lens (`None`: it does not
    /// project), the camera at `camera_in_plate`.
    fn projected_discs<'a>(
        &'a self,
        camera_in_plate: &'a Isometry3<f64>,
    ) -> impl Iterator<Item = Option<ProjectedDisc>> + 'a {
        self.plate.discs.iter().map(move |disc| {
            let seen = DiscInCamera::seen_from(camera_in_plate, &disc.centre, disc.radius);
            projected_disc(self.camera(), &seen)
        })
    }

    /// The exact pixel of plate point `p` (target frame) with the camera at
    /// `camera_in_plate`, through the true lens; `None` behind the camera or
    /// beyond the lens's invertible region. The truth, for checking detectors.
    pub fn true_pixel(
        &self,
        camera_in_plate: &Isometry3<f64>,
        p: &Vector3<f64>,
    ) -> Option<Vector2<f64>> {
        let point = camera_in_plate
            .inverse_transform_point(&Point3::from(*p))
            .coords;
        let m = point.xy() / point.z;
        (point.z > 0.0 && self.camera().distortion().is_invertible_at(&m))
            .then(|| self.camera().normalized_to_pixel(&m))
    }

    /// Each marker's exact image centroid, px, with the camera at
    /// `camera_in_plate`, through the true lens, as if no link hid it; `None`
    /// for a disc that does not project. The truth, for checking detectors.
    pub fn true_centroids_px(&self, camera_in_plate: &Isometry3<f64>) -> Vec<Option<Vector2<f64>>> {
        self.projected_discs(camera_in_plate)
            .map(|p| p.map(|p| p.centroid_px))
            .collect()
    }

    /// The RGB image seen from `camera_pose` (world) with `links` in the scene.
    pub fn render(&self, camera_pose: &Isometry3<f64>, links: &PosedLinks<'_>) -> RgbImage {
        let in_plate = self.plate_pose.inverse() * camera_pose;
        let mut image = self
            .plate_renderer
            .scene(&self.plate, &in_plate)
            .expect("plate validated at construction, poses from the world are finite")
            .render();
        if let Some(lighting) = &self.lighting {
            self.light_plate(&mut image, &in_plate, lighting);
        }
        self.link_pixels(camera_pose, links, |pixel, hit| {
            let k = 3 * pixel;
            let shade = AMBIENT + DIFFUSE * hit.facing;
            for (c, value) in image.data[k..k + 3].iter_mut().zip(hit.colour) {
                *c = channel(255.0 * value * shade);
            }
        });
        image
    }

    /// Multiplies every pixel whose ray meets the plate by the light at that
    /// point: `ambient + directional max(0, -n . l) + camera_light cos(i) / r^2`
    /// (`l` the distant light's direction, `r` the distance to the camera,
    /// `i` the incidence there), saturating at 255. With the camera at
    /// `in_plate` (target frame, the plate's normal `z`), `cos(i) / r^2` is
    /// `z_c / r^3`.
    fn light_plate(&self, image: &mut RgbImage, in_plate: &Isometry3<f64>, lighting: &Lighting) {
        let origin = in_plate.translation.vector;
        if origin.z <= 0.0 {
            return; // the marker face is not seen
        }
        let rotation = in_plate.rotation.to_rotation_matrix();
        let travel = self.plate_pose.rotation.inverse() * lighting.directional_direction.as_ref();
        let even = lighting.ambient + lighting.directional * (-travel.z).max(0.0);
        let half = self.plate.size / 2.0;
        for (pixel, m) in image.data.chunks_exact_mut(3).zip(&self.rays) {
            let direction = rotation * m.push(1.0);
            if direction.z.is_nan() || direction.z >= 0.0 {
                continue; // away from the plate, or a ray the lens does not image
            }
            let depth = -origin.z / direction.z;
            let point = origin.xy() + direction.xy() * depth;
            if point.x.abs() > half.x || point.y.abs() > half.y {
                continue;
            }
            let distance = depth * (m.norm_squared() + 1.0).sqrt();
            let factor = even + lighting.camera_light * origin.z / distance.powi(3);
            for c in pixel {
                *c = channel(f64::from(*c) * factor);
            }
        }
    }

    /// Depth (camera z, m) at every pixel centre, row-major: the nearer of the
    /// plate and the links; `f32::INFINITY` where neither is seen.
    pub fn depth(&self, camera_pose: &Isometry3<f64>, links: &PosedLinks<'_>) -> Vec<f32> {
        let in_plate = self.plate_pose.inverse() * camera_pose;
        let mut depth: Vec<f32> = self
            .rays
            .iter()
            .map(|m| {
                self.plate_depth(&in_plate, m)
                    .map_or(f32::INFINITY, |z| z as f32)
            })
            .collect();
        self.link_pixels(camera_pose, links, |pixel, hit| {
            depth[pixel] = hit.depth as f32;
        });
        depth
    }

    /// Depth of the plate's marker face along the pixel ray `m`, when it is
    /// seen there, the camera at `in_plate` (its pose in the target frame).
    fn plate_depth(&self, in_plate: &Isometry3<f64>, m: &Vector2<f64>) -> Option<f64> {
        let origin = in_plate.translation.vector;
        let direction = in_plate.rotation * m.push(1.0);
        if !(origin.z > 0.0 && direction.z < 0.0) {
            return None;
        }
        let z = -origin.z / direction.z;
        let point = origin + direction * z;
        let half = self.plate.size / 2.0;
        (point.x.abs() <= half.x && point.y.abs() <= half.y).then_some(z)
    }

    /// Calls `paint(pixel index, hit)` for every pixel where a link is the nearest
    /// surface (nearer than the plate).
    fn link_pixels(
        &self,
        camera_pose: &Isometry3<f64>,
        links: &PosedLinks<'_>,
        mut paint: impl FnMut(usize, LinkHit),
    ) {
        let footprints = self.footprints(camera_pose, links);
        if footprints.is_empty() {
            return;
        }
        let width = self.width();
        let origin = convert::vector(&camera_pose.translation.vector);
        let rotation = camera_pose.rotation;
        let in_plate = self.plate_pose.inverse() * camera_pose;
        let mut active: Vec<&Footprint> = Vec::with_capacity(footprints.len());
        for (j, row) in self.rows.iter().enumerate() {
            active.clear();
            active.extend(
                footprints
                    .iter()
                    .filter(|f| f.low.y <= row.y_max && f.high.y >= row.y_min),
            );
            if active.is_empty() {
                continue;
            }
            let rays = &self.rays[j * width..(j + 1) * width];
            let (mut first, mut last) = (width, 0);
            for f in &active {
                let (a, b) = if row.x_increasing {
                    (
                        rays.partition_point(|m| m.x < f.low.x),
                        rays.partition_point(|m| m.x <= f.high.x),
                    )
                } else {
                    (0, width)
                };
                first = first.min(a);
                last = last.max(b);
            }
            let end = last.min(width);
            for (i, &m) in rays.iter().enumerate().take(end).skip(first) {
                let mut nearest: Option<LinkHit> = None;
                for f in &active {
                    if !(m.x >= f.low.x && m.x <= f.high.x && m.y >= f.low.y && m.y <= f.high.y) {
                        continue;
                    }
                    let item = &links.items()[f.item];
                    let direction = rotation * m.push(1.0);
                    let ray = Ray::new(origin, convert::vector(&direction));
                    let limit = nearest.as_ref().map_or(f64::MAX, |h| h.depth);
                    if let Some(hit) = item.cast(&ray, limit) {
                        nearest = Some(LinkHit {
                            depth: hit.time_of_impact,
                            facing: hit.normal.dot(&direction.normalize()).abs().min(1.0),
                            colour: item.colour,
                        });
                    }
                }
                if let Some(hit) = nearest {
                    let behind_plate = self
                        .plate_depth(&in_plate, &m)
                        .is_some_and(|z| z <= hit.depth);
                    if !behind_plate {
                        paint(j * width + i, hit);
                    }
                }
            }
        }
    }

    /// Each link shape's rectangle of normalized coordinates this frame: its world
    /// box clipped to `z >= NEAR_M` (camera frame), its vertices projected.
    fn footprints(&self, camera_pose: &Isometry3<f64>, links: &PosedLinks<'_>) -> Vec<Footprint> {
        let to_camera = camera_pose.inverse();
        links
            .items()
            .iter()
            .enumerate()
            .filter_map(|(item, posed)| {
                let world = posed.aabb.vertices();
                let corners: Vec<Vector3<f64>> = world
                    .iter()
                    .map(|v| (to_camera * Point3::new(v.x, v.y, v.z)).coords)
                    .collect();
                let mut points: Vec<Vector3<f64>> =
                    corners.iter().filter(|c| c.z >= NEAR_M).copied().collect();
                if points.is_empty() {
                    return None;
                }
                if points.len() < corners.len() {
                    // Where the box's edges cross the near plane (an edge joins
                    // two corners that differ in one world coordinate).
                    for a in 0..8 {
                        for b in a + 1..8 {
                            let (p, q) = (corners[a], corners[b]);
                            let differing = (0..3).filter(|&k| world[a][k] != world[b][k]).count();
                            let edge = differing == 1;
                            if edge && (p.z - NEAR_M) * (q.z - NEAR_M) < 0.0 {
                                let t = (NEAR_M - p.z) / (q.z - p.z);
                                points.push(p + (q - p) * t);
                            }
                        }
                    }
                }
                let (mut low, mut high) = (
                    Vector2::repeat(f64::INFINITY),
                    Vector2::repeat(f64::NEG_INFINITY),
                );
                for p in &points {
                    let m = p.xy() / p.z;
                    low = low.inf(&m);
                    high = high.sup(&m);
                }
                Some(Footprint { item, low, high })
            })
            .collect()
    }
}

/// A link seen at a pixel.
struct LinkHit {
    /// Camera z of the hit, m (the ray's direction has camera z = 1).
    depth: f64,
    /// `|n . d|`, 1 facing the camera.
    facing: f64,
    colour: [f64; 3],
}

#[cfg(test)]
mod render_tests;
