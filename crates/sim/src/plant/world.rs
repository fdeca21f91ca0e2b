//! The Rapier world: a multibody (reduced coordinates) built from the `robot`
//! crate's model, a fixed base at the world origin, gravity along -z, and the
//! target plate.
//!
//! Building rules (DESIGN.md, "Simulation model" and "Rapier 0.36 notes"):
//! - Links joined by fixed joints are one rigid body (their inertials summed,
//!   their collision shapes attached with the fixed offsets). Movable joints
//!   off the actuated chain (a gripper branch) are held at zero the same way:
//!   the sandbox actuates the chain only.
//! - Each chain joint is a multibody joint with the URDF limits, a
//!   `ForceBased` motor whose max force is the URDF effort, and the URDF
//!   damping (viscous, integrated implicitly by Rapier) and friction (dry);
//!   they replace Rapier's default 0.1 stabilisation damping.
//! - Self-contacts off (URDF collision shapes overlap at the joints), sleeping off.
//! - The arm can touch nothing but the plate, so its collision shapes are not
//!   Rapier colliders (their broad and narrow phase cost every step): they are
//!   the query-only [`LinkShapes::collision`] (primitives as they are, meshes
//!   as convex hulls), posed at the link poses for the plate-contact check (a
//!   `collision` fault).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::prelude::*;
use servo_robot::{JointType, LinkGroups, Robot};
use servo_scenario::{Payload, PhysicsConfig, TargetConfig};

use crate::convert;
use crate::sensor::link_shapes::{LinkShapes, ShapeError};

/// Errors of building the world from a robot model; each names the element.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// A body that moves has no mass: Rapier cannot integrate it.
    #[error("link `{link}`: moves with joint `{joint}` but has no mass; the simulator needs an <inertial> with mass > 0 on every moving body")]
    Massless {
        /// The massless link (after folding fixed joints into their parents).
        link: String,
        /// The joint it moves with.
        joint: String,
    },
    /// A chain joint of a type the servos cannot drive.
    #[error("joint `{joint}`: type {joint_type} cannot be actuated; allowed in the chain: revolute, continuous, prismatic")]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its URDF type.
        joint_type: String,
    },
    /// A chain joint without an effort limit: the servos' force is unbounded.
    #[error(
        "joint `{joint}`: no effort limit in the URDF; the servos need <limit effort=\"...\"> > 0"
    )]
    NoEffort {
        /// The joint.
        joint: String,
    },
    /// A link's collision geometry that cannot be a shape (a mesh not loaded, or without volume).
    #[error(transparent)]
    Shape(#[from] ShapeError),
    /// Joint values that do not fit the chain.
    #[error("initial configuration: {count} joint values given, the chain has {dof} joints")]
    WrongCount {
        /// Values given.
        count: usize,
        /// Joints of the chain.
        dof: usize,
    },
}

/// How the plate is placed and sized (the target frame is at the centre of the
/// marker face, z along its normal towards the markers).
#[derive(Debug, Clone, PartialEq)]
pub struct PlateGeometry {
    /// The target frame in the world.
    pub pose: Isometry3<f64>,
    /// Side of the square marker face, m.
    pub size_m: f64,
    /// Depth of the plate behind the marker face, m.
    pub thickness_m: f64,
}

impl PlateGeometry {
    /// The scenario's target plate.
    pub fn of_target(target: &TargetConfig) -> Self {
        PlateGeometry {
            pose: target.pose,
            size_m: target.size_m,
            thickness_m: target.thickness_m,
        }
    }
}

/// Physics settings shared by runs and benchmarks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicsSettings {
    /// The physics step, s.
    pub dt_s: f64,
    /// Rapier's solver iterations per step.
    pub solver_iterations: usize,
    /// Gravity along -z of the world, m/s^2.
    pub gravity_m_s2: f64,
}

impl PhysicsSettings {
    /// The scenario's physics.
    pub fn from_config(physics: &PhysicsConfig) -> Self {
        PhysicsSettings {
            dt_s: physics.dt_s,
            solver_iterations: physics.solver_iterations,
            gravity_m_s2: physics.gravity_m_s2,
        }
    }
}

/// One actuated joint of the chain inside the multibody.
#[derive(Debug, Clone)]
struct ActuatedJoint {
    link_id: usize,
    dof: usize,
    axis: JointAxis,
    /// The bodies the joint acts between, for torques applied as equal and
    /// opposite body torques.
    parent_body: RigidBodyHandle,
    child_body: RigidBodyHandle,
    /// The URDF axis in the child body's frame (the child link's).
    axis_in_child: Vector3<f64>,
    /// The URDF effort limit, the motor's force when it holds.
    effort: f64,
    /// Index into `SpatialVector` coordinates of the joint.
    coordinate: usize,
}

/// A rigid body of the world and the robot links it carries.
#[derive(Debug, Clone)]
pub struct BodyLinks {
    /// The Rapier body.
    pub body: RigidBodyHandle,
    /// `(robot link index, pose of the link frame in the body frame)`.
    pub links: Vec<(usize, Isometry3<f64>)>,
}

/// The simulated arm and target. A clone continues exactly as the original
/// would.
pub struct ArmWorld {
    /// Rapier's sets and pipeline.
    pub physics: PhysicsWorld,
    multibody_root: RigidBodyHandle,
    joints: Vec<ActuatedJoint>,
    bodies: Vec<BodyLinks>,
    tip_body: RigidBodyHandle,
    tip_in_body: Isometry3<f64>,
    /// The links' collision shapes, and the plate's (world pose).
    collision: LinkShapes,
    plate_shape: SharedShape,
    plate_pose: Isometry3<f64>,
    /// Positions before the last step, for the encoder velocity.
    previous_positions: Vec<f64>,
    encoder_velocities: Vec<f64>,
}

/// Rapier's pipelines are workspace only (their docs, and the sets' snapshot
/// serialization skips them), so a clone takes fresh ones with the sets, the
/// island manager and the broad and narrow phases copied: stepping the clone
/// gives the same numbers, bit for bit, as stepping the original (a test of
/// the teach shared between runs holds it to that).
impl Clone for ArmWorld {
    fn clone(&self) -> Self {
        let p = &self.physics;
        let physics = PhysicsWorld {
            gravity: p.gravity,
            integration_parameters: p.integration_parameters,
            islands: p.islands.clone(),
            broad_phase: p.broad_phase.clone(),
            narrow_phase: p.narrow_phase.clone(),
            bodies: p.bodies.clone(),
            colliders: p.colliders.clone(),
            impulse_joints: p.impulse_joints.clone(),
            multibody_joints: p.multibody_joints.clone(),
            soft_bodies: p.soft_bodies.clone(),
            ..PhysicsWorld::new()
        };
        ArmWorld {
            physics,
            multibody_root: self.multibody_root,
            joints: self.joints.clone(),
            bodies: self.bodies.clone(),
            tip_body: self.tip_body,
            tip_in_body: self.tip_in_body,
            collision: self.collision.clone(),
            plate_shape: self.plate_shape.clone(),
            plate_pose: self.plate_pose,
            previous_positions: self.previous_positions.clone(),
            encoder_velocities: self.encoder_velocities.clone(),
        }
    }
}

impl ArmWorld {
    /// Builds the world. `chain` are the robot joint indices of the actuated
    /// chain from `base` to `tip` (base first), `q0` their initial positions.
    // Each argument is a separate part of the scenario (robot, chain, start,
    // plate, physics, payload); a struct of them would be built at one call site.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        robot: &Robot,
        base: usize,
        tip: usize,
        chain: &[usize],
        q0: &[f64],
        plate: &PlateGeometry,
        settings: PhysicsSettings,
        payload: Option<&Payload>,
    ) -> Result<ArmWorld, WorldError> {
        if q0.len() != chain.len() {
            return Err(WorldError::WrongCount {
                count: q0.len(),
                dof: chain.len(),
            });
        }
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -settings.gravity_m_s2);
        physics.integration_parameters.dt = settings.dt_s;
        physics.integration_parameters.num_solver_iterations = settings.solver_iterations;

        let groups = robot.link_groups(base, chain);
        let carried = payload.map(|p| {
            let (group, tip_in_root) = groups.body_of_link[tip].expect("the tip is below the base");
            (
                group,
                tip_in_root * nalgebra::Point3::from(p.offset_m),
                p.mass_kg,
            )
        });
        let bodies = insert_bodies(&mut physics, robot, &groups, base, chain, q0, carried)?;
        let joints = insert_chain_joints(&mut physics, robot, chain, &groups, &bodies)?;

        let multibody_root = bodies[0].body;
        let (tip_group, tip_in_body) = groups.body_of_link[tip].expect("the tip is below the base");
        let tip_body = bodies[tip_group].body;
        let plate_shape = SharedShape::cuboid(
            plate.size_m / 2.0,
            plate.size_m / 2.0,
            plate.thickness_m / 2.0,
        );
        let plate_pose = plate.pose * Isometry3::translation(0.0, 0.0, -plate.thickness_m / 2.0);

        let mut world = ArmWorld {
            physics,
            multibody_root,
            joints: Vec::new(),
            bodies,
            tip_body,
            tip_in_body,
            collision: LinkShapes::collision(robot)?,
            plate_shape,
            plate_pose,
            previous_positions: Vec::new(),
            encoder_velocities: Vec::new(),
        };
        if !chain.is_empty() {
            let (multibody, bodies) = world.multibody_mut();
            multibody.set_self_contacts_enabled(false);
            // Settles the root type (fixed base: no root DoFs), which shifts the assembly ids.
            multibody.forward_kinematics(bodies, true);
        }
        world.attach_joint_dynamics(robot, joints);
        world.set_positions(q0);
        Ok(world)
    }

    /// The chain joints' damping and friction (URDF `<dynamics>`) on their
    /// multibody coordinates, and the actuated joints' addresses.
    fn attach_joint_dynamics(&mut self, robot: &Robot, joints: Vec<InsertedJoint>) {
        for (j, parent_group, child_group, axis, coordinate, effort) in joints {
            let handle = self.bodies[child_group].body;
            let link = *self
                .physics
                .multibody_joints
                .rigid_body_link(handle)
                .expect("chain bodies are multibody links");
            let multibody = self
                .physics
                .multibody_joints
                .get_multibody_mut(link.multibody)
                .expect("the link's multibody exists");
            let dof = multibody.link(link.id).expect("link exists").assembly_id();
            let dynamics = robot.joints[j].dynamics;
            multibody.damping_mut()[dof] = dynamics.map_or(0.0, |d| d.damping);
            multibody.frictions_mut()[dof] = dynamics.map_or(0.0, |d| d.friction);
            self.joints.push(ActuatedJoint {
                link_id: link.id,
                dof,
                axis,
                parent_body: self.bodies[parent_group].body,
                child_body: handle,
                axis_in_child: robot.joints[j]
                    .axis
                    .expect("movable joints have an axis")
                    .into_inner(),
                effort,
                coordinate,
            });
        }
    }

    fn multibody_mut(&mut self) -> (&mut Multibody, &mut RigidBodySet) {
        let link = *self
            .physics
            .multibody_joints
            .rigid_body_link(self.multibody_root)
            .expect("the base is the multibody root");
        let multibody = self
            .physics
            .multibody_joints
            .get_multibody_mut(link.multibody)
            .expect("the multibody exists");
        (multibody, &mut self.physics.bodies)
    }

    fn multibody(&self) -> &Multibody {
        let link = self
            .physics
            .multibody_joints
            .rigid_body_link(self.multibody_root)
            .expect("the base is the multibody root");
        self.physics
            .multibody_joints
            .get_multibody(link.multibody)
            .expect("the multibody exists")
    }

    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Teleports the arm to joint positions `q` at rest (used to start at a
    /// configuration; DESIGN.md, Rapier notes: FK first, then displacements,
    /// then FK and `update_rigid_bodies` again).
    pub fn set_positions(&mut self, q: &[f64]) {
        if self.joints.is_empty() {
            return;
        }
        let current = self.positions();
        let joints = self.joints.clone();
        let (multibody, bodies) = self.multibody_mut();
        multibody.forward_kinematics(bodies, false);
        let mut displacement = vec![0.0; multibody.ndofs()];
        for ((joint, &target), now) in joints.iter().zip(q).zip(current) {
            displacement[joint.dof] = target - now;
        }
        multibody.apply_displacements(&displacement);
        multibody.generalized_velocity_mut().fill(0.0);
        multibody.forward_kinematics(bodies, false);
        multibody.update_rigid_bodies(bodies, true);
        for body in bodies.iter_mut() {
            body.1.set_linvel(Vector::ZERO, true);
            body.1.set_angvel(Vector::ZERO, true);
        }
        self.previous_positions = self.positions();
        self.encoder_velocities = vec![0.0; self.joints.len()];
    }

    /// Measured joint positions (encoders), base first.
    pub fn positions(&self) -> Vec<f64> {
        let multibody = self.multibody();
        self.joints
            .iter()
            .map(|j| multibody.link(j.link_id).expect("link").joint().coords()[j.coordinate])
            .collect()
    }

    /// Measured joint velocities, base first: the encoder difference over the
    /// last step. (Rapier's stored generalized velocity is the one after its
    /// unbiased relax pass, not the one positions were integrated with: at rest
    /// under gravity it reads about 5e-3 rad/s on the shoulder of the shipped arm.)
    pub fn velocities(&self) -> Vec<f64> {
        self.encoder_velocities.clone()
    }

    /// Sets each joint's motor: position target, velocity target, stiffness, damping.
    pub fn set_motors(&mut self, targets: &[(f64, f64, f64, f64)]) {
        let joints = self.joints.clone();
        let (multibody, _) = self.multibody_mut();
        for (joint, &(position, velocity, stiffness, damping)) in joints.iter().zip(targets) {
            multibody
                .link_mut(joint.link_id)
                .expect("link")
                .joint
                .data
                .set_motor(joint.axis, position, velocity, stiffness, damping);
        }
    }

    /// Switches the joint motors on (their force up to the URDF effort: the
    /// velocity servos drive them) or off (no force: joint torques drive the
    /// arm).
    pub fn set_motors_on(&mut self, on: bool) {
        let joints = self.joints.clone();
        let (multibody, _) = self.multibody_mut();
        for joint in &joints {
            let link = multibody.link_mut(joint.link_id).expect("link");
            let force = if on { joint.effort } else { 0.0 };
            link.joint.data.set_motor_max_force(joint.axis, force);
        }
    }

    /// Applies `torques` (N m, chain order) over the next step, each as equal
    /// and opposite torques on the joint's child and parent bodies about its
    /// axis, so that each reaches its own joint's coordinate alone. Replaces
    /// the previous step's. Revolute joints only: the same pair of forces through a prismatic
    /// joint's origin leaked 5e-4 of itself into the joint before it in
    /// Rapier's response (tried), so the torque interface refuses them.
    pub fn apply_joint_torques(&mut self, torques: &[f64]) {
        for body in self.bodies.iter().map(|b| b.body) {
            let body = &mut self.physics.bodies[body];
            body.reset_forces(false);
            body.reset_torques(false);
        }
        for (joint, &torque) in self.joints.iter().zip(torques) {
            let child = convert::na_pose(self.physics.bodies[joint.child_body].position());
            let along = convert::vector(&(child.rotation * joint.axis_in_child * torque));
            for (body, effect) in [(joint.child_body, along), (joint.parent_body, -along)] {
                self.physics.bodies[body].add_torque(effect, true);
            }
        }
    }

    /// One physics step.
    pub fn step(&mut self) {
        self.physics.step();
        let q = self.positions();
        let dt = self.physics.integration_parameters.dt;
        for ((v, now), before) in self
            .encoder_velocities
            .iter_mut()
            .zip(&q)
            .zip(&self.previous_positions)
        {
            *v = (now - before) / dt;
        }
        self.previous_positions = q;
    }

    /// True pose of the tip link (e.g. the flange) in the world.
    pub fn tip_pose(&self) -> Isometry3<f64> {
        convert::na_pose(self.physics.bodies[self.tip_body].position()) * self.tip_in_body
    }

    /// True poses of the robot links carried by the bodies, `(link index, pose)`.
    pub fn link_poses(&self) -> Vec<(usize, Isometry3<f64>)> {
        let mut poses = Vec::new();
        for body in &self.bodies {
            let body_pose = convert::na_pose(self.physics.bodies[body.body].position());
            poses.extend(
                body.links
                    .iter()
                    .map(|(link, offset)| (*link, body_pose * offset)),
            );
        }
        poses
    }

    /// The robot link (index) of the first collision shape touching the plate, if any.
    pub fn plate_contact(&self) -> Option<usize> {
        self.collision
            .at(&self.link_poses())
            .touching(&*self.plate_shape, &self.plate_pose)
    }
}

fn mat3(m: &nalgebra::Matrix3<f64>) -> rapier3d_f64::math::Matrix {
    rapier3d_f64::math::Matrix::from_cols(
        Vector::new(m[(0, 0)], m[(1, 0)], m[(2, 0)]),
        Vector::new(m[(0, 1)], m[(1, 1)], m[(2, 1)]),
        Vector::new(m[(0, 2)], m[(1, 2)], m[(2, 2)]),
    )
}

/// One rigid body per link group, with the group's inertials (and `payload`:
/// a point mass, kg, at a point of a group's root frame), placed at the
/// chain's initial positions `q0` (the multibody's forward kinematics is
/// authoritative after); the base body is fixed.
fn insert_bodies(
    physics: &mut PhysicsWorld,
    robot: &Robot,
    link_groups: &LinkGroups,
    base: usize,
    chain: &[usize],
    q0: &[f64],
    payload: Option<(usize, nalgebra::Point3<f64>, f64)>,
) -> Result<Vec<BodyLinks>, WorldError> {
    let mut all_q = vec![0.0; robot.joints.len()];
    for (&j, &q) in chain.iter().zip(q0) {
        all_q[j] = q;
    }
    let link_poses = robot.link_poses(&all_q);
    let base_inverse = link_poses[base].inverse();

    let mut bodies = Vec::with_capacity(link_groups.groups.len());
    for (g, members) in link_groups.groups.iter().enumerate() {
        let root_link = members[0].0;
        let mut mass = MassProperties::default();
        for (link, offset) in members {
            if let Some(inertial) = &robot.links[*link].inertial {
                let frame = offset * inertial.origin.isometry();
                let local = MassProperties::with_inertia_matrix(
                    Vector::ZERO,
                    inertial.mass,
                    mat3(&inertial.inertia),
                );
                mass += local.transform_by(&convert::pose(&frame));
            }
        }
        if let Some((_, at, kg)) = payload.filter(|(group, _, _)| *group == g) {
            mass += MassProperties::new(convert::vector(&at.coords), kg, Vector::ZERO);
        }
        let builder = if g == 0 {
            RigidBodyBuilder::fixed()
        } else {
            if mass.mass() <= 0.0 {
                let joint = link_groups.group_joint[g].expect("moving groups have a joint");
                return Err(WorldError::Massless {
                    link: robot.links[root_link].name.clone(),
                    joint: robot.joints[joint].name.clone(),
                });
            }
            RigidBodyBuilder::dynamic()
                .can_sleep(false)
                .additional_mass_properties(mass)
        };
        let pose = base_inverse * link_poses[root_link];
        let handle = physics.insert_body(builder.pose(convert::pose(&pose)));
        bodies.push(BodyLinks {
            body: handle,
            links: members.clone(),
        });
    }
    Ok(bodies)
}

/// A chain joint as inserted: robot joint, parent and child bodies, free axis,
/// its coordinate and the effort limit.
type InsertedJoint = (usize, usize, usize, JointAxis, usize, f64);

/// Multibody joints along the chain, each with its motor, effort and limits.
fn insert_chain_joints(
    physics: &mut PhysicsWorld,
    robot: &Robot,
    chain: &[usize],
    link_groups: &LinkGroups,
    bodies: &[BodyLinks],
) -> Result<Vec<InsertedJoint>, WorldError> {
    let body_of_link = &link_groups.body_of_link;
    let mut joints = Vec::with_capacity(chain.len());
    for &j in chain {
        let joint = &robot.joints[j];
        let (parent_group, parent_offset) =
            body_of_link[joint.parent].expect("chain parents are grouped");
        let (child_group, _) = body_of_link[joint.child].expect("chain children are grouped");
        let (locked, axis, coordinate) = match joint.joint_type {
            JointType::Revolute | JointType::Continuous => {
                (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX, 3)
            }
            JointType::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX, 0),
            other => {
                return Err(WorldError::UnsupportedJoint {
                    joint: joint.name.clone(),
                    joint_type: other.as_str().into(),
                })
            }
        };
        let joint_axis = joint.axis.expect("movable joints have an axis");
        // Rapier's free axis is the local x of both frames: rotate x onto the URDF axis.
        let align =
            UnitQuaternion::rotation_between(&Vector3::x(), &joint_axis).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
            });
        let align = Isometry3::from_parts(Translation3::identity(), align);
        let frame1 = parent_offset * joint.origin.isometry() * align;
        let limits = joint.limits.unwrap_or(servo_robot::JointLimits {
            lower: None,
            upper: None,
            velocity: None,
            effort: None,
        });
        let effort = limits.effort.ok_or_else(|| WorldError::NoEffort {
            joint: joint.name.clone(),
        })?;
        let mut builder = GenericJointBuilder::new(locked)
            .local_frame1(convert::pose(&frame1))
            .local_frame2(convert::pose(&align))
            .contacts_enabled(false)
            .motor_model(axis, MotorModel::ForceBased)
            .motor_max_force(axis, effort);
        if let (Some(lower), Some(upper)) = (limits.lower, limits.upper) {
            builder = builder.limits(axis, [lower, upper]);
        }
        physics
            .insert_multibody_joint(
                bodies[parent_group].body,
                bodies[child_group].body,
                builder.build(),
            )
            .expect("a tree of bodies joins into one multibody");
        joints.push((j, parent_group, child_group, axis, coordinate, effort));
    }
    Ok(joints)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::servo::{JointServos, ServoParams};
    use crate::test_support::shipped_arm as arm;
    use std::f64::consts::FRAC_PI_2;

    fn settings() -> PhysicsSettings {
        PhysicsSettings {
            dt_s: 1e-3,
            solver_iterations: 1,
            gravity_m_s2: 9.81,
        }
    }

    fn plate() -> PlateGeometry {
        PlateGeometry {
            pose: Isometry3::translation(0.5, 0.1, 0.0),
            size_m: 0.2,
            thickness_m: 0.005,
        }
    }

    /// A configuration away from singularities and limits.
    const BENT: [f64; 6] = [0.3, -1.2, 1.5, -1.9, -FRAC_PI_2, 0.4];

    fn world_at(robot: &Robot, chain: &servo_robot::RobotChain, q: &[f64]) -> ArmWorld {
        world_with(robot, chain, q, &plate(), settings(), None)
    }

    /// `chain` of `robot` at `q`, before `plate`, carrying `payload`.
    fn world_with(
        robot: &Robot,
        chain: &servo_robot::RobotChain,
        q: &[f64],
        plate: &PlateGeometry,
        settings: PhysicsSettings,
        payload: Option<&Payload>,
    ) -> ArmWorld {
        let base = robot.link_index(&chain.base).unwrap();
        let tip = robot.link_index(&chain.tip).unwrap();
        ArmWorld::build(robot, base, tip, &chain.joints, q, plate, settings, payload).unwrap()
    }

    #[test]
    fn initial_configuration_matches_the_kinematic_chain() {
        let (robot, chain) = arm();
        let q = BENT;
        let world = world_at(&robot, &chain, &q);
        let measured = world.positions();
        for (a, b) in measured.iter().zip(q) {
            assert!((a - b).abs() < 1e-12, "{measured:?}");
        }
        let fk = chain.chain.tip_pose(&q).unwrap();
        let sim = world.tip_pose();
        // Rapier composes the same transforms in another order (and through glam): round-off only.
        assert!((fk.translation.vector - sim.translation.vector).norm() < 1e-12);
        assert!(fk.rotation.angle_to(&sim.rotation) < 1e-12);
    }

    #[test]
    fn a_link_through_the_plate_is_a_plate_contact_and_a_clear_arm_is_not() {
        let (robot, chain) = arm();
        let world = world_at(&robot, &chain, &BENT);
        assert_eq!(world.plate_contact(), None);
        // The plate moved onto the upper arm's axis (mid-cylinder): that link touches it.
        let index = robot.link_index("upper_arm_link").unwrap();
        let (_, pose) = world
            .link_poses()
            .into_iter()
            .find(|(link, _)| *link == index)
            .unwrap();
        let through = PlateGeometry {
            pose: pose * Isometry3::translation(-0.2125, 0.0, 0.0),
            ..plate()
        };
        let world = world_with(&robot, &chain, &BENT, &through, settings(), None);
        assert_eq!(world.plate_contact(), Some(index));
        // 0.06 m off the axis along the link's z, the plate (5 mm thick, its face
        // on the far side) clears the cylinder of radius 0.054 m.
        let clear = PlateGeometry {
            pose: pose * Isometry3::translation(-0.2125, 0.0, 0.06 + 0.005),
            ..plate()
        };
        let world = world_with(&robot, &chain, &BENT, &clear, settings(), None);
        assert_eq!(world.plate_contact(), None);
    }

    #[test]
    fn at_500_hz_a_wrist_lagging_past_effort_over_k_still_follows_its_command() {
        // near-singularity's desired configuration with default's servos, the
        // physics at 500 Hz: one solver iteration leaves wrist 1 lagging its
        // reference at rest by more than its effort / K = 1.4e-4 rad, which the
        // servos' anti-windup once read as saturation: asked to move the way
        // it lags, the wrist then never started (near-singularity stalled).
        let (robot, chain) = arm();
        let q = [0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, 0.2, 0.0];
        let dt = 2e-3;
        let settings = PhysicsSettings {
            dt_s: dt,
            ..settings()
        };
        let mut world = world_with(&robot, &chain, &q, &plate(), settings, None);
        let n = q.len();
        let params = ServoParams {
            stiffness: vec![2e5; n],
            damping: vec![2e3; n],
            max_acceleration: vec![5.0, 5.0, 5.0, 10.0, 10.0, 10.0],
            lower: vec![-6.0; n],
            upper: vec![6.0; n],
            effort: vec![150.0, 150.0, 150.0, 28.0, 28.0, 28.0],
            following_error: 0.05,
        };
        let mut servos = JointServos::new(params, &q);
        servos.release(&q);
        let mut commands = Vec::new();
        let mut drive = |world: &mut ArmWorld, qdot: &[f64], steps: usize| {
            for _ in 0..steps {
                let qm = world.positions();
                assert!(servos.step(qdot, &qm, dt, &mut commands).is_none());
                world.set_motors(&commands);
                world.step();
            }
            servos.reference()[3] - world.positions()[3]
        };
        let wrist_1 = 3;
        // One second at rest: the lag settles past the bound.
        let lag = drive(&mut world, &[0.0; 6], 500);
        assert!(lag.abs() > 28.0 / 2e5, "wrist 1 lags {lag:.3e} rad at rest");
        // Then 2 s at 0.02 rad/s the way it lags. The anti-windup keeps the lead
        // at effort / K, short of the lag the solver holds at rest: the missing
        // spring force K (|lag| - effort / K) has to come from the damping term
        // D (v - qdot), so the joint may fall short of the command by up to that
        // over D in speed (9e-3 rad/s here; measured: 14%). It must not stall.
        let bound = 28.0 / 2e5;
        let speed = 0.02 * lag.signum();
        let deficit = 2e5 * (lag.abs() - bound) / 2e3;
        let mut qdot = [0.0; 6];
        qdot[wrist_1] = speed;
        let before = world.positions()[wrist_1];
        drive(&mut world, &qdot, 1000);
        let travel = (world.positions()[wrist_1] - before).abs();
        // After the 2 ms ramp (10 rad/s^2), 2 s at the command's speed at most.
        let commanded = 0.02 * (2.0 - 1e-3);
        let least = (0.02 - deficit) * 2.0;
        assert!(
            least > 0.0,
            "the bound says nothing: deficit {deficit:.3e} rad/s"
        );
        assert!(
            travel >= least && travel <= 1.02 * commanded,
            "wrist 1 travelled {travel:.5} rad: the command {commanded:.5} rad, at least {least:.5} rad"
        );
    }

    #[test]
    fn servos_hold_the_arm_against_gravity() {
        let (robot, chain) = arm();
        // Stretched horizontally: the worst gravity load on the shoulder.
        let q = [0.0, 0.0, 0.0, -FRAC_PI_2, -FRAC_PI_2, 0.0];
        let mut world = world_at(&robot, &chain, &q);
        let n = q.len();
        let params = ServoParams {
            stiffness: vec![1e5; n],
            damping: vec![2e3; n],
            max_acceleration: vec![10.0; n],
            lower: vec![-6.0; n],
            upper: vec![6.0; n],
            effort: vec![150.0, 150.0, 150.0, 28.0, 28.0, 28.0],
            following_error: 0.05,
        };
        let mut servos = JointServos::new(params, &q);
        let mut commands = Vec::new();
        let zero = vec![0.0; n];
        for _ in 0..2000 {
            let qm = world.positions();
            assert!(servos.step(&zero, &qm, 1e-3, &mut commands).is_none());
            world.set_motors(&commands);
            world.step();
        }
        // Static deflection predicted from the gravity torques tau = -dU/dq (central
        // differences of the potential energy over the model's own FK).
        let potential = |q: &[f64]| -> f64 {
            let mut all = vec![0.0; robot.joints.len()];
            for (&j, &v) in chain.joints.iter().zip(q) {
                all[j] = v;
            }
            let poses = robot.link_poses(&all);
            robot
                .links
                .iter()
                .zip(&poses)
                .filter_map(|(link, pose)| {
                    let inertial = link.inertial.as_ref()?;
                    let com = pose * inertial.origin.isometry() * nalgebra::Point3::origin();
                    Some(inertial.mass * 9.81 * com.z)
                })
                .sum()
        };
        let measured = world.positions();
        for i in 0..n {
            let h = 1e-6;
            let (mut plus, mut minus) = (q, q);
            plus[i] += h;
            minus[i] -= h;
            let tau = -(potential(&plus) - potential(&minus)) / (2.0 * h);
            let predicted = tau / 1e5;
            let sag = measured[i] - q[i];
            eprintln!("joint {i}: tau {tau:.2} N m, tau/K {predicted:.3e} rad, sag {sag:.3e} rad");
            // One Gauss-Seidel iteration does not converge the six coupled motor constraints:
            // measured here, the static deflection is up to twice tau / K on the loaded joints
            // (1.04e-3 vs 5.3e-4 rad on the shoulder; 4 iterations give 0.6e-3). Assert the
            // direction and that bound (2.5 tau / K), plus 1e-5 rad for the unloaded joints.
            assert!(
                sag.abs() <= 2.5 * predicted.abs() + 1e-5 && sag * predicted >= -1e-12,
                "joint {i}: sag {sag:.3e} rad, tau / K {predicted:.3e} rad (tau {tau:.2} N m)"
            );
        }
        // At rest: the encoder velocity (difference of positions over the step) vanishes.
        let speed = world
            .velocities()
            .iter()
            .fold(0.0_f64, |m, v| m.max(v.abs()));
        assert!(speed < 1e-9, "still moving at {speed} rad/s");
    }

    /// Rapier's joint-space mass matrix at the configuration of its last step,
    /// in chain order: the inverse of its augmented mass (an LU, the only
    /// public form) less the damping and armature it adds on the diagonal.
    fn rapier_mass_matrix(world: &ArmWorld) -> nalgebra::DMatrix<f64> {
        let multibody = world.multibody();
        let augmented = multibody
            .inv_augmented_mass()
            .try_inverse()
            .and_then(|inverse| inverse.try_inverse())
            .expect("a positive definite mass");
        let dt = world.physics.integration_parameters.dt;
        let n = world.dof();
        nalgebra::DMatrix::from_fn(n, n, |i, j| {
            let (a, b) = (world.joints[i].dof, world.joints[j].dof);
            let diagonal = if a == b {
                multibody.damping()[a] * dt + multibody.armature()[a]
            } else {
                0.0
            };
            augmented[(a, b)] - diagonal
        })
    }

    /// A 1.5 kg tool fixed below the flange, its inertial frame turned: it
    /// joins the last joint's body, through two offsets.
    const TOOL: &str = r#"
  <link name="tool">
    <inertial>
      <origin xyz="0.02 -0.01 0.06" rpy="0.3 -0.5 0.8"/>
      <mass value="1.5"/>
      <inertia ixx="0.004" ixy="0.0005" ixz="-0.0003" iyy="0.006" iyz="0.0004" izz="0.003"/>
    </inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="flange"/>
    <child link="tool"/>
    <origin xyz="0.01 0 0.03" rpy="0 0.4 0"/>
  </joint>
"#;

    /// The shipped arm, the shipped arm carrying [`TOOL`], and a UR5 with the
    /// inertial parameters ros-industrial publishes (the robot crate's fixture
    /// `ur5_inertial.urdf`, which names its sources): rotated inertial frames,
    /// and a link with mass fixed to the base.
    fn arms() -> Vec<(Robot, servo_robot::RobotChain)> {
        let (robot, chain) = arm();
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../urdf/servo_arm.urdf");
        let text = std::fs::read_to_string(path)
            .unwrap()
            .replace("</robot>", &format!("{TOOL}</robot>"));
        let tooled = Robot::from_urdf_str(
            &text,
            "servo_arm_with_tool.urdf",
            std::path::Path::new(path).parent().unwrap(),
            &servo_robot::LoadOptions::default(),
        )
        .unwrap();
        let tooled_chain = tooled.chain(None, Some("flange")).unwrap();
        let ur5 = robot_fixture("ur5_inertial.urdf");
        let ur5_chain = ur5.chain(None, Some("flange")).unwrap();
        vec![(robot, chain), (tooled, tooled_chain), (ur5, ur5_chain)]
    }

    /// A robot of the robot crate's test fixtures.
    fn robot_fixture(name: &str) -> Robot {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../robot/tests/fixtures");
        Robot::from_file(
            std::path::Path::new(dir).join(name),
            &servo_robot::LoadOptions::default(),
        )
        .unwrap()
    }

    /// Rapier's generalized `v` (acceleration or velocity) in chain order.
    fn in_chain_order(
        world: &ArmWorld,
        v: nalgebra::DVectorView<'_, f64>,
    ) -> nalgebra::DVector<f64> {
        nalgebra::DVector::from_iterator(world.dof(), world.joints.iter().map(|j| v[j.dof]))
    }

    /// Every arm at every pose of [`POSES`], and the robot crate's fixture
    /// `slider.urdf` (three joints, the middle one prismatic along a tilted
    /// axis, turned inertial frames) at two poses of its own.
    fn cases() -> Vec<((Robot, servo_robot::RobotChain), Vec<f64>)> {
        let mut cases: Vec<_> = arms()
            .into_iter()
            .flat_map(|arm| POSES.map(|q| (arm.clone(), q.to_vec())))
            .collect();
        let slider = robot_fixture("slider.urdf");
        let chain = slider.chain(None, Some("wrist")).unwrap();
        for q in [[0.3, 0.1, -0.4], [-1.0, -0.25, 0.8]] {
            cases.push(((slider.clone(), chain.clone()), q.to_vec()));
        }
        cases
    }

    fn gravity() -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -settings().gravity_m_s2)
    }

    /// `robot` at `q`, still, with its joints free: motors (no force), damping
    /// and friction off, so that one step from rest is a free fall.
    fn free_arm_at(
        (robot, chain): &(Robot, servo_robot::RobotChain),
        q: &[f64],
    ) -> (ArmWorld, servo_dynamics::ChainDynamics) {
        let mut world = world_at(robot, chain, q);
        free_joints(&mut world);
        let model = chain
            .dynamics(robot, gravity())
            .expect("the arm's inertials are physical");
        (world, model)
    }

    /// Motors (no force), damping and friction off.
    fn free_joints(world: &mut ArmWorld) {
        world.set_motors_on(false);
        let joints = world.joints.clone();
        let (multibody, _) = world.multibody_mut();
        for joint in &joints {
            multibody.damping_mut()[joint.dof] = 0.0;
            multibody.frictions_mut()[joint.dof] = 0.0;
        }
    }

    /// Configurations of the shipped arm away from its limits.
    const POSES: [[f64; 6]; 3] = [
        BENT,
        [0.0, -0.6, 0.9, -0.4, 1.2, 0.0],
        [-1.1, -2.0, 2.2, 0.7, -0.5, 2.5],
    ];

    #[test]
    fn the_believed_mass_matrix_is_rapiers() {
        // The same inertials summed twice (servo_dynamics' Inertia, Rapier's
        // MassProperties) and the mass matrix formed twice (the composite
        // rigid-body algorithm, Rapier's sum of J^T M J over its bodies): they
        // agree to round-off, 1e-9 of the largest entry (about 3 kg m^2).
        for (arm, q) in cases() {
            let (mut world, model) = free_arm_at(&arm, &q);
            world.step();
            let rapier = rapier_mass_matrix(&world);
            let ours = model.mass_matrix(&q).unwrap();
            let scale = ours.amax();
            assert!(
                (&rapier - &ours).amax() < 1e-9 * scale,
                "at {q:?}: Rapier {rapier} against {ours}"
            );
        }
    }

    #[test]
    fn the_believed_gravity_and_a_free_fall_step_are_rapiers() {
        // From rest Rapier's first step accelerates the free arm by
        // M^-1 (-g): its generalized acceleration, and the velocity it then
        // has (dt times that), against the model's gravity torques and mass
        // matrix. 1e-9 relative: round-off of a 6 x 6 solve.
        for (arm, q) in cases() {
            let (mut world, model) = free_arm_at(&arm, &q);
            world.step();
            let multibody = world.multibody();
            let acceleration = in_chain_order(&world, multibody.generalized_acceleration());
            let velocity = in_chain_order(&world, multibody.generalized_velocity());
            let mass = model.mass_matrix(&q).unwrap();
            let gravity = model.gravity_torques(&q).unwrap();
            let expected = -mass.clone().lu().solve(&gravity).expect("M is invertible");
            let scale = expected.amax();
            assert!(
                (&acceleration - &expected).amax() < 1e-9 * scale,
                "at {q:?}: Rapier's acceleration {acceleration} against {expected}"
            );
            let dt = settings().dt_s;
            assert!(
                (&velocity - &expected * dt).amax() < 1e-9 * scale * dt,
                "at {q:?}: Rapier's velocity {velocity} against {}",
                &expected * dt
            );
            // The torques that hold the arm, read back through Rapier's own mass.
            let held = -(rapier_mass_matrix(&world) * &acceleration);
            assert!(
                (&held - &gravity).amax() < 1e-9 * gravity.amax(),
                "at {q:?}: {held} against {gravity}"
            );
        }
    }

    #[test]
    fn a_tool_in_the_urdf_is_the_models_payload() {
        // The tool's inertia read from the URDF and moved into the flange frame
        // by hand, as `with_payload` takes it, against the model built from the
        // URDF with the tool.
        let [(plain, chain), (tooled, tooled_chain), _] = <[_; 3]>::try_from(arms()).unwrap();
        let tool = tooled.link_index("tool").unwrap();
        let inertial = tooled.links[tool].inertial.clone().unwrap();
        let in_flange = tooled.joints[tooled.links[tool].parent_joint.unwrap()]
            .origin
            .isometry()
            * inertial.origin.isometry();
        let payload =
            servo_dynamics::Inertia::new("tool", inertial.mass, Vector3::zeros(), inertial.inertia)
                .unwrap()
                .to_parent(&in_flange);
        let by_payload = chain
            .dynamics(&plain, gravity())
            .unwrap()
            .with_payload(&payload);
        let by_urdf = tooled_chain.dynamics(&tooled, gravity()).unwrap();
        for q in POSES {
            let (a, b) = (
                by_payload.mass_matrix(&q).unwrap(),
                by_urdf.mass_matrix(&q).unwrap(),
            );
            assert!((&a - &b).amax() < 1e-12 * a.amax(), "{a} against {b}");
            let (a, b) = (
                by_payload.gravity_torques(&q).unwrap(),
                by_urdf.gravity_torques(&q).unwrap(),
            );
            assert!((&a - &b).amax() < 1e-12 * a.amax(), "{a} against {b}");
        }
    }

    #[test]
    fn applied_joint_torques_reach_each_joint_alone() {
        // From rest, torques tau on the free arm accelerate it by
        // M^-1 (tau - g): each body-torque pair reaches only its own joint's
        // coordinate. Torques of 1-10 N m, 1e-9 relative as above.
        for (arm, q) in cases() {
            let (mut world, model) = free_arm_at(&arm, &q);
            // None on a prismatic joint: the torque interface refuses them.
            let mut torques = [8.0, -10.0, 6.0, 2.5, -1.5, 1.0];
            for (k, joint) in arm.1.chain.joints().iter().enumerate() {
                if joint.kind == servo_kinematics::JointKind::Prismatic {
                    torques[k] = 0.0;
                }
            }
            let tau = nalgebra::DVector::from_column_slice(&torques[..q.len()]);
            world.apply_joint_torques(tau.as_slice());
            world.step();
            let multibody = world.multibody();
            let acceleration = in_chain_order(&world, multibody.generalized_acceleration());
            let mass = model.mass_matrix(&q).unwrap();
            let expected = mass
                .lu()
                .solve(&(&tau - model.gravity_torques(&q).unwrap()))
                .unwrap();
            assert!(
                (&acceleration - &expected).amax() < 1e-9 * expected.amax(),
                "at {q:?}: {acceleration} against {expected}"
            );
        }
    }

    #[test]
    fn a_payload_weighs_on_the_simulated_arm_as_on_the_model() {
        // 3 kg 10 cm beyond the flange: Rapier's free fall from rest against
        // the model carrying the same point mass.
        let payload = Payload {
            mass_kg: 3.0,
            offset_m: Vector3::new(0.0, 0.02, 0.1),
        };
        let (robot, chain) = arm();
        for q in POSES {
            let mut world = world_with(&robot, &chain, &q, &plate(), settings(), Some(&payload));
            free_joints(&mut world);
            world.step();
            let multibody = world.multibody();
            let acceleration = in_chain_order(&world, multibody.generalized_acceleration());
            let model = chain.dynamics(&robot, gravity()).unwrap().with_payload(
                &servo_dynamics::Inertia::point(payload.mass_kg, payload.offset_m),
            );
            let expected = -model
                .mass_matrix(&q)
                .unwrap()
                .lu()
                .solve(&model.gravity_torques(&q).unwrap())
                .unwrap();
            assert!(
                (&acceleration - &expected).amax() < 1e-9 * expected.amax(),
                "at {q:?}: {acceleration} against {expected}"
            );
        }
    }
}
