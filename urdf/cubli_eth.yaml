# Robot spec for cubli_eth (Gajamohan et al. 2013, paper 001; parameters in cubli_eth.urdf).
name: cubli_eth
description: "ETH Zurich Cubli: corner balancing, LQR, six-IMU tilt estimation (Gajamohan et al. 2013, paper 001)"
urdf: cubli_eth.urdf
body: body
wheel_joints: [wheel_1_joint, wheel_2_joint, wheel_3_joint]
actuators: [wheel_1_motor, wheel_2_motor, wheel_3_motor]
cube_side: 0.15               # m; paper 001 abstract
pivot_damping: 0.0
wheel_friction:
  coulomb: 0.0
  viscous: 0.05e-3            # N m s/rad; C_w of eq. (14), value of the IROS 2012 module (cubli_eth.urdf)
  drag: 0.0
motor:
  model: torque               # u is the motor current, eq. (14)
  torque_constant: 25.1e-3    # N m/A; K_m of eq. (14), IROS 2012 Table I value
  resistance: 0.0
  inductance: 0.0
  back_emf_constant: 0.0
  gear_ratio: 1.0
  supply_voltage: 24.0        # V; assumed external supply (paper 001 Fig. 1 caption)
  current_limit: 5.0          # A; assumed
  torque_limit: 0.1255        # N m; K_m x current_limit
controller_period: 0.005      # s; not stated in paper 001, project default
imus:
  # Six MPU-6050, one on each face (paper 001 section II and section V); 2 mm inside the
  # face, z axis along the outward normal.
  - name: imu_x0
    xyz: [0.002, 0.075, 0.075]
    rpy: [0, -1.570796, 0]
    rate: 200.0
  - name: imu_x1
    xyz: [0.148, 0.075, 0.075]
    rpy: [0, 1.570796, 0]
    rate: 200.0
  - name: imu_y0
    xyz: [0.075, 0.002, 0.075]
    rpy: [1.570796, 0, 0]
    rate: 200.0
  - name: imu_y1
    xyz: [0.075, 0.148, 0.075]
    rpy: [-1.570796, 0, 0]
    rate: 200.0
  - name: imu_z0
    xyz: [0.075, 0.075, 0.002]
    rpy: [3.141593, 0, 0]
    rate: 200.0
  - name: imu_z1
    xyz: [0.075, 0.075, 0.148]
    rpy: [0, 0, 0]
    rate: 200.0
encoder:
  # Wheel speeds "come directly from the motor controller" (paper 001 section V):
  # the DEC 36/2's Hall-based speed; its noise (0.5 rad/s) is assumed.
  counts_per_rev: 48
  rate: 200.0
  velocity: driver
  speed_noise: 0.5
brakes:
  # The jump-up brakes of the IROS 2012 Cubli (paper 001 ref. [8]; Fig. 2a: "by suddenly
  # braking its reaction wheels"): one per wheel; values assumed.
  - wheel_joint: wheel_1_joint
    pad_frame: body
    servo_delay: 0.02
    friction_torque: 3.0
    hold_time: 0.3
  - wheel_joint: wheel_2_joint
    pad_frame: body
    servo_delay: 0.02
    friction_torque: 3.0
    hold_time: 0.3
  - wheel_joint: wheel_3_joint
    pad_frame: body
    servo_delay: 0.02
    friction_torque: 3.0
    hold_time: 0.3
sources:
  paper: "shared/papers/gajamohan2013_eth_cubli.txt"
  mass_properties: "assumed, documented in cubli_eth.urdf"
