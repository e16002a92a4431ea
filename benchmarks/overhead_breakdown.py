"""What the parts of a scenario diagram cost per plant step: small controlled experiments.

Each experiment builds a small diagram from the package's own pieces (the plant as
``add_cube_plant`` adds it, the station of ``cubli_drake.station.make_station``, the
motor of ``station.drive.make_motor``, a scenario through the one builder) and Drake
primitives, runs it at the scenarios' 1 ms plant step, and reports microseconds per plant
step (median of ``--repeats``).  They back the profiler's reading with numbers that do not
depend on cProfile's overhead:

- ``framework``: the bare plant (cubli_usp on the ball pivot) with 50 extra unconnected
  leaf systems (C++ ``ConstantVectorSource``, and empty Python ``LeafSystem``s): what
  each system in a diagram costs the simulator on every step, even when it does nothing.
- ``board``: the same bare plant with one Board (``cubli_drake.systems.board``) running a
  trivial benchmark-only law at 5 ms (it holds its input: update x' = u, output y = x):
  fed by a constant source with its output unconnected, and with its output driving the
  plant's actuation (read at every plant step), in both forms (``Board`` and
  ``LawSystem``): what the adapter itself costs per plant step, apart from any law's work;
  against the same hold as a minimal hand-written Python LeafSystem (a periodic discrete
  update and a state output) and as Drake's C++ ``ZeroOrderHold``.
- ``applied_force``: a time-dependent generalized force on the plant, evaluated on every
  plant step: the station's own disturbance window (a C++ ``TrajectorySource``, the
  station built with one window against none, no motor, sensors or brakes) against a
  Python ``LeafSystem`` computing the same pulse from the time at each evaluation (a
  benchmark-only control, with an empty and a one-window list): what a Python system
  read at every plant step costs.
- ``motor``: the robot's motor model (``station.drive.make_motor``: a ``Multiplexer``
  of the command and the plant state and one ``SymbolicVectorSystem`` of the wheel
  torques) between a zero command and the plant, against a zero actuation source.
- ``controller``: cube1d balancing on its edge (diagrams/cube1d_edge_lqr.yaml, 5 deg, LQR
  at 5 ms, true state), built by the one builder with no loggers in its two forms
  (``board``: the TrueState and LQR laws on one Board; ``laws``: one LeafSystem each),
  against the same gain in C++ on the same station (``ZeroOrderHold`` on the plant state
  -> ``AffineSystem`` u = -K (x - x0) -> ``Saturation`` -> ``wheel_torque_command``).
- ``plant_contact``: the bare plant resting on its constraints (the hinge's joint limit,
  the ground) against the same plant away from them, for each discrete contact
  approximation Drake offers: what the plant itself costs in the jump and free-contact
  scenarios.
- ``numpy``: microseconds per call of small-vector numpy calls the laws could make at
  every tick, against plain-Python equivalents.

    python benchmarks/overhead_breakdown.py [--json] [--quick] [--repeats N]
"""

from __future__ import annotations

import argparse
import math
import time
import timeit
from typing import Callable, Dict, Optional

import numpy as np

import _common as C


def _time_sim(build: Callable, duration: float, setup: Optional[Callable] = None) -> Dict[str, object]:
    """us per 1 ms plant step of the diagram ``build()`` returns: (diagram, cube, extra);
    with ``extra`` a ScenarioDiagram, its own simulator (the scenario's initial state),
    else a plain Simulator from the plant's equilibrium (upright on the hinge, the corner
    on the ball)."""
    from pydrake.systems.analysis import Simulator

    from cubli_drake.model.plant import set_equilibrium
    from cubli_drake.scenario.builder import ScenarioDiagram

    diagram, cube, extra = build()
    if isinstance(extra, ScenarioDiagram):
        simulator = extra.simulator()
        context = simulator.get_mutable_context()
    else:
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        pc = cube.plant.GetMyMutableContextFromRoot(context)
        eq = "upright" if cube.config.pivot == "hinge" else "corner"
        set_equilibrium(cube, pc, eq)
        if setup:
            setup(diagram, cube, context, extra)
        simulator.Initialize()
    t0, c0 = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(duration)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    h = cube.plant.time_step()
    return {"us_per_step": wall / (duration / h) * 1e6, "cpu_fraction": cpu / wall,
            "context": context, "cube": cube, "systems": len(C.leaf_systems(diagram))}


def _compare(builds: Dict[str, Callable], duration: float, repeats: int,
             setup: Optional[Callable] = None) -> Dict[str, Dict[str, object]]:
    """``_time_sim`` of every variant, interleaved repeat by repeat (host noise hits all
    variants alike); per variant the spread of us/step and the last run."""
    runs: Dict[str, list] = {k: [] for k in builds}
    _time_sim(next(iter(builds.values())), min(duration, 0.5), setup)  # warm-up, not timed
    for _ in range(repeats):
        for k, b in builds.items():
            runs[k].append(_time_sim(b, duration, setup))
    out = {}
    for k, rs in runs.items():
        st = C.spread([r["us_per_step"] for r in rs])
        st["cpu_fraction_min"] = min(r["cpu_fraction"] for r in rs)
        st["last"] = rs[-1]
        out[k] = st
    return out


def _plant(robot: str, pivot: str):
    from pydrake.systems.framework import DiagramBuilder

    from cubli_drake.model.plant import PlantConfig, add_cube_plant
    from cubli_drake.model.robot import load_robot

    b = DiagramBuilder()
    cube = add_cube_plant(b, load_robot(robot), PlantConfig.of(pivot, time_step=1e-3))
    return b, cube


def _zero_actuation(b, cube):
    from pydrake.systems.primitives import ConstantVectorSource

    src = b.AddSystem(ConstantVectorSource(np.zeros(cube.plant.num_actuators())))
    b.Connect(src.get_output_port(), cube.plant.get_actuation_input_port())


def _strip(st: Dict[str, object]) -> Dict[str, object]:
    return {k: v for k, v in st.items() if k != "last"}


# ------------------------------------------------------------------------- experiments


def exp_framework(duration: float, repeats: int) -> Dict[str, object]:
    from pydrake.systems.framework import LeafSystem
    from pydrake.systems.primitives import ConstantVectorSource

    def build(extra: str, k: int = 50):
        def f():
            b, cube = _plant("cubli_usp", "ball")
            _zero_actuation(b, cube)
            for _ in range(k if extra else 0):
                b.AddSystem(ConstantVectorSource(np.zeros(3)) if extra == "cpp" else LeafSystem())
            return b.Build(), cube, None
        return f

    r = _compare({"": build(""), "cpp": build("cpp"), "python": build("python")}, duration, repeats)
    base, cpp, py = r[""], r["cpp"], r["python"]
    return {
        "bare_us_per_step": _strip(base),
        "plus_50_cpp_systems_us_per_step": _strip(cpp),
        "plus_50_python_systems_us_per_step": _strip(py),
        "us_per_system_per_step_cpp": (cpp["median"] - base["median"]) / 50,
        "us_per_system_per_step_python": (py["median"] - base["median"]) / 50,
    }


def _hold_law(n: int, period: float = 0.005):
    """A benchmark-only law that does (almost) nothing: x' = u, y = x."""
    from cubli_drake.laws.base import Law, ports

    class Hold(Law):
        def __init__(self):
            self.name, self.period = "hold", period
            self.inputs, self.outputs = ports(("u", n)), ports(("y", n))

        def initial_state(self):
            return np.zeros(n)

        def update(self, x, u, t):
            return u["u"]

        def output(self, x, u, t):
            return (x,)

    return Hold()


def _python_hold(n: int, period: float = 0.005):
    """A minimal Python LeafSystem doing what the hold law does: a periodic discrete update
    x' = u and a state output (no board, no law)."""
    from pydrake.systems.framework import LeafSystem

    class PythonHold(LeafSystem):
        def __init__(self):
            super().__init__()
            self._u = self.DeclareVectorInputPort("u", n)
            group = self.DeclareDiscreteState(n)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
            self.DeclareStateOutputPort("y", group)

        def _update(self, context, discrete_state):
            discrete_state.set_value(0, self._u.Eval(context))

    return PythonHold()


def exp_board(duration: float, repeats: int) -> Dict[str, object]:
    from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

    from cubli_drake.systems.board import Board, LawSystem

    def build(kind: str):
        def f():
            b, cube = _plant("cubli_usp", "ball")
            nu = cube.plant.num_actuators()
            if kind == "bare":
                _zero_actuation(b, cube)
                return b.Build(), cube, None
            src = b.AddSystem(ConstantVectorSource(np.zeros(nu)))
            if kind in ("cpp_zoh_connected", "python_leaf_connected"):
                hold = b.AddSystem(ZeroOrderHold(0.005, nu) if kind.startswith("cpp")
                                   else _python_hold(nu))
                b.Connect(src.get_output_port(), hold.get_input_port())
                b.Connect(hold.get_output_port(), cube.plant.get_actuation_input_port())
                return b.Build(), cube, None
            law = _hold_law(nu)
            if kind.startswith("laws"):
                system = b.AddSystem(LawSystem(law))
                u_in, y_out = system.GetInputPort("u"), system.GetOutputPort("y")
            else:
                system = b.AddSystem(Board("board_200hz", [(law, {"u": "zero"})]))
                u_in, y_out = system.GetInputPort("zero"), system.GetOutputPort("hold.y")
            b.Connect(src.get_output_port(), u_in)
            if kind.endswith("connected"):
                b.Connect(y_out, cube.plant.get_actuation_input_port())
            else:
                _zero_actuation(b, cube)
            return b.Build(), cube, None
        return f

    kinds = ("bare", "board_idle", "board_connected", "laws_idle", "laws_connected",
             "python_leaf_connected", "cpp_zoh_connected")
    r = {k: _strip(v) for k, v in _compare({k: build(k) for k in kinds}, duration, repeats).items()}
    base = r["bare"]["median"]
    return {"us_per_step": r, "cost_us_per_step": {k: r[k]["median"] - base for k in kinds[1:]}}


def _python_pulse(cube, windows):
    """A benchmark-only Python LeafSystem: the generalized force of ``windows`` (station
    ``Disturbance``s, ``applied_to: motors``) from the time, at every evaluation."""
    from pydrake.systems.framework import LeafSystem

    nv = cube.plant.num_velocities()
    rows = [j.velocity_start() for j in cube.wheel_joints]

    class PulseForce(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("generalized_force", nv, self._calc)

        def _calc(self, context, out):
            t = context.get_time()
            f = np.zeros(nv)
            for d in windows:
                if d.start <= t < d.start + d.duration:
                    for r, tau in zip(rows, d.torque):
                        f[r] += tau
            out.SetFromVector(f)

    return PulseForce()


def exp_applied_force(duration: float, repeats: int) -> Dict[str, object]:
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from cubli_drake.model.plant import PlantConfig
    from cubli_drake.model.robot import load_robot
    from cubli_drake.station.station import Disturbance, StationConfig, make_station

    pulse = Disturbance(start=1.0, duration=0.2, torque=[0.2, 0.2, 0.0], applied_to="motors")

    def build_station(kind: str):
        def f():
            station = make_station(load_robot("cubli_usp"), StationConfig(
                plant=PlantConfig.of("ball", time_step=1e-3), motor=False, imus=False,
                encoders=False, brakes=False, disturbances=[pulse] if kind == "station_pulse" else []))
            b = DiagramBuilder()
            b.AddSystem(station.diagram)
            cmd = station.GetInputPort("wheel_torque_command")
            zero = b.AddSystem(ConstantVectorSource(np.zeros(cmd.size())))
            b.Connect(zero.get_output_port(), cmd)
            return b.Build(), station.cube, None
        return f

    def build_python(kind: str):
        def f():
            b, cube = _plant("cubli_usp", "ball")
            _zero_actuation(b, cube)
            src = b.AddSystem(_python_pulse(cube, [pulse] if kind == "python_pulse" else []))
            b.Connect(src.get_output_port(), cube.plant.get_applied_generalized_force_input_port())
            return b.Build(), cube, None
        return f

    builds = {"none": lambda: _bare_ball(), "python_empty": build_python("python_empty"),
              "python_pulse": build_python("python_pulse"), "station_none": build_station("station_none"),
              "station_pulse": build_station("station_pulse")}
    out = {k: _strip(v) for k, v in _compare(builds, duration, repeats).items()}
    base = out["none"]["median"]
    return {"us_per_step": out,
            "python_cost_us_per_step": out["python_pulse"]["median"] - base,
            "station_cost_us_per_step": out["station_pulse"]["median"] - out["station_none"]["median"]}


def _bare_ball():
    b, cube = _plant("cubli_usp", "ball")
    _zero_actuation(b, cube)
    return b.Build(), cube, None


def exp_motor(duration: float, repeats: int) -> Dict[str, object]:
    from pydrake.systems.primitives import ConstantVectorSource

    from cubli_drake.model.robot import load_robot
    from cubli_drake.station.drive import make_motor

    out = {}
    for robot, pivot in (("cube1d", "hinge"), ("cubli_usp", "ball"), ("cubli_eth", "ball")):
        def build(with_motor: bool):
            def f():
                b, cube = _plant(robot, pivot)
                if with_motor:
                    m = make_motor(b, cube)
                    src = b.AddSystem(ConstantVectorSource(np.zeros(len(cube.wheel_joints))))
                    b.Connect(src.get_output_port(), m.command)
                else:
                    _zero_actuation(b, cube)
                return b.Build(), cube, None
            return f

        r = _compare({"bare": build(False), "motor": build(True)}, duration, repeats)
        base, motor = r["bare"], r["motor"]
        spec = load_robot(robot)
        f = spec.wheel_friction
        names = [f"{spec.motor.model} model",
                 "Coulomb/drag friction" if (f.coulomb or f.drag) else "no Coulomb/drag friction"]
        out[f"{robot}/{pivot}"] = {"bare_us_per_step": _strip(base), "motor_us_per_step": _strip(motor),
                                   "motor_cost_us_per_step": motor["median"] - base["median"],
                                   "motor": names}
    return out


def exp_controller(duration: float, repeats: int) -> Dict[str, object]:
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import AffineSystem, Saturation, ZeroOrderHold

    from cubli_drake.scenario.builder import build as build_scenario
    from cubli_drake.station.station import StationConfig, make_station

    name, tilt = "cube1d_edge_lqr", 5.0
    s = C.load(name, [f"initial.tilt_deg={tilt}", f"duration={duration}"])

    def scenario(form: str):
        def f():
            sd = build_scenario(s, form=form, logs=())
            return sd.diagram, sd.cube, sd
        return f

    def cpp():
        sd = build_scenario(s, logs=())  # the scenario's own gain, x0 and torque limit
        law = sd.controller
        design = law.design
        station = make_station(sd.spec, StationConfig(
            plant=s.plant, motor=True, imus=False, encoders=False, brakes=False))
        plant = station.cube.plant
        names = list(plant.GetStateNames(False))
        if names != list(design.state_names):
            raise RuntimeError(f"state order differs: {names} vs {design.state_names}")
        nx = plant.num_multibody_states()
        K = np.asarray(design.K)[:, :nx]
        b = DiagramBuilder()
        b.AddSystem(station.diagram)
        zoh = b.AddSystem(ZeroOrderHold(law.period, nx))
        gain = b.AddSystem(AffineSystem(np.zeros((0, 0)), np.zeros((0, nx)), np.zeros(0),
                                        np.zeros((K.shape[0], 0)), -K, K @ design.x0))
        n = K.shape[0]
        lim = law.torque_limit if math.isfinite(law.torque_limit) else 1e9
        sat = b.AddSystem(Saturation(-lim * np.ones(n), lim * np.ones(n)))
        b.Connect(station.GetOutputPort("plant_state"), zoh.get_input_port())
        b.Connect(zoh.get_output_port(), gain.get_input_port())
        b.Connect(gain.get_output_port(), sat.get_input_port())
        b.Connect(sat.get_output_port(), station.GetInputPort("wheel_torque_command"))
        return b.Build(), station.cube, sd.initial_state

    def set_x0(diagram, cube, context, x0):
        cube.plant.SetPositionsAndVelocities(cube.plant.GetMyMutableContextFromRoot(context), x0)

    def tilt_bare(diagram, cube, context, extra):
        pc = cube.plant.GetMyMutableContextFromRoot(context)
        cube.pivot_joint.set_angle(pc, cube.pivot_joint.get_angle(pc) + math.radians(tilt))

    r = _compare({"board": scenario("board"), "laws": scenario("laws"), "cpp": cpp}, duration,
                 repeats, setup=set_x0)
    bare = _compare({"bare": lambda: _plain_hinge("cube1d")}, duration, repeats, setup=tilt_bare)["bare"]
    out = {}
    for kind in ("board", "laws", "cpp"):
        last = r[kind]["last"]
        cube = last["cube"]
        pc = cube.plant.GetMyContextFromRoot(last["context"])
        final = abs(math.degrees(cube.pivot_joint.get_angle(pc)))
        out[kind] = dict(_strip(r[kind]), final_tilt_deg=final, systems=last["systems"])
    return {"scenario": f"{name}.yaml", "initial_tilt_deg": tilt, "duration_s": duration,
            "board_us_per_step": out["board"], "laws_us_per_step": out["laws"],
            "cpp_lqr_us_per_step": out["cpp"],
            "bare_plant_us_per_step (falls onto the floor)": _strip(bare),
            "board_over_cpp": C.ratio(out["board"]["median"], out["cpp"]["median"]),
            "laws_over_cpp": C.ratio(out["laws"]["median"], out["cpp"]["median"])}


def _plain_hinge(robot):
    b, cube = _plant(robot, "hinge")
    _zero_actuation(b, cube)
    return b.Build(), cube, None


def exp_plant_contact(duration: float, repeats: int) -> Dict[str, object]:
    """The bare plant at rest on its constraints, per discrete contact approximation:
    cube1d lying on the hinge's joint limit (the floor), cubli_usp lying on a face on the
    ground (free pivot, four corner spheres in contact), against the same plants away
    from their constraints (hinge upright, ball pivot corner)."""
    from pydrake.systems.analysis import Simulator

    from cubli_drake.model.plant import PlantConfig, build_cube_diagram, set_equilibrium
    from cubli_drake.model.robot import load_robot

    cases = [("cube1d", "hinge", "upright"), ("cube1d", "hinge", "lying"),
             ("cubli_usp", "ball", "corner"), ("cubli_usp", "free", "lying")]
    approximations = ["sap", "lagged", "similar"]
    try:
        from pydrake.multibody.plant import DiscreteContactApproximation

        if hasattr(DiscreteContactApproximation, "kTamsi"):
            approximations.append("tamsi")
    except ImportError:
        pass
    out: Dict[str, object] = {}
    for robot, pivot, eq in cases:
        row = {}
        for approx in approximations:
            walls = []
            try:
                for _ in range(repeats):
                    config = PlantConfig.of(pivot, time_step=1e-3)
                    config.multibody.discrete_contact_approximation = approx
                    diagram, cube = build_cube_diagram(load_robot(robot), config)
                    sim = Simulator(diagram)
                    ctx = sim.get_mutable_context()
                    diagram.get_input_port(0).FixValue(ctx, np.zeros(cube.plant.num_actuators()))
                    set_equilibrium(cube, cube.plant.GetMyMutableContextFromRoot(ctx), eq)
                    t0 = time.perf_counter()
                    sim.AdvanceTo(duration)
                    walls.append((time.perf_counter() - t0) / (duration / 1e-3) * 1e6)
                row[approx] = C.spread(walls)["median"]
            except Exception as e:
                row[approx] = None
                row[f"{approx}_error"] = f"{type(e).__name__}: {str(e)[:120]}"
        out[f"{robot}/{pivot}/{eq}"] = row
    return {"us_per_step": out, "approximations": approximations, "duration_s": duration}


def exp_numpy(number: int) -> Dict[str, object]:
    a, b = np.array([0.1, -0.2, 0.97]), np.array([0.3, 0.2, -0.1])
    q = np.array([0.9, 0.1, -0.2, 0.3])
    M = np.eye(3)

    def cross3(u, v):
        return np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]])

    cases = {
        "np.cross(a, b)": lambda: np.cross(a, b),
        "cross3(a, b) (hand-written)": lambda: cross3(a, b),
        "np.linalg.norm(q)": lambda: np.linalg.norm(q),
        "math.sqrt(q @ q)": lambda: math.sqrt(q @ q),
        "np.clip(a, -1, 1)": lambda: np.clip(a, -1.0, 1.0),
        "np.minimum(np.maximum(a, -1), 1)": lambda: np.minimum(np.maximum(a, -1.0), 1.0),
        "np.all(np.isfinite(a))": lambda: np.all(np.isfinite(a)),
        "math.isfinite(a.sum())": lambda: math.isfinite(a.sum()),
        "np.mean(np.column_stack([a, b, a]), axis=1)": lambda: np.mean(np.column_stack([a, b, a]), axis=1),
        "(a + b + a) / 3": lambda: (a + b + a) / 3.0,
        "M @ a": lambda: M @ a,
    }
    return {k: timeit.timeit(f, number=number) / number * 1e6 for k, f in cases.items()}


def run(quick: bool = False, repeats: Optional[int] = None) -> Dict[str, object]:
    repeats = repeats or (3 if quick else 5)
    duration = 3.0 if quick else 10.0  # s simulated; a bare step is ~15-40 us, so this is cheap
    t0 = time.perf_counter()
    out: Dict[str, object] = {"machine": C.machine_info(), "quick": quick, "repeats": repeats,
                              "duration_s": duration}
    for name, fn in (("framework", lambda: exp_framework(duration, repeats)),
                     ("board", lambda: exp_board(duration, repeats)),
                     ("applied_force", lambda: exp_applied_force(duration, repeats)),
                     ("motor", lambda: exp_motor(duration, repeats)),
                     ("controller", lambda: exp_controller(3.0 if quick else 6.0, repeats)),
                     ("plant_contact", lambda: exp_plant_contact(1.0 if quick else 3.0, repeats)),
                     ("numpy_us_per_call", lambda: exp_numpy(2000 if quick else 20000))):
        t = time.perf_counter()
        try:
            out[name] = fn()
        except Exception as e:
            out[name] = {"error": f"{type(e).__name__}: {e}"}
        C.log(f"[overhead_breakdown] {name} ({time.perf_counter() - t:.1f} s)")
    out["benchmark_wall_s"] = time.perf_counter() - t0
    return out


def print_table(r: dict, file=None) -> None:
    m = r["machine"]
    print(f"Overhead breakdown (us per 1 ms plant step, median of {r['repeats']}; python "
          f"{m['python']}, drake {m['drake']}; load average {m['load_average']})", file=file)
    rows = []
    f = r.get("framework", {})
    if "error" not in f:
        rows += [["bare plant cubli_usp/ball", C.fmt(f["bare_us_per_step"]["median"]), ""],
                 ["+ 50 idle C++ systems", C.fmt(f["plus_50_cpp_systems_us_per_step"]["median"]),
                  f"{f['us_per_system_per_step_cpp']:.2f} us per system per step"],
                 ["+ 50 idle Python systems", C.fmt(f["plus_50_python_systems_us_per_step"]["median"]),
                  f"{f['us_per_system_per_step_python']:.2f} us per system per step"]]
    bd = r.get("board", {})
    if "error" not in bd:
        labels = {"board_idle": "+ a Board of one trivial law, output unconnected",
                  "board_connected": "+ the same Board driving the actuation",
                  "laws_idle": "+ a LawSystem of the trivial law, unconnected",
                  "laws_connected": "+ the same LawSystem driving the actuation",
                  "python_leaf_connected": "+ a minimal Python LeafSystem hold (no board) driving it",
                  "cpp_zoh_connected": "+ a C++ ZeroOrderHold driving it"}
        for k, label in labels.items():
            rows.append([label, C.fmt(bd["us_per_step"][k]["median"]),
                         f"{bd['cost_us_per_step'][k]:+.1f} us/step over the bare plant"])
    else:
        rows.append(["board", "ERROR", bd["error"]])
    a = r.get("applied_force", {})
    if "error" not in a:
        u = a["us_per_step"]
        rows += [["applied force: none (bare plant)", C.fmt(u["none"]["median"]), ""],
                 ["  Python LeafSystem pulse, no window", C.fmt(u["python_empty"]["median"]), ""],
                 ["  Python LeafSystem pulse, one window", C.fmt(u["python_pulse"]["median"]),
                  f"{a['python_cost_us_per_step']:+.1f} us/step over the bare plant"],
                 ["  station, no window", C.fmt(u["station_none"]["median"]), ""],
                 ["  station, one window (C++ TrajectorySource)", C.fmt(u["station_pulse"]["median"]),
                  f"{a['station_cost_us_per_step']:+.1f} us/step over the station"]]
    for key, v in (r.get("motor") or {}).items():
        if key == "error":
            rows.append(["motor", "ERROR", v])
            continue
        rows.append([f"motor model {key}", C.fmt(v["motor_us_per_step"]["median"]),
                     f"bare {v['bare_us_per_step']['median']:.1f}; {v['motor_cost_us_per_step']:+.1f} us/step "
                     f"({', '.join(v['motor'])})"])
    c = r.get("controller", {})
    if "error" not in c:
        for key, label in (("board_us_per_step", "builder, form board (TrueState + Lqr laws)"),
                           ("laws_us_per_step", "builder, form laws"),
                           ("cpp_lqr_us_per_step", "station + C++ ZOH + AffineSystem")):
            v = c[key]
            rows.append([f"cube1d edge LQR, {label}", C.fmt(v["median"]),
                         f"final tilt {v['final_tilt_deg']:.3f} deg; {v['systems']} leaf systems"])
        rows.append(["  bare plant, motors off (falls onto the floor)",
                     C.fmt(c["bare_plant_us_per_step (falls onto the floor)"]["median"]), ""])
    else:
        rows.append(["controller", "ERROR", c["error"]])
    C.table(["experiment", "us/step", "note"], rows, file=file)
    pc = r.get("plant_contact", {})
    if pc and "error" not in pc:
        print("\nBare plant at rest, us/step by discrete contact approximation", file=file)
        ap = pc["approximations"]
        C.table(["robot/pivot/equilibrium"] + ap,
                [[k] + [C.fmt(v.get(a)) for a in ap] for k, v in pc["us_per_step"].items()], file=file)
    n = r.get("numpy_us_per_call", {})
    if n and "error" not in n:
        print("\nSmall-vector calls, us per call", file=file)
        C.table(["call", "us"], [[k, C.fmt(v, 2)] for k, v in n.items()], file=file)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    result = run(a.quick, a.repeats)
    C.emit(result, a.json, print_table, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
