"""Markdown tables from ``run.py --out`` JSON files, one column group per file.

    python benchmarks/summarize.py benchmarks/results/py311.json benchmarks/results/py312.json

Prints the scenario figures (both forms of the builder: ``board`` and ``laws``), analysis
totals, sweep speed-ups, the law costs per tick and the targets as Markdown, for the
README's "Measured" section.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List

import _common as C


def _label(r: dict) -> str:
    m = r["machine"]
    return f"py{m['python'].rsplit('.', 1)[0]} / drake {m['drake']}"


def md_table(headers: List[str], rows: List[List[str]]) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _laws_figure(s: dict, cont: bool) -> str:
    """The laws form's us/step (a file of the previous scripts: its all-Python blocks)."""
    if cont:
        return C.fmt(s.get("full_laws_us_per_sim_ms"))
    v = s.get("full_laws_us_per_step") or s.get("full_python_blocks_us_per_step") or {}
    return C.fmt(v.get("median"))


def scenarios(results: List[dict]) -> str:
    names = []
    for r in results:
        for n in r["parts"]["scenarios"]["scenarios"]:
            if n not in names:
                names.append(n)
    headers = ["scenario"]
    for _ in results:
        headers += ["bare us/step", "bare on traj.", "board us/step", "board, best run",
                    "laws us/step", "overhead", "overhead (traj.)", "laws overhead (traj.)",
                    "realtime x", "cpu/wall"]
    rows = []
    for n in names:
        row = [n]
        for r in results:
            s = r["parts"]["scenarios"]["scenarios"].get(n, {"error": "absent"})
            if "error" in s:
                row += ["error"] + [""] * 9
                continue
            cont = s["time_step_s"] <= 0
            row += [C.fmt(s["bare_us_per_sim_ms"] if cont else s["bare_us_per_step"]["median"]),
                    C.fmt(s["bare_on_trajectory_us_per_step"]["median"]),
                    C.fmt(s["full_us_per_sim_ms"] if cont else s["full_us_per_step"]["median"])
                    + f" ±{C.fmt(s['full_wall_s']['spread_pct'], 0)}%",
                    C.fmt(s["full_wall_s"]["min"] / s["duration_s"] * 1e3 if cont
                          else s["full_us_per_step"]["min"]),
                    _laws_figure(s, cont),
                    "-" if cont else C.fmt(s["overhead_ratio"], 2),
                    C.fmt(s["overhead_ratio_trajectory"], 2),
                    C.fmt(s.get("overhead_ratio_trajectory_laws"), 2),
                    C.fmt(s["realtime_factor"]), C.fmt(s.get("cpu_fraction_min"), 2)]
        rows.append(row)
    return md_table(headers, rows)


def analysis(results: List[dict]) -> str:
    names = list(results[0]["parts"]["analysis"]["scenarios"])
    headers = ["scenario"]
    for r in results:
        headers += ["robot", "linearize", "ctrb", "lqr", "closed loop", "total s", "first run s"]
    rows = []
    for n in names:
        row = [n]
        for r in results:
            a = r["parts"]["analysis"]["scenarios"].get(n, {"error": "absent"})
            if "error" in a:
                row += ["error"] + [""] * 6
                continue
            m = a["median_s"]
            row += [C.fmt(m.get("load_robot"), 3), C.fmt(m.get("linearize"), 3), C.fmt(m.get("controllability"), 3),
                    C.fmt(m.get("lqr_design"), 3), C.fmt(m.get("closed_loop"), 3),
                    C.fmt(a["total_s"]["median"], 3), C.fmt(a["first_total_s"], 3)]
        rows.append(row)
    return md_table(headers, rows)


def sweep(results: List[dict]) -> str:
    rows = []
    for r in results:
        s = r["parts"]["sweep"]
        if "error" in s:
            rows.append([_label(r), "error", "", "", "", "", "", ""])
            continue
        w = s["workers"]
        b = s.get("blas1", {})
        pk = s.get("package", {})
        rows.append([_label(r), C.fmt(w["1"]["runs_per_s"]["median"], 2), C.fmt(w["2"]["runs_per_s"]["median"], 2),
                     C.fmt(s["speedup"]["2"]["speedup"], 2),
                     C.fmt(b.get("speedup", {}).get("2", {}).get("speedup"), 2),
                     C.fmt(pk.get("speedup", {}).get("2", {}).get("speedup"), 2),
                     C.fmt(s["speedup"]["2"].get("machine_speedup"), 2),
                     C.fmt(w["1"]["helper_thread_cpu_s_per_run"]["median"], 3)])
    return md_table(["", "runs/s, 1 process", "runs/s, 2 processes", "speed-up",
                     "speed-up, BLAS 1 thread", "speed-up, package JobRunner",
                     "machine's pure-Python speed-up",
                     "OpenBLAS thread CPU s per run"], rows)


def law_costs(results: List[dict]) -> str:
    """Per scenario, form and board: the tick and each law's update and outputs, us per tick."""
    rows = []
    for r in results:
        part = (r["parts"].get("laws") or {}).get("scenarios") or {}
        for name, sc in part.items():
            if "error" in sc:
                rows.append([_label(r), name, "error", "", "", "", "", "", ""])
                continue
            for form, f in sc["forms"].items():
                for bname, b in f["boards"].items():
                    rows.append([_label(r), f"{name} [{form}]", bname, C.fmt(b["tick_us"]),
                                 C.fmt(b["adapter_us"]), C.fmt(b["output_cached_us_per_tick"]), "",
                                 "", C.fmt(b["us_per_plant_step"])])
                    if form == "laws":
                        continue
                    for lname, law in b["laws"].items():
                        rows.append(["", "", f"{lname} ({law['type']})", "", "", "",
                                     C.fmt(law["update_us_per_tick"]),
                                     f"{C.fmt(law['output_tick_us_per_tick'])} / "
                                     f"{C.fmt(law['output_cached_us_per_tick'])}", ""])
    return md_table(["", "scenario [form]", "board / law", "tick us", "adapter us",
                     "cached outputs us", "update us", "output us (tick / cached)",
                     "us per plant step"], rows)


def targets(results: List[dict]) -> str:
    rows = []
    for i, t in enumerate(results[0]["targets"]):
        row = [t["target"]]
        for r in results:
            tt = r["targets"][i] if i < len(r["targets"]) else {}
            met = {True: "met", False: "missed", None: "-"}[tt.get("met")]
            extra = f" ({tt['worst_scenario']})" if tt.get("worst_scenario") else ""
            row.append(f"{C.fmt(tt.get('measured'), 2)} {met}{extra}")
        rows.append(row)
    return md_table(["target"] + [_label(r) for r in results], rows)


def main(argv=None) -> int:
    paths = (argv if argv is not None else sys.argv[1:])
    results = [json.loads(Path(p).read_text()) for p in paths]
    sections = []
    for r in results:  # one table per interpreter: side by side they are too wide
        sections.append((f"Scenarios, {_label(r)} (median us per 1 ms plant step)", scenarios, [r]))
    for r in results:
        sections.append((f"Analysis, {_label(r)} (median seconds)", analysis, [r]))
    sections += [("Sweep", sweep, results),
                 ("Law costs per 5 ms tick inside a run, us", law_costs, results),
                 ("Targets", targets, results)]
    for title, fn, rs in sections:
        try:
            text = fn(rs)
        except Exception as e:  # a part missing from a file
            text = f"({type(e).__name__}: {e})"
        print(f"#### {title}\n\n{text}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
