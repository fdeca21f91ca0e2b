//! The camera view: a link between the camera and the plate hides what is
//! behind it (a marker becomes partly hidden or missing, the depth is the
//! link's), one behind the plate is not drawn, and rendering is deterministic.

use nalgebra::{Isometry3, Vector2, Vector3};
use servo_vision::detect::{Detector, DetectorConfig, ExpectedMarker, MarkerStatus};
use servo_vision::perspective::{projected_disc, DiscInCamera};
use servo_vision::{CameraModel, Intrinsics};

use super::{CameraRenderer, BACKGROUND, PLATE_COLOUR};
use crate::sensor::link_shapes::LinkShapes;
use crate::sensor::unseen_of;

const LINK_COLOUR: [f64; 3] = [0.6, 0.6, 0.6];

fn camera() -> CameraModel {
    CameraModel::pinhole(Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap())
}

/// A plate at the world origin (marker face up), markers at `(+-0.05, 0)`; the
/// camera 0.5 m above it looking down (camera y along -world y).
fn scene() -> (CameraRenderer, Isometry3<f64>) {
    let markers = [Vector2::new(-0.05, 0.0), Vector2::new(0.05, 0.0)];
    let renderer = CameraRenderer::new(
        camera(),
        640,
        480,
        Isometry3::identity(),
        0.3,
        &markers,
        0.01,
    )
    .unwrap();
    let pose = Isometry3::new(
        Vector3::new(0.0, 0.0, 0.5),
        Vector3::new(std::f64::consts::PI, 0.0, 0.0),
    );
    (renderer, pose)
}

fn expected(renderer: &CameraRenderer, pose: &Isometry3<f64>) -> Vec<ExpectedMarker> {
    renderer
        .plate()
        .discs
        .iter()
        .enumerate()
        .map(|(id, disc)| ExpectedMarker {
            id: id as u32,
            area_px: projected_disc(
                &camera(),
                &DiscInCamera::seen_from(pose, &disc.centre, disc.radius),
            )
            .unwrap()
            .area_px,
        })
        .collect()
}

#[test]
fn a_link_between_camera_and_plate_hides_the_marker_behind_it_and_sets_the_depth() {
    let (renderer, pose) = scene();
    // A 4 cm cube (link 0, at the world origin here) 0.2 m above marker 0, off-centre
    // so that it covers part of the disc.
    let links = LinkShapes::none().with_box(
        0,
        Isometry3::translation(-0.05 + 0.012, 0.0, 0.2),
        Vector3::repeat(0.02),
        LINK_COLOUR,
    );
    let poses = [(0, Isometry3::identity())];
    let posed = links.at(&poses);
    let image = renderer.render(&pose, &posed);
    let detector = Detector::new(DetectorConfig::default()).unwrap();
    let reports = detector
        .detect(&image.view(), &expected(&renderer, &pose))
        .unwrap();
    assert!(
        matches!(
            reports[0].status,
            MarkerStatus::PartlyHidden { .. }
                | MarkerStatus::Missing
                | MarkerStatus::Fragmented { .. }
        ),
        "marker 0 behind the link: {:?}",
        reports[0].status
    );
    assert!(
        unseen_of(&reports[0].status).is_err(),
        "not used by the loop"
    );
    assert!(
        matches!(reports[1].status, MarkerStatus::Detected(_)),
        "{:?}",
        reports[1].status
    );
    // The box's top face (z = 0.22 m) is 0.28 m from the camera; the plate 0.5 m.
    // Pixel of the point (-0.038, 0, 0.22): u = 319.5 + 800 * (-0.038) / 0.28.
    let depth = renderer.depth(&pose, &posed);
    let u = (319.5 - 800.0 * 0.038 / 0.28_f64).round() as usize;
    let z = depth[240 * 640 + u];
    assert!((f64::from(z) - 0.28).abs() < 1e-6, "link depth {z}");
    assert!(
        (f64::from(depth[10 * 640 + 320]) - 0.5).abs() < 1e-6,
        "plate depth"
    );
    // The top face's normal is the optical axis: the shade is 0.35 + 0.65 cos of
    // the ray's angle to it, on the link's grey.
    let x = (u as f64 - 319.5) / 800.0;
    let shade = 0.35 + 0.65 / (1.0 + x * x).sqrt();
    let k = 3 * (240 * 640 + u);
    assert_eq!(image.data[k], (255.0 * 0.6 * shade).round() as u8);
    // Without the link both markers are whole.
    let bare = renderer.render(&pose, &LinkShapes::none().at(&[]));
    let reports = detector
        .detect(&bare.view(), &expected(&renderer, &pose))
        .unwrap();
    assert!(reports
        .iter()
        .all(|r| matches!(r.status, MarkerStatus::Detected(_))));
}

#[test]
fn a_link_behind_the_plate_is_not_drawn_and_one_beside_it_is_seen_on_the_background() {
    let (renderer, pose) = scene();
    let links = LinkShapes::none()
        .with_box(
            0,
            Isometry3::translation(0.0, 0.0, -0.1),
            Vector3::repeat(0.02),
            LINK_COLOUR,
        )
        .with_box(
            0,
            Isometry3::translation(0.17, 0.0, 0.0),
            Vector3::repeat(0.02),
            LINK_COLOUR,
        );
    let poses = [(0, Isometry3::identity())];
    let image = renderer.render(&pose, &links.at(&poses));
    let bare = renderer.render(&pose, &LinkShapes::none().at(&[]));
    // Under the plate's centre: still the plate.
    let centre = 3 * (240 * 640 + 320);
    assert_eq!(&image.data[centre..centre + 3], &PLATE_COLOUR);
    // World x = 0.17, off the plate, is image u = 319.5 + 800 * 0.17 / 0.48 on
    // the box top (z = 0.02): seen where the bare view shows the background.
    let u = (319.5 + 800.0 * 0.17 / 0.48_f64).round() as usize;
    let k = 3 * (240 * 640 + u);
    assert_eq!(&bare.data[k..k + 3], &BACKGROUND);
    assert_ne!(&image.data[k..k + 3], &BACKGROUND);
    // Deterministic.
    assert_eq!(image, renderer.render(&pose, &links.at(&poses)));
}

#[test]
fn occlusion_segments_use_the_same_shapes() {
    let links = LinkShapes::none().with_box(
        0,
        Isometry3::translation(0.0, 0.0, 0.2),
        Vector3::repeat(0.02),
        LINK_COLOUR,
    );
    let poses = [(0, Isometry3::identity())];
    let posed = links.at(&poses);
    let camera = Vector3::new(0.0, 0.0, 0.5);
    assert!(posed.segment_blocked(&camera, &Vector3::zeros()));
    assert!(!posed.segment_blocked(&camera, &Vector3::new(0.1, 0.0, 0.0)));
}

#[test]
fn lighting_shades_the_plate_by_ambient_distant_and_camera_light() {
    use servo_scenario::Lighting;
    let (renderer, pose) = scene();
    let lighting = Lighting {
        ambient: 0.1,
        directional: 0.3,
        // Travelling down at 60 deg from the plate's normal: cos = 0.5.
        directional_direction: nalgebra::Unit::new_normalize(Vector3::new(
            3.0_f64.sqrt(),
            0.0,
            -1.0,
        )),
        camera_light: 0.05,
    };
    let lit = renderer
        .clone()
        .lit_by(Some(lighting))
        .render(&pose, &LinkShapes::none().at(&[]));
    let bare = renderer.render(&pose, &LinkShapes::none().at(&[]));
    let value = |image: &servo_vision::RgbImage, i: usize, j: usize| image.data[3 * (j * 640 + i)];
    // Plate pixels away from the markers: the camera 0.5 m above, a ray at
    // normalized m has cos(i) / r^2 = 0.5 / (0.5 sqrt(1 + |m|^2))^3.
    for (i, j) in [(320, 120), (100, 400), (500, 100)] {
        assert_eq!(value(&bare, i, j), PLATE_COLOUR[0]);
        let m = camera()
            .pixel_to_normalized(&Vector2::new(i as f64, j as f64))
            .unwrap();
        let camera_term = 0.05 * 0.5 / (0.5 * (1.0 + m.norm_squared()).sqrt()).powi(3);
        let factor = 0.1 + 0.3 * 0.5 + camera_term;
        let expected = (f64::from(PLATE_COLOUR[0]) * factor).round().min(255.0) as u8;
        assert_eq!(value(&lit, i, j), expected, "pixel ({i}, {j})");
    }
    // Beyond the plate, the background is not lit.
    assert_eq!(value(&lit, 0, 0), value(&bare, 0, 0));
}
