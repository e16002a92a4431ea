# Paper 003 Exp. 3: 0.2 N m for 0.2 s on the x and y motors while balancing on the
# corner with the feedback linearization.  Set `controller: !EulerPd {}` (or
# `--set 'controller=!EulerPd {}'`) for the
# linear baseline of Fig. 27.
description: "cubli_usp on its corner, 0.2 N m for 0.2 s on the x and y motors (Exp. 3)"
paper_figure: "paper 003 Fig. 28 (Exp. 3; Fig. 27 with controller: !EulerPd)"
robot: cubli_usp
plant:
  pivot: ball
  multibody: {time_step: 0.001}
estimator: !TrueState {}
controller: !FeedbackLinearization
  period: 0.005
initial:
  equilibrium: corner
disturbances:
  - start: 1.0
    duration: 0.2
    torque: [0.2, 0.2, 0.0]
    applied_to: motors
duration: 6.0
