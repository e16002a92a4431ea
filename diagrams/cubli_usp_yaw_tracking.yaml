# Paper 003 Exp. 2: a sinusoidal yaw reference (30 deg at 0.2 Hz) keeps the wheel speeds
# bounded while balancing on the corner.
description: "cubli_usp on its corner tracking a sinusoidal yaw reference (Exp. 2)"
paper_figure: "paper 003 Fig. 26 (Exp. 2)"
robot: cubli_usp
plant:
  pivot: ball
  multibody: {time_step: 0.001}
estimator: !TrueState {}
controller: !FeedbackLinearization
  period: 0.005
  yaw_amplitude_deg: 30.0
  yaw_frequency_hz: 0.2
initial:
  equilibrium: corner
duration: 10.0
