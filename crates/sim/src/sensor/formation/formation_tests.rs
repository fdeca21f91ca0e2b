//! Image formation: defocus blurs by the thin lens's disc at each pixel's
//! depth and leaves the focus depth sharp, vignetting reaches its corner value, an
//! exposure is the integral of the scene over its motion (checked against a
//! much finer integration) and a still one is the instant's render.

use nalgebra::{Isometry3, Vector2, Vector3};
use servo_scenario::Defocus;
use servo_vision::blur::blur_by_discs;
use servo_vision::detect::{Detector, DetectorConfig, ExpectedMarker, MarkerStatus};
use servo_vision::{CameraModel, Intrinsics, RgbImage};

use super::*;

const FX: f64 = 800.0;

fn camera() -> CameraModel {
    CameraModel::pinhole(Intrinsics::new(FX, FX, 319.5, 239.5, 0.0).unwrap())
}

/// A plate at the world origin (marker face up) with one marker of 1 cm
/// radius at its centre; the camera 0.5 m above it looking down.
fn renderer() -> CameraRenderer {
    CameraRenderer::new(
        camera(),
        640,
        480,
        Isometry3::identity(),
        0.3,
        &[Vector2::zeros()],
        0.01,
    )
    .unwrap()
}

fn looking_down_from(x: f64) -> Isometry3<f64> {
    Isometry3::new(
        Vector3::new(x, 0.0, 0.5),
        Vector3::new(std::f64::consts::PI, 0.0, 0.0),
    )
}

fn imager(exposure_s: f64) -> Imager {
    Imager {
        renderer: renderer(),
        links: LinkShapes::none(),
        exposure_s,
        defocus: None,
        vignetting: Vec::new(),
        effects: Vec::new(),
    }
}

fn instant(time_s: f64, camera_pose: Isometry3<f64>) -> ExposedInstant {
    ExposedInstant {
        time_s,
        camera_pose,
        link_poses: Vec::new(),
    }
}

#[test]
fn defocus_blurs_by_the_thin_lens_disc_of_each_pixel_s_depth() {
    let renderer = renderer();
    let image = renderer.render(&looking_down_from(0.0), &LinkShapes::none().at(&[]));
    let lens = Defocus {
        aperture_m: 0.004,
        focus_distance_m: 0.5,
    };
    let n = image.width * image.height;
    assert_eq!(
        defocused(&image, &vec![0.5; n], &lens, FX),
        image,
        "in focus"
    );
    // Diameters 800 * 0.004 * |1/z - 2|: 6.4 px at 0.25 m and at infinity,
    // 19.2 px at 0.125 m; each as `blur_by_discs` draws that diameter.
    for (z, diameter) in [(0.25_f32, 6.4_f32), (f32::INFINITY, 6.4), (0.125, 19.2)] {
        assert_eq!(
            defocused(&image, &vec![z; n], &lens, FX),
            blur_by_discs(&image, &vec![diameter; n]),
            "depth {z}"
        );
    }
    assert_eq!(
        defocused(&image, &vec![0.001; n], &lens, FX),
        blur_by_discs(&image, &vec![MAX_BLUR_PX as f32; n]),
        "capped"
    );
}

#[test]
fn vignetting_falls_to_the_corner_value_with_the_squared_radius() {
    let renderer = renderer();
    let gains = vignetting_gains(&renderer, 0.6);
    let at = |i: usize, j: usize| f64::from(gains[j * 640 + i]) / 65536.0;
    // The principal point (319.5, 239.5) lies between pixel centres: the
    // four around it are 0.5 px off in each axis.
    let farthest = 319.5_f64.powi(2) + 239.5_f64.powi(2);
    assert!((at(319, 239) - (1.0 - 0.4 * 0.5 / farthest)).abs() < 1.0 / 65536.0);
    for (i, j) in [(0, 0), (639, 0), (0, 479), (639, 479)] {
        assert!(
            (at(i, j) - 0.6).abs() < 1.0 / 65536.0,
            "corner ({i}, {j}): {}",
            at(i, j)
        );
    }
    assert!((at(0, 239) - (1.0 - 0.4 * 319.5_f64.powi(2) / farthest)).abs() < 1.0 / 65536.0);
    assert!(vignetting_gains(&renderer, 1.0).is_empty());
    // Applied to the image: the plate's 225 and the background's 40, scaled.
    let mut vignetted = imager(0.0);
    vignetted.vignetting = gains.clone();
    let image = vignetted.still(&looking_down_from(0.0), &[]);
    let value = |i: usize, j: usize| f64::from(image.data[3 * (j * 640 + i)]);
    assert_eq!(value(0, 0), (40.0 * 0.6_f64).round());
    // Along a row of bare plate the products take every fraction: each rounded.
    for i in 100..540 {
        assert_eq!(
            value(i, 100),
            (225.0 * at(i, 100)).round(),
            "pixel ({i}, 100)"
        );
    }
}

#[test]
fn states_are_interpolated_between_physics_steps_and_clamped_to_the_exposure() {
    let during = [
        instant(0.0, looking_down_from(0.0)),
        instant(0.002, looking_down_from(0.01)),
    ];
    let end = instant(0.004, looking_down_from(0.03));
    let x = |t: f64| interpolated(&during, &end, t).camera_pose.translation.x;
    assert!((x(0.001) - 0.005).abs() < 1e-15);
    assert!((x(0.003) - 0.02).abs() < 1e-15);
    assert_eq!(x(-1.0), 0.0);
    assert_eq!(x(1.0), 0.03);
}

/// The mean of `n` renders at the exposure's slices' midpoints: the
/// integral the imager approximates, by brute force.
fn integrated(
    imager: &Imager,
    during: &[ExposedInstant],
    end: &ExposedInstant,
    n: usize,
) -> Vec<f64> {
    let mut sum = vec![0.0; 3 * 640 * 480];
    for k in 0..n {
        let t = end.time_s - imager.exposure_s * (1.0 - (k as f64 + 0.5) / n as f64);
        for (s, c) in sum
            .iter_mut()
            .zip(imager.render(&interpolated(during, end, t)).data)
        {
            *s += f64::from(c) / n as f64;
        }
    }
    sum
}

fn marker_centroid(image: &RgbImage) -> Vector2<f64> {
    let detector = Detector::new(DetectorConfig::default()).unwrap();
    let reports = detector
        .detect(
            &image.view(),
            &[ExpectedMarker {
                id: 0,
                area_px: std::f64::consts::PI * 16.0 * 16.0,
            }],
        )
        .unwrap();
    match &reports[0].status {
        MarkerStatus::Detected(d) => d.centroid_px,
        other => panic!("marker not detected: {other:?}"),
    }
}

#[test]
fn an_exposure_integrates_the_motion_and_a_still_one_is_the_instant() {
    let mut imager = imager(0.008);
    // Still: the same pose throughout renders once, as the instant.
    let still = [instant(0.0, looking_down_from(0.0))];
    let at_rest = instant(0.008, looking_down_from(0.0));
    assert_eq!(imager.formed(&at_rest, &still), imager.render(&at_rest));
    // 6 mm along x over the exposure, 0.5 m away: 9.6 px of motion in 2 ms
    // physics steps.
    let path: Vec<ExposedInstant> = (0..4)
        .map(|k| instant(0.002 * k as f64, looking_down_from(0.0015 * k as f64)))
        .collect();
    let end = instant(0.008, looking_down_from(0.006));
    let blurred = imager.formed(&end, &path);
    let fine = integrated(&imager, &path, &end, 256);
    let worst = blurred
        .data
        .iter()
        .zip(&fine)
        .map(|(&a, b)| (f64::from(a) - b).abs())
        .fold(0.0, f64::max);
    // 16 sub-frames 0.6 px apart against 256: each rendered edge is a ramp
    // about a pixel wide, so the sum of 16 shifted ramps follows the
    // integral to a few DN (the plate's 225 against the marker's colour).
    assert!(
        worst <= 4.0,
        "largest difference from the fine integral: {worst} DN"
    );
    // The blurred marker's centroid is the mean pose's: 4.8 px from the end.
    let centre = marker_centroid(&blurred);
    let mid = marker_centroid(&imager.render(&instant(0.004, looking_down_from(0.003))));
    assert!((centre - mid).norm() < 0.05, "{centre} against {mid}");
}
