"""Compiled twins of ``cubli_drake.events``: the brake's and the jump supervisor's state
machines, as expressions (each mode's branch, chosen by ``if_then_else`` on the mode)."""

import math

from ..control.base import hinge_angle_and_rate
from ..events import (BALANCE, BRAKE, FAILED, FLIGHT, IDEAL_DAMPING, LYING, SPIN_UP, STOPPED,
                      BrakeActuator, JumpSupervisor)
from .block import BIG, BlockBuilder, clamp
from .control import _unit


def add_compiled_brake(builder, brake: BrakeActuator):
    """The C++ twin of ``brake``: input ``command``; outputs ``damping``, ``engaged``."""
    from pydrake.symbolic import if_then_else, logical_and

    blk = BlockBuilder(brake.get_name() or "brake", brake.period)
    (cmd,) = blk.input("command", 1)
    # [commanded, commanded at, on]: the Python model's "t0 = -1" as a flag, so that no
    # state has a non-zero initial value (stored as an offset, a time would lose an ulp
    # and move the release by a tick).
    commanded, t0, on = blk.state("x", [0.0, 0.0, 0.0])
    t = blk.t
    want = cmd > 0.5
    t_cmd = if_then_else(commanded > 0.5, t0, t)  # the servo starts moving
    delay, hold = brake.servo_delay, brake.hold_time
    on_now = t - t_cmd >= delay - 1e-12
    if hold > 0:
        on_now = logical_and(on_now, t - t_cmd < delay + hold - 1e-12)
    blk.next_state("x", [if_then_else(want, 1.0, 0.0), if_then_else(want, t_cmd, 0.0),
                         if_then_else(logical_and(want, on_now), 1.0, 0.0)])
    engaged = if_then_else(on > 0.5, 1.0, 0.0)
    blk.output("damping", [IDEAL_DAMPING * engaged if brake.kind == "ideal" else 0.0 * on])
    blk.output("engaged", [engaged])
    return blk.build(builder, twin_of=brake)


def add_compiled_supervisor(builder, sup: JumpSupervisor):
    """The C++ twin of ``sup`` (``JumpSupervisor._update``): inputs ``quaternion``,
    ``angular_velocity``, ``wheel_speed``; outputs ``spin_command``, ``brake_command``,
    ``balance_enable``, ``mode``, ``attempts``, ``target_speed``."""
    from pydrake.symbolic import abs as sabs, atan2, if_then_else, logical_and, logical_not, logical_or
    from pydrake.symbolic import min as smin

    c, T, n, wheel = sup.config, sup.period, sup.num_wheels, sup.wheel
    lim = min(sup.torque_limit, BIG)
    blk = BlockBuilder(sup.get_name() or "jump_supervisor", T)
    q = blk.input("quaternion", 4)
    w_B = blk.input("angular_velocity", 3)
    ws = blk.input("wheel_speed", n)
    x = blk.state("x", sup.initial_state())
    mode, since, attempts, target, sign, cmd = x
    t = blk.t
    theta, rate = hinge_angle_and_rate(_unit(q), w_B, sup.R_BM, atan2=atan2)
    theta, rate, w = blk.let("measurement", [theta, rate, 1.0 * ws[wheel]])
    lying = sabs(theta) > math.radians(c.lying_deg)
    cap = sabs(theta) < math.radians(c.capture_deg)
    zero = 0.0 * mode

    def stay():
        return [mode, since, attempts, target, sign, zero]

    def go(new, cond, base=None):
        """``base`` (default: stay) with the mode ``new`` entered now where ``cond``."""
        base = base or stay()
        moved = [new + zero, t + zero] + base[2:]
        return [if_then_else(cond, m, b) for m, b in zip(moved, base)]

    # LYING: wait for the start-up window, then spin up against the floor.
    lying_ok = logical_and(lying, t >= c.start - 1e-12)
    b_lying = go(SPIN_UP, lying_ok)
    b_lying[4] = if_then_else(lying_ok, if_then_else(theta < 0, 1.0, -1.0), sign)
    # SPIN_UP: the speed loop on a ramp, then the brake.
    ramp = smin(1.0, (t - since) / max(c.spin_up_time, 1e-9))
    spin = clamp(c.speed_gain * (sign * target * ramp - w), -lim, lim)
    b_spin = go(BRAKE, logical_and(ramp >= 1.0, sabs(w) >= 0.98 * target))
    b_spin[5] = spin
    # BRAKE: up in the air, or lying still (failed).
    settled = t - since > c.settle_time
    b_brake = go(FLIGHT, logical_and(logical_not(lying), cap),
                 go(FAILED, logical_and(logical_and(settled, lying), sabs(rate) < 0.05)))
    # FLIGHT: hand over in the capture window, or failed.
    catch = logical_and(cap, logical_or(sabs(theta) >= math.radians(c.capture_min_deg), theta * rate < 0))
    b_flight = go(BALANCE, catch, go(FAILED, logical_and(lying, settled)))
    b_balance = go(FAILED, lying)
    # FAILED: retry faster, or stop.
    retry = logical_and(attempts < c.retries,
                        target * c.retry_factor <= c.max_speed_rpm * 2 * math.pi / 60)
    again = [LYING + zero, t + zero, attempts + 1.0, target * c.retry_factor, sign, zero]
    b_failed = [if_then_else(retry, a, s) for a, s in zip(again, [STOPPED + zero, t + zero] + stay()[2:])]
    branches = [(LYING, b_lying), (SPIN_UP, b_spin), (BRAKE, b_brake), (FLIGHT, b_flight),
                (BALANCE, b_balance), (FAILED, b_failed)]
    nxt = stay()
    for k, b in reversed(branches):
        nxt = [if_then_else(mode == k, bv, nv) for bv, nv in zip(b, nxt)]
    blk.next_state("x", nxt)

    def flag(k):
        return if_then_else(mode == k, 1.0, 0.0)

    blk.output("spin_command", [if_then_else(mode == SPIN_UP, cmd, 0.0) if i == wheel else zero
                                for i in range(n)])
    blk.output("brake_command", [flag(BRAKE)])
    blk.output("balance_enable", [flag(BALANCE)])
    blk.output("mode", [1.0 * mode])
    blk.output("attempts", [1.0 * attempts])
    blk.output("target_speed", [1.0 * target])
    return blk.build(builder, twin_of=sup)
