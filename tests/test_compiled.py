"""The compiled (C++) twins of the Python blocks against their originals, and the block
builder against hand-computed recurrences."""

import copy
import math

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cubli_drake.compiled.block import BlockBuilder, CompiledBlock
from cubli_drake.compiled.sensors import round_half_even
from cubli_drake.plant import PlantConfig, add_cube_plant, set_equilibrium
from cubli_drake.robots import load_robot
from cubli_drake.scenario import load_scenario
from cubli_drake.sensors import add_imus, add_wheel_encoders
from cubli_drake.simulate import simulate


def test_round_half_even_is_numpys_round():
    from pydrake.symbolic import Variable

    y = Variable("y")
    e = round_half_even(y)
    values = [-2.5, -1.5, -0.5, 0.5, 1.5, 2.5, 3.5, -3.5, 0.49, -0.51, 7.0, -7.0]
    values += list(np.random.default_rng(0).normal(scale=50.0, size=200))
    for v in values:
        assert e.Evaluate({y: v}) == np.round(v), v


def _run_block(blk: BlockBuilder, inputs, duration, period):
    b = DiagramBuilder()
    block = blk.build(b)
    for name, value in inputs.items():
        src = b.AddSystem(ConstantVectorSource(np.atleast_1d(value)))
        b.Connect(src.get_output_port(), block.GetInputPort(name))
    logs = {name: LogVectorOutput(port, b, period) for name, port in block._outputs.items()}
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    block.initialize(ctx)
    sim.AdvanceTo(duration)
    return block, {k: v.FindLog(ctx).data() for k, v in logs.items()}, ctx


def test_block_builder_against_a_hand_written_recurrence():
    """A counter with a non-zero initial state, a let, an affine output, a flag output
    (held as an extra state), a feedthrough output and time: the logged outputs equal
    the same recurrence written in plain Python."""
    from pydrake.symbolic import if_then_else

    T = 0.01
    blk = BlockBuilder("toy", T)
    (u,) = blk.input("u", 1)
    (x,) = blk.state("x", [3.0])
    (k,) = blk.state("k", [0.0])
    (two_u,) = blk.let("double", [2.0 * u])
    blk.next_state("x", [0.5 * x + two_u + blk.t])
    blk.next_state("k", [k + 1.0])
    blk.output("affine", [2.0 * x - 1.0, 1.0 * k])
    blk.output("flag", [if_then_else(x > 4.0, 1.0, 0.0)])
    blk.output("feedthrough", [x + u])
    block, logs, ctx = _run_block(blk, {"u": 0.25}, 0.1, T)

    # Samples at 0, T, 2T, ...: the log at t_k is taken before the tick at t_k updates.
    xs, ks, t = [3.0], [0.0], 0.0
    for _ in range(logs["affine"].shape[1] - 1):
        xs.append(0.5 * xs[-1] + 0.5 + t)
        ks.append(ks[-1] + 1.0)
        t += T
    xs, ks = np.array(xs), np.array(ks)
    np.testing.assert_allclose(logs["affine"][0], 2 * xs - 1, atol=1e-12)
    np.testing.assert_allclose(logs["affine"][1], ks, atol=1e-12)
    np.testing.assert_array_equal(logs["flag"][0], (xs > 4.0).astype(float))
    np.testing.assert_allclose(logs["feedthrough"][0], xs + 0.25, atol=1e-12)
    assert block.state_value(ctx)[1] == ks[-1]  # the state the last log saw


def test_block_builder_initial_state_and_errors():
    T = 0.005
    blk = BlockBuilder("first_sample", T)
    (u,) = blk.input("u", 1)
    (x,) = blk.state("x", [-1.0])
    blk.next_state("x", [x + u])
    blk.initial("x", [10.0 * u])
    blk.output("x", [1.0 * x])
    _, logs, _ = _run_block(blk, {"u": 0.5}, 0.02, T)
    assert logs["x"][0, 0] == 5.0  # the initial expression, not x0 = -1
    np.testing.assert_allclose(logs["x"][0, 1:4], [5.5, 6.0, 6.5])

    bad = BlockBuilder("incomplete", T)
    bad.input("u", 1)
    bad.state("x", [0.0, 0.0])
    bad.next_state("x", [0.0])
    with pytest.raises(ValueError, match="state 'x' needs 2 next-state expressions, got 1"):
        bad.build(DiagramBuilder())
    ok = BlockBuilder("ports", T)
    (u,) = ok.input("u", 1)
    (x,) = ok.state("x", [0.0])
    ok.next_state("x", [x + u])
    ok.output("x", [1.0 * x])
    block = ok.build(DiagramBuilder())
    with pytest.raises(ValueError, match="no output port 'y'"):
        block.GetOutputPort("y")
    with pytest.raises(ValueError, match="no input port 'v'"):
        block.GetInputPort("v")


def test_a_continuous_plant_refuses_compiled_blocks_and_falls_back():
    """Drake's SymbolicVectorSystem aborts the process in a continuous diagram: the
    builder refuses it, and a continuous scenario runs its Python blocks."""
    b = DiagramBuilder()
    cube = add_cube_plant(b, "cube1d", PlantConfig(pivot="hinge", time_step=0.0))
    with pytest.raises(ValueError, match="need a discrete plant"):
        add_imus(b, cube, cube.robot.imus, compiled=True)
    s = load_scenario("diagrams/cubli_eth_edge_sysid.yaml")  # continuous, with IMUs
    s.duration = 0.2
    from cubli_drake.diagram import build_scenario_diagram

    assert build_scenario_diagram(s).compiled_blocks == []
    assert not simulate(s).fallen


def _sensor_logs(compiled: bool, robot: str, pivot: str, eq: str, duration: float):
    spec = load_robot(robot)
    b = DiagramBuilder()
    cube = add_cube_plant(b, spec, PlantConfig(pivot=pivot, time_step=1e-3))
    imus = add_imus(b, cube, spec.imus, compiled=compiled)
    enc = add_wheel_encoders(b, cube, compiled=compiled)
    ports = {f"{h.name}_{k}": getattr(h, k) for h in imus for k in ("accel", "gyro", "bias")}
    ports.update(angle=enc.angle, speed=enc.speed)
    logs = {k: LogVectorOutput(p, b, 0.005) for k, p in ports.items()}
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    d.SetRandomContext(ctx, RandomGenerator(3))
    pc = cube.plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, eq)
    v = cube.plant.GetVelocities(pc)
    v[:] = np.linspace(0.2, 3.0, len(v))  # tumbling, wheels spinning
    cube.plant.SetVelocities(pc, v)
    for x in dict.fromkeys([h.error_model for h in imus] + [enc.system]):
        if isinstance(x, CompiledBlock):
            x.initialize(ctx)
    sim.AdvanceTo(duration)
    return {k: v.FindLog(ctx).data() for k, v in logs.items()}


@pytest.mark.parametrize("robot, pivot, eq", [
    ("cubli_eth", "ball", "corner"),  # driver speed with noise (its six IMUs stay Python)
    ("cubli_usp", "ball", "corner"),  # Hall sensors differenced
    ("cube1d", "hinge", "upright"),  # 2048 counts differenced
])
def test_compiled_imu_and_encoder_equal_the_python_models(robot, pivot, eq):
    """Noise, bias random walk, saturation, quantization (ties to even) and the first
    sample at t = 0: the twins give the Python models' readings (to 1e-12; identical in
    these 1 s runs)."""
    py = _sensor_logs(False, robot, pivot, eq, 1.0)
    cpp = _sensor_logs(True, robot, pivot, eq, 1.0)
    for k in py:
        assert py[k].shape == cpp[k].shape
        np.testing.assert_allclose(cpp[k], py[k], rtol=0, atol=1e-12, err_msg=k)
    first = [k for k in py if k.endswith("_accel")][0]
    assert np.linalg.norm(py[first][:, 0]) > 9.0  # t = 0 already has a sample


def test_compiled_error_model_of_six_imus_equals_the_python_model():
    """One error model for N IMUs (``add_imus`` keeps such a model Python, as it is no
    faster compiled): the twin, fed the same Accelerometers, Gyroscopes and noise as the
    Python model in the same diagram, gives the same readings and stacked ports."""
    from pydrake.systems.primitives import Multiplexer

    from cubli_drake.compiled.sensors import add_compiled_imu_errors
    from cubli_drake.sensors import ImuConfig, ImuErrorModel, add_ideal_imu

    spec = load_robot("cubli_eth")
    b = DiagramBuilder()
    cube = add_cube_plant(b, spec, PlantConfig(pivot="ball", time_step=1e-3))
    plant = cube.plant
    n = len(spec.imus)
    model = b.AddSystem(ImuErrorModel([ImuConfig(rate=m.rate) for m in spec.imus]))
    twin = add_compiled_imu_errors(b, ImuErrorModel([ImuConfig(rate=m.rate) for m in spec.imus]))
    mux = b.AddSystem(Multiplexer([12] * n))
    for i, mount in enumerate(spec.imus):
        _, acc, gyro, noise = add_ideal_imu(b, cube, mount, mount.rate)
        b.Connect(noise.get_output_port(), mux.get_input_port(i))
        for target in (model, twin):
            b.Connect(acc.get_measurement_output_port(), target.GetInputPort(f"accel_true_{i}"))
            b.Connect(gyro.get_measurement_output_port(), target.GetInputPort(f"gyro_true_{i}"))
    for target in (model, twin):
        b.Connect(mux.get_output_port(), target.GetInputPort("noise"))
    names = ["accel_stacked", "gyro_stacked", "bias_3", "gyro_5"]
    logs = {(k, t): LogVectorOutput(target.GetOutputPort(k), b, 0.005)
            for k in names for t, target in (("py", model), ("cpp", twin))}
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    d.SetRandomContext(ctx, RandomGenerator(1))
    pc = plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, "corner")
    plant.SetVelocities(pc, np.linspace(0.3, 2.0, plant.num_velocities()))
    twin.initialize(ctx)
    sim.AdvanceTo(0.5)
    for k in names:
        a, c = logs[(k, "py")].FindLog(ctx).data(), logs[(k, "cpp")].FindLog(ctx).data()
        np.testing.assert_allclose(c, a, rtol=0, atol=1e-12, err_msg=k)
    assert np.abs(logs[("accel_stacked", "py")].FindLog(ctx).data()[:, 0]).max() > 5.0


def test_compiled_pid_equals_the_python_pid():
    """cube1d balancing through the AHRS, ideal IMU: the PID twin's trajectory is the
    Python PID's to rounding (the expression evaluates in another order).

    Released 2 deg off: from rest exactly upright the command is +-1e-16 (rounding), and
    the encoder's floor() turns -1e-20 rad into one count (0.6 rad/s of speed), so the
    two runs would part on the sign of a rounding error."""
    s = load_scenario("diagrams/cube1d_balance_pid.yaml")
    s.duration = 3.0
    s.sensors.noise = False
    s.initial.tilt_deg = 2.0
    py, cpp = simulate(copy.deepcopy(s), cpp_blocks=False), simulate(copy.deepcopy(s), cpp_blocks=True)
    np.testing.assert_allclose(cpp.states, py.states, atol=1e-8)
    np.testing.assert_allclose(cpp.torque, py.torque, atol=1e-8)
    assert py.fallen == cpp.fallen is False


def test_compiled_jump_chain_makes_the_same_jump():
    """cube1d jump-up with noise: supervisor, brake, PID, IMU and encoder compiled.  The
    same modes at the same ticks, and the same trajectory until a quantization level
    flips on rounding (observed after 8.3 s; compared to 7.5 s)."""
    s = load_scenario("diagrams/cube1d_jump_balance.yaml")
    s.duration = 7.5
    py, cpp = simulate(copy.deepcopy(s), cpp_blocks=False), simulate(copy.deepcopy(s), cpp_blocks=True)
    a, b = py.summary(), cpp.summary()
    assert a["modes"] == b["modes"] and a["jumped"] and b["jumped"]
    np.testing.assert_allclose(cpp.states, py.states, atol=1e-6)
    for key in ("mode", "attempts", "brake_engaged", "fallen"):
        np.testing.assert_array_equal(cpp.logs[key], py.logs[key])
    assert math.isclose(a["capture_time_s"], 6.115, abs_tol=1e-9)


def test_compiled_blocks_are_in_the_scenario_diagram():
    from cubli_drake.diagram import build_scenario_diagram

    sd = build_scenario_diagram(load_scenario("diagrams/cube1d_jump_balance.yaml"))
    names = sorted(type(b.twin_of).__name__ for b in sd.compiled_blocks)
    assert names == ["BrakeActuator", "ImuErrorModel", "JumpSupervisor", "ParallelPid", "WheelEncoder"]
    six = build_scenario_diagram(load_scenario("diagrams/cubli_eth_jump.yaml"))
    assert "ImuErrorModel" not in {type(b.twin_of).__name__ for b in six.compiled_blocks}
    assert not sd.controller_in_diagram
    python = build_scenario_diagram(load_scenario("diagrams/cube1d_jump_balance.yaml"), cpp_blocks=False)
    assert python.compiled_blocks == [] and python.controller_in_diagram


def test_compiled_hand_hold_equals_the_python_hold():
    """cubli_usp on its corner held 10 deg off until 1 s (paper 003 Exp. 1): the C++ hold
    gives the Python HoldPose's trajectory (to 1e-12; identical in this run), holds the
    pose, and lets go at ``until``."""
    s = load_scenario("diagrams/cubli_usp_corner_fl.yaml")
    s.duration = 2.0
    py, cpp = simulate(copy.deepcopy(s), cpp_blocks=False), simulate(copy.deepcopy(s), cpp_blocks=True)
    np.testing.assert_allclose(cpp.states, py.states, rtol=0, atol=1e-12)
    held = cpp.times < s.initial.hold_until - 0.05
    # A stiff PD spring: it sags under gravity by 0.14 deg, then holds still.
    assert np.all(np.abs(np.degrees(cpp.tilt[held]) - 10.0) < 0.25)
    assert abs(cpp.tilt[held][-1] - cpp.tilt[held][-20]) < 1e-5
    from cubli_drake.diagram import build_scenario_diagram

    kinds = {type(b.twin_of).__name__ for b in build_scenario_diagram(s).compiled_blocks}
    assert "HoldPose" in kinds


def test_compiled_supervisor_retries_and_gives_up_as_the_python_one():
    """Too slow a spin (1200 rpm): the brake, a failed jump, two retries at 1.15x the
    speed, a catch that falls back, and the stop.  Every mode of the state machine, at
    the same ticks in both."""
    from cubli_drake.events import MODE_NAMES

    s = load_scenario("diagrams/cube1d_jump_balance.yaml")
    s.jump.supervisor.target_speed_rpm = 1200.0
    s.duration = 18.0
    py, cpp = simulate(copy.deepcopy(s), cpp_blocks=False), simulate(copy.deepcopy(s), cpp_blocks=True)
    a, b = py.summary(), cpp.summary()
    assert a["modes"] == b["modes"]
    assert a["attempts"] == b["attempts"] == 3
    assert {m["mode"] for m in a["modes"]} == set(MODE_NAMES)
    assert py.fallen and cpp.fallen  # the supervisor stopped
    np.testing.assert_array_equal(cpp.logs["mode"], py.logs["mode"])


def test_compiled_ideal_brake_locks_the_wheel_as_the_python_one():
    """The impulsive brake: the twin's ``damping`` output (1e6 N m s/rad while on) goes
    into the plant's joint damping at the ticks (simulate._run_with_ideal_brake)."""
    s = load_scenario("diagrams/cube1d_jump_balance.yaml")
    s.duration, s.jump.brake.kind = 7.0, "ideal"
    py, cpp = simulate(copy.deepcopy(s), cpp_blocks=False), simulate(copy.deepcopy(s), cpp_blocks=True)
    assert py.summary()["modes"] == cpp.summary()["modes"] and cpp.summary()["jumped"]
    np.testing.assert_array_equal(cpp.logs["brake_damping"], py.logs["brake_damping"])
    assert cpp.logs["brake_damping"].max() == 1e6
    np.testing.assert_allclose(cpp.states, py.states, atol=1e-9)


@pytest.mark.parametrize("derivative", ["rate", "difference"])
def test_compiled_pid_tick_by_tick_with_saturation_and_gating(derivative):
    """The Python ParallelPid and its twin on the same time-varying inputs (sines): the
    angle's D term either way, a small torque limit (saturation and the held
    integrators), the enable gate switching on and off, the fall latch."""
    from pydrake.systems.primitives import Adder, Sine

    from cubli_drake.compiled.control import add_compiled_pid
    from cubli_drake.control.pid import ParallelPid, ParallelPidGains

    b = DiagramBuilder()
    R_BM = np.eye(3)
    outs = {}
    for kind in ("py", "cpp"):
        pid = ParallelPid("cube1d", R_BM, ParallelPidGains(angle_derivative=derivative),
                          torque_limit=0.5, start=0.02, gated=True)
        pid.set_name(f"pid_{kind}")
        outs[kind] = add_compiled_pid(b, pid) if kind == "cpp" else b.AddSystem(pid)
    signals = {  # offset, amplitude, frequency (rad/s) per input
        "quaternion": ([0.0, 0.0, 0.0, 1.0], [0.0, 0.3, 0.5, 0.0], 3.0),  # up to 53 deg
        "angular_velocity": ([0.0] * 3, [2.0, 0.5, 0.1], 7.0),
        "wheel_angle": ([0.0], [1.0], 1.0),
        "wheel_speed": ([5.0], [40.0], 2.0),
        "enable": ([0.6], [0.5], 4.0),  # off while sin < -0.2
    }
    for name, (offset, amp, w) in signals.items():
        n = len(offset)
        sine = b.AddSystem(Sine(np.asarray(amp), np.full(n, w), np.zeros(n)))
        const = b.AddSystem(ConstantVectorSource(np.asarray(offset, float)))
        add = b.AddSystem(Adder(2, n))
        b.Connect(sine.get_output_port(0), add.get_input_port(0))
        b.Connect(const.get_output_port(), add.get_input_port(1))
        for target in outs.values():
            b.Connect(add.get_output_port(), target.GetInputPort(name))
    logs = {(k, p): LogVectorOutput(t.GetOutputPort(p), b, 0.005)
            for k, t in outs.items() for p in ("torque", "fallen")}
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    sim.AdvanceTo(4.0)
    tau_py = logs[("py", "torque")].FindLog(ctx).data()
    tau_cpp = logs[("cpp", "torque")].FindLog(ctx).data()
    np.testing.assert_allclose(tau_cpp, tau_py, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(logs[("cpp", "fallen")].FindLog(ctx).data(),
                                  logs[("py", "fallen")].FindLog(ctx).data())
    assert np.any(np.abs(tau_py) == 0.5) and np.any((np.abs(tau_py) > 0) & (np.abs(tau_py) < 0.5))
    assert np.any(logs[("py", "fallen")].FindLog(ctx).data() > 0.5)


@pytest.mark.parametrize("k0, delay, hold", [(14, 0.05, 0.3), (8, 0.02, 0.3), (4, 0.05, 0.1), (15, 0.05, 0.3)])
def test_brake_twin_releases_at_the_python_tick(k0, delay, hold):
    """A command from tick k0 on: the pad engages after the servo delay and releases
    after the hold at the same tick in both (a review found the twin one tick off when
    its "commanded at" time was stored as an offset from -1)."""
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from cubli_drake.compiled.events import add_compiled_brake
    from cubli_drake.events import BrakeActuator, BrakeConfig

    cube = add_cube_plant(DiagramBuilder(), "cube1d", PlantConfig(pivot="hinge", time_step=1e-3))
    bs = cube.robot.brakes[0]
    T = 0.005
    b = DiagramBuilder()

    def make():
        return BrakeActuator(cube, bs.wheel_joint, BrakeConfig(), T, delay, bs.friction_torque, hold)

    py, twin = b.AddSystem(make()), add_compiled_brake(b, make())
    on_at = k0 * T - T / 2
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        [0.0, on_at, 100.0], np.array([[0.0, 1.0, 1.0]]))))
    for target in (py, twin):
        b.Connect(src.get_output_port(), target.GetInputPort("command"))
    lp = LogVectorOutput(py.GetOutputPort("engaged"), b, T)
    lc = LogVectorOutput(twin.GetOutputPort("engaged"), b, T)
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    sim.AdvanceTo(k0 * T + delay + hold + 0.1)
    a, c = lp.FindLog(ctx).data()[0], lc.FindLog(ctx).data()[0]
    np.testing.assert_array_equal(c, a)
    assert a.sum() == round(hold / T)  # on for exactly the hold time


def test_a_jump_on_a_continuous_plant_runs_with_a_python_pad():
    """The brake's friction is a SymbolicVectorSystem on discrete plants; on a continuous
    one (where that aborts the process) a Python system with the same law runs."""
    from cubli_drake.events import _PadFriction

    f = _PadFriction(3, 1, 0.2, 10.0)
    c = f.CreateDefaultContext()
    for on, w in ((1.0, 5.0), (1.0, -30.0), (0.0, 5.0)):
        f.get_input_port().FixValue(c, [on, w])
        np.testing.assert_allclose(f.get_output_port().Eval(c), [0.0, -0.2 * on * math.tanh(w / 10.0), 0.0])
    s = load_scenario("diagrams/cube1d_jump_balance.yaml")
    s.plant.time_step, s.duration = 0.0, 0.02
    r = simulate(s)
    assert r.summary()["modes"][0]["mode"] == "lying" and not r.fallen


def _raw_run(s, cpp_blocks, duration, wheel_angles=None):
    """The scenario diagram under a plain Simulator: no package code between building
    and AdvanceTo but setting the plant's initial state."""
    from cubli_drake.diagram import build_scenario_diagram
    from cubli_drake.simulate import set_initial_state

    sd = build_scenario_diagram(copy.deepcopy(s), cpp_blocks=cpp_blocks)
    sim = Simulator(sd.diagram)
    ctx = sim.get_mutable_context()
    sd.diagram.SetRandomContext(ctx, RandomGenerator(0))
    set_initial_state(sd, ctx)
    if wheel_angles is not None:
        pc = sd.cube.plant.GetMyMutableContextFromRoot(ctx)
        for joint, q in zip(sd.cube.wheel_joints, wheel_angles):
            joint.set_angle(pc, q)
        sd.initialize(ctx)  # the state changed after set_initial_state's own call
    sim.AdvanceTo(duration)
    return sd.loggers["plant_state"].FindLog(ctx).data()


def test_compiled_blocks_initialize_as_the_python_blocks():
    """A plain Simulator, the plant's state set, then ``ScenarioDiagram.initialize``
    (what ``set_initial_state`` calls; the twins' first samples, the hold's pose): the
    Python diagram's trajectory, with the wheels off zero too (the encoder's first
    sample, which paper 003's wheel observer starts from)."""
    s = load_scenario("diagrams/cubli_usp_corner_fl.yaml")
    a = _raw_run(s, False, 0.3, wheel_angles=(1.0, -2.0, 0.5))
    b = _raw_run(s, True, 0.3, wheel_angles=(1.0, -2.0, 0.5))
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
    s = load_scenario("diagrams/cube1d_balance_pid.yaml")
    s.sensors.noise, s.initial.tilt_deg = False, 2.0
    np.testing.assert_allclose(_raw_run(s, True, 1.0), _raw_run(s, False, 1.0), atol=1e-8)
