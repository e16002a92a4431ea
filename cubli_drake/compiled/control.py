"""Compiled twins of the controllers: ``DiscreteController``'s tick around a law.

The tick (``control.base.DiscreteController._tick``): before ``start`` nothing changes;
a gated controller whose ``enable`` is below 0.5 is off and reset; the fall latch; the
law, clipped to the torque limit; then the law's own state.  ``add_compiled_pid`` puts
paper 000's parallel PID (``control.pid.ParallelPid``) in it.  The hinge angle is
``control.base.hinge_angle_and_rate`` itself, called with the symbolic ``atan2``.

Not carried over: the Python tick's replacement of a non-finite torque by zero.  A
non-finite input (the simulated sensors produce none) propagates to the torque, or makes
the evaluation raise (the square root of a NaN): use the Python blocks for
fault-injection studies.
"""

from ..control.base import hinge_angle_and_rate
from ..control.pid import ParallelPid
from .block import BIG, BlockBuilder, clamp


def _unit(q):
    from pydrake.symbolic import if_then_else, sqrt

    n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    n = if_then_else(n > 1e-300, n, 1.0)  # a zero quaternion must not raise (Evaluate)
    return [q[i] / n for i in range(4)]


def _tick(blk, controller, torque, fallen, internal, tilt, law, new_internal, enable=None):
    """The next (torque, fallen, internal state) of ``DiscreteController._tick``.

    ``law``: the clipped torque of each wheel; ``new_internal``: the law's next state
    given that torque; ``tilt``: the fall detector's angle; ``enable``: the gate input's
    variable (a gated controller)."""
    from pydrake.symbolic import abs as sabs, if_then_else, logical_or

    started = blk.t >= controller.start - 1e-12
    fall_now = logical_or(fallen[0] > 0.5, sabs(tilt) > controller.fall_limit)
    on = enable >= 0.5 if enable is not None else None

    def pick(hold, off, fell, run):
        v = if_then_else(fall_now, fell, run)
        if on is not None:
            v = if_then_else(on, v, off)
        return if_then_else(started, v, hold)

    zero = 0.0 * fallen[0]
    blk.next_state("torque", [pick(torque[i], zero, zero, law[i]) for i in range(len(torque))])
    blk.next_state("fallen", [pick(fallen[0], zero, 1.0 + zero, zero)])
    blk.next_state("internal", [pick(internal[i], zero, internal[i], new_internal[i])
                                for i in range(len(internal))])


def add_compiled_pid(builder, pid: ParallelPid):
    """The C++ twin of ``pid``: the ports of a ``DiscreteController`` (``quaternion``,
    ``angular_velocity``, ``wheel_angle``, ``wheel_speed``, ``enable`` if gated;
    ``torque``, ``fallen``)."""
    from pydrake.symbolic import abs as sabs, atan2, if_then_else, logical_and, logical_or

    n, T, g = pid.num_wheels, pid.period, pid.gains
    lim = min(pid.torque_limit, BIG)
    blk = BlockBuilder(pid.get_name() or "controller_pid", T)
    q = blk.input("quaternion", 4)
    w_B = blk.input("angular_velocity", 3)
    blk.input("wheel_angle", n)
    ws = blk.input("wheel_speed", n)
    (enable,) = blk.input("enable", 1) if pid.enable is not None else (None,)
    torque = blk.state("torque", [0.0] * n)
    fallen = blk.state("fallen", [0.0])
    s_t, s_w, prev_t, prev_w, primed = mem = blk.state("internal", [0.0] * 5)

    theta, rate = hinge_angle_and_rate(_unit(q), w_B, pid.R_BM, atan2=atan2)
    e_t, rate, e_w = blk.let("measurement", [theta - g.theta_ref, rate, 1.0 * ws[pid.wheel]])
    is_primed = primed > 0.5
    d_t = rate if g.angle_derivative == "rate" else if_then_else(is_primed, (e_t - prev_t) / T, 0.0)
    d_w = if_then_else(is_primed, (e_w - prev_w) / T, 0.0)
    i_t = clamp(g.angle.ki * T * s_t, -lim, lim)
    i_w = clamp(g.wheel.ki * T * s_w, -lim, lim)
    u = (g.angle.kp * e_t + i_t + g.angle.kd * d_t
         + g.wheel.kp * e_w + i_w + g.wheel.kd * d_w)
    (u,) = blk.let("law", [clamp(u, -lim, lim)])
    # Conditional integration (ParallelPid.update_internal_state): an integrator holds
    # while the output is saturated in its direction.
    saturated = sabs(u) >= lim

    def integrate(s, e):
        same = logical_or(logical_and(e > 0, u > 0), logical_and(e <= 0, u <= 0))
        return if_then_else(logical_and(logical_and(saturated, same), e != 0), s, s + e)

    new_mem = [integrate(s_t, e_t), integrate(s_w, e_w), 1.0 * e_t, 1.0 * e_w, 1.0 + 0.0 * e_t]
    law = [u if i == pid.wheel else 0.0 * u for i in range(n)]
    _tick(blk, pid, torque, fallen, mem, e_t, law, new_mem, enable)
    blk.output("torque", torque)
    blk.output("fallen", fallen)
    return blk.build(builder, twin_of=pid)
