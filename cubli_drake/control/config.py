"""The controllers and estimators a scenario can run: one dataclass per kind.

A scenario file names the kind with a YAML tag and gives only what it changes::

    controller: !Pid
      period: 0.005
      gains: {angle: {kp: 6.0}}
    estimator: !Ahrs {}

``make_controller`` and ``make_estimator`` (``cubli_drake.control.factory``) turn them into
laws, designing the gains from the plant where the kind says so.
"""

import math
from dataclasses import dataclass, field
from typing import ClassVar, Union

from ..laws.estimators import Ahrs as _AhrsLaw
from ..laws.pid import ParallelPidGains
from .lqr import LqrWeights

BALANCE_POINTS = ("edge", "corner")


@dataclass
class ControllerCommon:
    """What every controller kind has."""

    kind: ClassVar[str] = ""
    period: float = 0.005  # s; paper 000 section 5's T_d
    torque_limit: float = 0.0  # N m; 0 = the robot spec's motor.torque_limit
    fall_limit_deg: float = 39.0  # paper 000 section 4.2
    start: float = 0.0  # s; the output is zero before (e.g. the estimators' bias window)
    # s of consecutive bad samples ridden through (zero torque) before the controller cuts
    # its torque for good and latches a fault (docs/faults.md); .inf = never
    fault_after: float = 0.05


@dataclass
class NoController:
    """The motors off: no controller, no motor model."""

    kind: ClassVar[str] = "none"


@dataclass
class Pid(ControllerCommon):
    """Paper 000's parallel PID on the edge (``cubli_drake.laws.pid``)."""

    kind: ClassVar[str] = "pid"
    gains: ParallelPidGains = field(default_factory=ParallelPidGains)


@dataclass
class Lqr(ControllerCommon):
    """LQR from the plant's linearization (``cubli_drake.control.lqr``), balancing on the
    ``edge`` (the hinge design at upright) or the ``corner`` (the ball design)."""

    kind: ClassVar[str] = "lqr"
    balance: str = "edge"
    weights: LqrWeights = field(default_factory=LqrWeights)
    integrator: bool = False
    continuous: bool = False  # design in continuous time (default: discrete at period)
    # The designed gain K times this (1: the design); a deliberately detuned controller
    # for robustness studies (cubli-drake robustness).
    gain_scale: float = 1.0


@dataclass
class FeedbackLinearization(ControllerCommon):
    """Paper 003's quaternion feedback linearization on the corner
    (``cubli_drake.laws.corner``), gains by eq. (134)."""

    kind: ClassVar[str] = "feedback_linearization"
    zeta: float = math.sqrt(2) / 2  # paper 003 eq. (134)
    omega_n: float = 0.0  # rad/s; 0 = the plant's open-loop unstable pole
    alpha: float = 0.2
    yaw_amplitude_deg: float = 0.0  # paper 003 Exp. 2 sinusoidal yaw reference
    yaw_frequency_hz: float = 0.0
    friction_compensation: bool = True


@dataclass
class EulerPd(FeedbackLinearization):
    """Paper 003 Exp. 3's linear Euler-angle PD with the same gains."""

    kind: ClassVar[str] = "euler_pd"
    friction_compensation: bool = False


Controller = Union[NoController, Pid, Lqr, FeedbackLinearization, EulerPd]
CONTROLLER_KINDS = {c.kind: c for c in (NoController, Pid, Lqr, FeedbackLinearization, EulerPd)}


@dataclass
class TrueState:
    """The plant's true state on the estimator's ports."""

    kind: ClassVar[str] = "true_state"


@dataclass
class Ahrs:
    """Paper 000's AHRS on the spec's first IMU, through its two low-pass filters."""

    kind: ClassVar[str] = "ahrs"
    kp: float = _AhrsLaw.KP  # paper 000 eq. (21)
    ki: float = _AhrsLaw.KI
    accel_cutoff_hz: float = _AhrsLaw.ACCEL_CUTOFF_HZ  # paper 000 section 3.4
    gyro_cutoff_hz: float = _AhrsLaw.GYRO_CUTOFF_HZ  # paper 000 eq. (21)


@dataclass
class ComplementaryFilter:
    """Paper 003's complementary filter on the spec's first IMU."""

    kind: ClassVar[str] = "complementary"
    kp: float = 1.0
    ki: float = 0.02


@dataclass
class MultiAccelerometer:
    """Paper 001's tilt from all the spec's accelerometers, fused with the mean gyro."""

    kind: ClassVar[str] = "multi_accelerometer"
    kp: float = _AhrsLaw.KP
    ki: float = _AhrsLaw.KI


Estimator = Union[TrueState, Ahrs, ComplementaryFilter, MultiAccelerometer]
ESTIMATOR_KINDS = {c.kind: c for c in (TrueState, Ahrs, ComplementaryFilter, MultiAccelerometer)}
