<?xml version="1.0"?>
<!--
  lola.urdf: a LOLA-class biped (TU Munich), the robot of R. Wittmann, "Robust Walking Robots in
  Unknown Environments", TU Munich 2017 (below: "thesis"), section 3.2.1, Figure 3.1, Table 3.1.

  What is from the thesis:
  - 24 revolute joints: 7 per leg including an active toe, two pelvis joints connecting the legs
    with the upper body, 3 per arm, pan and tilt of the camera head (section 3.2.1, Figure 3.1);
    with the 6-DoF floating base q has 30 entries, as in section 3.2.3 (w in R^22, q in R^30).
  - total mass approx. 60 kg and height 1.8 m (section 3.2.1).
  - for every joint, velocity limit = "top speed" and effort limit = "peak load" of its drive type
    in Table 3.1 (joint-side values; for knee and ankle the maxima of the nonlinear kinematics).
    The drive masses of Table 3.1 are part of the link masses (each link comment lists them).
  - the IMU is rigidly fixed to the upper body; the 6-axis FTS are mounted between ankle joint
    and foot (section 3.2.2). Encoders: 11520 (incremental, motor side) and 131072 (absolute,
    link side) counts/rev for all joints (section 3.2.2); they do not enter this file.
  - the ankle is driven by two motors mounted to the thigh, the knee by a roller-screw linear drive
    (section 3.2.1): both ankle drive masses and the knee drive mass are on the thigh link.
  Everything else (segment lengths, link origins, CoMs, structure masses, inertias, position
  limits, sole outline) is an ESTIMATE for a 1.8 m / 60 kg robot, marked as such below.

  Conventions: x forward, y left, z up; the zero configuration is standing straight with all link
  frames parallel to the world frame and the soles at z = 0. Every joint axis is +x (adduction,
  roll), +y (flexion, pitch) or +z (rotation, yaw), for both sides; position limits of x and z
  joints are mirrored between left and right. Signs (right-hand rule): hip/shoulder flexion
  positive = segment swings backward; knee positive = flexion; ankle flexion positive = toes
  down; toe positive = toe tip down (toe-off uses negative values); left hip/shoulder adduction
  positive = outward (abduction) for the left side, inward for the right side.

  Tree (base link = upper_body, the floating base that carries the IMU; thesis 3.2.1: "two pelvis
  joints connecting the legs with the upper body"):
    upper_body -pelvis_rot(z)-> pelvis_rot_link -pelvis_add(x)-> pelvis
      pelvis -X_hip_rot(z)-> X_hip_rot_link -X_hip_add(x)-> X_hip_add_link -X_hip_flex(y)-> X_thigh
        -X_knee(y)-> X_shank -X_ankle_flex(y)-> X_ankle_link -X_ankle_add(x)-> X_foot -X_toe(y)-> X_toe
    upper_body -X_shoulder_flex(y)-> X_shoulder_link -X_shoulder_add(x)-> X_upper_arm -X_elbow(y)-> X_forearm
    upper_body -head_pan(z)-> head_pan_link -head_tilt(y)-> head
  The order pelvis_rot before pelvis_add (seen from the upper body) is our choice; the thesis
  names the joints (Table 3.1 drive D, Table A.1) but not their order in the chain.
  A drive's mass is put on the link that carries its housing (the parent link of its joint),
  except the ankle and knee drives, which the thesis places on the thigh.

  Geometry, world coordinates in the zero configuration (all estimates):
    sole z = 0; ankle axes z = 0.1; knee z = 0.52 (shank 0.42 m); hip
    adduction/flexion axes z = 0.96 (thigh 0.44 m), y = +-0.09; hip rotation z = 1.04;
    pelvis joints z = 1.1, y = 0; shoulders z = 1.46, y = +-0.21; elbow 0.28 m
    below the shoulder, hand 0.27 m below the elbow; head pan z = 1.52, tilt z = 1.6,
    top of the head z = 1.8 (frame head_top: robot height 1.8 m).
    Sole: rectangle 0.24 m x 0.11 m centred laterally under the ankle, heel
    0.08 m behind the ankle axis, toe joint 0.09 m in front of it at z = 0.02;
    the toe segment is 0.07 m long. Contact frames (z = 0 in the zero configuration):
    X_sole_heel_out/in and X_sole_ball_out/in (at the toe joint line) on X_foot, X_sole_toe_out/in
    on X_toe; "out" is the lateral edge. X_sole is the sole point below the ankle axes.
-->
<robot name="lola">

  <!-- ============================ upper body and pelvis ============================ -->
  <!-- link upper_body: floating base; link frame at the intersection of the pelvis joint axes; carries the pelvis rotation drive, both shoulder flexion drives and the pan drive
       mass 17.531 kg = 0.933 (drive D of Table 3.1) + 1.082 (drive E of Table 3.1) + 1.082 (drive E of Table 3.1) + 0.237 (drive Pan of Table 3.1) + 14.197 (frame, two on-board computers, electronics, IMU, estimate)
       CoM (link frame) -0.03 0 0.2 m: estimate; inertia: solid box 0.25 x 0.36 x 0.4 m of the link mass about the CoM (estimate) -->
  <link name="upper_body">
    <inertial>
      <origin xyz="-0.03 0 0.2" rpy="0 0 0"/>
      <mass value="17.531"/>
      <inertia ixx="0.423081" ixy="0" ixz="0" iyy="0.325054" iyz="0" izz="0.280642"/>
    </inertial>
    <visual>
      <origin xyz="-0.03 0 0.2" rpy="0 0 0"/>
      <geometry><box size="0.25 0.36 0.4"/></geometry>
    </visual>
  </link>
  <!-- frame imu on upper_body: IMU rigidly fixed to the upper body (section 3.2.2); position estimate -->
  <link name="imu"/>
  <joint name="imu_joint" type="fixed">
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <parent link="upper_body"/>
    <child link="imu"/>
  </joint>
  <!-- link pelvis_rot_link: between pelvis rotation and pelvis adduction; carries the pelvis adduction drive
       mass 1.233 kg = 0.933 (drive D of Table 3.1) + 0.3 (structure, estimate)
       CoM (link frame) 0 0 -0.02 m: estimate; inertia: solid box 0.1 x 0.1 x 0.08 m of the link mass about the CoM (estimate) -->
  <link name="pelvis_rot_link">
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="1.233"/>
      <inertia ixx="0.0016851" ixy="0" ixz="0" iyy="0.0016851" iyz="0" izz="0.002055"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.1 0.1 0.08"/></geometry>
    </visual>
  </link>
  <!-- joint pelvis_rot: drive D (pelvis adduction/rotation) of Table 3.1: top speed 8.16 rad/s, peak load 147 Nm (continuous 78 Nm, gear ratio 100, drive mass 0.933 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.5, 0.5] rad: estimate (about +z, pelvis rotation relative to the upper body). Origin: estimate (see the geometry table above). -->
  <joint name="pelvis_rot" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="upper_body"/>
    <child link="pelvis_rot_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" velocity="8.16" effort="147"/>
  </joint>
  <!-- link pelvis: pelvis carrying both hips and the two hip rotation drives
       mass 5.444 kg = 1.522 (drive C of Table 3.1) + 1.522 (drive C of Table 3.1) + 2.4 (structure, estimate)
       CoM (link frame) 0 0 -0.09 m: estimate; inertia: solid box 0.2 x 0.3 x 0.14 m of the link mass about the CoM (estimate) -->
  <link name="pelvis">
    <inertial>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <mass value="5.444"/>
      <inertia ixx="0.0497219" ixy="0" ixz="0" iyy="0.0270385" iyz="0" izz="0.0589767"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><box size="0.2 0.3 0.14"/></geometry>
    </visual>
  </link>
  <!-- joint pelvis_add: drive D (pelvis adduction/rotation) of Table 3.1: top speed 8.16 rad/s, peak load 147 Nm (continuous 78 Nm, gear ratio 100, drive mass 0.933 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.35, 0.35] rad: estimate (about +x, intersects pelvis rotation). Origin: estimate (see the geometry table above). -->
  <joint name="pelvis_add" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="pelvis_rot_link"/>
    <child link="pelvis"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.35" upper="0.35" velocity="8.16" effort="147"/>
  </joint>

  <!-- ============================ left leg ============================ -->
  <!-- link l_hip_rot_link: between hip rotation and hip adduction; carries the left hip adduction drive
       mass 1.788 kg = 1.438 (drive B of Table 3.1) + 0.35 (structure, estimate)
       CoM (link frame) 0 0 -0.04 m: estimate; inertia: solid box 0.12 x 0.1 x 0.1 m of the link mass about the CoM (estimate) -->
  <link name="l_hip_rot_link">
    <inertial>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <mass value="1.788"/>
      <inertia ixx="0.00298" ixy="0" ixz="0" iyy="0.0036356" iyz="0" izz="0.0036356"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.12 0.1 0.1"/></geometry>
    </visual>
  </link>
  <!-- joint l_hip_rot: drive C (hip rotation) of Table 3.1: top speed 8.16 rad/s, peak load 284 Nm (continuous 108 Nm, gear ratio 100, drive mass 1.522 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.4, 0.6] rad: estimate (about +z, positive turns the left toe outward). Origin: estimate (see the geometry table above). -->
  <joint name="l_hip_rot" type="revolute">
    <origin xyz="0 0.09 -0.06" rpy="0 0 0"/>
    <parent link="pelvis"/>
    <child link="l_hip_rot_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.4" upper="0.6" velocity="8.16" effort="284"/>
  </joint>
  <!-- link l_hip_add_link: hip cardan between adduction and flexion; carries the left hip flexion drive
       mass 3.31 kg = 3.01 (drive A of Table 3.1) + 0.3 (structure, estimate)
       CoM (link frame) 0 0 0 m: estimate; inertia: solid box 0.12 x 0.14 x 0.12 m of the link mass about the CoM (estimate) -->
  <link name="l_hip_add_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.31"/>
      <inertia ixx="0.00937833" ixy="0" ixz="0" iyy="0.007944" iyz="0" izz="0.00937833"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.14 0.12"/></geometry>
    </visual>
  </link>
  <!-- joint l_hip_add: drive B (hip adduction) of Table 3.1: top speed 8.16 rad/s, peak load 284 Nm (continuous 108 Nm, gear ratio 100, drive mass 1.438 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.3, 0.5] rad: estimate (about +x, intersects hip flexion; positive = left abduction). Origin: estimate (see the geometry table above). -->
  <joint name="l_hip_add" type="revolute">
    <origin xyz="0 0 -0.08" rpy="0 0 0"/>
    <parent link="l_hip_rot_link"/>
    <child link="l_hip_add_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.3" upper="0.5" velocity="8.16" effort="284"/>
  </joint>
  <!-- link l_thigh: left thigh, 0.44 m; carries the knee drive and both ankle drives (section 3.2.1)
       mass 5.163 kg = 1.931 (drive Knee of Table 3.1) + 0.516 (drive Ankle of Table 3.1) + 0.516 (drive Ankle of Table 3.1) + 2.2 (structure, estimate)
       CoM (link frame) 0 0 -0.17 m: estimate; inertia: solid box 0.12 x 0.12 x 0.44 m of the link mass about the CoM (estimate) -->
  <link name="l_thigh">
    <inertial>
      <origin xyz="0 0 -0.17" rpy="0 0 0"/>
      <mass value="5.163"/>
      <inertia ixx="0.089492" ixy="0" ixz="0" iyy="0.089492" iyz="0" izz="0.0123912"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.17" rpy="0 0 0"/>
      <geometry><box size="0.12 0.12 0.44"/></geometry>
    </visual>
  </link>
  <!-- joint l_hip_flex: drive A (hip flexion) of Table 3.1: top speed 12.06 rad/s, peak load 243 Nm (continuous 122 Nm, gear ratio 50, drive mass 3.01 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-1.7, 0.5] rad: estimate (about +y, negative = flexion (thigh forward)). Origin: estimate (see the geometry table above). -->
  <joint name="l_hip_flex" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_hip_add_link"/>
    <child link="l_thigh"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7" upper="0.5" velocity="12.06" effort="243"/>
  </joint>
  <!-- link l_shank: left shank, 0.42 m
       mass 1.6 kg = 1.6 (structure incl. ankle push rods, estimate)
       CoM (link frame) 0 0 -0.16 m: estimate; inertia: solid box 0.09 x 0.09 x 0.42 m of the link mass about the CoM (estimate) -->
  <link name="l_shank">
    <inertial>
      <origin xyz="0 0 -0.16" rpy="0 0 0"/>
      <mass value="1.6"/>
      <inertia ixx="0.0246" ixy="0" ixz="0" iyy="0.0246" iyz="0" izz="0.00216"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.16" rpy="0 0 0"/>
      <geometry><box size="0.09 0.09 0.42"/></geometry>
    </visual>
  </link>
  <!-- joint l_knee: drive Knee (knee (max. of nonlinear kinematics)) of Table 3.1: top speed 10.68 rad/s, peak load <= 378 Nm (continuous <= 189 Nm, gear ratio <= 72, drive mass 1.931 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.05, 2.1] rad: estimate (about +y, positive = flexion; -0.05 leaves the straight zero pose inside the range). Origin: estimate (see the geometry table above). -->
  <joint name="l_knee" type="revolute">
    <origin xyz="0 0 -0.44" rpy="0 0 0"/>
    <parent link="l_thigh"/>
    <child link="l_shank"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="2.1" velocity="10.68" effort="378"/>
  </joint>
  <!-- link l_ankle_link: left ankle cardan between ankle flexion and adduction
       mass 0.25 kg = 0.25 (ankle cardan cross, estimate)
       CoM (link frame) 0 0 0 m: estimate; inertia: solid box 0.06 x 0.06 x 0.04 m of the link mass about the CoM (estimate) -->
  <link name="l_ankle_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000108333" ixy="0" ixz="0" iyy="0.000108333" iyz="0" izz="0.00015"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.04"/></geometry>
    </visual>
  </link>
  <!-- joint l_ankle_flex: drive Ankle (ankle (max. of nonlinear kinematics)) of Table 3.1: top speed 10.68 rad/s, peak load <= 230 Nm (continuous <= 115 Nm, gear ratio <= 70, drive mass 0.516 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.8, 0.8] rad: estimate (about +y, positive = toes down). Origin: estimate (see the geometry table above). -->
  <joint name="l_ankle_flex" type="revolute">
    <origin xyz="0 0 -0.42" rpy="0 0 0"/>
    <parent link="l_shank"/>
    <child link="l_ankle_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.8" upper="0.8" velocity="10.68" effort="230"/>
  </joint>
  <!-- link l_foot: left foot below the ankle axes, with the FTS and the toe drive
       mass 1.731 kg = 0.531 (drive G of Table 3.1) + 1.2 (FTS, sole plate, contact elements, estimate)
       CoM (link frame) 0.005 0 -0.06 m: estimate; inertia: solid box 0.17 x 0.11 x 0.06 m of the link mass about the CoM (estimate) -->
  <link name="l_foot">
    <inertial>
      <origin xyz="0.005 0 -0.06" rpy="0 0 0"/>
      <mass value="1.731"/>
      <inertia ixx="0.00226472" ixy="0" ixz="0" iyy="0.00468812" iyz="0" izz="0.00591425"/>
    </inertial>
    <visual>
      <origin xyz="0.005 0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.17 0.11 0.06"/></geometry>
    </visual>
  </link>
  <!-- joint l_ankle_add: drive Ankle (ankle (max. of nonlinear kinematics)) of Table 3.1: top speed 10.68 rad/s, peak load <= 230 Nm (continuous <= 115 Nm, gear ratio <= 70, drive mass 0.516 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.4, 0.4] rad: estimate (about +x, intersects ankle flexion). Origin: estimate (see the geometry table above). -->
  <joint name="l_ankle_add" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_ankle_link"/>
    <child link="l_foot"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.4" upper="0.4" velocity="10.68" effort="230"/>
  </joint>
  <!-- link l_toe: left toe segment
       mass 0.25 kg = 0.25 (toe segment with sole, estimate)
       CoM (link frame) 0.035 0 -0.005 m: estimate; inertia: solid box 0.07 x 0.11 x 0.02 m of the link mass about the CoM (estimate) -->
  <link name="l_toe">
    <inertial>
      <origin xyz="0.035 0 -0.005" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000260417" ixy="0" ixz="0" iyy="0.000110417" iyz="0" izz="0.000354167"/>
    </inertial>
    <visual>
      <origin xyz="0.035 0 -0.005" rpy="0 0 0"/>
      <geometry><box size="0.07 0.11 0.02"/></geometry>
    </visual>
  </link>
  <!-- joint l_toe: drive G (toe flexion) of Table 3.1: top speed 10.68 rad/s, peak load 48 Nm (continuous 24 Nm, gear ratio 100, drive mass 0.531 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-1, 0.3] rad: estimate (about +y, negative = toe bent up relative to the foot (toe-off)). Origin: estimate (see the geometry table above). -->
  <joint name="l_toe" type="revolute">
    <origin xyz="0.09 0 -0.08" rpy="0 0 0"/>
    <parent link="l_foot"/>
    <child link="l_toe"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="0.3" velocity="10.68" effort="48"/>
  </joint>
  <!-- frame l_fts on l_foot: 6-axis force/torque sensor between ankle and foot (section 3.2.2); position estimate -->
  <link name="l_fts"/>
  <joint name="l_fts_joint" type="fixed">
    <origin xyz="0 0 -0.04" rpy="0 0 0"/>
    <parent link="l_foot"/>
    <child link="l_fts"/>
  </joint>
  <!-- frame l_sole on l_foot: sole point below the ankle axes (estimate) -->
  <link name="l_sole"/>
  <joint name="l_sole_joint" type="fixed">
    <origin xyz="0 0 -0.1" rpy="0 0 0"/>
    <parent link="l_foot"/>
    <child link="l_sole"/>
  </joint>
  <!-- frame l_sole_heel_out on l_foot: sole corner, heel, lateral (estimate) -->
  <link name="l_sole_heel_out"/>
  <joint name="l_sole_heel_out_joint" type="fixed">
    <origin xyz="-0.08 0.055 -0.1" rpy="0 0 0"/>
    <parent link="l_foot"/>
    <child link="l_sole_heel_out"/>
  </joint>
  <!-- frame l_sole_heel_in on l_foot: sole corner, heel, medial (estimate) -->
  <link name="l_sole_heel_in"/>
  <joint name="l_sole_heel_in_joint" type="fixed">
    <origin xyz="-0.08 -0.055 -0.1" rpy="0 0 0"/>
    <parent link="l_foot"/>
    <child link="l_sole_heel_in"/>
  </joint>
  <!-- frame l_sole_ball_out on l_foot: sole corner at the toe joint line, lateral (estimate) -->
  <link name="l_sole_ball_out"/>
  <joint name="l_sole_ball_out_joint" type="fixed">
    <origin xyz="0.09 0.055 -0.1" rpy="0 0 0"/>
    <parent link="l_foot"/>
    <child link="l_sole_ball_out"/>
  </joint>
  <!-- frame l_sole_ball_in on l_foot: sole corner at the toe joint line, medial (estimate) -->
  <link name="l_sole_ball_in"/>
  <joint name="l_sole_ball_in_joint" type="fixed">
    <origin xyz="0.09 -0.055 -0.1" rpy="0 0 0"/>
    <parent link="l_foot"/>
    <child link="l_sole_ball_in"/>
  </joint>
  <!-- frame l_sole_toe_out on l_toe: sole corner, toe tip, lateral (estimate) -->
  <link name="l_sole_toe_out"/>
  <joint name="l_sole_toe_out_joint" type="fixed">
    <origin xyz="0.07 0.055 -0.02" rpy="0 0 0"/>
    <parent link="l_toe"/>
    <child link="l_sole_toe_out"/>
  </joint>
  <!-- frame l_sole_toe_in on l_toe: sole corner, toe tip, medial (estimate) -->
  <link name="l_sole_toe_in"/>
  <joint name="l_sole_toe_in_joint" type="fixed">
    <origin xyz="0.07 -0.055 -0.02" rpy="0 0 0"/>
    <parent link="l_toe"/>
    <child link="l_sole_toe_in"/>
  </joint>

  <!-- ============================ right leg ============================ -->
  <!-- link r_hip_rot_link: between hip rotation and hip adduction; carries the right hip adduction drive
       mass 1.788 kg = 1.438 (drive B of Table 3.1) + 0.35 (structure, estimate)
       CoM (link frame) 0 0 -0.04 m: estimate; inertia: solid box 0.12 x 0.1 x 0.1 m of the link mass about the CoM (estimate) -->
  <link name="r_hip_rot_link">
    <inertial>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <mass value="1.788"/>
      <inertia ixx="0.00298" ixy="0" ixz="0" iyy="0.0036356" iyz="0" izz="0.0036356"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.12 0.1 0.1"/></geometry>
    </visual>
  </link>
  <!-- joint r_hip_rot: drive C (hip rotation) of Table 3.1: top speed 8.16 rad/s, peak load 284 Nm (continuous 108 Nm, gear ratio 100, drive mass 1.522 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.6, 0.4] rad: estimate (about +z, positive turns the left toe outward). Origin: estimate (see the geometry table above). -->
  <joint name="r_hip_rot" type="revolute">
    <origin xyz="0 -0.09 -0.06" rpy="0 0 0"/>
    <parent link="pelvis"/>
    <child link="r_hip_rot_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6" upper="0.4" velocity="8.16" effort="284"/>
  </joint>
  <!-- link r_hip_add_link: hip cardan between adduction and flexion; carries the right hip flexion drive
       mass 3.31 kg = 3.01 (drive A of Table 3.1) + 0.3 (structure, estimate)
       CoM (link frame) 0 0 0 m: estimate; inertia: solid box 0.12 x 0.14 x 0.12 m of the link mass about the CoM (estimate) -->
  <link name="r_hip_add_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.31"/>
      <inertia ixx="0.00937833" ixy="0" ixz="0" iyy="0.007944" iyz="0" izz="0.00937833"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.14 0.12"/></geometry>
    </visual>
  </link>
  <!-- joint r_hip_add: drive B (hip adduction) of Table 3.1: top speed 8.16 rad/s, peak load 284 Nm (continuous 108 Nm, gear ratio 100, drive mass 1.438 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.5, 0.3] rad: estimate (about +x, intersects hip flexion; positive = left abduction). Origin: estimate (see the geometry table above). -->
  <joint name="r_hip_add" type="revolute">
    <origin xyz="0 0 -0.08" rpy="0 0 0"/>
    <parent link="r_hip_rot_link"/>
    <child link="r_hip_add_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.5" upper="0.3" velocity="8.16" effort="284"/>
  </joint>
  <!-- link r_thigh: right thigh, 0.44 m; carries the knee drive and both ankle drives (section 3.2.1)
       mass 5.163 kg = 1.931 (drive Knee of Table 3.1) + 0.516 (drive Ankle of Table 3.1) + 0.516 (drive Ankle of Table 3.1) + 2.2 (structure, estimate)
       CoM (link frame) 0 0 -0.17 m: estimate; inertia: solid box 0.12 x 0.12 x 0.44 m of the link mass about the CoM (estimate) -->
  <link name="r_thigh">
    <inertial>
      <origin xyz="0 0 -0.17" rpy="0 0 0"/>
      <mass value="5.163"/>
      <inertia ixx="0.089492" ixy="0" ixz="0" iyy="0.089492" iyz="0" izz="0.0123912"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.17" rpy="0 0 0"/>
      <geometry><box size="0.12 0.12 0.44"/></geometry>
    </visual>
  </link>
  <!-- joint r_hip_flex: drive A (hip flexion) of Table 3.1: top speed 12.06 rad/s, peak load 243 Nm (continuous 122 Nm, gear ratio 50, drive mass 3.01 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-1.7, 0.5] rad: estimate (about +y, negative = flexion (thigh forward)). Origin: estimate (see the geometry table above). -->
  <joint name="r_hip_flex" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_hip_add_link"/>
    <child link="r_thigh"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7" upper="0.5" velocity="12.06" effort="243"/>
  </joint>
  <!-- link r_shank: right shank, 0.42 m
       mass 1.6 kg = 1.6 (structure incl. ankle push rods, estimate)
       CoM (link frame) 0 0 -0.16 m: estimate; inertia: solid box 0.09 x 0.09 x 0.42 m of the link mass about the CoM (estimate) -->
  <link name="r_shank">
    <inertial>
      <origin xyz="0 0 -0.16" rpy="0 0 0"/>
      <mass value="1.6"/>
      <inertia ixx="0.0246" ixy="0" ixz="0" iyy="0.0246" iyz="0" izz="0.00216"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.16" rpy="0 0 0"/>
      <geometry><box size="0.09 0.09 0.42"/></geometry>
    </visual>
  </link>
  <!-- joint r_knee: drive Knee (knee (max. of nonlinear kinematics)) of Table 3.1: top speed 10.68 rad/s, peak load <= 378 Nm (continuous <= 189 Nm, gear ratio <= 72, drive mass 1.931 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.05, 2.1] rad: estimate (about +y, positive = flexion; -0.05 leaves the straight zero pose inside the range). Origin: estimate (see the geometry table above). -->
  <joint name="r_knee" type="revolute">
    <origin xyz="0 0 -0.44" rpy="0 0 0"/>
    <parent link="r_thigh"/>
    <child link="r_shank"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="2.1" velocity="10.68" effort="378"/>
  </joint>
  <!-- link r_ankle_link: right ankle cardan between ankle flexion and adduction
       mass 0.25 kg = 0.25 (ankle cardan cross, estimate)
       CoM (link frame) 0 0 0 m: estimate; inertia: solid box 0.06 x 0.06 x 0.04 m of the link mass about the CoM (estimate) -->
  <link name="r_ankle_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000108333" ixy="0" ixz="0" iyy="0.000108333" iyz="0" izz="0.00015"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.04"/></geometry>
    </visual>
  </link>
  <!-- joint r_ankle_flex: drive Ankle (ankle (max. of nonlinear kinematics)) of Table 3.1: top speed 10.68 rad/s, peak load <= 230 Nm (continuous <= 115 Nm, gear ratio <= 70, drive mass 0.516 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.8, 0.8] rad: estimate (about +y, positive = toes down). Origin: estimate (see the geometry table above). -->
  <joint name="r_ankle_flex" type="revolute">
    <origin xyz="0 0 -0.42" rpy="0 0 0"/>
    <parent link="r_shank"/>
    <child link="r_ankle_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.8" upper="0.8" velocity="10.68" effort="230"/>
  </joint>
  <!-- link r_foot: right foot below the ankle axes, with the FTS and the toe drive
       mass 1.731 kg = 0.531 (drive G of Table 3.1) + 1.2 (FTS, sole plate, contact elements, estimate)
       CoM (link frame) 0.005 0 -0.06 m: estimate; inertia: solid box 0.17 x 0.11 x 0.06 m of the link mass about the CoM (estimate) -->
  <link name="r_foot">
    <inertial>
      <origin xyz="0.005 0 -0.06" rpy="0 0 0"/>
      <mass value="1.731"/>
      <inertia ixx="0.00226472" ixy="0" ixz="0" iyy="0.00468812" iyz="0" izz="0.00591425"/>
    </inertial>
    <visual>
      <origin xyz="0.005 0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.17 0.11 0.06"/></geometry>
    </visual>
  </link>
  <!-- joint r_ankle_add: drive Ankle (ankle (max. of nonlinear kinematics)) of Table 3.1: top speed 10.68 rad/s, peak load <= 230 Nm (continuous <= 115 Nm, gear ratio <= 70, drive mass 0.516 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.4, 0.4] rad: estimate (about +x, intersects ankle flexion). Origin: estimate (see the geometry table above). -->
  <joint name="r_ankle_add" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_ankle_link"/>
    <child link="r_foot"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.4" upper="0.4" velocity="10.68" effort="230"/>
  </joint>
  <!-- link r_toe: right toe segment
       mass 0.25 kg = 0.25 (toe segment with sole, estimate)
       CoM (link frame) 0.035 0 -0.005 m: estimate; inertia: solid box 0.07 x 0.11 x 0.02 m of the link mass about the CoM (estimate) -->
  <link name="r_toe">
    <inertial>
      <origin xyz="0.035 0 -0.005" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000260417" ixy="0" ixz="0" iyy="0.000110417" iyz="0" izz="0.000354167"/>
    </inertial>
    <visual>
      <origin xyz="0.035 0 -0.005" rpy="0 0 0"/>
      <geometry><box size="0.07 0.11 0.02"/></geometry>
    </visual>
  </link>
  <!-- joint r_toe: drive G (toe flexion) of Table 3.1: top speed 10.68 rad/s, peak load 48 Nm (continuous 24 Nm, gear ratio 100, drive mass 0.531 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-1, 0.3] rad: estimate (about +y, negative = toe bent up relative to the foot (toe-off)). Origin: estimate (see the geometry table above). -->
  <joint name="r_toe" type="revolute">
    <origin xyz="0.09 0 -0.08" rpy="0 0 0"/>
    <parent link="r_foot"/>
    <child link="r_toe"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="0.3" velocity="10.68" effort="48"/>
  </joint>
  <!-- frame r_fts on r_foot: 6-axis force/torque sensor between ankle and foot (section 3.2.2); position estimate -->
  <link name="r_fts"/>
  <joint name="r_fts_joint" type="fixed">
    <origin xyz="0 0 -0.04" rpy="0 0 0"/>
    <parent link="r_foot"/>
    <child link="r_fts"/>
  </joint>
  <!-- frame r_sole on r_foot: sole point below the ankle axes (estimate) -->
  <link name="r_sole"/>
  <joint name="r_sole_joint" type="fixed">
    <origin xyz="0 0 -0.1" rpy="0 0 0"/>
    <parent link="r_foot"/>
    <child link="r_sole"/>
  </joint>
  <!-- frame r_sole_heel_out on r_foot: sole corner, heel, lateral (estimate) -->
  <link name="r_sole_heel_out"/>
  <joint name="r_sole_heel_out_joint" type="fixed">
    <origin xyz="-0.08 -0.055 -0.1" rpy="0 0 0"/>
    <parent link="r_foot"/>
    <child link="r_sole_heel_out"/>
  </joint>
  <!-- frame r_sole_heel_in on r_foot: sole corner, heel, medial (estimate) -->
  <link name="r_sole_heel_in"/>
  <joint name="r_sole_heel_in_joint" type="fixed">
    <origin xyz="-0.08 0.055 -0.1" rpy="0 0 0"/>
    <parent link="r_foot"/>
    <child link="r_sole_heel_in"/>
  </joint>
  <!-- frame r_sole_ball_out on r_foot: sole corner at the toe joint line, lateral (estimate) -->
  <link name="r_sole_ball_out"/>
  <joint name="r_sole_ball_out_joint" type="fixed">
    <origin xyz="0.09 -0.055 -0.1" rpy="0 0 0"/>
    <parent link="r_foot"/>
    <child link="r_sole_ball_out"/>
  </joint>
  <!-- frame r_sole_ball_in on r_foot: sole corner at the toe joint line, medial (estimate) -->
  <link name="r_sole_ball_in"/>
  <joint name="r_sole_ball_in_joint" type="fixed">
    <origin xyz="0.09 0.055 -0.1" rpy="0 0 0"/>
    <parent link="r_foot"/>
    <child link="r_sole_ball_in"/>
  </joint>
  <!-- frame r_sole_toe_out on r_toe: sole corner, toe tip, lateral (estimate) -->
  <link name="r_sole_toe_out"/>
  <joint name="r_sole_toe_out_joint" type="fixed">
    <origin xyz="0.07 -0.055 -0.02" rpy="0 0 0"/>
    <parent link="r_toe"/>
    <child link="r_sole_toe_out"/>
  </joint>
  <!-- frame r_sole_toe_in on r_toe: sole corner, toe tip, medial (estimate) -->
  <link name="r_sole_toe_in"/>
  <joint name="r_sole_toe_in_joint" type="fixed">
    <origin xyz="0.07 0.055 -0.02" rpy="0 0 0"/>
    <parent link="r_toe"/>
    <child link="r_sole_toe_in"/>
  </joint>

  <!-- ============================ left arm ============================ -->
  <!-- link l_shoulder_link: left shoulder cardan; carries the shoulder adduction drive
       mass 1.173 kg = 0.973 (drive F of Table 3.1) + 0.2 (structure, estimate)
       CoM (link frame) 0 0.02 0 m: estimate; inertia: solid box 0.08 x 0.08 x 0.08 m of the link mass about the CoM (estimate) -->
  <link name="l_shoulder_link">
    <inertial>
      <origin xyz="0 0.02 0" rpy="0 0 0"/>
      <mass value="1.173"/>
      <inertia ixx="0.0012512" ixy="0" ixz="0" iyy="0.0012512" iyz="0" izz="0.0012512"/>
    </inertial>
    <visual>
      <origin xyz="0 0.02 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.08 0.08"/></geometry>
    </visual>
  </link>
  <!-- joint l_shoulder_flex: drive E (shoulder flexion) of Table 3.1: top speed 8.16 rad/s, peak load 147 Nm (continuous 78 Nm, gear ratio 100, drive mass 1.082 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-2, 1] rad: estimate (about +y, negative = arm forward). Origin: estimate (see the geometry table above). -->
  <joint name="l_shoulder_flex" type="revolute">
    <origin xyz="0 0.21 0.36" rpy="0 0 0"/>
    <parent link="upper_body"/>
    <child link="l_shoulder_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="1" velocity="8.16" effort="147"/>
  </joint>
  <!-- link l_upper_arm: left upper arm, 0.28 m; carries the elbow drive
       mass 1.473 kg = 0.973 (drive F of Table 3.1) + 0.5 (structure, estimate)
       CoM (link frame) 0 0 -0.12 m: estimate; inertia: solid box 0.08 x 0.08 x 0.28 m of the link mass about the CoM (estimate) -->
  <link name="l_upper_arm">
    <inertial>
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <mass value="1.473"/>
      <inertia ixx="0.0104092" ixy="0" ixz="0" iyy="0.0104092" iyz="0" izz="0.0015712"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <geometry><box size="0.08 0.08 0.28"/></geometry>
    </visual>
  </link>
  <!-- joint l_shoulder_add: drive F (shoulder adduction/elbow flexion) of Table 3.1: top speed 9.17 rad/s, peak load 110 Nm (continuous 54 Nm, gear ratio 100, drive mass 0.973 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.1, 1.5] rad: estimate (about +x, positive = left arm outward). Origin: estimate (see the geometry table above). -->
  <joint name="l_shoulder_add" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_shoulder_link"/>
    <child link="l_upper_arm"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="1.5" velocity="9.17" effort="110"/>
  </joint>
  <!-- link l_forearm: left forearm with hand, 0.27 m
       mass 0.7 kg = 0.7 (forearm and hand, estimate)
       CoM (link frame) 0 0 -0.12 m: estimate; inertia: solid box 0.06 x 0.06 x 0.27 m of the link mass about the CoM (estimate) -->
  <link name="l_forearm">
    <inertial>
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.0044625" ixy="0" ixz="0" iyy="0.0044625" iyz="0" izz="0.00042"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.27"/></geometry>
    </visual>
  </link>
  <!-- joint l_elbow: drive F (shoulder adduction/elbow flexion) of Table 3.1: top speed 9.17 rad/s, peak load 110 Nm (continuous 54 Nm, gear ratio 100, drive mass 0.973 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-2.2, 0.05] rad: estimate (about +y, negative = flexion (forearm forward)). Origin: estimate (see the geometry table above). -->
  <joint name="l_elbow" type="revolute">
    <origin xyz="0 0 -0.28" rpy="0 0 0"/>
    <parent link="l_upper_arm"/>
    <child link="l_forearm"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.2" upper="0.05" velocity="9.17" effort="110"/>
  </joint>
  <!-- frame l_hand on l_forearm: end of the forearm (estimate) -->
  <link name="l_hand"/>
  <joint name="l_hand_joint" type="fixed">
    <origin xyz="0 0 -0.27" rpy="0 0 0"/>
    <parent link="l_forearm"/>
    <child link="l_hand"/>
  </joint>

  <!-- ============================ right arm ============================ -->
  <!-- link r_shoulder_link: right shoulder cardan; carries the shoulder adduction drive
       mass 1.173 kg = 0.973 (drive F of Table 3.1) + 0.2 (structure, estimate)
       CoM (link frame) 0 -0.02 0 m: estimate; inertia: solid box 0.08 x 0.08 x 0.08 m of the link mass about the CoM (estimate) -->
  <link name="r_shoulder_link">
    <inertial>
      <origin xyz="0 -0.02 0" rpy="0 0 0"/>
      <mass value="1.173"/>
      <inertia ixx="0.0012512" ixy="0" ixz="0" iyy="0.0012512" iyz="0" izz="0.0012512"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.02 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.08 0.08"/></geometry>
    </visual>
  </link>
  <!-- joint r_shoulder_flex: drive E (shoulder flexion) of Table 3.1: top speed 8.16 rad/s, peak load 147 Nm (continuous 78 Nm, gear ratio 100, drive mass 1.082 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-2, 1] rad: estimate (about +y, negative = arm forward). Origin: estimate (see the geometry table above). -->
  <joint name="r_shoulder_flex" type="revolute">
    <origin xyz="0 -0.21 0.36" rpy="0 0 0"/>
    <parent link="upper_body"/>
    <child link="r_shoulder_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="1" velocity="8.16" effort="147"/>
  </joint>
  <!-- link r_upper_arm: right upper arm, 0.28 m; carries the elbow drive
       mass 1.473 kg = 0.973 (drive F of Table 3.1) + 0.5 (structure, estimate)
       CoM (link frame) 0 0 -0.12 m: estimate; inertia: solid box 0.08 x 0.08 x 0.28 m of the link mass about the CoM (estimate) -->
  <link name="r_upper_arm">
    <inertial>
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <mass value="1.473"/>
      <inertia ixx="0.0104092" ixy="0" ixz="0" iyy="0.0104092" iyz="0" izz="0.0015712"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <geometry><box size="0.08 0.08 0.28"/></geometry>
    </visual>
  </link>
  <!-- joint r_shoulder_add: drive F (shoulder adduction/elbow flexion) of Table 3.1: top speed 9.17 rad/s, peak load 110 Nm (continuous 54 Nm, gear ratio 100, drive mass 0.973 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-1.5, 0.1] rad: estimate (about +x, positive = left arm outward). Origin: estimate (see the geometry table above). -->
  <joint name="r_shoulder_add" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_shoulder_link"/>
    <child link="r_upper_arm"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="0.1" velocity="9.17" effort="110"/>
  </joint>
  <!-- link r_forearm: right forearm with hand, 0.27 m
       mass 0.7 kg = 0.7 (forearm and hand, estimate)
       CoM (link frame) 0 0 -0.12 m: estimate; inertia: solid box 0.06 x 0.06 x 0.27 m of the link mass about the CoM (estimate) -->
  <link name="r_forearm">
    <inertial>
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.0044625" ixy="0" ixz="0" iyy="0.0044625" iyz="0" izz="0.00042"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.27"/></geometry>
    </visual>
  </link>
  <!-- joint r_elbow: drive F (shoulder adduction/elbow flexion) of Table 3.1: top speed 9.17 rad/s, peak load 110 Nm (continuous 54 Nm, gear ratio 100, drive mass 0.973 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-2.2, 0.05] rad: estimate (about +y, negative = flexion (forearm forward)). Origin: estimate (see the geometry table above). -->
  <joint name="r_elbow" type="revolute">
    <origin xyz="0 0 -0.28" rpy="0 0 0"/>
    <parent link="r_upper_arm"/>
    <child link="r_forearm"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.2" upper="0.05" velocity="9.17" effort="110"/>
  </joint>
  <!-- frame r_hand on r_forearm: end of the forearm (estimate) -->
  <link name="r_hand"/>
  <joint name="r_hand_joint" type="fixed">
    <origin xyz="0 0 -0.27" rpy="0 0 0"/>
    <parent link="r_forearm"/>
    <child link="r_hand"/>
  </joint>

  <!-- ============================ head ============================ -->
  <!-- link head_pan_link: neck between pan and tilt; carries the tilt drive
       mass 0.266 kg = 0.066 (drive Tilt of Table 3.1) + 0.2 (structure, estimate)
       CoM (link frame) 0 0 0.04 m: estimate; inertia: solid box 0.06 x 0.08 x 0.08 m of the link mass about the CoM (estimate) -->
  <link name="head_pan_link">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.266"/>
      <inertia ixx="0.000283733" ixy="0" ixz="0" iyy="0.000221667" iyz="0" izz="0.000221667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.06 0.08 0.08"/></geometry>
    </visual>
  </link>
  <!-- joint head_pan: drive Pan (head pan) of Table 3.1: top speed 8.9 rad/s, peak load 7.50 Nm (continuous 0.90 Nm, gear ratio 100, drive mass 0.237 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-1.2, 1.2] rad: estimate (about +z). Origin: estimate (see the geometry table above). -->
  <joint name="head_pan" type="revolute">
    <origin xyz="0 0 0.42" rpy="0 0 0"/>
    <parent link="upper_body"/>
    <child link="head_pan_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.2" upper="1.2" velocity="8.9" effort="7.5"/>
  </joint>
  <!-- link head: camera head with the RGB-D sensor (section 3.2.2)
       mass 0.65 kg = 0.65 (RGB-D sensor and head structure, estimate)
       CoM (link frame) 0.03 0 0.07 m: estimate; inertia: solid box 0.16 x 0.2 x 0.18 m of the link mass about the CoM (estimate) -->
  <link name="head">
    <inertial>
      <origin xyz="0.03 0 0.07" rpy="0 0 0"/>
      <mass value="0.65"/>
      <inertia ixx="0.00392167" ixy="0" ixz="0" iyy="0.00314167" iyz="0" izz="0.00355333"/>
    </inertial>
    <visual>
      <origin xyz="0.03 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.16 0.2 0.18"/></geometry>
    </visual>
  </link>
  <!-- joint head_tilt: drive Tilt (head tilt) of Table 3.1: top speed 10.47 rad/s, peak load 1.40 Nm (continuous 0.44 Nm, gear ratio 100, drive mass 0.066 kg).
       velocity = top speed, effort = peak load (Table 3.1, joint side). Position limits [-0.5, 1] rad: estimate (about +y, positive = look down). Origin: estimate (see the geometry table above). -->
  <joint name="head_tilt" type="revolute">
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <parent link="head_pan_link"/>
    <child link="head"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="1" velocity="10.47" effort="1.4"/>
  </joint>
  <!-- frame head_camera on head: optical centre of the RGB-D sensor (estimate) -->
  <link name="head_camera"/>
  <joint name="head_camera_joint" type="fixed">
    <origin xyz="0.07 0 0.06" rpy="0 0 0"/>
    <parent link="head"/>
    <child link="head_camera"/>
  </joint>
  <!-- frame head_top on head: top of the head: the robot's height (section 3.2.1: 1.8 m) -->
  <link name="head_top"/>
  <joint name="head_top_joint" type="fixed">
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <parent link="head"/>
    <child link="head_top"/>
  </joint>

  <!-- total mass 60 kg (section 3.2.1: approx. 60 kg) -->
</robot>
