//! FrameTransforms: the pose of every URDF link as one `foxglove.FrameTransforms` message, so
//! that a recording plays back in Foxglove together with the robot's URDF (the 3D panel
//! matches the transforms' child frame ids to the URDF link names and composes the tree).
//!
//! One transform per URDF joint, `parent link → child link`, with the joint's current
//! transform `origin · motion(q_k)` — `motion` is the rotation by `q_k` about the joint axis
//! (revolute, continuous), the translation by `q_k` along it (prismatic) or the identity (fixed
//! joints: sole, IMU, FTS, contact points, ...) — plus `world_frame → base link` with the base
//! pose. The transforms follow the model's parent-before-child link order; composing them from
//! `world_frame` to a link gives the link's forward kinematics ([`crate::model::Kinematics`]).
//!
//! `links` restricts the emitted child frames: every listed link gets one transform from its
//! nearest listed ancestor (or from `world_frame` if it has none), composed along the chain, so
//! the emitted set is still a tree rooted at `world_frame`. Empty (the default): every link.
//!
//! Timestamp: the logical time of the step, `sec`/`nsec` of `cx.time_s()` computed in integer
//! nanoseconds, equal to the MCAP log time of the recorded message. The base orientation is
//! normalised. A non-finite input or a quaternion of norm < 1e-9 holds the transforms of the
//! last good input (the zero configuration before the first) with the new timestamp and raises
//! `fault`.
//!
//! Rate and allocation: the output holds a `Vec` (one entry per transform, 46 for LOLA), so run
//! the block in a slow rate group (50 Hz is plenty for viewing). `step()` updates the output
//! message in place through `cx.out`: the first step after build or reset (the runtime resets
//! the output to an empty message) fills the vector and its frame-id strings and allocates;
//! every later step only overwrites numbers and does not allocate. Recording a message, or
//! copying it to another rate group, is a copy of the `Vec` made by the runtime.
//!
//! Ports: inputs `base_position_m` (`Vector3<f64>`, base link origin in the world, m),
//! `base_orientation_xyzw` (`Vector4<f64>`, unit quaternion world ← base, order x, y, z, w),
//! `q` (`Vector24<f64>`, joint angles in URDF joint order of [`crate::model`], rad or m).
//! Outputs `transforms` (`foxglove.FrameTransforms`), `fault` (bool: input invalid, last good
//! transforms held).
//! Params: `urdf` (relative to the graph folder, default `robots/lola.urdf`), `world_frame`
//! (parent frame id of the base transform, default `world`; must not be a link name), `links`
//! (child link names to emit, default `[]` = all links including fixed frames).

use super::foxglove::{FrameTransform, FrameTransforms, Time};
use crate::local::JointVector;
use crate::model::{JointKind, Model};
use gaitflow_framework::prelude::*;
use gaitflow_framework::record::tick_ns;
use nalgebra::{Isometry3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3, Vector4};

/// Parameters of the frame-transform publisher (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrameTransformsParams {
    /// Robot model, relative to the graph folder.
    pub urdf: String,
    /// Parent frame id of the base transform.
    pub world_frame: String,
    /// Child links to emit (empty: all).
    pub links: Vec<String>,
}

impl Default for FrameTransformsParams {
    fn default() -> Self {
        FrameTransformsParams { urdf: "robots/lola.urdf".into(), world_frame: "world".into(), links: Vec::new() }
    }
}

/// How a link moves relative to its parent link.
#[derive(Debug, Clone)]
enum Motion {
    /// The root: its local transform is the base pose.
    Base,
    Fixed,
    Revolute {
        joint: usize,
        axis: Unit<Vector3<f64>>,
    },
    Prismatic {
        joint: usize,
        axis: Unit<Vector3<f64>>,
    },
}

#[derive(Debug, Clone)]
struct Edge {
    /// Parent link (frame index); `None` for the root.
    parent: Option<usize>,
    /// Joint origin in the parent link frame.
    origin: Isometry3<f64>,
    motion: Motion,
}

#[derive(Debug, Clone)]
struct Entry {
    /// Emitted child link (frame index).
    frame: usize,
    /// Emitted parent link; `None` = the world frame.
    anchor: Option<usize>,
    parent_id: String,
    child_id: String,
}

/// The link tree of a model with the current local transform of every link (parent link ←
/// link), and the list of transforms to emit (module doc). Plain Rust, no framework types.
#[derive(Debug, Clone)]
pub struct TransformTree {
    edges: Vec<Edge>,
    local: Vec<Isometry3<f64>>,
    entries: Vec<Entry>,
    n_joints: usize,
}

impl TransformTree {
    /// The tree of `model`, emitting `links` (empty: all) under `world_frame`.
    pub fn new(model: &Model, world_frame: &str, links: &[String]) -> Result<Self, String> {
        if world_frame.is_empty() {
            return Err("world_frame must not be empty".into());
        }
        let frames = model.frames();
        if frames.iter().any(|f| f.name == world_frame) {
            return Err(format!("world_frame {world_frame:?} is also a link of {}: pick another name", model.name()));
        }
        let mut edges: Vec<Edge> =
            (0..frames.len()).map(|_| Edge { parent: None, origin: Isometry3::identity(), motion: Motion::Fixed }).collect();
        for (k, j) in model.joints().iter().enumerate() {
            let motion = match j.kind {
                JointKind::Revolute | JointKind::Continuous => Motion::Revolute { joint: k, axis: j.axis },
                JointKind::Prismatic => Motion::Prismatic { joint: k, axis: j.axis },
            };
            edges[j.child_link.index()] = Edge { parent: Some(j.parent_link.index()), origin: j.origin, motion };
        }
        for j in model.fixed_joints() {
            edges[j.child_link.index()] = Edge { parent: Some(j.parent_link.index()), origin: j.origin, motion: Motion::Fixed };
        }
        let roots: Vec<usize> = (0..frames.len()).filter(|&i| edges[i].parent.is_none()).collect();
        if roots != [0] {
            return Err(format!("model {} must have exactly one root link (frame 0), found roots {roots:?}", model.name()));
        }
        edges[0].motion = Motion::Base;

        let mut selected = vec![links.is_empty(); frames.len()];
        for name in links {
            let f = model.frame_id(name).map_err(|e| format!("links: {e}"))?.index();
            if selected[f] {
                return Err(format!("links: {name:?} listed twice"));
            }
            selected[f] = true;
        }
        let mut entries = Vec::new();
        for (i, f) in frames.iter().enumerate() {
            if !selected[i] {
                continue;
            }
            let mut anchor = edges[i].parent;
            while let Some(a) = anchor
                && !selected[a]
            {
                anchor = edges[a].parent;
            }
            let parent_id = anchor.map_or_else(|| world_frame.to_string(), |a| frames[a].name.clone());
            entries.push(Entry { frame: i, anchor, parent_id, child_id: f.name.clone() });
        }
        let mut t = TransformTree { local: vec![Isometry3::identity(); frames.len()], edges, entries, n_joints: model.n_joints() };
        t.reset();
        Ok(t)
    }

    /// Back to the zero configuration (base at the world origin, upright, joints at 0).
    pub fn reset(&mut self) {
        for (l, e) in self.local.iter_mut().zip(&self.edges) {
            *l = e.origin;
        }
    }

    /// Number of transforms emitted.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True if nothing is emitted.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// `(parent_frame_id, child_frame_id)` of every emitted transform, in order.
    pub fn frame_ids(&self) -> impl Iterator<Item = (&str, &str)> {
        self.entries.iter().map(|e| (e.parent_id.as_str(), e.child_id.as_str()))
    }

    /// Sets the configuration: base position (world), base orientation quaternion world ← base
    /// as `(x, y, z, w)` (normalised here), joint positions in model joint order. On invalid
    /// input (wrong length, non-finite, quaternion norm < 1e-9) the previous transforms stay
    /// and the reason is returned. Does not allocate.
    pub fn update(&mut self, base_position: &Vector3<f64>, base_orientation_xyzw: &Vector4<f64>, q: &[f64]) -> Result<(), &'static str> {
        if q.len() != self.n_joints {
            return Err("joint vector has the wrong length");
        }
        if !(base_position.iter().chain(base_orientation_xyzw.iter()).chain(q).all(|x| x.is_finite())) {
            return Err("non-finite input");
        }
        let o = base_orientation_xyzw;
        let quat = Quaternion::new(o.w, o.x, o.y, o.z);
        let n = quat.norm();
        if n < 1e-9 {
            return Err("base orientation quaternion has norm < 1e-9");
        }
        let base = Isometry3::from_parts(Translation3::from(*base_position), UnitQuaternion::new_unchecked(quat / n));
        for (l, e) in self.local.iter_mut().zip(&self.edges) {
            *l = match &e.motion {
                Motion::Base => base,
                Motion::Fixed => e.origin,
                Motion::Revolute { joint, axis } => e.origin * UnitQuaternion::from_axis_angle(axis, q[*joint]),
                Motion::Prismatic { joint, axis } => e.origin * Translation3::from(axis.into_inner() * q[*joint]),
            };
        }
        Ok(())
    }

    /// Emitted transform `i`: the pose of its child link in its parent frame.
    pub fn transform(&self, i: usize) -> Isometry3<f64> {
        let e = &self.entries[i];
        let mut t = self.local[e.frame];
        let mut p = self.edges[e.frame].parent;
        while p != e.anchor {
            let Some(a) = p else { break };
            t = self.local[a] * t;
            p = self.edges[a].parent;
        }
        t
    }

    /// Writes the message in place with timestamp `stamp`: allocates only if `msg` does not
    /// hold these transforms yet (length or frame ids differ).
    pub fn write(&self, stamp: Time, msg: &mut FrameTransforms) {
        if msg.transforms.len() != self.entries.len() {
            msg.transforms.resize_with(self.entries.len(), FrameTransform::default);
        }
        for (i, (t, e)) in msg.transforms.iter_mut().zip(&self.entries).enumerate() {
            if t.parent_frame_id != e.parent_id {
                t.parent_frame_id.clone_from(&e.parent_id);
            }
            if t.child_frame_id != e.child_id {
                t.child_frame_id.clone_from(&e.child_id);
            }
            t.timestamp = stamp;
            t.set_isometry(&self.transform(i));
        }
    }

    /// A new message with timestamp `stamp`.
    pub fn message(&self, stamp: Time) -> FrameTransforms {
        let mut m = FrameTransforms::default();
        self.write(stamp, &mut m);
        m
    }
}

/// Block adapter of [`TransformTree`] (ports in the module doc).
pub struct FrameTransformsBlock {
    tree: TransformTree,
    base_rate_hz: u32,
    base_position: In<Vector3<f64>>,
    base_orientation: In<Vector4<f64>>,
    q: In<JointVector>,
    transforms: Out<FrameTransforms>,
    fault: Out<bool>,
}

impl BlockKind for FrameTransformsBlock {
    const KIND: &'static str = "FrameTransforms";
    const SOURCE: &'static str = include_str!("frame_transforms.rs");
    type Params = FrameTransformsParams;

    fn build(p: FrameTransformsParams, b: &mut Build<'_>) -> Result<Self, String> {
        let path = b.path(&p.urdf);
        let model = Model::from_urdf_file(&path).map_err(|e| e.to_string())?;
        if model.n_joints() != crate::local::NJ {
            return Err(format!(
                "FrameTransforms reads a {}-joint vector `q`, but {} has {} movable joints",
                crate::local::NJ,
                path.display(),
                model.n_joints()
            ));
        }
        let tree = TransformTree::new(&model, &p.world_frame, &p.links)?;
        Ok(FrameTransformsBlock {
            tree,
            base_rate_hz: b.base_rate_hz,
            base_position: b.input("base_position_m", "base link origin in the world, m"),
            base_orientation: b.input("base_orientation_xyzw", "unit quaternion world ← base, (x, y, z, w)"),
            q: b.input("q", "joint positions in URDF joint order, rad"),
            transforms: b.output("transforms", "foxglove.FrameTransforms: world → base and parent → child link of every joint"),
            fault: b.output("fault", "input invalid (non-finite, zero quaternion): last good transforms held"),
        })
    }
}

impl Block for FrameTransformsBlock {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let ok = self.tree.update(cx.get(&self.base_position), cx.get(&self.base_orientation), cx.get(&self.q).as_slice()).is_ok();
        let stamp = Time::from_nanos(tick_ns(cx.tick(), self.base_rate_hz));
        self.tree.write(stamp, cx.out(&self.transforms));
        cx.set(&self.fault, !ok);
        Ok(())
    }

    fn reset(&mut self) {
        self.tree.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).expect("lola.urdf")
    }

    #[test]
    fn one_transform_per_link_rooted_at_world() {
        let m = model();
        let t = TransformTree::new(&m, "world", &[]).expect("tree");
        assert_eq!(t.len(), m.frames().len());
        assert_eq!(t.len(), m.joints().len() + m.fixed_joints().len() + 1);
        let ids: Vec<_> = t.frame_ids().collect();
        assert_eq!(ids[0], ("world", m.frames()[0].name.as_str()));
        let j = &m.joints()[0];
        assert!(ids.contains(&(m.frame(j.parent_link).name.as_str(), m.frame(j.child_link).name.as_str())));
    }

    #[test]
    fn bad_params_are_named() {
        let m = model();
        let e = TransformTree::new(&m, "world", &["l_sloe".into()]).unwrap_err();
        assert!(e.contains("l_sloe"), "{e}");
        let e = TransformTree::new(&m, "l_sole", &[]).unwrap_err();
        assert!(e.contains("world_frame"), "{e}");
        let e = TransformTree::new(&m, "world", &["l_sole".into(), "l_sole".into()]).unwrap_err();
        assert!(e.contains("twice"), "{e}");
    }

    #[test]
    fn invalid_input_holds_the_last_transforms() {
        let m = model();
        let mut t = TransformTree::new(&m, "world", &[]).expect("tree");
        let q = vec![0.1; m.n_joints()];
        t.update(&Vector3::new(1.0, 2.0, 3.0), &Vector4::new(0.0, 0.0, 0.0, 2.0), &q).expect("valid");
        let before = t.message(Time::default());
        assert_eq!(before.transforms[0].translation.z, 3.0);
        assert_eq!(before.transforms[0].rotation.w, 1.0);
        assert!(t.update(&Vector3::zeros(), &Vector4::zeros(), &q).is_err());
        let mut bad = q.clone();
        bad[3] = f64::NAN;
        assert!(t.update(&Vector3::zeros(), &Vector4::new(0.0, 0.0, 0.0, 1.0), &bad).is_err());
        assert_eq!(t.message(Time::default()), before);
    }
}
