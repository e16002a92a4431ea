"""Paper 001 Fig. 2b, edge to corner: an experiment on the free pivot (ground contact).

cubli_eth stands at rest on its bottom edge (the x edge through O) with wheels 2 and 3
spinning at +-w / sqrt(2), so that their momentum points along the horizontal axis
across the edge, (0, 1, -1) / sqrt(2) in the body.  Both brakes lock at once (ideal
brakes: implicit joint damping, cubli_drake.events); the momentum tips the cube about
the corner O toward the corner pose, and when the tilt from it falls below
``capture_deg`` the corner LQR (designed on the ball pivot) is switched on and the pads
released.  The controller sees the true state.

What it shows (tests/test_jump.py): a window of wheel speeds reaches the corner and is
caught (200-220 rad/s); slower falls back onto the edge, faster tips over to a face.
This is not yet a supervisor mode: the start is the edge at rest, not edge balancing.
"""

import math
from dataclasses import dataclass

from .events import IDEAL_DAMPING


@dataclass
class EdgeToCornerRun:
    wheel_speed: float  # rad/s, the magnitude of the momentum-carrying wheel pair
    closest_deg: float  # the smallest tilt from the corner pose reached
    capture_time: float  # s, when the LQR took over (nan: never)
    final_tilt_deg: float  # from the corner pose, at the end
    caught: bool


def edge_to_corner(wheel_speed: float, capture_deg: float = 15.0, duration: float = 6.0,
                   direction: float = -1.0) -> EdgeToCornerRun:
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from .control.lqr import LqrController, design_lqr
    from .plant import PlantConfig, add_cube_plant, equilibrium_pose, set_equilibrium
    from .true_state import TrueState

    if not (math.isfinite(wheel_speed) and wheel_speed > 0):
        raise ValueError(f"wheel_speed: {wheel_speed!r} must be positive [rad/s]")
    b = DiagramBuilder()
    cube = add_cube_plant(b, "cubli_eth", PlantConfig(pivot="free"))
    plant = cube.plant
    truth = b.AddSystem(TrueState(cube))
    b.Connect(plant.get_state_output_port(), truth.get_input_port())
    lqr = b.AddSystem(LqrController(design_lqr("cubli_eth", "ball", "corner", period=0.005),
                                    gated=True, fall_limit=math.radians(60)))
    for p in ("quaternion", "angular_velocity", "wheel_angle", "wheel_speed"):
        b.Connect(truth.GetOutputPort(p), lqr.GetInputPort(p))
    b.Connect(lqr.GetOutputPort("torque"), plant.get_actuation_input_port())
    sim = Simulator(b.Build())
    ctx = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    lc = lqr.GetMyMutableContextFromRoot(ctx)
    lqr.GetInputPort("enable").FixValue(lc, [0.0])
    set_equilibrium(cube, pc, "edge")
    w2, w3 = cube.wheel_joints[1], cube.wheel_joints[2]
    w2.set_angular_rate(pc, direction * wheel_speed / math.sqrt(2))
    w3.set_angular_rate(pc, -direction * wheel_speed / math.sqrt(2))
    base = w2.GetDamping(pc)
    for j in (w2, w3):
        j.SetDamping(pc, IDEAL_DAMPING)
    up_corner = equilibrium_pose(cube, "corner").rotation().matrix().T @ [0.0, 0.0, 1.0]
    closest, capture, tilt = math.inf, math.nan, math.inf
    T = 0.005
    for k in range(1, int(round(duration / T)) + 1):
        sim.AdvanceTo(k * T)
        R = plant.EvalBodyPoseInWorld(pc, cube.body).rotation().matrix()
        tilt = math.acos(max(-1.0, min(1.0, float((R.T @ [0.0, 0.0, 1.0]) @ up_corner))))
        closest = min(closest, tilt)
        if math.isnan(capture) and tilt < math.radians(capture_deg):
            capture = k * T
            for j in (w2, w3):
                j.SetDamping(pc, base)
            lqr.GetInputPort("enable").FixValue(lc, [1.0])
    caught = (not math.isnan(capture)) and tilt < math.radians(1.0)
    return EdgeToCornerRun(wheel_speed, math.degrees(closest), capture, math.degrees(tilt), caught)
