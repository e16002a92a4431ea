"""Paper 001 Fig. 2b, edge to corner: an experiment on the free pivot (ground contact).

cubli_eth stands at rest on its bottom edge (the x edge through O) with wheels 2 and 3
spinning at +-w / sqrt(2), so that their momentum points along the horizontal axis
across the edge, (0, 1, -1) / sqrt(2) in the body.  Both brakes lock at once (ideal
brakes: the impulsive lock, ``cubli_drake.laws.brake``; no servo delay, no hold limit);
the momentum tips the cube about the corner O toward the corner pose, and when the tilt
from it falls below ``capture_deg`` the catch supervisor
(``cubli_drake.laws.supervisor.CatchSupervisor``) releases the pads and enables the
corner LQR (designed on the ball pivot).  The controller sees the true state.

What it shows (tests/test_jump.py): a window of wheel speeds reaches the corner and is
caught (194-222 rad/s at a 4 s run; 192-224 with the old hand-built loop, which locked the
pads from the first plant step and released them at the capturing tick, one plant step
and one controller tick earlier); slower falls back onto the edge, faster tips over to a
face.  The start is the edge at rest, not edge balancing.
"""

import math
from dataclasses import dataclass

import numpy as np

from ..control.config import Lqr, TrueState
from ..laws.brake import BrakeConfig
from ..model.plant import PlantConfig
from ..scenario.run import run
from ..scenario.schema import Catch, InitialState, Scenario

CAUGHT_DEG = 1.0  # caught: captured, and within this of the corner pose at the end


@dataclass
class EdgeToCornerRun:
    wheel_speed: float  # rad/s, the magnitude of the momentum-carrying wheel pair
    closest_deg: float  # the smallest tilt from the corner pose reached
    capture_time: float  # s, when the LQR took over (nan: never)
    final_tilt_deg: float  # from the corner pose, at the end
    caught: bool


def edge_to_corner_scenario(wheel_speed: float, capture_deg: float = 15.0, duration: float = 6.0,
                            direction: float = -1.0) -> Scenario:
    """The move as a Scenario: wheels 2 and 3 at ``direction`` * (w, -w) / sqrt(2), their
    brakes (indices 1 and 2 of the spec's) locked until the catch."""
    if not (math.isfinite(wheel_speed) and wheel_speed > 0):
        raise ValueError(f"wheel_speed: {wheel_speed!r} must be positive [rad/s]")
    w = direction * wheel_speed / math.sqrt(2)
    return Scenario(
        name=f"edge_to_corner_{wheel_speed:.6g}",
        robot="cubli_eth",
        plant=PlantConfig.of("free"),
        duration=duration,
        estimator=TrueState(),
        # The torque goes to the plant's actuation as in the old experiment (no motor model).
        motor=False,
        controller=Lqr(balance="corner", period=0.005, fall_limit_deg=60.0),
        brake=BrakeConfig(kind="ideal", servo_delay=0.0, hold_time=0.0),
        catch=Catch(equilibrium="corner", capture_deg=capture_deg, brakes=[1, 2]),
        initial=InitialState(equilibrium="edge", wheel_speed=[0.0, w, -w]),
        log_period=0.005,
    )


def edge_to_corner(wheel_speed: float, capture_deg: float = 15.0, duration: float = 6.0,
                   direction: float = -1.0) -> EdgeToCornerRun:
    """Run the move (``edge_to_corner_scenario``) and score it from the logs: the tilt from
    the corner pose (the scenario's target) and the catch supervisor's ``caught`` flag."""
    r = run(edge_to_corner_scenario(wheel_speed, capture_deg, duration, direction),
            logs=("plant_state", "caught"))
    caught_flag = r.logs["caught"][0] > 0.5
    capture = float(r.times[np.argmax(caught_flag)]) if np.any(caught_flag) else math.nan
    final = float(r.tilt[-1])
    caught = (not math.isnan(capture)) and final < math.radians(CAUGHT_DEG)
    return EdgeToCornerRun(wheel_speed, math.degrees(float(np.min(r.tilt))), capture,
                           math.degrees(final), caught)
