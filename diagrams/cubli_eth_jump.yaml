# Paper 001 Fig. 2a (face to edge), on the free pivot with ground contact: cubli_eth lies
# on its face, wheel 1 spins up to 2400 rpm (the plant's threshold on the hinge is
# 2083 rpm, eq. (23) from the plant 2073 rpm), its brake fires, the cube pivots on its
# bottom edge and the edge LQR catches it there.  The six-accelerometer estimator is in
# the loop.  Edge to corner (Fig. 2b) is studied
# in cubli_drake.experiments.edge_to_corner.
description: "cubli_eth face to edge on the ground (free pivot), brake wheel 1, LQR catches"
paper_figure: "paper 001 Fig. 2a (face to edge)"
robot: cubli_eth
plant:
  pivot: free
  multibody: {time_step: 0.001}
estimator: !MultiAccelerometer {}
sensors:
  noise: true
  bias_window: 1.0
controller: !Lqr
  period: 0.005
brake:
  kind: modelled
jump:
  target_speed_rpm: 2400.0
  spin_up_time: 3.0
  start: 1.0
initial:
  equilibrium: lying
random_seed: 0
duration: 10.0
