# Robot spec for cube1d: what its URDF cannot hold.  Loaded by cubli_drake.robots with
# Drake's yaml_load_typed into RobotSpec; every number cites its source.
name: cube1d
description: "One-wheel cube on an edge axle with a servo brake (Liao et al. 2020, paper 000)"
urdf: cube1d.urdf
body: body
wheel_joints: [wheel_joint]
actuators: [wheel_motor]
cube_side: 0.15556349186104   # m; sqrt(2) l_w, see cube1d.urdf
pivot_damping: 1.02e-3        # N m s/rad; C_P, paper 000 Table 1 (printed unit kg m^2 s^2)
wheel_friction:
  coulomb: 0.0
  viscous: 0.6e-3             # N m s/rad; C_w, paper 000 Table 1 (printed unit kg m^2 s^2)
  drag: 0.0
motor:
  model: voltage              # paper 000 eqs. (4)-(5), PWM-driven brushless motor
  torque_constant: 38.6e-3    # N m/A; K_t, Table 1
  resistance: 0.8158          # ohm; R_m, Table 1
  inductance: 3.6e-3          # H; L_a, Table 1
  back_emf_constant: 1.78e-2  # V s/rad; K_e, Table 1 (printed unit "v web^-1 s")
  gear_ratio: 30.0            # n, Table 1 ("pulley ratio"; see docs/paper-notes.md)
  supply_voltage: 20.0        # V; section 5
  current_limit: 0.0          # A; 0 = none (limited by the supply)
  torque_limit: 0.946310      # N m; stall torque K_t V / R_m, as the URDF effort limit
controller_period: 0.005      # s; T_d, section 5
imus:
  # One MPU-6050 "on the cube robot's backside" (section 2.3): here on face x = 0, centred.
  - name: imu
    xyz: [0.005, 0.012, 0.012]
    rpy: [0.0, 0.0, 0.0]
    rate: 200.0               # Hz; section 3.4 sampling frequency
encoder:
  # "The optical encoder of the brushless motor" (paper 000 section 2.3); its resolution
  # is not given: 2048 counts/rev assumed, differenced at the 200 Hz control loop.
  counts_per_rev: 2048
  rate: 200.0
  velocity: difference
  speed_noise: 0.0
brakes:
  - wheel_joint: wheel_joint
    pad_frame: brake_pad
    servo_delay: 0.05         # s; assumed (ES08MAII servo, section 2.3, ~0.1 s / 60 deg)
    friction_torque: 5.0      # N m; assumed: stops 3000 rpm in ~7 ms (an impact, section 2.2)
    hold_time: 0.3            # s; assumed time the pad stays on before release
sources:
  paper: "shared/papers/liao2020_cube_robot_pid.txt"
  mass_properties: "Table 1"
  side_length: "derived, s = sqrt(2) l_w (motor at a face centre, section 2.3)"
