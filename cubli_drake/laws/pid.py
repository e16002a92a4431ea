"""Paper 000's parallel PID (eqs. 19-20, Fig. 11): an angle loop and a wheel-speed loop.

u[k] = PID_angle(e_theta) + PID_wheel(e_w), discrete at T_d = 5 ms (section 5), with

  e_theta = theta - theta_ref   (tilt about the edge axle, 0 upright)
  e_w     = omega_w - 0         (wheel speed relative to the body)
  PID(e)  = K_P e[k] + K_I T sum e + K_D (e[k] - e[k-1]) / T

and u the wheel torque [N m].  Signs: a positive tilt needs a positive wheel torque (the
body feels -u), and a positive wheel speed is slowed by leaning the body the other way,
which the same positive sign of the wheel loop produces at steady state.

Gains are SI (paper 000 prints them without units; docs/paper-notes.md says how they map).
The defaults come from a discrete LQR of cube1d on its hinge (``cubli_drake.control.lqr``,
Bryson weights 0.2 rad, 4 rad/s, 300 rad/s and the 0.946 N m stall torque; closed-loop
poles -15.6 +- 0j (double) and -1.7 1/s): u = 6.315 theta + 0.658 theta' + 3.6e-3 omega_w,
plus small integral terms.  Stiffer gains (poles at -48 and -21 1/s, Bryson 3 deg)
balance on the true state but not through the AHRS: its filters and samples add about
20 ms of delay, which costs them their phase margin.
The angle loop's D term uses the estimated rate (``angle_derivative="rate"``) rather
than differencing a noisy angle; ``"difference"`` is eq. (19) literally.

Anti-windup: an integrator stops while the output is saturated in its direction, and
each integral term is clamped to the output limit.
"""

import copy
import math
from dataclasses import dataclass, field
from typing import List

import numpy as np

from ..model import scalar
from ..model.rotations import hinge_angle_and_rate
from .base import LawError
from .controller import ControllerLaw


@dataclass
class PidGains:
    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0

    def validate(self, where: str):
        for name in ("kp", "ki", "kd"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise LawError(f"{where}.{name}: {v!r} must be finite")


@dataclass
class ParallelPidGains:
    angle: PidGains = field(default_factory=lambda: PidGains(kp=6.315, ki=3.0, kd=0.658))
    wheel: PidGains = field(default_factory=lambda: PidGains(kp=3.6e-3, ki=3e-4, kd=0.0))
    angle_derivative: str = "rate"  # "rate" (estimated rate) or "difference" (eq. 19)
    theta_ref: float = 0.0  # rad

    def validate(self, where: str = "pid"):
        self.angle.validate(f"{where}.angle")
        self.wheel.validate(f"{where}.wheel")
        if self.angle_derivative not in ("rate", "difference"):
            raise LawError(
                f"{where}.angle_derivative: {self.angle_derivative!r} is not 'rate' or 'difference'")


class ParallelPid(ControllerLaw):
    """Paper 000 Fig. 11 on one wheel balancing on the edge axle.

    ``R_BM`` is the axle frame's orientation in the body (``CubePlant.X_BM``); the wheel
    driven is ``wheel`` (index among the robot's wheels).  Internal state:
    [sum e_theta, sum e_w, e_theta[k-1], e_w[k-1], primed].
    """

    def __init__(self, num_wheels: int, R_BM, gains: ParallelPidGains = None, wheel: int = 0,
                 name: str = "controller_pid", **kwargs):
        super().__init__(name, num_wheels, **kwargs)
        self.gains = gains or ParallelPidGains()
        self.gains.validate(name)
        if not 0 <= wheel < num_wheels:
            raise LawError(f"{name}: wheel: {wheel!r} is not a wheel index (0..{num_wheels - 1})")
        self.wheel = int(wheel)
        self.R_BM = np.asarray(R_BM, float)

    def initial_internal(self):
        return np.zeros(5)

    def internal_names(self) -> List[str]:
        return ["sum_angle_error", "sum_wheel_error", "prev_angle_error", "prev_wheel_error", "primed"]

    def internal_states(self) -> List[int]:
        n1 = self.num_wheels + 1
        return [n1, n1 + 1, n1 + 2, n1 + 3]

    GAINS = ("angle.kp", "angle.ki", "angle.kd", "wheel.kp", "wheel.ki", "wheel.kd")

    def num_gains(self) -> int:
        return len(self.GAINS)

    def gain_names(self) -> List[str]:
        return list(self.GAINS)

    def gain_vector(self) -> np.ndarray:
        g = self.gains
        return np.array([g.angle.kp, g.angle.ki, g.angle.kd, g.wheel.kp, g.wheel.ki, g.wheel.kd])

    def with_gains(self, gains) -> "ParallelPid":
        k = [float(v) for v in gains]
        law = copy.copy(self)
        law.gains = ParallelPidGains(PidGains(*k[:3]), PidGains(*k[3:]), self.gains.angle_derivative,
                                     self.gains.theta_ref)
        law.gains.validate(self.name)
        return law

    def measure(self, z, u, t):
        """(e_theta, theta_rate, e_w) of this tick."""
        theta, rate = hinge_angle_and_rate(u["quaternion"], u["angular_velocity"], self.R_BM)
        return theta - self.gains.theta_ref, rate, u["wheel_speed"][self.wheel]

    def tilt(self, z, m, t):
        return m[0]

    def _clamp(self, v):
        lim = self.torque_limit
        return -lim if v < -lim else (lim if v > lim else v)

    def control(self, z, m, t):
        g, T = self.gains, self.period
        s_t, s_w, prev_t, prev_w, primed = z.tolist()  # Python scalars: the same arithmetic
        e_t, rate, e_w = m
        primed = scalar.value(primed) != 0.0
        d_t = rate if g.angle_derivative == "rate" else ((e_t - prev_t) / T if primed else 0.0)
        d_w = (e_w - prev_w) / T if primed else 0.0
        i_t = self._clamp(g.angle.ki * T * s_t)
        i_w = self._clamp(g.wheel.ki * T * s_w)
        u = (g.angle.kp * e_t + i_t + g.angle.kd * d_t
             + g.wheel.kp * e_w + i_w + g.wheel.kd * d_w)
        out = scalar.zeros_like(np.array([u]), self.num_wheels) if scalar.is_autodiff(u) \
            else np.zeros(self.num_wheels)
        out[self.wheel] = u
        return out

    def advance(self, z, m, tau, t):
        e_t, _, e_w = m
        u = tau[self.wheel]
        s_t, s_w = z.tolist()[:2]
        saturated = abs(scalar.value(u)) >= self.torque_limit
        # Conditional integration: hold an integrator that would push further into the limit.
        if not (saturated and (scalar.value(e_t) > 0) == (scalar.value(u) > 0) and scalar.value(e_t) != 0):
            s_t = s_t + e_t
        if not (saturated and (scalar.value(e_w) > 0) == (scalar.value(u) > 0) and scalar.value(e_w) != 0):
            s_w = s_w + e_w
        return scalar.vector([s_t, s_w, e_t, e_w, 1.0])
