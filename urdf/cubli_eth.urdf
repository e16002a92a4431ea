<?xml version="1.0"?>
<!--
  cubli_eth: the ETH Zurich Cubli of Gajamohan et al. 2013 ("The Cubli: A Reaction Wheel
  Based 3D Inverted Pendulum", shared/papers/gajamohan2013_eth_cubli.txt), the paper called
  001 here.  That paper gives no parameter table; this is a documented, plausible set.

  Frames.  As for the other cubes: origin at the pivot corner O, axes along the edges
  (paper 001 Fig. 5, frame {B}), the cube occupies [0, 0.15]^3.

  Numbers and their sources:
    side 0.15 m: paper 001 abstract ("a 15 x 15 x 15 cm cube").
    wheel: m_w = 0.204 kg, axial moment 0.57e-3 kg m^2: the reaction wheel of the 1-D
      Cubli module, Gajamohan et al., IROS 2012 (paper 001 ref. [8]), Table I, as carried
      by public re-implementations; the 3-D Cubli uses the same EC-45 flat motor
      (paper 001 section II).  Not checked against the original table here.
    wheel transverse moments: thin disc, axial / 2 + m_w h^2 / 12, h = 10 mm: 2.867e-4.
    wheel centres: on the axis through each face centre next to O, 20 mm inside the
      face (paper 001 Fig. 3 shows the wheels just inside the housing faces).
    housing: m_h = 0.80 kg (aluminium housing, three EC-45 flat stators at about 75 g
      each, electronics; assumed), centre of mass at the cube centre, central moment of a
      thin-walled cube, 5/18 m_h s^2 = 5.0e-3 kg m^2 (assumed).
    effort limit: K_m times a 5 A current limit, 25.1e-3 * 5 = 0.1255 N m (K_m from
      IROS 2012 Table I; the current limit is an assumption within the DEC 36/2 driver's
      range).
  Motor and friction constants are in cubli_eth.yaml beside this file.
-->
<robot name="cubli_eth" xmlns:drake="http://drake.mit.edu">
  <link name="body">
    <inertial>
      <origin xyz="0.075 0.075 0.075"/>
      <mass value="0.8"/>
      <inertia ixx="0.005" iyy="0.005" izz="0.005" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="shell">
      <origin xyz="0.075 0.075 0.075"/>
      <geometry><box size="0.15 0.15 0.15"/></geometry>
      <material name="shell"><color rgba="0.75 0.78 0.82 0.35"/></material>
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
      <origin xyz="0.002000 0.002000 0.148000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_2">
      <origin xyz="0.002000 0.148000 0.002000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_3">
      <origin xyz="0.002000 0.148000 0.148000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_4">
      <origin xyz="0.148000 0.002000 0.002000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_5">
      <origin xyz="0.148000 0.002000 0.148000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_6">
      <origin xyz="0.148000 0.148000 0.002000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>
    <collision name="corner_7">
      <origin xyz="0.148000 0.148000 0.148000"/>
      <geometry><sphere radius="0.002"/></geometry>
      <drake:proximity_properties><drake:mu_static value="0.6"/><drake:mu_dynamic value="0.5"/></drake:proximity_properties>
    </collision>

  </link>

  <link name="wheel_1">
    <inertial>
      <mass value="0.204"/>
      <inertia ixx="0.00057" iyy="0.0002867" izz="0.0002867" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="disc">
      <origin rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.055" length="0.008"/></geometry>
      <material name="wheel_1"><color rgba="0.85 0.2 0.2 1"/></material>
    </visual>
    <visual name="spoke">
      <origin xyz="0.005 0 0.0275"/>
      <geometry><box size="0.002 0.008 0.055"/></geometry>
      <material name="spoke"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
  </link>
  <joint name="wheel_1_joint" type="continuous">
    <parent link="body"/>
    <child link="wheel_1"/>
    <origin xyz="0.02 0.075 0.075"/>
    <axis xyz="1 0 0"/>
    <limit effort="0.1255" velocity="1000"/>
  </joint>
  <transmission type="SimpleTransmission" name="wheel_1_transmission">
    <actuator name="wheel_1_motor"/>
    <joint name="wheel_1_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>

  <link name="wheel_2">
    <inertial>
      <mass value="0.204"/>
      <inertia ixx="0.0002867" iyy="0.00057" izz="0.0002867" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="disc">
      <origin rpy="1.570796 0 0"/>
      <geometry><cylinder radius="0.055" length="0.008"/></geometry>
      <material name="wheel_2"><color rgba="0.2 0.7 0.2 1"/></material>
    </visual>
    <visual name="spoke">
      <origin xyz="0 0.005 0.0275"/>
      <geometry><box size="0.008 0.002 0.055"/></geometry>
      <material name="spoke"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
  </link>
  <joint name="wheel_2_joint" type="continuous">
    <parent link="body"/>
    <child link="wheel_2"/>
    <origin xyz="0.075 0.02 0.075"/>
    <axis xyz="0 1 0"/>
    <limit effort="0.1255" velocity="1000"/>
  </joint>
  <transmission type="SimpleTransmission" name="wheel_2_transmission">
    <actuator name="wheel_2_motor"/>
    <joint name="wheel_2_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>

  <link name="wheel_3">
    <inertial>
      <mass value="0.204"/>
      <inertia ixx="0.0002867" iyy="0.0002867" izz="0.00057" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="disc">
      <origin rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.008"/></geometry>
      <material name="wheel_3"><color rgba="0.2 0.3 0.85 1"/></material>
    </visual>
    <visual name="spoke">
      <origin xyz="0.0275 0 0.005"/>
      <geometry><box size="0.055 0.008 0.002"/></geometry>
      <material name="spoke"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
  </link>
  <joint name="wheel_3_joint" type="continuous">
    <parent link="body"/>
    <child link="wheel_3"/>
    <origin xyz="0.075 0.075 0.02"/>
    <axis xyz="0 0 1"/>
    <limit effort="0.1255" velocity="1000"/>
  </joint>
  <transmission type="SimpleTransmission" name="wheel_3_transmission">
    <actuator name="wheel_3_motor"/>
    <joint name="wheel_3_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>

  <!-- Pivot corner O (paper 003 Fig. 8; paper 001 Fig. 5). -->
  <frame name="pivot_corner" link="body" xyz="0 0 0" rpy="0 0 0"/>
  <!-- Edge along B_x through O, for edge balancing (paper 001 Fig. 6). -->
  <frame name="edge_axle" link="body" xyz="0 0 0" rpy="0 0 0"/>
</robot>
