//! A deterministic, coverage-weighted renderer of the marker plate: an 8-bit RGB
//! image of a planar plate carrying coloured discs, seen by a [`CameraModel`]
//! (pinhole and lens), for tests, tables and the simulator's plate layer (which
//! draws the links occluding the plate on top).
//!
//! How a pixel is made (no ray casting):
//! 1. The [`Renderer`] undistorts the rays of all pixel CORNERS once per camera
//!    (`(W + 1) x (H + 1)` Newton solves at construction, none per frame).
//! 2. Per frame, a ray `m = (x, y, 1)` meets the plate plane `z = 0` where the
//!    plane-induced homography `M` (from the camera pose; eqs. 9-13 are the same
//!    map between two views) sends it: `(X w, Y w, w) = M m`, with `w > 0` exactly
//!    when the intersection is in front of the camera. Per pixel: `M` at its 4
//!    corners.
//! 3. A pixel whose corner quadrilateral lies wholly inside one region (a disc,
//!    the bare plate, or off the plate) takes that colour. A pixel straddling an
//!    edge is supersampled on an `N x N` grid: the sample's homogeneous plate
//!    point is the bilinear interpolation of the 4 corners' (exact for the pinhole,
//!    within `1e-4 px` for realistic lenses), and the pixel is the mean colour of its
//!    samples, rounded to 8 bits. Coverage is thus quantized to `1 / N^2`.
//!
//! Colours mix linearly in the stored values (no gamma), which is what the
//! detector's coverage estimate assumes. Discs are painted in their order (a later
//! disc covers an earlier one); the plate's back side (camera at `z < 0` of the
//! plate) shows the plate colour without discs. Rows are independent:
//! [`PlateScene::render_rows`] renders any band of rows, so callers may split a
//! frame across threads; the output does not depend on the split.

use nalgebra::{Isometry3, Matrix3, Vector2, Vector3};

use crate::detect::ImageView;
use crate::CameraModel;

/// Boundary samples per disc for its image-space bounding box.
const BOUND_SAMPLES: usize = 64;
/// Margin added to a disc's bounding box, px: half a pixel of footprint plus the
/// chord sagitta of the 64-gon (0.0012 of the image radius) with room to spare.
const BOUND_MARGIN_PX: f64 = 2.0;

/// Why a renderer or a scene could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RasterError {
    /// Image size of zero.
    #[error("image size {width} x {height}; allowed: both >= 1")]
    EmptyImage {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
    },
    /// Supersampling factor out of range.
    #[error("samples_per_axis = {0}; allowed: 1 to 64")]
    Samples(usize),
    /// The plate description is unusable.
    #[error("plate: {0}")]
    Plate(String),
    /// A pose that is not finite.
    #[error("camera pose is not finite")]
    NonFinitePose,
}

/// A filled disc on the plate's marker face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// Centre `(x, y)` on the plate (plate frame, `z = 0`), m.
    pub centre: Vector2<f64>,
    /// Radius, m.
    pub radius: f64,
    /// Fill colour, RGB8.
    pub colour: [u8; 3],
}

/// The plate: a rectangle centred on the plate frame's origin in its `z = 0` plane
/// (the target frame of DESIGN.md: `z` along the normal of the marker face).
#[derive(Debug, Clone, PartialEq)]
pub struct Plate {
    /// Side lengths along plate `x` and `y`, m.
    pub size: Vector2<f64>,
    /// Plate colour, RGB8 (neutral for the detector: `r = g = b`).
    pub colour: [u8; 3],
    /// The discs, painted in this order.
    pub discs: Vec<Disc>,
}

impl Plate {
    /// Sizes and radii finite and `> 0`, centres finite.
    fn validate(&self) -> Result<(), RasterError> {
        if !(self.size.x > 0.0 && self.size.y > 0.0 && self.size.iter().all(|s| s.is_finite())) {
            return Err(RasterError::Plate(format!(
                "size ({}, {}) m; allowed: finite and > 0",
                self.size.x, self.size.y
            )));
        }
        for (k, disc) in self.discs.iter().enumerate() {
            if !(disc.radius > 0.0
                && disc.radius.is_finite()
                && disc.centre.iter().all(|c| c.is_finite()))
            {
                return Err(RasterError::Plate(format!(
                    "disc {k}: centre ({}, {}) m, radius {} m; allowed: finite centre, finite radius > 0",
                    disc.centre.x, disc.centre.y, disc.radius
                )));
            }
        }
        Ok(())
    }
}

/// Renderer settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// `N`: an edge pixel is sampled on an `N x N` grid (1 to 64; default 8).
    pub samples_per_axis: usize,
    /// Colour where no plate is seen, RGB8 (neutral for the detector).
    pub background: [u8; 3],
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            samples_per_axis: 8,
            background: [40, 40, 40],
        }
    }
}

/// An owned RGB8 image, row-major, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `3 * width * height` bytes, row-major, RGB.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// The image as the detector's input.
    pub fn view(&self) -> ImageView<'_> {
        ImageView::new(self.width, self.height, &self.data).expect("sized at construction")
    }
}

/// A camera and image size, with the undistorted rays of every pixel corner.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: CameraModel,
    width: usize,
    height: usize,
    options: RenderOptions,
    /// `(W + 1) x (H + 1)` corner rays `(x, y)` (row-major); NaN where the lens
    /// images no ray of its invertible region.
    corners: Vec<Vector2<f64>>,
}

impl Renderer {
    /// A renderer of `width x height` images through `camera`. Undistorts the
    /// rays of the `(W + 1) (H + 1)` pixel corners (pixel `(i, j)` spans
    /// `[i - 0.5, i + 0.5] x [j - 0.5, j + 0.5]`, the [`crate::camera`] convention).
    ///
    /// # Example
    ///
    /// ```
    /// use nalgebra::{Isometry3, Vector2, Vector3};
    /// use servo_vision::raster::{Disc, Plate, RenderOptions, Renderer};
    /// use servo_vision::{CameraModel, Intrinsics};
    ///
    /// let camera = CameraModel::pinhole(Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap());
    /// let renderer = Renderer::new(camera, 640, 480, RenderOptions::default()).unwrap();
    /// let plate = Plate {
    ///     size: Vector2::new(0.3, 0.3),
    ///     colour: [230, 230, 230],
    ///     discs: vec![Disc { centre: Vector2::zeros(), radius: 0.01, colour: [200, 40, 40] }],
    /// };
    /// // Facing the marker face from 0.5 m: camera z along -plate z, camera y along -plate y.
    /// let pose = Isometry3::new(Vector3::new(0.0, 0.0, 0.5), Vector3::new(std::f64::consts::PI, 0.0, 0.0));
    /// let image = renderer.scene(&plate, &pose).unwrap().render();
    /// let centre = 3 * (240 * 640 + 320);
    /// assert_eq!(&image.data[centre..centre + 3], &[200, 40, 40]);
    /// ```
    pub fn new(
        camera: CameraModel,
        width: usize,
        height: usize,
        options: RenderOptions,
    ) -> Result<Self, RasterError> {
        if width == 0 || height == 0 {
            return Err(RasterError::EmptyImage { width, height });
        }
        if !(1..=64).contains(&options.samples_per_axis) {
            return Err(RasterError::Samples(options.samples_per_axis));
        }
        let mut corners = Vec::with_capacity((width + 1) * (height + 1));
        for j in 0..=height {
            for i in 0..=width {
                let pixel = Vector2::new(i as f64 - 0.5, j as f64 - 0.5);
                corners.push(
                    camera
                        .pixel_to_normalized(&pixel)
                        .unwrap_or(Vector2::new(f64::NAN, f64::NAN)),
                );
            }
        }
        Ok(Self {
            camera,
            width,
            height,
            options,
            corners,
        })
    }

    /// The camera.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// Image columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The plate seen from `camera_pose`, the camera frame's pose in the plate frame
    /// (it maps camera coordinates to plate coordinates), ready to render.
    pub fn scene<'a>(
        &'a self,
        plate: &'a Plate,
        camera_pose: &Isometry3<f64>,
    ) -> Result<PlateScene<'a>, RasterError> {
        plate.validate()?;
        let o = camera_pose.translation.vector;
        let r = camera_pose.rotation.to_rotation_matrix().into_inner();
        if !(o.iter().all(|c| c.is_finite()) && r.iter().all(|c| c.is_finite())) {
            return Err(RasterError::NonFinitePose);
        }
        // Rows of M: o_x r3 - o_z r1, o_y r3 - o_z r2, r3, times -sign(o_z) so that
        // w > 0 exactly when the ray meets the plane in front of the camera.
        let (r1, r2, r3) = (
            r.row(0).into_owned(),
            r.row(1).into_owned(),
            r.row(2).into_owned(),
        );
        let sign = if o.z > 0.0 {
            -1.0
        } else if o.z < 0.0 {
            1.0
        } else {
            0.0
        };
        let to_plate = Matrix3::from_rows(&[r3 * o.x - r1 * o.z, r3 * o.y - r2 * o.z, r3]) * sign;
        let front = o.z > 0.0;
        let discs = if front {
            plate
                .discs
                .iter()
                .map(|disc| self.disc_bounds(camera_pose, disc))
                .collect()
        } else {
            Vec::new()
        };
        Ok(PlateScene {
            renderer: self,
            plate,
            to_plate,
            camera_height: o.z.abs(),
            half_size: plate.size / 2.0,
            discs,
        })
    }

    /// Pixel rows and columns a disc may touch: the bounding box of its projected
    /// boundary plus [`BOUND_MARGIN_PX`]; the whole image when part of the boundary
    /// is behind the camera or outside the lens's invertible region.
    fn disc_bounds(&self, camera_pose: &Isometry3<f64>, disc: &Disc) -> DiscBounds {
        let whole = DiscBounds {
            rows: (0, self.height - 1),
            columns: (0, self.width - 1),
        };
        let (mut low, mut high) = (
            Vector2::repeat(f64::INFINITY),
            Vector2::repeat(-f64::INFINITY),
        );
        for k in 0..BOUND_SAMPLES {
            let theta = std::f64::consts::TAU * k as f64 / BOUND_SAMPLES as f64;
            let on_plate = disc.centre + disc.radius * Vector2::new(theta.cos(), theta.sin());
            let point = camera_pose
                .inverse_transform_point(&on_plate.push(0.0).into())
                .coords;
            if !(point.z > 0.0
                && self
                    .camera
                    .distortion()
                    .is_invertible_at(&(point.xy() / point.z)))
            {
                return whole;
            }
            let pixel = self.camera.project(&point).expect("in front");
            low = low.inf(&pixel);
            high = high.sup(&pixel);
        }
        let span = |lo: f64, hi: f64, size: usize| {
            let first = (lo - BOUND_MARGIN_PX).floor().max(0.0);
            let last = (hi + BOUND_MARGIN_PX).ceil().min(size as f64 - 1.0);
            if first > last {
                (1, 0)
            } else {
                (first as usize, last as usize)
            }
        };
        DiscBounds {
            rows: span(low.y, high.y, self.height),
            columns: span(low.x, high.x, self.width),
        }
    }
}

/// Inclusive pixel ranges a disc may touch (`first > last` when none).
#[derive(Debug, Clone, Copy)]
struct DiscBounds {
    rows: (usize, usize),
    columns: (usize, usize),
}

impl DiscBounds {
    fn has_row(&self, j: usize) -> bool {
        self.rows.0 <= j && j <= self.rows.1
    }
    fn has_column(&self, i: usize) -> bool {
        self.columns.0 <= i && i <= self.columns.1
    }
}

/// [`Corner::outside`] bit: the corner's ray misses the plane (or has no ray).
const BEHIND: u8 = 1 << 4;

/// A pixel corner on the plate: `M m`, its plate point, and which of the plate's
/// edges `-x, +x, -y, +y` (bits 0-3) it lies beyond, or [`BEHIND`].
#[derive(Debug, Clone, Copy)]
struct Corner {
    h: Vector3<f64>,
    p: Vector2<f64>,
    outside: u8,
}

/// What covers a whole pixel, or that it needs samples.
enum Cover {
    Background,
    Plate,
    Disc(usize),
    Mixed,
}

/// A plate seen from one camera pose: renders rows of the image.
#[derive(Debug, Clone)]
pub struct PlateScene<'a> {
    renderer: &'a Renderer,
    plate: &'a Plate,
    /// `M`: homogeneous ray `(x, y, 1)` to `(X w, Y w, w)` on the plate.
    to_plate: Matrix3<f64>,
    /// `|o_z|`, the camera's distance from the plate plane; depth is `|o_z| / w`.
    camera_height: f64,
    half_size: Vector2<f64>,
    /// Empty when the camera sees the plate's back.
    discs: Vec<DiscBounds>,
}

impl PlateScene<'_> {
    /// The whole image.
    pub fn render(&self) -> RgbImage {
        let (width, height) = (self.renderer.width, self.renderer.height);
        let mut data = vec![0; 3 * width * height];
        self.render_rows(0, &mut data);
        RgbImage {
            width,
            height,
            data,
        }
    }

    /// Renders rows `first_row ..` into `out`, `3 * width` bytes per row (as many
    /// rows as `out` holds). Any split of a frame into bands gives the same bytes.
    ///
    /// # Panics
    ///
    /// If `out` is not a whole number of rows or runs past the last row.
    pub fn render_rows(&self, first_row: usize, out: &mut [u8]) {
        let width = self.renderer.width;
        let stride = 3 * width;
        assert!(
            out.len().is_multiple_of(stride),
            "out holds {} bytes, not whole rows of {stride}",
            out.len()
        );
        let rows = out.len() / stride;
        assert!(
            first_row + rows <= self.renderer.height,
            "rows past the image"
        );
        let mut top = self.corner_row(first_row);
        let mut candidates = Vec::with_capacity(self.discs.len());
        let mut near = Vec::with_capacity(self.discs.len());
        for (row, pixels) in out.chunks_exact_mut(stride).enumerate() {
            let j = first_row + row;
            let bottom = self.corner_row(j + 1);
            candidates.clear();
            candidates.extend((0..self.discs.len()).filter(|&k| self.discs[k].has_row(j)));
            for (i, pixel) in pixels.chunks_exact_mut(3).enumerate() {
                let quad = [&top[i], &top[i + 1], &bottom[i], &bottom[i + 1]];
                near.clear();
                near.extend(
                    candidates
                        .iter()
                        .copied()
                        .filter(|&k| self.discs[k].has_column(i)),
                );
                let colour = match self.cover(&quad, &near) {
                    Cover::Background => self.renderer.options.background,
                    Cover::Plate => self.plate.colour,
                    Cover::Disc(k) => self.plate.discs[k].colour,
                    Cover::Mixed => self.supersample(&quad, &near),
                };
                pixel.copy_from_slice(&colour);
            }
            top = bottom;
        }
    }

    /// Per-pixel depth (camera `z`, m) of the plate at the pixel centres,
    /// row-major; `f32::INFINITY` where no plate is seen.
    pub fn depth(&self) -> Vec<f32> {
        let (width, height) = (self.renderer.width, self.renderer.height);
        let mut depth = Vec::with_capacity(width * height);
        let mut top = self.corner_row(0);
        for j in 0..height {
            let bottom = self.corner_row(j + 1);
            for i in 0..width {
                let h = (top[i].h + top[i + 1].h + bottom[i].h + bottom[i + 1].h) / 4.0;
                depth.push(if self.on_plate(&h) {
                    (self.camera_height / h.z) as f32
                } else {
                    f32::INFINITY
                });
            }
            top = bottom;
        }
        depth
    }

    /// The corners of row `j` (corner `(i, j)` at pixel `(i - 0.5, j - 0.5)`).
    fn corner_row(&self, j: usize) -> Vec<Corner> {
        let width = self.renderer.width;
        let half = self.half_size;
        self.renderer.corners[j * (width + 1)..(j + 1) * (width + 1)]
            .iter()
            .map(|m| {
                let h = self.to_plate * m.push(1.0);
                let p = Vector2::new(h.x / h.z, h.y / h.z);
                let outside = if h.z > 0.0 {
                    u8::from(p.x < -half.x)
                        | u8::from(p.x > half.x) << 1
                        | u8::from(p.y < -half.y) << 2
                        | u8::from(p.y > half.y) << 3
                } else {
                    BEHIND
                };
                Corner { h, p, outside }
            })
            .collect()
    }

    /// Is the homogeneous plate point `(X w, Y w, w)` in front and on the plate?
    fn on_plate(&self, h: &Vector3<f64>) -> bool {
        h.z > 0.0 && (h.x / h.z).abs() <= self.half_size.x && (h.y / h.z).abs() <= self.half_size.y
    }

    /// Classifies a pixel by its corners' plate points (the pixel's footprint lies in
    /// their convex hull: the samples interpolate them, and `M` keeps lines straight).
    fn cover(&self, quad: &[&Corner; 4], near: &[usize]) -> Cover {
        let any = quad.iter().fold(0, |acc, c| acc | c.outside);
        if any != 0 {
            let all = quad.iter().fold(!0, |acc, c| acc & c.outside);
            // All four beyond one edge of the plate (and in front): off the plate.
            return if any & BEHIND == 0 && all != 0 {
                Cover::Background
            } else {
                Cover::Mixed
            };
        }
        if near.is_empty() {
            return Cover::Plate;
        }
        let centre = quad.iter().map(|c| c.p).sum::<Vector2<f64>>() / 4.0;
        let reach = quad
            .iter()
            .map(|c| (c.p - centre).norm())
            .fold(0.0, f64::max);
        let mut cover = Cover::Plate;
        for &k in near {
            let disc = &self.plate.discs[k];
            let distance = (centre - disc.centre).norm();
            if distance + reach <= disc.radius {
                cover = Cover::Disc(k);
            } else if distance - reach < disc.radius {
                return Cover::Mixed;
            }
        }
        cover
    }

    /// The mean colour of an `N x N` grid of samples in the pixel, rounded.
    fn supersample(&self, quad: &[&Corner; 4], near: &[usize]) -> [u8; 3] {
        let n = self.renderer.options.samples_per_axis;
        let mut sum = [0u32; 3];
        for b in 0..n {
            let t = (b as f64 + 0.5) / n as f64;
            let left = quad[0].h * (1.0 - t) + quad[2].h * t;
            let right = quad[1].h * (1.0 - t) + quad[3].h * t;
            for a in 0..n {
                let s = (a as f64 + 0.5) / n as f64;
                let h = left * (1.0 - s) + right * s;
                let colour = if self.on_plate(&h) {
                    let p = Vector2::new(h.x / h.z, h.y / h.z);
                    near.iter()
                        .rev()
                        .map(|&k| &self.plate.discs[k])
                        .find(|disc| (p - disc.centre).norm_squared() <= disc.radius * disc.radius)
                        .map_or(self.plate.colour, |disc| disc.colour)
                } else {
                    self.renderer.options.background
                };
                for (total, c) in sum.iter_mut().zip(colour) {
                    *total += u32::from(c);
                }
            }
        }
        let count = (n * n) as u32;
        sum.map(|total| ((2 * total + count) / (2 * count)) as u8)
    }
}
