//! The RGB8 images of the crate: [`RgbImage`], owned (what the renderer
//! draws), and [`ImageView`], borrowed (what the detector reads), both
//! row-major with 3 bytes per pixel, pixel `(i, j)` (column, row) centred at
//! `(u, v) = (i, j)` (the [`crate::camera`] convention).

/// A buffer that is not an image of the size it claims.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImageError {
    /// The buffer does not hold `3 * width * height` bytes.
    #[error("image {width} x {height} needs {expected} bytes (RGB8), the buffer holds {got}")]
    BufferSize {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
        /// `3 * width * height`.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
}

/// A borrowed RGB8 image: row-major, 3 bytes per pixel, pixel `(i, j)` (column,
/// row) centred at `(u, v) = (i, j)` (the [`crate::camera`] convention).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageView<'a> {
    width: usize,
    height: usize,
    data: &'a [u8],
}

impl<'a> ImageView<'a> {
    /// A view of `data`, which must hold exactly `3 * width * height` bytes.
    pub fn new(width: usize, height: usize, data: &'a [u8]) -> Result<Self, ImageError> {
        let expected = 3 * width * height;
        if data.len() != expected {
            return Err(ImageError::BufferSize {
                width,
                height,
                expected,
                got: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The bytes, row-major RGB.
    pub fn data(&self) -> &'a [u8] {
        self.data
    }

    /// Pixel `(i, j)`: column `i`, row `j`.
    pub fn pixel(&self, i: usize, j: usize) -> [u8; 3] {
        let k = 3 * (j * self.width + i);
        [self.data[k], self.data[k + 1], self.data[k + 2]]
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

/// An 8-bit channel from a real value: clamped to `[0, 255]` and rounded to
/// the nearest, halves up. By a truncating cast, since `f64::round` is a
/// libm call on the baseline x86-64 target and the image stages make one
/// for every channel of every frame.
#[inline]
pub fn channel(value: f64) -> u8 {
    (value.clamp(0.0, 255.0) + 0.5) as u8
}
