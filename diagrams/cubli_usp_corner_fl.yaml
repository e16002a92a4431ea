# Paper 003 Exp. 1: cubli_usp on its corner with the quaternion feedback linearization,
# zeta = sqrt(2)/2, omega_n = the plant's open-loop pole (8.25 rad/s, not eq. 94's
# 11.67), alpha = 0.2; released 10 deg from the corner.  Paper: stabilized in under 1 s,
# the wheels decay in about 5 s.
description: "cubli_usp on its corner, feedback linearization, released at 10 deg (Exp. 1)"
robot: cubli_usp
plant:
  pivot: ball
  time_step: 0.001
estimator: true_state
controller:
  type: feedback_linearization
  period: 0.005
  zeta: 0.7071067811865476
  omega_n: 0.0
  alpha: 0.2
initial:
  equilibrium: corner
  tilt_deg: 10.0
duration: 8.0
