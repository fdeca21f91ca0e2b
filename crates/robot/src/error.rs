//! Errors of reading a robot file and of extracting a chain: each names the file,
//! the element and, where there is one, the fix.

use std::path::PathBuf;

use thiserror::Error;

/// A robot file that cannot be used as asked, and which file it was.
#[derive(Debug, Error)]
#[error("{}: {kind}", file.display())]
pub struct RobotError {
    /// The description file (or the name given to a string source).
    pub file: PathBuf,
    pub kind: RobotErrorKind,
}

/// What is wrong; every variant names the element.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RobotErrorKind {
    /// The file cannot be read.
    #[error("cannot read the file: {0}")]
    Read(#[source] std::io::Error),
    /// A `.xacro` file that the `xacro` program could not expand (or no
    /// `xacro` on PATH); the message says what to do.
    #[error("{0}")]
    Xacro(String),
    /// Not well-formed URDF (XML syntax, a missing required attribute, a number
    /// that does not parse); the message is urdf-rs's.
    #[error("not a valid URDF document: {0}")]
    Parse(String),
    /// The document has no `<link>`.
    #[error("the robot has no <link>; a URDF needs at least one link")]
    NoLinks,
    /// Two links share a name.
    #[error("link `{link}` is defined twice; link names must be unique")]
    DuplicateLink { link: String },
    /// Two joints share a name.
    #[error("joint `{joint}` is defined twice; joint names must be unique")]
    DuplicateJoint { joint: String },
    /// A joint's parent or child is not a link of the file.
    #[error("joint `{joint}`: {role} link `{link}` is not defined; add <link name=\"{link}\"/> or fix the name")]
    UndefinedLink {
        joint: String,
        role: &'static str,
        link: String,
    },
    /// A joint connects a link to itself.
    #[error("joint `{joint}` has link `{link}` as both parent and child")]
    SelfJoint { joint: String, link: String },
    /// A link is the child of two joints (a URDF is a tree).
    #[error("link `{link}` is the child of both joint `{first}` and joint `{second}`; a URDF must be a tree")]
    TwoParents {
        link: String,
        first: String,
        second: String,
    },
    /// No link or several links are no joint's child.
    #[error("the robot must have exactly one root link (a link that is no joint's child); found {}", list_or_none(.roots))]
    Roots { roots: Vec<String> },
    /// Links that cannot be reached from the root: they form a cycle.
    #[error("links {} form a cycle of joints and cannot be reached from the root `{root}`", .links.join(", "))]
    Cycle { root: String, links: Vec<String> },
    /// A number that must be finite is not.
    #[error("{element}: {what} is {value}; it must be a finite number")]
    NonFinite {
        element: String,
        what: &'static str,
        value: f64,
    },
    /// A movable joint's axis is zero or non-finite.
    #[error(
        "joint `{joint}` has axis {axis:?}; a {joint_type} joint needs a finite, non-zero axis"
    )]
    BadAxis {
        joint: String,
        joint_type: &'static str,
        axis: [f64; 3],
    },
    /// A revolute or prismatic joint without `<limit>` (URDF requires one).
    #[error("joint `{joint}` is {joint_type} but has no <limit>; add <limit lower=\"..\" upper=\"..\" effort=\"..\" velocity=\"..\"/> (or make it continuous)")]
    MissingLimit {
        joint: String,
        joint_type: &'static str,
    },
    /// A limit outside its domain.
    #[error("joint `{joint}`: limit {field} = {value}; expected {expected}")]
    BadLimit {
        joint: String,
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// `lower > upper`.
    #[error("joint `{joint}`: lower limit {lower} is above upper limit {upper}; swap them")]
    InvertedLimits {
        joint: String,
        lower: f64,
        upper: f64,
    },
    /// `<mimic joint>` names no joint of the file.
    #[error("joint `{joint}` mimics joint `{target}`, which is not defined")]
    UndefinedMimicTarget { joint: String, target: String },
    /// A negative mass or an asymmetric, non-finite inertia.
    #[error("link `{link}`: <inertial> {what}")]
    BadInertial { link: String, what: String },
    /// A primitive with a zero, negative or non-finite dimension.
    #[error("link `{link}`, {element}: {what}")]
    BadGeometry {
        link: String,
        element: String,
        what: String,
    },
    /// A mesh that could not be found or loaded while meshes are required
    /// ([`crate::MeshLoading::Required`]).
    #[error("link `{link}`, {element}: mesh `{filename}`: {reason}")]
    Mesh {
        link: String,
        element: String,
        filename: String,
        reason: String,
    },
    /// A link named for a chain is not in the file.
    #[error("{role} link `{link}` is not defined; links: {}", .available.join(", "))]
    UnknownChainLink {
        role: &'static str,
        link: String,
        available: Vec<String>,
    },
    /// The tip is not in the subtree of the base.
    #[error("tip link `{tip}` is not below base link `{base}`; pick a tip among the links below the base (leaves: {})", .leaves.join(", "))]
    TipNotBelowBase {
        base: String,
        tip: String,
        leaves: Vec<String>,
    },
    /// No tip given and the base has several leaves below it.
    #[error("base link `{base}` has several leaves below it ({}); choose one as the tip", .leaves.join(", "))]
    SeveralLeaves { base: String, leaves: Vec<String> },
    /// A joint type that a serial chain cannot represent lies between base and tip.
    #[error("joint `{joint}` between `{base}` and `{tip}` is {joint_type}; a serial chain takes revolute, continuous, prismatic and fixed joints")]
    UnsupportedJointInChain {
        joint: String,
        joint_type: &'static str,
        base: String,
        tip: String,
    },
    /// A mimic joint lies between base and tip.
    #[error("joint `{joint}` between `{base}` and `{tip}` mimics joint `{target}`; a chain joint must be independent (pick a tip above it or drop the <mimic>)")]
    MimicInChain {
        joint: String,
        target: String,
        base: String,
        tip: String,
    },
    /// The kinematics crate rejected the chain (names the joint).
    #[error("chain from `{base}` to `{tip}`: {source}")]
    Chain {
        base: String,
        tip: String,
        #[source]
        source: servo_kinematics::ChainError,
    },
}

fn list_or_none(names: &[String]) -> String {
    if names.is_empty() {
        "none (every link is a child: the joints form a cycle)".to_owned()
    } else {
        names.join(", ")
    }
}
