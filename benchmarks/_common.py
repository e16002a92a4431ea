"""Shared helpers of the benchmark scripts: import path, machine facts, statistics, tables.

Every script prints a table by default and one JSON object on stdout with ``--json``
(progress goes to stderr either way).  Nothing here asserts a time: benchmarks print
figures, the targets of issue #15 are compared in ``run.py`` and printed as pass/miss.
Every scenario is built by the one builder and run by the one run function
(``cubli_drake.scenario.builder.build``, ``cubli_drake.scenario.run.run``).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence

BENCH_DIR = Path(__file__).resolve().parent
REPO = BENCH_DIR.parent
if str(REPO) not in sys.path:  # run from a checkout without installing the package
    sys.path.insert(0, str(REPO))
DIAGRAMS = REPO / "diagrams"


def log(*args) -> None:
    print(*args, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- machine


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _meminfo_gib() -> Optional[float]:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2 ** 20, 1)
    except OSError:
        pass
    return None


def _version(dist: str) -> Optional[str]:
    try:
        from importlib.metadata import version

        return version(dist)
    except Exception:
        return None


def _git() -> Dict[str, object]:
    def run(*cmd):
        return subprocess.run(["git", "-C", str(REPO), *cmd], capture_output=True, text=True,
                              timeout=10).stdout.strip()

    try:
        return {"commit": run("rev-parse", "--short", "HEAD") or None,
                "dirty": bool(run("status", "--porcelain", "--untracked-files=no"))}
    except Exception:
        return {"commit": None, "dirty": None}


def machine_info() -> Dict[str, object]:
    """CPU model, cores, memory, Python and Drake versions, date, git commit."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count()
    drake = _version("drake")
    if drake is None:
        try:
            import pydrake

            drake = getattr(pydrake, "__version__", None)
        except Exception:
            drake = None
    return {
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "usable_cores": usable,
        "memory_gib": _meminfo_gib(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "python_executable": sys.executable,
        "drake": drake,
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "git": _git(),
        "load_average": [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None,
    }


# -------------------------------------------------------------------------- statistics


def spread(values: Sequence[float]) -> Dict[str, object]:
    """Median of repeated measurements, min, max and (max - min) / median in percent."""
    v = [float(x) for x in values]
    if not v:
        return {"median": None, "min": None, "max": None, "spread_pct": None, "runs": []}
    med = statistics.median(v)
    return {
        "median": med,
        "min": min(v),
        "max": max(v),
        "spread_pct": 100.0 * (max(v) - min(v)) / med if med > 0 else None,
        "runs": v,
    }


def ratio(a: Optional[float], b: Optional[float]) -> Optional[float]:
    if a is None or b is None or b == 0 or not math.isfinite(a) or not math.isfinite(b):
        return None
    return a / b


# ------------------------------------------------------------------------------ output


def fmt(x, digits: int = 1, width: int = 0) -> str:
    if x is None:
        s = "-"
    elif isinstance(x, bool):
        s = "yes" if x else "no"
    elif isinstance(x, (int, float)):
        s = f"{x:.{digits}f}"
    else:
        s = str(x)
    return s.rjust(width) if width else s


def table(headers: Sequence[str], rows: Iterable[Sequence[object]], file=None) -> None:
    """A plain fixed-width table; the first column left-aligned, the rest right-aligned."""
    file = file or sys.stdout
    rows = [[str(c) for c in r] for r in rows]
    widths = [len(h) for h in headers]
    for r in rows:
        for i, c in enumerate(r):
            widths[i] = max(widths[i], len(c))

    def line(cells):
        return "  ".join(c.ljust(widths[0]) if i == 0 else c.rjust(widths[i])
                         for i, c in enumerate(cells))

    print(line(headers), file=file)
    print("  ".join("-" * w for w in widths), file=file)
    for r in rows:
        print(line(r), file=file)


def emit(result: dict, as_json: bool, print_table, out: Optional[str] = None) -> None:
    """JSON on stdout (``--json``) or the table; ``out`` also writes the JSON to a file."""
    text = json.dumps(result, indent=2, default=_jsonable)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text + "\n")
    if as_json:
        print(text)
    else:
        print_table(result)


def _jsonable(x):
    try:
        import numpy as np

        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
    except ImportError:  # pragma: no cover
        pass
    return str(x)


# --------------------------------------------------------------------------- scenarios

# The two ways the builder realizes the firmware laws (cubli_drake.systems): one Board
# LeafSystem per rate (the default) or one LeafSystem per law.
FORMS = ("board", "laws")


def scenario_paths(only: Optional[List[str]] = None) -> List[Path]:
    """The shipped scenario files, sorted; ``only`` keeps names containing any of the words."""
    paths = sorted(DIAGRAMS.glob("*.yaml"))
    if only:
        paths = [p for p in paths if any(w in p.stem for w in only)]
    return paths


def load(path_or_name: str, overrides: Sequence[str] = ()):
    """A scenario by file path or by the stem of a shipped file (``load_scenario``, with
    its ``key.path=value`` overrides)."""
    from cubli_drake.scenario.schema import load_scenario

    p = Path(path_or_name)
    if not p.exists():
        p = DIAGRAMS / (path_or_name if path_or_name.endswith(".yaml") else path_or_name + ".yaml")
    return load_scenario(p, overrides=overrides)


# Benchmark-only variants of shipped scenarios for the targets of issue #15 that no shipped
# file covers.  name -> (base file stem, overrides in the order they apply (each is
# validated as it applies: the hold goes before the free pivot), why)
SYNTHESIZED = {
    "cubli_usp_corner_fl_free": (
        "cubli_usp_corner_fl",
        ["initial.hold_until=0.0", "plant.pivot=free", "estimator=!TrueState {}",
         "controller.start=0.0", "duration=10.0"],
        "issue #15 target 'cubli_usp corner balance on free contact, 10 s': "
        "cubli_usp_corner_fl.yaml on plant.pivot = free for 10 s; no hand hold (the free "
        "pivot has none), so no estimator start-up window either: true state, controller "
        "on from t = 0",
    ),
}


def synthesized_scenario(name: str):
    base, overrides, _ = SYNTHESIZED[name]
    s = load(base, overrides)
    s.name = name
    s.source = str(DIAGRAMS / f"{base}.yaml")  # the robot resolves relative to it
    return s


def scenario(name: str):
    """A shipped scenario or a benchmark-only variant, by name (or a file path)."""
    return synthesized_scenario(name) if name in SYNTHESIZED else load(name)


def leaf_systems(diagram, prefix: str = "") -> List[tuple]:
    """(path name, system) of every leaf system in ``diagram``, sub-diagrams walked."""
    from pydrake.systems.framework import Diagram

    out = []
    for sub in diagram.GetSystems():
        if isinstance(sub, Diagram):
            out += leaf_systems(sub, prefix + sub.get_name() + "/")
        else:
            out.append((prefix + sub.get_name(), sub))
    return out


def plant_steps(s) -> Optional[float]:
    """Plant steps in the scenario's duration (None for a continuous plant)."""
    h = s.plant.time_step
    return s.duration / h if h > 0 else None


def timed_run(s, form: str = "board", logs=None) -> Dict[str, object]:
    """One ``cubli_drake.scenario.run.run(s, form=form)`` on a copy of ``s``: its
    ``wall_time_s`` (only the simulator's advance), the build + initialize + score time
    around it, the process CPU / wall fraction, the result."""
    import copy

    from cubli_drake.scenario.run import run

    kwargs = {} if logs is None else {"logs": logs}
    t0, c0 = time.perf_counter(), time.process_time()
    result = run(copy.deepcopy(s), form=form, **kwargs)
    total = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {"wall_s": result.wall_time_s, "build_and_score_s": total - result.wall_time_s,
            "cpu_fraction": cpu / total if total > 0 else None, "result": result}
