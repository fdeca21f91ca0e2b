//! Every degenerate input gets its own typed error, with its conditioning figure.

use nalgebra::{Unit, Vector2, Vector3};
use rand::SeedableRng;

use rand_chacha::ChaCha8Rng;
use servo_vision::synthetic::{random_scene, SceneConfig};
use servo_vision::{
    decompose, estimate_homography, select_by_prior, HomographyTracker, Method, RobustOptions,
    TrackerConfig, View, VisionError,
};

fn square() -> Vec<Vector2<f64>> {
    vec![
        Vector2::new(100.0, 100.0),
        Vector2::new(300.0, 110.0),
        Vector2::new(290.0, 320.0),
        Vector2::new(90.0, 300.0),
    ]
}

fn shifted(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    points
        .iter()
        .map(|p| p * 1.1 + Vector2::new(7.0, -3.0))
        .collect()
}

#[test]
fn fewer_than_four_points() {
    let src = square()[..3].to_vec();
    for method in [
        Method::Exact4,
        Method::Dlt,
        Method::Refined,
        Method::Robust(RobustOptions::new(3.0, 1)),
    ] {
        assert_eq!(
            estimate_homography(&src, &shifted(&src), method),
            Err(VisionError::TooFewPoints {
                given: 3,
                required: 4
            })
        );
    }
}

#[test]
fn mismatched_counts() {
    let src = square();
    let dst = shifted(&src)[..3].to_vec();
    assert_eq!(
        estimate_homography(&src, &dst, Method::Refined),
        Err(VisionError::CountMismatch {
            desired: 4,
            current: 3
        })
    );
}

#[test]
fn three_collinear_among_four() {
    let mut src = square();
    src[2] = (src[0] + src[1]) * 0.5; // on the segment 0-1
    let dst = shifted(&square());
    match estimate_homography(&src, &dst, Method::Exact4) {
        Err(
            error @ VisionError::Collinear {
                view: View::Desired,
                indices: [0, 1, 2],
                ..
            },
        ) => {
            assert!(error.condition().unwrap() <= 1e-12);
        }
        other => panic!("expected Collinear, got {other:?}"),
    }
    // The same in the current image, found by the refined method too.
    let mut dst = shifted(&square());
    dst[3] = dst[1] * 0.25 + dst[2] * 0.75;
    assert!(matches!(
        estimate_homography(&square(), &dst, Method::Refined),
        Err(VisionError::Collinear {
            view: View::Current,
            indices: [1, 2, 3],
            ..
        })
    ));
}

#[test]
fn duplicate_points() {
    let mut src = square();
    src.push(src[1]);
    let mut dst = shifted(&square());
    dst.push(Vector2::new(200.0, 200.0));
    match estimate_homography(&src, &dst, Method::Dlt) {
        Err(
            error @ VisionError::DuplicatePoints {
                view: View::Desired,
                first: 1,
                second: 4,
                ..
            },
        ) => {
            assert_eq!(error.condition(), Some(0.0));
        }
        other => panic!("expected DuplicatePoints, got {other:?}"),
    }
}

#[test]
fn nan_and_infinite_coordinates() {
    let src = square();
    let mut dst = shifted(&src);
    dst[2].y = f64::NAN;
    assert_eq!(
        estimate_homography(&src, &dst, Method::Refined),
        Err(VisionError::NonFinite {
            view: View::Current,
            index: 2
        })
    );
    let mut src = square();
    src[0].x = f64::INFINITY;
    assert_eq!(
        estimate_homography(&src, &shifted(&square()), Method::Exact4),
        Err(VisionError::NonFinite {
            view: View::Desired,
            index: 0
        })
    );
    // Normalized points for the tracker: a non-positive third component is not an image point.
    let mut tracker = HomographyTracker::from_config(TrackerConfig::new(
        Unit::new_normalize(Vector3::z()),
        SceneConfig::default().intrinsics(),
    ))
    .unwrap();
    let desired: Vec<_> = square()
        .iter()
        .map(|p| Vector3::new(p.x / 800.0, p.y / 800.0, 1.0))
        .collect();
    let mut current = desired.clone();
    current[3].z = 0.0;
    assert_eq!(
        tracker.update(&desired, &current),
        Err(VisionError::NonFinite {
            view: View::Current,
            index: 3
        })
    );
}

#[test]
fn near_singular_system() {
    // Five points within 1e-13 (relative) of one line and one point off it: no four
    // points are in general position, so the DLT system is singular to round-off.
    let src: Vec<Vector2<f64>> = (0..5)
        .map(|k| {
            Vector2::new(
                50.0 + 100.0 * k as f64,
                60.0 + 50.0 * k as f64 + 1e-11 * (k * k) as f64,
            )
        })
        .chain([Vector2::new(200.0, 400.0)])
        .collect();
    let dst = shifted(&src);
    for method in [Method::Dlt, Method::Refined] {
        match estimate_homography(&src, &dst, method) {
            Err(error @ VisionError::IllConditioned { .. }) => {
                assert!(error.condition().unwrap() < servo_vision::homography::MIN_RCOND);
            }
            other => panic!("expected IllConditioned, got {other:?}"),
        }
    }
}

#[test]
fn exact_solve_takes_exactly_four_points() {
    let mut src = square();
    src.push(Vector2::new(200.0, 205.0));
    assert!(matches!(
        estimate_homography(&src, &shifted(&src), Method::Exact4),
        Err(VisionError::InvalidParameter { .. })
    ));
}

#[test]
fn robust_parameters_and_no_consensus() {
    let src = square();
    assert!(matches!(
        estimate_homography(
            &src,
            &shifted(&src),
            Method::Robust(RobustOptions::new(0.0, 1))
        ),
        Err(VisionError::InvalidParameter {
            name: "ransac threshold",
            ..
        })
    ));
    assert!(matches!(
        estimate_homography(
            &src,
            &shifted(&src),
            Method::Robust(RobustOptions::new(f64::NAN, 1))
        ),
        Err(VisionError::InvalidParameter {
            name: "ransac threshold",
            ..
        })
    ));
    // Five collinear points and one off the line: every 4-point sample has three on
    // the line, so RANSAC has no model to score and no consensus.
    let src: Vec<Vector2<f64>> = (0..5)
        .map(|k| Vector2::new(50.0 + 100.0 * k as f64, 60.0 + 50.0 * k as f64))
        .chain([Vector2::new(200.0, 400.0)])
        .collect();
    assert_eq!(
        estimate_homography(
            &src,
            &shifted(&src),
            Method::Robust(RobustOptions::new(3.0, 3))
        ),
        Err(VisionError::TooFewInliers {
            best: 0,
            required: 4
        })
    );
}

#[test]
fn tracker_parameters() {
    let config = TrackerConfig::new(
        Unit::new_normalize(Vector3::z()),
        SceneConfig::default().intrinsics(),
    );
    for bad in [
        Vector3::new(f64::NAN, 0.0, 1.0),
        Vector3::new(0.0, 0.0, 2.0),
    ] {
        assert!(matches!(
            HomographyTracker::from_config(TrackerConfig {
                normal_prior: Unit::new_unchecked(bad),
                ..config.clone()
            }),
            Err(VisionError::InvalidParameter {
                name: "normal prior",
                ..
            })
        ));
    }
    for cone in [0.0, -0.1, 4.0, f64::NAN] {
        assert!(matches!(
            HomographyTracker::from_config(TrackerConfig {
                normal_cone: cone,
                ..config.clone()
            }),
            Err(VisionError::InvalidParameter {
                name: "prior cone (rad)",
                ..
            })
        ));
    }
    for noise in [0.0, -1.0, f64::INFINITY] {
        assert!(matches!(
            HomographyTracker::from_config(TrackerConfig {
                noise_px: noise,
                ..config.clone()
            }),
            Err(VisionError::InvalidParameter {
                name: "noise (px)",
                ..
            })
        ));
    }
    assert!(matches!(
        HomographyTracker::from_config(TrackerConfig {
            outlier_gate: f64::NAN,
            ..config.clone()
        }),
        Err(VisionError::InvalidParameter {
            name: "outlier gate (sigmas)",
            ..
        })
    ));
    assert!(matches!(
        HomographyTracker::from_config(TrackerConfig {
            max_fit_iterations: 0,
            ..config
        }),
        Err(VisionError::InvalidParameter {
            name: "max fit iterations",
            ..
        })
    ));
}

#[test]
fn selection_outcomes_ambiguous_outside_the_cone_and_no_valid_solution() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let config = SceneConfig::with_points(4);
    // A scene with two valid solutions.
    let (scene, decomposition) = loop {
        let scene = random_scene(&mut rng, &config);
        let d = decompose(
            &scene.motion().homography(),
            &scene.desired_normalized(),
            &scene.current_normalized(),
        )
        .unwrap();
        if d.valid().len() == 2 {
            break (scene, d);
        }
    };
    assert!(matches!(
        select_by_prior(&decomposition, &scene.normal, 179f64.to_radians()),
        Err(VisionError::Ambiguous { .. })
    ));
    let away = Unit::new_normalize(-scene.normal.into_inner());
    assert!(matches!(
        select_by_prior(&decomposition, &away, 5f64.to_radians()),
        Err(VisionError::NoSolutionInCone { .. })
    ));
    // A desired point that the homography sends behind the current camera: no candidate is valid.
    let h = scene.motion().homography();
    let mut desired = scene.desired_normalized();
    let mut current = scene.current_normalized();
    let row = h.row(2).transpose();
    // m* = c - t * row for a large t makes (H m*)_3 < 0 while keeping m*_z = 1.
    let c = desired[0];
    let t = 2.0 * row.dot(&c) / (row.x * row.x + row.y * row.y);
    let behind = Vector3::new(c.x - t * row.x, c.y - t * row.y, 1.0);
    assert!((h * behind).z < 0.0);
    desired.push(behind);
    current.push(current[0] * 0.5 + current[1] * 0.5);
    let d = decompose(&h, &desired, &current).unwrap();
    assert!(d.valid().is_empty());
    assert_eq!(
        select_by_prior(&d, &scene.normal, 0.5),
        Err(VisionError::NoValidSolution { candidates: 4 })
    );
}
