"""Drop a cube on the floor with the motors off: the first check of the contact model.

``cubli-drake demo`` runs this for every robot until the jump-up demo replaces it, and
the tests use it to show that a free cube comes to rest on a face.
"""

import sys
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
from pydrake.common.eigen_geometry import Quaternion

from . import physics
from .plant import PlantConfig, add_cube_plant
from .robots import RobotSpec, load_robot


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


def simulate_drop(
    robot: "str | RobotSpec",
    height: float = 0.30,
    quaternion_wxyz: Optional[np.ndarray] = None,
    seed: int = 0,
    duration: float = 3.0,
    config: Optional[PlantConfig] = None,
    meshcat=None,
) -> DropResult:
    """Release the cube at rest with its lowest point ``height`` above the floor."""
    spec = load_robot(robot)
    config = config or PlantConfig(pivot="free")
    if config.pivot != "free":
        raise ValueError(f"pivot: a drop needs the 'free' pivot, got {config.pivot!r}")
    if not (height >= 0.0 and np.isfinite(height)):
        raise ValueError(f"height: {height!r} must be a non-negative distance in metres")
    if not (duration > 0.0 and np.isfinite(duration)):
        raise ValueError(f"duration: {duration!r} must be positive")
    builder = DiagramBuilder()
    cube = add_cube_plant(builder, spec, config)
    plant = cube.plant
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(plant.num_actuators())))
    zero.set_name("motors_off")
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port())
    period = config.time_step if config.time_step > 0 else 1e-3
    logger = LogVectorOutput(plant.get_state_output_port(), builder, period)
    logger.set_name("state_logger")
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        MeshcatVisualizer.AddToBuilder(builder, cube.scene_graph, meshcat)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))  # then the pose: it resets it
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q = quaternion_wxyz if quaternion_wxyz is not None else random_orientation(seed)
    R = RigidTransform(Quaternion(np.asarray(q) / np.linalg.norm(q)), np.zeros(3))
    plant.SetFreeBodyPose(plant_context, cube.body, R)
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
    lift = height - physics.lowest_point_height(cube, plant_context)
    plant.SetFreeBodyPose(
        plant_context, cube.body, RigidTransform(R.rotation(), [0.0, 0.0, lift])
    )
    energy_initial = physics.total_energy(cube, plant_context)

    if meshcat is not None:
        meshcat.StartRecording()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()

    log = logger.FindLog(context)
    times, states = log.sample_times(), log.data()
    scratch = plant.CreateDefaultContext()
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
        np.linalg.norm(v.translational()) + np.linalg.norm(v.rotational()) * spec.cube_side * np.sqrt(3)
    )
    return DropResult(
        robot=spec.name,
        height=height,
        duration=duration,
        time_step=config.time_step,
        rest_face=face,
        rest_face_angle_deg=float(np.degrees(angle)),
        final_speed=final_speed,
        max_penetration_mm=float(max(0.0, -lowest.min()) * 1e3),
        energy_initial=energy_initial,
        energy_max=float(energy.max()),
        energy_final=float(energy[-1]),
        nan_free=bool(np.all(np.isfinite(states))),
        wall_time_s=wall,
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
