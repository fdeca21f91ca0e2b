//! Blur of an RGB8 image by a disc of varying size: a thin lens's defocus,
//! whose disc of confusion changes with each pixel's depth.
//!
//! Each pixel takes the mean of a square box with the per-axis variance of
//! its disc (a uniform disc of diameter `c` has `c^2 / 16`), mixed between
//! the two nearest odd widths so that the variance is exact (a box `2k + 1`
//! pixels wide has `k (k + 1) / 3`). Box sums come from a summed-area table,
//! so a pixel costs the same whatever its blur; boxes shrink at the image
//! border (the mean of what is inside).

use crate::image::{channel, RgbImage};

/// `image` with pixel `k` blurred as by a uniform disc of diameter
/// `diameter_px[k]` pixels (row-major; 0 leaves it as it is).
///
/// # Panics
/// If `diameter_px` does not hold one value per pixel.
pub fn blur_by_discs(image: &RgbImage, diameter_px: &[f32]) -> RgbImage {
    let (w, h) = (image.width, image.height);
    assert_eq!(diameter_px.len(), w * h, "one diameter a pixel");
    // (w + 1) x (h + 1) sums per channel, a zero first row and column.
    let stride = w + 1;
    let mut table = vec![[0u32; 3]; stride * (h + 1)];
    for j in 0..h {
        let mut row = [0u32; 3];
        for i in 0..w {
            for c in 0..3 {
                row[c] += u32::from(image.data[3 * (j * w + i) + c]);
                table[(j + 1) * stride + i + 1][c] = table[j * stride + i + 1][c] + row[c];
            }
        }
    }
    // The sums of a box of half-width `k` about `(i, j)`, and its pixels.
    let box_sum = |i: usize, j: usize, k: usize| -> ([u32; 3], usize) {
        let (x0, x1) = (i.saturating_sub(k), (i + k).min(w - 1) + 1);
        let (y0, y1) = (j.saturating_sub(k), (j + k).min(h - 1) + 1);
        let (a, b, c, d) = (
            table[y1 * stride + x1],
            table[y0 * stride + x1],
            table[y1 * stride + x0],
            table[y0 * stride + x0],
        );
        (
            std::array::from_fn(|ch| a[ch] + d[ch] - b[ch] - c[ch]),
            (x1 - x0) * (y1 - y0),
        )
    };
    let mut out = image.clone();
    for j in 0..h {
        for i in 0..w {
            let diameter = f64::from(diameter_px[j * w + i]);
            let (k, t) = box_mix(diameter * diameter / 16.0);
            if k == 0 && t < 1e-3 {
                continue;
            }
            let ((narrow, n_narrow), (wide, n_wide)) = (box_sum(i, j, k), box_sum(i, j, k + 1));
            let (a, b) = ((1.0 - t) / n_narrow as f64, t / n_wide as f64);
            for c in 0..3 {
                let value = a * f64::from(narrow[c]) + b * f64::from(wide[c]);
                out.data[3 * (j * w + i) + c] = channel(value);
            }
        }
    }
    out
}

/// The half-width `k` and weight `t` in `[0, 1)` such that `(1 - t) box_k +
/// t box_{k+1}` has per-axis variance `variance` (module docs).
pub fn box_mix(variance: f64) -> (usize, f64) {
    let box_variance = |k: usize| (k * (k + 1)) as f64 / 3.0;
    let mut k = 0;
    while box_variance(k + 1) <= variance {
        k += 1;
    }
    let t = (variance - box_variance(k)) / (box_variance(k + 1) - box_variance(k));
    (k, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vertical edge: columns `< 100` at 0, the rest at 255.
    fn edge() -> RgbImage {
        let (width, height) = (200, 40);
        let mut data = Vec::with_capacity(3 * width * height);
        for _ in 0..height {
            for i in 0..width {
                data.extend([if i < 100 { 0 } else { 255 }; 3]);
            }
        }
        RgbImage {
            width,
            height,
            data,
        }
    }

    /// The variance of the blur across the edge on row `j`: the profile's
    /// differences are the kernel's marginal, its second moment the
    /// variance; with the bound on its error from each value's rounding.
    fn edge_variance(image: &RgbImage, j: usize) -> (f64, f64) {
        let row: Vec<f64> = (0..image.width)
            .map(|i| f64::from(image.data[3 * (j * image.width + i)]))
            .collect();
        let steps: Vec<(f64, f64)> = row
            .windows(2)
            .enumerate()
            .map(|(i, w)| (i as f64 + 0.5 - 99.5, w[1] - w[0]))
            .collect();
        let total: f64 = steps.iter().map(|(_, d)| d).sum();
        let variance = steps.iter().map(|(x, d)| d * x * x).sum::<f64>() / total;
        // A rounded value is off by at most 0.5 DN, a difference by at most
        // 1 DN, wherever the profile is not flat.
        let bound = steps
            .iter()
            .filter(|(_, d)| *d != 0.0)
            .map(|(x, _)| x * x)
            .sum::<f64>()
            / total;
        (variance, bound)
    }

    #[test]
    fn a_disc_blurs_an_edge_by_its_variance_and_zero_leaves_it_sharp() {
        let image = edge();
        let n = image.width * image.height;
        assert_eq!(blur_by_discs(&image, &vec![0.0; n]), image);
        // 1.6 px (a fraction of the 3-px box), 6.4 px (between the 5- and
        // 7-px boxes), 16 px.
        for diameter in [1.6_f32, 6.4, 16.0] {
            let blurred = blur_by_discs(&image, &vec![diameter; n]);
            let (variance, bound) = edge_variance(&blurred, 20);
            let disc = f64::from(diameter * diameter) / 16.0;
            assert!(
                (variance - disc).abs() <= bound,
                "{diameter} px: variance {variance}, the disc's {disc} (rounding allows {bound})"
            );
        }
        // Each pixel by its own diameter: rows 0-19 sharp, 20-39 blurred.
        let diameters: Vec<f32> = (0..n)
            .map(|k| if k / image.width < 20 { 0.0 } else { 6.4 })
            .collect();
        let mixed = blur_by_discs(&image, &diameters);
        let row = |img: &RgbImage, j: usize| {
            img.data[3 * j * img.width..3 * (j + 1) * img.width].to_vec()
        };
        assert_eq!(row(&mixed, 5), row(&image, 5));
        assert_eq!(
            row(&mixed, 35),
            row(&blur_by_discs(&image, &vec![6.4; n]), 35)
        );
    }

    #[test]
    fn box_mixtures_have_the_asked_variance() {
        let box_variance = |k: usize| (k * (k + 1)) as f64 / 3.0;
        for variance in [0.0, 0.1, 2.0 / 3.0, 1.0, 2.56, 16.0, 144.0] {
            let (k, t) = box_mix(variance);
            assert!((0.0..1.0).contains(&t), "{variance}: t = {t}");
            let mixed = (1.0 - t) * box_variance(k) + t * box_variance(k + 1);
            assert!((mixed - variance).abs() < 1e-12, "{variance}: {mixed}");
        }
    }
}
