//! Errors of the robot model: loading a URDF, name look-ups and dimension checks.

use thiserror::Error;

/// Everything that can go wrong while building or using a [`crate::model::Model`].
///
/// Load errors name the URDF source (file path or the name given to
/// [`crate::model::Model::from_urdf_str`]) and the offending link or joint.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ModelError {
    /// The file could not be read.
    #[error("{file}: cannot read the URDF file: {message}")]
    Io {
        /// URDF source.
        file: String,
        /// The I/O error.
        message: String,
    },
    /// The text is not a URDF that urdf-rs can parse (XML syntax, a missing required
    /// attribute, a malformed number or vector).
    #[error("{file}: not a valid URDF document: {message}")]
    Parse {
        /// URDF source.
        file: String,
        /// The parser's message.
        message: String,
    },
    /// The document has no links.
    #[error("{file}: the robot has no links")]
    Empty {
        /// URDF source.
        file: String,
    },
    /// Two links or two joints share a name.
    #[error("{file}: duplicate {what} name `{name}`")]
    DuplicateName {
        /// URDF source.
        file: String,
        /// "link" or "joint".
        what: &'static str,
        /// The repeated name.
        name: String,
    },
    /// A joint names a parent or child link that does not exist.
    #[error("{file}: joint `{joint}`: unknown {role} link `{link}`")]
    UnknownLink {
        /// URDF source.
        file: String,
        /// The joint.
        joint: String,
        /// "parent" or "child".
        role: &'static str,
        /// The missing link name.
        link: String,
    },
    /// The links and joints do not form a tree (several roots, a link with several parents, a
    /// cycle).
    #[error("{file}: the links do not form a tree: {problem}")]
    NotATree {
        /// URDF source.
        file: String,
        /// What is wrong, naming the links/joints involved.
        problem: String,
    },
    /// A URDF joint type this model does not support (floating, planar, spherical, mimic).
    #[error("{file}: joint `{joint}`: unsupported joint type `{kind}` (supported: revolute, continuous, prismatic, fixed)")]
    UnsupportedJoint {
        /// URDF source.
        file: String,
        /// The joint.
        joint: String,
        /// The URDF type name.
        kind: String,
    },
    /// A joint's axis, origin or limits are invalid.
    #[error("{file}: joint `{joint}`: {problem}")]
    InvalidJoint {
        /// URDF source.
        file: String,
        /// The joint.
        joint: String,
        /// What is wrong and what was found.
        problem: String,
    },
    /// A link's mass is negative, not finite, or zero while the link has an inertia.
    #[error("{file}: link `{link}`: mass must be positive, found {mass} kg{note}")]
    NonPositiveMass {
        /// URDF source.
        file: String,
        /// The link.
        link: String,
        /// The mass found.
        mass: f64,
        /// Extra detail (may be empty).
        note: String,
    },
    /// A link's rotational inertia is not positive definite or violates the triangle inequality
    /// of principal moments (`I1 + I2 >= I3`), i.e. it is not the inertia of a physical body.
    #[error("{file}: link `{link}`: inertia is not physically consistent: {problem} (principal moments {moments:?} kg m^2)")]
    InvalidInertia {
        /// URDF source.
        file: String,
        /// The link.
        link: String,
        /// "not positive definite" or the violated triangle inequality.
        problem: String,
        /// Principal moments found.
        moments: [f64; 3],
    },
    /// A non-finite number in a link or joint.
    #[error("{file}: {what} `{name}`: {field} is not finite")]
    NonFinite {
        /// URDF source.
        file: String,
        /// "link" or "joint".
        what: &'static str,
        /// The element's name.
        name: String,
        /// Which attribute.
        field: &'static str,
    },
    /// A movable joint whose whole subtree is massless (the mass matrix would be singular).
    #[error("{file}: joint `{joint}` moves no mass (all links below it are massless); the mass matrix would be singular")]
    MasslessSubtree {
        /// URDF source.
        file: String,
        /// The joint.
        joint: String,
    },
    /// A joint name that the model does not have.
    #[error("model `{model}`: unknown joint `{name}`{hint}")]
    UnknownJoint {
        /// The model's name.
        model: String,
        /// The name asked for.
        name: String,
        /// A did-you-mean hint (may be empty).
        hint: String,
    },
    /// A frame (link) name that the model does not have.
    #[error("model `{model}`: unknown frame `{name}`{hint}")]
    UnknownFrame {
        /// The model's name.
        model: String,
        /// The name asked for.
        name: String,
        /// A did-you-mean hint (may be empty).
        hint: String,
    },
    /// A vector or matrix argument of the wrong size.
    #[error("{what}: expected {expected}, found {found}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Expected size (e.g. "30" or "6x30").
        expected: String,
        /// Found size.
        found: String,
    },
}
