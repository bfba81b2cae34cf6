//! Test helpers: a fixed-seed generator, random states, the LOLA model and a small test URDF.

use super::kinematics::Configuration;
use super::tree::Model;
use nalgebra::{DVector, UnitQuaternion, Vector3, Vector6};

/// SplitMix64 (Steele, Lea, Flood 2014): tiny, fixed seed, good enough for test states.
pub(crate) struct Rng(u64);

impl Rng {
    pub(crate) fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub(crate) fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }

    pub(crate) fn vec3(&mut self, s: f64) -> Vector3<f64> {
        Vector3::new(self.uniform(-s, s), self.uniform(-s, s), self.uniform(-s, s))
    }

    pub(crate) fn vec6(&mut self, s: f64) -> Vector6<f64> {
        Vector6::from_fn(|_, _| self.uniform(-s, s))
    }

    pub(crate) fn dvec(&mut self, n: usize, s: f64) -> DVector<f64> {
        DVector::from_fn(n, |_, _| self.uniform(-s, s))
    }
}

pub(crate) fn lola_path() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf").to_string()
}

pub(crate) fn lola() -> Model {
    Model::from_urdf_file(lola_path()).unwrap()
}

/// A random configuration: joints uniform within their limits (continuous: [−π, π]), base at a
/// random position and orientation.
pub(crate) fn random_configuration(model: &Model, rng: &mut Rng) -> Configuration {
    let joints = DVector::from_fn(model.n_joints(), |k, _| {
        let l = model.joints()[k].limits;
        let (lo, hi) =
            if l.lower.is_finite() && l.upper.is_finite() { (l.lower, l.upper) } else { (-std::f64::consts::PI, std::f64::consts::PI) };
        rng.uniform(lo, hi)
    });
    Configuration { base_position: rng.vec3(1.0), base_orientation: UnitQuaternion::from_scaled_axis(rng.vec3(2.0)), joints }
}

/// A small robot exercising every supported feature: rotated joint origins, a non-unit axis,
/// a fixed link merged into a moving body that is itself the parent of a prismatic joint, a
/// continuous joint (no <limit>), a rotated inertial frame, massless frames.
pub(crate) const TEST_URDF: &str = r#"<?xml version="1.0"?>
<robot name="testbot">
  <link name="torso">
    <inertial>
      <origin xyz="0.01 -0.02 0.1" rpy="0.3 -0.2 0.5"/>
      <mass value="5.0"/>
      <inertia ixx="0.2" ixy="0.01" ixz="0.0" iyy="0.3" iyz="0.02" izz="0.25"/>
    </inertial>
  </link>
  <joint name="j1" type="revolute">
    <origin xyz="0.1 0.05 -0.1" rpy="0.2 0.1 -0.3"/>
    <parent link="torso"/>
    <child link="l1"/>
    <axis xyz="0 1 1"/>
    <limit lower="-1.5" upper="1.5" velocity="5" effort="50"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.005"/>
    </inertial>
  </link>
  <joint name="j1_fixed" type="fixed">
    <origin xyz="0 0.02 -0.3" rpy="0 0.4 0"/>
    <parent link="l1"/>
    <child link="l1b"/>
  </joint>
  <link name="l1b">
    <inertial>
      <origin xyz="0.03 0 0" rpy="0 0 0.7"/>
      <mass value="0.8"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="j2" type="prismatic">
    <origin xyz="0 0 -0.05" rpy="0 0 0.2"/>
    <parent link="l1b"/>
    <child link="l2"/>
    <axis xyz="0.2 0 -1"/>
    <limit lower="-0.1" upper="0.2" velocity="1" effort="300"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="0 0.01 -0.1" rpy="0.1 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.004"/>
    </inertial>
  </link>
  <joint name="j3" type="revolute">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="l2"/>
    <child link="l3"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" velocity="5" effort="20"/>
  </joint>
  <link name="l3">
    <inertial>
      <origin xyz="0 0 -0.08" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <origin xyz="0.02 0 -0.15" rpy="0.3 0.2 0.1"/>
    <parent link="l3"/>
    <child link="tip"/>
  </joint>
  <link name="tip"/>
  <joint name="j4" type="continuous">
    <origin xyz="-0.1 -0.1 0.2" rpy="0 0.5 0"/>
    <parent link="torso"/>
    <child link="l4"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="l4">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="0.9"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/>
    </inertial>
  </link>
</robot>
"#;

pub(crate) fn testbot() -> Model {
    Model::from_urdf_str(TEST_URDF, "testbot.urdf").unwrap()
}
