"""What every cubli-drake controller shares: ports, the controller-rate hold, saturation and
the fall detector.

A controller is a LeafSystem updated periodically at its period (5 ms by default, paper
000 section 5's T_d).  It reads the (estimated or true) state on the ports
``quaternion`` (4, [w, x, y, z] of R_WB), ``angular_velocity`` (3, body frame),
``wheel_angle`` (n) and ``wheel_speed`` (n, relative to the body), computes wheel torques
[N m], clips them to +-``torque_limit`` and holds them on ``torque`` until the next tick.

``start``: the output is zero until then (an estimator's start-up window).
``gated``: an ``enable`` input port; below 0.5 the controller is off and reset.

Fall detector: once the tilt from the controller's reference exceeds ``fall_limit``
(39 deg, paper 000 section 4.2) the output is zero for good (``fallen`` = 1).
"""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from ..estimation import quat_to_rotation

FALL_LIMIT = math.radians(39.0)  # paper 000 section 4.2
DEFAULT_PERIOD = 0.005  # s; paper 000 section 5, T_d


def check_positive(name: str, value: float, allow_zero: bool = False) -> float:
    ok = value >= 0 if allow_zero else value > 0
    if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
        raise ValueError(f"{name}: {value!r} must be {'>= 0' if allow_zero else 'positive'}")
    return float(value)


class DiscreteController(LeafSystem):
    """Base class: subclasses implement ``control(context) -> torque`` and ``tilt(context)``."""

    def __init__(self, num_wheels: int, period: float = DEFAULT_PERIOD,
                 torque_limit: float = math.inf, fall_limit: float = FALL_LIMIT,
                 start: float = 0.0, gated: bool = False):
        super().__init__()
        self._n = num_wheels
        self._start = check_positive("start", start, allow_zero=True)
        # Gated: an ``enable`` input (e.g. the jump supervisor's hand-over) resets and
        # silences the controller while it is below 0.5.
        self.enable = self.DeclareVectorInputPort("enable", 1) if gated else None
        self._period = check_positive("period", period)
        self._limit = check_positive("torque_limit", torque_limit)
        self._fall_limit = check_positive("fall_limit", fall_limit)
        self.quaternion = self.DeclareVectorInputPort("quaternion", 4)
        self.angular_velocity = self.DeclareVectorInputPort("angular_velocity", 3)
        self.wheel_angle = self.DeclareVectorInputPort("wheel_angle", num_wheels)
        self.wheel_speed = self.DeclareVectorInputPort("wheel_speed", num_wheels)
        self._torque = self.DeclareDiscreteState(num_wheels)
        self._fallen = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._tick)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "torque", num_wheels,
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._torque).value()),
            prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort(
            "fallen", 1, lambda c, o: o.SetFromVector(c.get_discrete_state(self._fallen).value()),
            prerequisites_of_calc=xd)

    @property
    def period(self) -> float:
        return self._period

    @property
    def start(self) -> float:
        return self._start

    @property
    def num_wheels(self) -> int:
        return self._n

    # ---- for subclasses
    def control(self, context) -> np.ndarray:
        raise NotImplementedError

    def tilt(self, context) -> float:
        raise NotImplementedError

    def update_internal_state(self, context, discrete_state) -> None:
        """Subclasses with their own discrete state (integrators, filters) write it here."""

    def reset_internal_state(self, context, discrete_state) -> None:
        """Back to the initial internal state (called while a gated controller is off)."""

    # ---- the tick
    def _tick(self, context, discrete_state):
        if context.get_time() < self._start - 1e-12:
            return  # not started: output stays zero, internal state untouched
        if self.enable is not None and self.enable.Eval(context)[0] < 0.5:
            discrete_state.set_value(self._fallen, [0.0])
            discrete_state.set_value(self._torque, np.zeros(self._n))
            self.reset_internal_state(context, discrete_state)
            return
        fallen = context.get_discrete_state(self._fallen).value()[0] > 0.5
        if not fallen and abs(self.tilt(context)) > self._fall_limit:
            fallen = True
        if fallen:
            discrete_state.set_value(self._fallen, [1.0])
            discrete_state.set_value(self._torque, np.zeros(self._n))
            return
        tau = np.asarray(self.control(context), float)
        if not np.all(np.isfinite(tau)):
            tau = np.zeros(self._n)  # never send NaN to a motor
        discrete_state.set_value(self._torque, np.clip(tau, -self._limit, self._limit))
        self.update_internal_state(context, discrete_state)


def up_in_body(q: np.ndarray) -> np.ndarray:
    """The world's up, expressed in the body frame, for a quaternion of R_WB."""
    return quat_to_rotation(q).T @ np.array([0.0, 0.0, 1.0])


def hinge_angle_and_rate(q: np.ndarray, omega_B: np.ndarray, R_BM: np.ndarray):
    """Tilt about the edge axle (M frame: x along the edge, z toward the CoM at upright).

    Yaw-free: it uses only the up direction, so an estimator's arbitrary yaw does not
    matter.  theta = 0 upright; the rate is omega along the edge.
    """
    up_M = R_BM.T @ up_in_body(q)
    theta = math.atan2(up_M[1], up_M[2])
    rate = float((R_BM.T @ omega_B)[0])
    return theta, rate
