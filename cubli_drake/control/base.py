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

FALL_LIMIT = math.radians(39.0)  # paper 000 section 4.2
DEFAULT_PERIOD = 0.005  # s; paper 000 section 5, T_d


def check_positive(name: str, value: float, allow_zero: bool = False,
                   allow_inf: bool = False) -> float:
    ok = value >= 0 if allow_zero else value > 0
    finite = math.isfinite(value) or (allow_inf and value == math.inf)
    if not (isinstance(value, (int, float)) and not math.isnan(value) and finite and ok):
        raise ValueError(f"{name}: {value!r} must be {'>= 0' if allow_zero else 'positive'}"
                         f"{'' if allow_inf else ' and finite'}")
    return float(value)


class DiscreteController(LeafSystem):
    """Base class: subclasses implement ``measure(context) -> m`` (the ports, read once
    per tick), ``tilt(context, m)`` and ``control(context, m) -> torque``."""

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
        self._limit = check_positive("torque_limit", torque_limit, allow_inf=True)  # inf: none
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
    def torque_limit(self) -> float:
        """N m; inf for none."""
        return self._limit

    @property
    def fall_limit(self) -> float:
        """rad."""
        return self._fall_limit

    @property
    def num_wheels(self) -> int:
        return self._n

    # ---- for subclasses
    def measure(self, context):
        """Read the input ports once per tick; the result is handed to ``tilt``,
        ``control`` and ``update_internal_state`` (so no port is read or converted twice)."""
        return None

    def control(self, context, m) -> np.ndarray:
        raise NotImplementedError

    def tilt(self, context, m) -> float:
        raise NotImplementedError

    def update_internal_state(self, context, discrete_state, m, torque) -> None:
        """Subclasses with their own discrete state (integrators, filters) write it here;
        ``torque`` is the clipped output of this tick."""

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
        m = self.measure(context)
        fallen = context.get_discrete_state(self._fallen).value()[0] > 0.5
        if not fallen and abs(self.tilt(context, m)) > self._fall_limit:
            fallen = True
        if fallen:
            discrete_state.set_value(self._fallen, [1.0])
            discrete_state.set_value(self._torque, np.zeros(self._n))
            return
        tau = np.asarray(self.control(context, m), float)
        if not math.isfinite(float(tau.sum())):
            tau = np.zeros(self._n)  # never send NaN to a motor
        lim = self._limit
        tau = np.minimum(np.maximum(tau, -lim), lim)
        discrete_state.set_value(self._torque, tau)
        self.update_internal_state(context, discrete_state, m, tau)


def _up_components(q):
    """The third row of R_WB (paper 000 eq. 7) as three scalars (floats or symbolic
    expressions alike)."""
    w, x, y, z = q
    return 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)


def up_in_body(q) -> np.ndarray:
    """The world's up, expressed in the body frame, for a unit quaternion of R_WB:
    the third row of R_WB, in float arithmetic (no 3x3 product)."""
    return np.array(_up_components(q))


def hinge_angle_and_rate(q, omega_B, R_BM: np.ndarray, atan2=math.atan2):
    """Tilt about the edge axle (M frame: x along the edge, z toward the CoM at upright).

    Yaw-free: it uses only the up direction, so an estimator's arbitrary yaw does not
    matter.  theta = 0 upright; the rate is omega along the edge.  ``q`` unit.
    Scalar-generic: with ``atan2=pydrake.symbolic.atan2`` it builds the same formula as
    expressions (``cubli_drake.compiled``).
    """
    u0, u1, u2 = _up_components(q)  # up_B
    R = R_BM.tolist() if hasattr(R_BM, "tolist") else R_BM
    # up_M = R_BM^T up_B: only its y and z; the rate is omega's component along M's x.
    uy = R[0][1] * u0 + R[1][1] * u1 + R[2][1] * u2
    uz = R[0][2] * u0 + R[1][2] * u1 + R[2][2] * u2
    rate = R[0][0] * omega_B[0] + R[1][0] * omega_B[1] + R[2][0] * omega_B[2]
    return atan2(uy, uz), rate


def unit_quaternion(q) -> np.ndarray:
    """q / |q| for a 4-vector (float arithmetic)."""
    q = np.asarray(q, float)
    return q / math.sqrt(float(q @ q))
