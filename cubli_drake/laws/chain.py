"""The ETH Cubli's whole jump-up as one state machine: face -> edge -> corner, and back.

Paper 001 section I and Fig. 2: lying on a face, the Cubli jumps up to an edge by braking
a spinning wheel and balances there (Fig. 2a); from balancing on the edge it spins two
more wheels and brakes them to rise onto a corner and balance there (Fig. 2b).  Section V:
the six-accelerometer tilt estimate works during the jump too, and "state information
during the jump up phase is needed in order to trigger the switch to balancing mode"; the
transitions below read that estimate.  Paper 001 describes the moves, not the firmware;
the supervisor below is ours, built on paper 000's jump supervisor (sections 3.5,
4.1-4.2, Figs. 13-14), which it runs unchanged for the face-to-edge part
(``cubli_drake.laws.supervisor.JumpSupervisor``: its state is the first six entries of
this law's state).  It ticks at the controller period.

Modes (``mode`` output; 0-6 are the jump supervisor's, with the same numbers):

  LYING (0) -> SPIN_UP (1) -> BRAKE (2) -> FLIGHT (3) -> BALANCE (4, on the edge)
    -> CORNER_SPIN_UP (7) -> CORNER_BRAKE (8) -> CORNER_BALANCE (9)
  FAILED (5), STOPPED (6); FALLING (10): knocked off the corner.

Transitions (angles from the estimate; "edge tilt" is the 3-D angle between the world's up
in the body and its value at the edge pose, likewise "corner tilt"):

- 0-4: the jump supervisor's (Fig. 2a): spin-up of the edge wheel, brake, flight, the
  edge controller's catch within its tilt window.  Its LYING starts a spin-up only on one
  of the two faces beside the jump's edge (``on_jump_face``); elsewhere the chain waits
  ``stop_time`` and stops.
- BALANCE -> CORNER_SPIN_UP: balanced on the edge for ``edge_settle_time`` with the edge
  tilt below ``ready_deg`` and its rate below ``ready_rate``.
- CORNER_SPIN_UP: the corner wheels (those of ``corner_speeds``, the momentum of Fig. 2b)
  ramp to ``corner_speeds`` x the attempt's factor in ``spin_up_time`` (speed loop, gain
  ``speed_gain``) while the edge controller keeps balancing on its wheel; their reaction
  torque lies along the floor, across the edge, and presses the edge's far end down.
  Reached (ramp done, every corner wheel within 2 %) -> CORNER_BRAKE.  Lying -> FAILED.
- CORNER_BRAKE: the corner wheels' brakes on, their motors off; the edge controller still
  balances about the edge (the move turns the body about the horizontal axis across the
  edge, which leaves the edge angle at zero).  Corner tilt below ``capture_deg`` ->
  CORNER_BALANCE (brakes released, corner controller on, edge controller off).  Not
  there after ``settle_time`` and back on the edge (edge tilt below ``ready_deg``) -> a
  retry from BALANCE with the speeds x ``retry_factor`` (at most ``retries``), else STOPPED.
- CORNER_BALANCE: corner tilt above ``fall_deg`` (a push) -> FALLING.
- FALLING: the corner controller off, the edge controller on (it balances about the edge
  while the cube drops toward it).  Edge tilt below ``ready_deg`` -> BALANCE (on the edge
  again, and from there to the corner, counting a corner retry); at rest (rate below
  ``ready_rate`` for ``settle_time``) on a face beside the edge -> LYING (a new jump from
  the face at the same speed, counted against the jump's ``retries``; none left:
  STOPPED); anywhere else for ``stop_time`` -> STOPPED.
- STOPPED: every brake commanded, every torque zero, both controllers off (a safe stop).
"""

import math
from dataclasses import dataclass, field
from typing import List, Sequence

import numpy as np

from ..model import scalar
from ..model.rotations import hinge_angle_and_rate, up_in_body
from .base import Law, LawError, check_positive, ports
from .supervisor import BALANCE, FAILED, LYING, MODE_NAMES, STOPPED, JumpSupervisor

CORNER_SPIN_UP, CORNER_BRAKE, CORNER_BALANCE, FALLING = 7, 8, 9, 10
CHAIN_MODE_NAMES = MODE_NAMES + ("corner_spin_up", "corner_brake", "corner_balance", "falling")
JUMP_STATES = 6  # the jump supervisor's state, first in this law's


@dataclass
class CornerConfig:
    """The edge-to-corner stage and the recovery (module docstring).  The speeds come from
    the plant (``cubli_drake.model.stage_design``) times ``speed_factor``; the jump's
    spin-up speed likewise times ``edge_speed_factor`` (0: the jump block's own
    ``target_speed_rpm``)."""

    speed_factor: float = 1.0
    edge_speed_factor: float = 1.15
    spin_up_time: float = 2.0  # s
    speed_gain: float = 0.01  # N m / (rad/s)
    edge_settle_time: float = 1.0  # s balanced on the edge before the corner spin-up
    ready_deg: float = 3.0
    ready_rate: float = 0.3  # rad/s
    capture_deg: float = 15.0
    fall_deg: float = 20.0
    settle_time: float = 1.0  # s
    stop_time: float = 3.0  # s
    retries: int = 2
    retry_factor: float = 1.03
    brakes: List[int] = field(default_factory=lambda: [1, 2])  # the corner wheels' brakes
    lqr_fall_deg: float = 30.0  # the corner controller's fall latch

    def validate(self, where: str = "corner") -> None:
        for name in ("speed_factor", "spin_up_time", "speed_gain", "ready_deg", "ready_rate",
                     "capture_deg", "fall_deg", "settle_time", "stop_time", "retry_factor",
                     "lqr_fall_deg"):
            check_positive(where, name, getattr(self, name))
        for name in ("edge_speed_factor", "edge_settle_time"):
            check_positive(where, name, getattr(self, name), allow_zero=True)
        if not (isinstance(self.retries, int) and self.retries >= 0):
            raise LawError(f"{where}: retries: {self.retries!r} must be a whole number >= 0")
        if not self.brakes:
            raise LawError(f"{where}: brakes: give the corner wheels' brakes (indices)")


def _angle(a, b) -> float:
    return math.acos(max(-1.0, min(1.0, float(a @ b))))


class ChainSupervisor(Law):
    """Face -> edge -> corner (module docstring).

    Inputs: ``quaternion``, ``angular_velocity`` (the estimate), ``wheel_speed``,
    ``edge_torque`` and ``corner_torque`` (the two gated controllers' outputs).  Outputs:
    ``command`` (the motor command), ``brake_command`` (num_brakes), ``edge_enable``,
    ``corner_enable``, ``mode``, ``attempts`` (the jump's), ``corner_attempts``.
    ``jump``: the face-to-edge supervisor; ``up_B``: the world's up in the body at the
    ``lying`` (both faces beside the edge), ``edge`` and ``corner`` poses;
    ``corner_speeds``: the corner wheels' design speeds [rad/s] (signed, per wheel).
    State: [the jump's 6, mode, mode entered at, corner attempts, speed factor, spin cmd (n)].
    """

    feedthrough = frozenset({"command"})
    feedthrough_inputs = {"command": frozenset({"edge_torque", "corner_torque"})}

    def __init__(self, jump: JumpSupervisor, config: CornerConfig, corner_speeds: Sequence[float],
                 up_edge_B, up_corner_B, up_faces_B: Sequence, name: str = "chain_supervisor"):
        config.validate(name)
        self.name, self.jump, self.config = name, jump, config
        self.period = jump.period
        self.num_wheels = n = jump.num_wheels
        self.num_brakes = jump.num_brakes
        for b in config.brakes:
            if not 0 <= b < self.num_brakes:
                raise LawError(f"{name}: brakes: {b!r} is not one of 0..{self.num_brakes - 1}")
        self.corner_speeds = np.asarray(corner_speeds, float)
        if self.corner_speeds.shape != (n,) or not np.all(np.isfinite(self.corner_speeds)):
            raise LawError(f"{name}: corner_speeds: {corner_speeds!r} needs {n} finite speeds")
        self.spun = [i for i in range(n) if abs(self.corner_speeds[i]) > 1e-9 and i != jump.wheel]
        self.up_edge = np.asarray(up_edge_B, float)
        self.up_corner = np.asarray(up_corner_B, float)
        self.up_faces = [np.asarray(u, float) for u in up_faces_B]
        self.torque_limit = jump.torque_limit
        # A triggered jump (``cubli-drake play``'s Jump button) reads its ``go`` through the chain.
        self.inputs = ports(("quaternion", 4), ("angular_velocity", 3), ("wheel_speed", n),
                            ("edge_torque", n), ("corner_torque", n),
                            *((("go", 1),) if jump.triggered else ()))
        self.outputs = ports(("command", n), ("brake_command", self.num_brakes), ("edge_enable", 1),
                             ("corner_enable", 1), ("mode", 1), ("attempts", 1),
                             ("corner_attempts", 1))

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.jump.initial_state(), [float(LYING), 0.0, 0.0, 1.0],
                               np.zeros(self.num_wheels)])

    def state_names(self) -> List[str]:
        return (self.jump.state_names()
                + [f"{self.name}.{s}" for s in ("mode", "since", "corner_attempts", "factor")]
                + [f"{self.name}.spin_command_{i}" for i in range(self.num_wheels)])

    def internal_states(self) -> List[int]:
        return []

    def on_jump_face(self, up_B) -> bool:
        return min(_angle(up_B, u) for u in self.up_faces) < math.radians(10.0)

    def update(self, x, u, t):
        c, t = self.config, scalar.value(t)
        xj = np.array([scalar.value(v) for v in x[:JUMP_STATES]])
        mode, since, tries, factor = (scalar.value(v) for v in x[JUMP_STATES:JUMP_STATES + 4])
        mode = int(round(mode))
        spin = np.zeros(self.num_wheels)
        q = np.array([scalar.value(v) for v in u["quaternion"]])
        qn = math.sqrt(float(q @ q))
        if not (math.isfinite(qn) and qn > 1e-9):  # a bad sample: hold everything
            return np.concatenate([xj, [float(mode), since, tries, factor], spin])
        q = q / qn
        w_B = np.array([scalar.value(v) for v in u["angular_velocity"]])
        up = up_in_body(q)
        theta, _ = hinge_angle_and_rate(q, w_B, self.jump.R_BM)
        lying = abs(scalar.value(theta)) > math.radians(self.jump.config.lying_deg)
        edge_tilt, corner_tilt = _angle(up, self.up_edge), _angle(up, self.up_corner)
        still = float(np.linalg.norm(w_B)) < c.ready_rate
        ready = math.radians(c.ready_deg)
        if mode <= STOPPED:
            if mode == LYING and not self.on_jump_face(up):
                if t - since > c.stop_time:  # on a face the jump does not start from
                    mode, since = STOPPED, t
                    xj[0], xj[1] = float(STOPPED), t
            else:
                xj = np.asarray(self.jump.update(xj, dict(u, balance_torque=u["edge_torque"]), t), float)
                new = int(round(xj[0]))
                if new != mode:
                    since = t
                mode = new
                if (mode == BALANCE and t - xj[1] >= c.edge_settle_time and edge_tilt < ready
                        and still):
                    mode, since = CORNER_SPIN_UP, t
        elif mode == CORNER_SPIN_UP:
            ramp = min(1.0, (t - since) / c.spin_up_time)
            w = np.array([scalar.value(v) for v in u["wheel_speed"]])
            target = self.corner_speeds * factor
            for i in self.spun:
                cmd = c.speed_gain * (target[i] * ramp - w[i])
                spin[i] = max(-self.torque_limit, min(self.torque_limit, cmd))
            if lying:
                mode, since = FAILED, t
                xj[0], xj[1] = float(FAILED), t
            elif ramp >= 1.0 and all(abs(w[i] - target[i]) <= 0.02 * abs(target[i]) for i in self.spun):
                mode, since = CORNER_BRAKE, t
        elif mode == CORNER_BRAKE:
            if corner_tilt < math.radians(c.capture_deg):
                mode, since = CORNER_BALANCE, t
            elif lying:
                mode, since = FAILED, t
                xj[0], xj[1] = float(FAILED), t
            elif t - since > c.settle_time and edge_tilt < ready:
                mode, since, tries, factor = self._retry(tries, factor, t)
                xj[0], xj[1] = float(mode), t
        elif mode == CORNER_BALANCE:
            if corner_tilt > math.radians(c.fall_deg):
                mode, since = FALLING, t
        elif mode == FALLING:
            if edge_tilt < ready:
                mode, since, tries, factor = self._retry(tries, factor, t)
                xj[0], xj[1] = float(mode), t
            elif t - since > c.settle_time and still and self.on_jump_face(up):
                # On a face: a new jump, at the same speed (this was a push, not a jump
                # too slow), counted against the jump's retries.
                mode = LYING if xj[2] < self.jump.config.retries else STOPPED
                since = t
                xj[0], xj[1], xj[2] = float(mode), t, xj[2] + (mode == LYING)
            elif t - since > c.stop_time:
                mode, since = STOPPED, t
                xj[0], xj[1] = float(STOPPED), t
        return np.concatenate([xj, [float(mode), since, tries, factor], spin])

    def _retry(self, tries, factor, t):
        """Back on the edge after a corner attempt: (mode, since, tries, factor)."""
        c = self.config
        if tries >= c.retries:
            return STOPPED, t, tries, factor
        return BALANCE, t, tries + 1, factor * c.retry_factor

    def output(self, x, u, t):
        n = self.num_wheels
        mode = int(round(scalar.value(x[JUMP_STATES])))
        brake = np.zeros(self.num_brakes)
        zero = np.zeros(n)
        edge_on = mode in (BALANCE, CORNER_SPIN_UP, CORNER_BRAKE, FALLING)
        corner_on = mode == CORNER_BALANCE
        if mode == STOPPED:  # the safe stop: every pad on, every motor off
            cmd, brake = zero, np.ones(self.num_brakes)
        elif mode <= STOPPED and mode != BALANCE:  # the jump's own modes (edge controller off)
            cmd, brake = self.jump.output(x[:JUMP_STATES], dict(u, balance_torque=zero), t)[:2]
        elif mode in (BALANCE, FALLING):
            cmd = u["edge_torque"] + zero
        elif mode in (CORNER_SPIN_UP, CORNER_BRAKE):
            keep = np.zeros(n)
            keep[self.jump.wheel] = 1.0  # the edge controller keeps its wheel, the spin loop the rest
            cmd = u["edge_torque"] * keep + x[JUMP_STATES + 4:]
            if mode == CORNER_BRAKE:
                brake[self.config.brakes] = 1.0
        else:  # CORNER_BALANCE
            cmd = u["corner_torque"] + zero
        return (cmd, brake, np.array([1.0 if edge_on else 0.0]), np.array([1.0 if corner_on else 0.0]),
                np.array([float(mode)]), x[2:3], x[JUMP_STATES + 2:JUMP_STATES + 3])
