# Edge balancing with LQR (paper 001 section VI's design on the edge): cubli_usp on the hinge,
# discrete LQR at 5 ms from Drake's linearization, true state, released 5 deg off upright.
description: "cubli_usp on its edge (hinge), discrete LQR, released at 5 deg"
# paper_figure: none (no paper shows edge balancing with LQR; the panels are paper 000 Figs. 15-17's)
robot: cubli_usp
plant:
  pivot: hinge
  multibody: {time_step: 0.001}
estimator: !TrueState {}
controller: !Lqr
  period: 0.005
initial:
  equilibrium: upright
  tilt_deg: 5.0
duration: 6.0
