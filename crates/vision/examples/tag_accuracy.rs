//! Writes docs/vision-apriltag.md: the tag36h11 detector (`servo_vision::apriltag`,
//! the reference C library) against the exact corners of rendered tags, at read
//! noise 0, 2, 5 and 8 DN, sharp and defocused, with its time per frame.
//!
//! `cargo run --release -p servo-vision --example tag_accuracy`

// Its renderers and read noise; the disc cases stay unused here.
#[allow(dead_code)]
mod common;

use std::fmt::Write as _;
use std::time::Instant;

use nalgebra::{Isometry3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_geometry::statistics::nearest_rank;
use servo_vision::apriltag::{tag36h11_cells, tag_corners, TagDetector, TAG36H11_BLACK_WIDTH};
use servo_vision::blur::blur_by_discs;
use servo_vision::raster::{Plate, Tag};
use servo_vision::Renderer;

const VIEWS: usize = 500;
const SEED: u64 = 3611;
const NOISE_DN: [f64; 4] = [0.0, 2.0, 5.0, 8.0];
/// Defocus disc diameters, px: sharp, and a lens a little out of focus.
const BLUR_PX: [f32; 2] = [0.0, 3.0];
/// Four tags of 4-6 cm (black square), IDs across the family.
const LAYOUT: [(u16, [f64; 2], f64); 4] = [
    (3, [-0.05, 0.045], 0.05),
    (17, [0.05, 0.04], 0.04),
    (101, [0.045, -0.05], 0.06),
    (586, [-0.05, -0.05], 0.045),
];

/// A random view of the plate: 0.3-0.8 m, tilted up to 60 degrees, any roll.
fn view(rng: &mut impl Rng) -> Isometry3<f64> {
    let aim = Vector3::new(
        rng.random_range(-0.02..0.02),
        rng.random_range(-0.02..0.02),
        0.0,
    );
    let distance = rng.random_range(0.3..0.8);
    let tilt = rng.random_range(0.0f64..60.0).to_radians();
    let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
    let roll = rng.random_range(0.0..std::f64::consts::TAU);
    common::look_at(&aim, distance, tilt, azimuth, roll)
}

/// One (blur, noise) level: tags wholly inside, found, corner errors, times.
struct Level {
    blur_px: f32,
    sigma: f64,
    inside: usize,
    found: usize,
    wrong_ids: usize,
    errors: Vec<f64>,
    detect_ms: Vec<f64>,
}

fn main() {
    let renderers = common::renderers();
    let plate = Plate {
        size: Vector2::new(0.26, 0.26),
        colour: [235, 235, 235],
        discs: Vec::new(),
        tags: LAYOUT
            .iter()
            .map(|&(id, [x, y], side)| Tag {
                centre: Vector2::new(x, y),
                cell: side / TAG36H11_BLACK_WIDTH as f64,
                cells: tag36h11_cells(id).expect("in the family"),
                white: [235, 235, 235],
                black: [25, 25, 25],
            })
            .collect(),
    };
    let mut detector = TagDetector::new().expect("a detector");
    let mut levels: Vec<Level> = BLUR_PX
        .iter()
        .flat_map(|&blur_px| {
            NOISE_DN.iter().map(move |&sigma| Level {
                blur_px,
                sigma,
                inside: 0,
                found: 0,
                wrong_ids: 0,
                errors: Vec::new(),
                detect_ms: Vec::new(),
            })
        })
        .collect();
    let mut noise: Vec<ChaCha8Rng> = (0..levels.len())
        .map(|k| ChaCha8Rng::seed_from_u64(SEED + 1 + k as u64))
        .collect();
    let mut views = ChaCha8Rng::seed_from_u64(SEED);
    for k in 0..VIEWS {
        let renderer: &Renderer = &renderers[k % renderers.len()];
        let camera = renderer.camera();
        let pose = view(&mut views);
        let project = |c: &Vector2<f64>| {
            let point = pose.inverse_transform_point(&c.push(0.0).into()).coords;
            (point.z > 0.0)
                .then(|| camera.project(&point).ok())
                .flatten()
        };
        let sharp = renderer
            .scene(&plate, &pose)
            .expect("a valid scene")
            .render();
        for (b, &blur_px) in BLUR_PX.iter().enumerate() {
            let blurred = if blur_px > 0.0 {
                blur_by_discs(&sharp, &vec![blur_px; sharp.width * sharp.height])
            } else {
                sharp.clone()
            };
            for s in 0..NOISE_DN.len() {
                let at = b * NOISE_DN.len() + s;
                let level = &mut levels[at];
                let mut image = blurred.clone();
                common::add_read_noise(&mut image, level.sigma, &mut noise[at]);
                let start = Instant::now();
                let detections = detector.detect(&image.view()).expect("detects");
                level.detect_ms.push(start.elapsed().as_secs_f64() * 1e3);
                level.wrong_ids += detections
                    .iter()
                    .filter(|d| !LAYOUT.iter().any(|(id, ..)| *id == d.id))
                    .count();
                // The blur's reach and 3 px: the whole tag, white ring included.
                let margin = 3.0 + f64::from(blur_px) / 2.0;
                for &(id, [x, y], side) in &LAYOUT {
                    let centre = Vector2::new(x, y);
                    let ring: Option<Vec<Vector2<f64>>> = tag_corners(&centre, side * 1.25)
                        .iter()
                        .map(&project)
                        .collect();
                    let inside = ring.is_some_and(|r| {
                        r.iter().all(|p| {
                            p.x > margin
                                && p.y > margin
                                && p.x < 639.0 - margin
                                && p.y < 479.0 - margin
                        })
                    });
                    if !inside {
                        continue;
                    }
                    level.inside += 1;
                    let Some(d) = detections.iter().find(|d| d.id == id) else {
                        continue;
                    };
                    level.found += 1;
                    for (got, corner) in d.corners_px.iter().zip(tag_corners(&centre, side)) {
                        let exact = project(&corner).expect("inside");
                        level.errors.push((got - exact).norm());
                    }
                }
            }
        }
    }
    let mut doc = String::new();
    writeln!(
        doc,
        "# tag36h11 corners against the exact ones

Generated by `cargo run --release -p servo-vision --example tag_accuracy`.

{VIEWS} random views (0.3-0.8 m, tilted up to 60 degrees, any roll, through a pinhole and the \
         three lenses of docs/vision-detection.md in turn) of a plate with four tag36h11 tags \
         (IDs 3, 17, 101, 586; black squares of 4-6 cm, 25 DN on 235 DN), rendered by \
         `servo_vision::raster` (8 x 8 samples on cell edges). Defocus: `blur_by_discs` with a \
         3 px disc everywhere; read noise: `common::add_read_noise`. Detector: \
         `servo_vision::apriltag::TagDetector` (the reference C library 3.2: decimation 2, edge \
         refinement, 2 bits corrected, one thread). A tag counts when it lies wholly in the image \
         (its white ring 3 px, plus the blur's reach, inside the border); errors are each corner's \
         distance to the exact projection of the black square's corner. Time: the detector's, per \
         640 x 480 frame, one core, the machine's load included.
"
    )
    .unwrap();
    writeln!(
        doc,
        "| defocus (px) | read noise (DN) | found / inside | wrong IDs | corner median px | 95% px | max px | detect median ms |
|---|---|---|---|---|---|---|---|"
    )
    .unwrap();
    for level in &mut levels {
        level.errors.sort_by(f64::total_cmp);
        level.detect_ms.sort_by(f64::total_cmp);
        let at = |v: &[f64], q: f64| nearest_rank(v, q);
        writeln!(
            doc,
            "| {} | {} | {} / {} | {} | {:.4} | {:.4} | {:.4} | {:.2} |",
            level.blur_px,
            level.sigma,
            level.found,
            level.inside,
            level.wrong_ids,
            at(&level.errors, 0.5),
            at(&level.errors, 0.95),
            at(&level.errors, 1.0),
            at(&level.detect_ms, 0.5)
        )
        .unwrap();
    }
    writeln!(
        doc,
        "
The corners hold their accuracy through the noise (a little defocus helps the edge fit), \
         but the detector's time does not: on a noisy frame its quad search meets many more \
         candidate edges. Its `quad_sigma` smoothing (off here, the library's default) is the \
         first thing to weigh against that cost before `rendered` scenarios use tags."
    )
    .unwrap();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/vision-apriltag.md");
    std::fs::write(path, &doc).expect("write docs/vision-apriltag.md");
    print!("{doc}");
}
