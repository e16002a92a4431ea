"""The C++ twin of ``diagram.HoldPose``, the hand holding the pivot until a time.

HoldPose's force is read at every plant step (it depends on time), so in Python it runs
at every step.  Here: a ``MatrixGain`` picks the pivot's coordinates and rates from the
plant state, a ``ConstantVectorSource`` holds the pose to return to (a context
parameter, written by ``initialize`` from the initial state, where the Python system's
initialization event latches it), and a stateless ``SymbolicVectorSystem`` computes
-k_p (q - q0) - k_d v before ``until`` and zero after.
"""

import numpy as np

from .block import check_discrete


class CompiledHoldPose:
    """Ports: ``get_output_port()`` (the generalized force, nv); ``twin_of``: the
    Python ``HoldPose`` whose configuration it uses."""

    def __init__(self, builder, hold, name: str = "hand_hold"):
        from pydrake.symbolic import Variable, if_then_else
        from pydrake.systems.primitives import (ConstantVectorSource, MatrixGain, Multiplexer,
                                                SymbolicVectorSystem)

        check_discrete(builder, f"block {name!r}")
        self.twin_of = hold
        self._name = name
        nq, nv, iq, iv = hold.num_positions, hold.num_velocities, hold.position_indices, hold.velocity_indices
        pick = np.zeros((2 * len(iq), nq + nv))
        for r, i in enumerate(iq):
            pick[r, i] = 1.0
        for r, i in enumerate(iv):
            pick[len(iq) + r, nq + i] = 1.0
        self._select = builder.AddSystem(MatrixGain(pick))
        self._select.set_name(f"{name}_pivot_state")
        self._pose = builder.AddSystem(ConstantVectorSource(np.zeros(len(iq))))
        self._pose.set_name(f"{name}_pose")
        mux = builder.AddSystem(Multiplexer([2 * len(iq), len(iq)]))
        mux.set_name(f"{name}_in")
        q = [Variable(f"q{i}") for i in range(len(iq))]
        v = [Variable(f"v{i}") for i in range(len(iv))]
        q0 = [Variable(f"q0_{i}") for i in range(len(iq))]
        t = Variable("t")
        on = t < hold.until
        f = [0.0 * t] * nv
        for r, i in enumerate(iv):
            f[i] = if_then_else(on, -hold.stiffness * (q[r] - q0[r]) - hold.damping * v[r], 0.0)
        law = builder.AddSystem(SymbolicVectorSystem(time=t, input=q + v + q0, output=f))
        law.set_name(name)
        builder.Connect(self._select.get_output_port(), mux.get_input_port(0))
        builder.Connect(self._pose.get_output_port(), mux.get_input_port(1))
        builder.Connect(mux.get_output_port(), law.get_input_port())
        self._out = law.get_output_port()

    def get_name(self) -> str:
        return self._name

    def get_input_port(self):
        return self._select.get_input_port()

    def get_output_port(self):
        return self._out

    def initialize(self, root_context) -> None:
        """Latch the pose to hold: the pivot's coordinates in the initial state."""
        sel = self._select.GetMyContextFromRoot(root_context)
        x = self._select.get_output_port().Eval(sel)
        n = len(self.twin_of.position_indices)
        ctx = self._pose.GetMyMutableContextFromRoot(root_context)
        self._pose.get_mutable_source_value(ctx).set_value(x[:n])
