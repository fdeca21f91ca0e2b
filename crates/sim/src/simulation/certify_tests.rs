//! The gain check with the servos, where the robot is loaded: certified gains
//! at the velocity interface are chosen with the servos and soft-started;
//! given gains are judged, not changed; the other interfaces keep the
//! camera-only check.

use servo_control::{fastest_certified_gains, EndEffectorTwist, ServoClaim, ServoResponse};
use servo_scenario::Law;

use super::{Command, Simulation, StopFlag};
use crate::test_support::load;

fn robust(sim: &Simulation) -> &servo_control::Robust25D {
    match &sim.config().controller.law {
        Law::Robust(law) => law,
        other => panic!("not the robust law: {other:?}"),
    }
}

#[test]
fn certified_gains_at_the_velocity_interface_are_chosen_with_the_servos() {
    let sim = load("default", &["controller.gains=\"certified\""]);
    let law = robust(&sim);
    let sampled = law.config().sampled.unwrap();
    let servos = sampled
        .servos
        .expect("the velocity interface models its servos");
    assert!(servos.soft_start);
    assert_eq!(servos, sim.servo_actuator(true).unwrap());
    let expected = fastest_certified_gains(&law.config().bounds, &sampled).unwrap();
    assert_eq!(law.config().gains, expected.gains);
    // The scenario layer's choice, without the servos, is another (faster) one.
    let camera_only =
        servo_scenario::load("default", &["controller.gains=\"certified\"".into()]).unwrap();
    let Law::Robust(camera_only) = &camera_only.config.controller.law else {
        unreachable!()
    };
    assert!(camera_only.config().gains.k_w > 2.0 * law.config().gains.k_w);
    let ServoClaim::Heuristic {
        soft_start_frames, ..
    } = law.certificate().coverage.servos
    else {
        panic!("{}", law.certificate().coverage)
    };
    assert!(soft_start_frames > 1);
    assert_eq!(sim.soft_start().frames, soft_start_frames);
    // The camera-only law's warnings gave way to this one's.
    for warning in &camera_only.certificate().warnings {
        assert!(
            !sim.config().warnings.iter().any(|w| w.contains(warning)),
            "stale: {warning}"
        );
    }
}

#[test]
fn given_gains_are_judged_by_the_servos_and_kept() {
    let sim = load("default", &[]);
    let law = robust(&sim);
    let scenario = servo_scenario::load("default", &[]).unwrap();
    let Law::Robust(given) = &scenario.config.controller.law else {
        unreachable!()
    };
    assert_eq!(law.config().gains, given.config().gains);
    assert!(!law.config().sampled.unwrap().servos.unwrap().soft_start);
    assert!(
        matches!(
            law.certificate().coverage.servos,
            ServoClaim::NotCovered { .. }
        ),
        "{}",
        law.certificate().coverage
    );
    assert_eq!(sim.soft_start().frames, 1);
}

#[test]
fn the_torque_and_kinematic_interfaces_have_no_servos_in_the_check() {
    for (scenario, overrides) in [
        (
            "torque-backstepping",
            vec!["controller.gains=\"certified\""],
        ),
        (
            "default",
            vec!["mode=\"kinematic\"", "controller.gains=\"certified\""],
        ),
    ] {
        let sim = load(scenario, &overrides);
        let law = robust(&sim);
        assert_eq!(law.config().sampled.unwrap().servos, None, "{scenario}");
        assert_eq!(
            law.certificate().coverage.servos,
            ServoClaim::NotModelled,
            "{scenario}"
        );
        assert_eq!(sim.soft_start().frames, 1);
    }
}

#[test]
fn the_servo_model_reads_what_the_user_states() {
    let sim = load("default", &[]);
    let actuator = sim.servo_actuator(false).unwrap();
    // The shoulder's 5 rad/s^2 over pi rad/s.
    assert_eq!(actuator.rate_bound_per_s, 5.0 / std::f64::consts::PI);
    let model = sim.believed_dynamics().unwrap();
    let (desired, initial) = sim.configurations();
    let (m_desired, m_initial) = (
        model.mass_matrix(desired).unwrap(),
        model.mass_matrix(initial).unwrap(),
    );
    let servo = &sim.config().servo;
    let slowest = (0..6)
        .map(|i| ServoResponse {
            inertia: m_desired[(i, i)].max(m_initial[(i, i)]),
            stiffness: servo.stiffness_nm_per_rad[i],
            damping: servo.damping_nms_per_rad[i],
        })
        .max_by(|a, b| a.lag_s().total_cmp(&b.lag_s()))
        .unwrap();
    assert_eq!(actuator.response, slowest);
    // Believed masses and inertias twice the URDF's double the inertia it reads.
    let heavy = load(
        "default",
        &[
            "dynamics.believed.mass_scale=2.0",
            "dynamics.believed.inertia_scale=2.0",
        ],
    );
    let heavier = heavy.servo_actuator(false).unwrap();
    assert!((heavier.response.inertia / slowest.inertia - 2.0).abs() < 1e-12);
}

#[test]
fn the_soft_start_ramps_the_first_twists_in() {
    let sim = load("default", &["controller.gains=\"certified\""]);
    let frames = sim.soft_start().frames;
    let mut stepper = sim
        .stepper("constant", Vec::new(), &StopFlag::new())
        .unwrap();
    // A constant twist from outside: the plant's twist in force rises by
    // 1/frames a frame to it, then stays.
    let twist = EndEffectorTwist {
        linear: nalgebra::Vector3::new(0.0, 0.0, 1e-3),
        angular: nalgebra::Vector3::zeros(),
    };
    let mut commanded = 0;
    while commanded < frames + 3 {
        let perceived = stepper.perceive().unwrap();
        let command = match perceived.measurement {
            Some(_) => Command::Twist(twist),
            None => Command::Hold,
        };
        let measured = matches!(command, Command::Twist(_));
        let tick = stepper.act(command).unwrap();
        if measured {
            commanded += 1;
            let expected = (commanded as f64 / frames as f64).min(1.0) * 1e-3;
            assert!(
                (tick.snapshot.twist.linear.z - expected).abs() < 1e-15,
                "frame {commanded} of {frames}: {}",
                tick.snapshot.twist.linear.z
            );
        }
        assert!(!tick.verdict.is_stopped());
    }
}
