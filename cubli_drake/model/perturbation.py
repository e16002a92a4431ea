"""A robot whose plant differs from its spec: the hooks of the robustness study.

``Perturbation`` is scenario data (``Scenario.perturbation``, ``--set
perturbation.mass_scale=1.05``); ``perturbed_robot(spec, p)`` is the robot as it really
is: a ``RobotSpec`` whose URDF has every link's mass and rotational inertia scaled and
the body's centre of mass moved (written before parsing, so Drake's plant, the mass
properties and the equilibria all come from the perturbed numbers), whose motors'
torque constant is off from the driver's (``MotorSpec.torque_constant_scale``) and
whose IMUs sit rotated on their mounts (``ImuMount.misalignment``).  Everything that is
the plant (the station, the linearization of the closed-loop analysis) is built from
it; the firmware (controller design, estimators' mounts, supervisors) keeps the nominal
spec (``cubli_drake.scenario.builder``), which is what a robustness study asks.

``actuation_delay`` is not a property of the robot: the builder delays the commands by
it and the closed-loop analysis adds it to the loop's delay.
"""

import copy
import hashlib
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import List

from .robot import RobotSpec, RobotSpecError

PERTURBED_URDF_DIR = "cubli_drake_perturbed"


@dataclass
class Perturbation:
    """How the real robot differs from its spec (module docstring).  The identity
    perturbation (the defaults) gives the nominal plant to the bit."""

    mass_scale: float = 1.0  # every link's mass
    inertia_scale: float = 1.0  # every link's rotational inertia about its centre of mass
    com_offset: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # [m], body frame, the body link
    # every IMU's true frame relative to its mount, a rotation vector [deg] (|v| the angle)
    imu_misalignment_deg: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    torque_constant_scale: float = 1.0  # the motors' true K_t (and K_e) over the driver's
    # [s] from a tick's sample to its torque, on top of the simulation's own timing: a
    # multiple of the plant's time step (the builder's delay line runs at that step)
    actuation_delay: float = 0.0

    def validate(self, where: str = "perturbation") -> None:
        """Raise ValueError naming the key and the value."""
        for key in ("mass_scale", "inertia_scale", "torque_constant_scale"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{where}.{key}: {v!r} must be a positive finite number")
        for key in ("com_offset", "imu_misalignment_deg"):
            v = getattr(self, key)
            if len(v) != 3 or not all(isinstance(c, (int, float)) and math.isfinite(c) for c in v):
                raise ValueError(f"{where}.{key}: {v!r} needs 3 finite numbers")
        d = self.actuation_delay
        if not (isinstance(d, (int, float)) and math.isfinite(d) and d >= 0):
            raise ValueError(f"{where}.actuation_delay: {d!r} must be >= 0 seconds")


def perturbed_urdf_text(spec: RobotSpec, p: Perturbation) -> str:
    """The spec's URDF with the masses and inertias scaled and the body's centre of mass
    moved by ``p.com_offset`` (its central inertia kept); relative file names made
    absolute so that the text parses from anywhere."""
    path = spec.urdf_path
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise RobotSpecError(f"urdf {path}: cannot read it to perturb: {e}") from None
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        if mass is not None:
            mass.set("value", repr(float(mass.get("value")) * p.mass_scale))
        inertia = inertial.find("inertia")
        if inertia is not None:
            for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"):
                if inertia.get(k) is not None:
                    inertia.set(k, repr(float(inertia.get(k)) * p.inertia_scale))
        if link.get("name") == spec.body:
            origin = inertial.find("origin")
            if origin is None:
                origin = ET.SubElement(inertial, "origin")
            xyz = [float(c) for c in (origin.get("xyz") or "0 0 0").split()]
            origin.set("xyz", " ".join(repr(c + float(d)) for c, d in zip(xyz, p.com_offset)))
    for el in root.iter():
        name = el.get("filename")
        if name and "://" not in name and not Path(name).is_absolute():
            el.set("filename", str((path.parent / name).resolve()))
    return ET.tostring(root, encoding="unicode")


def perturbed_robot(spec: RobotSpec, p: Perturbation) -> RobotSpec:
    """The robot as it really is under ``p`` (module docstring): a copy of ``spec`` whose
    URDF is the perturbed one (a content-addressed file in the temporary folder, so
    parallel workers share it), with the motors' and IMUs' errors set."""
    p.validate()
    text = perturbed_urdf_text(spec, p)
    folder = Path(tempfile.gettempdir()) / PERTURBED_URDF_DIR
    folder.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:20]
    target = folder / f"{Path(spec.urdf_path).stem}_{digest}.urdf"
    if not target.exists():
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".partial")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, target)  # atomic: another worker may write the same file
    out = copy.deepcopy(spec)
    out.urdf = str(target)
    out.motor.torque_constant_scale = spec.motor.torque_constant_scale * p.torque_constant_scale
    rv = [math.radians(float(c)) for c in p.imu_misalignment_deg]
    for imu in out.imus:
        imu.misalignment = list(rv)
    return out
