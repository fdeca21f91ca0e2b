//! Pixels in the loop: the renderer and the detector against exact references.

#[path = "../examples/common/mod.rs"]
#[allow(dead_code)]
mod common;

use common::{Outcome, Placement};
use nalgebra::{Isometry3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_vision::detect::{
    chroma_noise, Detector, DetectorConfig, ExpectedMarker, MarkerStatus, PALETTE,
};
use servo_vision::image::{ImageView, RgbImage};
use servo_vision::perspective::{projected_disc, DiscInCamera};
use servo_vision::raster::{Disc, Plate, RenderOptions, Renderer};
use servo_vision::{CameraModel, Intrinsics};

fn detector() -> Detector {
    Detector::new(DetectorConfig::default()).expect("defaults are valid")
}

/// Median of a non-empty list.
fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Random views through a pinhole and three lenses: every marker wholly inside the
/// image is detected, within 0.05 px (median) and 0.3 px (max) of the exact
/// centroid of its image; every marker wholly outside is missing, and one within
/// 2 px of a border is cut, missing or (if it did not touch it) detected as accurately.
#[test]
fn detected_centroids_match_the_exact_image_centroid() {
    let renderers = common::renderers();
    let detector = detector();
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut errors = Vec::new();
    for case_index in 0..80 {
        let case = common::random_case(&mut rng, case_index % renderers.len());
        let Some(outcomes) = common::run(&case, &renderers[case.camera], &detector) else {
            continue;
        };
        for Outcome {
            id,
            truth,
            placement,
            status,
        } in outcomes
        {
            match (placement, &status) {
                (Placement::Inside | Placement::Border, MarkerStatus::Detected(found)) => {
                    errors.push((found.centroid_px - truth.centroid_px).norm());
                }
                (Placement::Outside, MarkerStatus::Missing)
                | (Placement::Border, MarkerStatus::CutByBorder | MarkerStatus::Missing) => {}
                other => panic!("case {case_index}, marker {id}: {other:?}"),
            }
        }
    }
    assert!(errors.len() > 300, "only {} detections", errors.len());
    let max = errors.iter().copied().fold(0.0, f64::max);
    let median = median(&mut errors);
    assert!(median <= 0.05, "median error {median:.4} px");
    assert!(max <= 0.3, "max error {max:.4} px");
}

/// The noise `chroma_noise` measures in a rendered frame is the read noise
/// added to it: within 3% of sigma_eff = sqrt(sigma^2 + 1/12) (rounding to whole
/// 8-bit values adds 1/12 DN^2 of variance) on random views with 8 markers, 0
/// on the noiseless frame. 3%: the lower-half mean of ~19 000 pair
/// differences scatters by about 0.7%, and at 1 DN the rounded noise's shape,
/// not quite Gaussian, moves it by up to 1.7% (measured over these cases).
#[test]
fn the_noise_the_detector_measures_is_the_noise_added() {
    let renderers = common::renderers();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for case_index in 0..12 {
        let case = common::random_case(&mut rng, case_index % renderers.len());
        let clean = renderers[case.camera]
            .scene(&case.plate, &case.pose)
            .expect("valid")
            .render();
        assert_eq!(chroma_noise(&clean.view()), 0.0, "case {case_index}");
        for sigma in [1.0, 2.0, 5.0, 8.0] {
            let mut noisy = clean.clone();
            common::add_read_noise(&mut noisy, sigma, &mut rng);
            let expected = (sigma * sigma + 1.0 / 12.0_f64).sqrt();
            let measured = chroma_noise(&noisy.view());
            assert!(
                (measured / expected - 1.0).abs() < 0.03,
                "case {case_index}, sigma {sigma}: measured {measured:.3}, expected {expected:.3}"
            );
        }
    }
}

/// Read noise up to 8 DN, a machine-vision camera's worst at ordinary gain:
/// every marker wholly inside is still detected (none merged or cut by
/// noise pixels), within the tolerances below of the exact centroid, and
/// the threshold stays above the noise (the fixed `min_chroma = 3` alone let
/// the noise through from 2-3 DN on: the failure of issue 23).
#[test]
fn markers_are_detected_through_read_noise() {
    let renderers = common::renderers();
    let detector = detector();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for (sigma, median_tolerance, max_tolerance) in
        [(2.0, 0.05, 0.3), (5.0, 0.08, 0.4), (8.0, 0.12, 0.6)]
    {
        let mut errors = Vec::new();
        for case_index in 0..40 {
            let case = common::random_case(&mut rng, case_index % renderers.len());
            let Some(outcomes) =
                common::run_noisy(&case, &renderers[case.camera], &detector, sigma, &mut rng)
            else {
                continue;
            };
            for outcome in outcomes {
                match (outcome.placement, &outcome.status) {
                    (Placement::Inside | Placement::Border, MarkerStatus::Detected(found)) => {
                        errors.push((found.centroid_px - outcome.truth.centroid_px).norm());
                    }
                    (Placement::Outside, MarkerStatus::Missing)
                    | (Placement::Border, MarkerStatus::CutByBorder | MarkerStatus::Missing) => {}
                    other => panic!(
                        "sigma {sigma}, case {case_index}, marker {}: {other:?}",
                        outcome.id
                    ),
                }
            }
        }
        assert!(
            errors.len() > 150,
            "sigma {sigma}: only {} detections",
            errors.len()
        );
        let max = errors.iter().copied().fold(0.0, f64::max);
        let median = median(&mut errors);
        assert!(
            median <= median_tolerance,
            "sigma {sigma}: median error {median:.4} px"
        );
        assert!(max <= max_tolerance, "sigma {sigma}: max error {max:.4} px");
    }
}

/// The ring takes back a marker's edge below the threshold. A high floor
/// (`min_chroma` 60 of the palette's ~110: coverage under 55% is not
/// foreground) cuts a band of the anti-aliased edge off a small disc, about
/// 6% of a 5 px disc's area; with its ring the disc is detected whole, its
/// area and centroid those of the default threshold's to 1% and 0.02 px.
#[test]
fn the_ring_takes_back_the_edge_a_high_threshold_cuts() {
    let pose = facing(0.5);
    // 5 px radius: 3.125 mm at 0.5 m, f = 800 px.
    let plate = plate(vec![disc(2, 0.011, -0.007, 0.003125)]);
    let image = Renderer::new(pinhole(), 640, 480, RenderOptions::default())
        .expect("valid")
        .scene(&plate, &pose)
        .expect("valid")
        .render();
    let expected = expected(&plate, &pose, &[2]);
    let high = Detector::new(DetectorConfig {
        min_chroma: 60.0,
        ..DetectorConfig::default()
    })
    .expect("valid");
    let found =
        |detector: &Detector| match &detector.detect(&image.view(), &expected).expect("valid")[0]
            .status
        {
            MarkerStatus::Detected(found) => *found,
            other => panic!("{other:?}"),
        };
    let (cut, whole) = (found(&high), found(&detector()));
    assert!(
        (cut.area_px / whole.area_px - 1.0).abs() < 0.01,
        "{} against {}",
        cut.area_px,
        whole.area_px
    );
    assert!((cut.centroid_px - whole.centroid_px).norm() < 0.02);
}

/// Light at 55-85% of the palette colour, varying across the image (as a
/// ring light and vignetting make it), and 2 DN of read noise: each marker's
/// area is its exact area within 3%, as in even light, and its centroid the
/// exact one; read against the palette colour alone the areas would be the
/// light's 55-85%.
#[test]
fn the_area_is_read_against_each_marker_s_own_light() {
    let pose = facing(0.5);
    let ids: Vec<u32> = (0..4).collect();
    // 8 and 12 px radii, across the image.
    let plate = plate(vec![
        disc(0, -0.12, -0.08, 0.005),
        disc(1, 0.12, -0.08, 0.0075),
        disc(2, -0.12, 0.08, 0.0075),
        disc(3, 0.0, 0.0, 0.005),
    ]);
    let mut image = Renderer::new(pinhole(), 640, 480, RenderOptions::default())
        .expect("valid")
        .scene(&plate, &pose)
        .expect("valid")
        .render();
    let width = image.width;
    for (k, pixel) in image.data.chunks_exact_mut(3).enumerate() {
        let (x, y) = ((k % width) as f64 / 639.0, (k / width) as f64 / 479.0);
        let light = 0.85 - 0.2 * x - 0.1 * y;
        for c in pixel {
            *c = (f64::from(*c) * light).round() as u8;
        }
    }
    common::add_read_noise(&mut image, 2.0, &mut ChaCha8Rng::seed_from_u64(21));
    let expected = expected(&plate, &pose, &ids);
    for ((status, want), d) in statuses(&image, &expected)
        .iter()
        .zip(&expected)
        .zip(&plate.discs)
    {
        let MarkerStatus::Detected(found) = status else {
            panic!("marker {}: {status:?}", want.id);
        };
        // The light's gradient over a disc (under 2%) moves the centroid by
        // about a hundredth of a pixel; the noise by as much again.
        let exact = projected_disc(
            &pinhole(),
            &DiscInCamera::seen_from(&pose, &d.centre, d.radius),
        )
        .expect("in front")
        .centroid_px;
        assert!(
            (found.centroid_px - exact).norm() < 0.05,
            "marker {}: {} against {exact}",
            want.id,
            found.centroid_px
        );
        assert!(
            (found.area_px / want.area_px - 1.0).abs() < 0.03,
            "marker {}: area {} against {}",
            want.id,
            found.area_px,
            want.area_px
        );
    }
}

fn pinhole() -> CameraModel {
    CameraModel::pinhole(Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).expect("valid"))
}

/// Facing the marker face from `distance`, camera y along -plate y.
fn facing(distance: f64) -> Isometry3<f64> {
    Isometry3::new(
        Vector3::new(0.0, 0.0, distance),
        Vector3::new(std::f64::consts::PI, 0.0, 0.0),
    )
}

fn disc(id: usize, x: f64, y: f64, radius: f64) -> Disc {
    Disc {
        centre: Vector2::new(x, y),
        radius,
        colour: PALETTE[id],
    }
}

fn plate(discs: Vec<Disc>) -> Plate {
    Plate {
        size: Vector2::new(0.6, 0.5),
        colour: [230, 230, 230],
        discs,
        tags: Vec::new(),
    }
}

/// Exact expected areas of `ids` (disc `k` of the plate is marker `ids[k]`).
fn expected(plate: &Plate, pose: &Isometry3<f64>, ids: &[u32]) -> Vec<ExpectedMarker> {
    plate
        .discs
        .iter()
        .zip(ids)
        .map(|(d, &id)| ExpectedMarker {
            id,
            area_px: projected_disc(
                &pinhole(),
                &DiscInCamera::seen_from(pose, &d.centre, d.radius),
            )
            .expect("in front")
            .area_px,
        })
        .collect()
}

/// Paints the pixels with centres in `[u0, u1) x [v0, v1)` a neutral grey (an occluder).
fn occlude(image: &mut RgbImage, (u0, u1): (usize, usize), (v0, v1): (usize, usize)) {
    for j in v0..v1 {
        for i in u0..u1 {
            let k = 3 * (j * image.width + i);
            image.data[k..k + 3].copy_from_slice(&[90, 90, 90]);
        }
    }
}

fn statuses(image: &RgbImage, expected: &[ExpectedMarker]) -> Vec<MarkerStatus> {
    detector()
        .detect(&image.view(), expected)
        .expect("valid")
        .into_iter()
        .map(|r| r.status)
        .collect()
}

/// At 0.5 m, f = 800 px: 1 cm on the plate is 16 px; the plate centre is pixel (319.5, 239.5).
#[test]
fn a_missing_cut_merged_or_hidden_marker_is_reported_not_returned() {
    let pose = facing(0.5);
    let plate = plate(vec![
        disc(0, -0.1, -0.08, 0.01), // whole
        disc(1, 0.05, 0.05, 0.01),  // overlaps 2
        disc(2, 0.062, 0.05, 0.01), // overlaps 1
        disc(3, -0.205, 0.0, 0.01), // across the left border (u = -8)
        disc(4, 0.1, -0.05, 0.01),  // half hidden below
        disc(5, -0.05, 0.08, 0.01), // split by a bar
    ]);
    let renderer = Renderer::new(pinhole(), 640, 480, RenderOptions::default()).expect("valid");
    let mut image = renderer.scene(&plate, &pose).expect("valid").render();
    // Marker 4 is centred at pixel (479.5, 319.5) (plate y is image -v): hide v >= 320.
    occlude(&mut image, (455, 505), (320, 345));
    // Marker 5 at (239.5, 111.5): a 4 px bar across its middle.
    occlude(&mut image, (215, 265), (110, 114));
    let mut expected = expected(&plate, &pose, &[0, 1, 2, 3, 4, 5]);
    expected.push(ExpectedMarker {
        id: 6,
        area_px: 300.0,
    });
    let statuses = statuses(&image, &expected);
    assert!(
        matches!(statuses[0], MarkerStatus::Detected(_)),
        "{:?}",
        statuses[0]
    );
    assert_eq!(statuses[1], MarkerStatus::Merged { other_ids: vec![2] });
    assert_eq!(statuses[2], MarkerStatus::Merged { other_ids: vec![1] });
    assert_eq!(statuses[3], MarkerStatus::CutByBorder);
    let MarkerStatus::PartlyHidden { visible_fraction } = statuses[4] else {
        panic!("{:?}", statuses[4]);
    };
    assert!((visible_fraction - 0.5).abs() < 0.03, "{visible_fraction}");
    assert!(
        matches!(statuses[5], MarkerStatus::Fragmented { pieces: 2, .. }),
        "{:?}",
        statuses[5]
    );
    assert_eq!(statuses[6], MarkerStatus::Missing);
}

/// A small cut (5 px of a 16 px radius disc) is still caught by the expected area, and a
/// blob twice the expected size is not returned as a point.
#[test]
fn the_area_test_catches_a_sliver_and_an_oversized_blob() {
    let pose = facing(0.5);
    let plate = plate(vec![disc(0, 0.0, 0.0, 0.01)]);
    let renderer = Renderer::new(pinhole(), 640, 480, RenderOptions::default()).expect("valid");
    let whole = renderer.scene(&plate, &pose).expect("valid").render();
    let mut image = whole.clone();
    occlude(&mut image, (300, 340), (251, 260));
    let expected = expected(&plate, &pose, &[0]);
    let MarkerStatus::PartlyHidden { visible_fraction } = statuses(&image, &expected)[0] else {
        panic!("a sliver cut went unnoticed");
    };
    assert!(
        visible_fraction > 0.85 && visible_fraction < 0.95,
        "{visible_fraction}"
    );
    let doubled = [ExpectedMarker {
        area_px: expected[0].area_px / 2.0,
        ..expected[0]
    }];
    assert_eq!(
        statuses(&whole, &doubled)[0],
        MarkerStatus::Merged { other_ids: vec![] }
    );
}

/// Why the detector needs the expected area: a half disc's area is 0.946 of the
/// area `4 pi sqrt(det Sigma)` of the ellipse with its second moments, so a
/// second-moment self-check would pass it as whole at the 95% threshold.
#[test]
fn a_half_disc_fools_the_second_moment_test() {
    let pose = facing(0.5);
    let plate = plate(vec![disc(0, 0.0, 0.0, 0.02)]);
    let renderer = Renderer::new(pinhole(), 640, 480, RenderOptions::default()).expect("valid");
    let mut image = renderer.scene(&plate, &pose).expect("valid").render();
    occlude(&mut image, (280, 360), (240, 280));
    // With a tiny expected area the half disc is "oversized"; use a loose
    // threshold to read its moments as a detection.
    let loose = Detector::new(DetectorConfig {
        min_visible_fraction: 0.01,
        ..DetectorConfig::default()
    })
    .expect("valid");
    let reports = loose
        .detect(
            &image.view(),
            &[ExpectedMarker {
                id: 0,
                area_px: 1000.0,
            }],
        )
        .expect("valid");
    let MarkerStatus::Detected(half) = &reports[0].status else {
        panic!("{:?}", reports[0]);
    };
    let ellipse = 4.0 * std::f64::consts::PI * half.covariance_px.determinant().sqrt();
    let ratio = half.area_px / ellipse;
    assert!(
        (ratio - 0.946).abs() < 0.01,
        "area / moment-ellipse area = {ratio}"
    );
}

/// Rows are independent: any split into bands gives the same bytes; the depth of a
/// fronto-parallel plate is its distance; the back of the plate shows no discs.
#[test]
fn bands_render_the_same_bytes_and_depth_is_the_plane_distance() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let renderers = common::renderers();
    let case = common::random_case(&mut rng, 3);
    let scene = renderers[3].scene(&case.plate, &case.pose).expect("valid");
    let whole = scene.render();
    let mut banded = vec![0; whole.data.len()];
    let stride = 3 * common::WIDTH;
    for (band, rows) in [(0, 7), (7, 200), (207, 273)] {
        scene.render_rows(band, &mut banded[band * stride..(band + rows) * stride]);
    }
    assert!(banded == whole.data, "a band split changed the image");
    assert_eq!(whole, scene.render(), "not deterministic");

    let renderer = Renderer::new(pinhole(), 64, 48, RenderOptions::default()).expect("valid");
    let plate = plate(vec![disc(0, 0.0, 0.0, 0.01)]);
    let depth = renderer.scene(&plate, &facing(0.5)).expect("valid").depth();
    assert!(
        depth.iter().all(|&z| (z - 0.5).abs() < 1e-6),
        "{:?}",
        &depth[..4]
    );
    let behind = Isometry3::new(Vector3::new(0.0, 0.0, -0.5), Vector3::zeros());
    let back = renderer.scene(&plate, &behind).expect("valid").render();
    assert!(
        back.data.chunks(3).all(|c| c == [230, 230, 230]),
        "the back shows a disc"
    );
}

/// The palette: hues 45 degrees apart, equal chroma.
#[test]
fn palette_hues_are_45_degrees_apart() {
    let hue = |c: [u8; 3]| {
        let [r, g, b] = c.map(f64::from);
        ((g - b) / 2f64.sqrt())
            .atan2((2.0 * r - g - b) / 6f64.sqrt())
            .to_degrees()
    };
    for (k, colour) in PALETTE.iter().enumerate() {
        let expected = 45.0 * k as f64;
        let error = (hue(*colour) - expected + 540.0).rem_euclid(360.0) - 180.0;
        assert!(
            error.abs() < 1.0,
            "palette {k}: hue {} not {expected}",
            hue(*colour)
        );
    }
}

/// A buffer of the wrong size and an ID off the palette are refused.
#[test]
fn malformed_input_is_refused() {
    assert!(ImageView::new(4, 4, &[0; 47]).is_err());
    let image = [230u8; 48];
    let view = ImageView::new(4, 4, &image).expect("sized");
    let err = detector()
        .detect(
            &view,
            &[ExpectedMarker {
                id: 8,
                area_px: 10.0,
            }],
        )
        .unwrap_err();
    assert!(err.to_string().contains("no palette colour"), "{err}");
}
