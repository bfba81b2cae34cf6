//! Visualisation: blocks that turn robot state into messages that tools such as Foxglove
//! display natively.
//!
//! | file | what | block kind |
//! |---|---|---|
//! | [`frame_transforms`] | robot configuration → `foxglove.FrameTransforms` (one transform per URDF joint, plus world → base) | `FrameTransforms` |
//!
//! The message types in [`foxglove`] serialise to exactly the JSON of the official Foxglove
//! schemas (`foxglove-sdk/schemas/jsonschema`), field for field, and their
//! [`Signal::type_name`](gaitflow_framework::Signal::type_name) is the Foxglove schema name.

pub mod frame_transforms;

pub use frame_transforms::{FrameTransformsBlock, FrameTransformsParams, TransformTree};

/// Foxglove message types (JSON encoding of the Foxglove schemas).
pub mod foxglove {
    use gaitflow_framework::Signal;
    use serde::{Deserialize, Serialize};
    use serde_json::{Value as Json, json};
    use std::borrow::Cow;

    /// `time`: seconds and nanoseconds (`0 ≤ nsec < 10⁹`).
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
    pub struct Time {
        pub sec: u32,
        pub nsec: u32,
    }

    impl Time {
        /// From nanoseconds (seconds saturate at `u32::MAX`).
        pub fn from_nanos(ns: u64) -> Self {
            let sec = ns / 1_000_000_000;
            Time { sec: u32::try_from(sec).unwrap_or(u32::MAX), nsec: (ns % 1_000_000_000) as u32 }
        }
    }

    /// `foxglove.Vector3`.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct Vector3 {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }

    /// `foxglove.Quaternion` (default: identity).
    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
    pub struct Quaternion {
        pub x: f64,
        pub y: f64,
        pub z: f64,
        pub w: f64,
    }

    impl Default for Quaternion {
        fn default() -> Self {
            Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
        }
    }

    /// `foxglove.FrameTransform`: the pose of `child_frame_id` in `parent_frame_id`,
    /// `p_parent = translation + rotation · p_child`.
    ///
    /// `clone_from` reuses the frame-id strings' capacity (the derived one would allocate
    /// them anew), so copying into a value of the same shape allocates nothing.
    #[derive(Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct FrameTransform {
        pub timestamp: Time,
        pub parent_frame_id: String,
        pub child_frame_id: String,
        pub translation: Vector3,
        pub rotation: Quaternion,
    }

    impl Clone for FrameTransform {
        fn clone(&self) -> Self {
            let mut c = FrameTransform::default();
            c.clone_from(self);
            c
        }
        fn clone_from(&mut self, o: &Self) {
            let FrameTransform { timestamp, parent_frame_id, child_frame_id, translation, rotation } = o;
            self.timestamp = *timestamp;
            self.parent_frame_id.clone_from(parent_frame_id);
            self.child_frame_id.clone_from(child_frame_id);
            self.translation = *translation;
            self.rotation = *rotation;
        }
    }

    impl FrameTransform {
        /// The transform as a nalgebra isometry (parent ← child).
        pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
            let (t, r) = (&self.translation, &self.rotation);
            nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::new(t.x, t.y, t.z),
                nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z)),
            )
        }

        /// Sets translation and rotation from an isometry (parent ← child).
        pub fn set_isometry(&mut self, p: &nalgebra::Isometry3<f64>) {
            let (t, q) = (&p.translation.vector, &p.rotation);
            self.translation = Vector3 { x: t.x, y: t.y, z: t.z };
            self.rotation = Quaternion { x: q.i, y: q.j, z: q.k, w: q.w };
        }
    }

    /// `foxglove.FrameTransforms`: a batch of transforms.
    ///
    /// Holds a `Vec`: copying it (`clone_from`: across rate groups, into the real-time
    /// runner's recording frames) reuses the destination's capacity, element by element
    /// (see [`FrameTransform`]), so after the first copy of a given shape nothing allocates.
    #[derive(Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct FrameTransforms {
        pub transforms: Vec<FrameTransform>,
    }

    impl Clone for FrameTransforms {
        fn clone(&self) -> Self {
            FrameTransforms { transforms: self.transforms.clone() }
        }
        fn clone_from(&mut self, o: &Self) {
            // Vec::clone_from clones the common prefix element-wise with clone_from.
            self.transforms.clone_from(&o.transforms);
        }
    }

    impl FrameTransforms {
        /// The transform whose child is `child`, if any.
        pub fn find(&self, child: &str) -> Option<&FrameTransform> {
            self.transforms.iter().find(|t| t.child_frame_id == child)
        }
    }

    fn number(d: &str) -> Json {
        json!({"type": "number", "description": d})
    }

    /// JSON Schema of one `foxglove.FrameTransform` (as in the Foxglove SDK).
    pub fn frame_transform_schema() -> Json {
        json!({
            "title": "foxglove.FrameTransform",
            "description": "Pose of a child frame in its parent frame (translation, then rotation)",
            "type": "object",
            "properties": {
                "timestamp": {
                    "type": "object",
                    "title": "time",
                    "description": "Timestamp of the transform",
                    "properties": {
                        "sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
                    }
                },
                "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
                "child_frame_id": {"type": "string", "description": "Name of the child frame"},
                "translation": {
                    "title": "foxglove.Vector3",
                    "description": "Position of the child frame origin in the parent frame",
                    "type": "object",
                    "properties": {"x": number("x"), "y": number("y"), "z": number("z")},
                    "required": ["x", "y", "z"]
                },
                "rotation": {
                    "title": "foxglove.Quaternion",
                    "description": "Orientation of the child frame in the parent frame",
                    "type": "object",
                    "properties": {"x": number("x"), "y": number("y"), "z": number("z"), "w": number("w")},
                    "required": ["x", "y", "z", "w"]
                }
            },
            "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
        })
    }

    impl Signal for FrameTransforms {
        fn type_name() -> Cow<'static, str> {
            Cow::Borrowed("foxglove.FrameTransforms")
        }

        /// Recorded as Foxglove's message itself (`{"transforms": [...]}`), so its 3D panel
        /// reads it.
        fn bare_message() -> bool {
            true
        }

        fn schema() -> Json {
            json!({
                "title": "foxglove.FrameTransforms",
                "description": "An array of FrameTransform messages",
                "type": "object",
                "properties": {
                    "transforms": {
                        "type": "array",
                        "items": frame_transform_schema(),
                        "description": "Array of transforms"
                    }
                },
                "required": ["transforms"]
            })
        }
    }
}

/// Registers the visualisation block kinds and their signal types.
pub fn register(r: &mut gaitflow_framework::Registry) {
    r.add_signal::<foxglove::FrameTransforms>().add_signal::<nalgebra::Vector4<f64>>();
    r.add::<FrameTransformsBlock>();
}
