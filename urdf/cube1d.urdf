<?xml version="1.0"?>
<!--
  cube1d: the one-wheel cube of Liao et al. 2020 ("Nonlinear Dynamics and Control of a
  Cube Robot", shared/papers/liao2020_cube_robot_pid.txt), the paper called 000 here.

  Frames.  The body frame B has its origin at the pivot corner O and its axes along the
  cube's edges; the cube occupies [0, s]^3.  The axle of paper 000 is the edge along B_x
  through O (frame "edge_axle").  Upright on the axle means the diagonal (0, 1, 1)/sqrt(2)
  is vertical, theta_P = 0 of paper 000 eq. (3).

  Numbers (paper 000 Table 1 unless said otherwise):
    m_P = 0.723 kg, l_P = 0.095 m, I_P^O = 1.37e-2 kg m^2 (body about the axle)
    m_w = 0.162 kg, l_w = 0.11 m,  I_w = 0.3267e-3 kg m^2 (wheel about its spin axis)
  Derived or assumed (docs/paper-notes.md):
    s = sqrt(2) l_w = 0.155563 m: the paper gives no side length; its motor sits at the
      centre of a face (section 2.3), which is l_w from the axle when s = sqrt(2) l_w.
    Body centre of mass on the diagonal at l_P from the axle and on the mid-plane x = s/2:
      (0.077782, 0.067175, 0.067175).
    Body inertia about its centre of mass: I_P^O - m_P l_P^2 = 7.174925e-3 kg m^2 about the
      axle direction (parallel-axis theorem); the paper gives no other moment, so the
      central inertia is taken isotropic.
    Wheel centre on the diagonal at l_w, mid-plane: (0.077782, 0.077782, 0.077782).
    Wheel transverse moments: I_w / 2 + m_w h^2 / 12 with h = 10 mm (thin disc), 1.6470e-4.
    Effort limit: stall torque at the 20 V supply of section 5, K_t V / R_m
      = 38.6e-3 * 20 / 0.8158 = 0.946310 N m.
  Friction (C_P, C_w), motor constants and the brake are in cube1d.yaml beside this file.
-->
<robot name="cube1d" xmlns:drake="http://drake.mit.edu">
  <link name="body">
    <inertial>
      <origin xyz="0.0777817459305202 0.067175144212722 0.067175144212722"/>
      <mass value="0.723"/>
      <inertia ixx="7.174925e-3" iyy="7.174925e-3" izz="7.174925e-3" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="shell">
      <origin xyz="0.0777817459305202 0.0777817459305202 0.0777817459305202"/>
      <geometry><box size="0.15556349186104 0.15556349186104 0.15556349186104"/></geometry>
      <material name="shell"><color rgba="0.75 0.78 0.82 0.35"/></material>
    </visual>
    <visual name="axle_marker">
      <origin xyz="0.0777817459305202 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.003" length="0.17"/></geometry>
      <material name="axle"><color rgba="0.2 0.2 0.2 1"/></material>
    </visual>
    <!-- Collision: eight 2 mm spheres, one in each corner, tangent to the faces.  On a flat
         floor only a cube's corners can touch, so these carry every contact (face, edge,
         corner); spheres keep point contact smooth and differentiable (a box-box pair has
         no AutoDiff support, and face-on-ground box contact chatters; design.md). -->
    <collision name="corner_0">
      <origin xyz="0.002000 0.002000 0.002000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_1">
      <origin xyz="0.002000 0.002000 0.15356349186104"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_2">
      <origin xyz="0.002000 0.15356349186104 0.002000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_3">
      <origin xyz="0.002000 0.15356349186104 0.15356349186104"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_4">
      <origin xyz="0.15356349186104 0.002000 0.002000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_5">
      <origin xyz="0.15356349186104 0.002000 0.15356349186104"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_6">
      <origin xyz="0.15356349186104 0.15356349186104 0.002000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_7">
      <origin xyz="0.15356349186104 0.15356349186104 0.15356349186104"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
  </link>

  <link name="wheel">
    <inertial>
      <mass value="0.162"/>
      <inertia ixx="0.3267e-3" iyy="1.6470e-4" izz="1.6470e-4" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="disc">
      <origin rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.05" length="0.01"/></geometry>
      <material name="wheel"><color rgba="0.85 0.35 0.1 1"/></material>
    </visual>
    <visual name="spoke">
      <!-- A dark spoke so that the wheel's spin is visible. -->
      <origin xyz="0.006 0 0.025"/>
      <geometry><box size="0.002 0.008 0.05"/></geometry>
      <material name="spoke"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
  </link>

  <joint name="wheel_joint" type="continuous">
    <parent link="body"/>
    <child link="wheel"/>
    <origin xyz="0.0777817459305202 0.0777817459305202 0.0777817459305202"/>
    <axis xyz="1 0 0"/>
    <limit effort="0.946310" velocity="1000"/>
  </joint>
  <transmission type="SimpleTransmission" name="wheel_transmission">
    <actuator name="wheel_motor"/>
    <joint name="wheel_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>

  <!-- The axle edge (paper 000 Fig. 4): origin at O, x along the edge. -->
  <frame name="edge_axle" link="body" xyz="0 0 0" rpy="0 0 0"/>
  <!-- The pivot corner O, for the ball pivot. -->
  <frame name="pivot_corner" link="body" xyz="0 0 0" rpy="0 0 0"/>
  <!-- Brake pad (paper 000 section 2.2, Figs. 6-8): at the wheel rim, 5 mm beside the disc,
       pushing along -x onto the disc face. -->
  <frame name="brake_pad" link="body" xyz="0.088782 0.077782 0.117782" rpy="0 0 0"/>
</robot>
