# Paper 000 section 5: cube1d balancing on its edge axle with the parallel PID at 5 ms
# and the AHRS in the loop (MPU-6050 noise), struck to ~5 deg at t = 3 s (the paper
# strikes it to 5.13 deg).
description: "cube1d on its hinge, parallel PID + AHRS, struck at 3 s"
paper_figure: "paper 000 Figs. 15-17"
robot: cube1d
plant:
  pivot: hinge
  multibody: {time_step: 0.001}
estimator: !Ahrs {}
sensors:
  noise: true
  bias_window: 1.0
controller: !Pid
  period: 0.005
  start: 0.01              # s; one estimator sample after power-on
initial:
  equilibrium: upright
  tilt_deg: 0.0
disturbances:
  # 0.039 N m s of angular impulse about the axle: about 5 deg of peak tilt.
  - start: 3.0
    duration: 0.01
    torque: [3.9, 0.0, 0.0]
random_seed: 0
duration: 20.0
