//! The marker detector: an RGB8 image of the plate in, one [`MarkerStatus`] per
//! expected marker out, either a sub-pixel centroid or the reason there is none.
//!
//! # Colour model
//!
//! The plate and the background are neutral (`r = g = b`); each marker is a filled
//! disc of one [`PALETTE`] colour, whose index is the marker's ID. A pixel that a
//! disc covers by a fraction `alpha` and a neutral surface by the rest is
//! `c = alpha d + (1 - alpha) g`, `g` grey. Its chroma, the part of `c`
//! orthogonal to the grey axis, `c_perp = c - mean(c) (1, 1, 1)`, is then exactly
//! `alpha d_perp`: its direction (the hue) names the marker, and its length over
//! `|d_perp|` is the coverage `alpha`, whatever the grey (plate, background, or a
//! shaded plate). The palette's 8 hues are 45 degrees apart at chroma ~110.
//!
//! # Algorithm (ViSP's `vpDot2`, with coverage weights)
//!
//! 1. Segment: a pixel is foreground when `|c_perp|` reaches the larger of
//!    `min_chroma` and `noise_sigmas` times the frame's own chroma noise
//!    ([`chroma_noise`], measured in every frame from the image alone).
//! 2. Label 8-connected foreground components (run-based union-find).
//! 3. Per component, accumulate the moments of `c_perp` weighted by position
//!    over its pixels and its ring (the pixels 8-adjacent to it);
//!    once the component's identity `k` is known they become the coverage-weighted
//!    moments `m_pq = sum alpha x^p y^q`, `alpha = c_perp . d_k_perp / |d_k_perp|^2`,
//!    so the partial coverage of anti-aliased edge pixels enters the centroid
//!    `(m10 / m00, m01 / m00)` and the area `m00`.
//! 4. Identity: the palette hue of the component's "core" pixels (coverage
//!    `>= core_coverage`, hue within `max_hue_error_deg`). Two hues with
//!    `min_core_pixels` core pixels each: [`MarkerStatus::Merged`].
//!
//! # A threshold from the image
//!
//! Per-channel sensor noise of standard deviation sigma gives a neutral pixel
//! a chroma `c_perp` whose two coordinates are independent N(0, sigma^2)
//! (`e1`, `e2` are orthonormal), so `|c_perp|` is Rayleigh(sigma): a fixed
//! threshold of a few 8-bit units passes much of a plate once sigma nears it,
//! and the noise pixels then join the markers' components (merged markers, a
//! cut by the border, a cost that grows with the noise). The threshold is
//! `noise_sigmas` sigma instead, sigma measured from the image by
//! [`chroma_noise`]: a noise pixel passes with probability
//! `exp(-noise_sigmas^2 / 2)` (3.4e-4 at the default 4), whatever the noise.
//! The edge pixels of a marker below the threshold (coverage under 29% at
//! sigma = 8 DN) are taken back as its ring: every pixel 8-adjacent to a
//! blob with a core enters its moments, noise and all, since the noise's
//! chroma has zero mean along the marker's hue.
//!
//! # Illumination
//!
//! Light scales a pixel, `s (alpha d + (1 - alpha) g)`, and its chroma with
//! it: the coverage read against the palette colour is `s alpha`. The
//! centroid, a ratio of moments, does not change; the area `m00` would, by
//! `s`. So each blob's brightness `s` is measured from its own pixels, the
//! median coverage of the core pixels whose 5 x 5 neighbourhood is core too
//! (wholly covered, `alpha = 1`, even under a few pixels of blur; the noise
//! symmetric about `s`), and the area divided by it. A blob with fewer than 5
//! such pixels (a disc under about 4 px of radius) keeps `s = 1`.
//! Under a shading plate, a ring light or vignetting the areas then stay
//! comparable with those expected, and a marker lit at half its colour is
//! still found (its core pixels need `s >= core_coverage`).
//!
//! # Expected areas, not second moments
//!
//! Partial hiding is judged against the caller's expected image area per marker
//! (from a pose estimate: [`crate::perspective::projected_disc`]). The detector
//! could instead compare `m00` with the area `4 pi sqrt(det Sigma)` of the
//! ellipse that has the blob's second moments, but that test is blind to the
//! commonest occlusion, a straight edge: a half disc has `m00 = (pi / 2) R^2`
//! and `4 pi sqrt(det Sigma) = 1.66 R^2`, a ratio of 0.946, indistinguishable
//! from a full disc at the 95% threshold (`a_half_disc_fools_the_second_moment_test`).

use nalgebra::{Matrix2, Vector2};

use crate::image::ImageView;

/// The marker colours, RGB8; marker ID `k` is `PALETTE[k]`.
///
/// | ID | RGB             | hue (deg) |
/// |----|-----------------|-----------|
/// | 0  | (210, 75, 75)   | 0   red   |
/// | 1  | (184, 143, 33)  | 45  ochre |
/// | 2  | (120, 198, 42)  | 90  lime  |
/// | 3  | (56, 207, 97)   | 135 green |
/// | 4  | (30, 165, 165)  | 180 teal  |
/// | 5  | (56, 97, 207)   | 225 blue  |
/// | 6  | (120, 42, 198)  | 270 violet|
/// | 7  | (184, 33, 143)  | 315 magenta |
///
/// Built as `120 (1, 1, 1) + 110 (cos h e1 + sin h e2)`, `e1 = (2, -1, -1) / sqrt 6`,
/// `e2 = (0, 1, -1) / sqrt 2`, rounded: equal chroma, hues 45 degrees apart.
pub const PALETTE: [[u8; 3]; 8] = [
    [210, 75, 75],
    [184, 143, 33],
    [120, 198, 42],
    [56, 207, 97],
    [30, 165, 165],
    [56, 97, 207],
    [120, 42, 198],
    [184, 33, 143],
];

/// Why the detector refused its configuration or its expected markers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectError {
    /// A marker ID has no palette colour, or appears twice.
    #[error("expected marker {id}: {reason}")]
    Marker {
        /// The ID.
        id: u32,
        /// What is wrong.
        reason: String,
    },
    /// A detector setting out of range.
    #[error("{name} = {value}: {requirement}")]
    Config {
        /// The setting.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range.
        requirement: &'static str,
    },
}

/// Detector thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// Segmentation threshold on `|c_perp|`, 8-bit units (default 3: coverage
    /// 2.7%), the floor of the noise-adapted one.
    pub min_chroma: f64,
    /// Segmentation threshold in standard deviations of the frame's chroma
    /// noise, as [`chroma_noise`] measures it (default 4); 0 leaves
    /// `min_chroma` alone.
    pub noise_sigmas: f64,
    /// A core pixel's coverage is at least this (default 0.5).
    pub core_coverage: f64,
    /// A core pixel's hue is within this of its palette hue, degrees (default 15).
    pub max_hue_error_deg: f64,
    /// Core pixels that make a hue present in a blob (default 2).
    pub min_core_pixels: usize,
    /// Blobs with a smaller area `m00` are noise, px^2 (default 2).
    pub min_blob_area_px: f64,
    /// Below this fraction of the expected area a marker is partly hidden; above
    /// its inverse, something of its colour touches it (default 0.95).
    pub min_visible_fraction: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            min_chroma: 3.0,
            noise_sigmas: 4.0,
            core_coverage: 0.5,
            max_hue_error_deg: 15.0,
            min_core_pixels: 2,
            min_blob_area_px: 2.0,
            min_visible_fraction: 0.95,
        }
    }
}

/// What the caller expects of one marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExpectedMarker {
    /// Marker ID (index into [`PALETTE`]).
    pub id: u32,
    /// Expected image area of the whole disc, px^2 (e.g. from
    /// [`crate::perspective::projected_disc`] at the predicted pose).
    pub area_px: f64,
}

/// A marker found whole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Coverage-weighted centroid `(m10 / m00, m01 / m00)`, px. The centroid of the
    /// disc's IMAGE, not the projection of its centre (see [`crate::perspective`]).
    pub centroid_px: Vector2<f64>,
    /// Coverage-weighted area `m00` over the blob's brightness, px^2 (module docs, "Illumination").
    pub area_px: f64,
    /// Coverage-weighted second central moments, px^2.
    pub covariance_px: Matrix2<f64>,
    /// `area_px` over the expected area.
    pub visible_fraction: f64,
}

/// One expected marker's outcome.
#[derive(Debug, Clone, PartialEq)]
pub enum MarkerStatus {
    /// Seen whole: its centroid is usable.
    Detected(Detection),
    /// No blob of its colour.
    Missing,
    /// Its blob touches the image border.
    CutByBorder,
    /// Its blob also holds the colour of the markers `other_ids`, or (`other_ids`
    /// empty) is larger than expected by more than `1 / min_visible_fraction`:
    /// something of its own colour touches it.
    Merged {
        /// The other markers in the blob.
        other_ids: Vec<u32>,
    },
    /// Its blob covers less than `min_visible_fraction` of the expected area.
    PartlyHidden {
        /// Area over expected area.
        visible_fraction: f64,
    },
    /// Its colour is in several blobs (an occluder splits it).
    Fragmented {
        /// Number of blobs.
        pieces: usize,
        /// Their total area over the expected area.
        visible_fraction: f64,
    },
}

/// One expected marker and its outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerReport {
    /// Marker ID.
    pub id: u32,
    /// What was found.
    pub status: MarkerStatus,
}

/// `(e1, e2)` chroma coordinates of a colour: `c_perp` in the plane orthogonal to grey.
fn chroma(c: [u8; 3]) -> Vector2<f64> {
    let [r, g, b] = c.map(f64::from);
    Vector2::new((2.0 * r - g - b) / 6f64.sqrt(), (g - b) / 2f64.sqrt())
}

/// Moments of one connected component, in chroma: `s_pq = sum c_perp x^p y^q`.
#[derive(Debug, Clone, Default)]
struct Blob {
    s: [Vector2<f64>; 6],
    core: [usize; PALETTE.len()],
    touches_border: bool,
    /// The light on the marker relative to its palette colour (module docs,
    /// "Illumination"); `None` where too few pixels lie deep inside it.
    brightness: Option<f64>,
}

impl Blob {
    /// Adds a pixel of chroma `c` at `(x, y)` to the moments.
    fn accumulate(&mut self, c: &Vector2<f64>, x: f64, y: f64) {
        for (s, weight) in self.s.iter_mut().zip([1.0, x, y, x * x, x * y, y * y]) {
            *s += c * weight;
        }
    }

    fn add(&mut self, other: &Blob) {
        for (a, b) in self.s.iter_mut().zip(&other.s) {
            *a += b;
        }
        for (a, b) in self.core.iter_mut().zip(&other.core) {
            *a += b;
        }
        self.touches_border |= other.touches_border;
    }
}

/// Coverage-weighted moments of a blob for one identity.
struct Moments {
    area: f64,
    centroid: Vector2<f64>,
    covariance: Matrix2<f64>,
}

/// The marker detector (see the module docs).
#[derive(Debug, Clone)]
pub struct Detector {
    config: DetectorConfig,
    /// `d_k_perp / |d_k_perp|^2`: `c_perp . weight_k` is the coverage.
    weights: [Vector2<f64>; PALETTE.len()],
    /// Unit hue directions.
    hues: [Vector2<f64>; PALETTE.len()],
}

impl Detector {
    /// A detector with checked settings (chroma `> 0`, coverage and fraction in
    /// `(0, 1]`, hue error in `(0, 22.5]` degrees: half the palette spacing).
    ///
    /// # Example
    ///
    /// ```
    /// use nalgebra::{Isometry3, Vector2, Vector3};
    /// use servo_vision::detect::{Detector, DetectorConfig, ExpectedMarker, MarkerStatus, PALETTE};
    /// use servo_vision::perspective::{projected_disc, DiscInCamera};
    /// use servo_vision::raster::{Disc, Plate, RenderOptions, Renderer};
    /// use servo_vision::{CameraModel, Intrinsics};
    ///
    /// let camera = CameraModel::pinhole(Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap());
    /// let renderer = Renderer::new(camera, 640, 480, RenderOptions::default()).unwrap();
    /// let disc = Disc { centre: Vector2::new(0.02, -0.01), radius: 0.008, colour: PALETTE[3] };
    /// let plate = Plate { size: Vector2::new(0.3, 0.3), colour: [230, 230, 230], discs: vec![disc], tags: Vec::new() };
    /// let pose = Isometry3::new(Vector3::new(0.0, 0.0, 0.5), Vector3::new(std::f64::consts::PI, 0.0, 0.0));
    /// let image = renderer.scene(&plate, &pose).unwrap().render();
    ///
    /// let truth = projected_disc(&camera, &DiscInCamera::seen_from(&pose, &disc.centre, disc.radius)).unwrap();
    /// let expected = [ExpectedMarker { id: 3, area_px: truth.area_px }];
    /// let reports = Detector::new(DetectorConfig::default()).unwrap().detect(&image.view(), &expected).unwrap();
    /// let MarkerStatus::Detected(found) = &reports[0].status else { panic!("{:?}", reports[0]) };
    /// assert!((found.centroid_px - truth.centroid_px).norm() < 0.05);
    /// ```
    pub fn new(config: DetectorConfig) -> Result<Self, DetectError> {
        let checks: [(&'static str, f64, bool, &'static str); 6] = [
            (
                "min_chroma",
                config.min_chroma,
                config.min_chroma > 0.0 && config.min_chroma.is_finite(),
                "allowed: finite and > 0 (8-bit units)",
            ),
            (
                "noise_sigmas",
                config.noise_sigmas,
                config.noise_sigmas >= 0.0 && config.noise_sigmas.is_finite(),
                "allowed: finite and >= 0 (standard deviations of the image's chroma noise)",
            ),
            (
                "core_coverage",
                config.core_coverage,
                config.core_coverage > 0.0 && config.core_coverage <= 1.0,
                "allowed: (0, 1]",
            ),
            (
                "max_hue_error_deg",
                config.max_hue_error_deg,
                config.max_hue_error_deg > 0.0 && config.max_hue_error_deg <= 22.5,
                "allowed: (0, 22.5], half the palette's hue spacing",
            ),
            (
                "min_blob_area_px",
                config.min_blob_area_px,
                config.min_blob_area_px >= 0.0,
                "allowed: >= 0",
            ),
            (
                "min_visible_fraction",
                config.min_visible_fraction,
                config.min_visible_fraction > 0.0 && config.min_visible_fraction <= 1.0,
                "allowed: (0, 1]",
            ),
        ];
        for (name, value, ok, requirement) in checks {
            if !ok {
                return Err(DetectError::Config {
                    name,
                    value,
                    requirement,
                });
            }
        }
        if config.min_core_pixels == 0 {
            return Err(DetectError::Config {
                name: "min_core_pixels",
                value: 0.0,
                requirement: "allowed: >= 1",
            });
        }
        let chromas = PALETTE.map(chroma);
        Ok(Self {
            config,
            weights: chromas.map(|d| d / d.norm_squared()),
            hues: chromas.map(|d| d.normalize()),
        })
    }

    /// The settings.
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// Detects the `expected` markers in `image`; the reports are in the order of
    /// `expected`. Refuses IDs without a palette colour, repeated IDs and expected
    /// areas that are not finite and `> 0`.
    pub fn detect(
        &self,
        image: &ImageView<'_>,
        expected: &[ExpectedMarker],
    ) -> Result<Vec<MarkerReport>, DetectError> {
        for (k, marker) in expected.iter().enumerate() {
            let reason = if marker.id as usize >= PALETTE.len() {
                Some(format!(
                    "no palette colour; allowed: IDs 0 to {}",
                    PALETTE.len() - 1
                ))
            } else if expected[..k].iter().any(|other| other.id == marker.id) {
                Some("appears twice".to_string())
            } else if !(marker.area_px > 0.0 && marker.area_px.is_finite()) {
                Some(format!(
                    "expected area {} px^2; allowed: finite and > 0",
                    marker.area_px
                ))
            } else {
                None
            };
            if let Some(reason) = reason {
                return Err(DetectError::Marker {
                    id: marker.id,
                    reason,
                });
            }
        }
        let threshold = self
            .config
            .min_chroma
            .max(self.config.noise_sigmas * chroma_noise(image));
        let blobs = self.label(image, threshold);
        // (identity, moments, other identities) of each blob large enough to count.
        let found: Vec<(usize, Moments, Vec<u32>)> = blobs
            .iter()
            .filter_map(|blob| {
                let present: Vec<usize> = (0..PALETTE.len())
                    .filter(|&k| blob.core[k] >= self.config.min_core_pixels)
                    .collect();
                let identity = *present.iter().max_by_key(|&&k| blob.core[k])?;
                let moments = self.moments(blob, identity);
                (moments.area >= self.config.min_blob_area_px).then(|| {
                    let others = present
                        .iter()
                        .filter(|&&k| k != identity)
                        .map(|&k| k as u32)
                        .collect();
                    (identity, moments, others)
                })
            })
            .collect();
        Ok(expected
            .iter()
            .map(|marker| MarkerReport {
                id: marker.id,
                status: self.status(marker, &blobs, &found),
            })
            .collect())
    }

    /// One marker's status from the blobs.
    fn status(
        &self,
        marker: &ExpectedMarker,
        blobs: &[Blob],
        found: &[(usize, Moments, Vec<u32>)],
    ) -> MarkerStatus {
        let id = marker.id as usize;
        // Blobs whose main colour is this marker, and blobs where it is a second colour.
        let own: Vec<&(usize, Moments, Vec<u32>)> =
            found.iter().filter(|(k, ..)| *k == id).collect();
        if let Some((identity, ..)) = found
            .iter()
            .find(|(_, _, others)| others.contains(&marker.id))
        {
            return MarkerStatus::Merged {
                other_ids: vec![*identity as u32],
            };
        }
        if let Some((_, _, others)) = own.iter().find(|(_, _, others)| !others.is_empty()) {
            return MarkerStatus::Merged {
                other_ids: others.clone(),
            };
        }
        let fraction = own.iter().map(|(_, m, _)| m.area).sum::<f64>() / marker.area_px;
        let cut = blobs.iter().any(|blob| {
            blob.touches_border
                && (0..PALETTE.len()).max_by_key(|&k| blob.core[k]) == Some(id)
                && blob.core[id] > 0
        });
        match own.as_slice() {
            [] if cut => MarkerStatus::CutByBorder,
            [] => MarkerStatus::Missing,
            _ if cut => MarkerStatus::CutByBorder,
            [(_, moments, _)] => {
                if fraction < self.config.min_visible_fraction {
                    MarkerStatus::PartlyHidden {
                        visible_fraction: fraction,
                    }
                } else if fraction > 1.0 / self.config.min_visible_fraction {
                    MarkerStatus::Merged {
                        other_ids: Vec::new(),
                    }
                } else {
                    MarkerStatus::Detected(Detection {
                        centroid_px: moments.centroid,
                        area_px: moments.area,
                        covariance_px: moments.covariance,
                        visible_fraction: fraction,
                    })
                }
            }
            pieces => MarkerStatus::Fragmented {
                pieces: pieces.len(),
                visible_fraction: fraction,
            },
        }
    }

    /// The coverage-weighted moments of `blob` for identity `k`.
    fn moments(&self, blob: &Blob, k: usize) -> Moments {
        let w = self.weights[k];
        let [m00, m10, m01, m20, m11, m02] = blob.s.map(|s| s.dot(&w));
        // A uniform light scales every m_pq alike: the centroid and the
        // covariance are ratios and keep, the area is divided by it.
        let centroid = Vector2::new(m10 / m00, m01 / m00);
        let covariance = Matrix2::new(
            m20 / m00 - centroid.x * centroid.x,
            m11 / m00 - centroid.x * centroid.y,
            m11 / m00 - centroid.x * centroid.y,
            m02 / m00 - centroid.y * centroid.y,
        );
        Moments {
            area: m00 / blob.brightness.unwrap_or(1.0),
            centroid,
            covariance,
        }
    }

    /// The palette ID of a core pixel (coverage and hue within the thresholds).
    fn core_identity(&self, c: &Vector2<f64>) -> Option<usize> {
        let length = c.norm();
        let cos_tolerance = self.config.max_hue_error_deg.to_radians().cos();
        (0..PALETTE.len()).find(|&k| {
            c.dot(&self.hues[k]) >= cos_tolerance * length
                && c.dot(&self.weights[k]) >= self.config.core_coverage
        })
    }

    /// Segments (`|c_perp| >= min_chroma`) and labels 8-connected foreground
    /// components; returns their moments, each marker's ring included
    /// ([`Detector::add_rings`]).
    fn label(&self, image: &ImageView<'_>, min_chroma: f64) -> Vec<Blob> {
        let (width, height) = (image.width(), image.height());
        // |3 c_perp|^2 = sum (3 c_i - s)^2 with s = r + g + b: an integer, at most
        // 3 * 510^2, so `>= x` is `>= ceil(x)` in integers.
        let threshold = (3.0 * min_chroma).powi(2).ceil().min(1e7) as i32;
        let mut parent: Vec<usize> = Vec::new();
        let mut blobs: Vec<Blob> = Vec::new();
        // Runs `(start, end, label)` (end exclusive) of the previous and current row.
        let mut previous: Vec<(usize, usize, usize)> = Vec::new();
        let mut current: Vec<(usize, usize, usize)> = Vec::new();
        // The row's foreground mask, one pass over its bytes; the image's, and
        // every run `(row, start, end, label)`, for the rings.
        let mut mask: Vec<bool> = Vec::with_capacity(width);
        let mut foreground_image: Vec<bool> = Vec::with_capacity(width * height);
        // Core pixels, for each marker's brightness.
        let mut core_row: Vec<bool> = vec![false; width];
        let mut core_image: Vec<bool> = Vec::with_capacity(width * height);
        let mut runs: Vec<(usize, usize, usize, usize)> = Vec::new();
        for (j, row) in image.data().chunks_exact(3 * width).enumerate() {
            mask.clear();
            mask.extend(row.chunks_exact(3).map(|pixel| {
                let [dr, dg, db] = chroma_vector(pixel);
                dr * dr + dg * dg + db * db >= threshold
            }));
            foreground_image.extend_from_slice(&mask);
            let foreground = |i: usize| mask[i];
            current.clear();
            let mut i = 0;
            while i < width {
                if !foreground(i) {
                    i += 1;
                    continue;
                }
                let start = i;
                while i < width && foreground(i) {
                    i += 1;
                }
                let end = i;
                let mut label = None;
                for &(p_start, p_end, p_label) in &previous {
                    // 8-connected: the runs overlap or touch diagonally.
                    if p_start <= end && start <= p_end {
                        let root = find(&mut parent, p_label);
                        match label {
                            None => label = Some(root),
                            Some(l) if l != root => {
                                let (keep, drop) = (l.min(root), l.max(root));
                                parent[drop] = keep;
                                label = Some(keep);
                            }
                            Some(_) => {}
                        }
                    }
                }
                let label = label.unwrap_or_else(|| {
                    parent.push(parent.len());
                    blobs.push(Blob::default());
                    parent.len() - 1
                });
                let blob = &mut blobs[label];
                if start == 0 || end == width || j == 0 || j == height - 1 {
                    blob.touches_border = true;
                }
                let y = j as f64;
                for i in start..end {
                    let c = chroma([row[3 * i], row[3 * i + 1], row[3 * i + 2]]);
                    blob.accumulate(&c, i as f64, y);
                    if let Some(k) = self.core_identity(&c) {
                        blob.core[k] += 1;
                        core_row[i] = true;
                    }
                }
                current.push((start, end, label));
                runs.push((j, start, end, label));
            }
            core_image.extend_from_slice(&core_row);
            core_row.fill(false);
            std::mem::swap(&mut previous, &mut current);
        }
        // Sum every component into its root.
        let mut merged: Vec<Option<Blob>> = vec![None; blobs.len()];
        for (label, blob) in blobs.iter().enumerate() {
            let root = find(&mut parent, label);
            merged[root].get_or_insert_with(Blob::default).add(blob);
        }
        for run in &mut runs {
            run.3 = find(&mut parent, run.3);
        }
        self.add_rings(image, &foreground_image, &runs, &mut merged);
        self.measure_brightness(image, &core_image, &runs, &mut merged);
        merged.into_iter().flatten().collect()
    }

    /// Each blob's brightness (module docs, "Illumination"): the median
    /// coverage, for its main identity, of its core pixels whose 5 x 5
    /// neighbourhood is core too, when there are [`MIN_DEEP_PIXELS`].
    /// `runs` are labelled by root.
    fn measure_brightness(
        &self,
        image: &ImageView<'_>,
        core: &[bool],
        runs: &[(usize, usize, usize, usize)],
        blobs: &mut [Option<Blob>],
    ) {
        let (width, height, data) = (image.width(), image.height(), image.data());
        let deep = |x: usize, y: usize| {
            x >= DEEP
                && y >= DEEP
                && x + DEEP < width
                && y + DEEP < height
                && (y - DEEP..=y + DEEP).all(|v| (x - DEEP..=x + DEEP).all(|u| core[v * width + u]))
        };
        let mut coverages: Vec<Vec<f64>> = vec![Vec::new(); blobs.len()];
        for &(j, start, end, root) in runs {
            let Some(blob) = &blobs[root] else { continue };
            let Some(k) = (0..PALETTE.len())
                .filter(|&k| blob.core[k] > 0)
                .max_by_key(|&k| blob.core[k])
            else {
                continue;
            };
            for i in (start..end).filter(|&i| deep(i, j)) {
                let at = 3 * (j * width + i);
                let c = chroma([data[at], data[at + 1], data[at + 2]]);
                coverages[root].push(c.dot(&self.weights[k]));
            }
        }
        for (blob, values) in blobs.iter_mut().zip(&mut coverages) {
            if let Some(blob) = blob {
                if values.len() >= MIN_DEEP_PIXELS {
                    let middle = values.len() / 2;
                    let (_, median, _) = values.select_nth_unstable_by(middle, f64::total_cmp);
                    blob.brightness = Some(*median);
                }
            }
        }
    }

    /// Adds to each blob with a core pixel the chroma moments of its ring:
    /// the pixels 8-adjacent to it that the threshold left out. A marker's
    /// anti-aliased edge below the threshold is there (29% coverage at 8 DN
    /// of noise, which cost small tilted discs 5-7% of their area and so
    /// their detection); the noise the ring's pixels carry adds no bias, its
    /// chroma having zero mean along any hue. `runs` are labelled by root.
    fn add_rings(
        &self,
        image: &ImageView<'_>,
        foreground: &[bool],
        runs: &[(usize, usize, usize, usize)],
        blobs: &mut [Option<Blob>],
    ) {
        let (width, height, data) = (image.width(), image.height(), image.data());
        let mut by_root: Vec<Vec<(usize, usize, usize)>> = vec![Vec::new(); blobs.len()];
        for &(j, start, end, root) in runs {
            if blobs[root]
                .as_ref()
                .is_some_and(|b| b.core.iter().any(|&n| n > 0))
            {
                by_root[root].push((j, start, end));
            }
        }
        let mut counted: Vec<bool> = Vec::new();
        for (root, runs) in by_root.iter().enumerate().filter(|(_, r)| !r.is_empty()) {
            // The blob's box, a pixel wider, within the image (x1, y1 exclusive).
            let (x0, x1, y0, y1) = runs.iter().fold(
                (usize::MAX, 0, usize::MAX, 0),
                |(x0, x1, y0, y1), &(j, start, end)| {
                    (x0.min(start), x1.max(end), y0.min(j), y1.max(j))
                },
            );
            let (x0, x1) = (x0.saturating_sub(1), (x1 + 1).min(width));
            let (y0, y1) = (y0.saturating_sub(1), (y1 + 2).min(height));
            let box_width = x1 - x0;
            counted.clear();
            counted.resize(box_width * (y1 - y0), false);
            let blob = blobs[root].as_mut().expect("a root with runs");
            for &(j, start, end) in runs {
                for y in j.saturating_sub(1)..(j + 2).min(height) {
                    for x in start.saturating_sub(1)..(end + 1).min(width) {
                        let (at, local) = (y * width + x, (y - y0) * box_width + (x - x0));
                        if foreground[at] || counted[local] {
                            continue;
                        }
                        counted[local] = true;
                        let c = chroma([data[3 * at], data[3 * at + 1], data[3 * at + 2]]);
                        blob.accumulate(&c, x as f64, y as f64);
                    }
                }
            }
        }
    }
}

/// Deep pixels a blob's brightness needs (fewer: taken as 1).
const MIN_DEEP_PIXELS: usize = 5;
/// A deep pixel's core neighbourhood reaches this far (a 5 x 5 square): a
/// blurred disc's edge, whose coverage is below the light's, stays out of
/// the median.
const DEEP: usize = 2;

/// Rows between the rows [`chroma_noise`] samples.
const NOISE_ROW_STEP: usize = 8;

/// `|3 c_perp|^2` of a pixel's RGB, an integer (see [`Detector::label`]).
fn chroma_vector(pixel: &[u8]) -> [i32; 3] {
    let [r, g, b] = [pixel[0], pixel[1], pixel[2]].map(i32::from);
    let s = r + g + b;
    [3 * r - s, 3 * g - s, 3 * b - s]
}

/// The standard deviation of the image's per-channel noise as its chroma
/// shows it, 8-bit units, from the image alone: the robust scale of the
/// chroma differences of horizontally adjacent pixels (every
/// [`NOISE_ROW_STEP`]th row, disjoint pairs). On a flat patch of any colour
/// the difference of two pixels is `Delta c_perp`, two coordinates N(0, 2
/// sigma^2), so `|Delta c_perp|^2` is exponential of mean `4 sigma^2`, and
/// the mean of its smaller half is `(1 - ln 2) 4 sigma^2` (for an exponential
/// of mean `mu`, `E[X | X <= median] = mu (1 + (1 - p) ln(1 - p) / p)` at `p
/// = 1/2`). The lower half leaves out the edges, a small part of the pairs,
/// and grey texture (black on white) has no chroma to add; unlike the median,
/// its mean does not step with the whole values of 8-bit differences. 0 on a
/// noiseless image of flat patches.
pub fn chroma_noise(image: &ImageView<'_>) -> f64 {
    let width = image.width();
    if width < 2 {
        return 0.0;
    }
    let mut squares: Vec<i32> = image
        .data()
        .chunks_exact(3 * width)
        .step_by(NOISE_ROW_STEP)
        .flat_map(|row| {
            row.chunks_exact(6).map(|pair| {
                let (a, b) = (chroma_vector(&pair[..3]), chroma_vector(&pair[3..]));
                (0..3).map(|c| (a[c] - b[c]).pow(2)).sum::<i32>()
            })
        })
        .collect();
    if squares.is_empty() {
        return 0.0;
    }
    let half = squares.len().div_ceil(2);
    let (lower, _, _) = squares.select_nth_unstable(half - 1);
    let lower_sum: f64 =
        lower.iter().map(|&s| f64::from(s)).sum::<f64>() + f64::from(squares[half - 1]);
    // |3 Delta c_perp|^2 = 9 |Delta c_perp|^2.
    let lower_mean = lower_sum / half as f64 / 9.0;
    (lower_mean / (4.0 * (1.0 - std::f64::consts::LN_2))).sqrt()
}

/// Union-find root, with path halving.
fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}
