"""The ``cubli-drake`` command line.

``--json`` prints exactly one JSON object on stdout; progress and logs go to stderr.
"""

import argparse
import contextlib
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Optional

from . import __version__


class CliError(ValueError):
    """A bad command-line value; the message names the flag and the value."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Python next runs (inside a simulation: at the next step)."""


def _int_flag(flag: str, low: int, high: Optional[int] = None, allowed: str = ""):
    """An argparse type: an integer in [low, high], refused with a message naming
    ``flag``, the value and ``allowed``."""
    allowed = allowed or (f"must be in {low}-{high}" if high is not None else f"must be at least {low}")

    def parse(value: str) -> int:
        try:
            n = int(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} {value!r}: not an integer") from None
        if n < low or (high is not None and n > high):
            raise argparse.ArgumentTypeError(f"{flag} {n}: {allowed}")
        return n

    return parse


_port = _int_flag("--port", 1, 65535)
_processes = _int_flag("--processes", 1, allowed="must be at least 1 (leave it out for all cores)")


def _finite_or_none(value):
    """``value`` with every NaN or infinity replaced by None (numpy scalars as the Python
    numbers they hold)."""
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    if type(value).__module__ == "numpy" and getattr(value, "shape", None) == ():
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value, **kwargs) -> str:
    """JSON that is always valid: NaN and infinities become null."""
    return json.dumps(_finite_or_none(value), allow_nan=False, **kwargs)


class OutputFolder:
    """The files of one run, all or none.  They are written into a temporary folder beside
    ``target`` (created now, so a folder that cannot be written is found before the run)
    and moved into ``target`` at ``commit``, with Ctrl-C and SIGTERM held off meanwhile.
    The files an earlier run of the same scenario (``prefix``) left there and this run did
    not write are removed then, so old and new results are never mixed.  Leaving the
    ``with`` block without a commit (an error, Ctrl-C) deletes the temporary folder."""

    def __init__(self, target, prefix: str, flag: str = "--out"):
        self.target, self.prefix = Path(target), prefix
        if self.target.exists() and not self.target.is_dir():
            raise CliError(f"{flag} {str(self.target)!r}: exists and is not a folder")
        parent = self.target.absolute().parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.", suffix=".partial",
                                             dir=parent))
            umask = os.umask(0)
            os.umask(umask)
            self.tmp.chmod(0o777 & ~umask)  # a new folder's usual mode, not mkdtemp's 0700
        except OSError as e:
            raise CliError(f"{flag} {str(self.target)!r}: cannot write in {str(parent)!r}: "
                           f"{e.strerror or e}") from None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        shutil.rmtree(self.tmp, ignore_errors=True)
        return False

    def path(self, name: str) -> Path:
        """Where to write ``name`` now."""
        return self.tmp / name

    def final(self, name: str) -> Path:
        """Where ``name`` will be after the commit."""
        return self.target / name

    def commit(self) -> None:
        signals = {signal.SIGINT, signal.SIGTERM}
        old = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
        try:
            new = {p.name for p in self.tmp.iterdir()}
            if not self.target.exists():
                os.replace(self.tmp, self.target)
                return
            for p in self.target.iterdir():
                stale = p.name.startswith(self.prefix + ".") or p.name.startswith(self.prefix + "_")
                if stale and p.is_file() and p.name not in new:
                    p.unlink()
            for name in new:
                os.replace(self.tmp / name, self.target / name)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _robot_arg(value: str) -> str:
    return value  # resolved (and validated, with a named error) by load_robot


def _sensor_list(value: str) -> tuple:
    """``--sensors imu,encoder`` -> ("imu", "encoder"); unknown names are refused here,
    by the analysis's own check."""
    from .analysis.linear import SENSOR_SETS, AnalysisError, expand_sensors

    names = tuple(v.strip() for v in value.split(",") if v.strip())
    try:
        if not names:
            raise AnalysisError(f"no sensor named; choose from {sorted(SENSOR_SETS)}")
        expand_sensors(names)
    except AnalysisError as e:
        raise argparse.ArgumentTypeError(f"--sensors {value!r}: {e}") from None
    return names


def scenario_path(value: str) -> Path:
    """A scenario file by path, or a shipped scenario by name (``cube1d_jump_balance``)."""
    from .scenario.schema import ScenarioError, diagrams_dir

    path = Path(value)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return path
    shipped = diagrams_dir() / f"{value}.yaml"
    if shipped.exists():
        return shipped
    names = sorted(p.stem for p in diagrams_dir().glob("*.yaml"))
    raise ScenarioError(f"scenario {value!r}: no such file, and not a shipped scenario "
                        f"({', '.join(names)})")


def load(args):
    """The scenario of ``args.scenario`` with the ``--set`` (and ``--duration``) overrides,
    validated like the file."""
    from .scenario.schema import load_scenario

    overrides = list(getattr(args, "set", None) or [])
    if getattr(args, "duration", None) is not None:
        overrides.append(f"duration={args.duration!r}")
    return load_scenario(scenario_path(args.scenario), overrides)


def cmd_list(args) -> int:
    from .model.plant import EQUILIBRIA
    from .model.robot import ROBOT_IDS, load_robot
    from .scenario.schema import diagrams_dir

    robots = {rid: load_robot(rid).description for rid in ROBOT_IDS}
    diagrams = diagrams_dir()
    scenarios = sorted(p.stem for p in diagrams.glob("*.yaml")) if diagrams.exists() else []
    if args.json:
        print(dumps({"robots": robots, "pivots": EQUILIBRIA, "scenarios": scenarios,
                          "scenarios_dir": str(diagrams)}))
        return 0
    print("robots:")
    for rid, text in robots.items():
        print(f"  {rid:<10} {text}")
    print("pivots and their equilibria:")
    for pivot, names in EQUILIBRIA.items():
        print(f"  {pivot:<10} {', '.join(names)}")
    if not scenarios:
        print(f"scenarios: none in {diagrams}")
    else:
        print(f"scenarios (run one by name, e.g. `cubli-drake simulate {scenarios[0]}`; "
              f"files in {diagrams}):")
    for name in scenarios:
        print(f"  {name}")
    return 0


def cmd_analyze(args) -> int:
    from .analysis.linear import linearize, summary
    from .model.robot import load_robot

    if args.scenario is not None:
        return _analyze_scenario(args)
    missing = [f"--{n}" for n in ("robot", "pivot", "equilibrium") if getattr(args, n) is None]
    if missing:
        raise ValueError(f"analyze needs {', '.join(missing)} (or a scenario file with --closed-loop)")
    start = time.perf_counter()
    lin = linearize(
        load_robot(args.robot),
        args.pivot,
        args.equilibrium,
        time_step=args.time_step,
        joint_damping=not args.no_damping,
        sensors=args.sensors,
    )
    out = summary(lin)
    if args.gramian_horizon is not None:
        from .analysis.linear import gramian_summary

        from .analysis.linear import controllability_gramian

        W = controllability_gramian(lin.A, lin.B, args.gramian_horizon, lin.time_step)
        out["controllability_gramian"] = gramian_summary(W, args.gramian_horizon, lin.state_names)
    if args.discretize is not None:
        from .analysis.linear import discretization_summary

        out["discretization"] = discretization_summary(lin.discretize(args.discretize))
    out["wall_time_s"] = time.perf_counter() - start
    if args.json:
        print(dumps(out))
        return 0
    kind = "continuous" if lin.time_step == 0 else f"discrete, h = {lin.time_step} s"
    print(f"{out['robot']} on pivot '{out['pivot']}' at '{out['equilibrium']}' ({kind})")
    print(f"  state dimension      {out['state_dim']}")
    print(f"  controllability rank {out['controllability_rank']}")
    print("  open-loop eigenvalues (1/s):")
    for re_, im in out["open_loop_eigenvalues"]:
        print(f"    {re_:+12.6f} {im:+12.6f}j")
    print("  PBH test per eigenvalue (rank [sI - A, B]):")
    for p in out["pbh"]:
        verdict = "controllable" if p["controllable"] else f"UNCONTROLLABLE (deficiency {p['deficiency']})"
        print(f"    s = {p['eigenvalue'][0]:+12.6f}{p['eigenvalue'][1]:+.6f}j  x{p['multiplicity']}  "
              f"rank {p['pbh_rank']}  sigma_min {p['sigma_min']:.1e}  {verdict}")
    if out["uncontrollable_modes"]:
        print("  uncontrollable modes (Kalman decomposition):")
        for m in out["uncontrollable_modes"]:
            print(f"    s = {m['eigenvalue'][0]:+.6f}{m['eigenvalue'][1]:+.6f}j  "
                  f"mostly {', '.join(m.get('dominant_states', []))}")
    if "observability_rank" in out:
        print(f"  observability rank   {out['observability_rank']} with {', '.join(out['sensors'])}")
        for m in out["unobservable_modes"]:
            print(f"    unobservable s = {m['eigenvalue'][0]:+.6f}{m['eigenvalue'][1]:+.6f}j  "
                  f"mostly {', '.join(m.get('dominant_states', []))}")
    if "controllability_gramian" in out:
        g = out["controllability_gramian"]
        print(f"  controllability Gramian over {g['horizon']} s: eigenvalues "
              f"{', '.join(f'{e:.4g}' for e in g['eigenvalues'])}; most controllable "
              f"{', '.join(g['most_controllable'])}")
    if "discretization" in out:
        d = out["discretization"]
        print(f"  zero-order hold at {d['period']} s: A_d =")
        for row in d["A_d"]:
            print("    " + " ".join(f"{v:+11.5g}" for v in row))
        print("  B_d =")
        for row in d["B_d"]:
            print("    " + " ".join(f"{v:+11.5g}" for v in row))
    return 0


def _analyze_scenario(args) -> int:
    """``analyze diagrams/X.yaml --closed-loop``: the scenario's controller closing the
    loop on Drake's linearization, continuous and sampled at the controller period."""
    if not args.closed_loop:
        raise ValueError("analyze SCENARIO needs --closed-loop (the open-loop analysis takes --robot)")
    from .analysis.closed_loop import closed_loop_analysis

    start = time.perf_counter()
    scenario = load(args)
    out = closed_loop_analysis(scenario).summary()
    if args.roa:
        from .analysis.roa import roa_analysis

        out.update(roa_analysis(scenario).summary())
    out["wall_time_s"] = time.perf_counter() - start
    if args.json:
        print(dumps(out))
        return 0
    print(f"closed loop of {args.scenario}: {'STABLE' if out['stable'] else 'NOT STABLE'}")
    print("  continuous closed-loop eigenvalues (1/s):")
    for re_, im in out["closed_loop_eigenvalues"]:
        print(f"    {re_:+12.5f} {im:+12.5f}j")
    for m in out.get("marginal_modes", []):
        print(f"  marginal: {m}")
    for m in out.get("margins", []):
        print(f"  margins: {m}")
    print(f"  note: {out.get('note', '')}")
    if args.roa:
        cert = out.get("roa_certified_deg")
        print("  region of attraction (initial tilt at rest):")
        print(f"    certified  {'-' if cert is None else f'{cert:.2f} deg'}"
              + (f"  ({out['certificate_note']})" if cert is None else ""))
        emp = out.get("roa_empirical_deg")
        if emp is not None:
            fail = out.get("empirical_first_failure_deg")
            print(f"    empirical  {emp:.2f} deg recovered, first failure "
                  f"{'-' if fail is None else f'{fail:.2f} deg'} ({out.get('empirical_runs')} runs)"
                  + ("; bounded by the controller's fall cut-off" if out.get("empirical_limited_by_fall_limit") else ""))
        for name, d in (out.get("empirical_directions") or {}).items():
            print(f"    toward {name:<5} tilt {d['tilt_recovered_deg']:.2f} deg ({d['tilt_limited_by']}; "
                  f"{d['tilt_recovered_without_fall_latch_deg']:.2f} deg without the latch, floor at "
                  f"{d['floor_contact_deg']:.2f} deg), rate {d['rate_recovered_rad_s']:.2f} rad/s "
                  f"({d['rate_limited_by']})")
    return 0 if out["stable"] else 3


def _print_summary(summary: dict, as_json: bool) -> None:
    """A command's summary on stdout: one JSON line, or one ``key value`` row per entry."""
    if as_json:
        print(dumps(summary))
    else:
        for key, value in summary.items():
            print(f"  {key:<26} {value}")


def write_run(out, sd, result, meshcat) -> dict:
    """Write a finished run into the output folder ``out`` (before its commit): the logs
    (``.npz``), the figure, the Meshcat recording (with a Meshcat), the diagram that ran
    (``.dot``) and its wiring picture (``.svg``, one box per law: the same trajectory) and
    the summary with those files under ``files``; returns the summary."""
    import numpy as np

    from .scenario.builder import build
    from .scenario.wiring_picture import write_wiring_svg
    from .viz.figures import export_diagram_graphviz, plot_scenario

    name = sd.scenario.name
    summary = result.summary()
    np.savez_compressed(out.path(f"{name}_logs.npz"), time_s=result.times,
                        tilt_rad=result.tilt, wheel_speed_rad_per_s=result.wheel_speed,
                        torque_Nm=result.torque, plant_state=result.states)
    files = {"logs": f"{name}_logs.npz"}
    plot_scenario(result, out.path(f"{name}.png"))
    files["figure"] = f"{name}.png"
    if meshcat is not None:
        _write_recording(meshcat, out.path(f"{name}.html"))
        files["recording"] = f"{name}.html"
    export_diagram_graphviz(sd.diagram, out.path(f"{name}_diagram.dot"))
    files["diagram"] = f"{name}_diagram.dot"
    write_wiring_svg(build(sd.scenario, form="laws"), out.path(f"{name}_diagram.svg"))
    files["diagram_svg"] = f"{name}_diagram.svg"
    summary["files"] = {key: str(out.final(f)) for key, f in files.items()}
    out.path(f"{name}_summary.json").write_text(dumps(summary, indent=2))
    return summary


def cmd_simulate(args) -> int:
    from .scenario.builder import DEFAULT_LOGS, build
    from .scenario.run import run_diagram
    from .viz.figures import figure_logs

    scenario = load(args)
    name = scenario.name
    with (OutputFolder(args.out, name) if args.out else contextlib.nullcontext()) as out:
        meshcat = _start_meshcat(args) if args.meshcat else None
        logs = DEFAULT_LOGS + figure_logs(scenario) if out is not None else DEFAULT_LOGS
        sd = build(scenario, meshcat, form=args.form, logs=logs)
        result = run_diagram(sd, meshcat=meshcat, progress=not args.quiet)
        if out is not None:
            summary = write_run(out, sd, result, meshcat)
            out.commit()
            print(f"[simulate] logs written to {out.target}", file=sys.stderr)
        else:
            summary = result.summary()
    _print_summary(summary, args.json)
    return 0


def cmd_sysid(args) -> int:
    """Paper 001 section IV on the scenario's edge-balancing loop (cubli_drake.analysis.sysid)."""
    from .analysis.sysid import run_sysid

    kwargs = dict(realizations=2, periods=3) if args.quick else {}
    scenario = load(args)
    with (OutputFolder(args.out, "sysid") if args.out else contextlib.nullcontext()) as folder:
        result = run_sysid(scenario, workers=args.processes or os.cpu_count() or 1,
                           progress=not args.quiet, **kwargs)
        out = result.summary()
        if folder is not None:
            from .analysis.sysid import plot_bode

            plot_bode(result, folder.path("sysid_bode.png"))
            folder.commit()
            out["figure"] = str(folder.final("sysid_bode.png"))
    if args.json:
        print(dumps(out))
        return 0
    print(f"identified on {args.scenario} (SNR {out['snr_db']}):")
    for name, p in out["parameters"].items():
        tag = " (fixed: sets the scale)" if p.get("fixed") else f"  error {100 * p['rel_error']:+.2f} %"
        print(f"  {name:<8} {p['identified']:.6g} (plant {p['true']:.6g}){tag}")
    print(f"  residual white: {out['residual_white']}")
    return 0


def cmd_sweep(args) -> int:
    from .experiments.sweep import jump_threshold

    result = jump_threshold(args.robot, args.brake, processes=args.processes,
                            progress=not args.quiet, scheduler=args.scheduler)
    out = result.summary()
    if args.json:
        print(dumps(out))
        return 0
    lo, hi = out["threshold_bracket_rpm"]
    print(f"jump threshold of {out['robot']} with the {out['brake']} brake: "
          f"{out['threshold_rpm']:.1f} rpm (between {lo:.1f} and {hi:.1f}; eq. 23 from the plant: "
          f"{out['eq23_threshold_rpm']:.1f} rpm, {100 * out['relative_difference']:+.2f} %)")
    print(f"  {'wheel speed rpm':>16} {'highest tilt deg':>17}  upright?")
    for r in out["runs"]:
        print(f"  {r['speed_rpm']:>16.1f} {r['max_tilt_deg']:>17.2f}  {'yes' if r['reached_upright'] else 'no'}")
    return 0


def cmd_robustness(args) -> int:
    """The scenario over sampled plant uncertainty (cubli_drake.experiments.robustness)."""
    from .experiments.robustness import robustness, robustness_table

    scenario = load(args)
    result = robustness(scenario, samples=args.samples, seed=args.seed, processes=args.processes,
                        scheduler=args.scheduler, progress=not args.quiet)
    out = result.summary()
    if args.out:
        with OutputFolder(args.out, f"{scenario.name}_robustness") as folder:
            folder.path(f"{scenario.name}_robustness.json").write_text(dumps(out, indent=1))
            folder.commit()
            out["file"] = str(folder.final(f"{scenario.name}_robustness.json"))
    print(dumps(out) if args.json else robustness_table(out))
    return 0


def cmd_demo(args) -> int:
    """The main job: cube1d jumps up from lying and balances (paper 000), headless-safe."""
    from .scenario.builder import DEFAULT_LOGS, build
    from .scenario.run import run_diagram
    from .viz.figures import figure_logs

    args.scenario = args.scenario or "cube1d_jump_balance"
    scenario = load(args)
    name = scenario.name
    with OutputFolder(args.out, name) as out:
        meshcat = None if args.no_meshcat else _start_meshcat(args)
        sd = build(scenario, meshcat, logs=DEFAULT_LOGS + figure_logs(scenario))
        result = run_diagram(sd, meshcat=meshcat, progress=not args.json)
        summary = write_run(out, sd, result, meshcat)
        files = summary["files"]
        out.commit()
    if args.json:
        print(dumps(summary))
        return 0
    print(f"\n{scenario.description}")
    print(f"  {'mode':<10} {'from t [s]':>10}")
    for m in summary.get("modes", []):
        print(f"  {m['mode']:<10} {m['t_s']:>10.3f}")
    rows = [("jumped", summary.get("jumped")), ("balanced", summary["balanced"]),
            ("final tilt [deg]", f"{summary['final_tilt_deg']:.3f}"),
            ("balanced from [s]", summary["time_to_balance_s"]),
            ("max wheel speed [rpm]", f"{summary['max_wheel_speed_rpm']:.0f}"),
            ("AHRS tilt error [deg RMS]", f"{summary.get('estimator_rms_error_deg', float('nan')):.3f}"),
            ("realtime factor", f"{summary['realtime_factor']:.1f}")]
    for name, value in rows:
        print(f"  {name:<26} {value}")
    for name, path in files.items():
        print(f"  {name:<26} {path}")
    return 0 if summary["balanced"] else 1


def _positive_seconds(value: str) -> float:
    """``--duration``: a positive, finite number of seconds."""
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--duration {value!r}: not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"--duration {value!r}: must be a positive number of seconds")
    return v


def cmd_play(args) -> int:
    """A scenario live in Meshcat until Stop, --duration or Ctrl-C (scenario.play)."""
    from .scenario.play import PlaySession

    scenario = load(args)
    meshcat = _start_meshcat(args)
    session = PlaySession(scenario, meshcat)
    print(f"[play] {scenario.name}: open {meshcat.web_url()}; buttons Push (Space), Reset (R), "
          f"Stop (Escape){', Jump (J)' if session.sd.supervisor is not None else ''}; "
          "Ctrl-C here also stops", file=sys.stderr, flush=True)
    session.run(args.play_duration, realtime=True)
    summary = {"scenario": scenario.name, "played_s": session.played, "pushes": session.push_count,
               "gains": dict(zip(session.sd.controller.gain_names(), session.gains.tolist())),
               **session.readout()}
    _print_summary(summary, args.json)
    return 0


def _resolve_host(host: str, timeout: float = 5.0) -> None:
    """Refuse a --host that does not resolve within ``timeout`` seconds (the resolver's
    own wait can be minutes)."""
    if host in ("localhost", "127.0.0.1", "::1", "0.0.0.0", "*", ""):
        return
    import socket

    result = {}

    def look_up():
        try:
            socket.getaddrinfo(host, None)
            result["ok"] = True
        except OSError as e:
            result["error"] = e.strerror or str(e)

    t = threading.Thread(target=look_up, daemon=True)
    t.start()
    t.join(timeout)
    if "ok" not in result:
        raise CliError(f"--host {host!r}: cannot be resolved "
                       f"({result.get('error', f'no answer in {timeout:g} s')})")


def _start_meshcat(args):
    from .viz.meshcat import start_meshcat

    _resolve_host(args.host)
    try:
        meshcat = start_meshcat(args.host, args.port)  # localhost unless --host says otherwise
    except RuntimeError as e:
        raise CliError(f"Meshcat on --host {args.host!r} --port {args.port}: {e}") from None
    print(f"[meshcat] {meshcat.web_url()}", file=sys.stderr, flush=True)
    return meshcat


def _write_recording(meshcat, path: Path) -> Path:
    from .viz.meshcat import write_recording

    write_recording(meshcat, path)
    print(f"[meshcat] recording written to {path}", file=sys.stderr, flush=True)
    return path


def _meshcat_address_args(s) -> None:
    s.add_argument("--host", default="localhost", help="Meshcat host (default localhost)")
    s.add_argument("--port", type=_port, default=None, help="Meshcat port (1-65535)")


def _quiet_arg(s) -> None:
    s.add_argument("--quiet", action="store_true",
                   help="no progress bar (one is drawn on stderr only when it is a terminal)")


def _scenario_args(s, help_text: str) -> None:
    s.add_argument("scenario", help=help_text + " (a YAML path, or a shipped scenario's name)")
    s.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a scenario value, validated like the file "
                        "(e.g. controller.period=0.01, initial.tilt_deg=8); repeatable")


def build_parser() -> argparse.ArgumentParser:
    from .model.plant import EQUILIBRIA, PIVOTS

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

    s = sub.add_parser("analyze", help="linearize the plant at an equilibrium, or a scenario's closed loop")
    s.add_argument("scenario", nargs="?", default=None,
                   help="a scenario file or shipped scenario name (with --closed-loop)")
    s.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a scenario value (with a scenario)")
    s.add_argument("--closed-loop", action="store_true", help="the scenario's controller on the linearized plant")
    s.add_argument("--roa", action="store_true", help="with --closed-loop: the region of attraction too")
    s.add_argument("--robot", type=_robot_arg,
                   help="cube1d, cubli_usp, cubli_eth, or a path to a robot spec/URDF")
    s.add_argument("--pivot", choices=PIVOTS)
    s.add_argument("--equilibrium", choices=all_equilibria)
    s.add_argument("--time-step", type=float, default=None,
                   help="plant time step [s]; default continuous (discrete for hinge lying)")
    s.add_argument("--no-damping", action="store_true",
                   help="drop the spec's pivot and wheel viscous friction")
    s.add_argument("--sensors", type=_sensor_list, default=(),
                   help="observability with these sensors, comma separated: "
                        "accelerometer, gyroscope, imu, encoder_angle, encoder_speed, encoder")
    s.add_argument("--gramian-horizon", type=float, default=None, metavar="T",
                   help="finite-horizon controllability Gramian over T seconds")
    s.add_argument("--discretize", type=float, default=None, metavar="H",
                   help="zero-order-hold discretization at period H seconds (e.g. 0.005)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_analyze)

    s = sub.add_parser("simulate", help="run a scenario (diagrams/*.yaml)")
    _scenario_args(s, "the scenario")
    s.add_argument("--form", choices=["board", "laws"], default="board",
                   help="one board per rate (default) or one LeafSystem per law")
    s.add_argument("--duration", type=float, default=None, help="override the duration [s]")
    s.add_argument("--meshcat", action="store_true", help="show it in Meshcat")
    _meshcat_address_args(s)
    s.add_argument("--out", default=None, help="folder for logs (npz), summary and recording")
    _quiet_arg(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("play", help="a scenario live in Meshcat: push it, retune it, reset it")
    _scenario_args(s, "a balancing or jump scenario")
    s.add_argument("--duration", dest="play_duration", type=_positive_seconds, default=None, metavar="SECONDS",
                   help="stop after this many seconds (default: until Stop or Ctrl-C)")
    _meshcat_address_args(s)
    s.add_argument("--json", action="store_true", help="the final readout as one JSON object")
    s.set_defaults(func=cmd_play)

    s = sub.add_parser("sysid", help="multisine identification of the edge model (paper 001 IV)")
    _scenario_args(s, "an edge-balancing scenario, e.g. cubli_eth_edge_sysid")
    s.add_argument("--quick", action="store_true", help="2 realizations x 3 periods instead of 4 x 7")
    s.add_argument("--processes", type=_processes, default=None, help="worker processes (default: all cores)")
    s.add_argument("--out", default=None, help="folder for the Bode figure")
    _quiet_arg(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_sysid)

    s = sub.add_parser("sweep", help="parameter sweeps (jump-threshold)")
    s.add_argument("what", choices=["jump-threshold"])
    s.add_argument("--robot", default="cube1d", type=_robot_arg)
    s.add_argument("--brake", default="ideal", choices=["ideal", "modelled"])
    s.add_argument("--processes", type=_processes, default=None, help="worker processes (default: all cores)")
    s.add_argument("--scheduler", default=None, help="a Dask distributed scheduler address")
    s.add_argument("--progress", action="store_true",
                   help="kept for old scripts: the bar now shows whenever stderr is a terminal")
    _quiet_arg(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_sweep)

    s = sub.add_parser("robustness", help="a scenario over sampled plant uncertainty, the controller nominal")
    _scenario_args(s, "a balancing scenario")
    s.add_argument("--samples", type=_int_flag("--samples", 1), default=50, help="perturbed runs (default 50)")
    s.add_argument("--seed", type=_int_flag("--seed", 0, 2 ** 32 - 1), default=0, help="of the sampling (default 0)")
    s.add_argument("--processes", type=_processes, default=None, help="worker processes (default: all cores)")
    s.add_argument("--scheduler", default=None, help="a Dask distributed scheduler address")
    s.add_argument("--out", default=None, help="folder for the JSON result")
    s.add_argument("--json", action="store_true")
    _quiet_arg(s)
    s.set_defaults(func=cmd_robustness)

    s = sub.add_parser("demo", help="the main job: cube1d jumps up and balances")
    s.add_argument("scenario", nargs="?", default=None, help="another scenario (file or name)")
    s.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a scenario value")
    s.add_argument("--duration", type=float, default=None, help="override the duration [s]")
    s.add_argument("--no-meshcat", action="store_true", help="skip Meshcat and the recording")
    _meshcat_address_args(s)
    s.add_argument("--out", default="out/demo", help="folder for the recording and figures")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_demo)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .analysis.linear import AnalysisError
    from .model.plant import PlantConfigError
    from .model.robot import RobotSpecError

    def terminate(signum, frame):
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        return args.func(args)
    except (RobotSpecError, PlantConfigError, AnalysisError, ValueError, RuntimeError) as e:
        print(f"cubli-drake {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        print(f"cubli-drake {args.command}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        from .scenario.run import RunInterrupted

        at = f" at t = {e.time:.3f} s" if isinstance(e, RunInterrupted) else ""
        cause = e.cause if isinstance(e, RunInterrupted) else e
        what = "terminated" if isinstance(cause, Terminated) else "interrupted"
        print(f"\ncubli-drake {args.command}: {what}{at}; nothing written", file=sys.stderr)
        return 143 if what == "terminated" else 130
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
