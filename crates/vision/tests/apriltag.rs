//! AprilTags: the tag36h11 cells as the reference library draws them, and the
//! renderer's tags found by the detector where their exact corners project.

#[path = "../examples/common/mod.rs"]
#[allow(dead_code)]
mod common;

use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_vision::apriltag::{
    tag36h11_cells, tag_corners, AprilTagError, TagDetector, TAG36H11_BLACK_WIDTH,
};
use servo_vision::raster::{Plate, RenderOptions, Renderer, Tag};
use servo_vision::{CameraModel, Distortion, Intrinsics};

/// Tag 0 as the reference library's `apriltag_to_image` draws it (`#`
/// black), row 0 at the top: an independent transcription of its table.
const TAG_0: [&str; 10] = [
    "..........",
    ".########.",
    ".#..#.#.#.",
    ".##...#.#.",
    ".##..####.",
    ".#.#.####.",
    ".##.#..##.",
    ".####.###.",
    ".########.",
    "..........",
];

#[test]
fn tag_0_has_the_reference_library_s_cells_and_unknown_ids_are_refused() {
    let cells = tag36h11_cells(0).unwrap();
    assert_eq!(cells.width, 10);
    let drawn: Vec<String> = cells
        .white
        .chunks(10)
        .map(|row| row.iter().map(|&w| if w { '.' } else { '#' }).collect())
        .collect();
    assert_eq!(drawn, TAG_0);
    assert_eq!(tag36h11_cells(586).unwrap().width, 10);
    assert_eq!(
        tag36h11_cells(587),
        Err(AprilTagError::UnknownId {
            id: 587,
            count: 587
        })
    );
    assert!(tag36h11_cells(587)
        .unwrap_err()
        .to_string()
        .contains("0 to 586"));
}

/// A tag of the plate: black square of `side`, on the plate's white.
fn tag(id: u16, centre: Vector2<f64>, side: f64) -> Tag {
    Tag {
        centre,
        cell: side / TAG36H11_BLACK_WIDTH as f64,
        cells: tag36h11_cells(id).unwrap(),
        white: [235, 235, 235],
        black: [25, 25, 25],
    }
}

/// 60 random views (0.3-0.7 m, tilted up to 50 degrees, any roll) of four
/// tags of 4-6 cm, through a pinhole and a barrel lens: every tag wholly in
/// the image is found with its ID, no other ID is reported, and its corners,
/// numbered as the tag reads, lie where the exact corners project. Bounds
/// from the library's measured spread on such images
/// (docs/research/apriltag-detectors.md: mean 0.07 px, maximum 0.44 px over
/// 480 corners): median 0.15 px, maximum 1 px.
#[test]
fn rendered_tags_are_found_at_their_exact_corners() {
    let intrinsics = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap();
    let cameras = [
        CameraModel::pinhole(intrinsics),
        CameraModel::new(
            intrinsics,
            Distortion::new(-0.2, 0.05, 0.0, 0.0, 0.0).unwrap(),
        ),
    ];
    let layout = [
        (3_u16, Vector2::new(-0.05, 0.045), 0.05),
        (17, Vector2::new(0.05, 0.04), 0.04),
        (101, Vector2::new(0.045, -0.05), 0.06),
        (586, Vector2::new(-0.05, -0.05), 0.045),
    ];
    let plate = Plate {
        size: Vector2::new(0.26, 0.26),
        colour: [235, 235, 235],
        discs: Vec::new(),
        tags: layout.iter().map(|&(id, c, s)| tag(id, c, s)).collect(),
    };
    let mut detector = TagDetector::new().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(36);
    let (mut errors, mut found, mut inside) = (Vec::new(), 0, 0);
    for k in 0..60 {
        let camera = cameras[k % cameras.len()];
        let renderer = Renderer::new(camera, 640, 480, RenderOptions::default()).unwrap();
        let pose = common::look_at(
            &Vector3::new(
                rng.random_range(-0.02..0.02),
                rng.random_range(-0.02..0.02),
                0.0,
            ),
            rng.random_range(0.3..0.7),
            rng.random_range(0.0f64..50.0).to_radians(),
            rng.random_range(0.0..std::f64::consts::TAU),
            rng.random_range(0.0..std::f64::consts::TAU),
        );
        let project = |c: &Vector2<f64>| {
            let point = pose.inverse_transform_point(&c.push(0.0).into()).coords;
            camera.project(&point).expect("in front")
        };
        let image = renderer.scene(&plate, &pose).unwrap().render();
        let detections = detector.detect(&image.view()).unwrap();
        assert!(
            detections
                .iter()
                .all(|d| layout.iter().any(|(id, ..)| *id == d.id)),
            "view {k}: an ID not on the plate"
        );
        for &(id, centre, side) in &layout {
            // The whole tag, white ring included, 3 px inside the image.
            let ring = tag_corners(&centre, side * 10.0 / 8.0).map(|c| project(&c));
            if !ring
                .iter()
                .all(|p| p.x > 3.0 && p.y > 3.0 && p.x < 636.0 && p.y < 476.0)
            {
                continue;
            }
            inside += 1;
            let Some(detection) = detections.iter().find(|d| d.id == id) else {
                continue;
            };
            found += 1;
            for (got, corner) in detection.corners_px.iter().zip(tag_corners(&centre, side)) {
                errors.push((got - project(&corner)).norm());
            }
        }
    }
    assert!(inside >= 150, "{inside} tags wholly in view");
    assert_eq!(found, inside, "every tag wholly in view is found");
    errors.sort_by(f64::total_cmp);
    let (median, max) = (errors[errors.len() / 2], errors[errors.len() - 1]);
    assert!(
        median < 0.15 && max < 1.0,
        "corner error median {median} px, max {max} px"
    );
}
