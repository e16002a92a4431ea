"""Simulation speed of each shipped scenario: the bare plant against the full diagram.

For every diagrams/*.yaml (and the benchmark-only variants in ``_common.SYNTHESIZED``):

- ``full``: ``cubli_drake.scenario.run.run(scenario)``, the run a user gets (the one
  builder, ``form="board"``: the firmware laws on one Board LeafSystem per rate); its
  ``wall_time_s`` covers only the simulator's advance (diagram build, initialization and
  scoring are reported apart, as ``build_and_score_s``).  ``full_laws``: the same with
  ``form="laws"`` (one LeafSystem per law; the same trajectory bit for bit).
- ``bare``: the plant alone, built as the station builds it
  (``cubli_drake.model.plant.add_cube_plant(builder, spec, scenario.plant)``: same
  robot, pivot, time step and contact), actuation input fixed to zero, the scenario's
  initial state (``cubli_drake.scenario.builder.initial_plant_state``) and its
  SimulatorConfig; the same duration, advanced in the same 1 s chunks as ``run``.  With
  the motors off the robot falls: a hinge robot then rests on the joint limit (the
  floor), which makes SAP's step dearer than while it balances, so ``overhead_ratio``
  (full / bare) can come out below 1 there.
- ``bare_on_trajectory``: the same bare plant re-started every log period (5 ms) from the
  full run's logged state with its logged wheel torques held (the station's
  ``wheel_torque``, mapped to the actuation by ``station.drive.actuation_map``): the
  plant's own cost on the trajectory the full diagram actually took (balancing, not
  lying).  Its ratio, ``overhead_ratio_trajectory``, is the fair measure of what the rest
  of the diagram costs, and the one the target judges; it includes a small re-start cost
  (a state write and a FixValue per 5 ms).

Each figure is the median of ``--repeats`` runs with min, max and spread.
``cpu_fraction_min`` (process CPU time / wall time of the full runs, the lowest of the
repeats) flags a run disturbed by the host: well below 1, the process waited for a CPU.
``us_per_step`` is wall time / (duration / plant time step); ``realtime_factor`` is
simulated seconds per wall second.

    python benchmarks/scenario_speed.py [--json] [--quick] [--repeats N] [--only WORD ...]
"""

from __future__ import annotations

import argparse
import copy
import math
import time
from typing import Dict, List, Optional

import _common as C

QUICK_DURATION = 2.0  # s of simulated time per scenario with --quick


def _chunks(duration: float):
    """The times ``cubli_drake.scenario.run.advance`` advances to (1 s chunks)."""
    n = max(1, int(math.ceil(duration / 1.0)))
    return [min(duration, k * duration / n) for k in range(1, n + 1)]


def bare_plant(s):
    """The scenario's plant alone, as the station adds it: (diagram, cube, simulator,
    context), the actuation input fixed to zero, the scenario's initial state set."""
    import numpy as np
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder

    from cubli_drake.model.plant import add_cube_plant
    from cubli_drake.scenario.builder import initial_plant_state, resolve_robot

    b = DiagramBuilder()
    cube = add_cube_plant(b, resolve_robot(s), copy.deepcopy(s.plant))
    b.ExportInput(cube.plant.get_actuation_input_port(), "actuation")
    diagram = b.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(s.simulator_config, simulator)
    context = simulator.get_mutable_context()
    diagram.get_input_port(0).FixValue(context, np.zeros(cube.plant.num_actuators()))
    cube.plant.SetPositionsAndVelocities(cube.plant.GetMyMutableContextFromRoot(context),
                                         initial_plant_state(cube, s))
    return diagram, cube, simulator, context


def run_bare(s) -> Dict[str, object]:
    _, _, simulator, _ = bare_plant(s)
    simulator.Initialize()
    t0 = time.perf_counter()
    for t in _chunks(s.duration):  # as run() advances
        simulator.AdvanceTo(t)
    return {"wall_s": time.perf_counter() - t0}


def run_bare_on_trajectory(s, full_result) -> Optional[Dict[str, object]]:
    """The bare plant along the full run's logged states and torques (module docstring)."""
    import numpy as np

    from cubli_drake.station.drive import actuation_map

    states = np.asarray(full_result.states)
    times = np.asarray(full_result.times)
    if states.size == 0 or len(times) < 2 or s.plant.time_step <= 0:
        return None
    diagram, cube, simulator, context = bare_plant(s)
    plant = cube.plant
    pc = plant.GetMyMutableContextFromRoot(context)
    nu = plant.num_actuators()
    tau = np.asarray(full_result.torque)
    P = actuation_map(cube) if tau.size and tau.shape[1] == len(times) else None
    port = diagram.get_input_port(0)
    zero = np.zeros(nu)
    t_start = float(times[0])
    context.SetTime(t_start)
    simulator.Initialize()
    t0 = time.perf_counter()
    for k in range(len(times) - 1):
        if times[k + 1] <= times[k]:
            continue
        plant.SetPositionsAndVelocities(pc, states[:, k])
        port.FixValue(context, P @ tau[:, k] if P is not None else zero)
        simulator.AdvanceTo(float(times[k + 1]))
    wall = time.perf_counter() - t0
    simulated = float(times[-1] - t_start)
    return {"wall_s": wall, "simulated_s": simulated,
            "steps": simulated / s.plant.time_step, "torques": P is not None}


def measure(s, repeats: int, quick: bool) -> Dict[str, object]:
    s = copy.deepcopy(s)
    if quick:
        s.duration = min(s.duration, QUICK_DURATION)
    steps = C.plant_steps(s)
    full, laws, bare, traj, build, cpu = [], [], [], [], [], []
    last = None
    for _ in range(repeats):  # interleaved, so that host drift hits all alike
        f = C.timed_run(s, "board")
        full.append(f["wall_s"])
        build.append(f["build_and_score_s"])
        cpu.append(f["cpu_fraction"])
        last = f
        laws.append(C.timed_run(s, "laws")["wall_s"])
        bare.append(run_bare(s)["wall_s"])
    traj_info = None
    for _ in range(repeats):
        t = run_bare_on_trajectory(s, last["result"])
        if t is None:
            break
        traj.append(t["wall_s"] / t["steps"] * 1e6)
        traj_info = t

    def per_step(walls):
        return [w / steps * 1e6 for w in walls] if steps else []

    full_us, bare_us, laws_us = C.spread(per_step(full)), C.spread(per_step(bare)), C.spread(per_step(laws))
    traj_us = C.spread(traj)
    full_wall, bare_wall, laws_wall = C.spread(full), C.spread(bare), C.spread(laws)
    ms = s.duration * 1e3
    try:
        summary = last["result"].summary()
    except Exception as e:  # scoring is not what is measured here
        summary = {"summary_error": repr(e)}
    mb = s.plant.multibody
    return {
        "robot": s.robot,
        "pivot": s.plant.pivot,
        "time_step_s": s.plant.time_step,
        "contact": {"model": mb.contact_model, "approximation": mb.discrete_contact_approximation},
        "estimator": s.estimator_kind,
        "controller": s.controller_kind,
        "duration_s": s.duration,
        "plant_steps": steps,
        "repeats": repeats,
        "full_wall_s": full_wall,
        "full_laws_wall_s": laws_wall,
        "bare_wall_s": bare_wall,
        "full_us_per_sim_ms": full_wall["median"] / ms * 1e6,
        "full_laws_us_per_sim_ms": laws_wall["median"] / ms * 1e6,
        "bare_us_per_sim_ms": bare_wall["median"] / ms * 1e6,
        "full_us_per_step": full_us,
        # The same diagram with one LeafSystem per law (form="laws"): what the boards buy.
        "full_laws_us_per_step": laws_us,
        "bare_us_per_step": bare_us,
        "bare_on_trajectory_us_per_step": traj_us,
        "overhead_ratio": C.ratio(full_wall["median"], bare_wall["median"]),
        "overhead_ratio_trajectory": C.ratio(full_us["median"], traj_us["median"]),
        "overhead_ratio_trajectory_laws": C.ratio(laws_us["median"], traj_us["median"]),
        "realtime_factor": C.ratio(s.duration, full_wall["median"]),
        "realtime_factor_laws": C.ratio(s.duration, laws_wall["median"]),
        "bare_realtime_factor": C.ratio(s.duration, bare_wall["median"]),
        "build_and_score_s": C.spread(build)["median"],
        "cpu_fraction_min": min(c for c in cpu if c is not None) if any(c is not None for c in cpu) else None,
        "trajectory_with_torques": traj_info["torques"] if traj_info else None,
        "balanced": summary.get("balanced"),
        "fallen": summary.get("fallen"),
        "source": s.source,
    }


def run(repeats: int = 3, quick: bool = False, only: Optional[List[str]] = None,
        synthesized: bool = True) -> Dict[str, object]:
    jobs = [(p.stem, lambda p=p: C.load(str(p))) for p in C.scenario_paths(only)]
    if synthesized:
        for name in C.SYNTHESIZED:
            if not only or any(w in name for w in only):
                jobs.append((name, lambda n=name: C.synthesized_scenario(n)))
    out: Dict[str, object] = {}
    t_all = time.perf_counter()
    for name, make in jobs:
        t0 = time.perf_counter()
        try:
            s = make()
            out[name] = measure(s, repeats, quick)
            if name in C.SYNTHESIZED:
                out[name]["synthesized"] = C.SYNTHESIZED[name][2]
            r = out[name]
            C.log(f"[scenario_speed] {name}: board {C.fmt(r['full_us_per_step']['median'])} us/step, "
                  f"laws {C.fmt(r['full_laws_us_per_step']['median'])}, "
                  f"bare {C.fmt(r['bare_us_per_step']['median'])}, "
                  f"bare-traj {C.fmt(r['bare_on_trajectory_us_per_step']['median'])}, "
                  f"x{C.fmt(r['realtime_factor'])} realtime ({time.perf_counter() - t0:.1f} s)")
        except Exception as e:  # a scenario being edited must not stop the others
            out[name] = {"error": f"{type(e).__name__}: {e}"}
            C.log(f"[scenario_speed] {name}: ERROR {e}")
    return {"machine": C.machine_info(), "quick": quick, "repeats": repeats,
            "benchmark_wall_s": time.perf_counter() - t_all, "scenarios": out}


def print_table(result: dict, file=None) -> None:
    rows = []
    for name, r in result["scenarios"].items():
        if "error" in r:
            rows.append([name, "ERROR"] + [""] * 13 + [r["error"][:70]])
            continue
        cont = r["time_step_s"] <= 0
        rows.append([
            name + (" *" if r.get("synthesized") else "") + (" c" if cont else ""),
            f"{r['robot']}/{r['pivot']}",
            C.fmt(r["duration_s"], 0),
            C.fmt(r["bare_us_per_sim_ms"] if cont else r["bare_us_per_step"]["median"]),
            C.fmt(r["bare_on_trajectory_us_per_step"]["median"]),
            C.fmt(r["full_us_per_sim_ms"] if cont else r["full_us_per_step"]["median"]),
            C.fmt(r["full_laws_us_per_sim_ms"] if cont else r["full_laws_us_per_step"]["median"]),
            C.fmt(r["full_wall_s"]["spread_pct"], 0),
            C.fmt(r["overhead_ratio"], 2),
            C.fmt(r["overhead_ratio_trajectory"], 2),
            C.fmt(r["overhead_ratio_trajectory_laws"], 2),
            C.fmt(r["realtime_factor"]),
            C.fmt(r["build_and_score_s"], 2),
            C.fmt(r.get("cpu_fraction_min"), 2),
            C.fmt(r["balanced"]),
            "",
        ])
    m = result["machine"]
    print(f"Scenario speed ({'quick, ' if result['quick'] else ''}median of {result['repeats']}; "
          f"python {m['python']}, drake {m['drake']}, {m['cpu_model']}, {m['usable_cores']} cores; "
          f"load average {m['load_average']})", file=file)
    C.table(["scenario", "robot/pivot", "T s", "bare us/step", "bare-traj us/step",
             "board us/step", "laws us/step", "spread %", "overhead", "overhead(traj)",
             "laws overhead(traj)", "realtime x", "build s", "cpu/wall", "balanced", ""],
            rows, file=file)
    if any(r.get("synthesized") for r in result["scenarios"].values()):
        print("* benchmark-only variant of a shipped scenario (see _common.SYNTHESIZED)", file=file)
    if any(r.get("time_step_s", 1) <= 0 for r in result["scenarios"].values() if "error" not in r):
        print("c continuous plant: us per simulated millisecond instead of per plant step; its "
              "overhead ratio compares variable-step integrations (the bare plant takes long "
              "steps), so it measures nothing and the targets leave it out", file=file)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--quick", action="store_true",
                    help=f"cap each scenario at {QUICK_DURATION:g} s of simulated time")
    ap.add_argument("--repeats", type=int, default=None, help="runs per figure (default 3)")
    ap.add_argument("--only", nargs="*", default=None, help="scenario names containing these words")
    ap.add_argument("--no-synthesized", action="store_true", help="shipped scenarios only")
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args(argv)
    repeats = a.repeats or 3
    result = run(repeats, a.quick, a.only, not a.no_synthesized)
    C.emit(result, a.json, print_table, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
