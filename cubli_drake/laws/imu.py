"""The MEMS error model of one or several IMUs sampled at one rate.

Each sample adds to the ideal readings (Drake's ``Accelerometer`` and ``Gyroscope`` in the
sensor frame S): a scale error, a bias that walks, white noise (given as a density),
saturation at the full scale and quantization to the LSB.  The noise comes in as unit
Gaussians (Drake ``RandomSource``s in the station), so a run is reproducible from its
seed.  Discrete noise: a white density N sampled every T has standard deviation
N / sqrt(T); a bias random walk of density K moves by K sqrt(T) per sample.

Defaults are the InvenSense MPU-6050 (datasheet PS-MPU-6000A-00 rev. 3.4, sections
6.1-6.2), the IMU of papers 000 and 001, at full-scale ranges that a jumping cube needs:
  gyro:  +-2000 deg/s (FS_SEL = 3), 16.4 LSB/(deg/s), rate noise 0.005 deg/s/sqrt(Hz),
         zero-rate output tolerance +-20 deg/s, sensitivity tolerance +-3 %;
  accel: +-4 g (AFS_SEL = 1), 8192 LSB/g, noise 400 ug/sqrt(Hz),
         zero-g tolerance +-50 mg (x, y) and +-80 mg (z), sensitivity tolerance +-3 %.
The default gyro bias lies inside the ZRO tolerance and is what the estimators must
find.  The default accelerometer bias is a residual after the one-time calibration every
balancing cube needs (a few mg): the raw +-50 mg tolerance would tilt any single-IMU
estimate by bias / g (50 mg = 2.9 deg), which no filter can see.  The bias random walks
are not in the datasheet and are assumed (typical of consumer MEMS parts).

Sign convention (tested): an accelerometer reads specific force, the acceleration of the
sensor minus gravity, in its own frame: +9.81 m/s^2 along the world's up at rest.
"""

import math
from dataclasses import dataclass, field
from typing import List, Sequence

import numpy as np

from ..model import scalar
from .base import Law, LawError, ports

DEG = math.pi / 180.0
G0 = 9.80665  # m/s^2 per g, for datasheet units


@dataclass
class AxisErrors:
    """Error model of one 3-axis sensor (all SI: rad/s for a gyro, m/s^2 for an accel)."""

    noise_density: float = 0.0  # white noise [unit / sqrt(Hz)]
    bias: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # [unit]
    bias_random_walk: float = 0.0  # [unit / s / sqrt(Hz)] = [unit / sqrt(s)] per sqrt(s)
    scale_error: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # fraction
    full_scale: float = math.inf  # saturation at +-full_scale [unit]
    lsb: float = 0.0  # quantization step [unit]; 0 = none


def mpu6050_gyro() -> AxisErrors:
    return AxisErrors(
        noise_density=0.005 * DEG,  # 8.73e-5 rad/s/sqrt(Hz)
        bias=[0.5 * DEG, -0.3 * DEG, 0.2 * DEG],  # within the +-20 deg/s ZRO tolerance
        bias_random_walk=1e-5,  # rad/s/sqrt(s), assumed
        scale_error=[0.0, 0.0, 0.0],
        full_scale=2000 * DEG,
        lsb=DEG / 16.4,
    )


def mpu6050_accel() -> AxisErrors:
    return AxisErrors(
        noise_density=400e-6 * G0,  # 3.92e-3 m/s^2/sqrt(Hz)
        # residual after calibration (raw tolerance +-50 mg x, y; +-80 mg z): 0.2 deg of tilt
        bias=[0.003 * G0, -0.002 * G0, 0.004 * G0],
        bias_random_walk=1e-4,  # m/s^2/sqrt(s), assumed
        scale_error=[0.0, 0.0, 0.0],
        full_scale=4 * G0,
        lsb=G0 / 8192,
    )


@dataclass
class ImuConfig:
    """One IMU's sampling and errors.  ``ideal()`` turns every error off."""

    rate: float = 200.0  # Hz; paper 000 section 3.4
    gyro: AxisErrors = field(default_factory=mpu6050_gyro)
    accel: AxisErrors = field(default_factory=mpu6050_accel)

    @staticmethod
    def ideal(rate: float = 200.0) -> "ImuConfig":
        return ImuConfig(rate=rate, gyro=AxisErrors(), accel=AxisErrors())

    def validate(self, where: str = "imu") -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise LawError(f"{where}.rate: {self.rate!r} must be a positive rate in Hz")
        for kind in ("gyro", "accel"):
            e = getattr(self, kind)
            for name in ("noise_density", "bias_random_walk", "lsb"):
                v = getattr(e, name)
                if not (math.isfinite(v) and v >= 0):
                    raise LawError(f"{where}.{kind}.{name}: {v!r} must be >= 0")
            if not e.full_scale > 0:
                raise LawError(f"{where}.{kind}.full_scale: {e.full_scale!r} must be > 0")
            for name in ("bias", "scale_error"):
                if len(getattr(e, name)) != 3:
                    raise LawError(f"{where}.{kind}.{name}: needs 3 numbers")


class ImuErrors(Law):
    """N IMUs at one rate: the sampled readings with their errors.

    Inputs: ``accel_true_k``, ``gyro_true_k`` (3 each, sensor frame) for each IMU k and
    ``noise`` (12 N unit Gaussians, IMU by IMU: white accel, white gyro, accel bias walk,
    gyro bias walk).  Outputs: ``accel_k``, ``gyro_k`` (the held readings) and
    ``bias_k`` (the true accel and gyro biases, 6, for scoring estimators) for each IMU,
    and ``accel`` and ``gyro`` (3 N): all N readings stacked.
    State, IMU by IMU: [reading (accel 3, gyro 3), bias (accel 3, gyro 3)].  The first
    sample is taken at Initialize (t = 0), without noise, so nobody reads zeros.
    """

    initializes = True

    def __init__(self, configs: Sequence[ImuConfig], names: Sequence[str] = (),
                 name: str = "imu_errors"):
        configs = list(configs)
        if not configs:
            raise LawError(f"{name}: needs at least one ImuConfig")
        labels = list(names) or [f"{name}[{i}]" for i in range(len(configs))]
        for label, c in zip(labels, configs):
            c.validate(f"imu '{label}'")
        rates = {c.rate for c in configs}
        if len(rates) != 1:
            raise LawError(f"{name}: one error model samples at one rate; got {sorted(rates)} Hz")
        self.name = name
        self.configs = configs
        self.imu_names = list(names) or [f"imu{k}" for k in range(len(configs))]
        n = self.num_imus = len(configs)
        self.period = 1.0 / configs[0].rate
        self.inputs = ports(*[(f"accel_true_{k}", 3) for k in range(n)],
                            *[(f"gyro_true_{k}", 3) for k in range(n)], ("noise", 12 * n))
        self.outputs = ports(*[item for k in range(n) for item in
                               ((f"accel_{k}", 3), (f"gyro_{k}", 3), (f"bias_{k}", 6))],
                             ("accel", 3 * n), ("gyro", 3 * n))
        sqrt_T = math.sqrt(self.period)

        def per_axis(f):
            return np.concatenate([[f(c.accel)] * 3 + [f(c.gyro)] * 3 for c in configs])

        self._x0 = np.concatenate([np.concatenate([np.zeros(6), c.accel.bias, c.gyro.bias])
                                   for c in configs])
        self.white = per_axis(lambda e: e.noise_density) / sqrt_T
        self.walk = per_axis(lambda e: e.bias_random_walk) * sqrt_T
        self.scale = 1.0 + np.concatenate([list(c.accel.scale_error) + list(c.gyro.scale_error)
                                           for c in configs])
        self.full = per_axis(lambda e: e.full_scale)
        self.lsb = per_axis(lambda e: e.lsb)
        self._quantized = (self.lsb > 0) if np.any(self.lsb > 0) else None
        # Index maps between the state (12 per IMU) and the readings (6 per IMU).
        self._meas = np.concatenate([np.arange(12 * k, 12 * k + 6) for k in range(n)])
        self._bias = self._meas + 6
        self._acc = np.concatenate([np.arange(12 * k, 12 * k + 3) for k in range(n)])

    def initial_state(self) -> np.ndarray:
        return self._x0.copy()

    def state_names(self) -> List[str]:
        out = []
        for imu in self.imu_names:
            out += [f"{imu}.{s}_{a}" for s in ("accel", "gyro", "accel_bias", "gyro_bias")
                    for a in "xyz"]
        return out

    def _measure(self, u, bias, noise):
        n = self.num_imus
        true = np.concatenate([v for k in range(n)
                               for v in (u[f"accel_true_{k}"], u[f"gyro_true_{k}"])])
        m = self.scale * true + bias + self.white * noise[self._meas]
        m = np.minimum(np.maximum(m, -self.full), self.full)
        if self._quantized is not None:
            q = self._quantized
            m[q] = scalar.round_half_even(m[q] / self.lsb[q]) * self.lsb[q]
        return m

    def _write(self, m, bias):
        x = scalar.zeros_like(m, 12 * self.num_imus) if scalar.is_autodiff(m) else np.empty(12 * self.num_imus)
        x[self._meas] = m
        x[self._bias] = bias
        return x

    def initialize(self, x, u, t):
        bias = x[self._bias]
        return self._write(self._measure(u, bias, np.zeros(12 * self.num_imus)), bias)

    def update(self, x, u, t):
        noise = u["noise"]
        bias = x[self._bias] + self.walk * noise[self._bias]
        return self._write(self._measure(u, bias, noise), bias)

    def output(self, x, u, t):
        out = []
        for k in range(self.num_imus):
            out += [x[12 * k:12 * k + 3], x[12 * k + 3:12 * k + 6], x[12 * k + 6:12 * k + 12]]
        return tuple(out) + (x[self._acc], x[self._acc + 3])

    def internal_states(self) -> List[int]:
        return []  # held samples and biases: a sensor, not a dynamic part of the loop
