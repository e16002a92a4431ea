"""Simulation speed of each shipped scenario: the bare plant against the full diagram.

For every diagrams/*.yaml (and the benchmark-only variants in ``_common.SYNTHESIZED``):

- ``full``: ``cubli_drake.simulate.simulate(scenario)``, the run a user gets; its
  ``wall_time_s`` covers only the simulator's ``AdvanceTo`` (diagram build, context set-up
  and scoring are reported apart, as ``build_and_score_s``).  ``full_python_blocks``:
  the same with ``cpp_blocks=False`` (every block a Python LeafSystem).
- ``bare``: ``build_cube_diagram(robot, scenario.plant)`` (same robot, pivot, time step
  and contact), actuation input fixed to zero, the scenario's initial state through
  ``set_initial_state``; the same duration.  With the motors off the robot falls: a hinge
  robot then rests on the joint limit (the floor), which makes SAP's step dearer than
  while it balances, so ``overhead_ratio`` (full / bare) can come out below 1 there.
- ``bare_on_trajectory``: the bare plant re-started every log period (5 ms) from the full
  run's logged state with its logged wheel torques held: the plant's own cost on the
  trajectory the full diagram actually took (balancing, not lying).  Its ratio,
  ``overhead_ratio_trajectory``, is the fairer measure of what the rest of the diagram
  costs; it includes a small re-start cost (a state write and a FixValue per 5 ms).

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
import types
from typing import Dict, List, Optional

import _common as C

QUICK_DURATION = 2.0  # s of simulated time per scenario with --quick


def _plant_steps(s) -> Optional[float]:
    h = s.plant.time_step
    return s.duration / h if h > 0 else None


def _chunks(duration: float):
    n = max(1, int(math.ceil(duration / 1.0)))
    return [min(duration, k * duration / n) for k in range(1, n + 1)]


def run_full(s, cpp_blocks: bool = True) -> Dict[str, object]:
    from cubli_drake.simulate import simulate

    t0, c0 = time.perf_counter(), time.process_time()
    result = simulate(copy.deepcopy(s), cpp_blocks=cpp_blocks)
    total = time.perf_counter() - t0
    cpu = time.process_time() - c0
    summary = {}
    try:
        summary = result.summary()
    except Exception as e:  # scoring is not what is measured here
        summary = {"summary_error": repr(e)}
    return {"wall_s": result.wall_time_s, "build_and_score_s": total - result.wall_time_s,
            "cpu_fraction": cpu / total if total > 0 else None,
            "result": result, "summary": summary}


def _bare_diagram(s):
    import numpy as np
    from pydrake.systems.analysis import Simulator

    from cubli_drake.plant import build_cube_diagram

    diagram, cube = build_cube_diagram(s.robot, copy.deepcopy(s.plant))
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.get_input_port(0).FixValue(context, np.zeros(cube.plant.num_actuators()))
    return diagram, cube, simulator, context


def run_bare(s) -> Dict[str, object]:
    diagram, cube, simulator, context = _bare_diagram(s)
    how = "set_initial_state"
    try:
        from cubli_drake.simulate import set_initial_state

        set_initial_state(types.SimpleNamespace(scenario=s, cube=cube, diagram=diagram), context)
    except Exception:  # its signature may change; the equilibrium is the fallback
        from cubli_drake.plant import set_equilibrium

        set_equilibrium(cube, cube.plant.GetMyMutableContextFromRoot(context),
                        s.initial.equilibrium)
        how = "set_equilibrium"
    t0 = time.perf_counter()
    for t in _chunks(s.duration):  # as simulate() advances
        simulator.AdvanceTo(t)
    return {"wall_s": time.perf_counter() - t0, "initial_state": how}


def run_bare_on_trajectory(s, full_result) -> Optional[Dict[str, object]]:
    """The bare plant along the full run's logged states and torques (module docstring)."""
    import numpy as np

    states = np.asarray(full_result.states)
    times = np.asarray(full_result.times)
    if states.size == 0 or len(times) < 2 or s.plant.time_step <= 0:
        return None
    diagram, cube, simulator, context = _bare_diagram(s)
    plant = cube.plant
    pc = plant.GetMyMutableContextFromRoot(context)
    nu = plant.num_actuators()
    tau = np.asarray(full_result.logs.get("torque", np.zeros((0, 0))))
    P = None
    if tau.size and tau.shape[1] == len(times):
        try:
            from cubli_drake.control.motor import actuation_map

            P = actuation_map(cube)
        except Exception:
            P = np.eye(nu) if tau.shape[0] == nu else None
    port = diagram.get_input_port(0)
    zero = np.zeros(nu)
    t_start = float(times[0])
    if t_start > 0:
        simulator.get_mutable_context().SetTime(t_start)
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
    steps = _plant_steps(s)
    full, bare, traj, build, cpu, python = [], [], [], [], [], []
    last = None
    init_how = None
    for _ in range(repeats):
        f = run_full(s)
        full.append(f["wall_s"])
        python.append(run_full(s, cpp_blocks=False)["wall_s"])
        build.append(f["build_and_score_s"])
        cpu.append(f["cpu_fraction"])
        last = f
        b = run_bare(s)
        bare.append(b["wall_s"])
        init_how = b["initial_state"]
    traj_info = None
    for _ in range(repeats):
        t = run_bare_on_trajectory(s, last["result"])
        if t is None:
            break
        traj.append(t["wall_s"] / t["steps"] * 1e6)
        traj_info = t

    def per_step(walls):
        return [w / steps * 1e6 for w in walls] if steps else []

    full_us, bare_us = C.spread(per_step(full)), C.spread(per_step(bare))
    traj_us = C.spread(traj)
    full_wall, bare_wall = C.spread(full), C.spread(bare)
    ms = s.duration * 1e3
    summary = last["summary"]
    return {
        "robot": s.robot,
        "pivot": s.plant.pivot,
        "time_step_s": s.plant.time_step,
        "contact": {"model": s.plant.contact_model,
                    "approximation": s.plant.discrete_contact_approximation},
        "estimator": s.estimator,
        "controller": s.controller.type,
        "duration_s": s.duration,
        "plant_steps": steps,
        "repeats": repeats,
        "full_wall_s": full_wall,
        "bare_wall_s": bare_wall,
        "full_us_per_sim_ms": full_wall["median"] / ms * 1e6,
        "bare_us_per_sim_ms": bare_wall["median"] / ms * 1e6,
        "full_us_per_step": full_us,
        # The same diagram with every block in Python (cpp_blocks=False): what the
        # compiled twins and the C++ LQR path buy.
        "full_python_blocks_us_per_step": C.spread(per_step(python)),
        "bare_us_per_step": bare_us,
        "bare_on_trajectory_us_per_step": traj_us,
        "overhead_ratio": C.ratio(full_wall["median"], bare_wall["median"]),
        "overhead_ratio_trajectory": C.ratio(full_us["median"], traj_us["median"]),
        "realtime_factor": C.ratio(s.duration, full_wall["median"]),
        "bare_realtime_factor": C.ratio(s.duration, bare_wall["median"]),
        "build_and_score_s": C.spread(build)["median"],
        "bare_initial_state": init_how,
        "cpu_fraction_min": min(c for c in cpu if c is not None) if any(c is not None for c in cpu) else None,
        "trajectory_with_torques": traj_info["torques"] if traj_info else None,
        "balanced": summary.get("balanced"),
        "fallen": summary.get("fallen"),
        "source": s.source,
    }


def run(repeats: int = 3, quick: bool = False, only: Optional[List[str]] = None,
        synthesized: bool = True) -> Dict[str, object]:
    jobs = []
    for p in C.scenario_paths(only):
        jobs.append((p.stem, lambda p=p: C.load(str(p))))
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
            C.log(f"[scenario_speed] {name}: full {C.fmt(r['full_us_per_step']['median'])} us/step, "
                  f"bare {C.fmt(r['bare_us_per_step']['median'])}, "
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
            rows.append([name, "ERROR"] + [""] * 12 + [r["error"][:70]])
            continue
        cont = r["time_step_s"] <= 0
        rows.append([
            name + (" *" if r.get("synthesized") else "") + (" c" if cont else ""),
            f"{r['robot']}/{r['pivot']}",
            C.fmt(r["duration_s"], 0),
            C.fmt(r["bare_us_per_sim_ms"] if cont else r["bare_us_per_step"]["median"]),
            C.fmt(r["bare_on_trajectory_us_per_step"]["median"]),
            C.fmt(r["full_us_per_sim_ms"] if cont else r["full_us_per_step"]["median"]),
            C.fmt(r["full_python_blocks_us_per_step"]["median"]) if not cont else "",
            C.fmt(r["full_wall_s"]["spread_pct"], 0),
            C.fmt(r["overhead_ratio"], 2),
            C.fmt(r["overhead_ratio_trajectory"], 2),
            C.fmt(r["realtime_factor"]),
            C.fmt(r["build_and_score_s"], 2),
            C.fmt(r.get("cpu_fraction_min"), 2),
            C.fmt(r["balanced"]),
            "",
        ])
    m = result["machine"]
    print(f"Scenario speed ({'quick, ' if result['quick'] else ''}median of {result['repeats']}; "
          f"python {m['python']}, drake {m['drake']}, {m['cpu_model']}, {m['usable_cores']} cores)",
          file=file)
    C.table(["scenario", "robot/pivot", "T s", "bare us/step", "bare-traj us/step",
             "full us/step", "all-Python us/step", "spread %", "overhead", "overhead(traj)", "realtime x",
             "build s", "cpu/wall", "balanced", ""], rows, file=file)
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
    ap.add_argument("--repeats", type=int, default=None, help="runs per figure (default 3, quick 3)")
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
