<?xml version="1.0"?>
<!--
  Franka Emika Panda arm with the Franka hand, for nmf.

  Kinematics: joint origins and axes are the published parameters of the Panda (Franka
  Control Interface documentation, "Robot and interface specifications": modified
  Denavit-Hartenberg table a = [0, 0, 0, 0.0825, -0.0825, 0, 0.088], d = [0.333, 0, 0.316,
  0, 0.384, 0, 0], alpha = [0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2], flange d = 0.107),
  written as URDF origins the way franka_description's panda_arm.xacro writes them.
  Position limits (rad) and velocity limits (rad/s) are the datasheet values of the same
  page ("Limits in joint space": q_max, q_min, dq_max); effort limits (Nm) likewise
  (tau_max). Acceleration and jerk limits are not URDF fields: they are in nmf's robot
  configuration ([robot] acceleration_limits / jerk_limits, the same page's ddq_max and
  dddq_max).

  Hand: the hand frame is the flange turned -45 deg about the flange z axis, as mounted on
  the real robot (franka_description hand.xacro). The real hand closes its fingers along
  its y axis; nmf's gripper frame (ACRONYM / 6-DOF GraspNet convention, ARCHITECTURE.md)
  closes them along x, so nmf_gripper is the hand frame turned +90 deg about z, and
  nmf_tcp lies 0.1034 m along its z (Franka's documented flange-to-TCP distance).
  The fingers are not modelled as joints: the open hand's collision shape is nmf-core's
  gripper model, whose spheres nmf attaches to nmf_gripper.

  Collision geometry: cylinders per link, derived from the kinematic skeleton and the
  Panda's outer dimensions (datasheet drawing: link tubes about 0.12-0.13 m across). Each
  link gets a cylinder along the segment from its joint to the next joint where the arm's
  tube runs, and one along its joint axis for the joint housing. They are deliberately a
  little generous. nmf covers each cylinder with spheres (crates/nmf-robot/src/spheres.rs).
-->
<robot name="panda">
  <link name="panda_link0">
    <collision>
      <origin xyz="-0.03 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.14"/></geometry>
    </collision>
  </link>
  <link name="panda_link1">
    <collision>
      <origin xyz="0 0 -0.105" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.17"/></geometry>
    </collision>
  </link>
  <link name="panda_link2">
    <!-- shoulder housing along the joint-2 axis -->
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.13"/></geometry>
    </collision>
    <!-- upper arm, from the shoulder towards joint 3 -->
    <collision>
      <origin xyz="0 -0.11 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>
  <link name="panda_link3">
    <collision>
      <origin xyz="0 0 -0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.04 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.055" length="0.08"/></geometry>
    </collision>
  </link>
  <link name="panda_link4">
    <!-- elbow housing along the joint-4 axis -->
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.13"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.04 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.055" length="0.08"/></geometry>
    </collision>
    <!-- forearm start, towards joint 5 -->
    <collision>
      <origin xyz="-0.0825 0.1 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>
  <link name="panda_link5">
    <collision>
      <origin xyz="0 0 -0.16" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.17"/></geometry>
    </collision>
  </link>
  <link name="panda_link6">
    <!-- wrist housing along the joint-6 axis -->
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.05" length="0.07"/></geometry>
    </collision>
  </link>
  <link name="panda_link7">
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="panda_link8"/>
  <link name="panda_hand"/>
  <link name="nmf_gripper"/>
  <link name="nmf_tcp"/>

  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.1750" effort="87"/>
  </joint>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.1750" effort="87"/>
  </joint>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.1750" effort="87"/>
  </joint>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.1750" effort="87"/>
  </joint>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.6100" effort="12"/>
  </joint>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.6100" effort="12"/>
  </joint>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.6100" effort="12"/>
  </joint>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <joint name="panda_hand_joint" type="fixed">
    <parent link="panda_link8"/>
    <child link="panda_hand"/>
    <origin xyz="0 0 0" rpy="0 0 -0.785398163397448"/>
  </joint>
  <joint name="nmf_gripper_joint" type="fixed">
    <parent link="panda_hand"/>
    <child link="nmf_gripper"/>
    <origin xyz="0 0 0" rpy="0 0 1.5707963267949"/>
  </joint>
  <joint name="nmf_tcp_joint" type="fixed">
    <parent link="nmf_gripper"/>
    <child link="nmf_tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
</robot>
