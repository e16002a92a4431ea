"""Paper 001 Fig. 2 in one run, over 20 noise seeds and +-5 % plant perturbations.

    python benchmarks/face_to_corner_robustness.py [--runs 20] [--spread 0.05]
        [--processes N | --scheduler tcp://host:8786] [--json]

Each run is ``diagrams/cubli_eth_face_to_corner.yaml`` with ``random_seed = k`` and the
plant's masses, inertias and brake friction torque each scaled by a factor drawn from
U[1 - spread, 1 + spread] (``cubli_drake.experiments.face_to_corner.robustness``); the
designs keep the nominal robot.  Prints the table and the success rate of the whole
chain (face -> edge -> corner, ending balanced on the corner).  Results recorded under
``benchmarks/results/`` and in ``docs/paper-notes.md``.
"""

import argparse
import json
from dataclasses import asdict

import _common  # noqa: F401  (the checkout on the path)

from cubli_drake.experiments.face_to_corner import robustness, table


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--spread", type=float, default=0.05)
    p.add_argument("--processes", type=int, default=None)
    p.add_argument("--scheduler", default=None)
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    runs = robustness(a.runs, a.spread, processes=a.processes, scheduler=a.scheduler, progress=True)
    if a.json:
        ok = sum(r.success for r in runs)
        print(json.dumps({"runs": [asdict(r) | {"success": r.success} for r in runs],
                          "success_rate": ok / len(runs), "spread": a.spread}, indent=1))
    else:
        print(table(runs))


if __name__ == "__main__":
    main()
