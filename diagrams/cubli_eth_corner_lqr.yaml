# Paper 001 section VI: cubli_eth balancing on its corner (ball pivot) with the LQR
# designed on the controllable subsystem (yaw and the vertical angular momentum removed),
# tilt from the six accelerometers (section V).  Held 5 deg off the corner for the 1 s
# start-up (the estimators average the gyro bias; paper 001 Fig. 1: "the Cubli
# (controller) must be started while holding the Cubli near the equilibrium position"),
# then released.
description: "cubli_eth on its corner, LQR with the six-accelerometer tilt estimate"
paper_figure: "paper 001 Figs. 9-12"
robot: cubli_eth
plant:
  pivot: ball
  multibody: {time_step: 0.001}
estimator: !MultiAccelerometer {}
sensors:
  noise: true
controller: !Lqr
  balance: corner
  period: 0.005
  start: 1.0
initial:
  equilibrium: corner
  tilt_deg: 5.0
  hold_until: 1.0
random_seed: 0
duration: 8.0
