//! The recorder as an observer of real (short) simulations, read back with
//! Rerun's decoder: decimation, the always-logged final tick, the robot tree
//! in dynamic mode and its absence in the ideal kinematic mode, and the
//! Lyapunov label that says what V(t) proves in each mode.

use std::path::PathBuf;

use servo_record::paths;
use servo_record::readback::RecordingContents;
use servo_record::{Destination, RecordOptions, Recorder};
use servo_sim::{RunSummary, Simulation, StopFlag};

fn scratch(name: &str) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_file(&path);
    path
}

fn record(
    name: &str,
    overrides: &[&str],
    options: RecordOptions,
) -> (RunSummary, RecordingContents) {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let simulation = Simulation::load("default", &overrides).expect("scenario loads");
    let path = scratch(name);
    let mut recorder = Recorder::new(&Destination::File(path.clone()), name, options).unwrap();
    let summary = simulation
        .run_default(&mut [&mut recorder], &StopFlag::new())
        .expect("the run completes");
    recorder.finish().expect("the recording closes cleanly");
    let contents = RecordingContents::read(&path).expect("the recording decodes");
    (summary, contents)
}

fn lyapunov_names(contents: &RecordingContents) -> Vec<String> {
    contents
        .component_samples::<rerun::components::Name>(
            paths::LYAPUNOV_V,
            rerun::SeriesLines::descriptor_names().component,
            paths::TIMELINE_TICK,
        )
        .into_iter()
        .flat_map(|s| s.values)
        .map(|name| name.as_str().to_owned())
        .collect()
}

/// Every 4th tick plus the first and the final one (a 2 s budget ends in a
/// timeout at a tick that need not be a multiple of 4), and the last logged
/// true error is the summary's final error, bit for bit.
#[test]
fn decimation_keeps_every_nth_tick_and_always_the_final_one() {
    let (summary, contents) = record(
        "decimated.rrd",
        &["duration_s=2.0"],
        RecordOptions { every_n_ticks: 4 },
    );
    let ticks: Vec<i64> = contents
        .scalars(paths::ERROR_TRANSLATION, paths::TIMELINE_TICK)
        .iter()
        .map(|s| s.time)
        .collect();
    let last = *ticks.last().unwrap();
    let mut expected: Vec<i64> = (0..=last).filter(|t| t % 4 == 0).collect();
    if last % 4 != 0 {
        expected.push(last);
    }
    assert_eq!(ticks, expected);
    let errors = contents.scalars(paths::ERROR_TRANSLATION, paths::TIMELINE_TICK);
    assert_eq!(
        errors.last().unwrap().values,
        vec![summary.final_error.translation_m]
    );
    let events = contents.text_log(paths::EVENTS, paths::TIMELINE_TICK);
    assert!(
        events
            .iter()
            .any(|(t, e)| *t == last && e.starts_with("timeout")),
        "{events:?}"
    );
    assert!(lyapunov_names(&contents)
        .iter()
        .any(|n| n.contains("indicator only (dynamic mode")));
    // The link tree is drawn.
    let archetypes = contents.archetypes();
    assert!(archetypes
        .keys()
        .any(|k| k.starts_with("/world/robot/base_link/shoulder_link")));
}

/// The ideal kinematic mode simulates no arm: no robot entities, and V(t) is
/// labelled as the theorem check.
#[test]
fn kinematic_mode_draws_no_robot_and_labels_v_as_a_theorem_check() {
    let (_summary, contents) = record(
        "kinematic.rrd",
        &["duration_s=1.0", "mode=\"kinematic\""],
        RecordOptions::default(),
    );
    let entities = contents.entity_paths();
    assert!(
        !entities.iter().any(|e| e.starts_with("/world/robot")),
        "{entities:?}"
    );
    assert!(entities.contains("/world/camera"));
    assert!(lyapunov_names(&contents)
        .iter()
        .any(|n| n.contains("theorem check (ideal kinematic mode)")));
}

#[test]
fn zero_decimation_is_refused() {
    let err = Recorder::new(
        &Destination::File(scratch("never.rrd")),
        "x",
        RecordOptions { every_n_ticks: 0 },
    )
    .err()
    .expect("refused");
    assert!(err.to_string().contains("every_n_ticks"), "{err}");
}
