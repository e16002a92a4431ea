"""The ``cubli-drake`` command line.

``--json`` prints exactly one JSON object on stdout; progress and logs go to stderr.
"""

import argparse
import json
import sys
import time
from pathlib import Path

from . import __version__


def _robot_arg(value: str) -> str:
    return value  # resolved (and validated, with a named error) by load_robot


def cmd_list(args) -> int:
    from .robots import ROBOT_IDS, load_robot
    from .plant import EQUILIBRIA

    robots = {rid: load_robot(rid).description for rid in ROBOT_IDS}
    from .scenario import diagrams_dir

    diagrams = diagrams_dir()
    scenarios = sorted(p.name for p in diagrams.glob("*.yaml")) if diagrams.exists() else []
    if args.json:
        print(json.dumps({"robots": robots, "pivots": EQUILIBRIA, "scenarios": scenarios}))
        return 0
    print("robots:")
    for rid, text in robots.items():
        print(f"  {rid:<10} {text}")
    print("pivots and their equilibria:")
    for pivot, names in EQUILIBRIA.items():
        print(f"  {pivot:<10} {', '.join(names)}")
    print("scenarios:" + ("" if scenarios else " (none yet)"))
    for name in scenarios:
        print(f"  diagrams/{name}")
    return 0


def cmd_analyze(args) -> int:
    from .analysis import linearize

    start = time.perf_counter()
    lin = linearize(
        args.robot,
        args.pivot,
        args.equilibrium,
        time_step=args.time_step,
        joint_damping=not args.no_damping,
    )
    out = lin.summary()
    out["wall_time_s"] = time.perf_counter() - start
    if args.json:
        print(json.dumps(out))
        return 0
    kind = "continuous" if lin.time_step == 0 else f"discrete, h = {lin.time_step} s"
    print(f"{out['robot']} on pivot '{out['pivot']}' at '{out['equilibrium']}' ({kind})")
    print(f"  state dimension      {out['state_dim']}")
    print(f"  controllability rank {out['controllability_rank']}")
    print("  open-loop eigenvalues (1/s):")
    for re_, im in out["open_loop_eigenvalues"]:
        print(f"    {re_:+12.6f} {im:+12.6f}j")
    if out["uncontrollable_modes"]:
        print("  uncontrollable modes (PBH):")
        for m in out["uncontrollable_modes"]:
            print(f"    s = {m['eigenvalue'][0]:+.6f}{m['eigenvalue'][1]:+.6f}j  "
                  f"mostly {', '.join(m.get('dominant_states', []))}")
    return 0


def cmd_simulate(args) -> int:
    import numpy as np

    from .scenario import load_scenario
    from .simulate import simulate

    scenario = load_scenario(args.scenario)
    if args.duration is not None:
        scenario.duration = args.duration
    meshcat = _start_meshcat(args) if args.meshcat else None
    result = simulate(scenario, meshcat=meshcat, progress=not args.quiet)
    summary = result.summary()
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out / f"{scenario.name}_logs.npz", time_s=result.times,
                            tilt_rad=result.tilt, wheel_speed_rad_per_s=result.wheel_speed,
                            torque_Nm=result.torque, plant_state=result.states)
        (out / f"{scenario.name}_summary.json").write_text(json.dumps(summary, indent=2))
        if meshcat is not None:
            _write_recording(meshcat, out / f"{scenario.name}.html")
        print(f"[simulate] logs written to {out}", file=sys.stderr)
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            print(f"  {key:<26} {value}")
    return 0


def cmd_demo(args) -> int:
    from .drop import print_drop_table, simulate_drop
    from .robots import ROBOT_IDS

    meshcat = _start_meshcat(args) if args.meshcat else None
    results = []
    for rid in ROBOT_IDS:
        print(f"[demo] dropping {rid} from {args.height} m ...", file=sys.stderr, flush=True)
        results.append(
            simulate_drop(rid, height=args.height, seed=args.seed, duration=args.duration,
                          meshcat=meshcat)
        )
        if meshcat is not None and args.out:
            _write_recording(meshcat, Path(args.out) / f"drop_{rid}.html")
            meshcat.Delete()
    if args.json:
        print(json.dumps({"drops": [r.summary() for r in results]}))
    else:
        print("Each robot dropped with its motors off onto the floor (free pivot, 1 ms SAP):")
        print_drop_table(results)
    return 0


def _start_meshcat(args):
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.host = args.host  # Drake's default binds every interface; we do not
    if args.port:
        params.port = args.port
    meshcat = Meshcat(params)
    print(f"[meshcat] {meshcat.web_url()}", file=sys.stderr, flush=True)
    return meshcat


def _write_recording(meshcat, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(meshcat.StaticHtml())
    print(f"[meshcat] recording written to {path}", file=sys.stderr, flush=True)


def build_parser() -> argparse.ArgumentParser:
    from .plant import EQUILIBRIA, PIVOTS

    all_equilibria = sorted({e for names in EQUILIBRIA.values() for e in names})
    p = argparse.ArgumentParser(
        prog="cubli-drake",
        description="Simulate, control and analyse reaction-wheel cube robots on Drake.",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("list", help="robots, pivot modes and scenarios")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_list)

    s = sub.add_parser("analyze", help="linearize the plant at an equilibrium")
    s.add_argument("--robot", required=True, type=_robot_arg,
                   help="cube1d, cubli_usp, cubli_eth, or a path to a robot spec/URDF")
    s.add_argument("--pivot", required=True, choices=PIVOTS)
    s.add_argument("--equilibrium", required=True, choices=all_equilibria)
    s.add_argument("--time-step", type=float, default=None,
                   help="plant time step [s]; default continuous (discrete for hinge lying)")
    s.add_argument("--no-damping", action="store_true",
                   help="drop the spec's pivot and wheel viscous friction")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_analyze)

    s = sub.add_parser("simulate", help="run a scenario file (diagrams/*.yaml)")
    s.add_argument("scenario", help="path to a scenario YAML file")
    s.add_argument("--duration", type=float, default=None, help="override the duration [s]")
    s.add_argument("--meshcat", action="store_true", help="show it in Meshcat")
    s.add_argument("--host", default="localhost", help="Meshcat host (default localhost)")
    s.add_argument("--port", type=int, default=None, help="Meshcat port")
    s.add_argument("--out", default=None, help="folder for logs (npz), summary and recording")
    s.add_argument("--quiet", action="store_true", help="no progress on stderr")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("demo", help="the main demonstration (for now: each robot dropped)")
    s.add_argument("--height", type=float, default=0.30, help="drop height [m]")
    s.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    s.add_argument("--seed", type=int, default=0, help="seed of the random orientation")
    s.add_argument("--meshcat", action="store_true", help="show it in Meshcat")
    s.add_argument("--host", default="localhost", help="Meshcat host (default localhost)")
    s.add_argument("--port", type=int, default=None, help="Meshcat port")
    s.add_argument("--out", default=None, help="folder for Meshcat HTML recordings")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_demo)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .analysis import AnalysisError
    from .plant import PlantConfigError
    from .robots import RobotSpecError

    try:
        return args.func(args)
    except (RobotSpecError, PlantConfigError, AnalysisError, ValueError, RuntimeError) as e:
        print(f"cubli-drake {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
