# Paper 001 Fig. 2, the whole jump-up in one run, on the free pivot with ground contact and
# friction: cubli_eth lies on its face, spins wheel 1 up, brakes it and jumps to its edge
# (Fig. 2a), balances there with the edge LQR, spins wheels 2 and 3 up while balancing,
# brakes them and rises onto its corner, where the corner LQR catches it (Fig. 2b).  One
# supervisor (cubli_drake.laws.chain) switches the controllers at each catch.  The
# six-accelerometer tilt estimate, the gyros, the encoders and the modelled brake pads
# (3 N m, 20 ms servo delay) are in the loop.  Both spin-up speeds are the plant's
# momentum-and-energy thresholds (cubli_drake.model.stage_design: 2003 rpm for the edge,
# 210 rad/s for the corner pair) times the corner block's factors: the pads take ~50 ms to
# stop a wheel, not one step, so the corner needs 1.14 times the impulsive threshold
# (docs/paper-notes.md).
description: "cubli_eth face -> edge -> corner on the ground: jump, edge LQR, corner spin-up, brake, corner LQR"
paper_figure: "paper 001 Fig. 2 (a: face to edge, b: edge to corner)"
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
  spin_up_time: 2.0
  start: 1.0
  # The catchable band of edge spin-up speeds is narrow (the saturated edge LQR absorbs
  # little energy): a jump that undershoots by 8.8 deg at 1.00 overshoots the edge at 1.15
  # (docs/paper-notes.md), so a retry steps up by 7 %, not paper 000's 15 %.
  retry_factor: 1.07
corner:
  speed_factor: 1.14
  edge_speed_factor: 1.15
  spin_up_time: 2.0
initial:
  equilibrium: lying
random_seed: 0
duration: 16.0  # the nominal chain is on its corner at 6.3 s; the rest is time for the bounded retries
