# Paper 001 section IV (Figs. 6-8): cubli_eth balancing on its edge (hinge) under the
# nominal edge LQR, the closed loop of the frequency-domain system identification
# (cubli_drake.analysis.sysid).  The six-accelerometer estimator (paper 001 section V) and the
# MPU-6050 and motor-driver speed noise models are in the loop; the cube is held upright
# for the 1 s gyro-bias window, then released to the controller.
#
# `cubli-drake sysid diagrams/cubli_eth_edge_sysid.yaml --json` runs
# cubli_drake.analysis.sysid.run_sysid on this closed loop.  It fills the scenario's
# `excitation` field (left empty here) from its arguments, defaulting to the paper's: R = 4
# realizations x P = 7 periods of a 10 s flat random-phase multisine, 0.1 to 5 Hz on the
# 0.1 Hz grid, 0.1 A per line, plus a 2 A DC line (friction; see the sysid module), added
# to the controller's current command at the motor input (Fig. 7).  run_sysid simulates
# its own length (start-up + R x (1 + P) x 10 s); `duration` below is what
# `cubli-drake simulate` runs: the unexcited closed loop.
#
# The plant is continuous (time_step 0): with the controller's zero-order hold the
# sampled data then follow the ZOH discretization of eq. (23) exactly.
description: "cubli_eth on its edge under the nominal LQR, six-accelerometer estimate: the sysid closed loop (paper 001 section IV)"
paper_figure: "paper 001 Figs. 6-7, unexcited (the Bode plot, Fig. 8: cubli-drake sysid --out)"
robot: cubli_eth
plant:
  pivot: hinge
  multibody: {time_step: 0.0}
estimator: !MultiAccelerometer {}
sensors:
  noise: true
controller: !Lqr
  period: 0.005
  start: 1.0
initial:
  equilibrium: upright
  tilt_deg: 0.0
  hold_until: 1.0
random_seed: 0
duration: 10.0
