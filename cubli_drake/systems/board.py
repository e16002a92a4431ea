"""A controller board: one LeafSystem per rate that runs a list of laws each tick.

Real firmware runs its blocks one after another in one loop at 5 ms; a ``Board`` does the
same in one Drake system, instead of one system per block.  Drake charges every leaf
system at every plant step, so a board keeps the diagram small; the laws are the same
objects ``LawSystem`` wraps, and the two forms give the same trajectories bit for bit.

Semantics (Drake's, for discrete systems): at a tick every law's outputs are evaluated
from the states before the tick (feedthrough outputs from their inputs, in dependency
order), then every law updates from those values.  Inputs from outside the board (the
station's samples, another board's outputs) are input ports named after their source;
every law output is an output port named ``"law.output"``.  Each law keeps its own
discrete state group.

A ``TemplateSystem``: it converts to AutoDiffXd, so Drake's ``Linearize`` of a board
differentiates the laws that run.
"""

import functools
from typing import Dict, List, Sequence, Tuple

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem


class BoardError(ValueError):
    """The laws on a board cannot run together; the message says which and why."""


def _plan(blocks):
    """Routes, external inputs and the output evaluation order of a list of (law, inputs)."""
    laws = [law for law, _ in blocks]
    if len({(law.period, law.offset) for law in laws}) != 1:
        raise BoardError(f"board: laws {[law.name for law in laws]} do not share one rate")
    index = {law.name: i for i, law in enumerate(laws)}
    externals: List[Tuple[str, int]] = []
    routes = []
    for law, inputs in blocks:
        r = []
        for name, src in inputs.items():
            law_name, _, out = src.rpartition(".")
            if law_name in index:
                j = index[law_name]
                r.append((name, j, laws[j].output_index(out)))
            else:
                if src not in [e for e, _ in externals]:
                    externals.append((src, law.input_port(name).size))
                r.append((name, -1, [e for e, _ in externals].index(src)))
        routes.append(r)
    # Output order: a law with feedthrough outputs after the laws it reads (a cycle
    # through feedthrough outputs is an algebraic loop).
    order, state = [], {}

    def visit(i, path):
        if state.get(i) == "done":
            return
        if state.get(i) == "busy":
            raise BoardError(f"board: an algebraic loop through feedthrough outputs: "
                             f"{' -> '.join(laws[k].name for k in path + [i])}")
        state[i] = "busy"
        if laws[i].feedthrough:
            for _, j, _ in routes[i]:
                if j >= 0:
                    visit(j, path + [i])
        state[i] = "done"
        order.append(i)

    for i in range(len(laws)):
        visit(i, [])
    return laws, routes, externals, order


@TemplateSystem.define("Board_")
def Board_(T):

    class Impl(LeafSystem_[T]):
        def _construct(self, name, blocks, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.set_name(name)
            self._blocks = list(blocks)
            laws, routes, externals, order = _plan(self._blocks)
            self.laws, self._routes, self._order = laws, routes, order
            self._is_float = T is float
            self.external_inputs = [src for src, _ in externals]
            self._ext_ports = [self.DeclareVectorInputPort(src, size) for src, size in externals]
            self._group = []
            for law in laws:
                x0 = np.asarray(law.initial_state(), float)
                self._group.append(int(self.DeclareDiscreteState(x0)) if x0.size else -1)
            if any(g >= 0 for g in self._group):
                self.DeclarePeriodicDiscreteUpdateEvent(laws[0].period, laws[0].offset, self._tick)
                if any(law.initializes for law in laws):
                    self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
            # The laws each output needs evaluated (itself, and what its feedthrough reads).
            self._cone = []
            for i in range(len(laws)):
                need, stack = set(), [i]
                while stack:
                    k = stack.pop()
                    if k in need:
                        continue
                    need.add(k)
                    if laws[k].feedthrough:
                        stack += [j for _, j, _ in routes[k] if j >= 0]
                self._cone.append([k for k in order if k in need])
            self.exported = []
            for i, law in enumerate(laws):
                cone = self._cone[i]
                # A feedthrough output reads the board's inputs (and the time) when some
                # feedthrough law in its cone reads an input port (or a time output).
                ext_in_cone = any(j < 0 for k in cone if laws[k].feedthrough for _, j, _ in routes[k])
                timed_cone = any(laws[k].time_outputs for k in cone if k != i)
                for o, p in enumerate(law.outputs):
                    prereq = {self.xd_ticket()}
                    if p.name in law.feedthrough:
                        if ext_in_cone:
                            prereq.add(self.all_input_ports_ticket())
                        if timed_cone:
                            prereq.add(self.time_ticket())
                    if p.name in law.time_outputs:
                        prereq.add(self.time_ticket())
                    spec = f"{law.name}.{p.name}"
                    self.DeclareVectorOutputPort(spec, p.size, functools.partial(self._calc, i, o),
                                                 prerequisites_of_calc=prereq)
                    self.exported.append(spec)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.get_name(), other._blocks, converter=converter)

        # ------------------------------------------------------------------ values
        def _states(self, context):
            return [context.get_discrete_state(g).CopyToVector() if g >= 0 else np.zeros(0)
                    for g in self._group]

        def _signal(self, v):
            if self._is_float:
                return np.ascontiguousarray(v, dtype=float)
            return np.asarray(v, dtype=object)

        def _inputs(self, i, outs, ext, context):
            u = {}
            for name, j, k in self._routes[i]:
                if j >= 0:
                    u[name] = outs[j][k]
                else:
                    v = ext[k]
                    if v is None:
                        v = ext[k] = self._ext_ports[k].Eval(context)
                    u[name] = v
            return u

        def _outputs(self, laws_to_eval, xs, context, t):
            """Each listed law's outputs (in dependency order), and the inputs read."""
            outs: Dict[int, tuple] = {}
            us: Dict[int, dict] = {}
            ext = [None] * len(self._ext_ports)
            for i in laws_to_eval:
                law = self.laws[i]
                if law.feedthrough:
                    us[i] = self._inputs(i, outs, ext, context)
                    y = law.output(xs[i], us[i], t)
                else:
                    y = law.output(xs[i], {}, t)
                outs[i] = tuple(self._signal(v) for v in y)
            return outs, us, ext

        def _calc(self, i, o, context, output):
            xs = self._states(context)
            outs, _, _ = self._outputs(self._cone[i], xs, context, context.get_time())
            output.SetFromVector(outs[i][o])

        def _run(self, context, discrete_state, initializing: bool):
            t = context.get_time()
            xs = self._states(context)
            outs, us, ext = self._outputs(self._order, xs, context, t)
            for i, law in enumerate(self.laws):
                g = self._group[i]
                if g < 0 or (initializing and not law.initializes):
                    continue
                u = us.get(i)
                if u is None:
                    u = self._inputs(i, outs, ext, context)
                x = law.initialize(xs[i], u, t) if initializing else law.update(xs[i], u, t)
                discrete_state.set_value(g, x)

        def _tick(self, context, discrete_state):
            self._run(context, discrete_state, False)

        def _initialize(self, context, discrete_state):
            self._run(context, discrete_state, True)

    return Impl


Board = Board_[None]
