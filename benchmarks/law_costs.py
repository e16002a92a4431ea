"""What each law costs per tick inside a scenario's run, and what a whole board's tick costs.

For each scenario (default: every shipped diagrams/*.yaml) and each form of the one
builder (``board``: the laws on one Board LeafSystem per rate, the station's sensor and
brake laws on its own board; ``laws``: one LeafSystem per law), the diagram is built by
``cubli_drake.scenario.builder.build`` and run by ``cubli_drake.scenario.run.run_diagram``
with every law's ``update``, ``output`` and ``initialize`` wrapped in
``time.perf_counter`` accumulators (instance attributes on the law objects the boards
hold), and every board's tick (its discrete update: all its laws' outputs, then all their
updates, plus the board's own state and input handling) timed the same way.  Reported per
law, in microseconds per tick of its board:

- ``update``: the law's update at the tick;
- ``output_tick``: its outputs evaluated inside the tick (the values the updates read);
- ``output_cached``: its outputs evaluated outside the tick, by the board's cache entries
  (another system reading an output port; a feedthrough output is recomputed whenever its
  inputs change, e.g. at every plant step if it reads the plant state);
- per board: ``tick_us`` (the whole discrete update), ``laws_in_tick_us`` (the sum of the
  law calls inside it) and ``adapter_us`` (the difference: the board's own work), and
  ``other_boards_laws_in_tick_us`` (law outputs of other boards that its tick evaluated
  through its inputs), ``adapter_us`` (the rest: the board's own work, with the Drake
  calls that fetch its inputs) and ``us_per_plant_step`` (its tick and its cached outputs
  spread over the plant steps, other boards' outputs it evaluated not counted twice).

The timers add ~0.1-0.2 us per call; ``run_us_per_step`` (an uninstrumented run of the
same scenario and form) and ``instrumented_us_per_step`` show by how much.  The board's
tick is timed by wrapping the board's ``_run`` method (the only hook a Board has: there is
no public one), so this script follows that name if ``cubli_drake.systems.board`` changes.

    python benchmarks/law_costs.py [--json] [--quick] [--scenario NAME ...] [--forms board laws]
"""

from __future__ import annotations

import argparse
import copy
import time
from typing import Dict, List, Optional

import _common as C

QUICK_DURATION = 2.0  # s of simulated time per scenario with --quick


class _Meter:
    """Accumulated seconds and calls of one law's functions, and of one board's ticks."""

    def __init__(self):
        self.s: Dict[str, float] = {}
        self.n: Dict[str, int] = {}

    def add(self, key: str, dt: float) -> None:
        self.s[key] = self.s.get(key, 0.0) + dt
        self.n[key] = self.n.get(key, 0) + 1


def _instrument(boards) -> Dict[str, object]:
    """Wrap every law's calls and every board's tick with timers; returns the meters.

    A law's output call counts as ``output_tick`` when its own board is ticking, else as
    ``output_cached``; when another board is ticking (which evaluated this board's output
    through its input port), its time is also that board's ``foreign`` time, so that a
    board's ``adapter`` time (tick - its own law calls - foreign law calls) is its own."""
    state = {"board": None}
    perf = time.perf_counter
    law_meters: Dict[int, _Meter] = {}
    board_meters: Dict[str, _Meter] = {}

    def wrap_law(law, meter, own):
        update, output, initialize = law.update, law.output, law.initialize

        def account(key, dt):
            current = state["board"]
            if current is not None and current != own:
                board_meters[current].add("foreign", dt)
            meter.add(key, dt)

        def timed_update(x, u, t):
            t0 = perf()
            try:
                return update(x, u, t)
            finally:
                account("update", perf() - t0)

        def timed_output(x, u, t):
            t0 = perf()
            try:
                return output(x, u, t)
            finally:
                account("output_tick" if state["board"] == own else "output_cached", perf() - t0)

        def timed_initialize(x, u, t):
            t0 = perf()
            try:
                return initialize(x, u, t)
            finally:
                account("initialize", perf() - t0)

        law.update, law.output, law.initialize = timed_update, timed_output, timed_initialize

    def wrap_board(board, meter, name):
        run = board._run  # the tick (cubli_drake.systems.board; no public hook)

        def timed_run(context, discrete_state, initializing):
            outer = state["board"]
            state["board"] = name
            t0 = perf()
            try:
                return run(context, discrete_state, initializing)
            finally:
                meter.add("initialize" if initializing else "tick", perf() - t0)
                state["board"] = outer

        board._run = timed_run

    for name, board in boards:
        board_meters[name] = _Meter()
        wrap_board(board, board_meters[name], name)
        for law in board.laws:
            law_meters[id(law)] = _Meter()
            wrap_law(law, law_meters[id(law)], name)
    return {"laws": law_meters, "boards": board_meters}


def _boards(sd) -> List[tuple]:
    from cubli_drake.systems.board import Board

    return [(name, sys_) for name, sys_ in C.leaf_systems(sd.diagram) if isinstance(sys_, Board)]


def measure(s, form: str) -> Dict[str, object]:
    from cubli_drake.scenario.builder import build
    from cubli_drake.scenario.run import run_diagram

    steps = C.plant_steps(s)
    plain = C.timed_run(s, form)
    sd = build(copy.deepcopy(s), form=form)
    boards = _boards(sd)
    meters = _instrument(boards)
    result = run_diagram(sd)
    h = s.plant.time_step
    out_boards = {}
    for name, board in boards:
        bm = meters["boards"][name]
        period = board.laws[0].period
        # A board of stateless laws has no tick (its outputs are computed on demand): its
        # figures are per period of its laws.
        ticks = bm.n.get("tick", 0) or int(s.duration / period) + 1
        per = (lambda sec: sec / ticks * 1e6) if ticks else (lambda sec: None)
        laws = {}
        in_tick = 0.0
        cached = 0.0
        for law in board.laws:
            m = meters["laws"][id(law)]
            in_tick += m.s.get("update", 0.0) + m.s.get("output_tick", 0.0)
            cached += m.s.get("output_cached", 0.0)
            laws[law.name] = {
                "type": type(law).__name__,
                "update_us_per_tick": per(m.s.get("update", 0.0)),
                "output_tick_us_per_tick": per(m.s.get("output_tick", 0.0)),
                "output_cached_us_per_tick": per(m.s.get("output_cached", 0.0)),
                "total_us_per_tick": per(m.s.get("update", 0.0) + m.s.get("output_tick", 0.0)
                                         + m.s.get("output_cached", 0.0)),
                "update_us_per_call": (m.s["update"] / m.n["update"] * 1e6) if m.n.get("update") else None,
                "output_calls_per_tick": ((m.n.get("output_tick", 0) + m.n.get("output_cached", 0)) / ticks
                                          if ticks else None),
                "output_cached_calls_per_tick": m.n.get("output_cached", 0) / ticks if ticks else None,
                "initialize_us": m.s["initialize"] * 1e6 if "initialize" in m.s else None,
            }
        tick_s = bm.s.get("tick", 0.0)
        foreign = bm.s.get("foreign", 0.0)
        out_boards[name] = {
            "period_s": period, "ticks": ticks, "stateless": not bm.n.get("tick"), "laws": laws,
            "tick_us": per(tick_s) if bm.n.get("tick") else None,
            "laws_in_tick_us": per(in_tick),
            "other_boards_laws_in_tick_us": per(foreign),
            "adapter_us": per(tick_s - in_tick - foreign),
            "output_cached_us_per_tick": per(cached),
            "us_per_plant_step": ((tick_s - foreign + cached) / steps * 1e6) if steps else None,
        }
    return {
        "form": form, "duration_s": s.duration, "plant_steps": steps,
        "run_us_per_step": plain["wall_s"] / steps * 1e6 if steps else None,
        "run_us_per_sim_ms": plain["wall_s"] / s.duration * 1e3,
        "instrumented_us_per_step": result.wall_time_s / steps * 1e6 if steps else None,
        "cpu_fraction": plain["cpu_fraction"],
        "boards": out_boards,
        "boards_us_per_plant_step": (sum(b["us_per_plant_step"] for b in out_boards.values())
                                     if steps else None),
        "balanced": bool(result.summary().get("balanced")),
    }


def run(names: Optional[List[str]] = None, forms=C.FORMS, quick: bool = False) -> Dict[str, object]:
    names = names or [p.stem for p in C.scenario_paths()]
    t0 = time.perf_counter()
    out: Dict[str, object] = {}
    for name in names:
        try:
            s = C.scenario(name)
            if quick:
                s.duration = min(s.duration, QUICK_DURATION)
            out[name] = {"robot": s.robot, "pivot": s.plant.pivot, "duration_s": s.duration,
                         "forms": {}}
            for form in forms:
                r = out[name]["forms"][form] = measure(s, form)
                C.log(f"[law_costs] {name} {form}: run {C.fmt(r['run_us_per_step'])} us/step, "
                      f"boards {C.fmt(r['boards_us_per_plant_step'])} us/step "
                      f"(instrumented {C.fmt(r['instrumented_us_per_step'])})")
        except Exception as e:  # a scenario being edited must not stop the others
            out[name] = {"error": f"{type(e).__name__}: {e}"}
            C.log(f"[law_costs] {name}: ERROR {e}")
    return {"machine": C.machine_info(), "quick": quick, "forms": list(forms),
            "benchmark_wall_s": time.perf_counter() - t0, "scenarios": out}


def print_table(r: dict, file=None) -> None:
    m = r["machine"]
    print(f"Law costs per tick inside a run, us ({'quick, ' if r['quick'] else ''}python "
          f"{m['python']}, drake {m['drake']}; load average {m['load_average']})", file=file)
    rows = []
    for name, sc in r["scenarios"].items():
        if "error" in sc:
            rows.append([name, "ERROR " + sc["error"][:80]] + [""] * 9)
            continue
        for form, f in sc["forms"].items():
            rows.append([f"{name} [{form}]", "run", "", "", "", "", "", "", "",
                         f"{C.fmt(f['run_us_per_step'])} us/step run, "
                         f"{C.fmt(f['boards_us_per_plant_step'])} on boards"])
            for bname, b in f["boards"].items():
                rows.append([f"  {bname}", f"{1e3 * b['period_s']:g} ms", C.fmt(b["tick_us"]),
                             C.fmt(b["laws_in_tick_us"]), C.fmt(b["other_boards_laws_in_tick_us"]),
                             C.fmt(b["adapter_us"]),
                             C.fmt(b["output_cached_us_per_tick"]), "", "",
                             f"{C.fmt(b['us_per_plant_step'])} us/plant step"])
                if form == "laws" and len(b["laws"]) == 1:
                    continue  # the law is the system: its row says it all
                for lname, law in b["laws"].items():
                    rows.append([f"    {lname} ({law['type']})", "", "", "", "", "", "",
                                 C.fmt(law["update_us_per_tick"]),
                                 C.fmt(law["output_tick_us_per_tick"]) + " / "
                                 + C.fmt(law["output_cached_us_per_tick"]),
                                 f"{C.fmt(law['output_calls_per_tick'], 1)} output calls/tick"])
    C.table(["scenario [form] / board / law", "period", "tick us", "own laws", "other boards' laws", "adapter",
             "cached outputs", "update us", "output us (tick / cached)", "note"], rows, file=file)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true",
                    help=f"cap each scenario at {QUICK_DURATION:g} s of simulated time")
    ap.add_argument("--scenario", nargs="*", default=None,
                    help="scenario names (shipped, or a benchmark-only variant); default every shipped one")
    ap.add_argument("--forms", nargs="*", choices=C.FORMS, default=list(C.FORMS))
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    C.emit(run(a.scenario, a.forms, a.quick), a.json, print_table, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
