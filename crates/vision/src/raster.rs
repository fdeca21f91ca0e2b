//! A deterministic, coverage-weighted renderer of the marker plate: an 8-bit RGB
//! image of a planar plate carrying coloured discs and square tags of
//! black and white cells (fiducials such as AprilTags), seen by a [`CameraModel`]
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
//! 3. Flat fills first: the image is tiled in blocks of 8 x 8 pixels, and a
//!    block that provably lies wholly on the bare plate (no disc's bounds reach
//!    it) or wholly off it is filled without evaluating a corner. The proof is
//!    exact: in undistorted coordinates the plate's inside is the intersection of
//!    5 half-planes (`M m` is linear in the ray), a linear function over the
//!    bilinear patch of a block's 4 corner rays is bounded by its corner values,
//!    and each block stores at construction how far its true corner rays stray
//!    from that patch (zero for the pinhole), which widens the bounds. Every
//!    other pixel is classified by its own corners:
//!    a pixel whose corner quadrilateral lies wholly inside one region (a disc,
//!    one cell of a tag, the bare plate, or off the plate) takes that colour. A pixel straddling an
//!    edge is supersampled on an `N x N` grid: the sample's homogeneous plate
//!    point is the bilinear interpolation of the 4 corners' (exact for the pinhole,
//!    within `1e-4 px` for realistic lenses), and the pixel is the mean colour of its
//!    samples, rounded to 8 bits. Coverage is thus quantized to `1 / N^2`.
//!
//! Colours mix linearly in the stored values (no gamma), which is what the
//! detector's coverage estimate assumes. Discs are painted in their order (a later
//! disc covers an earlier one), then the tags; the plate's back side (camera at `z < 0` of the
//! plate) shows the plate colour without discs. Rows are independent:
//! [`PlateScene::render_rows`] renders any band of rows, so callers may split a
//! frame across threads; the output does not depend on the split.

use std::ops::Range;

use nalgebra::{Isometry3, Matrix3, Vector2, Vector3};

use crate::image::RgbImage;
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

/// A square fiducial (an AprilTag) on the plate's marker face: `width x width`
/// square cells, each white or black, its sides along plate `x` and `y`. Row 0
/// is the row at the largest plate `y` (the top of the image of a camera that
/// faces the plate upright, camera `y` along `-y`), column 0 at the smallest `x`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tag {
    /// Centre `(x, y)` on the plate, m.
    pub centre: Vector2<f64>,
    /// Side of one cell, m.
    pub cell: f64,
    /// The cells, row-major from row 0: `true` white.
    pub cells: TagCells,
    /// The colour of a white cell, RGB8.
    pub white: [u8; 3],
    /// The colour of a black cell, RGB8.
    pub black: [u8; 3],
}

/// A tag's cells: `width x width`, row-major, `true` white.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TagCells {
    /// Cells a side.
    pub width: usize,
    /// `width^2` cells, row 0 first.
    pub white: Vec<bool>,
}

impl Tag {
    /// Half the tag's side, m.
    fn half_side(&self) -> f64 {
        self.cell * self.cells.width as f64 / 2.0
    }

    /// The cell `(column, row)` (fractional) at plate point `p`.
    fn cell_coordinates(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let half = self.cells.width as f64 / 2.0;
        Vector2::new(
            (p.x - self.centre.x) / self.cell + half,
            half - (p.y - self.centre.y) / self.cell,
        )
    }

    /// The colour at cell coordinates `uv`, `None` off the tag.
    fn colour_at_cell(&self, uv: &Vector2<f64>) -> Option<[u8; 3]> {
        let width = self.cells.width as f64;
        if !(uv.x >= 0.0 && uv.x < width && uv.y >= 0.0 && uv.y < width) {
            return None;
        }
        let (u, v) = (uv.x as usize, uv.y as usize);
        Some(if self.cells.white[v * self.cells.width + u] {
            self.white
        } else {
            self.black
        })
    }

    /// The colour at plate point `p`, `None` off the tag.
    pub fn colour_at(&self, p: &Vector2<f64>) -> Option<[u8; 3]> {
        self.colour_at_cell(&self.cell_coordinates(p))
    }

    /// The four corners of the tag's outer square, plate frame.
    fn corners(&self) -> [Vector2<f64>; 4] {
        let h = self.half_side();
        [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)]
            .map(|(sx, sy)| self.centre + Vector2::new(sx * h, sy * h))
    }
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
    /// The tags, painted in this order after the discs.
    pub tags: Vec<Tag>,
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
        for (k, tag) in self.tags.iter().enumerate() {
            let cells = &tag.cells;
            if !(tag.cell > 0.0
                && tag.cell.is_finite()
                && tag.centre.iter().all(|c| c.is_finite())
                && cells.width > 0
                && cells.white.len() == cells.width * cells.width)
            {
                return Err(RasterError::Plate(format!(
                    "tag {k}: centre ({}, {}) m, cell {} m, {} cells for a width of {}; allowed: finite centre, finite cell > 0, width^2 cells",
                    tag.centre.x, tag.centre.y, tag.cell, cells.white.len(), cells.width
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

/// A camera and image size, with the undistorted rays of every pixel corner.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: CameraModel,
    width: usize,
    height: usize,
    options: RenderOptions,
    /// `(W + 1) x (H + 1)` corner rays `(x, y)` (row-major), as two arrays (the
    /// per-frame map over them vectorizes); NaN where the lens images no ray of
    /// its invertible region.
    corners_x: Vec<f64>,
    corners_y: Vec<f64>,
    /// `(a + 1/2) / N` for the `N` samples along a pixel side.
    sample_offsets: Vec<f64>,
    /// Blocks per image row.
    blocks_across: usize,
    /// The [`BLOCK`]-pixel tiles, row-major.
    blocks: Vec<BlockRays>,
}

/// Side of the flat-fill tiles, px.
const BLOCK: usize = 8;

/// A tile's corner rays and how far its pixel-corner rays stray from them.
#[derive(Debug, Clone, Copy)]
struct BlockRays {
    /// Rays `(x, y)` of its top-left, top-right, bottom-left, bottom-right corners.
    corners: [Vector2<f64>; 4],
    /// Largest distance of a pixel corner's ray from the bilinear interpolation of
    /// `corners`; infinite when a ray is missing.
    deviation: f64,
}

/// What covers a whole tile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum BlockCover {
    Plate,
    Background,
    /// Decided pixel by pixel.
    Mixed,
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
    ///     tags: Vec::new(),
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
        let mut corners_x = Vec::with_capacity((width + 1) * (height + 1));
        let mut corners_y = Vec::with_capacity((width + 1) * (height + 1));
        for j in 0..=height {
            for i in 0..=width {
                let pixel = Vector2::new(i as f64 - 0.5, j as f64 - 0.5);
                let m = camera
                    .pixel_to_normalized(&pixel)
                    .unwrap_or(Vector2::new(f64::NAN, f64::NAN));
                corners_x.push(m.x);
                corners_y.push(m.y);
            }
        }
        let ray = |i: usize, j: usize| {
            let k = j * (width + 1) + i;
            Vector2::new(corners_x[k], corners_y[k])
        };
        let (blocks_across, blocks_down) = (width.div_ceil(BLOCK), height.div_ceil(BLOCK));
        let mut blocks = Vec::with_capacity(blocks_across * blocks_down);
        for b in 0..blocks_down {
            let (j0, j1) = (b * BLOCK, ((b + 1) * BLOCK).min(height));
            for a in 0..blocks_across {
                let (i0, i1) = (a * BLOCK, ((a + 1) * BLOCK).min(width));
                let corners = [ray(i0, j0), ray(i1, j0), ray(i0, j1), ray(i1, j1)];
                let mut deviation = 0.0_f64;
                for j in j0..=j1 {
                    let t = (j - j0) as f64 / (j1 - j0) as f64;
                    let left = corners[0] * (1.0 - t) + corners[2] * t;
                    let right = corners[1] * (1.0 - t) + corners[3] * t;
                    for i in i0..=i1 {
                        let s = (i - i0) as f64 / (i1 - i0) as f64;
                        let d = (ray(i, j) - (left * (1.0 - s) + right * s)).norm();
                        // NaN (a missing ray) makes the tile undecidable.
                        deviation = if d.is_nan() {
                            f64::INFINITY
                        } else {
                            deviation.max(d)
                        };
                    }
                }
                blocks.push(BlockRays { corners, deviation });
            }
        }
        Ok(Self {
            camera,
            width,
            height,
            options,
            corners_x,
            corners_y,
            sample_offsets: (0..options.samples_per_axis)
                .map(|a| (a as f64 + 0.5) / options.samples_per_axis as f64)
                .collect(),
            blocks_across,
            blocks,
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
        let marks: Vec<MarkBounds> = if front {
            let discs = plate.discs.iter().map(|disc| {
                self.bounds(
                    camera_pose,
                    (0..BOUND_SAMPLES).map(|k| {
                        let theta = std::f64::consts::TAU * k as f64 / BOUND_SAMPLES as f64;
                        disc.centre + disc.radius * Vector2::new(theta.cos(), theta.sin())
                    }),
                )
            });
            let tags = plate.tags.iter().map(|tag| {
                let corners = tag.corners();
                let per_side = BOUND_SAMPLES / 4;
                self.bounds(
                    camera_pose,
                    (0..BOUND_SAMPLES).map(|k| {
                        let (side, t) = (k / per_side, (k % per_side) as f64 / per_side as f64);
                        corners[side] * (1.0 - t) + corners[(side + 1) % 4] * t
                    }),
                )
            });
            discs.chain(tags).collect()
        } else {
            Vec::new()
        };
        let half_size = plate.size / 2.0;
        let block_covers = self
            .blocks
            .iter()
            .enumerate()
            .map(|(k, block)| {
                let (a, b) = (k % self.blocks_across, k / self.blocks_across);
                let columns = (a * BLOCK, ((a + 1) * BLOCK).min(self.width) - 1);
                let rows = (b * BLOCK, ((b + 1) * BLOCK).min(self.height) - 1);
                let near_disc = marks.iter().any(|d: &MarkBounds| {
                    d.rows.0 <= rows.1
                        && rows.0 <= d.rows.1
                        && d.columns.0 <= columns.1
                        && columns.0 <= d.columns.1
                });
                match block.cover(&to_plate, &half_size) {
                    BlockCover::Plate if near_disc => BlockCover::Mixed,
                    cover => cover,
                }
            })
            .collect();
        Ok(PlateScene {
            renderer: self,
            plate,
            to_plate,
            camera_height: o.z.abs(),
            half_size,
            marks,
            block_covers,
        })
    }

    /// Pixel rows and columns a mark may touch: the bounding box of its
    /// projected `boundary` (plate points) plus [`BOUND_MARGIN_PX`]; the whole
    /// image when part of the boundary is behind the camera or outside the
    /// lens's invertible region.
    fn bounds(
        &self,
        camera_pose: &Isometry3<f64>,
        boundary: impl Iterator<Item = Vector2<f64>>,
    ) -> MarkBounds {
        let whole = MarkBounds {
            rows: (0, self.height - 1),
            columns: (0, self.width - 1),
        };
        let (mut low, mut high) = (
            Vector2::repeat(f64::INFINITY),
            Vector2::repeat(-f64::INFINITY),
        );
        for on_plate in boundary {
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
        MarkBounds {
            rows: span(low.y, high.y, self.height),
            columns: span(low.x, high.x, self.width),
        }
    }
}

impl BlockRays {
    /// Whether the tile is wholly on the plate, wholly off it, or neither, under
    /// `to_plate` (`M`) for a plate of half sides `half` (module docs, step 3).
    fn cover(&self, to_plate: &Matrix3<f64>, half: &Vector2<f64>) -> BlockCover {
        if !self.deviation.is_finite() {
            return BlockCover::Mixed;
        }
        let row = |k: usize| to_plate.row(k).transpose();
        let (hx, hy, w) = (row(0), row(1), row(2));
        // (min, max) of the linear function g(x, y) = g . (x, y, 1) over every
        // pixel corner of the tile, with a margin for round-off.
        let bounds = |g: Vector3<f64>| {
            let values = self.corners.map(|m| g.dot(&m.push(1.0)));
            let reach = g.xy().norm() * self.deviation + 1e-12 * g.abs().sum();
            let low = values.iter().copied().fold(f64::INFINITY, f64::min) - reach;
            let high = values.iter().copied().fold(f64::NEG_INFINITY, f64::max) + reach;
            (low, high)
        };
        // Inside: X >= -half_x, X <= half_x, Y >= -half_y, Y <= half_y, times w > 0.
        let edges = [
            bounds(hx + w * half.x),
            bounds(w * half.x - hx),
            bounds(hy + w * half.y),
            bounds(w * half.y - hy),
        ];
        let (front_low, front_high) = bounds(w);
        if front_low > 0.0 && edges.iter().all(|(low, _)| *low > 0.0) {
            BlockCover::Plate
        } else if front_high < 0.0 || (front_low > 0.0 && edges.iter().any(|(_, high)| *high < 0.0))
        {
            BlockCover::Background
        } else {
            BlockCover::Mixed
        }
    }
}

/// Inclusive pixel ranges a mark (disc or tag) may touch (`first > last`
/// when none).
#[derive(Debug, Clone, Copy)]
struct MarkBounds {
    rows: (usize, usize),
    columns: (usize, usize),
}

impl MarkBounds {
    fn has_row(&self, j: usize) -> bool {
        self.rows.0 <= j && j <= self.rows.1
    }
    fn has_column(&self, i: usize) -> bool {
        self.columns.0 <= i && i <= self.columns.1
    }
}

/// [`Corner::outside`] bit: the corner's ray misses the plane (or has no ray).
const BEHIND: u8 = 1 << 4;

/// A pixel corner on the plate: `M m`, and which of the plate's edges `-x, +x,
/// -y, +y` (bits 0-3) it lies beyond, or [`BEHIND`].
#[derive(Debug, Clone, Copy)]
struct Corner {
    h: Vector3<f64>,
    outside: u8,
}

/// One row of corners, as arrays.
#[derive(Debug, Clone)]
struct CornerRow {
    hx: Vec<f64>,
    hy: Vec<f64>,
    hz: Vec<f64>,
    outside: Vec<u8>,
}

impl CornerRow {
    /// A row of `width + 1` corners.
    fn new(width: usize) -> Self {
        Self {
            hx: vec![0.0; width + 1],
            hy: vec![0.0; width + 1],
            hz: vec![0.0; width + 1],
            outside: vec![0; width + 1],
        }
    }

    fn get(&self, i: usize) -> Corner {
        Corner {
            h: Vector3::new(self.hx[i], self.hy[i], self.hz[i]),
            outside: self.outside[i],
        }
    }
}

impl Corner {
    /// Its plate point (only for pixels near a disc: a division).
    fn p(&self) -> Vector2<f64> {
        Vector2::new(self.h.x / self.h.z, self.h.y / self.h.z)
    }
}

/// A disc or a tag of the plate.
enum Mark<'a> {
    Disc(&'a Disc),
    Tag(&'a Tag),
}

/// What covers a whole pixel, or that it needs samples.
enum Cover {
    Background,
    Plate,
    /// Wholly inside a disc, or inside one cell of a tag: its colour.
    Mark([u8; 3]),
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
    /// The discs' then the tags' bounds; empty when the camera sees the plate's back.
    marks: Vec<MarkBounds>,
    /// Per tile (row-major), what covers it.
    block_covers: Vec<BlockCover>,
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
        let (mut top, mut bottom) = (CornerRow::new(width), CornerRow::new(width));
        let mut candidates = Vec::with_capacity(self.marks.len());
        let mut near = Vec::with_capacity(self.marks.len());
        let across = self.renderer.blocks_across;
        for (row, pixels) in out.chunks_exact_mut(stride).enumerate() {
            let j = first_row + row;
            let covers = &self.block_covers[(j / BLOCK) * across..(j / BLOCK + 1) * across];
            candidates.clear();
            candidates.extend((0..self.marks.len()).filter(|&k| self.marks[k].has_row(j)));
            for (a, cover) in covers.iter().enumerate() {
                let columns = a * BLOCK..((a + 1) * BLOCK).min(width);
                let span = &mut pixels[3 * columns.start..3 * columns.end];
                let fill = match cover {
                    BlockCover::Plate => self.plate.colour,
                    BlockCover::Background => self.renderer.options.background,
                    BlockCover::Mixed => {
                        // Pixel by pixel, from the corners of these columns only.
                        // Within a tile row every row has the same mixed tiles,
                        // so the previous row's bottom corners are this row's top.
                        if row == 0 || j.is_multiple_of(BLOCK) {
                            self.corner_row(j, columns.start..=columns.end, &mut top);
                        }
                        self.corner_row(j + 1, columns.start..=columns.end, &mut bottom);
                        for (i, pixel) in columns.zip(span.chunks_exact_mut(3)) {
                            let quad =
                                [top.get(i), top.get(i + 1), bottom.get(i), bottom.get(i + 1)];
                            let any = quad.iter().fold(0, |acc, c| acc | c.outside);
                            near.clear();
                            near.extend(
                                candidates
                                    .iter()
                                    .copied()
                                    .filter(|&k| self.marks[k].has_column(i)),
                            );
                            let colour = match self.cover(&quad, any, &near) {
                                Cover::Background => self.renderer.options.background,
                                Cover::Plate => self.plate.colour,
                                Cover::Mark(colour) => colour,
                                Cover::Mixed => self.supersample(&quad, any, &near),
                            };
                            pixel.copy_from_slice(&colour);
                        }
                        continue;
                    }
                };
                for pixel in span.chunks_exact_mut(3) {
                    pixel.copy_from_slice(&fill);
                }
            }
            std::mem::swap(&mut top, &mut bottom);
        }
    }

    /// Per-pixel depth (camera `z`, m) of the plate at the pixel centres,
    /// row-major; `f32::INFINITY` where no plate is seen.
    pub fn depth(&self) -> Vec<f32> {
        let (width, height) = (self.renderer.width, self.renderer.height);
        let mut depth = Vec::with_capacity(width * height);
        let (mut top, mut bottom) = (CornerRow::new(width), CornerRow::new(width));
        self.corner_row(0, 0..=width, &mut top);
        for j in 0..height {
            self.corner_row(j + 1, 0..=width, &mut bottom);
            for i in 0..width {
                let h =
                    (top.get(i).h + top.get(i + 1).h + bottom.get(i).h + bottom.get(i + 1).h) / 4.0;
                depth.push(if self.on_plate(&h) {
                    (self.camera_height / h.z) as f32
                } else {
                    f32::INFINITY
                });
            }
            std::mem::swap(&mut top, &mut bottom);
        }
        depth
    }

    /// The corners `columns` of row `j` into the same entries of `out` (corner
    /// `(i, j)` at pixel `(i - 0.5, j - 0.5)`).
    fn corner_row(&self, j: usize, columns: std::ops::RangeInclusive<usize>, out: &mut CornerRow) {
        let start = j * (self.renderer.width + 1);
        let rays = (start + columns.start())..=(start + columns.end());
        let (xs, ys) = (
            &self.renderer.corners_x[rays.clone()],
            &self.renderer.corners_y[rays],
        );
        let m = &self.to_plate;
        let half = self.half_size;
        let hx = &mut out.hx[columns.clone()];
        let hy = &mut out.hy[columns.clone()];
        let hz = &mut out.hz[columns.clone()];
        let outside = &mut out.outside[columns];
        for k in 0..xs.len() {
            let (x, y) = (xs[k], ys[k]);
            hx[k] = m[(0, 0)] * x + m[(0, 1)] * y + m[(0, 2)];
            hy[k] = m[(1, 0)] * x + m[(1, 1)] * y + m[(1, 2)];
            hz[k] = m[(2, 0)] * x + m[(2, 1)] * y + m[(2, 2)];
            // X < -half_x is x < -half_x w for w > 0: no division.
            let (lx, ly) = (half.x * hz[k], half.y * hz[k]);
            let bits = u8::from(hx[k] < -lx)
                | u8::from(hx[k] > lx) << 1
                | u8::from(hy[k] < -ly) << 2
                | u8::from(hy[k] > ly) << 3;
            outside[k] = if hz[k] > 0.0 { bits } else { BEHIND };
        }
    }

    /// The samples `a` of one sample row, at `h = left (1 - s_a) + right s_a`, that
    /// are on the plate: an index range, since the plate's inside is convex (5
    /// half-spaces of `h`, module docs) and each constraint is linear in `s`.
    fn samples_on_plate(&self, left: &Vector3<f64>, right: &Vector3<f64>) -> Range<usize> {
        let n = self.renderer.options.samples_per_axis;
        let half = self.half_size;
        let mut range = 0..n;
        let constraints = [
            Vector3::new(1.0, 0.0, half.x),
            Vector3::new(-1.0, 0.0, half.x),
            Vector3::new(0.0, 1.0, half.y),
            Vector3::new(0.0, -1.0, half.y),
            Vector3::z(),
        ];
        for c in constraints {
            let (at_left, at_right) = (c.dot(left), c.dot(right));
            if !(at_left.is_finite() && at_right.is_finite()) {
                return 0..0;
            }
            // g(s) = g_l + (g_r - g_l) s >= 0; s_a = (a + 1/2) / n.
            let slope = at_right - at_left;
            if slope == 0.0 {
                if at_left < 0.0 || (at_left == 0.0 && c == Vector3::z()) {
                    return 0..0;
                }
                continue;
            }
            let root = n as f64 * (-at_left / slope) - 0.5;
            let clamp = |x: f64| x.clamp(0.0, n as f64) as usize;
            if slope > 0.0 {
                range.start = range.start.max(clamp(root.ceil()));
            } else {
                range.end = range.end.min(clamp(root.floor() + 1.0));
            }
        }
        if range.start > range.end {
            0..0
        } else {
            range
        }
    }

    /// Is the homogeneous plate point `(X w, Y w, w)` in front and on the plate?
    fn on_plate(&self, h: &Vector3<f64>) -> bool {
        h.z > 0.0 && h.x.abs() <= self.half_size.x * h.z && h.y.abs() <= self.half_size.y * h.z
    }

    /// Classifies a pixel by its corners' plate points (the pixel's footprint lies in
    /// their convex hull: the samples interpolate them, and `M` keeps lines straight).
    fn cover(&self, quad: &[Corner; 4], any: u8, near: &[usize]) -> Cover {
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
        let p = quad.map(|c| c.p());
        let centre = p.iter().sum::<Vector2<f64>>() / 4.0;
        let reach = p.iter().map(|p| (p - centre).norm()).fold(0.0, f64::max);
        let mut cover = Cover::Plate;
        for &k in near {
            match self.mark(k) {
                Mark::Disc(disc) => {
                    let distance = (centre - disc.centre).norm();
                    if distance + reach <= disc.radius {
                        cover = Cover::Mark(disc.colour);
                    } else if distance - reach < disc.radius {
                        return Cover::Mixed;
                    }
                }
                Mark::Tag(tag) => {
                    // The footprint's square of half side `reach`, in cells.
                    let (low, high) = (
                        tag.cell_coordinates(&(centre + Vector2::new(-reach, reach))),
                        tag.cell_coordinates(&(centre + Vector2::new(reach, -reach))),
                    );
                    let width = tag.cells.width as f64;
                    if high.x < 0.0 || high.y < 0.0 || low.x >= width || low.y >= width {
                        continue;
                    }
                    if low.x.floor() != high.x.floor() || low.y.floor() != high.y.floor() {
                        return Cover::Mixed;
                    }
                    match tag.colour_at_cell(&low) {
                        Some(colour) => cover = Cover::Mark(colour),
                        None => return Cover::Mixed,
                    }
                }
            }
        }
        cover
    }

    /// Mark `k`: the discs, then the tags.
    fn mark(&self, k: usize) -> Mark<'_> {
        let discs = &self.plate.discs;
        match discs.get(k) {
            Some(disc) => Mark::Disc(disc),
            None => Mark::Tag(&self.plate.tags[k - discs.len()]),
        }
    }

    /// The colour of the plate point `h` (homogeneous, in front and on the
    /// plate): that of the last of the `near` marks holding it, else the plate's.
    fn colour_at(&self, h: &Vector3<f64>, near: &[usize]) -> [u8; 3] {
        near.iter()
            .rev()
            .find_map(|&k| match self.mark(k) {
                // |p - c|^2 <= r^2 with p = (X, Y) = h_xy / w, times w^2 > 0.
                Mark::Disc(disc) => ((h.xy() - disc.centre * h.z).norm_squared()
                    <= disc.radius * disc.radius * h.z * h.z)
                    .then_some(disc.colour),
                Mark::Tag(tag) => tag.colour_at(&Vector2::new(h.x / h.z, h.y / h.z)),
            })
            .unwrap_or(self.plate.colour)
    }

    /// The mean colour of an `N x N` grid of samples in the pixel, rounded; `any`
    /// is the union of the corners' [`Corner::outside`] bits (none: every sample is
    /// on the plate, the corners' hull being on it).
    fn supersample(&self, quad: &[Corner; 4], any: u8, near: &[usize]) -> [u8; 3] {
        let n = self.renderer.options.samples_per_axis;
        let offsets = &self.renderer.sample_offsets;
        let mut sum = [0u32; 3];
        let mut add = |colour: [u8; 3], count: usize| {
            for (total, c) in sum.iter_mut().zip(colour) {
                *total += u32::from(c) * count as u32;
            }
        };
        for &t in offsets {
            let left = quad[0].h * (1.0 - t) + quad[2].h * t;
            let right = quad[1].h * (1.0 - t) + quad[3].h * t;
            let on_plate = if any == 0 {
                0..n
            } else {
                self.samples_on_plate(&left, &right)
            };
            add(self.renderer.options.background, n - on_plate.len());
            if near.is_empty() {
                add(self.plate.colour, on_plate.len());
                continue;
            }
            for &s in &offsets[on_plate] {
                let h = left * (1.0 - s) + right * s;
                add(self.colour_at(&h, near), 1);
            }
        }
        let count = (n * n) as u32;
        sum.map(|total| ((2 * total + count) / (2 * count)) as u8)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Distortion, Intrinsics};

    /// Every pixel by the definition alone (module docs, step 3, without tiles,
    /// classification or sample ranges): the rounded mean of its `N x N` samples,
    /// each tested by dividing out `w`.
    fn brute_force(scene: &PlateScene<'_>) -> Vec<u8> {
        let renderer = scene.renderer;
        let (width, height, n) = (
            renderer.width,
            renderer.height,
            renderer.options.samples_per_axis,
        );
        let corner = |i: usize, j: usize| {
            let k = j * (width + 1) + i;
            scene.to_plate * Vector3::new(renderer.corners_x[k], renderer.corners_y[k], 1.0)
        };
        let mut data = Vec::with_capacity(3 * width * height);
        for j in 0..height {
            for i in 0..width {
                let quad = [
                    corner(i, j),
                    corner(i + 1, j),
                    corner(i, j + 1),
                    corner(i + 1, j + 1),
                ];
                let mut sum = [0u32; 3];
                for b in 0..n {
                    let t = (b as f64 + 0.5) / n as f64;
                    for a in 0..n {
                        let s = (a as f64 + 0.5) / n as f64;
                        let h = (quad[0] * (1.0 - s) + quad[1] * s) * (1.0 - t)
                            + (quad[2] * (1.0 - s) + quad[3] * s) * t;
                        let p = Vector2::new(h.x / h.z, h.y / h.z);
                        let on_plate = h.z > 0.0
                            && p.x.abs() <= scene.half_size.x
                            && p.y.abs() <= scene.half_size.y;
                        let plate = scene.plate;
                        let in_disc = |d: &&Disc| (p - d.centre).norm() <= d.radius;
                        let colour = if !on_plate {
                            renderer.options.background
                        } else if scene.marks.is_empty() {
                            plate.colour
                        } else {
                            plate
                                .tags
                                .iter()
                                .rev()
                                .find_map(|t| t.colour_at(&p))
                                .or_else(|| {
                                    plate.discs.iter().rev().find(in_disc).map(|d| d.colour)
                                })
                                .unwrap_or(plate.colour)
                        };
                        for (total, c) in sum.iter_mut().zip(colour) {
                            *total += u32::from(c);
                        }
                    }
                }
                let count = (n * n) as u32;
                data.extend(sum.map(|total| ((2 * total + count) / (2 * count)) as u8));
            }
        }
        data
    }

    /// Seen upright (camera `y` along plate `-y`), a tag's row 0 is at the
    /// top of the image and its column 0 at the left: one white cell at row 1,
    /// column 3 of a 5 x 5 tag is drawn there, not mirrored.
    #[test]
    fn a_tag_reads_upright_row_0_at_the_top_column_0_at_the_left() {
        let camera =
            CameraModel::pinhole(Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap());
        let renderer = Renderer::new(camera, 640, 480, RenderOptions::default()).unwrap();
        let mut white = vec![false; 25];
        white[5 + 3] = true;
        let plate = Plate {
            size: Vector2::new(0.3, 0.3),
            colour: [128, 128, 128],
            discs: Vec::new(),
            tags: vec![Tag {
                centre: Vector2::zeros(),
                cell: 0.02,
                cells: TagCells { width: 5, white },
                white: [250, 250, 250],
                black: [10, 10, 10],
            }],
        };
        // 0.5 m away: a 2 cm cell is 32 px; the tag spans pixels 239.5 +- 80.
        let pose = Isometry3::new(
            Vector3::new(0.0, 0.0, 0.5),
            Vector3::new(std::f64::consts::PI, 0.0, 0.0),
        );
        let image = renderer.scene(&plate, &pose).unwrap().render();
        // The centre of cell (column c, row r): pixel 319.5 + 32 (c - 2), 239.5 + 32 (r - 2).
        let at = |c: f64, r: f64| {
            let (i, j) = (
                (319.5 + 32.0 * (c - 2.0)) as usize,
                (239.5 + 32.0 * (r - 2.0)) as usize,
            );
            image.data[3 * (j * 640 + i)]
        };
        assert_eq!(at(3.0, 1.0), 250, "the white cell");
        assert_eq!(at(1.0, 1.0), 10, "mirrored left-right");
        assert_eq!(at(3.0, 3.0), 10, "mirrored top-bottom");
        assert_eq!(at(2.0, -1.0), 128, "the plate beyond");
    }

    /// Cells white where `(row + column) % 3 == 0` or on the diagonal.
    fn checker(width: usize) -> TagCells {
        TagCells {
            width,
            white: (0..width * width)
                .map(|k| (k / width + k % width).is_multiple_of(3) || k / width == k % width)
                .collect(),
        }
    }

    #[test]
    fn tiles_classes_and_sample_ranges_render_exactly_what_the_definition_gives() {
        let intrinsics = Intrinsics::new(200.0, 200.0, 79.5, 59.5, 0.0).unwrap();
        let lenses = [
            Distortion::default(),
            Distortion::new(-0.3, 0.1, 0.0, 0.0, 0.0).unwrap(),
            Distortion::new(0.3, -0.1, 0.002, -0.002, 0.02).unwrap(),
        ];
        let plate = Plate {
            size: Vector2::new(0.2, 0.15),
            colour: [225, 225, 225],
            discs: vec![
                Disc {
                    centre: Vector2::new(0.03, 0.02),
                    radius: 0.012,
                    colour: [210, 75, 75],
                },
                // Overlapping the first and painted over it; one on the plate's edge.
                Disc {
                    centre: Vector2::new(0.04, 0.025),
                    radius: 0.01,
                    colour: [56, 97, 207],
                },
                Disc {
                    centre: Vector2::new(-0.1, -0.05),
                    radius: 0.015,
                    colour: [30, 165, 165],
                },
            ],
            // A tag over the first disc's edge (painted over it), and one
            // across the plate's edge.
            tags: vec![
                Tag {
                    centre: Vector2::new(0.005, 0.0),
                    cell: 0.004,
                    cells: checker(10),
                    white: [240, 240, 240],
                    black: [20, 20, 20],
                },
                Tag {
                    centre: Vector2::new(0.09, -0.06),
                    cell: 0.003,
                    cells: checker(8),
                    white: [250, 250, 250],
                    black: [0, 0, 0],
                },
            ],
        };
        // Facing the plate from 0.3 m with its edges in view, tilted, grazing (the
        // horizon in view: rays that miss the plane), and from behind.
        let poses = [
            Isometry3::new(
                Vector3::new(0.01, -0.02, 0.3),
                Vector3::new(std::f64::consts::PI, 0.0, 0.0),
            ),
            Isometry3::new(Vector3::new(0.1, 0.05, 0.25), Vector3::new(2.6, 0.4, 0.3)),
            Isometry3::new(Vector3::new(0.0, -0.3, 0.05), Vector3::new(1.75, 0.0, 0.2)),
            Isometry3::new(Vector3::new(0.02, 0.0, -0.3), Vector3::new(0.0, 0.1, 0.0)),
        ];
        let mut seen = std::collections::BTreeSet::new();
        for lens in lenses {
            let camera = CameraModel::new(intrinsics, lens);
            let renderer = Renderer::new(camera, 160, 120, RenderOptions::default()).unwrap();
            for pose in &poses {
                let scene = renderer.scene(&plate, pose).unwrap();
                let image = scene.render();
                let expected = brute_force(&scene);
                let differing = (0..160 * 120)
                    .filter(|&k| image.data[3 * k..3 * k + 3] != expected[3 * k..3 * k + 3])
                    .count();
                assert_eq!(differing, 0, "{lens:?} at {pose}");
                seen.extend(scene.block_covers.iter().map(|c| format!("{c:?}")));
            }
        }
        // Every kind of tile was met (the flat fills were exercised).
        assert_eq!(seen.len(), 3, "{seen:?}");
    }
}
