//! Pixels in the loop, as a user runs them: the `rendered`,
//! `rendered-realistic`, `apriltag` (recorded, its camera view holding the
//! frames) and `calibration-error` scenarios reach the outcomes the README prints,
//! `servo render` writes a PNG of the camera view, a rendered recording stays
//! small, and a rendered plate with more markers than colours is refused.

use std::thread;

use serde_json::Value;
use servo_record::paths;
use servo_record::readback::RecordingContents;

use crate::servo;

fn summary(args: &[&str]) -> (Option<i32>, Value) {
    let output = servo(args);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let value = serde_json::from_str(&stdout).unwrap_or_else(|e| {
        panic!(
            "{args:?}: stdout is not one JSON object ({e}): {stdout}\nstderr: {}",
            String::from_utf8_lossy(&output.stderr)
        )
    });
    (output.status.code(), value)
}

fn number(v: &Value, path: &[&str]) -> f64 {
    path.iter()
        .fold(v, |x, p| &x[*p])
        .as_f64()
        .unwrap_or_else(|| panic!("{path:?} is not a number in {v}"))
}

#[test]
fn rendered_realistic_apriltag_and_calibration_error_converge_as_the_readme_states() {
    let rendered = thread::spawn(|| summary(&["run", "rendered", "--json"]));
    let realistic = thread::spawn(|| summary(&["run", "rendered-realistic", "--json"]));
    let calibration = thread::spawn(|| summary(&["run", "calibration-error", "--json"]));
    // The AprilTag run is recorded: its camera view must hold the frames.
    let rrd = std::env::temp_dir().join(format!("servo-e2e-apriltag-{}.rrd", std::process::id()));
    let recorded = rrd.clone();
    let apriltag = thread::spawn(move || {
        summary(&[
            "run",
            "apriltag",
            "--json",
            "--rrd",
            recorded.to_str().unwrap(),
        ])
    });
    for (name, (exit, s), time_s) in [
        ("rendered", rendered.join().unwrap(), 25.50),
        ("rendered-realistic", realistic.join().unwrap(), 25.47),
        ("calibration-error", calibration.join().unwrap(), 39.68),
        ("apriltag", apriltag.join().unwrap(), 26.62),
    ] {
        assert_eq!(s["stop_reason"], "converged", "{name}: {s:#}");
        assert_eq!(exit, Some(0), "{name}");
        assert_eq!(
            s["true_check"]["converged"], true,
            "{name}: the truth agrees"
        );
        // The bound: at most 1 mm and 0.1 deg, at the stop and over the last second.
        for key in ["final_error", "final_error_window"] {
            let t = number(&s, &[key, "translation_m"]);
            let r = number(&s, &[key, "rotation_deg"]);
            assert!(t <= 1e-3 && r <= 0.1, "{name}: {key} {t} m, {r} deg");
        }
        let converged = number(&s, &["time_to_converge_s"]);
        assert!(
            (converged - time_s).abs() <= 0.1 * time_s,
            "{name}: converged at {converged} s, the README prints {time_s} s (10% allowed)"
        );
    }
    let contents = RecordingContents::read(&rrd).expect("the AprilTag recording decodes");
    let frames = contents
        .encoded_image_media_types(&format!("/{}", paths::CAMERA_IMAGE), paths::TIMELINE_TICK);
    assert!(frames.len() >= 100, "{} camera images", frames.len());
    let _ = std::fs::remove_file(&rrd);
}

#[test]
fn servo_render_writes_a_png_of_the_camera_view() {
    let dir = std::env::temp_dir().join(format!("servo-e2e-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("view.png");
    let output = servo(&[
        "render",
        "rendered",
        "--at",
        "initial",
        "--png",
        png.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let bytes = std::fs::read(&png).expect("the PNG is written");
    // The PNG signature, then the IHDR chunk: width and height big-endian at 16 and 20.
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 640);
    assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 480);
    let bad = servo(&[
        "render",
        "rendered",
        "--at",
        "soon",
        "--png",
        png.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--at soon"));
    // The camera's still image carries the lens and the sensor; --ideal is
    // the renderer's alone, and --markers-json the truth beside it.
    let (sensor, ideal, truth) = (
        dir.join("sensor.png"),
        dir.join("ideal.png"),
        dir.join("truth.json"),
    );
    for (png, extra) in [(&sensor, None), (&ideal, Some("--ideal"))] {
        let mut args = vec![
            "render",
            "rendered-realistic",
            "--png",
            png.to_str().unwrap(),
        ];
        args.extend(extra);
        args.extend(["--markers-json", truth.to_str().unwrap()]);
        let output = servo(&args);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    assert_ne!(
        std::fs::read(&sensor).unwrap(),
        std::fs::read(&ideal).unwrap()
    );
    let markers: Value = serde_json::from_str(&std::fs::read_to_string(&truth).unwrap()).unwrap();
    assert_eq!(markers["ideal"], true);
    let markers = markers["markers"].as_array().expect("a list of markers");
    assert_eq!(markers.len(), 8);
    for m in markers {
        let centroid = m["centroid_px"]
            .as_array()
            .expect("every marker projects at the desired pose");
        let (x, y) = (centroid[0].as_f64().unwrap(), centroid[1].as_f64().unwrap());
        assert!(
            (0.0..640.0).contains(&x) && (0.0..480.0).contains(&y),
            "{m}"
        );
        assert!(m["area_px"].as_f64().unwrap() > 100.0, "{m}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_rendered_recording_holds_the_jpeg_frames_and_stays_under_30_mb() {
    let dir = std::env::temp_dir().join(format!("servo-e2e-render-rrd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rrd = dir.join("rendered.rrd");
    let output = servo(&["run", "rendered", "--rrd", rrd.to_str().unwrap()]);
    assert_eq!(
        output.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let size = std::fs::metadata(&rrd).unwrap().len();
    assert!(size < 30 * 1024 * 1024, "{size} bytes");
    let contents = RecordingContents::read(&rrd).expect("the recording decodes");
    let frames = contents
        .encoded_image_media_types(&format!("/{}", paths::CAMERA_IMAGE), paths::TIMELINE_TICK);
    // One image every 5th of the run's ~900 ticks, each a JPEG.
    assert!(
        frames.len() >= 150,
        "{} images in the recording",
        frames.len()
    );
    assert!(
        frames.iter().all(|(_, media)| media == "image/jpeg"),
        "{frames:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_rendered_plate_with_more_markers_than_colours_is_refused() {
    let output = servo(&[
        "scenario",
        "check",
        "rendered",
        "--set",
        "target.features_m=[[-0.08,-0.07],[0.07,-0.08],[0.085,0.06],[-0.06,0.08],[0.0,-0.03],[0.03,0.025],[-0.035,0.01],[0.05,-0.045],[-0.05,0.05]]",
    ]);
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("target.features_m") && stderr.contains("at most 8"),
        "{stderr}"
    );
    let noisy = servo(&[
        "scenario",
        "check",
        "rendered",
        "--set",
        "camera.noise_px=0.3",
    ]);
    assert_eq!(noisy.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&noisy.stderr).contains("camera.intensity_noise"));
}
