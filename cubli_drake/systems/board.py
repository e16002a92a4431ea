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
    """Routes, external inputs and the evaluation order (a feedthrough law after the laws
    it reads) of a list of (law, inputs); refuses algebraic loops."""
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
    # The evaluation order: a feedthrough law after the laws it reads.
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


def _live(laws, routes, order, latch: bool):
    """The outputs (law index, output index) a board computes when they are read; the
    others it latches.  Live: a time output, and a feedthrough output of a law that reads
    an input from outside the board or a live output (their values can change between
    ticks); with ``latch`` False, every output."""
    live = set()
    for i in order:
        law = laws[i]
        for o, p in enumerate(law.outputs):
            reads = law.reads(p.name)
            if (not latch or p.name in law.time_outputs
                    or any(name in reads and (j < 0 or (j, k) in live) for name, j, k in routes[i])):
                live.add((i, o))
    return live


def _group(law, output: str) -> Tuple[bool, bool]:
    """Which cache entry computes an output: (reads the inputs, reads the time)."""
    return output in law.feedthrough, output in law.time_outputs


@TemplateSystem.define("Board_")
def Board_(T):

    class Impl(LeafSystem_[T]):
        def _construct(self, name, blocks, qualified: bool = True, latch: bool = True,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.set_name(name)
            self._blocks = list(blocks)
            self._qualified, self._latch = qualified, latch
            laws, routes, externals, order = _plan(self._blocks)
            self.laws, self._routes, self._order = laws, routes, order
            self._is_float = T is float
            self.external_inputs = [src for src, _ in externals]
            self._ext_sizes = [size for _, size in externals]
            self._ext_ports = [self.DeclareVectorInputPort(src, size) for src, size in externals]
            x0s = [np.asarray(law.initial_state(), float) for law in laws]
            self._group = [int(self.DeclareDiscreteState(x0)) if x0.size else -1 for x0 in x0s]
            live = _live(laws, routes, order, latch)
            # Latched outputs: a discrete state group each, written at every tick from the
            # states after it; their ports are Drake's state output ports (no Python when
            # another system reads them).
            self._latched = [[o for o in range(len(law.outputs)) if (i, o) not in live]
                             for i, law in enumerate(laws)]
            self._has_live = [any((i, o) in live for o in range(len(law.outputs)))
                              for i, law in enumerate(laws)]
            # Which laws' outputs the updates read (the others need no value before a tick).
            self._read = [False] * len(laws)
            for r in routes:
                for _, j, _ in r:
                    if j >= 0:
                        self._read[j] = True
            # The laws _post runs: those that latch an output, and the sources of a
            # latched feedthrough output.
            need = [bool(outs) for outs in self._latched]
            for i in reversed(order):
                law = laws[i]
                reads = set().union(*(law.reads(law.outputs[o].name) for o in self._latched[i]))
                for name, j, _ in routes[i]:
                    if j >= 0 and name in reads:
                        need[j] = True
            self._post_needs = need
            self._memo = None  # (states after the last tick, the outputs computed from them)
            self._entry_memo = [None] * len(laws)
            post = self._post(x0s, [np.zeros(n) for n in self._ext_sizes], 0.0, defaults=True)
            self._latch_group = {}
            for i, outs in enumerate(self._latched):
                for o in outs:
                    self._latch_group[(i, o)] = self.DeclareDiscreteState(
                        np.asarray(post[i][o], float))
            self._latch_items = [((i, o), int(g)) for (i, o), g in self._latch_group.items()]
            ticks = any(g >= 0 for g in self._group) or self._latch_group
            if ticks:
                self.DeclarePeriodicDiscreteUpdateEvent(laws[0].period, laws[0].offset, self._tick)
                if self._latch_group or any(law.initializes for law in laws):
                    self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
            # The live outputs: one cache entry per law and per kind of output (state only,
            # with inputs, with time), declared in dependency order so that a feedthrough
            # entry can name the entries it reads as prerequisites.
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
                if self._has_live[i]:
                    declare(i)
            self._law_entries = []
            for i, law in enumerate(laws):
                by_key = {}
                if self._has_live[i]:
                    for o, p in enumerate(law.outputs):
                        by_key.setdefault(_group(law, p.name), []).append(o)
                self._law_entries.append([(self._cache[(i, key)], outs,
                                           all((i, o) not in live for o in outs))
                                          for key, outs in by_key.items()])
            # The routes of the laws with entries, each as (input name, cache entry or None,
            # output index or input port).
            self._fast_routes = [
                [(name, self._cache[(j, _group(laws[j], laws[j].outputs[k].name))], k) if j >= 0
                 else (name, None, self._ext_ports[k]) for name, j, k in routes[i]]
                if any(key[0] == i for key in self._cache) and laws[i].feedthrough else []
                for i in range(len(laws))]
            self.exported = []
            for i, law in enumerate(laws):
                for o, p in enumerate(law.outputs):
                    spec = f"{law.name}.{p.name}"
                    port_name = spec if qualified else p.name
                    if (i, o) in self._latch_group:
                        self.DeclareStateOutputPort(port_name, self._latch_group[(i, o)])
                    else:
                        entry = self._cache[(i, _group(law, p.name))]
                        self.DeclareVectorOutputPort(port_name, p.size,
                                                     functools.partial(self._calc_port, entry, o),
                                                     prerequisites_of_calc={entry.ticket()})
                    self.exported.append(spec)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.get_name(), other._blocks, other._qualified,
                            other._latch, converter=converter)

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

        def _law_outputs(self, i, x, u, t):
            """Law i's outputs as signals; with more than one cache entry (and floats),
            the previous call's if (x, u, t) are the same values."""
            law = self.laws[i]
            if self._is_float and len(self._law_entries[i]) > 1:
                key = (t, x.tobytes(), *(v.tobytes() for v in u.values()))
                memo = self._entry_memo[i]
                if memo is not None and memo[0] == key:
                    return memo[1]
                y = tuple(self._signal(v) for v in law.output(x, u, t))
                self._entry_memo[i] = (key, y)
                return y
            return tuple(self._signal(v) for v in law.output(x, u, t))

        def _calc_outputs(self, i, context, value):
            u = self._inputs(context, i) if self.laws[i].feedthrough else {}
            value.set_value(self._law_outputs(i, self._state(context, i), u, context.get_time()))

        def _calc_port(self, entry, o, context, output):
            output.SetFromVector(entry.Eval(context)[o])

        @staticmethod
        def _key(xs):
            return b"".join(x.tobytes() for x in xs)

        def _pre(self, context, xs, ext, t):
            """Every law's outputs before a tick that an update reads: a law with live
            outputs from its cache entries (a reader may have computed them already); the
            others from the values the last tick latched, if the states are still the ones
            it left (else computed here)."""
            laws = self.laws
            memo = self._memo
            use = self._is_float and memo is not None and memo[0] == self._key(xs)
            pre = [None] * len(laws)
            for i in self._order:
                if not self._read[i]:
                    continue
                if self._has_live[i]:
                    entries = self._law_entries[i]
                    if len(entries) == 1:
                        pre[i] = entries[0][0].Eval(context)
                    else:
                        y = [None] * len(laws[i].outputs)
                        for entry, idx, latched in entries:
                            v = memo[1][i] if use and latched else entry.Eval(context)
                            for o in idx:
                                y[o] = v[o]
                        pre[i] = y
                elif use:
                    pre[i] = memo[1][i]
                else:
                    law = laws[i]
                    u = self._gather(i, pre, ext, context) if law.feedthrough else {}
                    pre[i] = tuple(self._signal(v) for v in law.output(xs[i], u, t))
            return pre

        def _gather(self, i, outs, ext, context):
            """Law i's inputs from ``outs`` (other laws' outputs) and the external inputs
            (fetched once per tick)."""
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

        def _post(self, xs, ext, t, context=None, defaults=False):
            """The outputs of the laws that latch any, from the states ``xs`` (after a
            tick), in dependency order.  A latched output reads no live value, so live
            inputs (the external ones: their values before the tick) only fill the
            arguments of outputs that are discarded."""
            laws = self.laws
            post = [None] * len(laws)
            need = self._post_needs
            for i in self._order:
                if not need[i]:
                    continue
                law = laws[i]
                u = self._post_inputs(i, post, ext, context) if law.feedthrough else {}
                if defaults:
                    try:
                        with np.errstate(all="ignore"):
                            y = law.output(xs[i], u, t)
                    except (ValueError, ArithmeticError, RuntimeError):
                        y = [np.zeros(p.size) for p in law.outputs]
                else:
                    y = law.output(xs[i], u, t)
                post[i] = tuple(self._signal(v) for v in y)
            return post

        def _post_inputs(self, i, post, ext, context):
            """Law i's inputs for ``_post``: the values after the tick where a latched
            output reads them, else zeros (they fill arguments whose outputs are
            discarded)."""
            u = {}
            for name, j, k in self._routes[i]:
                if j >= 0 and post[j] is not None:
                    u[name] = post[j][k]
                elif j < 0 and ext is not None and ext[k] is not None:
                    u[name] = ext[k]
                else:
                    u[name] = np.zeros(self.laws[i].input_port(name).size)
            return u

        def _run(self, context, discrete_state, initializing: bool):
            """A tick: the laws' outputs before it (``_pre``), every law's update from them,
            then the latched outputs from the new states (``_post``)."""
            t = context.get_time()
            laws = self.laws
            xs = [context.get_discrete_state(g).CopyToVector() if g >= 0 else np.zeros(0)
                  for g in self._group]
            ext = [None] * len(self._ext_ports)
            pre = self._pre(context, xs, ext, t)
            new = list(xs)
            for i, law in enumerate(laws):
                g = self._group[i]
                if g < 0 or (initializing and not law.initializes):
                    continue
                u = self._gather(i, pre, ext, context)
                x = law.initialize(xs[i], u, t) if initializing else law.update(xs[i], u, t)
                discrete_state.set_value(g, x)
                new[i] = np.asarray(x) if self._is_float else x
            if self._latch_group:
                if self._is_float:
                    new = [np.asarray(x, float) for x in new]
                post = self._post(new, ext, t, context)
                for (i, o), g in self._latch_items:
                    discrete_state.set_value(g, post[i][o])
                if self._is_float:
                    self._memo = (self._key(new), post)

        def _tick(self, context, discrete_state):
            self._run(context, discrete_state, False)

        def _initialize(self, context, discrete_state):
            self._run(context, discrete_state, True)

    return Impl


Board = Board_[None]


def LawSystem(law):
    """One law as one LeafSystem: an input port per law input and an output port per law
    output, under the law's own port names (a board of that one law, computing every
    output when it is read: Drake's plain semantics, no latched state)."""
    return Board(law.name, [(law, {p.name: p.name for p in law.inputs})], False, False)
