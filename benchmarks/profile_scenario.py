"""Where a scenario's per-step time goes: cProfile of its full diagram.

    python benchmarks/profile_scenario.py [--scenario NAME|auto] [--json] [--quick] [--top N]

``auto`` (the default) probes every shipped scenario for 1 s of simulated time and
profiles the one with the most microseconds per plant step.  The profile covers one
``cubli_drake.scenario.run.run(scenario, form=...)`` call (``--form board``, the
default, or ``laws``).  cProfile sees Python only: Drake's C++ (the
plant's SAP step, the C++ primitives, the simulator's event handling and pybind11's
calls into Python) is the self time of ``Simulator.AdvanceTo``, reported as
``cpp_self_s``; ``python_callbacks_s`` is the rest of ``AdvanceTo``'s cumulative time,
the Python LeafSystem callbacks Drake calls.  cProfile slows Python calls down (more so
for many small calls), so the profiled wall time is longer than ``unprofiled_wall_s``:
read the shares, not the absolute times.

(Python 3.12's cProfile does not record pybind11's ``AdvanceTo`` as a call of its own, so
the profiled run goes through a thin Python wrapper around ``Simulator.AdvanceTo`` that
marks the simulation; the wrapper is removed afterwards.)

``callbacks``: every Python function Drake calls directly (a board's tick, its output
ports and cache entries), with the diagram systems it belongs to, calls per plant step
(1.0 = on every step; 0.2 = every 5 ms), microseconds per call and its share of the
simulation.  ``laws``: each law's ``update``, ``output`` and ``initialize`` (the
functions of ``cubli_drake/laws``; a method a law inherits is listed under the class that
defines it), calls per step and microseconds per call.  ``numpy_hotspots``: the numpy
functions with the most cumulative time and the package functions that call them.

With ``--pyinstrument`` (if installed) the text report of pyinstrument is added.
"""

from __future__ import annotations

import argparse
import ast
import copy
import cProfile
import functools
import pstats
import time
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import _common as C

PROBE_DURATION = 1.0
QUICK_DURATION = 3.0


# ------------------------------------------------------------------------ attribution


@functools.lru_cache(maxsize=None)
def _defs(path: str) -> List[Tuple[int, int, str]]:
    """(first line, last line, qualified name) of every function in a source file."""
    try:
        tree = ast.parse(Path(path).read_text())
    except Exception:
        return []
    out = []

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                q = prefix + child.name
                out.append((child.lineno, child.end_lineno or child.lineno, q))
                visit(child, q + ".<locals>.")
            else:
                visit(child, prefix)

    visit(tree, "")
    return out


def qualify(file: str, line: int, name: str) -> str:
    """``Class.method`` for a profiled function (``Class.method.<lambda>`` for a lambda)."""
    if not file or file.startswith("~") or not file.endswith(".py"):
        return name
    defs = _defs(file)
    if name == "<lambda>" or name.startswith("<"):
        enclosing = [d for d in defs if d[0] <= line <= d[1]]
        if enclosing:
            inner = max(enclosing, key=lambda d: d[0])
            return f"{inner[2]}.{name}"
        return name
    for first, _, q in defs:
        if first == line and q.split(".")[-1] == name:
            return q
    # decorators shift the reported line; fall back to the name
    named = [q for first, last, q in defs if q.split(".")[-1] == name and first <= line <= last]
    return named[0] if named else name


def _short(file: str) -> str:
    if file.startswith("~"):
        return "<built-in>"
    p = Path(file)
    for anchor in ("cubli_drake", "site-packages"):
        if anchor in p.parts:
            i = p.parts.index(anchor)
            return "/".join(p.parts[i:]) if anchor == "cubli_drake" else "/".join(p.parts[i + 1:])
    return p.name


def _leaf_systems(s, form: str) -> List[object]:
    from cubli_drake.scenario.builder import build

    return C.leaf_systems(build(copy.deepcopy(s), form=form).diagram)


def _systems_of(qualname: str, leaves) -> List[str]:
    """The leaf systems whose class (or a base) is named in ``qualname`` (a board's methods
    are ``Board_.<locals>.Impl._tick``: its systems are the boards)."""
    parts = set(qualname.split("."))
    out = []
    for name, sys_ in leaves:
        names = {k.__name__ for k in type(sys_).__mro__}
        if "Board_" in parts and type(sys_).__module__ == "cubli_drake.systems.board":
            out.append(name)
        elif parts & names - {"LeafSystem", "System", "object", "SystemBase"}:
            out.append(name)
    return out


# ---------------------------------------------------------------------------- probing


def _us_per_step(s, duration: float, form: str) -> Optional[float]:
    s = copy.deepcopy(s)
    s.duration = min(s.duration, duration)
    if s.plant.time_step <= 0:
        return None
    r = C.timed_run(s, form)
    return r["wall_s"] / (s.duration / s.plant.time_step) * 1e6


def pick_slowest(form: str) -> Tuple[str, Dict[str, Optional[float]]]:
    probe = {}
    for p in C.scenario_paths():
        try:
            probe[p.stem] = _us_per_step(C.load(str(p)), PROBE_DURATION, form)
        except Exception as e:
            C.log(f"[profile] probe {p.stem}: {e}")
    ok = {k: v for k, v in probe.items() if v is not None}
    return max(ok, key=ok.get), probe


# --------------------------------------------------------------------------- profiling


def _entry(key, value, steps, sim_cum) -> Dict[str, object]:
    file, line, name = key
    cc, nc, tt, ct, _ = value
    return {
        "function": qualify(file, line, name),
        "where": f"{_short(file)}:{line}",
        "ncalls": nc,
        "calls_per_step": nc / steps if steps else None,
        "tottime_s": tt,
        "cumtime_s": ct,
        "us_per_call": ct / nc * 1e6 if nc else None,
        "share_of_sim": ct / sim_cum if sim_cum else None,
    }


def profile(s, top: int = 25, with_pyinstrument: bool = False, form: str = "board") -> Dict[str, object]:
    from pydrake.systems.analysis import Simulator

    from cubli_drake.scenario.run import run

    steps = C.plant_steps(s)
    unprofiled = C.timed_run(s, form)["wall_s"]
    # Python 3.12's cProfile does not see pybind11's AdvanceTo as a call of its own, so the
    # simulation would vanish into run()'s self time: a thin Python wrapper marks it.
    original = Simulator.AdvanceTo

    def _profiled_advance_to(self, boundary_time):
        return original(self, boundary_time)

    pr = cProfile.Profile()
    Simulator.AdvanceTo = _profiled_advance_to
    try:
        t0 = time.perf_counter()
        pr.enable()
        result = run(copy.deepcopy(s), form=form)
        pr.disable()
        profiled_total = time.perf_counter() - t0
    finally:
        Simulator.AdvanceTo = original
    stats = pstats.Stats(pr).stats

    wrapper = [k for k in stats if k[2] == "_profiled_advance_to"]
    builtin = [k for k in stats if "AdvanceTo" in k[2]]
    adv = wrapper + builtin
    sim_cum = sum(stats[k][3] for k in wrapper) or sum(stats[k][3] for k in builtin)
    sim_self = sum(stats[k][2] for k in adv)

    entries = sorted(stats.items(), key=lambda kv: kv[1][3], reverse=True)
    top_cum = [_entry(k, v, steps, sim_cum) for k, v in entries[:top]]
    top_self = [_entry(k, v, steps, sim_cum)
                for k, v in sorted(stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]]

    leaves = _leaf_systems(s, form)
    callbacks = []
    for k, v in stats.items():
        if k in adv:
            continue
        callers = v[4]
        from_drake = sum(callers[a][3] for a in adv if a in callers)
        if from_drake <= 0:
            continue
        e = _entry(k, v, steps, sim_cum)
        n_from = sum(callers[a][1] for a in adv if a in callers)
        e.update({"ncalls": n_from, "calls_per_step": n_from / steps if steps else None,
                  "cumtime_s": from_drake, "us_per_call": from_drake / n_from * 1e6 if n_from else None,
                  "share_of_sim": from_drake / sim_cum if sim_cum else None,
                  "systems": _systems_of(e["function"], leaves),
                  "every_plant_step": bool(steps and n_from >= 0.99 * steps)})
        callbacks.append(e)
    callbacks.sort(key=lambda e: e["cumtime_s"], reverse=True)

    numpy = []
    for k, v in entries:
        if "/numpy/" not in k[0] or len(numpy) >= 8:
            continue
        e = _entry(k, v, steps, sim_cum)
        callers = sorted(((ck, cv) for ck, cv in v[4].items() if "cubli_drake" in ck[0]),
                         key=lambda kv: kv[1][3], reverse=True)[:4]
        e["called_from"] = [{"function": qualify(*ck), "where": f"{_short(ck[0])}:{ck[1]}",
                             "ncalls": cv[1], "cumtime_s": cv[3]} for ck, cv in callers]
        numpy.append(e)

    laws = []
    for k, v in stats.items():
        if "/cubli_drake/laws/" not in k[0].replace("\\", "/") or k[2] not in ("update", "output", "initialize"):
            continue
        e = _entry(k, v, steps, sim_cum)
        laws.append(e)
    laws.sort(key=lambda e: e["cumtime_s"], reverse=True)

    py_leaves = [(n, type(x).__name__) for n, x in leaves if type(x).__module__.startswith("cubli_drake")]
    out = {
        "scenario": s.name,
        "form": form,
        "duration_s": s.duration,
        "plant_steps": steps,
        "unprofiled_wall_s": unprofiled,
        "unprofiled_us_per_step": unprofiled / steps * 1e6 if steps else None,
        "profiled_wall_s": result.wall_time_s,
        "profiled_total_s": profiled_total,
        "sim_cumulative_s": sim_cum,
        "cpp_self_s": sim_self,
        "python_callbacks_s": sim_cum - sim_self,
        "python_share": (sim_cum - sim_self) / sim_cum if sim_cum else None,
        "leaf_systems": len(leaves),
        "python_leaf_systems": [f"{n} ({t})" for n, t in py_leaves],
        "cpp_leaf_systems": sorted({type(x).__name__ for _, x in leaves
                                    if not type(x).__module__.startswith("cubli_drake")}),
        "callbacks": callbacks,
        "laws": laws,
        "top_cumulative": top_cum,
        "top_self": top_self,
        "numpy_hotspots": numpy,
    }
    if with_pyinstrument:
        try:
            from pyinstrument import Profiler

            p = Profiler(interval=0.0005)
            p.start()
            run(copy.deepcopy(s), form=form)
            p.stop()
            out["pyinstrument_text"] = p.output_text(unicode=False, color=False)
        except ImportError:
            out["pyinstrument_text"] = "pyinstrument is not installed"
    return out


def run(scenario: str = "auto", quick: bool = False, top: int = 25,
        with_pyinstrument: bool = False, form: str = "board") -> Dict[str, object]:
    t0 = time.perf_counter()
    probe = None
    if scenario == "auto":
        scenario, probe = pick_slowest(form)
        C.log(f"[profile] slowest per plant step: {scenario} "
              f"({probe[scenario]:.1f} us/step over {PROBE_DURATION:g} s)")
    s = C.scenario(scenario)
    if quick:
        s.duration = min(s.duration, QUICK_DURATION)
    out = profile(s, top, with_pyinstrument, form)
    out["probe_us_per_step"] = probe
    out["machine"] = C.machine_info()
    out["quick"] = quick
    out["benchmark_wall_s"] = time.perf_counter() - t0
    return out


def print_table(r: dict, file=None) -> None:
    m = r["machine"]
    print(f"Profile of {r['scenario']} (form {r['form']}, {r['duration_s']:g} s simulated; python "
          f"{m['python']}, drake {m['drake']}; load average {m['load_average']}): unprofiled {C.fmt(r['unprofiled_us_per_step'])} us/step; "
          f"under cProfile AdvanceTo {r['sim_cumulative_s']:.2f} s = C++ self "
          f"{r['cpp_self_s']:.2f} s + Python callbacks {r['python_callbacks_s']:.2f} s "
          f"({100 * (r['python_share'] or 0):.0f} %)", file=file)
    print(f"{r['leaf_systems']} leaf systems, {len(r['python_leaf_systems'])} in Python: "
          + ", ".join(r["python_leaf_systems"]), file=file)
    print("\nPython callbacks Drake calls (per plant step: 1.00 = every step)", file=file)
    C.table(["callback", "systems", "calls/step", "us/call", "cum s", "% of sim"], [
        [e["function"], ",".join(e["systems"])[:48] or "-", C.fmt(e["calls_per_step"], 2),
         C.fmt(e["us_per_call"]), C.fmt(e["cumtime_s"], 3), C.fmt(100 * e["share_of_sim"], 1)]
        for e in r["callbacks"][:20]], file=file)
    if r.get("laws"):
        print("\nLaw calls (cubli_drake/laws; cProfile-inflated: read the shares)", file=file)
        C.table(["law function", "where", "ncalls", "calls/step", "us/call", "cum s", "% of sim"], [
            [e["function"][:50], e["where"][:40], e["ncalls"], C.fmt(e["calls_per_step"], 2),
             C.fmt(e["us_per_call"]), C.fmt(e["cumtime_s"], 3), C.fmt(100 * (e["share_of_sim"] or 0), 1)]
            for e in r["laws"][:20]], file=file)
    print("\nTop functions by cumulative time", file=file)
    C.table(["function", "where", "ncalls", "calls/step", "tottime s", "cumtime s", "% of sim"], [
        [e["function"][:60], e["where"][:45], e["ncalls"], C.fmt(e["calls_per_step"], 2),
         C.fmt(e["tottime_s"], 3), C.fmt(e["cumtime_s"], 3), C.fmt(100 * (e["share_of_sim"] or 0), 1)]
        for e in r["top_cumulative"]], file=file)
    if r["numpy_hotspots"]:
        print("\nnumpy hot spots (called from the package)", file=file)
        C.table(["numpy function", "ncalls", "us/call", "cum s", "called from"], [
            [e["function"], e["ncalls"], C.fmt(e["us_per_call"]), C.fmt(e["cumtime_s"], 3),
             "; ".join(f"{c['function']} x{c['ncalls']}" for c in e["called_from"][:2])[:90]]
            for e in r["numpy_hotspots"]], file=file)
    if r.get("pyinstrument_text"):
        print("\n" + r["pyinstrument_text"], file=file)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="auto", help="a shipped scenario's name or path, or auto")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help=f"at most {QUICK_DURATION:g} s simulated")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--pyinstrument", action="store_true", help="add pyinstrument's report")
    ap.add_argument("--form", choices=C.FORMS, default="board", help="the builder's form")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    result = run(a.scenario, a.quick, a.top, a.pyinstrument, a.form)
    C.emit(result, a.json, print_table, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
