//! Resolving a validated configuration against its robot: the robot file, the
//! chain, the servo arrays' lengths, and the desired and initial joint values
//! (a camera placement is solved by pose IK with the true mount: placing the
//! arm is the simulator's business, not the controller's).

use nalgebra::Isometry3;
use servo_kinematics::{PoseIk, PoseIkConfig};
use servo_robot::{LoadOptions, MeshLoading, Robot, RobotChain};
use servo_scenario::{Config, LoadedScenario, Placement};

use super::error::SimError;
use super::resolved::Simulation;
use crate::plant::servo::{JointServos, ServoParams};
use crate::plant::world::{ArmWorld, PhysicsSettings, PlateGeometry};

impl Simulation {
    /// Resolves a loaded scenario: robot file, chain, servo arrays, placements,
    /// and the robust law's gain check with the servos (`certify.rs`).
    pub fn new(loaded: LoadedScenario) -> Result<Simulation, SimError> {
        let config = &loaded.config;
        let mut options = LoadOptions::from_env().with_meshes(MeshLoading::Required);
        for path in &config.robot.package_paths {
            options = options.with_package_path(path.clone());
        }
        options.xacro_args = config.robot.xacro_args.clone();
        let robot = Robot::from_file(&config.robot.file, &options)?;
        let chain = robot.chain(Some(&config.robot.base_link), Some(&config.robot.tip_link))?;
        let (Some(base), Some(tip)) = (robot.link_index(&chain.base), robot.link_index(&chain.tip))
        else {
            return Err(SimError::Placement {
                key: "robot".into(),
                message: format!(
                    "the chain {} -> {} names a link the robot does not have",
                    chain.base, chain.tip
                ),
            });
        };
        check_servo_arrays(config, &chain)?;
        let desired_q = resolve_placement(config, &chain, "desired", &config.desired, None)?;
        let initial_q =
            resolve_placement(config, &chain, "initial", &config.initial, Some(&desired_q))?;
        let mut simulation = Simulation {
            loaded: std::sync::Arc::new(loaded),
            robot: std::sync::Arc::new(robot),
            chain,
            base,
            tip,
            desired_q,
            initial_q,
        };
        simulation.check_gains_with_servos()?;
        Ok(simulation)
    }

    /// The scenario's arm world (its robot, target plate and physics) at the
    /// desired configuration, and its servos holding there: what a run starts
    /// from, and what the benchmarks step.
    pub fn arm_at_desired(&self) -> Result<(ArmWorld, JointServos), SimError> {
        let config = self.config();
        let world = ArmWorld::build(
            &self.robot,
            self.base,
            self.tip,
            &self.chain.joints,
            &self.desired_q,
            &PlateGeometry::of_target(&config.target),
            PhysicsSettings::from_config(&config.physics),
            config.payload.as_ref(),
        )?;
        let params = ServoParams::from_config(&config.servo, self.chain.chain.joints());
        Ok((world, JointServos::new(params, &self.desired_q)))
    }

    /// The dynamics model the user believes (`[dynamics.believed]`): the
    /// chain's bodies from the URDF's inertials, scaled, carrying the believed
    /// payload, under the scenario's gravity. Never the simulated truth: the
    /// true `[payload]` reaches it only as the believed one's default.
    pub fn believed_dynamics(&self) -> Result<servo_dynamics::ChainDynamics, SimError> {
        let believed = self.config().believed_dynamics;
        let model = self
            .urdf_dynamics()?
            .scaled(believed.mass_scale, believed.inertia_scale)
            .expect("validation checks the scales");
        Ok(with_payload(model, believed.payload))
    }

    /// The simulated arm's own dynamics: the URDF's inertials and the
    /// scenario's `[payload]`. For evaluation (the backstepping envelope's
    /// tracking energy); no law receives it.
    pub(crate) fn true_dynamics(&self) -> Result<servo_dynamics::ChainDynamics, SimError> {
        Ok(with_payload(self.urdf_dynamics()?, self.config().payload))
    }

    /// The URDF's inertials on the chain under the scenario's gravity.
    fn urdf_dynamics(&self) -> Result<servo_dynamics::ChainDynamics, SimError> {
        let gravity = nalgebra::Vector3::new(0.0, 0.0, -self.config().physics.gravity_m_s2);
        Ok(self.chain.dynamics(&self.robot, gravity)?)
    }

    /// The scenario's resolved-rate IK layer on the chain, with its IK
    /// settings and camera period: what the arm plant runs, and what the
    /// benchmarks time.
    pub fn resolved_rate(&self) -> Result<servo_kinematics::ResolvedRate, SimError> {
        let config = self.config();
        servo_kinematics::ResolvedRate::new(
            self.chain.chain.clone(),
            config.ik,
            config.camera_period_s(),
        )
        .map_err(|e| SimError::Placement {
            key: "ik".into(),
            message: e.to_string(),
        })
    }
}

fn check_servo_arrays(config: &Config, chain: &RobotChain) -> Result<(), SimError> {
    let dof = chain.chain.dof();
    let s = &config.servo;
    for (key, values) in [
        ("servo.stiffness_nm_per_rad", &s.stiffness_nm_per_rad),
        ("servo.damping_nms_per_rad", &s.damping_nms_per_rad),
        ("servo.max_acceleration_rad_s2", &s.max_acceleration_rad_s2),
    ] {
        if values.len() != dof {
            return Err(SimError::Placement {
                key: key.into(),
                message: format!(
                    "{} values given; the chain {} -> {} has {dof} joints",
                    values.len(),
                    chain.base,
                    chain.tip
                ),
            });
        }
    }
    Ok(())
}

fn check_joints(chain: &RobotChain, key: &str, q: &[f64]) -> Result<(), SimError> {
    let joints = chain.chain.joints();
    if q.len() != joints.len() {
        return Err(SimError::Placement {
            key: key.into(),
            message: format!(
                "{} values given; the chain has {} joints",
                q.len(),
                joints.len()
            ),
        });
    }
    for (joint, &v) in joints.iter().zip(q) {
        if !joint.limits.contains(v) {
            return Err(SimError::Placement {
                key: key.into(),
                message: format!(
                    "joint `{}` = {v} is outside its limits [{}, {}]",
                    joint.name, joint.limits.lower, joint.limits.upper
                ),
            });
        }
    }
    Ok(())
}

fn resolve_placement(
    config: &Config,
    chain: &RobotChain,
    key: &str,
    placement: &Placement,
    default_seed: Option<&[f64]>,
) -> Result<Vec<f64>, SimError> {
    let (in_target, ik_seed) = match placement {
        Placement::Joints(q) => {
            check_joints(chain, &format!("{key}.joints_rad"), q)?;
            return Ok(q.clone());
        }
        Placement::Camera { in_target, ik_seed } => (in_target, ik_seed),
    };
    let seed = match (ik_seed, default_seed) {
        (Some(seed), _) => seed.clone(),
        (None, Some(seed)) => seed.to_vec(),
        (None, None) => middle_of_limits(chain),
    };
    check_joints(chain, &format!("{key}.ik_seed_rad"), &seed)?;
    let flange: Isometry3<f64> = config.target.pose * in_target * config.mount.inverse();
    let mut ik = PoseIk::new(chain.chain.clone(), PoseIkConfig::default()).map_err(|e| {
        SimError::Placement {
            key: format!("{key}.camera"),
            message: e.to_string(),
        }
    })?;
    ik.solve(&flange, &seed)
        .map(|solution| solution.q)
        .map_err(|e| SimError::Placement {
            key: format!("{key}.camera"),
            message: format!("unreachable camera pose: {e}"),
        })
}

/// The pose IK's seed when the scenario gives none: each joint at the middle
/// of its limits (0 for a joint without them), so that any arm gets a seed
/// inside its limits; the pose IK's random restarts do the rest.
fn middle_of_limits(chain: &RobotChain) -> Vec<f64> {
    chain
        .chain
        .joints()
        .iter()
        .map(|joint| {
            let (lower, upper) = (joint.limits.lower, joint.limits.upper);
            let middle = 0.5 * (lower + upper);
            if middle.is_finite() {
                middle
            } else {
                0.0f64.clamp(lower, upper)
            }
        })
        .collect()
}

/// `model` with the point-mass `payload` at its tip, if any.
fn with_payload(
    model: servo_dynamics::ChainDynamics,
    payload: Option<servo_scenario::Payload>,
) -> servo_dynamics::ChainDynamics {
    match payload {
        Some(p) => model.with_payload(&servo_dynamics::Inertia::point(p.mass_kg, p.offset_m)),
        None => model,
    }
}
