//! AprilTag targets, family tag36h11: the cells of a tag, for drawing it on
//! the plate ([`crate::raster::Tag`]), and a detector of tags' corners in an
//! RGB8 image: the reference C library (AprilRobotics' apriltag 3.2, built
//! from the source the `apriltag-sys` crate vendors), through the `apriltag`
//! crate. docs/research/apriltag-detectors.md weighs it against
//! kornia-apriltag, a pure-Rust port: as accurate here, at a tenth of the
//! build.
//!
//! # Geometry
//!
//! A tag36h11 tag is 10 x 10 cells: a white ring one cell wide around a black
//! square of 8 x 8 cells whose inner 6 x 6 cells carry the tag's 36-bit code
//! (bit `i`, from the most significant, whitens the cell at column
//! `bit_x[i] + 1`, row `bit_y[i] + 1`). Its features are the black square's
//! outer corners, numbered as the tag reads upright (row 0 at the top): 0
//! top-left, 1 top-right, 2 bottom-right, 3 bottom-left. On the plate a
//! tag's rows run along `-y` and its columns along `x` (the raster's
//! convention), so with the black square's side `s` and its centre `c` the
//! corners are `c + (s/2) (-1, 1)`, `(1, 1)`, `(1, -1)` and `(-1, -1)`
//! ([`tag_corners`]).
//!
//! # Detection
//!
//! The library returns a tag's corners counter-clockwise from its own
//! bottom-left, following the tag whatever its rotation in the image; they
//! are renumbered as above. It puts pixel `(i, j)`'s centre at
//! `(i + 0.5, j + 0.5)`; the corners are moved into this crate's convention
//! (the top-left pixel's centre at `(0, 0)`). The image is read as its luma,
//! `(77 r + 150 g + 29 b) / 256`.

use apriltag::families::ApriltagFamily;
use apriltag::{Detector, DetectorBuilder, Family, Image};
use nalgebra::Vector2;

use crate::image::ImageView;
use crate::raster::TagCells;

/// Cells a side of a tag36h11 tag, its white ring included.
pub const TAG36H11_WIDTH: usize = 10;
/// Cells a side of its black square: the corners' square is 8 of the 10.
pub const TAG36H11_BLACK_WIDTH: usize = 8;

/// Why a tag cannot be drawn or detected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AprilTagError {
    /// An ID the family does not have.
    #[error("tag36h11 has no tag {id}; allowed: 0 to {}", count - 1)]
    UnknownId {
        /// The ID asked for.
        id: u16,
        /// Tags in the family.
        count: usize,
    },
    /// The detector refused its setup or the image.
    #[error("AprilTag detector: {0}")]
    Detector(String),
}

/// Tags in tag36h11.
pub const TAG36H11_COUNT: usize = 587;

/// The cells of tag36h11 tag `id` (module docs, "Geometry"), from the
/// library's own table.
pub fn tag36h11_cells(id: u16) -> Result<TagCells, AprilTagError> {
    if usize::from(id) >= TAG36H11_COUNT {
        return Err(AprilTagError::UnknownId {
            id,
            count: TAG36H11_COUNT,
        });
    }
    let family = Family::tag_36h11().into_raw();
    // SAFETY: `tag36h11_create` (behind `Family::tag_36h11`) returns a valid
    // family whose `codes` holds `ncodes` words and `bit_x`, `bit_y` hold
    // `nbits` entries each; it is read here, then freed once by its own
    // destructor.
    let (width, border, nbits, code, bit_x, bit_y) = unsafe {
        let f = &*family;
        assert_eq!(f.ncodes as usize, TAG36H11_COUNT, "the tag36h11 table");
        let nbits = f.nbits as usize;
        let read = (
            f.total_width as usize,
            ((f.total_width - f.width_at_border) / 2) as usize,
            nbits,
            *f.codes.add(usize::from(id)),
            std::slice::from_raw_parts(f.bit_x, nbits).to_vec(),
            std::slice::from_raw_parts(f.bit_y, nbits).to_vec(),
        );
        apriltag_sys::tag36h11_destroy(family);
        read
    };
    let ring = |k: usize| k == 0 || k == width - 1;
    let mut white: Vec<bool> = (0..width * width)
        .map(|k| ring(k / width) || ring(k % width))
        .collect();
    for i in 0..nbits {
        if code >> (nbits - 1 - i) & 1 == 1 {
            let (column, row) = (bit_x[i] as usize + border, bit_y[i] as usize + border);
            white[row * width + column] = true;
        }
    }
    Ok(TagCells { width, white })
}

/// The corners 0-3 (top-left, top-right, bottom-right, bottom-left) of a tag
/// whose black square has side `side` and centre `centre` on the plate.
pub fn tag_corners(centre: &Vector2<f64>, side: f64) -> [Vector2<f64>; 4] {
    let h = side / 2.0;
    [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)]
        .map(|(x, y)| centre + Vector2::new(x * h, y * h))
}

/// One tag found in an image.
#[derive(Debug, Clone, PartialEq)]
pub struct TagDetection {
    /// Its tag36h11 ID.
    pub id: u16,
    /// Its corners 0-3 (module docs), px.
    pub corners_px: [Vector2<f64>; 4],
    /// Bits corrected to reach the code.
    pub hamming: u8,
    /// The detector's confidence in the decoding.
    pub decision_margin: f64,
}

/// A tag36h11 detector, single-threaded, with the library's defaults
/// (decimation 2, edge refinement) and up to 2 bits corrected.
pub struct TagDetector {
    detector: Detector,
}

// SAFETY: the library's detector is plain heap state with no thread
// affinity; it is used through `&mut self` only, so never from two threads
// at once (its worker pool is off: one thread).
unsafe impl Send for TagDetector {}

/// A new detector: it holds no state between frames.
impl Clone for TagDetector {
    fn clone(&self) -> Self {
        Self::new().expect("the same setup built the original")
    }
}

impl std::fmt::Debug for TagDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TagDetector(tag36h11)")
    }
}

impl TagDetector {
    /// A detector (module docs).
    pub fn new() -> Result<Self, AprilTagError> {
        let mut detector = DetectorBuilder::new()
            .add_family_bits(Family::tag_36h11(), 2)
            .build()
            .map_err(|e| AprilTagError::Detector(e.to_string()))?;
        detector.set_thread_number(1);
        Ok(Self { detector })
    }

    /// The tags in `image`, one detection per tag found.
    pub fn detect(&mut self, image: &ImageView<'_>) -> Result<Vec<TagDetection>, AprilTagError> {
        let (width, height) = (image.width(), image.height());
        let mut gray = Image::zeros_with_stride(width, height, width)
            .map_err(|e| AprilTagError::Detector(e.to_string()))?;
        for (row, pixels) in gray
            .as_slice_mut()
            .chunks_exact_mut(width)
            .zip(image.data().chunks_exact(3 * width))
        {
            for (g, p) in row.iter_mut().zip(pixels.chunks_exact(3)) {
                *g = ((77 * u32::from(p[0]) + 150 * u32::from(p[1]) + 29 * u32::from(p[2]) + 128)
                    >> 8) as u8;
            }
        }
        Ok(self
            .detector
            .detect(&gray)
            .iter()
            .map(|d| {
                // The library's order: bottom-left, bottom-right, top-right, top-left.
                let p = d.corners();
                let corner = |k: usize| Vector2::new(p[k][0] - 0.5, p[k][1] - 0.5);
                TagDetection {
                    id: d.id() as u16,
                    corners_px: [corner(3), corner(2), corner(1), corner(0)],
                    hamming: d.hamming() as u8,
                    decision_margin: f64::from(d.decision_margin()),
                }
            })
            .collect())
    }
}
