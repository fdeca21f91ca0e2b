//! The rigid bodies a chain moves: the robot's links grouped below each chain
//! joint, and their inertia. The simulator builds one Rapier body per group
//! and a believed dynamics model ([`servo_dynamics::ChainDynamics`]) one body
//! per chain joint, from the same grouping.

use nalgebra::{Isometry3, Vector3};
use servo_dynamics::{ChainDynamics, DynamicsError, Inertia};

use crate::{Robot, RobotChain, RobotError, RobotErrorKind};

/// The robot's links grouped into rigid bodies: a new body below every chain
/// joint; fixed joints, and movable ones off the chain (held at zero), join
/// their parent's body. Body 0 holds the base.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkGroups {
    /// Per robot link: its body and its pose in the body's root link, or
    /// `None` for a link not below the base.
    pub body_of_link: Vec<Option<(usize, Isometry3<f64>)>>,
    /// Per body: its links with their poses in the body's root link, root first.
    pub groups: Vec<Vec<(usize, Isometry3<f64>)>>,
    /// Per body: the chain joint above it (`None` for the base's).
    pub group_joint: Vec<Option<usize>>,
}

impl Robot {
    /// The links below link `base` grouped into the bodies that the joints
    /// `chain` (indices into [`Robot::joints`]) move.
    pub fn link_groups(&self, base: usize, chain: &[usize]) -> LinkGroups {
        let mut body_of_link: Vec<Option<(usize, Isometry3<f64>)>> = vec![None; self.links.len()];
        let mut groups: Vec<Vec<(usize, Isometry3<f64>)>> =
            vec![vec![(base, Isometry3::identity())]];
        body_of_link[base] = Some((0, Isometry3::identity()));
        let mut stack = vec![base];
        let mut group_joint: Vec<Option<usize>> = vec![None];
        while let Some(link) = stack.pop() {
            let (group, offset) = body_of_link[link].expect("visited links are grouped");
            for &j in &self.links[link].child_joints {
                let joint = &self.joints[j];
                if chain.contains(&j) {
                    groups.push(vec![(joint.child, Isometry3::identity())]);
                    group_joint.push(Some(j));
                    body_of_link[joint.child] = Some((groups.len() - 1, Isometry3::identity()));
                } else {
                    let child_offset = offset * joint.origin.isometry();
                    groups[group].push((joint.child, child_offset));
                    body_of_link[joint.child] = Some((group, child_offset));
                }
                stack.push(joint.child);
            }
        }
        LinkGroups {
            body_of_link,
            groups,
            group_joint,
        }
    }
}

impl LinkGroups {
    /// The inertia of body `group`, in its root link's frame: its links'
    /// inertials summed.
    pub fn inertia(&self, robot: &Robot, group: usize) -> Result<Inertia, RobotError> {
        let mut total = Inertia::ZERO;
        for (link, offset) in &self.groups[group] {
            let link = &robot.links[*link];
            if let Some(inertial) = &link.inertial {
                let frame = offset * inertial.origin.isometry();
                let own = Inertia::new(
                    &link.name,
                    inertial.mass,
                    Vector3::zeros(),
                    inertial.inertia,
                )
                .map_err(|e| {
                    let what = match e {
                        DynamicsError::BadInertia { why, .. } => why,
                        other => other.to_string(),
                    };
                    let kind = RobotErrorKind::BadInertial {
                        link: link.name.clone(),
                        what,
                    };
                    RobotError::new(robot.source.clone(), kind)
                })?;
                total = total.plus(&own.to_parent(&frame));
            }
        }
        Ok(total)
    }
}

impl RobotChain {
    /// The chain's dynamics from `robot`'s inertials (the model the chain was
    /// extracted from), under `gravity` (m/s^2, in the base link's frame): one
    /// body per chain joint, everything that joint moves up to the next.
    /// Errors name a link whose inertia is not physical (a principal moment
    /// above the sum of the other two, which loading does not check).
    ///
    /// # Panics
    /// If `gravity` is not finite: a programming error (a scenario's gravity
    /// is validated).
    pub fn dynamics(
        &self,
        robot: &Robot,
        gravity: Vector3<f64>,
    ) -> Result<ChainDynamics, RobotError> {
        let base = robot
            .link_index(&self.base)
            .expect("the chain was extracted from this robot");
        let groups = robot.link_groups(base, &self.joints);
        let mut bodies = vec![Inertia::ZERO; self.joints.len()];
        for (group, joint) in groups.group_joint.iter().enumerate() {
            if let Some(joint) = joint {
                let index = self
                    .joints
                    .iter()
                    .position(|j| j == joint)
                    .expect("groups below chain joints");
                bodies[index] = groups.inertia(robot, group)?;
            }
        }
        Ok(ChainDynamics::new(self.chain.clone(), bodies, gravity)
            .expect("one body per chain joint, and finite gravity (see # Panics)"))
    }
}
