"""Supervisors: the jump-up state machine of paper 000 and the edge-to-corner catch.

Both are periodic state machines (laws ticking at the controller period), not witness
functions, which never fire on a discrete plant.

``JumpSupervisor`` (paper 000 sections 3.5, 4.1-4.2, Figs. 13-14) modes, output ``mode``:
  LYING (0) -> SPIN_UP (1) -> BRAKE (2) -> FLIGHT (3) -> BALANCE (4); FAILED (5) when it
  fell back, then a retry with more speed, or STOPPED (6).
"""

import math
from dataclasses import dataclass
from typing import List, Sequence

import numpy as np

from ..model import scalar
from ..model.rotations import hinge_angle_and_rate, quat_to_rotation
from .base import Law, LawError, check_positive, ports

LYING, SPIN_UP, BRAKE, FLIGHT, BALANCE, FAILED, STOPPED = range(7)
MODE_NAMES = ("lying", "spin_up", "brake", "flight", "balance", "failed", "stopped")
RPM = 60.0 / (2 * math.pi)


@dataclass
class JumpConfig:
    target_speed_rpm: float = 3000.0  # paper 000 section 5, Fig. 19
    spin_up_time: float = 5.0  # s; section 4.2 ("after the reaction wheels rotates for 5 s")
    lying_deg: float = 39.0  # |theta| beyond: lying (section 4.2)
    capture_deg: float = 39.0  # hand over when |theta| falls below (window -6 .. -39 deg)
    capture_min_deg: float = 6.0
    speed_gain: float = 0.05  # N m / (rad/s), the spin-up speed loop
    settle_time: float = 0.6  # s lying still after a brake: the jump failed
    retries: int = 2
    retry_factor: float = 1.15  # target speed multiplied on each retry
    max_speed_rpm: float = 4500.0
    start: float = 1.0  # s; wait for the estimators' start-up window before anything

    def validate(self, where: str = "supervisor") -> None:
        for name in ("target_speed_rpm", "spin_up_time", "lying_deg", "capture_deg",
                     "speed_gain", "retry_factor", "max_speed_rpm"):
            check_positive(where, name, getattr(self, name))
        for name in ("capture_min_deg", "settle_time", "start"):
            check_positive(where, name, getattr(self, name), allow_zero=True)
        if not (isinstance(self.retries, int) and self.retries >= 0):
            raise LawError(f"{where}: retries: {self.retries!r} must be a whole number >= 0")


class JumpSupervisor(Law):
    """Paper 000 Figs. 13-14 as a state machine on the edge axle (the tilt about it).

    Inputs: ``quaternion``, ``angular_velocity`` (the estimate), ``wheel_speed`` and the
    balance controller's ``balance_torque``.  Outputs: ``command`` (the motor command: the
    spin-up torque in SPIN_UP, else the balance torque, which the gated controller holds
    at zero while it is off), ``brake_command`` (num_brakes; brake ``brake`` engaged in
    BRAKE), ``balance_enable`` (the balance controller's gate), ``mode``, ``attempts``,
    ``target_speed`` [rad/s].
    State: [mode, mode entered at, attempts, target speed rad/s, spin sign, motor cmd].

    ``triggered``: one more input ``go`` (1); LYING waits, besides the start time, for
    ``go`` > 0.5 (a person's "jump" in ``cubli-drake play``) before SPIN_UP.
    """

    feedthrough = frozenset({"command"})
    feedthrough_inputs = {"command": frozenset({"balance_torque"})}

    def __init__(self, num_wheels: int, wheel: int, R_BM, config: JumpConfig, period: float,
                 torque_limit: float, num_brakes: int = 1, brake: int = 0,
                 name: str = "jump_supervisor", triggered: bool = False):
        config.validate(name)
        self.name = name
        self.num_wheels, self.wheel = int(num_wheels), int(wheel)
        self.num_brakes, self.brake = int(num_brakes), int(brake)
        self.R_BM = np.asarray(R_BM, float)
        self.config = config
        self.period = check_positive(name, "period", period)
        self.torque_limit = check_positive(name, "torque_limit", torque_limit, allow_inf=True)
        n = self.num_wheels
        self.triggered = bool(triggered)
        self.inputs = ports(("quaternion", 4), ("angular_velocity", 3), ("wheel_speed", n),
                            ("balance_torque", n), *((("go", 1),) if self.triggered else ()))
        self.outputs = ports(("command", n), ("brake_command", self.num_brakes), ("balance_enable", 1),
                             ("mode", 1), ("attempts", 1), ("target_speed", 1), ("spin_command", n))

    def initial_state(self) -> np.ndarray:
        w0 = self.config.target_speed_rpm * 2 * math.pi / 60
        return np.array([float(LYING), 0.0, 0.0, w0, 1.0, 0.0])

    def state_names(self) -> List[str]:
        return [f"{self.name}.{s}" for s in ("mode", "since", "attempts", "target_speed", "sign", "spin_command")]

    def internal_states(self) -> List[int]:
        return []

    def update(self, x, u, t):
        mode, since, attempts, target, sign, _ = (scalar.value(v) for v in x)
        mode = int(round(mode))
        c, t = self.config, scalar.value(t)
        q = u["quaternion"]
        theta, rate = hinge_angle_and_rate(q / scalar.sqrt(q @ q), u["angular_velocity"], self.R_BM)
        theta, rate = scalar.value(theta), scalar.value(rate)
        w = scalar.value(u["wheel_speed"][self.wheel])
        lying = abs(theta) > math.radians(c.lying_deg)
        cmd = 0.0
        if mode == LYING:
            go = not self.triggered or scalar.value(u["go"][0]) > 0.5
            if lying and t >= c.start - 1e-12 and go:
                sign = -math.copysign(1.0, theta)  # the reaction presses it on the floor
                mode, since = SPIN_UP, t
        elif mode == SPIN_UP:
            ramp = min(1.0, (t - since) / max(c.spin_up_time, 1e-9))
            w_ref = sign * target * ramp
            cmd = max(-self.torque_limit, min(self.torque_limit, c.speed_gain * (w_ref - w)))
            if ramp >= 1.0 and abs(w) >= 0.98 * target:
                mode, since = BRAKE, t  # motor off, pad on (Fig. 13)
        elif mode == BRAKE:
            if not lying and abs(theta) < math.radians(c.capture_deg):
                mode, since = FLIGHT, t
            elif t - since > c.settle_time and lying and abs(rate) < 0.05:
                mode, since = FAILED, t
        elif mode == FLIGHT:
            if abs(theta) < math.radians(c.capture_deg) and (
                    abs(theta) >= math.radians(c.capture_min_deg) or theta * rate < 0):
                mode, since = BALANCE, t
            elif lying and t - since > c.settle_time:
                mode, since = FAILED, t
        elif mode == BALANCE:
            if lying:
                mode, since = FAILED, t
        elif mode == FAILED:
            if attempts < c.retries and target * c.retry_factor <= c.max_speed_rpm * 2 * math.pi / 60:
                attempts += 1
                target *= c.retry_factor
                mode, since = LYING, t
            else:
                mode, since = STOPPED, t
        return np.array([float(mode), since, attempts, target, sign, cmd])

    def output(self, x, u, t):
        mode = int(round(scalar.value(x[0])))
        spin = np.zeros(self.num_wheels)
        if mode == SPIN_UP:
            spin[self.wheel] = x[5]
        brake = np.zeros(self.num_brakes)
        brake[self.brake] = 1.0 if mode == BRAKE else 0.0
        return (u["balance_torque"] + spin, brake, np.array([1.0 if mode == BALANCE else 0.0]),
                np.array([float(mode)]), x[2:3], x[3:4], spin)


class CatchSupervisor(Law):
    """Brakes locked until the tilt from a target pose falls below ``capture``, then the
    brakes released and the balance controller enabled, for good (paper 001 Fig. 2b's
    edge-to-corner move, from rest on the edge).

    Input ``quaternion`` (of R_WB); outputs ``brake_command`` (num_brakes: 1 on the
    ``brakes`` listed until the catch), ``balance_enable`` (1), ``caught`` (1).
    ``up_B``: the body direction that points up at the target pose.
    """

    def __init__(self, up_B, capture: float, num_brakes: int, brakes: Sequence[int],
                 period: float, name: str = "catch_supervisor"):
        self.name = name
        self.up_B = np.asarray(up_B, float) / np.linalg.norm(up_B)
        self.capture = check_positive(name, "capture", capture)
        self.num_brakes = int(num_brakes)
        self.brakes = list(brakes)
        self.period = check_positive(name, "period", period)
        self.inputs = ports(("quaternion", 4))
        self.outputs = ports(("brake_command", self.num_brakes), ("balance_enable", 1), ("caught", 1))

    def initial_state(self) -> np.ndarray:
        return np.zeros(1)

    def internal_states(self) -> List[int]:
        return []

    def tilt(self, q) -> float:
        q = scalar.values(q)
        up_now = quat_to_rotation(q / math.sqrt(float(q @ q))).T @ [0.0, 0.0, 1.0]
        return math.acos(max(-1.0, min(1.0, float(up_now @ self.up_B))))

    def update(self, x, u, t):
        if scalar.value(x[0]) > 0.5 or self.tilt(u["quaternion"]) < self.capture:
            return np.ones(1)
        return np.zeros(1)

    def output(self, x, u, t):
        caught = scalar.value(x[0]) > 0.5
        brake = np.zeros(self.num_brakes)
        if not caught:
            brake[self.brakes] = 1.0
        return brake, np.array([1.0 if caught else 0.0]), np.array([1.0 if caught else 0.0])
