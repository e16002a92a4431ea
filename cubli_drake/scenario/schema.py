"""Scenario files: one experiment per YAML file, read with Drake's ``yaml_load_typed``.

A scenario embeds Drake's own config structs where Drake has one (``plant.multibody`` is
a ``MultibodyPlantConfig``, ``simulator_config`` a ``SimulatorConfig``) and names the
estimator and the controller by a YAML tag, one dataclass per kind
(``cubli_drake.control.config``)::

    robot: cube1d
    plant: {pivot: hinge, multibody: {time_step: 0.001}}
    estimator: !Ahrs {}
    controller: !Pid {period: 0.005}
    duration: 20.0

Every field has a default, so a scenario states only what it changes.  A typo in a key
is an error naming the file and the key; a bad value an error naming the file, the key
and what is allowed.  ``apply_overrides(scenario, ["controller.period=0.01"])`` (the
command line's ``--set``) goes through the same loader and the same validation.
"""

import copy
import math
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import List, Optional, Sequence

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from ..control import config as kinds
from ..control.config import Controller, Estimator
from ..laws.base import LawError
from ..laws.brake import BrakeConfig
from ..laws.faults import FAULT_KINDS, Fault, tag, validate_fault
from ..laws.imu import ImuConfig
from ..laws.chain import CornerConfig
from ..laws.supervisor import JumpConfig
from ..model.perturbation import Perturbation
from ..model.plant import EQUILIBRIA, PlantConfig, PlantConfigError
from ..model.robot import ROBOT_IDS, shipped_dir
from ..model.yamlfile import load_typed_file
from ..station.station import DISTURBANCE_TARGETS, Disturbance, HingeRocking


class ScenarioError(ValueError):
    """A scenario is invalid; the message names the file, the key and the value."""


@dataclass
class InitialState:
    equilibrium: str = "upright"
    tilt_deg: float = 0.0  # a rotation about the world x axis away from the equilibrium
    # Ball and free pivots: the horizontal world axis of that rotation instead of x
    # (normalized; e.g. toward a face or an edge of a cube on its corner).  Empty: x.
    tilt_axis: List[float] = field(default_factory=list)
    angular_velocity: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # rad/s, world
    wheel_speed: List[float] = field(default_factory=list)  # rad/s; empty = zero
    # A hand holds the robot at its initial pose until then [s] (hinge and ball pivots),
    # e.g. while the estimators average the gyro bias; 0 = released at once.
    hold_until: float = 0.0
    # Free pivot only: released from this orientation ([w, x, y, z] of R_WB) with its
    # lowest point ``height`` [m] above the ground, instead of at the equilibrium.
    orientation: List[float] = field(default_factory=list)
    height: float = 0.0


@dataclass
class Sensors:
    noise: bool = True  # the IMUs' errors (``imu``), or ideal sampled sensors
    bias_window: float = 1.0  # s the estimators average the gyro at start-up
    # Every IMU's error model (cubli_drake.laws.imu.ImuConfig; its rate is the spec's);
    # absent: the MPU-6050's.
    imu: Optional[ImuConfig] = None


@dataclass
class BrakeTest:
    """The brakes commanded from ``start`` on, with no supervisor (a brake test, e.g. the
    jump-threshold sweep).  ``brakes``: indices of the spec's brakes; empty = all."""

    start: float = 0.0
    brakes: List[int] = field(default_factory=list)


@dataclass
class Catch:
    """Brakes locked from the start, released with the balance controller switched on when
    the tilt from ``equilibrium`` falls below ``capture_deg`` (paper 001 Fig. 2b's edge to
    corner, from rest).  ``brakes``: indices of the spec's brakes; empty = all."""

    equilibrium: str = "corner"
    capture_deg: float = 15.0
    brakes: List[int] = field(default_factory=list)


@dataclass
class Excitation:
    """A periodic excitation added to the controller's command on one wheel (paper 001
    section IV's multisine, ``cubli_drake.analysis.sysid``): ``gain * samples[k]`` held
    over controller periods from ``start``, plus ``gain * dc`` from ``dc_start``."""

    samples: List[float] = field(default_factory=list)
    dc: float = 0.0
    start: float = 0.0
    dc_start: float = 0.0
    wheel: int = 0
    gain: float = 1.0


@dataclass
class Scenario:
    name: str = ""
    description: str = ""
    # The paper figure the run corresponds to ("paper 003 Fig. 26"), in its figure's title
    # (cubli_drake.viz.figures); empty: the figure kind's own.
    paper_figure: str = ""
    robot: str = "cube1d"  # an id, or a path to a robot spec (relative to this file)
    plant: PlantConfig = field(default_factory=PlantConfig)
    simulator_config: SimulatorConfig = field(default_factory=SimulatorConfig)
    random_seed: int = 0  # of every random source (Diagram.SetRandomContext)
    duration: float = 5.0  # s
    estimator: Estimator = field(default_factory=kinds.TrueState)
    sensors: Sensors = field(default_factory=Sensors)
    motor: bool = True  # the robot's motor and driver model between controller and plant
    controller: Controller = field(default_factory=kinds.NoController)
    disturbances: List[Disturbance] = field(default_factory=list)
    brake: BrakeConfig = field(default_factory=BrakeConfig)
    # Jump-up (paper 000 sections 3.5 and 4): a supervisor spins the wheel up, brakes, and
    # hands the robot to the balance controller when it arrives.  Absent: no jump.
    jump: Optional[JumpConfig] = None
    # With a jump on the free pivot: on from the edge to the corner (paper 001 Fig. 2b), one
    # supervisor for the whole chain (cubli_drake.laws.chain).  Absent: the jump ends on the edge.
    corner: Optional[CornerConfig] = None
    perturbation: Optional[Perturbation] = None
    brake_test: Optional[BrakeTest] = None
    catch: Optional[Catch] = None
    excitation: Optional[Excitation] = None
    rocking: Optional[HingeRocking] = None  # a prescribed hinge motion (estimator tests)
    # Sensor, motor and brake faults in time windows (cubli_drake.laws.faults,
    # docs/faults.md): !ImuDropout, !StuckGyro, ..., !BrakeFails.
    faults: List[Fault] = field(default_factory=list)
    initial: InitialState = field(default_factory=InitialState)
    log_period: float = 0.005  # s
    balance_tolerance_deg: float = 0.5  # "balanced": within this of the equilibrium
    source: str = ""  # the file it was read from (filled on load)

    @property
    def controller_kind(self) -> str:
        return self.controller.kind

    @property
    def estimator_kind(self) -> str:
        return self.estimator.kind

    def target_equilibrium(self) -> str:
        """Where the robot should end: on its edge after a jump (upright on the hinge), at
        the catch's equilibrium after a catch, else where it started; on the corner after
        the whole chain (``corner``)."""
        if self.jump is not None and self.corner is not None:
            return "corner"
        if self.jump is not None:
            return "edge" if self.plant.pivot == "free" else "upright"
        if self.catch is not None:
            return self.catch.equilibrium
        return self.initial.equilibrium

    def validate(self) -> None:
        validate(self)

    def __reduce__(self):
        # Drake's config structs do not pickle: a scenario travels to a worker process as
        # its YAML (the same typed loader reads it back).
        return (scenario_from_yaml, (yaml_dump_typed(self),))

    def __deepcopy__(self, memo):
        new = Scenario.__new__(Scenario)
        for f in fields(Scenario):
            setattr(new, f.name, copy.deepcopy(getattr(self, f.name), memo))
        return new


def scenario_from_yaml(text: str) -> Scenario:
    """A scenario from YAML text (no file, no validation: ``Scenario.validate``)."""
    return yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())


def _bad(where: str, key: str, value, allowed) -> ScenarioError:
    return ScenarioError(f"{where}: {key}: {value!r} is not one of {', '.join(map(str, allowed))}")


def validate(s: Scenario) -> None:
    """Raise ScenarioError naming the file, the key and the value, for a scenario that
    cannot run."""
    where = s.source or s.name or "scenario"
    if s.robot not in ROBOT_IDS and not Path(s.robot).suffix:
        raise _bad(where, "robot", s.robot, list(ROBOT_IDS) + ["a path to a robot spec or URDF"])
    try:
        s.plant.validate()
    except PlantConfigError as e:
        raise ScenarioError(f"{where}: plant.{e}") from None
    pivot = s.plant.pivot
    if s.initial.equilibrium not in EQUILIBRIA[pivot]:
        raise _bad(where, "initial.equilibrium", s.initial.equilibrium, EQUILIBRIA[pivot])
    for key, value in (("duration", s.duration), ("log_period", s.log_period)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ScenarioError(f"{where}: {key}: {value!r} must be a positive number of seconds")
    if s.log_period > s.duration:
        raise ScenarioError(f"{where}: log_period: {s.log_period!r} s is longer than the run "
                            f"(duration {s.duration!r} s): it would log only t = 0")
    if not (isinstance(s.random_seed, int) and 0 <= s.random_seed < 2 ** 32):
        raise ScenarioError(f"{where}: random_seed: {s.random_seed!r} must be an integer in "
                            f"[0, {2 ** 32 - 1}]")
    _check_finite(where, s)
    c = s.controller
    if not isinstance(c, tuple(kinds.CONTROLLER_KINDS.values())):
        raise ScenarioError(f"{where}: controller: {c!r} is not one of the tags "
                            f"{', '.join('!' + k.__name__ for k in kinds.CONTROLLER_KINDS.values())}")
    if not isinstance(s.estimator, tuple(kinds.ESTIMATOR_KINDS.values())):
        raise ScenarioError(f"{where}: estimator: {s.estimator!r} is not one of the tags "
                            f"{', '.join('!' + k.__name__ for k in kinds.ESTIMATOR_KINDS.values())}")
    if isinstance(c, kinds.ControllerCommon):
        if not (math.isfinite(c.period) and c.period > 0):
            raise ScenarioError(f"{where}: controller.period: {c.period!r} must be a positive number of seconds")
        for key in ("torque_limit", "start"):
            v = getattr(c, key)
            if not (math.isfinite(v) and v >= 0):
                raise ScenarioError(f"{where}: controller.{key}: {v!r} must be >= 0")
        if not (0 < c.fall_limit_deg <= 180):
            raise ScenarioError(f"{where}: controller.fall_limit_deg: {c.fall_limit_deg!r} must be in (0, 180]")
    if isinstance(c, kinds.Pid):
        try:
            c.gains.validate("controller.gains")
        except LawError as e:
            raise ScenarioError(f"{where}: {e}") from None
        if pivot == "ball":
            raise _bad(where, "plant.pivot (!Pid balances on an edge)", pivot, ("hinge", "free"))
    if isinstance(c, kinds.Lqr):
        if not (math.isfinite(c.gain_scale) and c.gain_scale > 0):
            raise ScenarioError(f"{where}: controller.gain_scale: {c.gain_scale!r} must be a positive number")
        if c.balance not in kinds.BALANCE_POINTS:
            raise _bad(where, "controller.balance", c.balance, kinds.BALANCE_POINTS)
        try:
            c.weights.validate()
        except LawError as e:
            raise ScenarioError(f"{where}: controller.{e}") from None
        if c.balance == "corner" and pivot == "hinge":
            raise _bad(where, "controller.balance (on the hinge)", c.balance, ("edge",))
        if c.balance == "edge" and pivot == "ball":
            raise _bad(where, "controller.balance (on the ball pivot)", c.balance, ("corner",))
    if isinstance(c, kinds.FeedbackLinearization) and pivot == "hinge":
        raise _bad(where, f"plant.pivot (!{type(c).__name__} balances on a corner)", pivot, ("ball", "free"))
    if s.perturbation is not None:
        try:
            s.perturbation.validate("perturbation")
        except ValueError as e:
            raise ScenarioError(f"{where}: {e}") from None
    if s.sensors.imu is not None:
        try:
            s.sensors.imu.validate("sensors.imu")
        except LawError as e:
            raise ScenarioError(f"{where}: {e}") from None
    try:
        s.brake.validate("brake")
    except LawError as e:
        raise ScenarioError(f"{where}: {e}") from None
    if s.jump is not None:
        try:
            s.jump.validate("jump")
        except LawError as e:
            raise ScenarioError(f"{where}: {e}") from None
        if pivot not in ("hinge", "free"):
            raise _bad(where, "plant.pivot (a jump from a face to an edge)", pivot, ("hinge", "free"))
        if not isinstance(c, (kinds.Pid, kinds.Lqr)):
            raise _bad(where, "controller (the jump's balance controller)", type(c).__name__, ("!Pid", "!Lqr"))
    if s.corner is not None:
        try:
            s.corner.validate("corner")
        except LawError as e:
            raise ScenarioError(f"{where}: {e}") from None
        if s.jump is None or pivot != "free":
            raise ScenarioError(f"{where}: corner: the edge-to-corner stage follows a jump (jump:) "
                                f"on the free pivot, got jump: {s.jump!r}, plant.pivot: {pivot!r}")
        if not (isinstance(c, kinds.Lqr) and c.balance == "edge"):
            raise _bad(where, "controller (the chain's edge controller)", type(c).__name__,
                       ("!Lqr {balance: edge}",))
    if s.catch is not None:
        if s.catch.equilibrium not in EQUILIBRIA[pivot]:
            raise _bad(where, "catch.equilibrium", s.catch.equilibrium, EQUILIBRIA[pivot])
        if not (0 < s.catch.capture_deg < 180):
            raise ScenarioError(f"{where}: catch.capture_deg: {s.catch.capture_deg!r} must be in (0, 180)")
    if s.rocking is not None and (pivot != "hinge" or not isinstance(c, kinds.NoController)):
        raise ScenarioError(f"{where}: rocking: needs the hinge pivot and no controller (!NoController)")
    if sum(x is not None for x in (s.jump, s.brake_test, s.catch)) > 1:
        raise ScenarioError(f"{where}: jump, brake_test and catch each command the brakes: give one")
    h = s.initial.hold_until
    if h < 0 or (h > 0 and pivot == "free"):
        raise ScenarioError(f"{where}: initial.hold_until: {h!r} must be >= 0 and needs the hinge "
                            "or ball pivot")
    if len(s.initial.angular_velocity) != 3:
        raise ScenarioError(f"{where}: initial.angular_velocity needs 3 numbers, got "
                            f"{s.initial.angular_velocity!r}")
    axis = s.initial.tilt_axis
    if axis and (pivot == "hinge" or len(axis) != 3 or abs(axis[2]) > 1e-9
                 or math.hypot(axis[0], axis[1]) < 1e-9):
        raise ScenarioError(f"{where}: initial.tilt_axis: {axis!r} needs the ball or free pivot and "
                            "3 numbers [x, y, 0] of a nonzero horizontal axis")
    if s.initial.orientation and (pivot != "free" or len(s.initial.orientation) != 4):
        raise ScenarioError(f"{where}: initial.orientation: {s.initial.orientation!r} needs the free "
                            "pivot and 4 numbers [w, x, y, z]")
    for i, f in enumerate(s.faults):
        at = f"faults[{i}] ({tag(f)})" if isinstance(f, FAULT_KINDS) else f"faults[{i}]"
        try:
            validate_fault(f, at)
        except LawError as e:
            raise ScenarioError(f"{where}: {e}") from None
    if isinstance(c, kinds.ControllerCommon) and not (c.fault_after >= 0):
        raise ScenarioError(f"{where}: controller.fault_after: {c.fault_after!r} must be >= 0 "
                            "seconds (.inf: never)")
    for i, d in enumerate(s.disturbances):
        if d.applied_to not in DISTURBANCE_TARGETS:
            raise _bad(where, f"disturbances[{i}].applied_to", d.applied_to, DISTURBANCE_TARGETS)
        if len(d.torque) != 3 or d.duration <= 0 or d.start < 0:
            raise ScenarioError(
                f"{where}: disturbances[{i}]: needs start >= 0, duration > 0 and 3 torques, "
                f"got start={d.start!r} duration={d.duration!r} torque={d.torque!r}")


def _check_finite(where: str, s: Scenario) -> None:
    """Every number of the initial state and the disturbances is finite."""
    ini = s.initial
    numbers = [("initial.tilt_deg", ini.tilt_deg), ("initial.hold_until", ini.hold_until),
               ("initial.height", ini.height)]
    numbers += [(f"initial.{key}[{i}]", v) for key in ("angular_velocity", "wheel_speed", "orientation",
                                                            "tilt_axis")
                for i, v in enumerate(getattr(ini, key))]
    for i, d in enumerate(s.disturbances):
        numbers += [(f"disturbances[{i}].start", d.start), (f"disturbances[{i}].duration", d.duration)]
        numbers += [(f"disturbances[{i}].torque[{j}]", v) for j, v in enumerate(d.torque)]
    for key, value in numbers:
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise ScenarioError(f"{where}: {key}: {value!r} must be a finite number")


def load_scenario(path, overrides: Sequence[str] = ()) -> Scenario:
    """Read and validate a scenario file; ``overrides``: ``key.path=value`` items
    (``apply_overrides``)."""
    path = Path(path)
    scenario = load_typed_file(path, Scenario, ScenarioError, "scenario file", defaults=Scenario())
    scenario.source = str(path)
    if not scenario.name:
        scenario.name = path.stem
    scenario.validate()
    if overrides:
        apply_overrides(scenario, overrides)
    return scenario


def _yaml_value_for(obj, keys: List[str], raw: str, where: str) -> str:
    """The YAML text that sets ``keys`` (a path of fields from ``obj``) to ``raw``, with the
    tag of the current kind on each tagged (Union) field along the way."""
    key, rest = keys[0], keys[1:]
    if obj is None:  # an absent optional section: the loader builds it from its defaults
        return f"{{{key}: {_yaml_value_for(None, rest, raw, where) if rest else raw}}}"
    if not is_dataclass(obj):
        raise ScenarioError(f"{where}: {key!r} cannot be set: {type(obj).__name__} has no fields")
    names = [f.name for f in fields(obj)]
    if key not in names:
        raise ScenarioError(f"{where}: {key!r} is not a field of {type(obj).__name__} "
                            f"(fields: {', '.join(names)})")
    if not rest:
        return f"{{{key}: {raw}}}"
    value = getattr(obj, key)
    tag = f"!{type(value).__name__} " if type(value).__name__ in _TAGGED else ""
    return f"{{{key}: {tag}{_yaml_value_for(value, rest, raw, where)}}}"


_TAGGED = {k.__name__ for k in list(kinds.CONTROLLER_KINDS.values()) + list(kinds.ESTIMATOR_KINDS.values())}


def apply_overrides(scenario: Scenario, overrides: Sequence[str]) -> Scenario:
    """Set ``key.path=value`` items on ``scenario`` (in place, and returned) through the
    same YAML loader and validation as the file: ``controller.period=0.01``,
    ``initial.tilt_deg=8``, ``plant.multibody.time_step=0.0005``,
    ``controller=!Lqr {balance: edge}`` (a new kind)."""
    where = scenario.source or scenario.name or "scenario"
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(f"--set {item!r}: expected key.path=value")
        path, raw = (part.strip() for part in item.split("=", 1))
        if not path or not raw:
            raise ScenarioError(f"--set {item!r}: expected key.path=value")
        data = _yaml_value_for(scenario, path.split("."), raw, where)
        try:
            loaded = yaml_load_typed(schema=Scenario, data=data, defaults=scenario)
        except (RuntimeError, ValueError) as e:
            raise ScenarioError(f"{where}: --set {item!r}: {e}") from None
        source, name = scenario.source, scenario.name
        for f in fields(Scenario):
            setattr(scenario, f.name, getattr(loaded, f.name))
        scenario.source, scenario.name = source, name
        try:
            scenario.validate()
        except ScenarioError as e:
            raise ScenarioError(f"--set {item!r}: {e}") from None
    return scenario


def diagrams_dir() -> Path:
    """The folder of the shipped scenario files: the repository's ``diagrams/`` in a
    checkout or an editable install, the data package ``cubli_drake/diagrams`` in a
    regular install."""
    return shipped_dir("diagrams", "diagrams")
