//! Loading a [`Model`] from URDF (parsed with urdf-rs 0.9.1).
//!
//! URDF conventions handled here (ROS URDF specification):
//! - `<origin xyz rpy>` of a joint is the pose of the joint frame (= child link frame at zero
//!   joint position) in the parent link frame; `rpy` is fixed-axis roll-pitch-yaw,
//!   `R = Rz(yaw) Ry(pitch) Rx(roll)`.
//! - `<axis>` is expressed in the joint frame; it is normalised here.
//! - `<inertial><origin>` places the CoM and the *inertial frame* in the link frame; the
//!   `<inertia>` tensor is about the CoM in the inertial frame, so it is rotated into the link
//!   frame as `R I Rᵀ` before use.
//! - Links without `<inertial>` are massless frames (contact points, sensors).
//!
//! Validation (every error names the source and the link/joint, see [`ModelError`]): unique
//! names, known parent/child links, exactly one root, one parent per link, no cycles, supported
//! joint types, finite numbers, a non-zero axis, `lower <= upper`, non-negative velocity and
//! effort limits (and a `<limit>` on revolute/prismatic joints), positive mass for links with an
//! inertia, positive-definite inertia satisfying the triangle inequality, and no movable joint
//! whose subtree is massless.

use super::error::ModelError;
use super::spatial::SpatialInertia;
use super::tree::{Body, BodyId, FixedJoint, Frame, FrameId, Joint, JointId, JointKind};
use super::tree::{JointLimits, Model};
use nalgebra::{Isometry3, Matrix3, Rotation3, SymmetricEigen, Translation3, Unit};
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::BTreeMap;
use std::path::Path;

impl Model {
    /// Loads a URDF file.
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::Io { file: file.clone(), message: e.to_string() })?;
        Model::from_urdf_str(&text, &file)
    }

    /// Builds a model from URDF text; `source` names it in error messages.
    pub fn from_urdf_str(text: &str, source: &str) -> Result<Model, ModelError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Parse { file: source.to_string(), message: e.to_string() })?;
        build(&robot, source)
    }
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let rot = Rotation3::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]);
    Isometry3::from_parts(Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]), UnitQuaternion::from_rotation_matrix(&rot))
}

fn finite_pose(p: &urdf_rs::Pose) -> bool {
    p.xyz.iter().chain(p.rpy.iter()).all(|x| x.is_finite())
}

/// Validated inertia of one link, in the link frame: `None` for a massless frame.
fn link_inertia(link: &urdf_rs::Link, file: &str) -> Result<Option<SpatialInertia>, ModelError> {
    let inl = &link.inertial;
    let m = inl.mass.value;
    let i = &inl.inertia;
    let comps = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
    let non_finite = |field| ModelError::NonFinite { file: file.to_string(), what: "link", name: link.name.clone(), field };
    if !m.is_finite() {
        return Err(non_finite("mass"));
    }
    if comps.iter().any(|x| !x.is_finite()) {
        return Err(non_finite("inertia"));
    }
    if !finite_pose(&inl.origin) {
        return Err(non_finite("inertial origin"));
    }
    let all_zero = comps.iter().all(|x| *x == 0.0);
    if m == 0.0 && all_zero {
        return Ok(None);
    }
    if m <= 0.0 {
        return Err(ModelError::NonPositiveMass {
            file: file.to_string(),
            link: link.name.clone(),
            mass: m,
            note: if m == 0.0 { " (the link has a non-zero inertia; omit <inertial> for a massless frame)".into() } else { String::new() },
        });
    }
    let i_inertial = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
    let eig = SymmetricEigen::new(i_inertial).eigenvalues;
    let mut pm = [eig[0], eig[1], eig[2]];
    pm.sort_by(f64::total_cmp);
    let bad = |problem: String| ModelError::InvalidInertia { file: file.to_string(), link: link.name.clone(), problem, moments: pm };
    if pm[0] <= 0.0 {
        return Err(bad("not positive definite".into()));
    }
    // Triangle inequality: the two smaller principal moments must add up to at least the
    // largest one (tolerance for rounding in the file).
    let tol = 1e-9 * (pm[0] + pm[1] + pm[2]);
    if pm[0] + pm[1] < pm[2] - tol {
        return Err(bad(format!("triangle inequality violated: {} + {} < {}", pm[0], pm[1], pm[2])));
    }
    let o = pose(&inl.origin);
    let r = o.rotation.to_rotation_matrix().into_inner();
    Ok(Some(SpatialInertia::from_com(m, o.translation.vector, r * i_inertial * r.transpose())))
}

/// Rigidly moves an inertia given in a link frame into the body frame, where the link frame
/// has pose `placement` in the body frame.
fn inertia_in_body(i_link: &SpatialInertia, placement: &Isometry3<f64>) -> SpatialInertia {
    let r = placement.rotation.to_rotation_matrix().into_inner();
    let c = placement * nalgebra::Point3::from(i_link.com());
    SpatialInertia::from_com(i_link.mass, c.coords, r * i_link.inertia_about_com() * r.transpose())
}

fn joint_kind(j: &urdf_rs::Joint, file: &str) -> Result<Option<JointKind>, ModelError> {
    use urdf_rs::JointType as T;
    let unsupported = |kind: &str| ModelError::UnsupportedJoint { file: file.to_string(), joint: j.name.clone(), kind: kind.to_string() };
    if j.mimic.is_some() {
        return Err(unsupported("mimic"));
    }
    match j.joint_type {
        T::Fixed => Ok(None),
        T::Revolute => Ok(Some(JointKind::Revolute)),
        T::Continuous => Ok(Some(JointKind::Continuous)),
        T::Prismatic => Ok(Some(JointKind::Prismatic)),
        T::Floating => Err(unsupported("floating")),
        T::Planar => Err(unsupported("planar")),
        T::Spherical => Err(unsupported("spherical")),
    }
}

fn joint_limits(j: &urdf_rs::Joint, kind: JointKind, file: &str) -> Result<JointLimits, ModelError> {
    let invalid = |problem: String| ModelError::InvalidJoint { file: file.to_string(), joint: j.name.clone(), problem };
    let l = &j.limit;
    if [l.lower, l.upper, l.velocity, l.effort].iter().any(|x| x.is_nan()) {
        return Err(invalid("a <limit> attribute is NaN".into()));
    }
    if l.velocity < 0.0 || l.effort < 0.0 {
        return Err(invalid(format!("velocity and effort limits must be >= 0, found velocity {} and effort {}", l.velocity, l.effort)));
    }
    // urdf-rs fills a missing <limit> with zeros; the URDF specification requires it for
    // revolute and prismatic joints.
    let missing = l.lower == 0.0 && l.upper == 0.0 && l.velocity == 0.0 && l.effort == 0.0;
    match kind {
        JointKind::Continuous => Ok(JointLimits {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            velocity: if missing { f64::INFINITY } else { l.velocity },
            effort: if missing { f64::INFINITY } else { l.effort },
        }),
        JointKind::Revolute | JointKind::Prismatic => {
            if missing {
                return Err(invalid("missing <limit> (required for revolute and prismatic joints)".into()));
            }
            if l.lower > l.upper {
                return Err(invalid(format!("lower limit {} is above upper limit {}", l.lower, l.upper)));
            }
            Ok(JointLimits { lower: l.lower, upper: l.upper, velocity: l.velocity, effort: l.effort })
        }
    }
}

fn build(robot: &urdf_rs::Robot, file: &str) -> Result<Model, ModelError> {
    let f = || file.to_string();
    if robot.links.is_empty() {
        return Err(ModelError::Empty { file: f() });
    }
    // Links by name (BTreeMap: deterministic, no hashing).
    let mut link_index = BTreeMap::new();
    for (i, l) in robot.links.iter().enumerate() {
        if link_index.insert(l.name.as_str(), i).is_some() {
            return Err(ModelError::DuplicateName { file: f(), what: "link", name: l.name.clone() });
        }
    }
    let inertias = robot.links.iter().map(|l| link_inertia(l, file)).collect::<Result<Vec<_>, _>>()?;

    // Joints: names, endpoints, types; parent joint of each link.
    let mut joint_names = BTreeMap::new();
    let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
    let mut kinds = Vec::with_capacity(robot.joints.len());
    let mut ends = Vec::with_capacity(robot.joints.len());
    for (ji, j) in robot.joints.iter().enumerate() {
        if joint_names.insert(j.name.as_str(), ji).is_some() {
            return Err(ModelError::DuplicateName { file: f(), what: "joint", name: j.name.clone() });
        }
        let lookup = |name: &str, role| {
            link_index.get(name).copied().ok_or_else(|| ModelError::UnknownLink {
                file: f(),
                joint: j.name.clone(),
                role,
                link: name.to_string(),
            })
        };
        let p = lookup(&j.parent.link, "parent")?;
        let c = lookup(&j.child.link, "child")?;
        if p == c {
            return Err(ModelError::NotATree {
                file: f(),
                problem: format!("joint `{}` connects link `{}` to itself", j.name, j.parent.link),
            });
        }
        if let Some(other) = parent_joint[c] {
            return Err(ModelError::NotATree {
                file: f(),
                problem: format!("link `{}` is the child of two joints, `{}` and `{}`", j.child.link, robot.joints[other].name, j.name),
            });
        }
        if !finite_pose(&j.origin) {
            return Err(ModelError::NonFinite { file: f(), what: "joint", name: j.name.clone(), field: "origin" });
        }
        let kind = joint_kind(j, file)?;
        parent_joint[c] = Some(ji);
        children[p].push(ji);
        kinds.push(kind);
        ends.push((p, c));
    }

    // Exactly one root.
    let roots: Vec<usize> = (0..robot.links.len()).filter(|&i| parent_joint[i].is_none()).collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(ModelError::NotATree { file: f(), problem: "every link has a parent joint, so the joints form a cycle".into() });
        }
        many => {
            let names: Vec<&str> = many.iter().map(|&i| robot.links[i].name.as_str()).collect();
            return Err(ModelError::NotATree {
                file: f(),
                problem: format!("{} root links (links without a parent joint): {}", names.len(), names.join(", ")),
            });
        }
    };

    // Depth-first, parent-before-child traversal in document order.
    let mut frame_of_link = vec![usize::MAX; robot.links.len()];
    let mut bodies: Vec<Body> = Vec::new();
    let mut joints: Vec<Joint> = Vec::new();
    let mut frames: Vec<Frame> = Vec::new();
    let mut fixed_joints: Vec<FixedJoint> = Vec::new();

    let add_link = |li: usize,
                    body: usize,
                    placement: Isometry3<f64>,
                    bodies: &mut Vec<Body>,
                    frames: &mut Vec<Frame>,
                    frame_of_link: &mut Vec<usize>| {
        let mass = inertias[li].map_or(0.0, |i| i.mass);
        if let Some(i) = &inertias[li] {
            bodies[body].inertia += inertia_in_body(i, &placement);
        }
        frame_of_link[li] = frames.len();
        frames.push(Frame { name: robot.links[li].name.clone(), body: BodyId(body), placement, link_mass: mass });
    };

    bodies.push(Body {
        name: robot.links[root].name.clone(),
        parent: None,
        joint: None,
        inertia: SpatialInertia::zero(),
        tree_pose: Isometry3::identity(),
        tree_rot: Matrix3::identity(),
        tree_pos: Vector3::zeros(),
    });
    add_link(root, 0, Isometry3::identity(), &mut bodies, &mut frames, &mut frame_of_link);
    let mut stack: Vec<usize> = children[root].iter().rev().copied().collect();
    while let Some(ji) = stack.pop() {
        let j = &robot.joints[ji];
        let (p_link, c_link) = ends[ji];
        let p_frame = frame_of_link[p_link];
        let p_body = frames[p_frame].body.0;
        let p_place = frames[p_frame].placement;
        let origin = pose(&j.origin);
        match kinds[ji] {
            None => {
                add_link(c_link, p_body, p_place * origin, &mut bodies, &mut frames, &mut frame_of_link);
                fixed_joints.push(FixedJoint {
                    name: j.name.clone(),
                    parent_link: FrameId(p_frame),
                    child_link: FrameId(frame_of_link[c_link]),
                    origin,
                });
            }
            Some(kind) => {
                let invalid = |problem: String| ModelError::InvalidJoint { file: f(), joint: j.name.clone(), problem };
                let a = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
                if !a.iter().all(|x| x.is_finite()) || a.norm() < 1e-9 {
                    return Err(invalid(format!("axis must be a finite non-zero vector, found [{} {} {}]", a.x, a.y, a.z)));
                }
                let limits = joint_limits(j, kind, file)?;
                let body = bodies.len();
                let tree_pose = p_place * origin;
                bodies.push(Body {
                    name: robot.links[c_link].name.clone(),
                    parent: Some(BodyId(p_body)),
                    joint: Some(JointId(joints.len())),
                    inertia: SpatialInertia::zero(),
                    tree_pose,
                    tree_rot: tree_pose.rotation.to_rotation_matrix().into_inner(),
                    tree_pos: tree_pose.translation.vector,
                });
                add_link(c_link, body, Isometry3::identity(), &mut bodies, &mut frames, &mut frame_of_link);
                joints.push(Joint {
                    name: j.name.clone(),
                    kind,
                    axis: Unit::new_normalize(a),
                    limits,
                    origin,
                    body: BodyId(body),
                    parent_body: BodyId(p_body),
                    parent_link: FrameId(p_frame),
                    child_link: FrameId(frame_of_link[c_link]),
                });
            }
        }
        stack.extend(children[c_link].iter().rev().copied());
    }

    // Links not reached from the root hang in a cycle.
    let unreached: Vec<&str> =
        (0..robot.links.len()).filter(|&i| frame_of_link[i] == usize::MAX).map(|i| robot.links[i].name.as_str()).collect();
    if !unreached.is_empty() {
        return Err(ModelError::NotATree {
            file: f(),
            problem: format!(
                "links not reachable from the root `{}` (they form a cycle): {}",
                robot.links[root].name,
                unreached.join(", ")
            ),
        });
    }

    // Subtree masses: every movable joint must move some mass.
    let mut subtree = vec![0.0; bodies.len()];
    for i in (0..bodies.len()).rev() {
        subtree[i] += bodies[i].inertia.mass;
        if let Some(p) = bodies[i].parent {
            subtree[p.0] += subtree[i];
        }
    }
    for (i, b) in bodies.iter().enumerate().skip(1) {
        if subtree[i] <= 0.0
            && let Some(j) = b.joint
        {
            return Err(ModelError::MasslessSubtree { file: f(), joint: joints[j.0].name.clone() });
        }
    }
    if subtree[0] <= 0.0 {
        return Err(ModelError::NonPositiveMass {
            file: f(),
            link: robot.links[root].name.clone(),
            mass: 0.0,
            note: " (the whole robot is massless)".into(),
        });
    }

    Ok(Model { name: robot.name.clone(), source: file.to_string(), bodies, joints, frames, fixed_joints, total_mass: subtree[0] })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::spatial::SpatialTransform;
    use crate::model::test_util::{TEST_URDF, testbot};

    fn err(urdf: &str) -> ModelError {
        Model::from_urdf_str(urdf, "bad.urdf").unwrap_err()
    }

    const LINK_A: &str = r#"<link name="a"><inertial><mass value="1"/>
        <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>"#;

    fn with_b(b_inertial: &str, joint: &str) -> String {
        format!(r#"<robot name="r">{LINK_A}<link name="b">{b_inertial}</link>{joint}</robot>"#)
    }

    const INERTIAL_OK: &str = r#"<inertial><mass value="1"/>
        <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#;

    fn joint_ab(kind: &str, extra: &str) -> String {
        format!(r#"<joint name="j" type="{kind}"><parent link="a"/><child link="b"/>{extra}</joint>"#)
    }

    const LIMIT: &str = r#"<limit lower="-1" upper="1" velocity="1" effort="1"/>"#;

    #[test]
    fn testbot_topology_and_indices() {
        let m = testbot();
        assert_eq!(m.name(), "testbot");
        assert_eq!(m.source(), "testbot.urdf");
        let names: Vec<_> = m.joints().iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, ["j1", "j2", "j3", "j4"]); // depth first, document order
        assert_eq!(m.bodies().len(), 5);
        assert_eq!(m.frames().len(), 7);
        assert_eq!(m.fixed_joints().len(), 2);
        for (k, j) in m.joints().iter().enumerate() {
            assert_eq!(j.body, BodyId(k + 1));
            assert_eq!(m.body(j.body).joint, Some(JointId(k)));
            assert!(j.parent_body.index() < j.body.index());
        }
        // l1b is merged into l1's body, and j2 hangs from it.
        let l1b = m.frame(m.frame_id("l1b").unwrap());
        assert_eq!(l1b.body, BodyId(1));
        assert_eq!(m.joint(m.joint_id("j2").unwrap()).parent_body, BodyId(1));
        assert_eq!(m.joint(m.joint_id("j4").unwrap()).parent_body, BodyId::BASE);
        assert_eq!(m.joint(m.joint_id("j2").unwrap()).kind, JointKind::Prismatic);
        let j4 = m.joint(m.joint_id("j4").unwrap());
        assert_eq!(j4.kind, JointKind::Continuous);
        assert_eq!(j4.limits.lower, f64::NEG_INFINITY);
        assert_eq!(j4.limits.velocity, f64::INFINITY);
        // The axis is normalised.
        let a = m.joint(JointId(0)).axis;
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!((a.into_inner() - Vector3::new(0.0, s, s)).norm() < 1e-15);
        let masses = 5.0 + 1.5 + 0.8 + 1.0 + 0.6 + 0.9;
        assert!((m.total_mass() - masses).abs() < 1e-12);
        assert!(m.joint_moves_body(JointId(0), BodyId(3)));
        assert!(!m.joint_moves_body(JointId(3), BodyId(3)));
    }

    #[test]
    fn rpy_is_fixed_axis_roll_pitch_yaw() {
        let m = testbot();
        // j1: rpy = (0.2, 0.1, -0.3) ⇒ R = Rz(-0.3) Ry(0.1) Rx(0.2).
        let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.2);
        let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.1);
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), -0.3);
        let expect = (rz * ry * rx).into_inner();
        let got = m.body(BodyId(1)).tree_pose.rotation.to_rotation_matrix().into_inner();
        assert!((got - expect).norm() < 1e-15);
        assert!((m.body(BodyId(1)).tree_pose.translation.vector - Vector3::new(0.1, 0.05, -0.1)).norm() < 1e-15);
    }

    #[test]
    fn inertial_origin_rotation_is_applied() {
        // A 90° yaw of the inertial frame swaps the x and y moments in the link frame.
        let urdf = r#"<robot name="r"><link name="a"><inertial>
            <origin xyz="0.1 0.2 0.3" rpy="0 0 1.5707963267948966"/><mass value="2"/>
            <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.025"/>
            </inertial></link></robot>"#;
        let m = Model::from_urdf_str(urdf, "r.urdf").unwrap();
        let i = m.bodies()[0].inertia;
        assert!((i.com() - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-15);
        let ic = i.inertia_about_com();
        let expect = Matrix3::from_diagonal(&Vector3::new(0.02, 0.01, 0.025));
        assert!((ic - expect).norm() < 1e-15, "{ic}");
        assert_eq!(i.mass, 2.0);
    }

    #[test]
    fn fixed_links_are_merged_with_the_spatial_inertia_sum() {
        // Body 1 = l1 + l1b (fixed at origin xyz 0 0.02 -0.3, rpy 0 0.4 0). Compare with the
        // 6×6 congruence Xᵀ I X of the l1b inertia in its own link frame.
        let m = testbot();
        let robot = urdf_rs::read_from_string(TEST_URDF).unwrap();
        let get = |n: &str| robot.links.iter().find(|l| l.name == n).unwrap();
        let i_l1 = link_inertia(get("l1"), "t").unwrap().unwrap();
        let i_l1b = link_inertia(get("l1b"), "t").unwrap().unwrap();
        let fixed = m.fixed_joints().iter().find(|j| j.name == "j1_fixed").unwrap();
        // X = l1b_X_l1 from the pose of l1b in l1.
        let x = SpatialTransform::from_pose(&fixed.origin).to_matrix();
        let expect = i_l1.to_matrix() + x.transpose() * i_l1b.to_matrix() * x;
        assert!((m.body(BodyId(1)).inertia.to_matrix() - expect).norm() < 1e-14);
        assert_eq!(m.frame(m.frame_id("l1b").unwrap()).placement, fixed.origin);
        assert_eq!(m.frame(m.frame_id("tip").unwrap()).link_mass, 0.0);
    }

    #[test]
    fn lookups_give_clear_errors() {
        let m = testbot();
        let e = m.joint_id("j5").unwrap_err();
        assert_eq!(e.to_string(), "model `testbot`: unknown joint `j5` (did you mean `j1`?)");
        let e = m.frame_id("tipp").unwrap_err();
        assert_eq!(e.to_string(), "model `testbot`: unknown frame `tipp` (did you mean `tip`?)");
        assert_eq!(m.joint_ids(&["j3", "j1"]).unwrap(), vec![JointId(2), JointId(0)]);
    }

    #[test]
    fn malformed_xml_and_missing_file() {
        let e = err(r#"<robot name="r"><link name="a">"#);
        assert!(matches!(e, ModelError::Parse { .. }), "{e}");
        assert!(e.to_string().starts_with("bad.urdf: not a valid URDF document"));
        let e = err(r#"<robot name="r"><link name="a"><inertial><mass value="x"/>
            <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link></robot>"#);
        assert!(matches!(e, ModelError::Parse { .. }), "{e}");
        let e = Model::from_urdf_file("/nonexistent/robot.urdf").unwrap_err();
        assert!(matches!(e, ModelError::Io { .. }));
        assert!(e.to_string().starts_with("/nonexistent/robot.urdf: cannot read"));
        assert!(matches!(err(r#"<robot name="r"></robot>"#), ModelError::Empty { .. }));
    }

    #[test]
    fn topology_errors_name_links_and_joints() {
        let e = err(&with_b(INERTIAL_OK, r#"<joint name="j" type="fixed"><parent link="nope"/><child link="b"/></joint>"#));
        assert_eq!(e.to_string(), "bad.urdf: joint `j`: unknown parent link `nope`");
        let e = err(&with_b(INERTIAL_OK, ""));
        assert_eq!(e.to_string(), "bad.urdf: the links do not form a tree: 2 root links (links without a parent joint): a, b");
        let two_parents = format!(
            r#"<robot name="r">{LINK_A}<link name="b"/><link name="c"/>
            <joint name="j1" type="fixed"><parent link="a"/><child link="c"/></joint>
            <joint name="j2" type="fixed"><parent link="b"/><child link="c"/></joint></robot>"#
        );
        let e = err(&two_parents);
        assert!(matches!(e, ModelError::NotATree { .. }));
        assert!(e.to_string().contains("link `c` is the child of two joints, `j1` and `j2`"));
        let cycle = format!(
            r#"<robot name="r">{LINK_A}<link name="b"/><link name="c"/>
            <joint name="j1" type="fixed"><parent link="b"/><child link="c"/></joint>
            <joint name="j2" type="fixed"><parent link="c"/><child link="b"/></joint></robot>"#
        );
        let e = err(&cycle);
        assert!(e.to_string().contains("links not reachable from the root `a` (they form a cycle): b, c"), "{e}");
        let e = err(&format!(r#"<robot name="r">{LINK_A}<link name="a"/></robot>"#));
        assert_eq!(e.to_string(), "bad.urdf: duplicate link name `a`");
        let dup_joint = format!(
            r#"<robot name="r">{LINK_A}<link name="b"/><link name="c"/>
            <joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>
            <joint name="j" type="fixed"><parent link="a"/><child link="c"/></joint></robot>"#
        );
        assert_eq!(err(&dup_joint).to_string(), "bad.urdf: duplicate joint name `j`");
        let self_loop = with_b(INERTIAL_OK, r#"<joint name="j" type="fixed"><parent link="b"/><child link="b"/></joint>"#);
        assert!(matches!(err(&self_loop), ModelError::NotATree { .. }));
    }

    #[test]
    fn mass_and_inertia_errors_name_the_link() {
        let neg = r#"<inertial><mass value="-1"/>
            <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#;
        let e = err(&with_b(neg, &joint_ab("fixed", "")));
        assert_eq!(e.to_string(), "bad.urdf: link `b`: mass must be positive, found -1 kg");
        let zero = r#"<inertial><mass value="0"/>
            <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#;
        let e = err(&with_b(zero, &joint_ab("fixed", "")));
        assert!(matches!(e, ModelError::NonPositiveMass { ref link, .. } if link == "b"));
        let not_pd = r#"<inertial><mass value="1"/>
            <inertia ixx="0.1" ixy="0.2" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#;
        let e = err(&with_b(not_pd, &joint_ab("fixed", "")));
        assert!(e.to_string().starts_with("bad.urdf: link `b`: inertia is not physically consistent: not positive definite"));
        let triangle = r#"<inertial><mass value="1"/>
            <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.05"/></inertial>"#;
        let e = err(&with_b(triangle, &joint_ab("fixed", "")));
        assert!(e.to_string().contains("triangle inequality violated: 0.01 + 0.01 < 0.05"), "{e}");
        let nan = r#"<inertial><mass value="NaN"/>
            <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#;
        let e = err(&with_b(nan, &joint_ab("fixed", "")));
        assert_eq!(e.to_string(), "bad.urdf: link `b`: mass is not finite");
        // A revolute joint that moves only massless links makes M singular.
        let e = err(&with_b("", &joint_ab("revolute", LIMIT)));
        assert_eq!(e.to_string(), "bad.urdf: joint `j` moves no mass (all links below it are massless); the mass matrix would be singular");
        let e = err(r#"<robot name="r"><link name="a"/></robot>"#);
        assert!(matches!(e, ModelError::NonPositiveMass { .. }));
    }

    #[test]
    fn joint_errors_name_the_joint() {
        for kind in ["floating", "planar"] {
            let e = err(&with_b(INERTIAL_OK, &joint_ab(kind, LIMIT)));
            assert_eq!(
                e.to_string(),
                format!("bad.urdf: joint `j`: unsupported joint type `{kind}` (supported: revolute, continuous, prismatic, fixed)")
            );
        }
        let mimic = format!(r#"{LIMIT}<mimic joint="other"/>"#);
        let e = err(&with_b(INERTIAL_OK, &joint_ab("revolute", &mimic)));
        assert!(matches!(e, ModelError::UnsupportedJoint { ref kind, .. } if kind == "mimic"));
        let zero_axis = format!(r#"{LIMIT}<axis xyz="0 0 0"/>"#);
        let e = err(&with_b(INERTIAL_OK, &joint_ab("revolute", &zero_axis)));
        assert_eq!(e.to_string(), "bad.urdf: joint `j`: axis must be a finite non-zero vector, found [0 0 0]");
        let swapped = r#"<limit lower="1" upper="-1" velocity="1" effort="1"/>"#;
        let e = err(&with_b(INERTIAL_OK, &joint_ab("revolute", swapped)));
        assert_eq!(e.to_string(), "bad.urdf: joint `j`: lower limit 1 is above upper limit -1");
        let e = err(&with_b(INERTIAL_OK, &joint_ab("prismatic", "")));
        assert_eq!(e.to_string(), "bad.urdf: joint `j`: missing <limit> (required for revolute and prismatic joints)");
        let negative = r#"<limit lower="-1" upper="1" velocity="-1" effort="1"/>"#;
        let e = err(&with_b(INERTIAL_OK, &joint_ab("revolute", negative)));
        assert!(matches!(e, ModelError::InvalidJoint { .. }));
        // The well-formed variant of the same document loads.
        let ok = Model::from_urdf_str(&with_b(INERTIAL_OK, &joint_ab("revolute", LIMIT)), "ok");
        assert_eq!(ok.unwrap().n_joints(), 1);
    }
}
