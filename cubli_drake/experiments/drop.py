"""Drop a cube on the floor with the motors off: the first check of the contact model.

``cubli-drake demo`` ran this for every robot until the jump-up demo replaced it, and
the tests use it to show that a free cube comes to rest on a face.  The drop is a
Scenario (``drop_scenario``): the free pivot, no controller, released at rest from an
``initial.orientation`` with its lowest point ``initial.height`` above the floor
(``cubli_drake.scenario.builder.initial_plant_state``), the plant state logged at every
plant step.
"""

import math
import sys
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..control.config import NoController
from ..model import physics
from ..model.plant import PlantConfig
from ..scenario.builder import build
from ..scenario.run import run_diagram
from ..scenario.schema import InitialState, Scenario


@dataclass
class DropResult:
    robot: str
    height: float  # [m] of the lowest point at release
    duration: float  # [s] simulated
    time_step: float
    rest_face: str
    rest_face_angle_deg: float
    final_speed: float  # [m/s] largest point-speed bound |v| + |w| r
    max_penetration_mm: float
    energy_initial: float
    energy_max: float
    energy_final: float
    nan_free: bool
    wall_time_s: float
    times: np.ndarray = field(repr=False, default=None)
    energy: np.ndarray = field(repr=False, default=None)
    lowest: np.ndarray = field(repr=False, default=None)

    @property
    def realtime_factor(self) -> float:
        return self.duration / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    def summary(self) -> dict:
        return {
            "robot": self.robot,
            "drop_height_m": self.height,
            "duration_s": self.duration,
            "time_step_s": self.time_step,
            "rest_face": self.rest_face,
            "rest_face_angle_deg": self.rest_face_angle_deg,
            "final_speed_m_per_s": self.final_speed,
            "max_penetration_mm": self.max_penetration_mm,
            "energy_initial_J": self.energy_initial,
            "energy_max_J": self.energy_max,
            "energy_final_J": self.energy_final,
            "nan_free": self.nan_free,
            "wall_time_s": self.wall_time_s,
            "realtime_factor": self.realtime_factor,
        }


def random_orientation(seed: int) -> np.ndarray:
    """A uniformly random unit quaternion [w, x, y, z] (Shoemake), reproducible by seed."""
    rng = np.random.default_rng(seed)
    u1, u2, u3 = rng.random(3)
    q = np.array([
        np.sqrt(u1) * np.cos(2 * np.pi * u3),
        np.sqrt(1 - u1) * np.sin(2 * np.pi * u2),
        np.sqrt(1 - u1) * np.cos(2 * np.pi * u2),
        np.sqrt(u1) * np.sin(2 * np.pi * u3),
    ])
    return q / np.linalg.norm(q)


def drop_scenario(robot: str, height: float = 0.30,
                  quaternion_wxyz: Optional[np.ndarray] = None, seed: int = 0,
                  duration: float = 3.0, config: Optional[PlantConfig] = None) -> Scenario:
    """The drop as a Scenario: released at rest from ``quaternion_wxyz`` (default: a random
    orientation from ``seed``) with its lowest point ``height`` [m] above the floor."""
    config = config or PlantConfig.of("free")
    if config.pivot != "free":
        raise ValueError(f"pivot: a drop needs the 'free' pivot, got {config.pivot!r}")
    if not (height >= 0.0 and np.isfinite(height)):
        raise ValueError(f"height: {height!r} must be a non-negative distance in metres")
    if not (duration > 0.0 and np.isfinite(duration)):
        raise ValueError(f"duration: {duration!r} must be positive")
    q = np.asarray(quaternion_wxyz if quaternion_wxyz is not None else random_orientation(seed), float)
    name = str(robot)
    return Scenario(
        name=f"drop_{name}_{seed}",
        robot=robot,
        plant=config,
        random_seed=seed,
        duration=duration,
        controller=NoController(),
        initial=InitialState(equilibrium="lying", orientation=[float(v) for v in q / np.linalg.norm(q)],
                             height=float(height)),
        log_period=config.time_step if config.time_step > 0 else 1e-3,
    )


def simulate_drop(
    robot: str,
    height: float = 0.30,
    quaternion_wxyz: Optional[np.ndarray] = None,
    seed: int = 0,
    duration: float = 3.0,
    config: Optional[PlantConfig] = None,
    meshcat=None,
) -> DropResult:
    """Release the cube at rest with its lowest point ``height`` above the floor."""
    s = drop_scenario(robot, height, quaternion_wxyz, seed, duration, config)
    sd = build(s, meshcat, logs=("plant_state",))
    r = run_diagram(sd, meshcat=meshcat)
    cube = sd.cube
    plant = cube.plant
    times, states = r.times, r.states
    scratch = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(scratch, sd.initial_state)
    energy_initial = physics.total_energy(cube, scratch)
    energy = np.empty(len(times))
    lowest = np.empty(len(times))
    for k in range(len(times)):
        plant.SetPositionsAndVelocities(scratch, states[:, k])
        energy[k] = physics.total_energy(cube, scratch)
        lowest[k] = physics.lowest_point_height(cube, scratch)
    plant.SetPositionsAndVelocities(scratch, states[:, -1])
    face, angle = physics.face_down(cube, scratch)
    v = plant.EvalBodySpatialVelocityInWorld(scratch, cube.body)
    final_speed = float(
        np.linalg.norm(v.translational()) + np.linalg.norm(v.rotational()) * sd.spec.cube_side * math.sqrt(3)
    )
    return DropResult(
        robot=sd.spec.name,
        height=height,
        duration=duration,
        time_step=s.plant.time_step,
        rest_face=face,
        rest_face_angle_deg=float(np.degrees(angle)),
        final_speed=final_speed,
        max_penetration_mm=float(max(0.0, -lowest.min()) * 1e3),
        energy_initial=energy_initial,
        energy_max=float(energy.max()),
        energy_final=float(energy[-1]),
        nan_free=bool(np.all(np.isfinite(states))),
        wall_time_s=r.wall_time_s,
        times=times,
        energy=energy,
        lowest=lowest,
    )


def print_drop_table(results, stream=sys.stdout) -> None:
    """A table for people: one robot a line, SI units with mm and degrees for reading."""
    head = (f"{'robot':<10} {'rests on':>8} {'tilt deg':>9} {'speed m/s':>10} "
            f"{'pen. mm':>8} {'E0 J':>7} {'Emax J':>7} {'Eend J':>7} {'x realtime':>10}")
    print(head, file=stream)
    print("-" * len(head), file=stream)
    for r in results:
        print(f"{r.robot:<10} {r.rest_face:>8} {r.rest_face_angle_deg:>9.3f} "
              f"{r.final_speed:>10.2e} {r.max_penetration_mm:>8.3f} {r.energy_initial:>7.3f} "
              f"{r.energy_max:>7.3f} {r.energy_final:>7.3f} {r.realtime_factor:>10.1f}",
              file=stream)
