"""The empirical region of attraction: the scenario's own diagram (discrete plant, motor
model with its current and voltage limits, the controller at its period, the estimator,
everything nonlinear) simulated from initial tilts at rest; the largest tilt that ends
``balanced`` (``cubli_drake.scenario.scoring``), bisected to ``resolution_deg`` (0.1 deg).

Every run goes through the one run function, ``cubli_drake.scenario.run.run``, on a copy
of the scenario with ``initial.tilt_deg`` and ``initial.angular_velocity`` set, released
without disturbances.  Runs go to ``cubli_drake.scenario.parallel.JobRunner`` (all local
cores by default, a spawn-context pool: fork of Drake's threaded parent can deadlock).
A job carries its scenario as the YAML text of ``yaml_dump_typed``, which
``yaml_load_typed`` reads back exactly: the Scenario holds Drake config structs
(MultibodyPlantConfig, SimulatorConfig) that do not pickle.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from ...model.reduced import EdgeModel, ReducedModelError
from ...scenario.builder import resolve_robot
from ...scenario.parallel import JobRunner
from ...scenario.run import run
from ...scenario.schema import Scenario
from .common import as_scenario, finite, report

FLOOR_DEG = 45.0  # the grid's end when the robot has no edge model (a cube's face)


@dataclass
class Run:
    tilt_deg: float
    rate: float  # initial hinge rate [rad/s]
    balanced: bool
    fallen: bool
    max_tilt_deg: float
    max_torque_Nm: float = math.nan  # the largest wheel torque applied
    note: str = ""


@dataclass
class EmpiricalRoa:
    scenario: str
    recovered_deg: float  # the largest tilt that recovered (below the first failure)
    failed_deg: float  # the smallest tilt that did not (inf if none did)
    resolution_deg: float
    runs: List[Run] = field(default_factory=list)
    non_monotonic: List[float] = field(default_factory=list)  # recovered above a failure
    processes: int = 1
    wall_time_s: float = 0.0
    fall_limit_deg: float = math.inf  # the controller's fall cut-off (controller.fall_limit_deg)

    def summary(self) -> dict:
        return {
            "roa_empirical_deg": float(self.recovered_deg),
            # Within a resolution step of the fall cut-off, the controller's latch, not the
            # dynamics, bounds the region.
            "empirical_limited_by_fall_limit": bool(
                self.recovered_deg >= self.fall_limit_deg - 1.0 - self.resolution_deg),
            "empirical_first_failure_deg": finite(self.failed_deg),
            "empirical_resolution_deg": self.resolution_deg,
            "empirical_runs": len(self.runs),
            "empirical_non_monotonic_deg": [float(t) for t in self.non_monotonic],
            "empirical_processes": self.processes,
            "empirical_wall_time_s": self.wall_time_s,
        }


def sweep_scenario(s: Scenario) -> Scenario:
    """The scenario the sweeps run (a copy): released at rest, without disturbances."""
    s = copy.deepcopy(s)
    s.disturbances = []
    s.initial.angular_velocity = [0.0, 0.0, 0.0]
    s.initial.wheel_speed = []
    return s


def sweep_jobs(s: Scenario, initial: Sequence[Tuple[float, float]]) -> List[tuple]:
    """``run_job``'s arguments for initial (tilt [deg], hinge rate [rad/s]) pairs."""
    text = yaml_dump_typed(s)
    return [(text, float(tilt), float(rate)) for tilt, rate in initial]


def run_job(args) -> Run:
    """One simulation from (scenario YAML, tilt [deg], rate [rad/s]); runs in a worker.
    The rate is about the tilt's axis (the hinge, or ``initial.tilt_axis``, default world
    x), in the tilt's sense."""
    text, tilt_deg, rate = args
    s = yaml_load_typed(schema=Scenario, data=text)
    s.initial.tilt_deg = float(tilt_deg)
    axis = np.asarray(s.initial.tilt_axis or [1.0, 0.0, 0.0], float)
    s.initial.angular_velocity = (float(rate) * axis / np.linalg.norm(axis)).tolist()
    try:
        out = run(s).summary()
    except RuntimeError as e:
        # A ball pivot's roll-pitch-yaw joint is singular with the body x axis vertical:
        # on a cube's corner only beyond 54.7 deg of tilt, past the floor in every
        # direction (the ball-pivot plant has no floor).  A run that gets there has fallen.
        # Without the fall latch (``corner.NO_LATCH_DEG``) a corner law keeps pushing as
        # the cube falls over, until its torque or the plant's state is no longer finite.
        text = str(e)
        if "singularity" not in text and "NaN" not in text:
            raise
        return Run(float(tilt_deg), float(rate), False, True, math.nan, math.nan,
                   f"the simulation stopped: {text.splitlines()[0][:120]}")
    return Run(float(tilt_deg), float(rate), bool(out["balanced"]), bool(out["fallen"]),
               float(out["max_tilt_deg"]), float(out.get("max_torque_Nm", math.nan)))


def floor_deg(s: Scenario) -> float:
    """The hinge angle at which a face reaches the floor (``EdgeModel.lying_angle``) [deg];
    ``FLOOR_DEG`` for a robot the edge model does not fit."""
    try:
        return math.degrees(EdgeModel.from_robot(resolve_robot(s)).lying_angle)
    except ReducedModelError:
        return FLOOR_DEG


def empirical_roa(scenario, resolution_deg: float = 0.1, grid_deg: Optional[Sequence[float]] = None,
                  processes: Optional[int] = None, progress: bool = False) -> EmpiricalRoa:
    """The largest initial tilt (at rest) from which the scenario's diagram recovers.

    A grid of tilts (default every 5 deg short of the floor), then parallel bisection of
    [largest recovered below the first failure, first failure]: each round runs one tilt
    per process, splitting the bracket into processes + 1 parts, until it is at most
    ``resolution_deg`` wide.  Any scenario (pivot hinge or not) can be swept.
    """
    t0 = time.perf_counter()
    s = sweep_scenario(as_scenario(scenario))
    floor = floor_deg(s)
    grid = sorted(grid_deg) if grid_deg is not None else list(np.arange(5.0, floor - 1e-9, 5.0))
    with JobRunner(processes, progress=progress) as pool:
        lo, hi, runs = bisect_recovery(pool, s, grid, "tilt", resolution_deg, progress)
    odd = sorted(r.tilt_deg for r in runs if r.balanced and r.tilt_deg > hi)
    return EmpiricalRoa(s.name, lo, hi, resolution_deg, runs, odd, pool.workers,
                        time.perf_counter() - t0,
                        fall_limit_deg=getattr(s.controller, "fall_limit_deg", math.inf))


def bisect_recovery(pool: JobRunner, s: Scenario, grid: Sequence[float], along: str,
                    resolution: float, progress: bool = False) -> Tuple[float, float, List[Run]]:
    """(lo, hi, runs): the largest ``along`` value (``tilt`` [deg] at zero rate, or
    ``rate`` [rad/s] at zero tilt) that recovers below the first that does not, on the
    ``grid``, then bisected on ``pool`` (processes + 1 parts a round) until hi - lo <=
    ``resolution``.  ``s``: a ``sweep_scenario``."""
    if along not in ("tilt", "rate"):
        raise ValueError(f"along: {along!r} is not 'tilt' or 'rate'")

    def point(v):
        return (float(v), 0.0) if along == "tilt" else (0.0, float(v))

    def key(r: Run) -> float:
        return r.tilt_deg if along == "tilt" else r.rate

    runs = pool.map(run_job, sweep_jobs(s, [point(g) for g in sorted(grid)]),
                    f"{s.name}: grid of {len(grid)} {along}s")
    lo, hi = _bracket(runs, key)
    report(progress, f"{s.name}: grid bracket [{lo:.3f}, {hi:.3f}] ({along})")
    k = 0
    while math.isfinite(hi) and hi - lo > resolution + 1e-9:
        pts = np.linspace(lo, hi, pool.workers + 2)[1:-1]
        runs += pool.map(run_job, sweep_jobs(s, [point(p) for p in pts]), f"{s.name}: round {k + 1}")
        lo, hi = _bracket(runs, key)
        k += 1
        report(progress, f"{s.name}: bisection round {k}: [{lo:.3f}, {hi:.3f}] ({along})")
    return lo, hi, runs


def _bracket(runs: List[Run], key=lambda r: r.tilt_deg) -> Tuple[float, float]:
    hi = min((key(r) for r in runs if not r.balanced), default=math.inf)
    lo = max((key(r) for r in runs if r.balanced and key(r) < hi), default=0.0)
    return lo, hi
