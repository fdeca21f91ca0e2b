//! Robot description files: the one crate of servo25d that reads them.
//!
//! [`Robot::from_file`] reads a URDF (through urdf-rs 0.10), or a
//! `.xacro` file expanded by the `xacro` program on PATH (ROS's, or `pip
//! install xacro`) with [`LoadOptions::xacro_args`], validates it and returns the whole link tree: per-link
//! [`Inertial`]s, [`Visual`] and [`Collision`] geometry with [`Material`]s,
//! meshes resolved ([`LoadOptions`]: explicit package paths, then
//! `ROS_PACKAGE_PATH`, then `PREFIX/share` of each `AMENT_PREFIX_PATH` entry,
//! then the enclosing ROS package directory) and loaded
//! through mesh-loader (STL, COLLADA, OBJ), and every [`Joint`] with its type,
//! axis, origin, [`JointLimits`], [`JointDynamics`] and [`Mimic`]. This model is
//! what the simulator builds the physics from and what the recorder draws.
//!
//! [`Robot::chain`] extracts the serial chain between two links as a
//! [`servo_kinematics::SerialChain`], folding fixed joints;
//! [`Robot::link_groups`] groups the links into the rigid bodies the chain
//! moves, and [`RobotChain::dynamics`] builds the chain's
//! [`servo_dynamics::ChainDynamics`] from their inertials.
//! [`Robot::joint_transforms`] and [`Robot::link_poses`] give the tree's
//! transforms for a configuration (mimic joints driven by the joints they
//! mimic), and [`Link::appearance`] says what a viewer draws of a link.
//!
//! Elements urdf-rs does not model (`<gazebo>`, `<transmission>`, `<sensor>`,
//! `<calibration>`/`<safety_controller>` are parsed but unused) are ignored.
//!
//! Meshes: a mesh that cannot be found or read is a warning under
//! [`MeshLoading::BestEffort`] (the default: enough for kinematics) and an error
//! under [`MeshLoading::Required`] (for whoever needs the geometry).
//!
//! ```no_run
//! use servo_robot::{LoadOptions, MeshLoading, Robot};
//! let robot = Robot::from_file(
//!     "urdf/servo_arm.urdf",
//!     &LoadOptions::from_env().with_meshes(MeshLoading::Required),
//! )?;
//! let arm = robot.chain(None, None)?; // base_link -> flange
//! assert_eq!(arm.chain.dof(), 6);
//! # Ok::<(), servo_robot::RobotError>(())
//! ```

#![warn(missing_docs)]

mod appearance;
mod bodies;
mod chain;
mod error;
mod load;
mod mesh;
mod model;
mod options;
mod resolve;
mod xacro;

pub use appearance::{Appearance, DrawnFrom, DrawnShape, DEFAULT_LINK_RGBA};
pub use bodies::LinkGroups;
pub use chain::RobotChain;
pub use error::{RobotError, RobotErrorKind};
pub use load::RobotFormat;
pub use mesh::MAX_MESH_FILE_BYTES;
pub use model::{
    Collision, Geometry, Inertial, Joint, JointDynamics, JointLimits, JointType, Link, Material,
    MeshGeometry, Mimic, Origin, Robot, TriangleMesh, Visual,
};
pub use options::{LoadOptions, MeshLoading, MAX_ROBOT_FILE_BYTES};
