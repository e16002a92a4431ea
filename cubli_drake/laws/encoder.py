"""The wheel encoders and paper 003's wheel-speed observer."""

import math
from typing import List

import numpy as np

from ..model import scalar
from ..model.robot import EncoderSpec, WheelFriction, validate_encoder
from ..model.reduced import wheel_friction_torque
from .base import Law, check_positive, ports


class Encoder(Law):
    """Quantized wheel angles and a wheel-speed signal, sampled at ``spec.rate``.

    Input ``wheel_state``: [angles (n); speeds (n)] relative to the body; input ``noise``
    (n unit Gaussians, driver mode).  Outputs ``angle`` (n, floor-quantized to
    2 pi / counts_per_rev) and ``speed`` (n): the counts differenced over a sample
    (``velocity: difference``) or the motor driver's speed, the true speed plus
    ``speed_noise`` (``velocity: driver``).  The first sample is taken at Initialize.
    """

    initializes = True

    def __init__(self, num_wheels: int, spec: EncoderSpec, name: str = "wheel_encoders"):
        validate_encoder(spec, "encoder")
        self.name = name
        self.num_wheels = n = int(num_wheels)
        self.spec = spec
        self.period = 1.0 / spec.rate
        self.step = 2 * math.pi / spec.counts_per_rev  # the angle quantum [rad]
        self.inputs = ports(("wheel_state", 2 * n), ("noise", n))
        self.outputs = ports(("angle", n), ("speed", n))

    def initial_state(self) -> np.ndarray:
        return np.zeros(2 * self.num_wheels)

    def state_names(self) -> List[str]:
        n = self.num_wheels
        return [f"{self.name}.angle_{i}" for i in range(n)] + [f"{self.name}.speed_{i}" for i in range(n)]

    def _quantize(self, angle):
        return scalar.floor(angle / self.step) * self.step

    def initialize(self, x, u, t):
        n = self.num_wheels
        s = u["wheel_state"]
        return np.concatenate([self._quantize(s[:n]), scalar.zeros_like(s, n)])

    def update(self, x, u, t):
        n = self.num_wheels
        s = u["wheel_state"]
        angle = self._quantize(s[:n])
        if self.spec.velocity == "difference":
            speed = (angle - x[:n]) / self.period
        else:
            speed = s[n:] + self.spec.speed_noise * u["noise"]
        return np.concatenate([angle, speed])

    def output(self, x, u, t):
        n = self.num_wheels
        return x[:n], x[n:]

    def internal_states(self) -> List[int]:
        return []


def coarse_wheel_speed(spec: EncoderSpec) -> bool:
    """Hall sensors alone (differenced, < 512 counts/rev): speed steps of 2 pi / (counts T),
    which need paper 003's wheel-speed observer."""
    return spec.velocity == "difference" and spec.counts_per_rev < 512


class WheelSpeedObserver(Law):
    """Paper 003 section V: a second-order observer per wheel from the applied torque.

    Predict with I_w w' = tau - tau_f(w) (friction of eq. 76, Table 2), correct with the
    measured angle.  Gains place both error poles at exp(-bandwidth T):
    l1 = 1 - z0^2, l2 = (1 - z0)^2 / T.  Inputs ``angle`` (measured, n) and ``torque``
    (applied, n); outputs ``angle`` and ``speed`` (estimated).  The first sample starts
    the estimate at the measured angle, at rest (at Initialize the encoder's own first
    sample may not be there yet: Drake runs every initialization on the state before any).
    """

    def __init__(self, num_wheels: int, inertia: float, period: float, bandwidth: float = 60.0,
                 friction: WheelFriction = None, name: str = "wheel_speed_observer"):
        self.name = name
        for label, value in (("inertia", inertia), ("period", period), ("bandwidth", bandwidth)):
            check_positive(name, label, value)
        self.num_wheels = n = int(num_wheels)
        self.inertia, self.period = float(inertia), float(period)
        self.friction = friction or WheelFriction()
        z0 = math.exp(-bandwidth * period)
        self.l1, self.l2 = 1 - z0 * z0, (1 - z0) ** 2 / period
        self.inputs = ports(("angle", n), ("torque", n))
        self.outputs = ports(("angle", n), ("speed", n))

    def initial_state(self) -> np.ndarray:
        return np.zeros(2 * self.num_wheels + 1)  # [angle; speed; primed]

    def state_names(self) -> List[str]:
        n = self.num_wheels
        return ([f"{self.name}.angle_{i}" for i in range(n)]
                + [f"{self.name}.speed_{i}" for i in range(n)] + [f"{self.name}.primed"])

    def update(self, x, u, t):
        n, T = self.num_wheels, self.period
        if scalar.value(x[2 * n]) < 0.5:
            return np.concatenate([u["angle"], scalar.zeros_like(x, n), [1.0]])
        theta, w = x[:n], x[n:2 * n]
        theta_p = theta + T * w
        w_p = w + T * (u["torque"] - wheel_friction_torque(w, self.friction)) / self.inertia
        e = u["angle"] - theta_p
        if not scalar.all_finite(e):
            return np.concatenate([theta_p, w_p, [1.0]])
        return np.concatenate([theta_p + self.l1 * e, w_p + self.l2 * e, [1.0]])

    def output(self, x, u, t):
        n = self.num_wheels
        return x[:n], x[n:2 * n]

    def internal_states(self) -> List[int]:
        return list(range(2 * self.num_wheels))
