"""Analysis speed per scenario: linearize, controllability, LQR design, closed-loop check.

For each shipped scenario, at the operating point its balance controller works at (the
scenario's pivot and equilibrium; a jump's target, ``upright`` on the hinge and ``edge``
on the ground; the free pivot's rigid equivalent, hinge for an edge and ball for a
corner, as ``cubli_drake.analysis.closed_loop`` does):

- ``load_robot``: ``cubli_drake.scenario.builder.resolve_robot(scenario)`` (the robot spec
  every step below takes);
- ``linearize``: ``cubli_drake.analysis.linear.linearize(spec, pivot, equilibrium)``
  (Drake's ``Linearize`` of a freshly built plant);
- ``controllability``: the Krylov rank, the PBH uncontrollable modes
  (``analysis.linear.uncontrollable_modes``) and the eigenvalues of that model;
- ``lqr_design``: ``cubli_drake.control.lqr.design_lqr`` at the design point the
  simulation uses (ball/corner for a corner, hinge/upright otherwise), with the
  scenario's period, weights and integrator (an LQR controller's; the defaults for the
  other kinds); it linearizes again inside;
- ``closed_loop``: ``cubli_drake.analysis.closed_loop.closed_loop_analysis(scenario)``
  when the scenario has a controller (it builds the scenario's own controller law and
  differentiates it).

``total_s`` is their sum.  On the free pivot, ``linearize_free_contact_s`` is the extra
linearization on the compliant ground contact itself (it first solves for the static
contact equilibrium); it is reported apart and not in ``total_s``.

``first_s`` is the first run in this process (caches such as the robot's mass properties
cold for the first scenario of each robot); ``median_s`` the median of ``--repeats``
further runs.  Import time of the package (a fresh interpreter) is ``import_s``.

    python benchmarks/analysis_speed.py [--json] [--quick] [--repeats N] [--only WORD ...]
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import time
from typing import Callable, Dict, List, Optional, Tuple

import _common as C

RIGID = {"edge": ("hinge", "upright"), "corner": ("ball", "corner")}
STEPS = ("load_robot", "linearize", "controllability", "lqr_design", "closed_loop")


def operating_point(s) -> Tuple[Tuple[str, str], Optional[Tuple[str, str]], List[str]]:
    """((pivot, equilibrium) of the rigid linear model, (free, eq) or None, notes)."""
    notes = []
    pivot, eq = s.plant.pivot, s.initial.equilibrium
    if s.jump is not None:
        eq = "upright" if pivot == "hinge" else "edge"
        notes.append(f"jump: analysed at the target {eq!r}")
    if pivot == "hinge" and eq == "lying":
        eq = "upright"
        notes.append("lying on the hinge: analysed at upright")
    free = None
    if pivot == "free":
        if eq not in RIGID:
            eq = "edge"
            notes.append("free pivot lying: analysed at the edge")
        free = ("free", eq)
        pivot, eq = RIGID[eq]
        notes.append(f"free pivot: rigid equivalent {pivot}/{eq}")
    return (pivot, eq), free, notes


def _design_point(pivot: str, eq: str) -> Tuple[str, str]:
    return ("ball", "corner") if eq == "corner" else ("hinge", "upright")


def _timed(fn: Callable):
    t0 = time.perf_counter()
    value = fn()
    return time.perf_counter() - t0, value


def _lqr_options(s, spec):
    """(period, weights, integrator) of the LQR design the scenario's controller implies."""
    from cubli_drake.control import config as kinds

    c = s.controller
    period = c.period if isinstance(c, kinds.ControllerCommon) else spec.controller_period
    if getattr(c, "continuous", False):
        period = 0.0
    return period, getattr(c, "weights", None), bool(getattr(c, "integrator", False))


def analyse_once(s, closed_loop) -> Dict[str, object]:
    from cubli_drake.analysis.linear import linearize, uncontrollable_modes
    from cubli_drake.control.lqr import design_lqr
    from cubli_drake.scenario.builder import resolve_robot

    (pivot, eq), free, _ = operating_point(s)
    t = {}
    t["load_robot"], spec = _timed(lambda: resolve_robot(s))
    t["linearize"], lin = _timed(lambda: linearize(spec, pivot, eq))

    def controllability():
        return (lin.controllability_rank(), uncontrollable_modes(lin), lin.eigenvalues())

    t["controllability"], (rank, modes, _) = _timed(controllability)
    dp, de = _design_point(pivot, eq)
    period, weights, integrator = _lqr_options(s, spec)
    t["lqr_design"], design = _timed(lambda: design_lqr(
        spec, dp, de, period=period, weights=weights, integrator=integrator))
    info = {"state_dim": lin.state_dim, "controllability_rank": int(rank),
            "uncontrollable_modes": len(modes), "lqr_controllable_dim": design.controllable_dim}
    if closed_loop is not None and s.controller_kind != "none":
        try:
            t["closed_loop"], cl = _timed(lambda: closed_loop.closed_loop_analysis(s))
            stable = getattr(cl, "stable", None)
            info["closed_loop_stable"] = None if stable is None else bool(stable)
        except Exception as e:
            info["closed_loop_error"] = f"{type(e).__name__}: {e}"
    if free is not None:
        try:
            t["linearize_free_contact"], flin = _timed(lambda: linearize(spec, *free))
            info["free_contact_state_dim"] = flin.state_dim
        except Exception as e:
            info["free_contact_error"] = f"{type(e).__name__}: {e}"
    return {"times": t, "info": info}


def import_time() -> Optional[float]:
    """Wall time of importing what the analysis uses (``cubli_drake.analysis.linear``,
    ``cubli_drake.analysis.closed_loop``, ``cubli_drake.control.lqr``) in a new interpreter."""
    code = ("import time, sys; sys.path.insert(0, %r); t = time.perf_counter(); "
            "import cubli_drake.analysis.linear, cubli_drake.analysis.closed_loop, "
            "cubli_drake.control.lqr; "
            "print(time.perf_counter() - t)") % str(C.REPO)
    try:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=120).stdout.strip().splitlines()
        return float(out[-1])
    except Exception:
        return None


def run(repeats: int = 3, only: Optional[List[str]] = None) -> Dict[str, object]:
    closed_loop = None
    if importlib.util.find_spec("cubli_drake.analysis.closed_loop") is not None:
        try:
            import cubli_drake.analysis.closed_loop as closed_loop  # noqa: F811
        except Exception as e:  # being written: report, do not fail
            C.log(f"[analysis_speed] cubli_drake.analysis.closed_loop did not import: {e}")
            closed_loop = None
    out: Dict[str, object] = {}
    steps = STEPS
    t_all = time.perf_counter()
    for path in C.scenario_paths(only):
        name = path.stem
        try:
            s = C.load(str(path))
            (pivot, eq), free, notes = operating_point(s)
            runs = [analyse_once(s, closed_loop) for _ in range(repeats + 1)]
            first, rest = runs[0], runs[1:]
            r = {"operating_point": {"pivot": pivot, "equilibrium": eq,
                                     "free_contact": list(free) if free else None},
                 "notes": notes, "info": rest[-1]["info"] if rest else first["info"],
                 "first_s": {}, "median_s": {}, "spread_pct": {}}
            keys = [k for k in list(steps) + ["linearize_free_contact"] if k in first["times"]]
            for k in keys:
                st = C.spread([x["times"][k] for x in rest if k in x["times"]])
                r["first_s"][k] = first["times"][k]
                r["median_s"][k] = st["median"]
                r["spread_pct"][k] = st["spread_pct"]
            r["total_s"] = C.spread([sum(x["times"].get(k, 0.0) for k in steps) for x in rest])
            r["first_total_s"] = sum(first["times"].get(k, 0.0) for k in steps)
            out[name] = r
            C.log(f"[analysis_speed] {name}: total {r['total_s']['median']:.3f} s "
                  f"(first {r['first_total_s']:.3f} s)")
        except Exception as e:
            out[name] = {"error": f"{type(e).__name__}: {e}"}
            C.log(f"[analysis_speed] {name}: ERROR {e}")
    return {"machine": C.machine_info(), "repeats": repeats,
            "closed_loop_module": closed_loop is not None, "import_s": import_time(),
            "benchmark_wall_s": time.perf_counter() - t_all, "scenarios": out}


def print_table(result: dict, file=None) -> None:
    m = result["machine"]
    print(f"Analysis speed (median of {result['repeats']} after a first run; seconds; "
          f"python {m['python']}, drake {m['drake']}; package import "
          f"{C.fmt(result.get('import_s'), 2)} s; closed_loop module "
          f"{'present' if result['closed_loop_module'] else 'absent'})", file=file)
    rows = []
    for name, r in result["scenarios"].items():
        if "error" in r:
            rows.append([name, "ERROR " + r["error"][:50]] + [""] * 9)
            continue
        op = r["operating_point"]
        med = r["median_s"]
        rows.append([
            name, f"{op['pivot']}/{op['equilibrium']}",
            C.fmt(med.get("load_robot"), 3), C.fmt(med.get("linearize"), 3), C.fmt(med.get("controllability"), 3),
            C.fmt(med.get("lqr_design"), 3), C.fmt(med.get("closed_loop"), 3),
            C.fmt(r["total_s"]["median"], 3), C.fmt(r["first_total_s"], 3),
            C.fmt(med.get("linearize_free_contact"), 3),
            {True: "yes", False: "NO"}.get(r["info"].get("closed_loop_stable"),
                                           "err" if "closed_loop_error" in r["info"] else "-"),
        ])
    C.table(["scenario", "linearized at", "robot", "linearize", "ctrb", "lqr", "closed loop", "total",
             "first total", "free-contact lin", "cl stable"], rows, file=file)
    errs = [(n, r["info"]["closed_loop_error"]) for n, r in result["scenarios"].items()
            if "info" in r and "closed_loop_error" in r["info"]]
    for n, e in errs:
        print(f"  closed loop of {n}: {e[:150]}", file=file)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="one repeat after the first run")
    ap.add_argument("--repeats", type=int, default=None, help="default 3 (quick: 1)")
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    repeats = a.repeats or (1 if a.quick else 3)
    result = run(repeats, a.only)
    result["quick"] = a.quick
    C.emit(result, a.json, print_table, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
