"""One wiring description of laws, two ways to build it into a Drake diagram.

A ``Wiring`` lists laws in firmware order, each input named by its source: another law's
output (``"ahrs.quaternion"``) or an external signal (any other name, given as an output
port in ``sources`` when the wiring is built)::

    wiring = Wiring()
    wiring.add(Ahrs(X_BS), accel="accel_lowpass.y", gyro="gyro_butterworth.y")
    wiring.add(ParallelPid(1, R_BM), quaternion="ahrs.quaternion", ...)
    ports = build_wiring(builder, wiring, sources={"imu.accel_0": port, ...}, form="board")
    ports["controller_pid.torque"]            # an OutputPort of the diagram

``form="board"`` (the default): one ``Board`` LeafSystem per rate runs all the laws at
that rate.  ``form="laws"``: one ``LawSystem`` per law, each with its named ports (the
wiring picture, or a custom diagram).  The two give the same trajectories bit for bit.
"""

from dataclasses import dataclass, field
from typing import Dict, List, Tuple

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import PassThrough

from ..laws.base import Law
from .board import Board
from .law_system import LawSystem

FORMS = ("board", "laws")


class WiringError(ValueError):
    """A wiring is inconsistent; the message names the law, the input and the source."""


@dataclass
class Block:
    law: Law
    inputs: Dict[str, str] = field(default_factory=dict)  # input name -> source


class Wiring:
    """Laws in firmware order, with the source of each input."""

    def __init__(self):
        self.blocks: List[Block] = []

    def add(self, law: Law, **inputs: str) -> Law:
        if any(b.law.name == law.name for b in self.blocks):
            raise WiringError(f"wiring: two laws named {law.name!r}")
        declared = {p.name for p in law.inputs}
        for name in inputs:
            if name not in declared:
                raise WiringError(f"wiring: law {law.name!r} has no input {name!r}; it has {sorted(declared)}")
        missing = declared - set(inputs)
        if missing:
            raise WiringError(f"wiring: law {law.name!r}: inputs {sorted(missing)} have no source")
        self.blocks.append(Block(law, dict(inputs)))
        return law

    def __contains__(self, name: str) -> bool:
        return any(b.law.name == name for b in self.blocks)

    def law(self, name: str) -> Law:
        for b in self.blocks:
            if b.law.name == name:
                return b.law
        raise KeyError(f"wiring: no law named {name!r}")

    @property
    def laws(self) -> List[Law]:
        return [b.law for b in self.blocks]

    def internal(self, source: str) -> Tuple[int, int]:
        """(block index, output index) of ``"law.output"``, or None for an external."""
        if "." in source:
            name, out = source.rsplit(".", 1)
            for i, b in enumerate(self.blocks):
                if b.law.name == name:
                    try:
                        return i, b.law.output_index(out)
                    except KeyError as e:
                        raise WiringError(f"wiring: {e.args[0]}") from None
        return None

    def rates(self) -> List[Tuple[float, float]]:
        return list(dict.fromkeys((b.law.period, b.law.offset) for b in self.blocks))


def build_wiring(builder: DiagramBuilder, wiring: Wiring, sources: Dict[str, object],
                 form: str = "board", prefix: str = "") -> Dict[str, object]:
    """Add ``wiring`` to ``builder``; returns every law output as ``{"law.output": port}``.

    ``sources``: the external signals, name -> OutputPort.  ``prefix``: the boards'
    names start with it (``"station_"`` for the station's own).
    """
    if form not in FORMS:
        raise WiringError(f"form: {form!r} is not one of {', '.join(FORMS)}")
    for b in wiring.blocks:
        for name, src in b.inputs.items():
            if wiring.internal(src) is None and src not in sources:
                raise WiringError(f"wiring: law {b.law.name!r} input {name!r}: source {src!r} "
                                  "is neither a law output nor an external signal")
            size = b.law.input_port(name).size
            i = wiring.internal(src)
            have = (wiring.blocks[i[0]].law.outputs[i[1]].size if i is not None
                    else sources[src].size())
            if have != size:
                raise WiringError(f"wiring: law {b.law.name!r} input {name!r} has size {size}, "
                                  f"its source {src!r} has {have}")
    out: Dict[str, object] = {}
    if form == "laws":
        systems = {}
        for b in wiring.blocks:
            systems[b.law.name] = builder.AddSystem(LawSystem(b.law))
            for p in b.law.outputs:
                out[f"{b.law.name}.{p.name}"] = systems[b.law.name].GetOutputPort(p.name)
        for b in wiring.blocks:
            sys = systems[b.law.name]
            for name, src in b.inputs.items():
                builder.Connect(out[src] if wiring.internal(src) is not None else sources[src],
                                sys.GetInputPort(name))
        return out
    groups = {}
    for b in wiring.blocks:
        groups.setdefault((b.law.period, b.law.offset), []).append(b)
    boards = []
    for (period, offset), blocks in groups.items():
        hz = 1.0 / period
        name = f"{prefix}board_{int(round(hz))}hz" if abs(hz - round(hz)) < 1e-9 else f"{prefix}board_{hz:g}hz"
        if offset:
            name += f"_offset_{offset:g}s"
        board = builder.AddSystem(Board(name, [(b.law, b.inputs) for b in blocks]))
        boards.append(board)
        for spec in board.exported:
            out[spec] = board.GetOutputPort(spec)
    for board in boards:
        for src in board.external_inputs:
            builder.Connect(out[src] if wiring.internal(src) is not None else sources[src],
                            board.GetInputPort(src))
    return out


def exported_input(builder: DiagramBuilder, name: str, size: int):
    """An input of the diagram being built, named ``name``, as a source: a PassThrough
    named ``name`` whose input is exported; returns its output port (a wiring source)."""
    through = builder.AddSystem(PassThrough(size))
    through.set_name(name)
    builder.ExportInput(through.get_input_port(), name)
    return through.get_output_port()
