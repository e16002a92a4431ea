"""Robot specs: a URDF plus what a URDF cannot hold, validated on load.

A robot is a URDF (links, inertias, joints, actuators, geometry) and a YAML spec beside
it (motor constants, wheel friction, sensor placement, brakes, controller rate).  The
three robots of the papers ship in ``urdf/``; a user's own robot is passed by path, as a
spec file or as a URDF with a spec of the same stem beside it::

    spec = load_robot("cube1d")
    spec = load_robot("path/to/my_cube.yaml")   # or "path/to/my_cube.urdf"

Conventions every robot follows (the plant and the equilibria rely on them): the cube
body's frame has its origin at the pivot corner O and its axes along the cube's edges,
so the cube occupies ``[0, cube_side]^3``; the edge pivot is the edge along the body x
axis through O.
"""


import copy
import dataclasses
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Dict, List

import numpy as np

from .yamlfile import load_typed_file

ROBOT_IDS = ("cube1d", "cubli_usp", "cubli_eth")


class RobotSpecError(ValueError):
    """A robot spec or URDF is invalid; the message names the field and the value."""


def shipped_dir(checkout: str, installed: str) -> Path:
    """A folder of shipped data: ``checkout`` at the top of a source checkout (or an
    editable install), ``cubli_drake/<installed>`` in a regular install (setup.py's data
    packages)."""
    package = Path(__file__).resolve().parent.parent  # cubli_drake/
    if (package.parent / "urdf" / "package.xml").exists():  # a checkout
        return package.parent / checkout
    return package / installed


def models_dir() -> Path:
    """The folder holding the shipped URDFs, specs and package.xml."""
    return shipped_dir("urdf", "models")


@dataclass
class MotorSpec:
    """Motor and driver constants (SI).

    ``model`` is ``voltage`` (armature circuit, paper 000 eqs. 4-5) or ``torque`` (a
    current-controlled driver that sets the torque directly, papers 001 and 003).
    """

    model: str = "torque"
    torque_constant: float = 0.0  # K_t [N m / A]
    resistance: float = 0.0  # R_m [ohm]
    inductance: float = 0.0  # L_a [H]
    back_emf_constant: float = 0.0  # K_e [V s / rad]
    gear_ratio: float = 1.0  # n [-]
    supply_voltage: float = 0.0  # [V]
    current_limit: float = 0.0  # [A]; 0 means none
    torque_limit: float = 0.0  # [N m]; 0 means none
    # The motor's true K_t (and K_e) over the value above, which the driver assumes: 1 for
    # a calibrated motor (robustness studies, ``cubli_drake.model.perturbation``).
    torque_constant_scale: float = 1.0


@dataclass
class WheelFriction:
    """Wheel bearing friction, paper 003 eq. (76): sign(w) (tau_c + b_w |w| + c_d w^2)."""

    coulomb: float = 0.0  # tau_c [N m]
    viscous: float = 0.0  # b_w [N m s / rad]
    drag: float = 0.0  # c_d [N m s^2 / rad^2]


@dataclass
class ImuMount:
    """Where an IMU sits on the body: its frame's pose in the body frame."""

    name: str = "imu"
    xyz: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # [m]
    rpy: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # [rad]
    rate: float = 200.0  # [Hz]
    # The sensor's true frame relative to the mount above, as a rotation vector [rad]: a
    # mounting error the firmware does not know (the estimators use the mount).
    misalignment: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class EncoderSpec:
    """The wheel encoders and the driver's speed signal (cubli_drake.laws.encoder.Encoder).

    ``velocity``: ``difference`` (counts differenced each sample) or ``driver`` (the motor
    driver's speed estimate: the true speed plus ``speed_noise``).
    """

    counts_per_rev: int = 2048
    rate: float = 200.0  # [Hz]
    velocity: str = "difference"
    speed_noise: float = 0.0  # [rad/s] standard deviation, driver mode


@dataclass
class BrakeSpec:
    """A servo-triggered brake pad on one wheel (paper 000 section 2.2)."""

    wheel_joint: str = ""
    pad_frame: str = ""
    servo_delay: float = 0.0  # [s] from command to pad contact
    friction_torque: float = 0.0  # [N m] while the pad is on
    hold_time: float = 0.0  # [s] the pad stays on before release


@dataclass
class RobotSpec:
    """Everything about a robot that its URDF does not say."""

    name: str = ""
    description: str = ""
    urdf: str = ""  # relative to the spec file
    body: str = "body"
    wheel_joints: List[str] = field(default_factory=list)
    actuators: List[str] = field(default_factory=list)
    cube_side: float = 0.0  # [m]
    pivot_damping: float = 0.0  # [N m s / rad], viscous, at the pivot
    wheel_friction: WheelFriction = field(default_factory=WheelFriction)
    motor: MotorSpec = field(default_factory=MotorSpec)
    controller_period: float = 0.005  # [s]
    imus: List[ImuMount] = field(default_factory=list)
    encoder: EncoderSpec = field(default_factory=EncoderSpec)
    brakes: List[BrakeSpec] = field(default_factory=list)
    sources: Dict[str, str] = field(default_factory=dict)
    # Filled in on load, not read from YAML.
    spec_path: str = ""

    @property
    def urdf_path(self) -> Path:
        """The URDF: ``urdf`` resolved against the spec's folder (or a package:// URI)."""
        return resolve_path(self.urdf, self.spec_path or None, "urdf").resolve()

    @property
    def num_wheels(self) -> int:
        return len(self.wheel_joints)


def resolve_path(value: str, relative_to: "str | Path | None" = None, field: str = "path") -> Path:
    """A path named inside a file, as Drake's parsers read one: a ``package://PKG/...``
    URI (the shipped package ``cubli_drake``, whose folder holds the models, or any
    package Drake's default ``PackageMap`` knows), an absolute path, or a path relative to
    the folder of ``relative_to`` (the file that names it; without one, the current
    directory).  Does not check that the file exists; an unknown package is a
    RobotSpecError naming ``field``, the URI and the file."""
    if value.startswith("package://"):
        from pydrake.multibody.parsing import PackageMap

        package, _, rest = value[len("package://"):].partition("/")
        packages = PackageMap()
        packages.AddPackageXml(str(models_dir() / "package.xml"))
        if not packages.Contains(package):
            where = f" (named in {relative_to})" if relative_to else ""
            raise RobotSpecError(f"{field}: {value!r}{where}: unknown package {package!r}; "
                                 f"known: {', '.join(sorted(packages.GetPackageNames()))}")
        return Path(packages.GetPath(package)) / rest
    path = Path(value)
    if relative_to is not None and not path.is_absolute():
        path = Path(relative_to).parent / path
    return path


def load_robot(robot: "str | Path", relative_to: "str | Path | None" = None) -> RobotSpec:
    """Load and validate a robot by id (``cube1d``, ``cubli_usp``, ``cubli_eth``) or path.

    A relative path is taken against the folder of ``relative_to`` (the file that names
    the robot, e.g. a scenario), else against the current directory.  Each call returns
    a fresh ``RobotSpec`` (the parsed file is cached, the object handed out is a copy, so
    changing it changes nothing for anyone else).  Raises RobotSpecError naming the bad
    field and value; the error for a missing file names the file that referred to it.
    """
    if isinstance(robot, RobotSpec):
        raise TypeError("load_robot takes a robot id or a path; a RobotSpec is already loaded")
    return copy.deepcopy(_load_robot_cached(_resolve_spec_path(str(robot), relative_to)))


def _resolve_spec_path(robot: str, relative_to=None) -> str:
    if robot in ROBOT_IDS:
        return str(models_dir() / f"{robot}.yaml")
    path = Path(robot)
    if path.suffix not in (".yaml", ".yml", ".urdf"):
        raise RobotSpecError(
            f"robot: unknown robot id {robot!r}; use one of {', '.join(ROBOT_IDS)} "
            "or a path to a robot spec (.yaml) or URDF (.urdf)"
        )
    referrer = f" (named in {relative_to})" if relative_to is not None else ""
    path = resolve_path(robot, relative_to, "robot")
    if not path.exists():
        raise RobotSpecError(f"robot: file {str(path)!r}{referrer} does not exist")
    if path.suffix == ".urdf":
        spec = path.with_suffix(".yaml")
        if not spec.exists():
            raise RobotSpecError(
                f"robot: URDF {str(path)!r} has no spec beside it (expected {str(spec)!r})"
            )
        path = spec
    return str(path.resolve())


@lru_cache(maxsize=None)
def _load_robot_cached(spec_path: str) -> RobotSpec:
    spec = load_typed_file(spec_path, RobotSpec, RobotSpecError, "robot spec")
    spec = dataclasses.replace(spec, spec_path=spec_path)
    _validate_spec(spec)
    _validate_urdf(spec)
    return spec


def _positive(where: str, name: str, value: float, allow_zero: bool = False) -> None:
    ok = value >= 0.0 if allow_zero else value > 0.0
    if not (math.isfinite(value) and ok):
        need = "non-negative" if allow_zero else "positive"
        raise RobotSpecError(f"{where}: {name} must be {need} and finite, got {value!r}")


def _validate_spec(spec: RobotSpec) -> None:
    where = f"robot spec {spec.spec_path}"
    if not spec.name:
        raise RobotSpecError(f"{where}: name is empty")
    if not spec.urdf:
        raise RobotSpecError(f"{where}: urdf is empty")
    if not spec.wheel_joints:
        raise RobotSpecError(f"{where}: wheel_joints is empty")
    if len(spec.actuators) != len(spec.wheel_joints):
        raise RobotSpecError(
            f"{where}: actuators {spec.actuators} must pair one-to-one with "
            f"wheel_joints {spec.wheel_joints}"
        )
    _positive(where, "cube_side", spec.cube_side)
    _positive(where, "controller_period", spec.controller_period)
    _positive(where, "pivot_damping", spec.pivot_damping, allow_zero=True)
    for name in ("coulomb", "viscous", "drag"):
        _positive(where, f"wheel_friction.{name}", getattr(spec.wheel_friction, name), True)
    m = spec.motor
    if m.model not in ("voltage", "torque"):
        raise RobotSpecError(
            f"{where}: motor.model must be 'voltage' or 'torque', got {m.model!r}"
        )
    for name in ("torque_constant", "resistance", "inductance", "back_emf_constant",
                 "supply_voltage", "current_limit", "torque_limit"):
        _positive(where, f"motor.{name}", getattr(m, name), allow_zero=True)
    _positive(where, "motor.gear_ratio", m.gear_ratio)
    _positive(where, "motor.torque_constant_scale", m.torque_constant_scale)
    if m.model == "voltage":
        for name in ("torque_constant", "resistance", "supply_voltage"):
            _positive(where, f"motor.{name} (voltage model)", getattr(m, name))
    names = set()
    for i, imu in enumerate(spec.imus):
        tag = f"imus[{i}] ({imu.name})"
        if imu.name in names:
            raise RobotSpecError(f"{where}: {tag}: duplicate IMU name {imu.name!r}")
        names.add(imu.name)
        if len(imu.xyz) != 3 or len(imu.rpy) != 3 or len(imu.misalignment) != 3:
            raise RobotSpecError(f"{where}: {tag}: xyz, rpy and misalignment need 3 numbers each")
        _positive(where, f"{tag}.rate", imu.rate)
        side = spec.cube_side
        if any(not (0.0 <= c <= side) for c in imu.xyz):
            raise RobotSpecError(
                f"{where}: {tag}.xyz {imu.xyz} lies outside the body [0, {side}]^3"
            )
    validate_encoder(spec.encoder, where)
    for i, brake in enumerate(spec.brakes):
        tag = f"brakes[{i}]"
        if brake.wheel_joint not in spec.wheel_joints:
            raise RobotSpecError(
                f"{where}: {tag}.wheel_joint {brake.wheel_joint!r} is not one of "
                f"wheel_joints {spec.wheel_joints}"
            )
        for name in ("servo_delay", "friction_torque", "hold_time"):
            _positive(where, f"{tag}.{name}", getattr(brake, name), allow_zero=True)


def validate_encoder(enc: EncoderSpec, where: str = "encoder") -> None:
    if not (isinstance(enc.counts_per_rev, int) and enc.counts_per_rev > 0):
        raise RobotSpecError(
            f"{where}: encoder.counts_per_rev must be a positive integer, got {enc.counts_per_rev!r}"
        )
    _positive(where, "encoder.rate", enc.rate)
    _positive(where, "encoder.speed_noise", enc.speed_noise, allow_zero=True)
    if enc.velocity not in ("difference", "driver"):
        raise RobotSpecError(
            f"{where}: encoder.velocity must be 'difference' or 'driver', got {enc.velocity!r}"
        )


def _validate_urdf(spec: RobotSpec) -> None:
    """Check the URDF exists, parses, and is physical, before Drake sees it.

    Drake only warns about a non-physical inertia; we refuse it, naming the link.
    """
    path = spec.urdf_path
    if not path.exists():
        raise RobotSpecError(f"robot spec {spec.spec_path}: urdf {str(path)!r} does not exist")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise RobotSpecError(f"urdf {path}: does not parse: {e}") from None
    if root.tag != "robot":
        raise RobotSpecError(f"urdf {path}: root element is <{root.tag}>, expected <robot>")
    links = {link.get("name"): link for link in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    actuators = {
        a.get("name"): t.find("joint").get("name")
        for t in root.findall("transmission")
        for a in t.findall("actuator")
        if t.find("joint") is not None
    }
    if spec.body not in links:
        raise RobotSpecError(f"urdf {path}: body link {spec.body!r} is missing")
    for name, link in links.items():
        _validate_inertial(path, name, link)
    for joint_name, actuator in zip(spec.wheel_joints, spec.actuators):
        joint = joints.get(joint_name)
        if joint is None:
            raise RobotSpecError(f"urdf {path}: wheel joint {joint_name!r} is missing")
        if joint.get("type") not in ("continuous", "revolute"):
            raise RobotSpecError(
                f"urdf {path}: wheel joint {joint_name!r} has type "
                f"{joint.get('type')!r}, expected 'continuous'"
            )
        if actuators.get(actuator) != joint_name:
            raise RobotSpecError(
                f"urdf {path}: actuator {actuator!r} for joint {joint_name!r} is missing"
            )
        limit = joint.find("limit")
        # effort="0" makes Drake drop the transmission silently.
        if limit is not None and float(limit.get("effort", "1")) <= 0.0:
            raise RobotSpecError(
                f"urdf {path}: joint {joint_name!r} limit effort={limit.get('effort')!r} "
                "must be positive (zero drops the actuator)"
            )
    frames = {f.get("name") for f in root.findall("frame")} | set(links)
    for i, brake in enumerate(spec.brakes):
        if brake.pad_frame not in frames:
            raise RobotSpecError(
                f"urdf {path}: brakes[{i}].pad_frame {brake.pad_frame!r} is missing"
            )


def _validate_inertial(path: Path, link_name: str, link: ET.Element) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        return  # a massless frame link
    mass_el = inertial.find("mass")
    mass = float(mass_el.get("value")) if mass_el is not None else float("nan")
    if not (math.isfinite(mass) and mass > 0.0):
        raise RobotSpecError(f"urdf {path}: link {link_name!r} mass {mass!r} must be positive")
    el = inertial.find("inertia")
    if el is None:
        raise RobotSpecError(f"urdf {path}: link {link_name!r} has no <inertia>")
    v = {k: float(el.get(k, "0")) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")}
    inertia = np.array([[v["ixx"], v["ixy"], v["ixz"]],
                        [v["ixy"], v["iyy"], v["iyz"]],
                        [v["ixz"], v["iyz"], v["izz"]]])
    moments = np.linalg.eigvalsh(inertia)
    tol = 1e-12 * max(1.0, float(np.max(np.abs(moments))))
    if moments[0] <= 0.0:
        raise RobotSpecError(
            f"urdf {path}: link {link_name!r} inertia {v} is not positive definite "
            f"(principal moments {moments.tolist()})"
        )
    a, b, c = moments
    if c > a + b + tol:
        raise RobotSpecError(
            f"urdf {path}: link {link_name!r} inertia {v} breaks the triangle inequality: "
            f"principal moment {c:.6g} > {a:.6g} + {b:.6g}; no rigid body has it"
        )
