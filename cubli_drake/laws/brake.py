"""The brake pads' servo logic (paper 000 section 2.2) and their torque on the wheel.

``BrakeServo``: one servo-triggered pad per brake.  Command, then ``servo_delay``, then
the pad is on for ``hold_time`` (or until the command is released; 0 = no limit), then
off.  Output ``engaged`` (one per brake).

What an engaged pad does to its wheel (``cubli_drake.station`` applies it to the plant's
generalized forces, in C++):

- ``modelled``: a friction torque -T_b tanh(w / w_s) (``pad_torque``).  w_s is kept above
  1.5 T_b h / I_w (``slip_speed``) so that the explicit force is stable at the plant
  step h.
- ``ideal``: the impulsive limit of paper 000 eq. (22), the wheel locked to the body
  within one plant step with the angular momentum conserved: the torque
  -w / (h M^-1_ww) that stops the wheel's relative speed w in one step of length h
  (``lock_gain``; M^-1_ww the plant's inverse mass matrix at the wheel, which with the
  wheel symmetric about its axis does not depend on the pose).  ``Joint.Lock`` is not
  used: it zeroes the wheel's velocity and destroys the momentum the jump needs.
"""

import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from ..model import scalar
from .base import Law, LawError, check_positive, ports

BRAKE_KINDS = ("modelled", "ideal")


@dataclass
class BrakeConfig:
    """A scenario's brake options; an absent (None) value takes the robot spec's."""

    kind: str = "modelled"  # "modelled" (friction torque) or "ideal" (impulsive lock)
    servo_delay: Optional[float] = None  # s; from command to pad contact
    friction_torque: Optional[float] = None  # N m, while the pad is on (modelled)
    hold_time: Optional[float] = None  # s the pad stays on; 0 = until released
    slip_speed: float = 10.0  # rad/s, w_s of the tanh friction

    def validate(self, where="brake"):
        if self.kind not in BRAKE_KINDS:
            raise LawError(f"{where}.kind: {self.kind!r} is not 'modelled' or 'ideal'")
        for name in ("servo_delay", "friction_torque", "hold_time", "slip_speed"):
            value = getattr(self, name)
            if value is not None:
                check_positive(where, name, value, allow_zero=True)

    def resolved(self, spec_brake) -> Tuple[float, float, float]:
        """(servo delay, friction torque, hold time) for one of the spec's brakes."""
        pick = (lambda mine, theirs: theirs if mine is None else mine)
        return (pick(self.servo_delay, spec_brake.servo_delay),
                pick(self.friction_torque, spec_brake.friction_torque),
                pick(self.hold_time, spec_brake.hold_time))


def slip_speed(config_slip: float, friction_torque: float, time_step: float, wheel_inertia: float) -> float:
    """w_s of the modelled pad: the configured value, at least 1.5 T_b h / I_w."""
    h = time_step or 1e-3
    return max(config_slip, 1.5 * friction_torque * h / wheel_inertia)


def pad_torque(engaged, w, friction_torque: float, slip: float, tanh=math.tanh):
    """The modelled pad's torque on its wheel: -engaged T_b tanh(w / w_s) [N m].
    ``tanh``: math's, or pydrake.symbolic's to build the same formula as an expression."""
    return -friction_torque * engaged * tanh(w / slip)


def lock_gain(time_step: float, inverse_inertia: float) -> float:
    """The ideal pad's damping 1 / (h M^-1_ww) [N m s/rad]: -gain w stops the wheel's
    relative speed w within one plant step of length h."""
    if not time_step > 0:
        raise LawError("brake.kind ideal: the impulsive lock needs a discrete plant "
                       f"(plant.multibody.time_step > 0), got {time_step!r}")
    return 1.0 / (time_step * inverse_inertia)


class BrakeServo(Law):
    """The pads' state machines, one per brake.  Input ``command`` (num_brakes: > 0.5
    engage); output ``engaged`` (num_brakes).  State: [commanded at (s, -1 = not) per
    brake, engaged per brake].  Both edges have a 1e-12 s tolerance: tick times carry
    rounding, and an edge that falls on a tick must not depend on it."""

    def __init__(self, servo_delay: Sequence[float], hold_time: Sequence[float], period: float,
                 name: str = "brake"):
        self.name = name
        self.delay = [check_positive(name, "servo_delay", d, allow_zero=True) for d in servo_delay]
        self.hold = [check_positive(name, "hold_time", h, allow_zero=True) for h in hold_time]
        if len(self.delay) != len(self.hold):
            raise LawError(f"{name}: {len(self.delay)} servo delays but {len(self.hold)} hold times")
        self.num_brakes = n = len(self.delay)
        self.period = check_positive(name, "period", period)
        self.inputs = ports(("command", n))
        self.outputs = ports(("engaged", n))

    def initial_state(self) -> np.ndarray:
        return np.concatenate([-np.ones(self.num_brakes), np.zeros(self.num_brakes)])

    def state_names(self) -> List[str]:
        n = self.num_brakes
        return [f"{self.name}.commanded_at_{i}" for i in range(n)] + [f"{self.name}.engaged_{i}" for i in range(n)]

    def internal_states(self) -> List[int]:
        return []

    def update(self, x, u, t):
        n = self.num_brakes
        t = scalar.value(t)
        out = np.empty(2 * n)
        for i in range(n):
            t0 = scalar.value(x[i])
            if not scalar.value(u["command"][i]) > 0.5:
                out[i], out[n + i] = -1.0, 0.0
                continue
            if t0 < 0:
                t0 = t  # the servo starts moving
            d, h = self.delay[i], self.hold[i]
            on = t - t0 >= d - 1e-12 and (h <= 0 or t - t0 < d + h - 1e-12)
            out[i], out[n + i] = t0, 1.0 if on else 0.0
        return out

    def output(self, x, u, t):
        return (x[self.num_brakes:],)
