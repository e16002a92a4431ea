"""Sweeps: the jump-up threshold against wheel speed (paper 000 eqs. 22-23).

``jump_threshold(robot, brake)``: the cube lies on its face on the hinge with the wheel
spinning at w; the brake is commanded at once (no servo delay, no hold limit, motors off,
no controller); the highest tilt it reaches is recorded.  The threshold is the lowest
speed that brings the centre of mass over the axle (tilt 0), found by bisection.  Each
brake test is a Scenario (``jump_scenario``) built and run by the one builder and run
function.  Eq. (23), from the plant's own inertias (``EdgeModel.jump_speed``), is the
closed form for the ideal (impulsive) brake:

  w_w = sqrt((2 - sqrt 2) I_C^O g (m l)) / I_W,   I_C^O about the axle, wheel rigid.

Runs go to all local cores, or to a Dask cluster (``cubli_drake.scenario.parallel``).
"""

import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np

from ..control.config import NoController
from ..laws.brake import BRAKE_KINDS, BrakeConfig
from ..model.plant import PlantConfig, build_cube_diagram
from ..model.reduced import EdgeModel
from ..model.robot import load_robot
from ..scenario.builder import build
from ..scenario.run import run_diagram
from ..scenario.schema import BrakeTest, InitialState, Scenario

RPM = 60.0 / (2 * math.pi)


@dataclass
class JumpRun:
    speed: float  # rad/s before the brake
    max_tilt: float  # rad, the highest angle reached (0 = upright; lying is -45 deg)
    reached_upright: bool


@dataclass
class ThresholdResult:
    robot: str
    brake: str
    runs: List[JumpRun] = field(default_factory=list)
    threshold: float = math.nan  # rad/s, the middle of ``bracket``
    closed_form: float = math.nan  # rad/s, eq. (23) from the plant
    # (fastest run that fell back, slowest that got up) [rad/s]; its width, which depends
    # on the grid, ``bisections`` and the number of workers, is the threshold's resolution
    bracket: tuple = (math.nan, math.nan)

    def summary(self) -> dict:
        return {
            "robot": self.robot,
            "brake": self.brake,
            "threshold_rpm": self.threshold * RPM,
            "threshold_bracket_rpm": [self.bracket[0] * RPM, self.bracket[1] * RPM],
            "eq23_threshold_rpm": self.closed_form * RPM,
            "relative_difference": self.threshold / self.closed_form - 1.0,
            "runs": [{"speed_rpm": r.speed * RPM, "max_tilt_deg": math.degrees(r.max_tilt),
                      "reached_upright": r.reached_upright} for r in sorted(self.runs, key=lambda r: r.speed)],
        }


def jump_scenario(robot: str, brake: str, speed: float, duration: float = 1.5,
                  plant: Optional[PlantConfig] = None) -> Scenario:
    """One brake test as a Scenario: lying on the hinge, the braked wheel (the spec's first
    brake) at ``speed`` [rad/s] with the sign that lifts the cube, that brake commanded at
    t = 0 with no servo delay and no hold limit, motors off.  ``plant``: a hinge
    PlantConfig (default ``PlantConfig.of("hinge")``)."""
    spec = load_robot(robot)
    if not spec.brakes:
        raise ValueError(f"robot {spec.name!r} has no brake in its spec")
    if brake not in BRAKE_KINDS:
        raise ValueError(f"brake: {brake!r} is not 'ideal' or 'modelled'")
    plant = plant or PlantConfig.of("hinge")
    if plant.pivot != "hinge":
        raise ValueError(f"plant.pivot: a brake test lies on the hinge, got {plant.pivot!r}")
    _, cube = build_cube_diagram(spec, plant)
    lying = cube.lying_angles[0]  # the "lying" equilibrium's hinge angle (model.plant)
    wheels = [0.0] * spec.num_wheels
    wheels[spec.wheel_joints.index(spec.brakes[0].wheel_joint)] = -math.copysign(abs(speed), lying)
    return Scenario(
        name=f"jump_{spec.name}_{brake}_{abs(speed):.6g}",
        robot=robot,
        plant=plant,
        duration=duration,
        controller=NoController(),
        brake=BrakeConfig(kind=brake, servo_delay=0.0, hold_time=0.0),
        brake_test=BrakeTest(start=0.0, brakes=[0]),
        initial=InitialState(equilibrium="lying", wheel_speed=wheels),
        log_period=0.005,
    )


def jump_once(robot: str, brake: str, speed: float, duration: float = 1.5,
              plant: Optional[PlantConfig] = None) -> JumpRun:
    """One brake test from lying at ``speed`` [rad/s] (sign chosen to lift it); the highest
    tilt from the plant state logged every 5 ms."""
    sd = build(jump_scenario(robot, brake, speed, duration, plant), logs=("plant_state",))
    r = run_diagram(sd)
    theta = r.states[sd.cube.pivot_joint.position_start()]
    lying = theta[0]
    best = float(np.max(theta)) if lying < 0 else float(np.min(theta))
    max_tilt = best if lying < 0 else -best
    return JumpRun(speed=abs(speed), max_tilt=max_tilt, reached_upright=max_tilt >= 0.0)


def _job(args):
    return jump_once(*args)


def jump_threshold(robot: str = "cube1d", brake: str = "ideal",
                   speeds: Optional[Sequence[float]] = None, processes: Optional[int] = None,
                   bisections: int = 8, progress: bool = False,
                   scheduler: Optional[str] = None) -> ThresholdResult:
    """Max tilt against wheel speed on a grid, then bisection for the threshold.

    ``speeds`` [rad/s] default: 0.6 to 1.4 times eq. (23)'s value.  ``processes``: the
    pool size (default: all local cores).  ``scheduler``: the address of a Dask
    distributed scheduler; the same jobs then run on that cluster.  The refinement
    narrows the bracket to 1 / 2^bisections of the grid step, splitting it among all
    workers at once (k-section), so more workers take fewer rounds.
    """
    from ..scenario.parallel import JobRunner

    if brake not in BRAKE_KINDS:
        raise ValueError(f"brake: {brake!r} is not 'ideal' or 'modelled'")
    if bisections < 0:
        raise ValueError(f"bisections must be >= 0, got {bisections!r}")
    spec = load_robot(robot)
    ref = robot  # what the jobs carry (picklable, and checked once here)
    w23 = EdgeModel.from_robot(spec).jump_speed()  # paper 000 eq. (23) from the plant
    grid = list(speeds) if speeds is not None else list(np.linspace(0.6, 1.4, 9) * w23)
    if not grid or min(grid) <= 0:
        raise ValueError(f"speeds must be positive rad/s values, got {grid!r}")
    result = ThresholdResult(robot=spec.name, brake=brake, closed_form=w23)
    with JobRunner(processes, scheduler, progress) as runner:
        result.runs.extend(runner.map(_job, [(ref, brake, w) for w in grid],
                                      label=f"jump-threshold grid ({runner.workers} workers)"))
        bracket = _bracket(result.runs)
        if bracket is None:
            return result
        lo, hi = bracket
        # Each round splits the bracket among the workers, shrinking it by workers + 1,
        # until it is 1 / 2^bisections of the grid's; the bound on rounds also ends it
        # where the speeds' float spacing stops the bracket from shrinking.
        target = (hi - lo) / 2.0**bisections
        rounds = int(math.ceil(bisections / math.log2(runner.workers + 1))) + 1
        for k in range(1, rounds + 1):
            if hi - lo <= target * (1 + 1e-9):
                break
            pts = list(np.linspace(lo, hi, runner.workers + 2)[1:-1])
            result.runs.extend(runner.map(_job, [(ref, brake, w) for w in pts],
                                          label=f"refinement {k}: {lo * RPM:.1f}-{hi * RPM:.1f} rpm"))
            new = _bracket(result.runs)
            if new == (lo, hi):
                break
            lo, hi = new
    result.threshold = 0.5 * (lo + hi)
    result.bracket = (lo, hi)
    return result


def _bracket(runs: Sequence[JumpRun]):
    """(fastest speed that falls back, slowest that gets up above it), or None."""
    up = sorted(r.speed for r in runs if r.reached_upright)
    down = [r.speed for r in runs if not r.reached_upright and up and r.speed < up[0]]
    if not up or not down:
        return None
    return max(down), up[0]
