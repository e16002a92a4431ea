# Paper 003 Exp. 1: cubli_usp on its corner with the quaternion feedback linearization,
# zeta = sqrt(2)/2, omega_n = the plant's open-loop pole (8.25 rad/s, not eq. 94's
# 11.67), alpha = 0.2; held 10 deg from the corner while the complementary filter (one
# IMU, paper 003 section V) averages its gyro bias, released at 1 s.  Paper: stabilized
# in under 1 s, the wheels decay in about 5 s.
description: "cubli_usp on its corner, feedback linearization + complementary filter, released at 10 deg (Exp. 1)"
paper_figure: "paper 003 Figs. 24-25 (Exp. 1)"
robot: cubli_usp
plant:
  pivot: ball
  multibody: {time_step: 0.001}
estimator: !ComplementaryFilter {}
sensors: {noise: true, bias_window: 1.0}
controller: !FeedbackLinearization
  period: 0.005
  start: 1.0
  zeta: 0.7071067811865476
  omega_n: 0.0
  alpha: 0.2
initial:
  equilibrium: corner
  tilt_deg: 10.0
  hold_until: 1.0
random_seed: 0
duration: 9.0
