"""Sweeps: the jump-up threshold against wheel speed (paper 000 eqs. 22-23).

``jump_threshold(robot, brake)``: the cube lies on its face on the hinge with the wheel
spinning at w; the brake is applied at once (no servo delay, motor off, no controller);
the highest tilt it reaches is recorded.  The threshold is the lowest speed that brings
the centre of mass over the axle (tilt 0), found by bisection.  Eq. (23), computed from
the plant's own inertias, is the closed form for the ideal (impulsive) brake:

  w_w = sqrt((2 - sqrt 2) I_C^O g (m l) ) / I_W,   I_C^O about the axle, wheel rigid.

Runs go to all local cores, or to a Dask cluster (``cubli_drake.parallel``).
"""

import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np

RPM = 60.0 / (2 * math.pi)
GRAVITY = 9.81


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


def eq23_threshold(robot) -> float:
    """Paper 000 eq. (23) with I_C^O, m l and I_W taken from the MultibodyPlant."""
    from .plant import edge_axle_frame, mass_properties

    mp = mass_properties(robot)
    axis = edge_axle_frame(robot).rotation().matrix()[:, 0]  # the axle, in the body frame
    I_CO = float(axis @ mp.I_O @ axis)
    com = mp.p_BoBcm - (mp.p_BoBcm @ axis) * axis  # from the axle
    ml = mp.mass * float(np.linalg.norm(com))
    k = [i for i, a in enumerate(mp.wheel_axes_B) if abs(a @ axis) > 0.99][0]
    I_W = float(mp.wheel_axial[k])
    return math.sqrt((2 - math.sqrt(2)) * I_CO * GRAVITY * ml) / I_W


def jump_once(robot: str, brake: str, speed: float, duration: float = 1.5) -> JumpRun:
    """One brake test from lying at ``speed`` [rad/s] (sign chosen to lift it)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from .events import BrakeActuator, BrakeConfig, add_brake
    from .plant import PlantConfig, add_cube_plant, set_equilibrium
    from .robots import load_robot

    spec = load_robot(robot)
    if not spec.brakes:
        raise ValueError(f"robot {spec.name!r} has no brake in its spec")
    bs = spec.brakes[0]
    b = DiagramBuilder()
    cube = add_cube_plant(b, spec, PlantConfig(pivot="hinge"))
    plant = cube.plant
    zero = b.AddSystem(ConstantVectorSource(np.zeros(plant.num_actuators())))
    b.Connect(zero.get_output_port(), plant.get_actuation_input_port())
    on = b.AddSystem(ConstantVectorSource([1.0]))
    cfg = BrakeConfig(kind=brake)
    period = plant.time_step()
    actuator = b.AddSystem(BrakeActuator(cube, bs.wheel_joint, cfg, period, servo_delay=0.0,
                                         friction_torque=bs.friction_torque, hold_time=0.0))
    b.Connect(on.get_output_port(), actuator.GetInputPort("command"))
    b.Connect(add_brake(b, cube, actuator), plant.get_applied_generalized_force_input_port())
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, "lying")  # the lower limit, -45 deg
    joint = plant.GetJointByName(bs.wheel_joint, cube.model)
    lying = cube.pivot_joint.get_angle(pc)
    joint.set_angular_rate(pc, -math.copysign(abs(speed), lying))
    if brake == "ideal":
        from .events import IDEAL_DAMPING

        joint.SetDamping(pc, joint.GetDamping(pc) + IDEAL_DAMPING)
    best = lying
    for t in np.arange(0.005, duration, 0.005):
        sim.AdvanceTo(t)
        theta = cube.pivot_joint.get_angle(pc)
        best = max(best, theta) if lying < 0 else min(best, theta)
    max_tilt = best if lying < 0 else -best
    return JumpRun(speed=abs(speed), max_tilt=max_tilt, reached_upright=max_tilt >= 0.0)


def _job(args):
    return jump_once(*args)


def jump_threshold(robot: str = "cube1d", brake: str = "ideal", speeds: Optional[Sequence[float]] = None,
                   processes: Optional[int] = None, bisections: int = 8, progress: bool = False,
                   scheduler: Optional[str] = None) -> ThresholdResult:
    """Max tilt against wheel speed on a grid, then bisection for the threshold.

    ``speeds`` [rad/s] default: 0.6 to 1.4 times eq. (23)'s value.  ``processes``: the
    pool size (default: all local cores).  ``scheduler``: the address of a Dask
    distributed scheduler; the same jobs then run on that cluster.  The refinement
    narrows the bracket to 1 / 2^bisections of the grid step, splitting it among all
    workers at once (k-section), so more workers take fewer rounds.
    """
    from .parallel import JobRunner

    if brake not in ("ideal", "modelled"):
        raise ValueError(f"brake: {brake!r} is not 'ideal' or 'modelled'")
    if bisections < 0:
        raise ValueError(f"bisections must be >= 0, got {bisections!r}")
    w23 = eq23_threshold(robot)
    grid = list(speeds) if speeds is not None else list(np.linspace(0.6, 1.4, 9) * w23)
    if not grid or min(grid) <= 0:
        raise ValueError(f"speeds must be positive rad/s values, got {grid!r}")
    result = ThresholdResult(robot=robot, brake=brake, closed_form=w23)
    with JobRunner(processes, scheduler, progress) as runner:
        result.runs.extend(runner.map(_job, [(robot, brake, w) for w in grid],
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
            result.runs.extend(runner.map(_job, [(robot, brake, w) for w in pts],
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
