"""The two adapters over the laws: one LeafSystem per law and one board per rate.

They must be the same diagram in all but its number of systems: bit-identical
trajectories on every shipped scenario, and the same linearization.
"""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Linearize, LogVectorOutput

from cubli_drake.laws.base import Law, ports
from cubli_drake.model.robot import load_robot
from cubli_drake.model.plant import build_cube_diagram
from cubli_drake.scenario.builder import build, scenario_controller
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import diagrams_dir, load_scenario
from cubli_drake.systems import Board, BoardError, LawSystem, Wiring, WiringError, build_wiring

SHIPPED = sorted(p.stem for p in diagrams_dir().glob("*.yaml"))


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_board_and_per_law_diagram_give_bit_identical_runs(name):
    """The default board diagram against one LeafSystem per law: every logged signal
    equal to the bit over the scenario's whole duration, and the same summary."""
    s = load_scenario(diagrams_dir() / f"{name}.yaml")
    a, b = run(s, form="board"), run(s, form="laws")
    assert sorted(a.logs) == sorted(b.logs)
    for k in a.logs:
        assert np.array_equal(a.logs[k], b.logs[k]), k
    skip = {"wall_time_s", "realtime_factor"}
    assert {k: v for k, v in a.summary().items() if k not in skip} == \
           {k: v for k, v in b.summary().items() if k not in skip}


def test_the_board_diagram_has_one_python_system_per_rate():
    s = load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml")
    boards = build(s, form="board")
    laws = build(s, form="laws")

    def leaves(diagram):
        out = []
        for system in diagram.GetSystems():
            out += leaves(system) if hasattr(system, "GetSystems") else [system]
        return out

    def python_systems(d):  # the Python systems: boards, and their numbers of laws
        return sorted(len(x.laws) for x in leaves(d.diagram) if type(x).__name__.startswith("Board_"))

    # The firmware (filters, AHRS, PID, supervisor) on one board, the station's sensor
    # and brake laws (IMU errors, encoder, brake servo) on its own; per law: one each.
    assert python_systems(boards) == [3, 5]
    n_laws = len(boards.wiring.laws) + len(boards.station.wiring.laws)
    assert python_systems(laws) == [1] * n_laws and n_laws == 8


def _shipped_laws():
    """(scenario, law) for every law that a shipped scenario runs, station laws too."""
    out = []
    for name in SHIPPED:
        sd = build(load_scenario(diagrams_dir() / f"{name}.yaml"))
        for law in list(sd.wiring.laws) + list(sd.station.wiring.laws):
            out.append((name, law))
    return out


def test_feedthrough_inputs_name_every_input_an_output_reads():
    """A board latches a feedthrough output that reads no outside input, trusting the
    law's ``feedthrough_inputs``; so for every law of every shipped scenario, changing
    the inputs an output does not claim to read leaves that output unchanged, and every
    non-feedthrough output reads no input at all."""
    rng = np.random.default_rng(0)
    checked = 0
    for name, law in _shipped_laws():
        x = np.asarray(law.initial_state(), float)
        u = {p.name: rng.uniform(-1.0, 1.0, p.size) for p in law.inputs}
        if "plant_state" in u:  # a pose the pivot can hold (a unit quaternion on free)
            u["plant_state"][:] = 0.0
            u["plant_state"][0] = 1.0
        y = law.output(x, u, 0.1)
        for o, p in enumerate(law.outputs):
            reads = law.reads(p.name)
            for other in (q.name for q in law.inputs if q.name not in reads):
                v = dict(u)
                v[other] = u[other] + rng.uniform(0.5, 1.5, u[other].size)
                np.testing.assert_array_equal(law.output(x, v, 0.1)[o], y[o],
                                              err_msg=f"{name}: {law.name}.{p.name} reads {other}")
                checked += 1
    assert checked > 50


def test_a_board_latches_what_reads_no_outside_input_and_reading_it_runs_no_law():
    """On cube1d_jump_balance's firmware board every output is latched: a state output
    port, which another system reads without a law call; before any tick it holds the
    law's output at the initial state."""
    sd = build(load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml"))
    board = sd.diagram.GetSubsystemByName("board_200hz")
    calls = []
    for law in board.laws:
        law.output = (lambda f, n: lambda x, u, t: calls.append(n) or f(x, u, t))(law.output, law.name)
    try:
        ctx = board.CreateDefaultContext()
        for spec in board.exported:
            i = [law.name for law in board.laws].index(spec.rpartition(".")[0])
            law = board.laws[i]
            o = [p.name for p in law.outputs].index(spec.rpartition(".")[2])
            assert law.outputs[o].name not in law.time_outputs
            y = board.GetOutputPort(spec).Eval(ctx)
            assert calls == [], spec
            if not law.feedthrough:
                expected = np.asarray(law.__class__.output(law, law.initial_state(), {}, 0.0)[o], float)
                np.testing.assert_array_equal(y, expected, err_msg=spec)
    finally:
        for law in board.laws:
            del law.output


def test_a_one_law_system_keeps_drakes_plain_semantics():
    """A LawSystem latches nothing: its ports compute the law's outputs from the context
    (so setting its state changes them at once) and it has just the law's state."""
    law = _Add("a")
    system = LawSystem(law)
    ctx = system.CreateDefaultContext()
    assert ctx.num_discrete_state_groups() == 1
    system.get_input_port(0).FixValue(ctx, [2.0])
    ctx.SetDiscreteState([5.0])
    assert system.GetOutputPort("y").Eval(ctx)[0] == 7.0


class _Add(Law):
    """y = u + x (feedthrough), x' = y."""

    feedthrough = frozenset({"y"})

    def __init__(self, name):
        self.name, self.period = name, 0.01
        self.inputs, self.outputs = ports(("u", 1)), ports(("y", 1))

    def initial_state(self):
        return np.zeros(1)

    def update(self, x, u, t):
        return x + u["u"]

    def output(self, x, u, t):
        return (x + u["u"],)


def test_a_feedthrough_loop_on_a_board_is_refused_by_name():
    with pytest.raises(BoardError, match=r"algebraic loop .*a -> b -> a|algebraic loop .*b -> a -> b"):
        Board("board", [(_Add("a"), {"u": "b.y"}), (_Add("b"), {"u": "a.y"})])


def test_wiring_errors_name_the_law_the_input_and_the_source():
    w = Wiring()
    w.add(_Add("a"), u="nowhere")
    with pytest.raises(WiringError, match=r"law 'a' input 'u': source 'nowhere'"):
        build_wiring(DiagramBuilder(), w, {})
    with pytest.raises(WiringError, match=r"law 'b': inputs \['u'\] have no source"):
        Wiring().add(_Add("b"))
    w2 = Wiring()
    w2.add(_Add("c"), u="src")
    b = DiagramBuilder()
    src = b.AddSystem(ConstantVectorSource(np.zeros(2)))
    with pytest.raises(WiringError, match=r"input 'u' has size 1, its source 'src' has 2"):
        build_wiring(b, w2, {"src": src.get_output_port()})


@pytest.mark.parametrize("form", ["board", "laws"])
def test_a_feedthrough_chain_runs_in_dependency_order(form):
    """Laws listed against their dependency order: the board evaluates feedthrough
    outputs in dependency order, and the result is the per-law diagram's."""
    b = DiagramBuilder()
    one = b.AddSystem(ConstantVectorSource([1.0]))
    w = Wiring()
    w.add(_Add("second"), u="first.y")
    w.add(_Add("first"), u="one")
    p = build_wiring(b, w, {"one": one.get_output_port()}, form=form)
    log = LogVectorOutput(p["second.y"], b, 0.01)
    d = b.Build()
    from pydrake.systems.analysis import Simulator

    sim = Simulator(d)
    sim.AdvanceTo(0.05)
    y = log.FindLog(sim.get_context()).data()[0]
    # first: x1[k] = k, y1 = k + 1; second: x2[k+1] = x2[k] + y1[k], y2 = x2 + y1.
    x1 = np.arange(len(y), dtype=float)
    y1 = x1 + 1
    x2 = np.concatenate([[0.0], np.cumsum(y1)[:-1]])
    np.testing.assert_array_equal(y, x2 + y1)


CONTROLLERS = ["cube1d_edge_lqr", "cube1d_balance_pid", "cubli_eth_corner_lqr", "cubli_usp_corner_fl"]


@pytest.mark.parametrize("name", CONTROLLERS)
def test_controller_law_autodiff_equals_central_differences(name):
    """The scalar-generic law differentiated by AutoDiffXd against central differences of
    the same law on floats (an independent second method)."""
    s = load_scenario(diagrams_dir() / f"{name}.yaml")
    spec = load_robot(s.robot)
    _, cube = build_cube_diagram(spec, s.plant)
    law = scenario_controller(s, cube, gated=False)
    rng = np.random.default_rng(1)
    # Near the equilibrium the law balances at (a small rotation off it).
    from cubli_drake.laws.estimators import TrueState
    from cubli_drake.model.plant import equilibrium_state
    from cubli_drake.model.rotations import quat_multiply

    q_eq = TrueState.of(cube).output(None, {"plant_state": equilibrium_state(cube, s.target_equilibrium())}, 0.0)[0]
    q = quat_multiply(q_eq, [math.cos(0.02), 0.6 * math.sin(0.02), 0.8 * math.sin(0.02), 0.0])
    base = {"quaternion": q / np.linalg.norm(q), "angular_velocity": rng.normal(size=3) * 0.1,
            "wheel_angle": rng.normal(size=spec.num_wheels), "wheel_speed": rng.normal(size=spec.num_wheels)}
    t = max(law.start, 0.0) + 0.01
    x = law.update(law.initial_state(), base, t)  # latch at a first sample
    keys = list(base)
    flat = np.concatenate([base[k] for k in keys])
    sizes = np.cumsum([0] + [len(base[k]) for k in keys])

    def torque(v):
        u = {k: v[sizes[i]:sizes[i + 1]] for i, k in enumerate(keys)}
        return law.update(x, u, t)[:spec.num_wheels]

    ad = InitializeAutoDiff(flat).reshape(-1)
    J = np.array([np.zeros(len(flat)) if not isinstance(c, AutoDiffXd) or not c.derivatives().size
                  else c.derivatives() for c in torque(ad)])
    h = 1e-6
    J_fd = np.column_stack([(torque(flat + h * e) - torque(flat - h * e)) / (2 * h) for e in np.eye(len(flat))])
    np.testing.assert_allclose(J, J_fd, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(J).max()))
    assert np.abs(J).max() > 0


def test_drakes_linearize_of_the_law_system_is_the_laws_autodiff():
    """Drake's Linearize of a LawSystem (converted to AutoDiffXd by Drake) equals the law's
    own AutoDiffXd Jacobian: the analysis and Drake differentiate the same code."""
    s = load_scenario(diagrams_dir() / "cube1d_edge_lqr.yaml")
    spec = load_robot(s.robot)
    _, cube = build_cube_diagram(spec, s.plant)
    law = scenario_controller(s, cube, gated=False)
    system = LawSystem(law)
    ctx = system.CreateDefaultContext()
    from cubli_drake.laws.estimators import TrueState
    from cubli_drake.model.plant import equilibrium_state
    from cubli_drake.model.rotations import quat_multiply

    q_eq = TrueState.of(cube).output(None, {"plant_state": equilibrium_state(cube, "upright")}, 0.0)[0]
    q = quat_multiply(q_eq, [math.cos(0.02), math.sin(0.02), 0.0, 0.0])
    u = {"quaternion": q, "angular_velocity": np.array([0.1, 0.0, 0.0]),
         "wheel_angle": np.zeros(1), "wheel_speed": np.array([3.0])}
    for k, v in u.items():
        system.GetInputPort(k).FixValue(ctx, v)
    lin = Linearize(system, ctx, input_port_index=system.GetInputPort("quaternion").get_index(),
                    output_port_index=system.GetOutputPort("torque").get_index(),
                    equilibrium_check_tolerance=1e9)
    ad_q = InitializeAutoDiff(q).reshape(-1)
    nxt = law.update(law.initial_state(), dict(u, quaternion=ad_q), 0.0)
    J = ExtractGradient(np.array([nxt[0]]))
    # The torque is the law's first state: B's first row is its derivative.
    assert np.abs(J[0]).max() > 1.0
    np.testing.assert_allclose(lin.B()[0], J[0], rtol=1e-12, atol=1e-12)
    assert lin.time_period() == law.period
