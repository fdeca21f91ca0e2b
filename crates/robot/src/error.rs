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
    /// What is wrong, boxed: the variants carry several names each, and an
    /// error that stays one pointer wide keeps every `Result<_, RobotError>`
    /// (and the errors that wrap it) small.
    pub kind: Box<RobotErrorKind>,
}

impl RobotError {
    /// The error `kind` in `file`.
    pub fn new(file: impl Into<PathBuf>, kind: RobotErrorKind) -> RobotError {
        RobotError {
            file: file.into(),
            kind: Box::new(kind),
        }
    }
}

/// What is wrong; every variant names the element.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RobotErrorKind {
    /// The file cannot be read.
    #[error("cannot read the file: {0}")]
    Read(#[source] std::io::Error),
    /// The description (the file, or what `xacro` printed) is larger than
    /// [`crate::MAX_ROBOT_FILE_BYTES`].
    #[error("{what} is larger than {limit_bytes} bytes ({} MiB), the limit on a robot description; check that the path names a URDF (descriptions are kilobytes; meshes belong in their own files)", limit_bytes >> 20)]
    TooLarge {
        /// `the file` or `xacro's output`.
        what: &'static str,
        /// The limit, bytes.
        limit_bytes: u64,
    },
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
    DuplicateLink {
        /// The repeated name.
        link: String,
    },
    /// Two joints share a name.
    #[error("joint `{joint}` is defined twice; joint names must be unique")]
    DuplicateJoint {
        /// The repeated name.
        joint: String,
    },
    /// A joint's parent or child is not a link of the file.
    #[error("joint `{joint}`: {role} link `{link}` is not defined; add <link name=\"{link}\"/> or fix the name")]
    UndefinedLink {
        /// The joint that names it.
        joint: String,
        /// `parent` or `child`.
        role: &'static str,
        /// The name that is not defined.
        link: String,
    },
    /// A joint connects a link to itself.
    #[error("joint `{joint}` has link `{link}` as both parent and child")]
    SelfJoint {
        /// The joint.
        joint: String,
        /// Its parent and child.
        link: String,
    },
    /// A link is the child of two joints (a URDF is a tree).
    #[error("link `{link}` is the child of both joint `{first}` and joint `{second}`; a URDF must be a tree")]
    TwoParents {
        /// The link.
        link: String,
        /// The first joint, in file order, with it as child.
        first: String,
        /// The second one.
        second: String,
    },
    /// No link or several links are no joint's child.
    #[error("the robot must have exactly one root link (a link that is no joint's child); found {}", list_or_none(.roots))]
    Roots {
        /// The links that are no joint's child (none, or several).
        roots: Vec<String>,
    },
    /// Links that cannot be reached from the root: they form a cycle.
    #[error("links {} form a cycle of joints and cannot be reached from the root `{root}`", .links.join(", "))]
    Cycle {
        /// The root the tree was walked from.
        root: String,
        /// The links not reached.
        links: Vec<String>,
    },
    /// A number that must be finite is not.
    #[error("{element}: {what} is {value}; it must be a finite number")]
    NonFinite {
        /// The element, e.g. ``joint `elbow` <origin>``.
        element: String,
        /// The attribute, e.g. `xyz`.
        what: &'static str,
        /// The offending number.
        value: f64,
    },
    /// A movable joint's axis is zero or non-finite.
    #[error(
        "joint `{joint}` has axis {axis:?}; a {joint_type} joint needs a finite, non-zero axis"
    )]
    BadAxis {
        /// The joint.
        joint: String,
        /// Its URDF type.
        joint_type: &'static str,
        /// The axis as written.
        axis: [f64; 3],
    },
    /// A revolute or prismatic joint without `<limit>` (URDF requires one).
    #[error("joint `{joint}` is {joint_type} but has no <limit>; add <limit lower=\"..\" upper=\"..\" effort=\"..\" velocity=\"..\"/> (or make it continuous)")]
    MissingLimit {
        /// The joint.
        joint: String,
        /// `revolute` or `prismatic`.
        joint_type: &'static str,
    },
    /// A limit outside its domain.
    #[error("joint `{joint}`: limit {field} = {value}; expected {expected}")]
    BadLimit {
        /// The joint.
        joint: String,
        /// The attribute: `lower`, `upper`, `velocity` or `effort`.
        field: &'static str,
        /// The value written, in the joint's unit.
        value: f64,
        /// The domain it must lie in.
        expected: &'static str,
    },
    /// `lower > upper`.
    #[error("joint `{joint}`: lower limit {lower} is above upper limit {upper}; swap them")]
    InvertedLimits {
        /// The joint.
        joint: String,
        /// The lower limit as written.
        lower: f64,
        /// The upper limit as written.
        upper: f64,
    },
    /// `<mimic joint>` names no joint of the file.
    #[error("joint `{joint}` mimics joint `{target}`, which is not defined")]
    UndefinedMimicTarget {
        /// The mimic joint.
        joint: String,
        /// The joint name it mimics, not defined.
        target: String,
    },
    /// A negative mass or an asymmetric, non-finite inertia.
    #[error("link `{link}`: <inertial> {what}")]
    BadInertial {
        /// The link.
        link: String,
        /// What is wrong with its mass or inertia.
        what: String,
    },
    /// A primitive with a zero, negative or non-finite dimension.
    #[error("link `{link}`, {element}: {what}")]
    BadGeometry {
        /// The link.
        link: String,
        /// The element, e.g. `<visual> 0`.
        element: String,
        /// Which dimension, and its value.
        what: String,
    },
    /// A mesh that could not be found or loaded while meshes are required
    /// ([`crate::MeshLoading::Required`]).
    #[error("link `{link}`, {element}: mesh `{filename}`: {reason}")]
    Mesh {
        /// The link.
        link: String,
        /// The element, e.g. `<collision> 0`.
        element: String,
        /// The `filename` attribute as written.
        filename: String,
        /// Not found where (the places searched), or why it did not load.
        reason: String,
    },
    /// A link named for a chain is not in the file.
    #[error("{role} link `{link}` is not defined; links: {}", .available.join(", "))]
    UnknownChainLink {
        /// `base` or `tip`.
        role: &'static str,
        /// The name asked for.
        link: String,
        /// Every link of the file.
        available: Vec<String>,
    },
    /// The tip is not in the subtree of the base.
    #[error("tip link `{tip}` is not below base link `{base}`; pick a tip among the links below the base (leaves: {})", .leaves.join(", "))]
    TipNotBelowBase {
        /// The base link.
        base: String,
        /// The tip link asked for.
        tip: String,
        /// The leaves below the base (candidate tips).
        leaves: Vec<String>,
    },
    /// No tip given and the base has several leaves below it.
    #[error("base link `{base}` has several leaves below it ({}); choose one as the tip", .leaves.join(", "))]
    SeveralLeaves {
        /// The base link.
        base: String,
        /// The leaves below it.
        leaves: Vec<String>,
    },
    /// A joint type that a serial chain cannot represent lies between base and tip.
    #[error("joint `{joint}` between `{base}` and `{tip}` is {joint_type}; a serial chain takes revolute, continuous, prismatic and fixed joints")]
    UnsupportedJointInChain {
        /// The joint.
        joint: String,
        /// Its URDF type.
        joint_type: &'static str,
        /// The chain's base link.
        base: String,
        /// The chain's tip link.
        tip: String,
    },
    /// A mimic joint lies between base and tip.
    #[error("joint `{joint}` between `{base}` and `{tip}` mimics joint `{target}`; a chain joint must be independent (pick a tip above it or drop the <mimic>)")]
    MimicInChain {
        /// The mimic joint.
        joint: String,
        /// The joint it mimics.
        target: String,
        /// The chain's base link.
        base: String,
        /// The chain's tip link.
        tip: String,
    },
    /// The kinematics crate rejected the chain (names the joint).
    #[error("chain from `{base}` to `{tip}`: {source}")]
    Chain {
        /// The chain's base link.
        base: String,
        /// The chain's tip link.
        tip: String,
        /// What the kinematics crate refused.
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
