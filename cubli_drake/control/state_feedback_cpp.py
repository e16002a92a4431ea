"""The true-state edge LQR as Drake C++ systems: no Python on the simulation path.

``LqrController`` (Python) reads the estimator's ports at every 5 ms tick.  When it sees
the true state on the hinge (``estimator: true_state``), with no integrator, no jump gate
and the design's own state coordinates, its law is u = sat(-K (x - x0)) with a latched
fall cut-off, all of which Drake's C++ primitives do:

    plant state --> SymbolicVectorSystem (discrete, period T) --> Demultiplexer
                    state: fallen; output: [gated u, fallen]      |-- u --> ZeroOrderHold(T) --> torque
                                                                   '-- fallen

The symbolic system's output is u = clamp(-K (x - x0), +-limit), or 0 once fallen or
before ``start``; its discrete state latches ``fallen`` when |theta - theta0| exceeds the
fall limit (``DiscreteController._tick``'s rule).  The hold samples it at the ticks, so
the torque at [t_k, t_k + T) is computed from the state the Python tick would read at
t_k, and the fall latch changes at the same tick: the two implementations give the same
trajectory (``tests/test_control.py``), and benchmarks/ measure the difference.
"""

from typing import Optional, Tuple

from ..analysis import _state_names
from ..compiled.block import BIG  # an infinite torque limit inside symbolic expressions
from .lqr import LqrController


def cpp_state_feedback_blocker(controller, cube, estimator: str, jump_enabled: bool) -> Optional[str]:
    """Why ``controller`` cannot run as C++ state feedback on ``cube``'s plant (None: it can)."""
    if not isinstance(controller, LqrController):
        return "not an LQR controller"
    d = controller.design
    if cube.plant.time_step() <= 0:
        # A discrete SymbolicVectorSystem cannot sit in a diagram with continuous state
        # (Drake asks every subsystem for time derivatives, and it aborts).
        return "a continuous plant (time_step 0)"
    if _state_names(cube) != list(d.state_names):
        return f"the plant's state is not the design's (pivot {cube.config.pivot!r})"
    if estimator != "true_state":
        return f"estimator {estimator!r} (the C++ path reads the plant state itself)"
    if d.pivot != "hinge":
        return f"pivot {d.pivot!r} (corner designs align the estimate's yaw at the first sample)"
    if d.integrated:
        return "an integrator in the design"
    if jump_enabled or controller.enable is not None:
        return "a jump supervisor gates the controller"
    return None


def add_cpp_state_feedback(builder, cube, controller: LqrController) -> Tuple[object, object]:
    """Add the C++ equivalent of ``controller`` reading ``cube``'s plant state.

    Returns (torque port, fallen port).  Raises ValueError if it is not equivalent
    (``cpp_state_feedback_blocker``).
    """
    from pydrake.symbolic import (
        Variable,
        abs as sym_abs,
        if_then_else,
        logical_and,
        logical_not,
        logical_or,
        max as sym_max,
        min as sym_min,
    )
    from pydrake.systems.primitives import Demultiplexer, SymbolicVectorSystem, ZeroOrderHold

    why = cpp_state_feedback_blocker(controller, cube, "true_state", False)
    if why:
        raise ValueError(f"C++ state feedback: {why}")
    d = controller.design
    plant = cube.plant
    nx, nu = len(d.x0), d.K.shape[0]
    x = [Variable(f"x{i}") for i in range(nx)]
    t = Variable("t")
    fallen = Variable("fallen")
    i_theta = d.state_names.index("pivot_hinge_q")
    theta = x[i_theta] - float(d.x0[i_theta])
    started = t >= controller.start - 1e-12
    fall_now = logical_or(fallen > 0.5, sym_abs(theta) > controller._fall_limit)
    limit = min(controller._limit, BIG)
    outputs = []
    K = d.K[:, :nx]
    for i in range(nu):
        u = sum(-float(K[i, j]) * (x[j] - float(d.x0[j])) for j in range(nx) if K[i, j] != 0.0)
        u = sym_min(sym_max(u, -limit), limit)
        outputs.append(if_then_else(logical_and(started, logical_not(fall_now)), u, 0.0))
    outputs.append(1.0 * fallen)
    law = builder.AddSystem(SymbolicVectorSystem(
        time=t, state=[fallen], input=x,
        dynamics=[if_then_else(logical_and(started, fall_now), 1.0, fallen)],
        output=outputs, time_period=controller.period))
    law.set_name("controller_lqr_cpp")
    builder.Connect(plant.get_state_output_port(), law.get_input_port())
    split = builder.AddSystem(Demultiplexer([nu, 1]))
    split.set_name("controller_lqr_cpp_outputs")
    builder.Connect(law.get_output_port(), split.get_input_port())
    hold = builder.AddSystem(ZeroOrderHold(controller.period, nu))
    hold.set_name("controller_lqr_cpp_hold")
    builder.Connect(split.get_output_port(0), hold.get_input_port())
    return hold.get_output_port(), split.get_output_port(1)


