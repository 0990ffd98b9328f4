//! Errors of URDF parsing and of kinematics calls.

use thiserror::Error;

/// A URDF that cannot become a kinematic tree. Each variant names the offending element.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum UrdfError {
    /// The text is not a URDF that urdf-rs can read (bad XML, a missing required element or
    /// attribute, a value that is not a number); `message` is urdf-rs's description.
    #[error("URDF does not parse: {message}")]
    Parse {
        /// urdf-rs's description of the problem.
        message: String,
    },
    /// A joint's `type` is not a URDF joint type.
    #[error("joint '{joint}' has unknown type '{joint_type}'")]
    UnknownJointType {
        /// The joint's name.
        joint: String,
        /// The type attribute as written.
        joint_type: String,
    },
    /// A joint's type is valid URDF but not supported (floating, planar, spherical).
    #[error(
        "joint '{joint}' has type '{joint_type}'; supported types are revolute, continuous, prismatic and fixed"
    )]
    UnsupportedJointType {
        /// The joint's name.
        joint: String,
        /// The type attribute as written.
        joint_type: String,
    },
    /// A joint has no `<parent>` element.
    #[error("joint '{joint}' has no <parent> element")]
    MissingParent {
        /// The joint's name.
        joint: String,
    },
    /// A joint has no `<child>` element.
    #[error("joint '{joint}' has no <child> element")]
    MissingChild {
        /// The joint's name.
        joint: String,
    },
    /// A joint names a parent or child link that the URDF does not define.
    #[error("joint '{joint}' names {role} link '{link}', which the URDF does not define")]
    UnknownLink {
        /// The joint's name.
        joint: String,
        /// `"parent"` or `"child"`.
        role: &'static str,
        /// The undefined link name.
        link: String,
    },
    /// The URDF defines no link.
    #[error("the URDF defines no link")]
    NoLinks,
    /// Two links share a name.
    #[error("link '{link}' is defined twice")]
    DuplicateLink {
        /// The repeated name.
        link: String,
    },
    /// Two joints share a name.
    #[error("joint '{joint}' is defined twice")]
    DuplicateJoint {
        /// The repeated name.
        joint: String,
    },
    /// A link is the child of two joints.
    #[error("link '{link}' is the child of two joints, '{first}' and '{second}'")]
    MultipleParents {
        /// The link.
        link: String,
        /// The first joint naming it as child.
        first: String,
        /// The second joint naming it as child.
        second: String,
    },
    /// More than one link is no joint's child: the links do not form one tree.
    #[error("the URDF has two root links, '{first}' and '{second}'")]
    MultipleRoots {
        /// The first root link in file order.
        first: String,
        /// The second root link in file order.
        second: String,
    },
    /// The joints form a closed loop, so the link cannot be reached from a root.
    #[error("the joints form a cycle through link '{link}'")]
    Cycle {
        /// A link on (or hanging from) the cycle.
        link: String,
    },
    /// A number that must be finite is NaN or infinite (or a limit is NaN).
    #[error("{element} holds the non-finite value {value}")]
    NonFinite {
        /// Where the value sits, e.g. `joint 'knee' origin xyz`.
        element: String,
        /// The value.
        value: f64,
    },
    /// A movable joint's axis has zero length.
    #[error("joint '{joint}' has a zero axis")]
    ZeroAxis {
        /// The joint's name.
        joint: String,
    },
    /// A joint's lower position limit is above its upper one.
    #[error("joint '{joint}' has lower limit {lower} above upper limit {upper}")]
    InvertedLimits {
        /// The joint's name.
        joint: String,
        /// The lower limit.
        lower: f64,
        /// The upper limit.
        upper: f64,
    },
}

/// A kinematics call with arguments that do not fit the model.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum KinematicsError {
    /// The joint vector (or batch of them) has the wrong length.
    #[error("joint positions hold {got} values, expected {expected} ({batch} x {dof})")]
    JointCount {
        /// The number of values given.
        got: usize,
        /// The number expected for the batch.
        expected: usize,
        /// The batch size implied by the output buffer.
        batch: usize,
        /// Degrees of freedom of the model.
        dof: usize,
    },
    /// The output buffer does not hold whole results.
    #[error("output buffer holds {got} values, which is not a multiple of {per_item}")]
    OutputLength {
        /// The buffer length.
        got: usize,
        /// Values per configuration.
        per_item: usize,
    },
    /// A joint position is NaN or infinite.
    #[error("joint position {index} (flat index) is non-finite: {value}")]
    NonFiniteJoint {
        /// Flat index into the joint-position array.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A link name that the model does not have.
    #[error("the model has no link '{link}'")]
    UnknownLink {
        /// The name asked for.
        link: String,
    },
    /// A joint name that the model does not have among its movable joints.
    #[error("the model has no movable joint '{joint}'")]
    UnknownJoint {
        /// The name asked for.
        joint: String,
    },
    /// A point coordinate is NaN or infinite.
    #[error("point {index} on link '{link}' has a non-finite coordinate")]
    NonFinitePoint {
        /// Index of the point.
        index: usize,
        /// The link it is fixed to.
        link: String,
    },
}
