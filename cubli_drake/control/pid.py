"""Paper 000's parallel PID (eqs. 19-20, Fig. 11): an angle loop and a wheel-speed loop.

u[k] = PID_angle(e_theta) + PID_wheel(e_w), discrete at T_d = 5 ms (section 5), with

  e_theta = theta - theta_ref   (tilt about the edge axle, 0 upright)
  e_w     = omega_w - 0         (wheel speed relative to the body)
  PID(e)  = K_P e[k] + K_I T sum e + K_D (e[k] - e[k-1]) / T

and u the wheel torque [N m].  Signs: a positive tilt needs a positive wheel torque (the
body feels -u), and a positive wheel speed is slowed by leaning the body the other way,
which the same positive sign of the wheel loop produces at steady state.

Gains are SI (paper 000 prints them without units; docs/paper-notes.md says how they map).
The defaults come from a discrete LQR of cube1d on its hinge (cubli_drake.control.lqr,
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

import math
from dataclasses import dataclass

import numpy as np

from ..robots import load_robot
from .base import DEFAULT_PERIOD, FALL_LIMIT, DiscreteController, hinge_angle_and_rate, unit_quaternion


@dataclass
class PidGains:
    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0

    def validate(self, where: str):
        for name in ("kp", "ki", "kd"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{where}.{name}: {v!r} must be finite")


@dataclass
class ParallelPidGains:
    angle: PidGains = None
    wheel: PidGains = None
    angle_derivative: str = "rate"  # "rate" (estimated rate) or "difference" (eq. 19)
    theta_ref: float = 0.0  # rad

    def __post_init__(self):
        if self.angle is None:
            self.angle = PidGains(kp=6.315, ki=3.0, kd=0.658)
        if self.wheel is None:
            self.wheel = PidGains(kp=3.6e-3, ki=3e-4, kd=0.0)

    def validate(self):
        self.angle.validate("angle")
        self.wheel.validate("wheel")
        if self.angle_derivative not in ("rate", "difference"):
            raise ValueError(
                f"angle_derivative: {self.angle_derivative!r} is not 'rate' or 'difference'")


class ParallelPid(DiscreteController):
    """Paper 000 Fig. 11 on one wheel balancing on the edge axle.

    ``R_BM`` is the axle frame's orientation in the body (``CubePlant.X_BM``); the wheel
    driven is ``wheel`` (index among the robot's wheels).
    """

    def __init__(self, robot, R_BM: np.ndarray, gains: ParallelPidGains = None,
                 period: float = DEFAULT_PERIOD, torque_limit: float = None,
                 fall_limit: float = FALL_LIMIT, wheel: int = 0, start: float = 0.0,
                 gated: bool = False):
        spec = load_robot(robot)
        limit = torque_limit if torque_limit is not None else (spec.motor.torque_limit or math.inf)
        super().__init__(spec.num_wheels, period, limit, fall_limit, start, gated)
        self._g = gains or ParallelPidGains()
        self._g.validate()
        if not 0 <= wheel < spec.num_wheels:
            raise ValueError(f"wheel: {wheel!r} is not a wheel index of {spec.name} (0..{spec.num_wheels - 1})")
        self._wheel = wheel
        self._R_BM = np.asarray(R_BM, float)
        # [sum e_theta, sum e_w, e_theta[k-1], e_w[k-1], primed]
        self._mem = self.DeclareDiscreteState(5)

    @property
    def gains(self) -> ParallelPidGains:
        return self._g

    @property
    def wheel(self) -> int:
        return self._wheel

    @property
    def R_BM(self) -> np.ndarray:
        return self._R_BM

    def measure(self, context):
        """(e_theta, theta_rate, e_w) of this tick."""
        q = unit_quaternion(self.quaternion.Eval(context))
        theta, rate = hinge_angle_and_rate(q, self.angular_velocity.Eval(context), self._R_BM)
        e_w = float(self.wheel_speed.Eval(context)[self._wheel])
        return theta - self._g.theta_ref, rate, e_w

    def tilt(self, context, m) -> float:
        return m[0]

    def _clamp(self, v: float) -> float:
        lim = self._limit
        return -lim if v < -lim else (lim if v > lim else v)

    def control(self, context, m) -> np.ndarray:
        g, T = self._g, self.period
        s_t, s_w, prev_t, prev_w, primed = context.get_discrete_state(self._mem).value()
        e_t, rate, e_w = m
        d_t = rate if g.angle_derivative == "rate" else ((e_t - prev_t) / T if primed else 0.0)
        d_w = (e_w - prev_w) / T if primed else 0.0
        i_t = self._clamp(g.angle.ki * T * s_t)
        i_w = self._clamp(g.wheel.ki * T * s_w)
        u = (g.angle.kp * e_t + i_t + g.angle.kd * d_t
             + g.wheel.kp * e_w + i_w + g.wheel.kd * d_w)
        out = np.zeros(self.num_wheels)
        out[self._wheel] = u
        return out

    def reset_internal_state(self, context, discrete_state):
        discrete_state.set_value(self._mem, np.zeros(5))

    def update_internal_state(self, context, discrete_state, m, torque):
        e_t, _, e_w = m
        u = float(torque[self._wheel])
        s_t, s_w, _, _, _ = context.get_discrete_state(self._mem).value()
        saturated = abs(u) >= self._limit
        # Conditional integration: hold an integrator that would push further into the limit.
        if not (saturated and (e_t > 0) == (u > 0) and e_t != 0):
            s_t += e_t
        if not (saturated and (e_w > 0) == (u > 0) and e_w != 0):
            s_w += e_w
        discrete_state.set_value(self._mem, [s_t, s_w, e_t, e_w, 1.0])
