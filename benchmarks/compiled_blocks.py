"""What one block costs per tick: each Python LeafSystem against its compiled (C++) twin.

For every block that ``cubli_drake.compiled`` twins (from the cube1d jump scenario's
diagram: IMU error model, wheel encoder, parallel PID, jump supervisor, brake; and
cubli_eth's six-IMU error model, which the diagram keeps Python because of what this
measures), and for the Python AHRS for reference, a harness
diagram holds the block alone with constant sources on its inputs, and the simulator
runs 10 s of its 5 ms ticks (no plant: every simulator step is a tick).  Reported:
microseconds per tick (median of ``--repeats``) and the leaf systems the block adds.
A leaf system also costs every plant step of a full diagram, idle or not
(overhead_breakdown.py's ``framework``: ~0.3 us per C++ system per 1 ms step).

    python benchmarks/compiled_blocks.py [--json] [--quick] [--repeats N]
"""

from __future__ import annotations

import argparse
import time
from typing import Callable, Dict, List, Optional

import numpy as np

import _common as C

DURATION = 10.0  # s of ticks per run


def _blocks(scenario: str) -> Dict[str, object]:
    """Fresh Python blocks of ``scenario`` (a LeafSystem joins one diagram only)."""
    from cubli_drake.diagram import build_scenario_diagram
    from cubli_drake.scenario import load_scenario

    sd = build_scenario_diagram(load_scenario(str(C.DIAGRAMS / f"{scenario}.yaml")), cpp_blocks=True)
    out = {type(b.twin_of).__name__: b.twin_of for b in sd.compiled_blocks}
    return out


def _six_imu_model():
    """cubli_eth's error model of six IMUs (add_imus keeps it Python; its twin is
    measured here to show why)."""
    from cubli_drake.robots import load_robot
    from cubli_drake.sensors import ImuConfig, ImuErrorModel

    return ImuErrorModel([ImuConfig(rate=m.rate) for m in load_robot("cubli_eth").imus])


def _python_ahrs():
    from pydrake.math import RigidTransform

    from cubli_drake.estimation import Ahrs

    return Ahrs(RigidTransform())


def _input_value(name: str, size: int) -> np.ndarray:
    if name == "quaternion":
        return np.array([0.92388, 0.382683, 0.0, 0.0])  # cube1d near upright
    if name.startswith("accel"):
        return np.tile([0.0, 6.9, 6.9], size // 3)
    if name in ("enable", "command"):
        return np.ones(size)  # the PID on, the brake commanded: their working branch
    return np.full(size, 0.1)


def _time_block(make: Callable, compiled: bool, duration: float) -> Dict[str, object]:
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from cubli_drake.compiled import control, events, sensors

    system = make()
    b = DiagramBuilder()
    if compiled:
        twin = {"ImuErrorModel": sensors.add_compiled_imu_errors,
                "WheelEncoder": sensors.add_compiled_encoder,
                "ParallelPid": control.add_compiled_pid,
                "JumpSupervisor": events.add_compiled_supervisor,
                "BrakeActuator": events.add_compiled_brake}[type(system).__name__]
        block = twin(b, system)
        ports = block._inputs
    else:
        block = b.AddSystem(system)
        ports = {block.get_input_port(i).get_name(): block.get_input_port(i)
                 for i in range(block.num_input_ports())}
    n_block = len(b.GetSystems())
    for name, port in ports.items():
        src = b.AddSystem(ConstantVectorSource(_input_value(name, port.size())))
        b.Connect(src.get_output_port(), port)
    diagram = b.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    period = getattr(system, "period", 0.005)
    t0 = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - t0
    return {"us_per_tick": wall / (duration / period) * 1e6, "systems": n_block}


def run(quick: bool = False, repeats: Optional[int] = None) -> Dict[str, object]:
    repeats = repeats or (2 if quick else 5)
    duration = 2.0 if quick else DURATION
    t0 = time.perf_counter()
    cases: Dict[str, Callable] = {}
    for kind in ("ImuErrorModel", "WheelEncoder", "ParallelPid", "JumpSupervisor", "BrakeActuator"):
        cases[f"cube1d {kind}"] = (lambda kind=kind: _blocks("cube1d_jump_balance")[kind])
    cases["cubli_eth ImuErrorModel (6 IMUs)"] = _six_imu_model
    out: Dict[str, object] = {"machine": C.machine_info(), "quick": quick, "repeats": repeats,
                              "duration_s": duration, "blocks": {}}
    for name, make in cases.items():
        runs: Dict[str, List[dict]] = {"python": [], "compiled": []}
        for _ in range(repeats):  # interleaved: host noise hits both alike
            for variant in runs:
                runs[variant].append(_time_block(make, variant == "compiled", duration))
        out["blocks"][name] = {
            v: {"us_per_tick": C.spread([r["us_per_tick"] for r in rs]), "systems": rs[-1]["systems"]}
            for v, rs in runs.items()}
        C.log(f"[compiled_blocks] {name}")
    ahrs = [_time_block(_python_ahrs, False, duration) for _ in range(repeats)]
    out["blocks"]["cube1d Ahrs (Python only)"] = {
        "python": {"us_per_tick": C.spread([r["us_per_tick"] for r in ahrs]), "systems": ahrs[-1]["systems"]}}
    out["benchmark_wall_s"] = time.perf_counter() - t0
    return out


def print_table(r: dict, file=None) -> None:
    m = r["machine"]
    print(f"One block per 5 ms tick, Python LeafSystem vs compiled twin (median of {r['repeats']}; "
          f"python {m['python']}, drake {m['drake']})", file=file)
    rows = []
    for name, v in r["blocks"].items():
        py, cp = v.get("python"), v.get("compiled")
        rows.append([name, C.fmt(py["us_per_tick"]["median"]), str(py["systems"]),
                     C.fmt(cp["us_per_tick"]["median"]) if cp else "-", str(cp["systems"]) if cp else "-",
                     f"{py['us_per_tick']['median'] / cp['us_per_tick']['median']:.1f}x" if cp else ""])
    C.table(["block", "Python us/tick", "systems", "compiled us/tick", "systems", "speed-up"], rows, file=file)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    C.emit(run(a.quick, a.repeats), a.json, print_table, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
