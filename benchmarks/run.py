"""Run every benchmark and compare the figures with the targets of issue #15.

    python benchmarks/run.py            # tables
    python benchmarks/run.py --json     # one JSON object on stdout (progress on stderr)
    python benchmarks/run.py --quick    # shorter simulations and fewer repeats
    python benchmarks/run.py --out benchmarks/results/mine.json

Each part runs in its own interpreter (``sys.executable``), so that one part's caches and
imports do not flatter the next: scenario_speed, analysis_speed, sweep_speed,
overhead_breakdown, law_costs, then profile_scenario on the slowest scenario per plant
step (and on the scenario with the highest trajectory overhead ratio, if another).  Every
scenario is built by the one builder and run by the one run function, in its default
form (``board``) for the targets; the ``laws`` form is measured alongside.  The targets
are printed as met / missed, never asserted.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from typing import Dict, List

import _common as C

PARTS = ("scenarios", "analysis", "sweep", "breakdown", "laws", "profile")
SCRIPTS = {"scenarios": "scenario_speed.py", "analysis": "analysis_speed.py",
           "sweep": "sweep_speed.py", "breakdown": "overhead_breakdown.py",
           "laws": "law_costs.py", "profile": "profile_scenario.py"}

# Issue #8.
TARGET_OVERHEAD = 1.5  # full diagram / bare plant on the same trajectory, every shipped scenario
TARGET_JUMP_RTF = 20.0  # cube1d_jump_balance, realtime factor
TARGET_FREE_CORNER_RTF = 10.0  # the cubli_usp corner on free contact, realtime factor
TARGET_ANALYSIS_S = 0.5  # analysis of any scenario
TARGET_SWEEP_SPEEDUP = 1.8  # runs/s on 2 processes over runs/s on 1


def run_part(name: str, extra: List[str]) -> dict:
    cmd = [sys.executable, str(C.BENCH_DIR / SCRIPTS[name]), "--json", *extra]
    C.log(f"[run] {' '.join(cmd[1:])}")
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, cwd=str(C.REPO))
    if p.returncode != 0:
        return {"error": f"{SCRIPTS[name]} exited {p.returncode}", "wall_s": time.perf_counter() - t0}
    try:
        return json.loads(p.stdout)
    except json.JSONDecodeError as e:
        return {"error": f"{SCRIPTS[name]}: no JSON on stdout ({e})"}


def targets(parts: dict) -> List[dict]:
    """The five targets of issue #15, each with target, key, measured, met, worst_scenario."""
    out = []
    sc = (parts.get("scenarios") or {}).get("scenarios") or {}
    ok = {k: v for k, v in sc.items() if "error" not in v}
    shipped = {k: v for k, v in ok.items() if not v.get("synthesized")}
    discrete = {k: v for k, v in shipped.items() if v.get("time_step_s", 0) > 0}

    key = "overhead_ratio_trajectory"
    vals = {k: v[key] for k, v in discrete.items() if v.get(key) is not None}
    worst = max(vals, key=vals.get) if vals else None
    laws = {k: v.get("overhead_ratio_trajectory_laws") for k, v in discrete.items()}
    out.append({
        "target": f"full diagram / bare plant on the same trajectory <= {TARGET_OVERHEAD:g}x, "
                  "every shipped scenario",
        "key": key, "measured": vals.get(worst), "worst_scenario": worst,
        "met": None if not vals else vals[worst] <= TARGET_OVERHEAD,
        "scenarios_within": sorted(k for k, v in vals.items() if v <= TARGET_OVERHEAD),
        "per_scenario": vals,
        "measured_laws": max((v for v in laws.values() if v is not None), default=None),
        "per_scenario_laws": laws,
        "per_scenario_zero_torque": {k: v.get("overhead_ratio") for k, v in discrete.items()},
        "left_out_continuous": sorted(set(shipped) - set(discrete)),
        "errors": sorted(set(sc) - set(ok))})
    for name, goal, label in (
            ("cube1d_jump_balance", TARGET_JUMP_RTF, "cube1d jump + balance realtime factor"),
            ("cubli_usp_corner_fl_free", TARGET_FREE_CORNER_RTF,
             "cubli_usp corner balance on free contact realtime factor")):
        r = ok.get(name)
        v = r.get("realtime_factor") if r else None
        out.append({"target": f"{label} >= {goal:g}x", "key": "realtime_factor", "measured": v,
                    "worst_scenario": name, "met": None if v is None else v >= goal,
                    "measured_laws": r.get("realtime_factor_laws") if r else None,
                    "duration_s": r.get("duration_s") if r else None,
                    "note": None if r else ("scenario not available" if ok else "not measured")})
    an = (parts.get("analysis") or {}).get("scenarios") or {}
    tot = {k: v["total_s"]["median"] for k, v in an.items() if "total_s" in v}
    first = {k: v["first_total_s"] for k, v in an.items() if "first_total_s" in v}
    t = {"target": f"analysis of any scenario < {TARGET_ANALYSIS_S:g} s", "key": "total_s",
         "measured": None, "worst_scenario": None, "met": None}
    if tot:
        k = max(tot, key=tot.get)
        kf = max(first, key=first.get)
        t.update(measured=tot[k], worst_scenario=k, met=tot[k] < TARGET_ANALYSIS_S,
                 worst_first_run_s=first[kf], worst_first_run_scenario=kf,
                 import_s=parts["analysis"].get("import_s"),
                 errors=sorted(k for k, v in an.items() if "error" in v))
    else:
        t["note"] = "not measured"
    out.append(t)
    sw = parts.get("sweep") or {}
    # The package's own runner (cubli_drake.scenario.parallel.JobRunner) is what a sweep uses.
    sp = ((sw.get("package") or {}).get("speedup") or {}).get("2") or (sw.get("speedup") or {}).get("2")
    t = {"target": f"sweep speed-up on 2 processes >= {TARGET_SWEEP_SPEEDUP:g}x", "key": "speedup",
         "measured": None, "worst_scenario": (sw.get("scenario") or "").replace(".yaml", "") or None,
         "met": None}
    if sp:
        t.update(measured=sp["speedup"], met=sp["speedup"] >= TARGET_SWEEP_SPEEDUP,
                 machine_speedup_pure_python=sp.get("machine_speedup"),
                 cold_speedup=sp.get("cold_speedup"))
    else:
        t["note"] = "not measured"
    out.append(t)
    return out


def quality(parts: dict, load_start) -> dict:
    """Was the machine quiet?  Load averages and the lowest CPU/wall of the scenario runs."""
    sc = (parts.get("scenarios") or {}).get("scenarios") or {}
    fr = [v["cpu_fraction_min"] for v in sc.values() if v.get("cpu_fraction_min") is not None]
    low = min(fr) if fr else None
    return {"load_average_start": load_start, "load_average_end": C.machine_info()["load_average"],
            "cpu_fraction_min": low, "disturbed": bool(low is not None and low < 0.9)}


def print_targets(ts: List[dict], file=None) -> None:
    print("Targets of issue #15 (printed, not asserted)", file=file)
    rows = []
    for t in ts:
        note = ""
        if t.get("scenarios_within") is not None and t.get("worst_scenario"):
            note = (f"worst: {t['worst_scenario']}; within: {len(t['scenarios_within'])}/"
                    f"{len(t['per_scenario'])}; laws form worst {C.fmt(t.get('measured_laws'), 2)}")
        elif t.get("key") == "realtime_factor":
            note = f"laws form {C.fmt(t.get('measured_laws'), 1)}x"
        elif t.get("key") == "total_s" and t.get("worst_scenario"):
            note = f"worst: {t['worst_scenario']}"
        if t.get("machine_speedup_pure_python") is not None:
            note = f"this machine's pure-Python speed-up: {t['machine_speedup_pure_python']:.2f}x"
        if t.get("note"):
            note = t["note"]
        if t.get("worst_first_run_s") is not None:
            note += f"; first run {t['worst_first_run_s']:.2f} s; import {C.fmt(t.get('import_s'), 2)} s"
        rows.append([t["target"], C.fmt(t["measured"], 2),
                     {True: "met", False: "MISSED", None: "-"}[t["met"]], note])
    C.table(["target", "measured", "", "note"], rows, file=file)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--quick", action="store_true", help="short simulations, fewer repeats")
    ap.add_argument("--only", nargs="*", choices=PARTS, default=None, help="run only these parts")
    ap.add_argument("--repeats", type=int, default=None, help="repeats of the scenario timings")
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    load_start = C.machine_info()["load_average"]
    want = a.only or PARTS
    q = ["--quick"] if a.quick else []
    parts: Dict[str, object] = {}
    if "scenarios" in want:
        parts["scenarios"] = run_part("scenarios", q + (["--repeats", str(a.repeats)] if a.repeats else []))
    for name in ("analysis", "sweep", "breakdown", "laws"):
        if name in want:
            parts[name] = run_part(name, q)
    if "profile" in want:
        targets_to_profile = []
        sc = (parts.get("scenarios") or {}).get("scenarios") or {}
        ok = {k: v for k, v in sc.items() if "error" not in v and not v.get("synthesized")}
        if ok:
            slowest = max(ok, key=lambda k: ok[k]["full_us_per_step"]["median"] or 0)
            targets_to_profile.append(("slowest", slowest))
            traj = {k: v["overhead_ratio_trajectory"] for k, v in ok.items()
                    if v.get("overhead_ratio_trajectory") is not None}
            if traj:
                worst = max(traj, key=traj.get)
                if worst != slowest:
                    targets_to_profile.append(("highest_overhead", worst))
        else:
            targets_to_profile.append(("slowest", "auto"))
        parts["profile"] = {label: run_part("profile", q + ["--scenario", name])
                            for label, name in targets_to_profile}
    result = {"machine": C.machine_info(), "quick": a.quick, "parts": parts,
              "targets": targets(parts), "quality": quality(parts, load_start),
              "total_wall_s": time.perf_counter() - t0}

    def print_all(r):
        import analysis_speed
        import law_costs
        import overhead_breakdown
        import profile_scenario
        import scenario_speed
        import sweep_speed

        printers = {"scenarios": scenario_speed.print_table, "analysis": analysis_speed.print_table,
                    "sweep": sweep_speed.print_table, "breakdown": overhead_breakdown.print_table,
                    "laws": law_costs.print_table}
        for name, part in r["parts"].items():
            if name == "profile":
                for label, prof in part.items():
                    print(f"\n[{label}]")
                    if "error" in prof:
                        print(prof["error"])
                    else:
                        profile_scenario.print_table(prof)
                continue
            print()
            if "error" in part:
                print(f"{name}: {part['error']}")
            else:
                printers[name](part)
        print()
        print_targets(r["targets"])
        qq = r["quality"]
        print(f"\nload average at start {qq['load_average_start']}, at end {qq['load_average_end']}; "
              f"lowest CPU/wall of a full scenario run {C.fmt(qq['cpu_fraction_min'], 2)}"
              + ("  <- other processes competed for the CPU: timings are pessimistic"
                 if qq["disturbed"] else ""))
        print(f"\nbenchmarks took {r['total_wall_s']:.0f} s")

    C.emit(result, a.json, print_all, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
