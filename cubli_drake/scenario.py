"""Scenario files: one experiment per YAML file, loaded with Drake's ``yaml_load_typed``.

A typo in a key is an error naming the file and the key; a bad value is an error naming
the file, the key and the allowed values.  Every field has a default, so a scenario
states only what it changes.  See diagrams/*.yaml.
"""

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import List

from pydrake.common.yaml import yaml_load_typed

from .control.lqr import LqrWeights
from .events import BrakeConfig, JumpConfig
from .control.pid import ParallelPidGains
from .plant import EQUILIBRIA, PlantConfig, PlantConfigError
from .robots import ROBOT_IDS

ESTIMATOR_CHOICES = ("true_state", "ahrs", "complementary", "multi_accelerometer")
CONTROLLER_CHOICES = ("none", "pid", "lqr", "feedback_linearization", "euler_pd")


class ScenarioError(ValueError):
    """A scenario file is invalid; the message names the file, the key and the value."""


@dataclass
class InitialState:
    equilibrium: str = "upright"
    tilt_deg: float = 0.0  # a rotation about the world x axis away from the equilibrium
    angular_velocity: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # rad/s, world
    wheel_speed: List[float] = field(default_factory=list)  # rad/s; empty = zero
    # A hand holds the robot at its initial pose until then [s] (hinge and ball pivots),
    # e.g. while the estimators average the gyro bias; 0 = released at once.
    hold_until: float = 0.0


@dataclass
class SensorConfig:
    noise: bool = True  # MPU-6050 errors (cubli_drake.sensors) or ideal sensors
    seed: int = 0  # of every random source (diagram.SetRandomContext)
    bias_window: float = 1.0  # s the estimators average the gyro at start-up


@dataclass
class ControllerConfig:
    type: str = "none"
    period: float = 0.005  # s; paper 000 section 5's T_d
    torque_limit: float = 0.0  # N m; 0 = the robot spec's
    fall_limit_deg: float = 39.0  # paper 000 section 4.2
    start: float = 0.0  # s; the controller outputs zero before (e.g. the bias window)
    pid: ParallelPidGains = field(default_factory=ParallelPidGains)
    lqr_weights: LqrWeights = field(default_factory=LqrWeights)
    lqr_integrator: bool = False
    lqr_continuous: bool = False  # design in continuous time (default: discrete at period)
    zeta: float = math.sqrt(2) / 2  # feedback linearization, paper 003 eq. (134)
    omega_n: float = 0.0  # rad/s; 0 = the plant's open-loop unstable pole
    alpha: float = 0.2
    yaw_amplitude_deg: float = 0.0  # paper 003 Exp. 2 sinusoidal yaw reference
    yaw_frequency_hz: float = 0.0


@dataclass
class Disturbance:
    """A torque from ``start`` for ``duration`` seconds: on the body [N m, world frame]
    (``applied_to: body``) or added on each wheel's motor [N m] (``applied_to: motors``)."""

    start: float = 1.0
    duration: float = 0.01
    torque: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    applied_to: str = "body"


@dataclass
class JumpSettings:
    """Jump-up (paper 000 sections 3.5 and 4): a supervisor spins the wheel up, brakes,
    and hands the robot to the balance controller (``controller``) when it arrives."""

    enabled: bool = False
    brake: BrakeConfig = field(default_factory=BrakeConfig)
    supervisor: JumpConfig = field(default_factory=JumpConfig)


@dataclass
class Scenario:
    name: str = ""
    description: str = ""
    robot: str = "cube1d"
    plant: PlantConfig = field(default_factory=PlantConfig)
    estimator: str = "true_state"  # or an estimator of cubli_drake.estimation
    sensors: SensorConfig = field(default_factory=SensorConfig)
    motor: bool = True  # the robot's motor and driver model between controller and plant
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    disturbances: List[Disturbance] = field(default_factory=list)
    jump: JumpSettings = field(default_factory=JumpSettings)
    initial: InitialState = field(default_factory=InitialState)
    duration: float = 5.0  # s
    log_period: float = 0.005  # s
    balance_tolerance_deg: float = 0.5  # "balanced": within this of the equilibrium
    source: str = ""  # filled on load

    def validate(self) -> None:
        where = self.source or "scenario"

        def bad(key, value, allowed):
            raise ScenarioError(f"{where}: {key}: {value!r} is not one of {', '.join(allowed)}")

        if self.robot not in ROBOT_IDS and not Path(self.robot).suffix:
            bad("robot", self.robot, list(ROBOT_IDS) + ["a path to a robot spec or URDF"])
        try:
            self.plant.validate()
        except PlantConfigError as e:
            raise ScenarioError(f"{where}: plant.{e}") from None
        if self.initial.equilibrium not in EQUILIBRIA[self.plant.pivot]:
            bad("initial.equilibrium", self.initial.equilibrium, EQUILIBRIA[self.plant.pivot])
        if self.estimator not in ESTIMATOR_CHOICES:
            bad("estimator", self.estimator, ESTIMATOR_CHOICES)
        if self.controller.type not in CONTROLLER_CHOICES:
            bad("controller.type", self.controller.type, CONTROLLER_CHOICES)
        for key in ("duration", "log_period", "controller.period"):
            obj, attr = (self.controller, "period") if key == "controller.period" else (self, key)
            value = getattr(obj, attr)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ScenarioError(f"{where}: {key}: {value!r} must be a positive number of seconds")
        if self.jump.enabled:
            try:
                self.jump.brake.validate("jump.brake")
            except ValueError as e:
                raise ScenarioError(f"{where}: {e}") from None
            if self.plant.pivot not in ("hinge", "free"):
                bad("plant.pivot (a jump from a face to an edge)", self.plant.pivot, ("hinge", "free"))
            if self.controller.type not in ("pid", "lqr"):
                bad("controller.type (jump balance controller)", self.controller.type, ("pid", "lqr"))
        if self.initial.hold_until < 0 or (self.initial.hold_until > 0 and self.plant.pivot == "free"):
            raise ScenarioError(
                f"{where}: initial.hold_until: {self.initial.hold_until!r} must be >= 0 and "
                "needs the hinge or ball pivot")
        if len(self.initial.angular_velocity) != 3:
            raise ScenarioError(f"{where}: initial.angular_velocity needs 3 numbers")
        for i, d in enumerate(self.disturbances):
            if d.applied_to not in ("body", "motors"):
                bad(f"disturbances[{i}].applied_to", d.applied_to, ("body", "motors"))
            if len(d.torque) != 3 or d.duration <= 0 or d.start < 0:
                raise ScenarioError(
                    f"{where}: disturbances[{i}]: needs start >= 0, duration > 0 and 3 torques, "
                    f"got start={d.start!r} duration={d.duration!r} torque={d.torque!r}")


def load_scenario(path: "str | Path") -> Scenario:
    path = Path(path)
    if not path.exists():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=path.read_text())
    except RuntimeError as e:
        raise ScenarioError(f"{path}: {e}") from None
    scenario.source = str(path)
    if not scenario.name:
        scenario.name = path.stem
    scenario.validate()
    return scenario


def diagrams_dir() -> Path:
    """The shipped scenario files (the repository's diagrams/)."""
    return Path(__file__).resolve().parent.parent / "diagrams"
