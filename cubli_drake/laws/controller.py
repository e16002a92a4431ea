"""What every controller law shares: its ports, the tick rule, saturation and the fall latch.

A controller law ticks every ``period`` (5 ms by default, paper 000 section 5's T_d).  It
reads the (estimated or true) state on the inputs ``quaternion`` (4, [w, x, y, z] of
R_WB), ``angular_velocity`` (3, body frame), ``wheel_angle`` (n) and ``wheel_speed`` (n,
relative to the body), computes wheel torques [N m], clips them to +-``torque_limit`` and
holds them on ``torque`` until the next tick.  The tick rule, in this order:

1. before ``start`` nothing happens (the output stays zero: an estimator's start-up);
2. ``gated``: an ``enable`` input; below 0.5 the controller is off and reset;
3. a sample with a NaN or infinity, or a zero quaternion, is not used: the torque is
   zero for that tick and nothing latches (never send NaN to a motor).  A dropout of up
   to ``fault_after`` seconds of consecutive bad samples is ridden through this way; the
   next bad sample latches a fault: the torque is zero for good and ``shutdown`` says
   why (``FAULT_IMU`` if the attitude or rate was bad, else ``FAULT_ENCODER``);
4. first-sample latches (a corner controller's reference yaw) are set;
5. the fall latch (paper 000 section 4.2): once the tilt from the controller's reference
   exceeds ``fall_limit`` (39 deg) the output is zero for good (``fallen`` = 1);
6. the law's torque, zeroed if not finite, saturated, then its internal state advances.

Outputs: ``torque`` (n), ``fallen`` (1), ``shutdown`` (1: the reason the torque was cut
for good, an index of ``SHUTDOWN_REASONS``), ``held`` (1: the ticks held still on a bad
sample so far), then the law's own.
State: [torque (n), fallen (1), the law's internal state, held (1), bad-sample streak
(1), shutdown reason (1)].

``tunable``: the law's gains (``gain_names``, ``gain_vector``) come from an input
``gains`` instead, read at every tick (``cubli-drake play``'s sliders): the tick runs the
law ``with_gains`` of that input, the same code as a law built with those gains.
"""

import math
from typing import List

import numpy as np

from ..model import scalar
from .base import Law, check_positive, ports

FALL_LIMIT = math.radians(39.0)  # paper 000 section 4.2 ("lying" beyond 39 deg)
DEFAULT_PERIOD = 0.005  # s; paper 000 section 5, T_d
STATE_INPUTS = ("quaternion", "angular_velocity", "wheel_angle", "wheel_speed")
DEFAULT_FAULT_AFTER = 0.05  # s of consecutive bad samples ridden through (10 ticks at 5 ms)
# Why the controller cut its torque for good (the ``shutdown`` output is the index).
SHUTDOWN_REASONS = ("none", "fall", "fault-imu", "fault-encoder")
NONE, FALL, FAULT_IMU, FAULT_ENCODER = range(len(SHUTDOWN_REASONS))


def fall_latch(fallen: bool, tilt, limit: float) -> bool:
    """The fall detector: True once |tilt| has exceeded ``limit``, and from then on."""
    return fallen or abs(scalar.value(tilt)) > limit


def saturate(tau, limit: float):
    """Each torque clipped to +-limit [N m]."""
    return np.minimum(np.maximum(tau, -limit), limit)


class ControllerLaw(Law):
    """Base class: subclasses implement ``initial_internal``, ``measure``, ``tilt``,
    ``control`` and, if they have internal state, ``advance`` (and ``latch``)."""

    def __init__(self, name: str, num_wheels: int, period: float = DEFAULT_PERIOD,
                 torque_limit: float = math.inf, fall_limit: float = FALL_LIMIT,
                 start: float = 0.0, gated: bool = False, tick_at_initialization: bool = False,
                 fault_after: float = DEFAULT_FAULT_AFTER, tunable: bool = False):
        self.name = name
        self.num_wheels = n = int(num_wheels)
        self.period = check_positive(name, "period", period)
        self.torque_limit = check_positive(name, "torque_limit", torque_limit, allow_inf=True)
        self.fall_limit = check_positive(name, "fall_limit", fall_limit)
        if self.fall_limit > math.pi:
            raise ValueError(f"{name}: fall_limit: {fall_limit!r} must be in (0, pi] rad")
        self.start = check_positive(name, "start", start, allow_zero=True)
        self.gated = bool(gated)
        self.fault_after = check_positive(name, "fault_after", fault_after, allow_zero=True,
                                          allow_inf=True)
        # Bad samples in a row ridden through; the next one latches the fault.
        self.fault_ticks = (math.inf if math.isinf(self.fault_after)
                            else int(math.floor(self.fault_after / self.period + 1e-9)))
        # Corner controllers also tick at Drake's Initialize: the torque of the first
        # plant step is then the one for the initial state.
        self.initializes = bool(tick_at_initialization)
        self.tunable = bool(tunable)
        self._tuned = None  # (gains, the law with them) of the last tick
        self.inputs = ports(("quaternion", 4), ("angular_velocity", 3), ("wheel_angle", n),
                            ("wheel_speed", n), *((("enable", 1),) if gated else ()),
                            *((("gains", self.num_gains()),) if tunable else ()))
        self.outputs = ports(("torque", n), ("fallen", 1), ("shutdown", 1), ("held", 1),
                             *self.extra_outputs())

    # ------------------------------------------------------------ for subclasses
    def extra_outputs(self):
        """(name, size) of outputs beyond torque and fallen, computed by ``extra``."""
        return ()

    def extra(self, z, t):
        return ()

    def initial_internal(self) -> np.ndarray:
        return np.zeros(0)

    def internal_names(self) -> List[str]:
        return [f"z{i}" for i in range(len(self.initial_internal()))]

    def measure(self, z, u, t):
        """What the law needs from this tick's (valid) inputs; ``u["quaternion"]`` is
        already of unit length."""
        raise NotImplementedError

    def latch(self, z, m, t):
        """The internal state after the first-sample latches (default unchanged)."""
        return z

    def tilt(self, z, m, t):
        """The tilt from the controller's reference [rad] (its magnitude is compared)."""
        raise NotImplementedError

    def control(self, z, m, t):
        """The unsaturated wheel torques [N m]."""
        raise NotImplementedError

    def advance(self, z, m, tau, t):
        """The internal state after a tick that output ``tau`` (clipped)."""
        return z

    def reset_internal(self, z):
        """The internal state while a gated controller is off."""
        return self.initial_internal()

    def num_gains(self) -> int:
        """The size of ``gain_vector`` (known before the subclass's ``__init__`` ends)."""
        raise NotImplementedError

    def gain_names(self) -> List[str]:
        """The names of the entries of ``gain_vector``."""
        raise NotImplementedError

    def gain_vector(self) -> np.ndarray:
        """The law's gains as one vector (what the ``gains`` input of a tunable law
        carries)."""
        raise NotImplementedError

    def with_gains(self, gains) -> "ControllerLaw":
        """A copy of this law with ``gains`` (a ``gain_vector``) instead of its own."""
        raise NotImplementedError

    def tuned(self, gains) -> "ControllerLaw":
        """The law that runs a tick with the ``gains`` input (cached while it is the same)."""
        key = tuple(float(scalar.value(g)) for g in gains)
        if self._tuned is None or self._tuned[0] != key:
            law = self.with_gains(np.array(key))
            law.tunable, law._tuned = False, None
            self._tuned = (key, law)
        return self._tuned[1]

    # ------------------------------------------------------------------ the law
    def initial_state(self) -> np.ndarray:
        return np.concatenate([np.zeros(self.num_wheels + 1), self.initial_internal(), np.zeros(3)])

    def state_names(self) -> List[str]:
        n = self.num_wheels
        return ([f"{self.name}.torque_{i}" for i in range(n)] + [f"{self.name}.fallen"]
                + [f"{self.name}.{s}" for s in self.internal_names()]
                + [f"{self.name}.held", f"{self.name}.bad_streak", f"{self.name}.shutdown"])

    def internal_states(self) -> List[int]:
        return []  # subclasses list their dynamic internal states (offset by n + 1)

    def _pack(self, tau, fallen: float, z, held, streak=0.0, reason=NONE):
        return np.concatenate([tau, [fallen], z, [held, streak, float(reason)]])

    def update(self, x, u, t):
        n = self.num_wheels
        if scalar.value(t) < self.start - 1e-12:
            return x  # not started: output stays zero, internal state untouched
        z, held, streak = x[n + 1:-3], scalar.value(x[-3]), scalar.value(x[-2])
        reason = int(round(scalar.value(x[-1])))
        if reason >= FAULT_IMU:
            return x  # a latched fault: the torque (zero) stays cut
        if self.gated and scalar.value(u["enable"][0]) < 0.5:
            return self._pack(np.zeros(n), 0.0, self.reset_internal(z), held)
        q = u["quaternion"]
        qq = q @ q
        imu_ok = (scalar.isfinite(qq) and scalar.value(qq) > 1e-18
                  and scalar.all_finite(u["angular_velocity"]))
        if not (imu_ok and scalar.all_finite(u["wheel_angle"], u["wheel_speed"])):
            streak += 1  # a bad sample: hold still, or latch the fault after fault_after
            if streak > self.fault_ticks and reason == NONE:  # persistent: latch the fault
                reason = FAULT_ENCODER if imu_ok else FAULT_IMU
                return self._pack(np.zeros(n), x[n], z, held, streak, reason)
            return self._pack(np.zeros(n), x[n], z, held + 1, streak, reason)
        u = dict(u)
        u["quaternion"] = q / scalar.sqrt(qq)
        law = self.tuned(u["gains"]) if self.tunable else self
        m = law.measure(z, u, t)
        z = law.latch(z, m, t)
        if fall_latch(scalar.value(x[n]) > 0.5, law.tilt(z, m, t), self.fall_limit):
            return self._pack(np.zeros(n), 1.0, z, held, 0.0, FALL)
        tau = law.control(z, m, t)
        if not scalar.all_finite(tau):
            tau = np.zeros(n)  # never send NaN to a motor
        tau = saturate(tau, self.torque_limit)
        return self._pack(tau, 0.0, law.advance(z, m, tau, t), held, 0.0, reason)

    def initialize(self, x, u, t):
        return self.update(x, u, t)

    def output(self, x, u, t):
        n = self.num_wheels
        return (x[:n], x[n:n + 1], x[-1:], x[-3:-2]) + tuple(self.extra(x[n + 1:-3], t))
