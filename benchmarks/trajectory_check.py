"""Behaviour check across commits: every shipped scenario's summary and logged trajectory.

Run it on two commits and compare::

    python benchmarks/trajectory_check.py capture OUT_A     # in checkout A's environment
    python benchmarks/trajectory_check.py capture OUT_B     # in checkout B's environment
    python benchmarks/trajectory_check.py compare OUT_A OUT_B

``capture`` runs each shipped scenario (``diagrams/*.yaml`` of the installed package)
once per block form the installed code offers (this code: ``board`` and ``laws``; before
the laws existed: the compiled twins ``default`` and the all-Python ``python``) and
writes every logged signal and the summary.  ``compare`` prints, per scenario, form pair
and signal, the largest absolute difference, and per summary key whether it is equal.
"""

import json
import sys
from pathlib import Path

import numpy as np

VOLATILE = {"wall_time_s", "realtime_factor"}


def _runner():
    """(scenario files, {form: run(path) -> (summary, logs)}) of the installed code."""
    try:  # the layered package: one run function, two block forms
        from cubli_drake.scenario.run import run
        from cubli_drake.scenario.schema import diagrams_dir, load_scenario

        def make(form):
            def go(path):
                r = run(load_scenario(path), form=form)
                return r.summary(), r.logs
            return go

        return sorted(diagrams_dir().glob("*.yaml")), {"board": make("board"), "laws": make("laws")}
    except ImportError:  # before: simulate(cpp_blocks=...)
        from cubli_drake.scenario import diagrams_dir, load_scenario
        from cubli_drake.simulate import simulate

        def make_old(cpp):
            def go(path):
                r = simulate(load_scenario(path), cpp_blocks=cpp)
                return r.summary(), r.logs
            return go

        return sorted(diagrams_dir().glob("*.yaml")), {"default": make_old(True), "python": make_old(False)}


def capture(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    files, forms = _runner()
    for path in files:
        for form, go in forms.items():
            summary, logs = go(path)
            summary = {k: v for k, v in summary.items() if k not in VOLATILE}
            np.savez(out / f"{path.stem}__{form}.npz", **logs)
            (out / f"{path.stem}__{form}.json").write_text(json.dumps(summary, indent=1, default=str))
            print(f"{path.stem:<24} {form:<8} balanced={summary.get('balanced')} "
                  f"final_tilt_deg={summary.get('final_tilt_deg')}", flush=True)


def _summary_diff(a: dict, b: dict):
    out = []
    for k in sorted(set(a) | set(b)):
        if k in VOLATILE:
            continue
        if a.get(k) != b.get(k):
            out.append(k)
    return out


def compare(a: Path, b: Path) -> int:
    worst = 0.0
    for fa in sorted(a.glob("*.npz")):
        stem, form_a = fa.stem.split("__")
        for fb in sorted(b.glob(f"{stem}__*.npz")):
            form_b = fb.stem.split("__")[1]
            la, lb = np.load(fa), np.load(fb)
            common = sorted(set(la.files) & set(lb.files))
            diffs = {}
            for k in common:
                x, y = la[k], lb[k]
                if x.shape != y.shape:
                    diffs[k] = f"shape {x.shape} vs {y.shape}"
                    continue
                d = float(np.max(np.abs(x - y))) if x.size else 0.0
                diffs[k] = d
                worst = max(worst, d if form_a == form_b or True else 0.0)
            sa = json.loads(fa.with_suffix(".json").read_text())
            sb = json.loads(fb.with_suffix(".json").read_text())
            keys = _summary_diff(sa, sb)
            max_d = max([v for v in diffs.values() if isinstance(v, float)] or [0.0])
            print(f"{stem:<24} {form_a:>7} vs {form_b:<7} max |diff| {max_d:.3g}  "
                  f"summary {'equal' if not keys else 'differs in ' + ', '.join(keys)}")
            for k, v in diffs.items():
                if not isinstance(v, float) or v > 0:
                    print(f"    {k:<24} {v if isinstance(v, str) else f'{v:.3g}'}")
            only = sorted(set(la.files) ^ set(lb.files))
            if only:
                print(f"    (signals in one only: {', '.join(only)})")
    return 0


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "capture":
        capture(Path(sys.argv[2]))
    elif len(sys.argv) >= 4 and sys.argv[1] == "compare":
        sys.exit(compare(Path(sys.argv[2]), Path(sys.argv[3])))
    else:
        print(__doc__)
        sys.exit(2)
