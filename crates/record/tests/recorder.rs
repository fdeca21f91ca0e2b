//! The recorder as an observer of real (short) simulations, read back with
//! Rerun's decoder: decimation, the always-logged final tick, the robot tree
//! in dynamic mode and its absence in the ideal kinematic mode, and the
//! Lyapunov label that says what V(t) proves in each mode; the robot's
//! transforms and limit margins drawn as the simulator computed them.

use std::path::PathBuf;

use servo_record::paths;
use servo_record::readback::RecordingContents;
use servo_record::{Destination, LinkTree, RecordOptions, Recorder};
use servo_sim::observe::{History, Snapshot};
use servo_sim::{RunSummary, Simulation, StopFlag};

fn scratch(name: &str) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_file(&path);
    path
}

/// A recorded run of the default scenario: its summary, the recording read
/// back and every snapshot the recorder was handed.
struct Recorded {
    simulation: Simulation,
    summary: RunSummary,
    contents: RecordingContents,
    snapshots: Vec<Snapshot>,
}

fn record(name: &str, overrides: &[&str], options: RecordOptions) -> Recorded {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let simulation = Simulation::load("default", &overrides).expect("scenario loads");
    let path = scratch(name);
    let mut recorder = Recorder::new(&Destination::File(path.clone()), name, options).unwrap();
    let mut history = History::default();
    let summary = simulation
        .run_default(&mut [&mut recorder, &mut history], &StopFlag::new())
        .expect("the run completes");
    recorder.finish().expect("the recording closes cleanly");
    let contents = RecordingContents::read(&path).expect("the recording decodes");
    Recorded {
        simulation,
        summary,
        contents,
        snapshots: history.snapshots,
    }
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
    let Recorded {
        summary, contents, ..
    } = record(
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
    let Recorded { contents, .. } = record(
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

/// The robot moves as the simulator computed it: at every tick each movable
/// joint's recorded transform is the snapshot's (to the f32 it is stored in),
/// and each limit margin drawn is the snapshot's, bit for bit; their least is
/// no smaller than the summary's `min_limit_margin_rad`, the least over every
/// physics step.
#[test]
fn the_robot_and_its_limit_margins_are_drawn_from_the_snapshots() {
    let Recorded {
        simulation,
        summary,
        contents,
        snapshots,
    } = record("truth.rrd", &["duration_s=0.5"], RecordOptions::default());
    let robot = simulation.robot();
    let tree = LinkTree::new(robot);
    let tick = paths::TIMELINE_TICK;
    let mut movable = 0;
    for (j, joint) in robot.joints.iter().enumerate() {
        if joint.joint_type == servo_robot::JointType::Fixed {
            continue;
        }
        movable += 1;
        let entity = tree.paths[joint.child].to_string();
        let translations = contents.component_samples::<rerun::components::Translation3D>(
            &entity,
            rerun::Transform3D::descriptor_translation().component,
            tick,
        );
        let rotations = contents.component_samples::<rerun::components::RotationQuat>(
            &entity,
            rerun::Transform3D::descriptor_quaternion().component,
            tick,
        );
        assert_eq!(translations.len(), snapshots.len(), "{entity}");
        assert_eq!(rotations.len(), snapshots.len(), "{entity}");
        for ((t, q), s) in translations.iter().zip(&rotations).zip(&snapshots) {
            assert_eq!(t.time, s.tick as i64, "{entity}");
            let want = &s.joint_transforms[j];
            let v = want.translation.vector;
            assert_eq!(t.values[0].0 .0, [v.x as f32, v.y as f32, v.z as f32]);
            let r = want.rotation.coords;
            assert_eq!(
                q.values[0].0 .0,
                [r.x as f32, r.y as f32, r.z as f32, r.w as f32],
                "{entity} at tick {}",
                s.tick
            );
        }
    }
    assert!(movable >= 6, "the shipped arm's joints are drawn");

    let mut least = f64::INFINITY;
    let chain_joints = &simulation.chain().joints;
    for (k, &j) in chain_joints.iter().enumerate() {
        let series = paths::joint_series(paths::JOINTS_LIMIT_MARGIN, &robot.joints[j].name);
        let drawn = contents.scalars(&series, tick);
        assert_eq!(drawn.len(), snapshots.len(), "{series}");
        for (sample, s) in drawn.iter().zip(&snapshots) {
            assert_eq!(sample.time, s.tick as i64);
            assert_eq!(sample.values, [s.limit_margins[k]], "{series}");
            least = least.min(s.limit_margins[k]);
        }
    }
    assert!(
        summary.min_limit_margin_rad.unwrap() <= least,
        "{:?} > {least}",
        summary.min_limit_margin_rad
    );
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

/// At the torque interface each joint's torque over its effort is drawn from
/// the snapshots, bit for bit; none exceeds the summary's `max_torque_ratio`,
/// the largest over every physics step. The velocity interface draws none.
#[test]
fn the_torque_interface_draws_each_joints_torque_over_its_effort() {
    let Recorded {
        simulation,
        summary,
        contents,
        snapshots,
    } = record(
        "torque.rrd",
        &["duration_s=0.5", "mode=\"torque\""],
        RecordOptions::default(),
    );
    let robot = simulation.robot();
    let tick = paths::TIMELINE_TICK;
    let mut largest = 0.0f64;
    for (k, &j) in simulation.chain().joints.iter().enumerate() {
        let series = paths::joint_series(paths::JOINTS_TORQUE_RATIO, &robot.joints[j].name);
        let drawn = contents.scalars(&series, tick);
        assert_eq!(drawn.len(), snapshots.len(), "{series}");
        for (sample, s) in drawn.iter().zip(&snapshots) {
            assert_eq!(sample.values, [s.torque_ratios[k]], "{series}");
            largest = largest.max(s.torque_ratios[k].abs());
        }
    }
    let peak = summary
        .max_torque_ratio
        .expect("the torque interface's peak");
    assert!(largest > 0.0 && largest <= peak, "{largest} against {peak}");

    let velocity = record(
        "velocity.rrd",
        &["duration_s=0.5"],
        RecordOptions::default(),
    );
    assert!(velocity.summary.max_torque_ratio.is_none());
    assert!(!velocity
        .contents
        .entity_paths()
        .iter()
        .any(|p| p.contains(paths::JOINTS_TORQUE_RATIO)));
}
