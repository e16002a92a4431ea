# Paper 000 sections 4.1-4.2 and 5 (Figs. 13-14, 18-20): cube1d lying on its face, the
# supervisor waits for the AHRS's 1 s start-up, spins the wheel up to 3000 rpm in 5 s
# through the motor model, cuts the motor and triggers the servo brake; the cube flies
# up and the parallel PID catches it in the -6 .. -39 deg window and balances it.
description: "cube1d jump-up from lying and balance: spin-up, brake, flight, catch (AHRS in the loop)"
paper_figure: "paper 000 Figs. 18-20 (the supervisor's modes: Figs. 13-14)"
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
brake:
  kind: modelled
jump:
  target_speed_rpm: 3000.0
  spin_up_time: 5.0
  start: 1.0
initial:
  equilibrium: lying
random_seed: 0
duration: 20.0
