"""Faults as scenario data: sensor, motor and brake failures inside time windows.

A scenario's ``faults:`` list names each fault by a YAML tag, with a ``start`` and a
``duration`` [s] (``.inf``: from ``start`` on)::

    faults:
      - !ImuDropout {start: 2.0, duration: 0.02}            # NaN samples (gyro and accel)
      - !ImuDropout {start: 2.0, duration: 0.02, sensor: gyro, mode: none}
      - !StuckGyro {start: 2.0, duration: 0.5}              # the last reading, frozen
      - !GyroBiasStep {start: 2.0, bias: [0.02, 0.0, 0.0]}  # rad/s, sensor frame
      - !AccelSaturation {start: 2.0, range: 4.9}           # m/s^2
      - !EncoderDropout {start: 2.0, duration: 0.1}
      - !MotorDead {start: 2.0, duration: 0.1, motor: 0}    # zero command
      - !MotorStuck {start: 2.0, duration: 0.1, direction: 1.0}  # at its limit
      - !BrakeFails {start: 0.0, brake: 0}                  # the pad never engages

Every fault is one ``SignalFault`` law applied where the fault physically acts (the
station, ``cubli_drake.station``): a sensor fault between the sensor's error law and its
sample port, a motor fault on the drive's command, a brake fault on the brake servo's
command.  The same law runs on the station's board or as its own LeafSystem, so both
block paths run the same faults.  What the firmware does about each fault (ride through
a short dropout, cut the torque and latch a fault on a persistent one) is the
controller's and the estimators' (``controller.py``, ``estimators.py``);
``docs/faults.md`` documents each fault's safe behaviour.

A window holds from ``start`` (inclusive) to ``start + duration`` (exclusive), both with
a 1e-12 s tolerance (tick times carry rounding); a signal read at a time t in it is
faulted.  A sensor sampled every T thus loses exactly ``duration / T`` samples when the
window's edges fall on its ticks.
"""

import math
from dataclasses import dataclass, field
from typing import List, Sequence, Tuple, Union

import numpy as np

from ..model import scalar
from .base import Law, LawError, check_positive, ports

TOL = 1e-12  # s, the windows' edge tolerance
DROPOUT_MODES = ("nan", "none")  # NaN samples, or no new samples (the last one held)
IMU_SENSORS = ("both", "gyro", "accel")
OPS = ("nan", "hold", "offset", "clip", "set")


@dataclass
class FaultCommon:
    """What every fault has: its window [s]."""

    start: float = 0.0
    duration: float = math.inf


@dataclass
class ImuDropout(FaultCommon):
    """IMU ``imu`` (an index of the robot's ``imus``) gives no samples: ``mode: nan``, the
    driver's reads fail and hand on NaN (the estimators see it); ``mode: none``, no new
    samples arrive and the registers keep the last one (nothing can see it).
    ``sensor``: both, gyro or accel."""

    imu: int = 0
    sensor: str = "both"
    mode: str = "nan"


@dataclass
class StuckGyro(FaultCommon):
    """IMU ``imu``'s gyro reading freezes at its last value before the window."""

    imu: int = 0


@dataclass
class GyroBiasStep(FaultCommon):
    """IMU ``imu``'s gyro reading gains ``bias`` [rad/s, sensor frame] in the window."""

    imu: int = 0
    bias: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class AccelSaturation(FaultCommon):
    """IMU ``imu``'s accelerometer saturates at +-``range`` [m/s^2] in the window (a
    full-scale setting lost, e.g. +-2 g = 19.6 m/s^2 or less)."""

    imu: int = 0
    range: float = 2 * 9.80665


@dataclass
class EncoderDropout(FaultCommon):
    """The encoders of ``wheels`` (indices; empty = all) give no samples: ``nan`` or
    ``none`` as for ``ImuDropout``."""

    wheels: List[int] = field(default_factory=list)
    mode: str = "nan"


@dataclass
class MotorDead(FaultCommon):
    """Motor ``motor`` (a wheel index) gets a zero command: its driver stops (no current
    with the compensated and current drivers); the bearing friction still acts."""

    motor: int = 0


@dataclass
class MotorStuck(FaultCommon):
    """Motor ``motor``'s driver is stuck at full output, ``direction`` +1 or -1: the
    command is +-the motor's full command (``MotorLaw.full_command``)."""

    motor: int = 0
    direction: float = 1.0


@dataclass
class BrakeFails(FaultCommon):
    """Brake ``brake`` (an index of the robot's ``brakes``) does not engage: its servo
    sees no command in the window."""

    brake: int = 0


FAULT_KINDS = (ImuDropout, StuckGyro, GyroBiasStep, AccelSaturation, EncoderDropout,
               MotorDead, MotorStuck, BrakeFails)
Fault = Union[ImuDropout, StuckGyro, GyroBiasStep, AccelSaturation, EncoderDropout,
              MotorDead, MotorStuck, BrakeFails]
IMU_FAULTS = (ImuDropout, StuckGyro, GyroBiasStep, AccelSaturation)


def tag(fault) -> str:
    """The fault's YAML tag, ``!MotorDead``."""
    return f"!{type(fault).__name__}"


def validate_fault(fault, where: str) -> None:
    """Raise LawError naming ``where`` (``faults[2] (!MotorDead)``), the key and the value,
    for a fault that is not well formed (the indices are checked against the robot by
    the builder)."""
    if not isinstance(fault, FAULT_KINDS):
        raise LawError(f"{where}: {fault!r} is not one of the tags "
                       f"{', '.join('!' + k.__name__ for k in FAULT_KINDS)}")

    def number(key, value, ok, allowed):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not ok(float(value)):
            raise LawError(f"{where}.{key}: {value!r} {allowed}")

    number("start", fault.start, lambda v: math.isfinite(v) and v >= 0,
           "must be a finite number of seconds >= 0")
    number("duration", fault.duration, lambda v: v > 0,
           "must be a positive number of seconds (.inf: until the end)")

    def index(key, value):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise LawError(f"{where}.{key}: {value!r} must be an index >= 0")

    def choice(key, value, allowed):
        if value not in allowed:
            raise LawError(f"{where}.{key}: {value!r} is not one of {', '.join(allowed)}")

    if isinstance(fault, IMU_FAULTS):
        index("imu", fault.imu)
    if isinstance(fault, ImuDropout):
        choice("sensor", fault.sensor, IMU_SENSORS)
    if isinstance(fault, (ImuDropout, EncoderDropout)):
        choice("mode", fault.mode, DROPOUT_MODES)
    if isinstance(fault, GyroBiasStep):
        if len(fault.bias) != 3:
            raise LawError(f"{where}.bias: {fault.bias!r} needs 3 numbers [rad/s]")
        for i, b in enumerate(fault.bias):
            number(f"bias[{i}]", b, math.isfinite, "must be a finite number [rad/s]")
    if isinstance(fault, AccelSaturation):
        number("range", fault.range, lambda v: math.isfinite(v) and v > 0,
               "must be a positive finite acceleration [m/s^2]")
    if isinstance(fault, EncoderDropout):
        for i, w in enumerate(fault.wheels):
            index(f"wheels[{i}]", w)
    if isinstance(fault, (MotorDead, MotorStuck)):
        index("motor", fault.motor)
    if isinstance(fault, MotorStuck):
        number("direction", fault.direction, lambda v: v in (1.0, -1.0), "must be 1 or -1")
    if isinstance(fault, BrakeFails):
        index("brake", fault.brake)


@dataclass(frozen=True)
class Window:
    """One fault on a signal: from ``start`` to ``end`` [s], ``op`` on ``entries``:
    ``nan`` (NaN), ``hold`` (the value last output), ``offset`` (+ ``values``),
    ``clip`` (to +-``values``), ``set`` (= ``values``)."""

    start: float
    end: float
    op: str
    entries: Tuple[int, ...]
    values: Tuple[float, ...] = ()

    def active(self, t: float) -> bool:
        return self.start - TOL <= t < self.end - TOL


def windows_on(faults: Sequence, signal: str, index: int = 0, size: int = 3,
               full_command: float = math.nan) -> List[Window]:
    """The windows the scenario's ``faults`` put on one signal of the station:
    ``imu.gyro`` or ``imu.accel`` of IMU ``index``, ``encoder.angle`` or
    ``encoder.speed`` (``size`` wheels), ``motor`` (the ``size`` commands; a stuck motor
    at +-``full_command``), ``brake`` (the ``size`` brake commands)."""
    out = []
    for f in faults:
        span = (float(f.start), float(f.start) + float(f.duration))
        xyz = (0, 1, 2)
        if signal in ("imu.gyro", "imu.accel") and isinstance(f, IMU_FAULTS) and f.imu == index:
            kind = signal.split(".")[1]
            if isinstance(f, ImuDropout) and f.sensor in ("both", kind):
                out.append(Window(*span, "nan" if f.mode == "nan" else "hold", xyz))
            elif isinstance(f, StuckGyro) and kind == "gyro":
                out.append(Window(*span, "hold", xyz))
            elif isinstance(f, GyroBiasStep) and kind == "gyro":
                out.append(Window(*span, "offset", xyz, tuple(float(b) for b in f.bias)))
            elif isinstance(f, AccelSaturation) and kind == "accel":
                out.append(Window(*span, "clip", xyz, (float(f.range),) * 3))
        elif signal in ("encoder.angle", "encoder.speed") and isinstance(f, EncoderDropout):
            wheels = tuple(f.wheels) or tuple(range(size))
            out.append(Window(*span, "nan" if f.mode == "nan" else "hold", wheels))
        elif signal == "motor" and isinstance(f, MotorDead):
            out.append(Window(*span, "set", (f.motor,), (0.0,)))
        elif signal == "motor" and isinstance(f, MotorStuck):
            out.append(Window(*span, "set", (f.motor,), (float(f.direction) * full_command,)))
        elif signal == "brake" and isinstance(f, BrakeFails):
            out.append(Window(*span, "set", (f.brake,), (0.0,)))
    return out


class SignalFault(Law):
    """A signal passed through, changed inside fault windows (``Window``).

    Input ``signal`` (m), output ``signal`` (m, reads the input and the time).  The
    windows apply in their order.  With a ``hold`` window the state is the value last
    output (m), written at each tick, so a held entry keeps the value it had at the last
    tick before its window; without, the law has no state.  ``period``: the tick of
    the signal's consumer.
    """

    feedthrough = frozenset({"signal"})
    time_outputs = frozenset({"signal"})

    def __init__(self, name: str, size: int, windows: Sequence[Window], period: float):
        self.name = name
        self.size = m = int(size)
        self.period = check_positive(name, "period", period)
        self.windows = list(windows)
        for w in self.windows:
            if w.op not in OPS:
                raise LawError(f"{name}: op {w.op!r} is not one of {', '.join(OPS)}")
            if any(not 0 <= i < m for i in w.entries):
                raise LawError(f"{name}: entries {list(w.entries)} are not all in 0..{m - 1}")
        self.holds = any(w.op == "hold" for w in self.windows)
        self.inputs = ports(("signal", m))
        self.outputs = ports(("signal", m))

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.size if self.holds else 0)

    def state_names(self) -> List[str]:
        return [f"{self.name}.held_{i}" for i in range(len(self.initial_state()))]

    def internal_states(self) -> List[int]:
        return []

    def apply(self, x, y, t):
        """The faulted signal at time ``t`` from the true one ``y`` and the state."""
        t = scalar.value(t)
        out = None
        for w in self.windows:
            if not w.active(t):
                continue
            if out is None:
                out = np.array(y, copy=True)
            for k, i in enumerate(w.entries):
                if w.op == "nan":
                    out[i] = math.nan
                elif w.op == "hold":
                    out[i] = x[i]
                elif w.op == "offset":
                    out[i] = out[i] + w.values[k]
                elif w.op == "clip":
                    out[i] = min(max(out[i], -w.values[k]), w.values[k])
                else:
                    out[i] = w.values[k]
        return y if out is None else out

    def update(self, x, u, t):
        return self.apply(x, u["signal"], t) if self.holds else x

    def output(self, x, u, t):
        return (self.apply(x, u["signal"], t),)
