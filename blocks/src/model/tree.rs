//! The kinematic tree of a floating-base robot: bodies, movable joints and named frames.
//!
//! Built from a URDF by [`Model::from_urdf_file`] (see [`crate::model::urdf`]). Indexing follows
//! Featherstone, *Rigid Body Dynamics Algorithms* (2008), section 4.1.2 ("regular numbering"):
//! body 0 is the floating base (the URDF root link), every other body `i` is moved by exactly one
//! movable joint and its parent body has a smaller index. Movable joint `k` moves body `k + 1`;
//! its angle is `q.joints[k]` and its rate is entry `6 + k` of a generalized velocity.
//! Links attached by fixed joints are merged into the body they hang from (their inertia is
//! added to it), but every URDF link stays a named [`Frame`].

use super::error::ModelError;
use super::spatial::SpatialInertia;
use nalgebra::{Isometry3, Matrix3, Unit, Vector3};

/// Index of a rigid body (0 = floating base).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct BodyId(pub(crate) usize);

/// Index of a movable joint (0..n in parent-before-child order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct JointId(pub(crate) usize);

/// Index of a named frame (one per URDF link, parent-before-child order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct FrameId(pub(crate) usize);

impl BodyId {
    /// The floating base.
    pub const BASE: BodyId = BodyId(0);

    /// Position in [`Model::bodies`].
    pub fn index(self) -> usize {
        self.0
    }
}

impl JointId {
    /// Position in [`Model::joints`] and in `Configuration::joints`.
    pub fn index(self) -> usize {
        self.0
    }

    /// Entry of this joint's rate in a generalized velocity/force vector (`6 + index`).
    pub fn v_index(self) -> usize {
        6 + self.0
    }
}

impl FrameId {
    /// Position in [`Model::frames`].
    pub fn index(self) -> usize {
        self.0
    }
}

/// Kind of a movable joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about `axis`, bounded by the position limits.
    Revolute,
    /// Rotation about `axis`, unbounded (`lower = -∞`, `upper = +∞`).
    Continuous,
    /// Translation along `axis`.
    Prismatic,
}

/// Joint limits from the URDF `<limit>` element (joint side units: rad, rad/s, N m, or m,
/// m/s, N for prismatic joints).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lower position limit.
    pub lower: f64,
    /// Upper position limit.
    pub upper: f64,
    /// Maximal speed (magnitude).
    pub velocity: f64,
    /// Maximal effort (magnitude).
    pub effort: f64,
}

/// A movable joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// Unit axis in the joint (= child link) frame.
    pub axis: Unit<Vector3<f64>>,
    /// Limits.
    pub limits: JointLimits,
    /// URDF `<origin>`: the joint frame in the parent link's frame at zero joint position.
    pub origin: Isometry3<f64>,
    /// The body this joint moves (`BodyId(index + 1)`).
    pub body: BodyId,
    /// The body of the parent link.
    pub parent_body: BodyId,
    /// The parent link's frame.
    pub parent_link: FrameId,
    /// The child link's frame (its origin is the joint frame).
    pub child_link: FrameId,
}

/// A rigid body: a URDF link moved by a movable joint (or the root), plus every link attached
/// to it by fixed joints.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// Name of the URDF link that defines the body frame.
    pub name: String,
    /// Parent body (`None` for the floating base).
    pub parent: Option<BodyId>,
    /// The joint that moves this body (`None` for the floating base).
    pub joint: Option<JointId>,
    /// Inertia of the body and all links merged into it, about the body frame origin, in body
    /// coordinates.
    pub inertia: SpatialInertia,
    /// The joint frame in the parent body frame at zero joint position ("X_tree", RBDA
    /// section 4.2); identity for the base.
    pub tree_pose: Isometry3<f64>,
    pub(crate) tree_rot: Matrix3<f64>,
    pub(crate) tree_pos: Vector3<f64>,
}

/// A named frame: a URDF link's frame, fixed on a body.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// URDF link name.
    pub name: String,
    /// The body the frame is fixed to.
    pub body: BodyId,
    /// Pose of the frame in the body frame.
    pub placement: Isometry3<f64>,
    /// Mass of this link alone (0 for massless frames such as contact points).
    pub link_mass: f64,
}

/// A fixed URDF joint, kept for reference (its child link is a [`Frame`]).
#[derive(Clone, Debug, PartialEq)]
pub struct FixedJoint {
    /// URDF joint name.
    pub name: String,
    /// Parent link frame.
    pub parent_link: FrameId,
    /// Child link frame.
    pub child_link: FrameId,
    /// URDF `<origin>`.
    pub origin: Isometry3<f64>,
}

/// A floating-base multibody model (see the module doc for the indexing).
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) source: String,
    pub(crate) bodies: Vec<Body>,
    pub(crate) joints: Vec<Joint>,
    pub(crate) frames: Vec<Frame>,
    pub(crate) fixed_joints: Vec<FixedJoint>,
    pub(crate) total_mass: f64,
}

impl Model {
    /// The URDF robot name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Where the model came from (file path or the name given to `from_urdf_str`).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Number of movable joints `n`.
    pub fn n_joints(&self) -> usize {
        self.joints.len()
    }

    /// Size of a generalized velocity, `6 + n` (base twist + joint rates).
    pub fn nv(&self) -> usize {
        6 + self.joints.len()
    }

    /// Bodies, base first, parents before children.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// Movable joints; joint `k` moves body `k + 1`.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// All frames (one per URDF link), parents before children.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    /// The fixed joints of the URDF.
    pub fn fixed_joints(&self) -> &[FixedJoint] {
        &self.fixed_joints
    }

    /// A body.
    pub fn body(&self, id: BodyId) -> &Body {
        &self.bodies[id.0]
    }

    /// A joint.
    pub fn joint(&self, id: JointId) -> &Joint {
        &self.joints[id.0]
    }

    /// A frame.
    pub fn frame(&self, id: FrameId) -> &Frame {
        &self.frames[id.0]
    }

    /// Sum of all link masses \[kg\].
    pub fn total_mass(&self) -> f64 {
        self.total_mass
    }

    /// Looks a joint up by name (do it once, then use the index on hot paths).
    pub fn joint_id(&self, name: &str) -> Result<JointId, ModelError> {
        self.joints.iter().position(|j| j.name == name).map(JointId).ok_or_else(|| ModelError::UnknownJoint {
            model: self.name.clone(),
            name: name.to_string(),
            hint: did_you_mean(name, self.joints.iter().map(|j| j.name.as_str())),
        })
    }

    /// Looks a frame (URDF link) up by name (do it once, then use the index on hot paths).
    pub fn frame_id(&self, name: &str) -> Result<FrameId, ModelError> {
        self.frames.iter().position(|f| f.name == name).map(FrameId).ok_or_else(|| ModelError::UnknownFrame {
            model: self.name.clone(),
            name: name.to_string(),
            hint: did_you_mean(name, self.frames.iter().map(|f| f.name.as_str())),
        })
    }

    /// Looks up several joints by name, in the given order.
    pub fn joint_ids(&self, names: &[&str]) -> Result<Vec<JointId>, ModelError> {
        names.iter().map(|n| self.joint_id(n)).collect()
    }

    /// Whether joint `j` lies on the path from the base to body `b` (i.e. moves `b`).
    pub fn joint_moves_body(&self, j: JointId, b: BodyId) -> bool {
        let target = j.0 + 1;
        let mut i = b.0;
        while i != 0 {
            if i == target {
                return true;
            }
            i = self.parent_index(i);
        }
        false
    }

    /// Parent body index of body `i >= 1` (0 for the base itself).
    #[inline]
    pub(crate) fn parent_index(&self, i: usize) -> usize {
        self.bodies[i].parent.map_or(0, |p| p.0)
    }
}

/// Levenshtein distance, for did-you-mean hints.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.chars().enumerate() {
        cur[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

fn did_you_mean<'a>(name: &str, candidates: impl Iterator<Item = &'a str>) -> String {
    let best = candidates.map(|c| (edit_distance(name, c), c)).min_by_key(|(d, _)| *d);
    match best {
        Some((d, c)) if d <= 3.max(name.len() / 3) => format!(" (did you mean `{c}`?)"),
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_and_hint() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(did_you_mean("l_kne", ["l_knee", "r_knee"].into_iter()), " (did you mean `l_knee`?)");
        assert_eq!(did_you_mean("xyzzy_long_name", ["a"].into_iter()), "");
    }
}
