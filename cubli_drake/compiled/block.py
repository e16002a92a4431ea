"""A discrete block of Drake C++ systems, built from symbolic expressions, with named
ports like a LeafSystem's.

``BlockBuilder`` collects a block's inputs, states, next-state expressions, outputs and
intermediate signals (``let``); ``build`` turns them into Drake primitives:

    inputs --> Multiplexer/PassThrough --.
                                         +--> let stages --> update --> ZeroOrderHold --> w
    w (fed back, one group per state) ---'                    |
                                         '--> output stage (outputs that read an input)
    w --> AffineSystem --> Demultiplexer (outputs of the state alone)

- ``update`` is a stateless ``SymbolicVectorSystem`` computing the next state; the
  ``ZeroOrderHold`` of period T samples it at the ticks and holds it: the hold is the
  block's state w.  Outputs of the state alone are then an affine map of w (one
  ``AffineSystem``, no expression evaluated between ticks); an output that is not
  affine in the state (a flag of the mode) is held too, as an extra state updated with
  the rest.
- ``let`` stages: Drake evaluates an expression tree without sharing subexpressions, so
  a formula used many times is computed once by a stage and read as a variable.
- Every stage reads only the signal groups (the inputs, each state, each let) its
  expressions use: a ``SymbolicVectorSystem`` builds an Environment entry for each
  variable it reads at each evaluation, which is most of its cost.
- The hold starts at zero, so a state declared
  with initial value x0 is held as z = x - x0 (expressions see z + x0): a default
  context is the declared initial state.
- Discrete plants only: a ``SymbolicVectorSystem`` in a diagram with continuous state
  aborts the process (Drake asks it for time derivatives), so ``build`` refuses a
  builder holding a continuous ``MultibodyPlant`` (``check_discrete``).
- Initialization events do not exist here; a block that needs one (the IMU's first
  sample at t = 0) declares ``initial`` expressions, and ``CompiledBlock.initialize``
  writes them (``simulate.set_initial_state`` calls it once the plant's state is set).
"""

from typing import Dict, List, Sequence

import numpy as np

BIG = 1e30  # stands in for infinity inside symbolic expressions


def as_expression(e):
    """``e`` (a float, a Variable or an Expression) as an Expression."""
    from pydrake.symbolic import Expression

    return e if isinstance(e, Expression) else Expression(e)


def clamp(v, lo, hi):
    """min(max(v, lo), hi) as an expression."""
    from pydrake.symbolic import max as smax, min as smin

    return smin(smax(v, lo), hi)


def _ids(exprs) -> set:
    out = set()
    for e in exprs:
        out.update(v.get_id() for v in as_expression(e).GetVariables())
    return out


def _affine_row(e, z):
    """(coefficients over z, constant) if ``e`` is affine in ``z``, else None."""
    from pydrake.symbolic import DecomposeAffineExpressions, Polynomial

    e = as_expression(e)
    if not e.is_polynomial() or Polynomial(e).TotalDegree() > 1:
        return None
    M, c = DecomposeAffineExpressions([e], z)
    return M[0], float(c[0])


def check_discrete(builder, what: str) -> None:
    """Raise if ``builder`` holds a system with continuous state (see the module)."""
    for system in builder.GetSystems():
        time_step = getattr(system, "time_step", None)
        if callable(time_step) and time_step() == 0:
            raise ValueError(f"{what}: the compiled blocks need a discrete plant "
                             f"({system.get_name()!r} is continuous, time_step 0)")


class BlockBuilder:
    """Collects a block's symbolic pieces; ``build`` adds them to a DiagramBuilder."""

    def __init__(self, name: str, period: float, twin_of=None):
        from pydrake.symbolic import Variable

        self.name = name
        self.period = float(period)
        self.twin_of = twin_of  # the Python system this block replaces
        self.t = Variable("t")
        self._inputs: List[tuple] = []  # (name, [Variable])
        self._states: List[tuple] = []  # (name, [Variable], x0)
        self._next: Dict[str, list] = {}
        self._initial: Dict[str, list] = {}
        self._outputs: List[tuple] = []  # (name, [Expression])
        self._lets: List[tuple] = []  # (name, [Variable], [Expression])

    def input(self, name: str, size: int) -> list:
        from pydrake.symbolic import Variable

        v = [Variable(f"{name}_{i}") for i in range(size)]
        self._inputs.append((name, v))
        return v

    def state(self, name: str, x0: Sequence[float]) -> list:
        """Declare a state; returns its value as expressions (z + x0, see the module)."""
        from pydrake.symbolic import Variable

        x0 = [float(v) for v in x0]
        v = [Variable(f"{name}_{i}") for i in range(len(x0))]
        self._states.append((name, v, x0))
        return [z + c if c != 0.0 else 1.0 * z for z, c in zip(v, x0)]

    def next_state(self, name: str, exprs: Sequence) -> None:
        self._next[name] = list(exprs)

    def initial(self, name: str, exprs: Sequence) -> None:
        """The state ``name`` at initialization, as expressions of the inputs and the
        declared initial state."""
        self._initial[name] = list(exprs)

    def output(self, name: str, exprs: Sequence) -> None:
        self._outputs.append((name, list(exprs)))

    def let(self, name: str, exprs: Sequence) -> list:
        """Intermediate signals, computed once per tick by a stage and seen by later
        expressions as variables (see the module)."""
        from pydrake.symbolic import Variable

        v = [Variable(f"{name}_{i}") for i in range(len(exprs))]
        self._lets.append((name, v, [as_expression(e) for e in exprs]))
        return v

    def build(self, builder, twin_of=None) -> "CompiledBlock":
        """Add the block's systems to ``builder``; ``twin_of`` (default: the builder's)
        is kept as ``CompiledBlock.twin_of``."""
        from pydrake.symbolic import Variable
        from pydrake.systems.primitives import (AffineSystem, Demultiplexer, Multiplexer,
                                                SymbolicVectorSystem, ZeroOrderHold)

        for name, v, _ in self._states:
            got = self._next.get(name)
            if got is None or len(got) != len(v):
                raise ValueError(f"block {self.name!r}: state {name!r} needs {len(v)} next-state "
                                 f"expressions, got {None if got is None else len(got)}")
        if not self._inputs:
            raise ValueError(f"block {self.name!r} has no input")
        check_discrete(builder, f"block {self.name!r}")
        T = self.period
        u = [x for _, v in self._inputs for x in v]
        z = [s for _, v, _ in self._states for s in v]
        x0 = np.array([c for _, _, x0 in self._states for c in x0])
        z_next = [as_expression(e) - c for name, _, xs in self._states
                  for e, c in zip(self._next[name], xs)]
        zero_z = {v: 0.0 for v in z}
        z_ids = {v.get_id() for v in z}

        # Outputs: of the state alone (affine rows, or held as extra states h), or not.
        rows, offsets, hidden, h_next, h0, h_of_z = [], [], [], [], [], []
        state_outputs, feed_outputs = [], []
        at_next = {v: e for v, e in zip(z, z_next)}
        for name, exprs in self._outputs:
            exprs = [as_expression(e) for e in exprs]
            if _ids(exprs) <= z_ids:
                state_outputs.append((name, len(exprs)))
                for e in exprs:
                    row = _affine_row(e, z)
                    if row is None:
                        h = Variable(f"{name}_held_{len(hidden)}")
                        g0 = float(e.Evaluate(zero_z))
                        hidden.append(h)
                        h_next.append(e.Substitute(at_next) - g0)
                        h0.append(g0)
                        h_of_z.append(e)
                        rows.append(("h", len(hidden) - 1))
                        offsets.append(g0)
                    else:
                        rows.append(("z", row[0]))
                        offsets.append(row[1])
            else:
                feed_outputs.append((name, exprs))
        w = z + hidden
        nw = len(w)

        def as_slice(r0, n):
            """Rows r0 .. r0+n of the state outputs as a slice [a, b) of w with no
            offset, or None."""
            idx = []
            for r in range(r0, r0 + n):
                kind, val = rows[r]
                if offsets[r] != 0.0:
                    return None
                if kind == "h":
                    idx.append(len(z) + val)
                    continue
                nonzero = np.flatnonzero(val)
                if len(nonzero) != 1 or val[nonzero[0]] != 1.0:
                    return None
                idx.append(int(nonzero[0]))
            return (idx[0], idx[0] + n) if idx == list(range(idx[0], idx[0] + n)) else None

        slices, r = [], 0
        for _, n in state_outputs:
            slices.append(as_slice(r, n))
            r += n
        # Outputs that are plain slices of the held state come straight from the one
        # Demultiplexer that also splits it into the stages' groups (no AffineSystem).
        direct = bool(state_outputs) and all(sl is not None for sl in slices)

        # Signal groups (variables, output port): the inputs (one Multiplexer), the held
        # state, each let.  Each stage reads only the groups it uses: every variable
        # read is an Environment entry built at each evaluation, the main cost here.
        inputs: Dict[str, object] = {}
        if len(self._inputs) == 1:
            from pydrake.systems.primitives import PassThrough

            entry = builder.AddSystem(PassThrough(len(u)))
            inputs[self._inputs[0][0]] = entry.get_input_port()
        else:
            entry = builder.AddSystem(Multiplexer([len(v) for _, v in self._inputs]))
            for i, (name, _) in enumerate(self._inputs):
                inputs[name] = entry.get_input_port(i)
        entry.set_name(f"{self.name}_in")
        hold = builder.AddSystem(ZeroOrderHold(T, nw))
        hold.set_name(self.name)
        groups = [(u, entry.get_output_port())]
        # The held state split at every declared state (and the held outputs), and at
        # the direct outputs' ends: each piece is a group.
        cuts, k = {0, nw}, 0
        for _, v, _ in self._states:
            k += len(v)
            cuts.add(k)
        if direct:
            for a, b in slices:
                cuts.update((a, b))
        cuts = sorted(cuts)
        pieces = list(zip(cuts[:-1], cuts[1:]))
        if len(pieces) == 1:
            piece_ports = [hold.get_output_port()]
        else:
            split = builder.AddSystem(Demultiplexer([b - a for a, b in pieces]))
            split.set_name(f"{self.name}_state")
            builder.Connect(hold.get_output_port(), split.get_input_port())
            piece_ports = [split.get_output_port(i) for i in range(len(pieces))]
        groups += [(w[a:b], p) for (a, b), p in zip(pieces, piece_ports)]

        def stage(name, exprs):
            """A stateless system computing ``exprs`` from the groups they read."""
            used = _ids(exprs)
            chosen = [(v, p) for v, p in groups if not used.isdisjoint(x.get_id() for x in v)]
            if not chosen:  # constant expressions: still read something (one input port)
                chosen = [groups[0]]
            sys_ = builder.AddSystem(SymbolicVectorSystem(
                time=self.t, input=[x for v, _ in chosen for x in v], output=exprs))
            sys_.set_name(f"{self.name}_{name}")
            if len(chosen) == 1:
                builder.Connect(chosen[0][1], sys_.get_input_port())
            else:
                mux = builder.AddSystem(Multiplexer([len(v) for v, _ in chosen]))
                mux.set_name(f"{self.name}_{name}_in")
                for i, (_, p) in enumerate(chosen):
                    builder.Connect(p, mux.get_input_port(i))
                builder.Connect(mux.get_output_port(), sys_.get_input_port())
            return sys_.get_output_port()

        for name, v, exprs in self._lets:
            groups.append((v, stage(name, exprs)))
        builder.Connect(stage("update", z_next + h_next), hold.get_input_port())

        outputs: Dict[str, object] = {}
        if direct:
            for (name, _), (a, b) in zip(state_outputs, slices):
                mine = [(pb - pa, p) for (pa, pb), p in zip(pieces, piece_ports) if a <= pa and pb <= b]
                if len(mine) == 1:
                    outputs[name] = mine[0][1]
                else:
                    mux = builder.AddSystem(Multiplexer([n for n, _ in mine]))
                    mux.set_name(f"{self.name}_{name}")
                    for i, (_, p) in enumerate(mine):
                        builder.Connect(p, mux.get_input_port(i))
                    outputs[name] = mux.get_output_port()
        elif state_outputs:
            S = np.zeros((len(rows), nw))
            for r, (kind, val) in enumerate(rows):
                if kind == "z":
                    S[r, :len(z)] = val
                else:
                    S[r, len(z) + val] = 1.0
            aff = builder.AddSystem(AffineSystem(np.zeros((0, 0)), np.zeros((0, nw)), np.zeros(0),
                                                 np.zeros((len(rows), 0)), S, np.asarray(offsets)))
            aff.set_name(f"{self.name}_state_outputs")
            builder.Connect(hold.get_output_port(), aff.get_input_port())
            self._split(builder, aff.get_output_port(), state_outputs, "state_outputs", outputs)
        if feed_outputs:
            port = stage("output_stage", [e for _, ex in feed_outputs for e in ex])
            self._split(builder, port, [(n, len(e)) for n, e in feed_outputs], "outputs", outputs)
        initial = None
        if self._initial:
            initial = []
            for name, v, xs in self._states:
                initial.extend(as_expression(e) for e in self._initial.get(name, list(xs)))
        return CompiledBlock(self.name, hold, inputs, outputs, x0, np.asarray(h0),
                             [(v, inputs[n]) for n, v in self._inputs], z, h_of_z, initial,
                             twin_of or self.twin_of)

    def _split(self, builder, port, sizes, what, outputs):
        from pydrake.systems.primitives import Demultiplexer

        if len(sizes) == 1:
            outputs[sizes[0][0]] = port
            return
        demux = builder.AddSystem(Demultiplexer([n for _, n in sizes]))
        demux.set_name(f"{self.name}_{what}_split")
        builder.Connect(port, demux.get_input_port())
        for i, (name, _) in enumerate(sizes):
            outputs[name] = demux.get_output_port(i)


class CompiledBlock:
    """What ``BlockBuilder.build`` made: named ports, and the hold holding the state."""

    def __init__(self, name, hold, inputs, outputs, x0, h0, input_groups, z, held_outputs,
                 initial, twin_of=None):
        self._name = name
        self.twin_of = twin_of
        self.system = hold  # the ZeroOrderHold whose state is the block's
        self._inputs = inputs
        self._outputs = outputs
        self._x0, self._h0 = x0, h0
        self._groups = input_groups  # (variables, InputPort)
        self._z = z
        self._held = held_outputs  # state outputs held as extra states, as expressions of z
        self._initial = initial

    def get_name(self) -> str:
        return self._name

    def GetInputPort(self, name: str):
        try:
            return self._inputs[name]
        except KeyError:
            raise ValueError(f"block {self._name!r} has no input port {name!r} "
                             f"(it has {', '.join(self._inputs)})") from None

    def GetOutputPort(self, name: str):
        try:
            return self._outputs[name]
        except KeyError:
            raise ValueError(f"block {self._name!r} has no output port {name!r} "
                             f"(it has {', '.join(self._outputs)})") from None

    def initialize(self, root_context) -> None:
        """The state at t = 0: the ``initial`` expressions of the inputs (and the
        declared initial state), if any; the held outputs follow it."""
        if self._initial is None:
            return
        env = {}
        for variables, port in self._groups:
            env.update(zip(variables, port.Eval(port.get_system().GetMyContextFromRoot(root_context))))
        ctx = self.system.GetMyMutableContextFromRoot(root_context)
        w = ctx.get_discrete_state_vector().value()
        env.update(zip(self._z, w[:len(self._z)]))
        z = np.array([float(e.Evaluate(env)) for e in self._initial]) - self._x0
        at_z = dict(zip(self._z, z))
        h = [float(g.Evaluate(at_z)) - g0 for g, g0 in zip(self._held, self._h0)]
        self.system.SetVectorState(ctx, np.concatenate([z, h]))

    def state_value(self, root_context) -> np.ndarray:
        """The block's state x (not the stored z = x - x0)."""
        ctx = self.system.GetMyContextFromRoot(root_context)
        return ctx.get_discrete_state_vector().value()[:len(self._x0)] + self._x0
