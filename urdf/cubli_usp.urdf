<?xml version="1.0"?>
<!--
  cubli_usp: the Cubli of Bobrow et al. 2021 ("The Cubli: Modeling and Nonlinear Attitude
  Control Utilizing Quaternions", shared/papers/bobrow2021_usp_cubli_quaternion.txt), the
  paper called 003 here.

  Frames.  The body frame B has its origin at the pivot corner O and its axes along the
  cube's edges (paper 003 Fig. 8: x'y'z'); the cube occupies [0, l]^3.

  Numbers (paper 003 Table 1):
    l = 0.15 m, m_s = 0.40 kg, I_s = 2.00e-3 kg m^2 (isotropic, eq. 45),
    m_w = 0.15 kg, I_wxx = 1.25e-4 kg m^2 (axial).
  Positions (paper 003 eqs. 45-48): structure centre of mass r_s = (l/2, l/2, l/2); wheel i
    on the face through O normal to axis i, at its centre: r_w1 = (0, l/2, l/2),
    r_w2 = (l/2, 0, l/2), r_w3 = (l/2, l/2, 0).  Eq. (46) prints r_w1 = (l/2, l/2, l/2) and
    eqs. (47)-(48) print "1/2" for "l/2"; eqs. (57)-(58) are only reproduced with the values
    used here (docs/paper-notes.md).
  Deviation: Table 1's transverse wheel moment I_wyy = 4.00e-5 breaks the triangle
    inequality (I_wxx = 1.25e-4 > 2 I_wyy = 8.0e-5): no rigid body has it.  The axial moment
    is the one the dynamics and the controller feel, so it is kept and the transverse moment
    is that of a disc of the same axial moment and 5 mm thickness:
    I_wxx / 2 + m_w h^2 / 12 = 6.28125e-5 kg m^2 (docs/paper-notes.md gives its effect).
  Effort limit 0.5 N m: the motor torque limit of paper 003 (section V, experiments).
  Friction (Table 2) and the controller rate are in cubli_usp.yaml beside this file.
-->
<robot name="cubli_usp" xmlns:drake="http://drake.mit.edu">
  <link name="body">
    <inertial>
      <origin xyz="0.075 0.075 0.075"/>
      <mass value="0.4"/>
      <inertia ixx="0.002" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/>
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
      <mass value="0.15"/>
      <inertia ixx="0.000125" iyy="6.28125e-05" izz="6.28125e-05" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="disc">
      <origin xyz="0.006 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.06" length="0.008"/></geometry>
      <material name="wheel_1"><color rgba="0.85 0.2 0.2 1"/></material>
    </visual>
    <visual name="spoke">
      <origin xyz="0.011 0 0.03"/>
      <geometry><box size="0.002 0.008 0.06"/></geometry>
      <material name="spoke"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
  </link>
  <joint name="wheel_1_joint" type="continuous">
    <parent link="body"/>
    <child link="wheel_1"/>
    <origin xyz="0.0 0.075 0.075"/>
    <axis xyz="1 0 0"/>
    <limit effort="0.5" velocity="1000"/>
  </joint>
  <transmission type="SimpleTransmission" name="wheel_1_transmission">
    <actuator name="wheel_1_motor"/>
    <joint name="wheel_1_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>

  <link name="wheel_2">
    <inertial>
      <mass value="0.15"/>
      <inertia ixx="6.28125e-05" iyy="0.000125" izz="6.28125e-05" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="disc">
      <origin xyz="0 0.006 0" rpy="1.570796 0 0"/>
      <geometry><cylinder radius="0.06" length="0.008"/></geometry>
      <material name="wheel_2"><color rgba="0.2 0.7 0.2 1"/></material>
    </visual>
    <visual name="spoke">
      <origin xyz="0 0.011 0.03"/>
      <geometry><box size="0.008 0.002 0.06"/></geometry>
      <material name="spoke"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
  </link>
  <joint name="wheel_2_joint" type="continuous">
    <parent link="body"/>
    <child link="wheel_2"/>
    <origin xyz="0.075 0.0 0.075"/>
    <axis xyz="0 1 0"/>
    <limit effort="0.5" velocity="1000"/>
  </joint>
  <transmission type="SimpleTransmission" name="wheel_2_transmission">
    <actuator name="wheel_2_motor"/>
    <joint name="wheel_2_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>

  <link name="wheel_3">
    <inertial>
      <mass value="0.15"/>
      <inertia ixx="6.28125e-05" iyy="6.28125e-05" izz="0.000125" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="disc">
      <origin xyz="0 0 0.006" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.008"/></geometry>
      <material name="wheel_3"><color rgba="0.2 0.3 0.85 1"/></material>
    </visual>
    <visual name="spoke">
      <origin xyz="0.03 0 0.011"/>
      <geometry><box size="0.06 0.008 0.002"/></geometry>
      <material name="spoke"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
  </link>
  <joint name="wheel_3_joint" type="continuous">
    <parent link="body"/>
    <child link="wheel_3"/>
    <origin xyz="0.075 0.075 0.0"/>
    <axis xyz="0 0 1"/>
    <limit effort="0.5" velocity="1000"/>
  </joint>
  <transmission type="SimpleTransmission" name="wheel_3_transmission">
    <actuator name="wheel_3_motor"/>
    <joint name="wheel_3_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>

  <!-- Wheel visuals sit 6 mm inside the face; the wheel frames are at the face centres
       as in paper 003 eqs. (46)-(48). -->
  <!-- Pivot corner O (paper 003 Fig. 8; paper 001 Fig. 5). -->
  <frame name="pivot_corner" link="body" xyz="0 0 0" rpy="0 0 0"/>
  <!-- Edge along B_x through O, for edge balancing (paper 001 Fig. 6). -->
  <frame name="edge_axle" link="body" xyz="0 0 0" rpy="0 0 0"/>
</robot>
