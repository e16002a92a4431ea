"""A board: one LeafSystem that runs a list of laws at one rate.

Real firmware runs its blocks one after another in one loop at 5 ms; a ``Board`` does the
same in one Drake system, instead of one system per block.  Drake charges every leaf
system at every plant step, so a board keeps the diagram small.  ``LawSystem(law)`` is a
board of one law whose ports carry the law's own port names: the same code, so the two
forms give the same trajectories bit for bit.

Semantics (Drake's, for discrete systems): at a tick every law's outputs are evaluated
from the states before the tick (feedthrough outputs from their inputs, in dependency
order), then every law updates from those values.  Inputs from outside the board (the
station's samples, another board's outputs) are input ports named after their source;
every law output is an output port named ``"law.output"`` (a law system: ``"output"``).
Each law keeps its own discrete state group.

Values are cached the Drake way: each law's outputs are computed by cache entries whose
prerequisites are exactly what they read (the law's state; for its feedthrough outputs
the cache entries or input ports they read; the time for its time outputs), so an output
is recomputed only when something it depends on changed, however many ports read it.

A ``TemplateSystem``: it converts to AutoDiffXd, so Drake's ``Linearize`` of a board
differentiates the laws that run.
"""

import functools
from typing import Dict, List, Tuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem_, ValueProducer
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
    # A cycle through feedthrough outputs is an algebraic loop.
    state = {}

    def visit(i, path):
        if state.get(i) == "done":
            return
        if state.get(i) == "busy":
            raise BoardError(f"board: an algebraic loop through feedthrough outputs: "
                             f"{' -> '.join(laws[k].name for k in path + [i])}")
        state[i] = "busy"
        if laws[i].feedthrough:
            for _, j, k in routes[i]:
                if j >= 0 and laws[j].outputs[k].name in laws[j].feedthrough:
                    visit(j, path + [i])
        state[i] = "done"

    for i in range(len(laws)):
        visit(i, [])
    # The tick's evaluation order: a feedthrough law after the laws it reads.
    order, seen = [], set()

    def place(i):
        if i in seen:
            return
        seen.add(i)
        if laws[i].feedthrough:
            for _, j, _ in routes[i]:
                if j >= 0:
                    place(j)
        order.append(i)

    for i in range(len(laws)):
        place(i)
    return laws, routes, externals, order


def _group(law, output: str) -> Tuple[bool, bool]:
    """Which cache entry computes an output: (reads the inputs, reads the time)."""
    return output in law.feedthrough, output in law.time_outputs


@TemplateSystem.define("Board_")
def Board_(T):

    class Impl(LeafSystem_[T]):
        def _construct(self, name, blocks, qualified: bool = True, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.set_name(name)
            self._blocks = list(blocks)
            self._qualified = qualified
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
            # One cache entry per law and per kind of output (state only, with inputs,
            # with time), declared in dependency order so that a feedthrough entry can
            # name the entries it reads as prerequisites.
            self._cache: Dict[Tuple[int, Tuple[bool, bool]], object] = {}
            done = set()

            def declare(i):
                if i in done:
                    return
                law = laws[i]
                if law.feedthrough:
                    for j, k in self._internal_sources(i):
                        declare(j)
                for key in dict.fromkeys(_group(law, p.name) for p in law.outputs):
                    prereq = {self.xd_ticket()}
                    if key[0]:  # what the law's inputs read: entries upstream, input ports
                        for name, j, k in routes[i]:
                            if j >= 0:
                                prereq.add(self._cache[(j, _group(laws[j], laws[j].outputs[k].name))].ticket())
                            else:
                                prereq.add(self._ext_ports[k].ticket())
                    if key[1]:
                        prereq.add(self.time_ticket())
                    self._cache[(i, key)] = self.DeclareCacheEntry(
                        f"{law.name} outputs {key}",
                        ValueProducer(allocate=lambda: Value[object](()),
                                      calc=functools.partial(self._calc_outputs, i)),
                        prerequisites_of_calc=prereq)
                done.add(i)

            for i in range(len(laws)):
                declare(i)
            # Each route as (input name, cache entry or None, output index or input port).
            self._fast_routes = [
                [(name, self._cache[(j, _group(laws[j], laws[j].outputs[k].name))], k) if j >= 0
                 else (name, None, self._ext_ports[k]) for name, j, k in routes[i]]
                for i in range(len(laws))]
            self.exported = []
            for i, law in enumerate(laws):
                for o, p in enumerate(law.outputs):
                    spec = f"{law.name}.{p.name}"
                    entry = self._cache[(i, _group(law, p.name))]
                    self.DeclareVectorOutputPort(spec if qualified else p.name, p.size,
                                                 functools.partial(self._calc_port, entry, o),
                                                 prerequisites_of_calc={entry.ticket()})
                    self.exported.append(spec)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.get_name(), other._blocks, other._qualified,
                            converter=converter)

        @property
        def law(self):
            """The law of a one-law board (a ``LawSystem``)."""
            if len(self.laws) != 1:
                raise AttributeError(f"board {self.get_name()!r} runs {len(self.laws)} laws; use .laws")
            return self.laws[0]

        def _internal_sources(self, i):
            return [(j, k) for _, j, k in self._routes[i] if j >= 0]

        # ------------------------------------------------------------------ values
        def _state(self, context, i):
            g = self._group[i]
            return context.get_discrete_state(g).CopyToVector() if g >= 0 else np.zeros(0)

        def _signal(self, v):
            if self._is_float:
                if type(v) is np.ndarray and v.dtype == np.float64 and v.flags.c_contiguous:
                    return v
                return np.ascontiguousarray(v, dtype=float)
            return np.asarray(v, dtype=object)

        def _inputs(self, context, i):
            """Law i's inputs, from the cache entries upstream and the input ports."""
            u = {}
            for name, entry, k in self._fast_routes[i]:
                u[name] = k.Eval(context) if entry is None else entry.Eval(context)[k]
            return u

        def _calc_outputs(self, i, context, value):
            law = self.laws[i]
            u = self._inputs(context, i) if law.feedthrough else {}
            y = law.output(self._state(context, i), u, context.get_time())
            value.set_value(tuple(self._signal(v) for v in y))

        def _calc_port(self, entry, o, context, output):
            output.SetFromVector(entry.Eval(context)[o])

        def _run(self, context, discrete_state, initializing: bool):
            """A tick: every law's outputs from the states before it (in Python, in
            dependency order: the same law calls the cache entries make), then every
            law's update."""
            t = context.get_time()
            laws, routes = self.laws, self._routes
            xs = [context.get_discrete_state(g).CopyToVector() if g >= 0 else np.zeros(0)
                  for g in self._group]
            ext = [None] * len(self._ext_ports)
            outs = [None] * len(laws)
            us = [None] * len(laws)

            def inputs(i):
                u = {}
                for name, j, k in routes[i]:
                    if j >= 0:
                        u[name] = outs[j][k]
                    else:
                        v = ext[k]
                        if v is None:
                            v = ext[k] = self._ext_ports[k].Eval(context)
                        u[name] = v
                return u

            signal = self._signal
            for i in self._order:
                law = laws[i]
                if law.feedthrough:
                    us[i] = inputs(i)
                    y = law.output(xs[i], us[i], t)
                else:
                    y = law.output(xs[i], {}, t)
                outs[i] = tuple(signal(v) for v in y)
            for i, law in enumerate(laws):
                g = self._group[i]
                if g < 0 or (initializing and not law.initializes):
                    continue
                u = us[i] if us[i] is not None else inputs(i)
                x = law.initialize(xs[i], u, t) if initializing else law.update(xs[i], u, t)
                discrete_state.set_value(g, x)

        def _tick(self, context, discrete_state):
            self._run(context, discrete_state, False)

        def _initialize(self, context, discrete_state):
            self._run(context, discrete_state, True)

    return Impl


Board = Board_[None]


def LawSystem(law):
    """One law as one LeafSystem: an input port per law input and an output port per law
    output, under the law's own port names (a board of that one law)."""
    system = Board(law.name, [(law, {p.name: p.name for p in law.inputs})], False)
    return system
