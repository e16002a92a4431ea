"""The sensors' Drake side: ideal IMUs and encoder signals read from the plant.

An IMU is Drake's ``Accelerometer`` and ``Gyroscope`` (ideal, in the sensor frame S) at a
mount on the body, plus a ``RandomSource`` of 12 unit Gaussians sampled at its rate for
its error law (``cubli_drake.laws.imu``).  The encoder reads the wheel joints' angles and
speeds through a selector.  The station adds the error laws; the analysis uses the same
ideal sensors for its observability model.
"""

from dataclasses import dataclass
from typing import List

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, RandomSource
from pydrake.systems.sensors import Accelerometer, Gyroscope

from ..model.plant import CubePlant
from ..model.robot import ImuMount


class SensorConfigError(ValueError):
    """A sensor option is invalid; the message names the option and the value."""


def mount_pose(mount: ImuMount) -> RigidTransform:
    """X_BS, the IMU frame's pose in the body frame (the mount the firmware knows)."""
    return RigidTransform(RollPitchYaw(mount.rpy), np.asarray(mount.xyz, float))


def sensor_pose(mount: ImuMount) -> RigidTransform:
    """The sensor's true pose in the body frame: the mount rotated by its
    ``misalignment`` (a rotation vector; zero: the mount itself, to the bit)."""
    X_BS = mount_pose(mount)
    rv = np.asarray(mount.misalignment, float)
    angle = float(np.linalg.norm(rv))
    if angle == 0.0:
        return X_BS
    R = RotationMatrix(AngleAxis(angle, rv / angle))
    return RigidTransform(X_BS.rotation().multiply(R), X_BS.translation())


@dataclass
class IdealImu:
    """One IMU's Drake systems: its pose, the ideal sensors and the noise source."""

    name: str
    X_BS: RigidTransform
    accelerometer: object
    gyroscope: object
    noise: object  # RandomSource of 12 unit Gaussians, or None


def add_ideal_imu(builder: DiagramBuilder, cube: CubePlant, mount: ImuMount,
                  rate: float = 0.0) -> IdealImu:
    """Drake's Accelerometer and Gyroscope at ``mount`` (at its true pose,
    ``sensor_pose``; ``IdealImu.X_BS`` is the mount the firmware knows), wired to the
    plant, and (``rate`` > 0) the RandomSource of 12 unit Gaussians sampled at ``rate``
    that an IMU error law reads."""
    side = cube.robot.cube_side
    if any(not (0.0 <= c <= side) for c in mount.xyz):
        raise SensorConfigError(
            f"imu '{mount.name}'.xyz {list(mount.xyz)} lies outside the body [0, {side}]^3")
    plant = cube.plant
    X_BS = mount_pose(mount)
    X_true = sensor_pose(mount)
    accel = builder.AddSystem(Accelerometer(cube.body, X_true, plant.gravity_field().gravity_vector()))
    accel.set_name(f"{mount.name}_accelerometer")
    gyro = builder.AddSystem(Gyroscope(cube.body, X_true))
    gyro.set_name(f"{mount.name}_gyroscope")
    builder.Connect(plant.get_body_poses_output_port(), accel.get_body_poses_input_port())
    builder.Connect(plant.get_body_spatial_velocities_output_port(), accel.get_body_velocities_input_port())
    builder.Connect(plant.get_body_spatial_accelerations_output_port(), accel.get_body_accelerations_input_port())
    builder.Connect(plant.get_body_poses_output_port(), gyro.get_body_poses_input_port())
    builder.Connect(plant.get_body_spatial_velocities_output_port(), gyro.get_body_velocities_input_port())
    noise = None
    if rate > 0:
        noise = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, 12, 1.0 / rate))
        noise.set_name(f"{mount.name}_noise")
    return IdealImu(mount.name, X_BS, accel, gyro, noise)


def add_wheel_state_selector(builder: DiagramBuilder, cube: CubePlant, name: str = "wheel_state_selector"):
    """A MatrixGain taking the plant state to [wheel angles; wheel speeds] (relative to
    the body); returns its output port."""
    plant = cube.plant
    n = len(cube.wheel_joints)
    nq, nv = plant.num_positions(), plant.num_velocities()
    select = np.zeros((2 * n, nq + nv))
    for i, joint in enumerate(cube.wheel_joints):
        select[i, joint.position_start()] = 1.0
        select[n + i, nq + joint.velocity_start()] = 1.0
    selector = builder.AddSystem(MatrixGain(select))
    selector.set_name(name)
    builder.Connect(plant.get_state_output_port(), selector.get_input_port())
    return selector.get_output_port()


def wheel_rows(cube: CubePlant, kinds=("angle", "speed")) -> List[int]:
    """Rows of the plant state holding the wheels' angles and/or speeds, wheel by wheel
    within each kind."""
    nq = cube.plant.num_positions()
    rows = []
    if "angle" in kinds:
        rows += [j.position_start() for j in cube.wheel_joints]
    if "speed" in kinds:
        rows += [nq + j.velocity_start() for j in cube.wheel_joints]
    return rows
