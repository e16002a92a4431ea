"""What every law is: a pure, scalar-generic discrete block.

A law is the logic of one firmware or sensor block (an IMU's error model, an estimator,
a controller, the jump supervisor, ...) with no Drake context inside.  Every ``period``
seconds (from ``offset``) it maps

    (state x, inputs u, time t)  ->  next state x'        (``update``)

and at any time its outputs are

    y = output(x, u, t)                                   (``output``)

which read the inputs only for the outputs named in ``feedthrough`` (all others are
functions of the state, and of the time for those in ``time_outputs``); a feedthrough
output reads every input unless ``feedthrough_inputs`` names the ones it reads.  ``u`` is a
dict from input name to a 1-D array; ``output`` returns a tuple in the order of
``outputs``.  A law with ``initializes`` also runs ``initialize`` once at Drake's
Initialize (a sensor's first sample at t = 0).

The semantics are Drake's for discrete systems: at a tick every law's outputs are
evaluated from the state before the tick, then every law updates.  So a value passes
from one law to the next with one tick of delay, except through a feedthrough output.
``cubli_drake.systems`` realizes a law as one LeafSystem (``LawSystem``) or runs several
on one LeafSystem per rate (``Board``); both give the same trajectories bit for bit.

Laws are written with plain operators, numpy and ``cubli_drake.model.scalar``, so the
same code runs on floats and on AutoDiffXd (``Linearize``, ``cubli_drake.analysis``).
"""

from dataclasses import dataclass
from typing import Dict, FrozenSet, List, Mapping, Sequence, Tuple

import numpy as np


@dataclass(frozen=True)
class Port:
    """A named vector signal of a law."""

    name: str
    size: int


class LawError(ValueError):
    """A law's parameter is invalid; the message names the law, the parameter and value."""


class Law:
    """Base class of the laws; see the module docstring.

    Subclasses set, in ``__init__``: ``name`` (unique in a wiring), ``period`` [s],
    ``inputs`` and ``outputs`` (tuples of ``Port``), and override ``initial_state``,
    ``update`` and ``output`` (and ``initialize`` with ``initializes = True``).
    """

    name: str = "law"
    period: float = 0.005
    offset: float = 0.0
    inputs: Tuple[Port, ...] = ()
    outputs: Tuple[Port, ...] = ()
    feedthrough: FrozenSet[str] = frozenset()  # outputs that read the inputs
    # For a feedthrough output, the inputs it reads (absent: all of them).
    feedthrough_inputs: Mapping[str, FrozenSet[str]] = {}
    time_outputs: FrozenSet[str] = frozenset()  # outputs that read the time
    initializes: bool = False

    # ------------------------------------------------------------------ the law
    def initial_state(self) -> np.ndarray:
        raise NotImplementedError

    def update(self, x: np.ndarray, u: Dict[str, np.ndarray], t) -> np.ndarray:
        raise NotImplementedError

    def output(self, x: np.ndarray, u: Dict[str, np.ndarray], t) -> Tuple[np.ndarray, ...]:
        raise NotImplementedError

    def initialize(self, x: np.ndarray, u: Dict[str, np.ndarray], t) -> np.ndarray:
        """The state after Drake's Initialize (default: unchanged)."""
        return x

    def reads(self, output: str) -> FrozenSet[str]:
        """The inputs the output ``output`` reads (none unless it is a feedthrough output)."""
        if output not in self.feedthrough:
            return frozenset()
        return frozenset(self.feedthrough_inputs.get(output, (p.name for p in self.inputs)))

    def step(self, x, u, t):
        """(next state, outputs) of one tick: the form the papers write a block in."""
        return self.update(x, u, t), self.output(x, u, t)

    # ---------------------------------------------------------------- metadata
    def state_names(self) -> List[str]:
        """One name per state entry (for logs and the analysis)."""
        return [f"{self.name}.x{i}" for i in range(len(self.initial_state()))]

    def internal_states(self) -> List[int]:
        """The state entries that are dynamic internal states of the block (integrators,
        filter states, previous samples): what a linearization keeps.  Latched values
        (first-sample flags, latched references, the fall flag) and held outputs are not
        among them.  Default: all."""
        return list(range(len(self.initial_state())))

    def input_port(self, name: str) -> Port:
        for p in self.inputs:
            if p.name == name:
                return p
        raise KeyError(f"law {self.name!r} has no input {name!r}; it has "
                       f"{[p.name for p in self.inputs]}")

    def output_index(self, name: str) -> int:
        for i, p in enumerate(self.outputs):
            if p.name == name:
                return i
        raise KeyError(f"law {self.name!r} has no output {name!r}; it has "
                       f"{[p.name for p in self.outputs]}")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, period={self.period})"


def check_positive(where: str, name: str, value, allow_zero: bool = False,
                   allow_inf: bool = False) -> float:
    """A positive (or non-negative) number, else LawError naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LawError(f"{where}: {name}: {value!r} is not a number") from None
    ok = v >= 0 if allow_zero else v > 0
    finite = np.isfinite(v) or (allow_inf and v == float("inf"))
    if not (ok and finite):
        raise LawError(f"{where}: {name}: {value!r} must be {'>= 0' if allow_zero else 'positive'}"
                       f"{'' if allow_inf else ' and finite'}")
    return v


def ports(*items: Sequence) -> Tuple[Port, ...]:
    """``ports(("q", 4), ("w", 3))`` -> (Port("q", 4), Port("w", 3))."""
    return tuple(Port(name, int(size)) for name, size in items)
