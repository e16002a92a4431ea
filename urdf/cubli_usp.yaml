# Robot spec for cubli_usp (Bobrow et al. 2021, paper 003).
name: cubli_usp
description: "Three-wheel Cubli with quaternion feedback linearization (Bobrow et al. 2021, paper 003)"
urdf: cubli_usp.urdf
body: body
wheel_joints: [wheel_1_joint, wheel_2_joint, wheel_3_joint]
actuators: [wheel_1_motor, wheel_2_motor, wheel_3_motor]
cube_side: 0.15               # m; l, paper 003 Table 1
pivot_damping: 0.0            # N m s/rad; surface friction b of eq. (77) is not given
wheel_friction:               # paper 003 eq. (76), Table 2
  coulomb: 2.46e-3            # N m; tau_c
  viscous: 1.06e-5            # N m s/rad; b_w
  drag: 1.70e-8               # N m s^2/rad^2; c_d
motor:
  model: torque               # ESCON 50/5 current set-point (section V)
  torque_constant: 0.0        # not given; the controller commands torque directly
  resistance: 0.0
  inductance: 0.0
  back_emf_constant: 0.0
  gear_ratio: 1.0
  supply_voltage: 22.2        # V; 6S LiPo, section V
  current_limit: 0.0
  torque_limit: 0.5           # N m; section V ("torques above 0.5 N.m")
controller_period: 0.005      # s; not stated in paper 003, project default
imus:
  # One LSM9DS1 "placed anywhere" (section I); here at the centre of face z = l.
  - name: imu
    xyz: [0.075, 0.075, 0.145]
    rpy: [0.0, 0.0, 0.0]
    rate: 200.0               # Hz; assumed
encoder:
  # Hall sensors of the Maxon EC 45 flat (8 pole pairs x 6 states = 48 per rev); the
  # paper's second-order observer (section V) turns them into speed.
  counts_per_rev: 48
  rate: 200.0
  velocity: difference
  speed_noise: 0.0
brakes: []
sources:
  paper: "shared/papers/bobrow2021_usp_cubli_quaternion.txt"
  mass_properties: "Table 1 and eqs. (45)-(48); transverse wheel moment corrected"
  friction: "Table 2, eq. (76)"
