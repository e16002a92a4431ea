"""Controllers in closed loop: PID through the AHRS, LQR on edges and corners."""

import math

import numpy as np
import pytest

from cubli_drake.control.lqr import LqrWeights, design_lqr
from cubli_drake.control.pid import ParallelPid, ParallelPidGains, PidGains
from cubli_drake.scenario import ScenarioError, diagrams_dir, load_scenario
from cubli_drake.simulate import simulate

DEG = math.pi / 180


def test_cube1d_pid_with_ahrs_recovers_from_a_5_degree_strike():
    """Issue #4: struck to ~5 deg (paper 000 section 5: 5.13 deg), back within 0.5 deg
    in under 2 s, balanced for the whole 20 s, sensors and AHRS in the loop."""
    s = load_scenario(diagrams_dir() / "cube1d_balance_pid.yaml")
    r = simulate(s)
    hit = s.disturbances[0].start
    after = r.times >= hit
    peak = np.max(np.abs(r.tilt[after]))
    assert 4.5 * DEG < peak < 6.0 * DEG
    outside = r.times[after & (np.abs(r.tilt) > 0.5 * DEG)]
    assert outside.max() - hit < 2.0
    summary = r.summary()
    assert summary["balanced"] and not summary["fallen"]
    assert summary["duration_s"] == 20.0
    assert np.max(np.abs(r.tilt[r.times > 1.0][: np.searchsorted(r.times[r.times > 1.0], hit)])) < 0.5 * DEG
    assert summary["estimator_rms_error_deg"] < 0.5


@pytest.mark.parametrize("robot", ["cube1d", "cubli_usp", "cubli_eth"])
def test_edge_lqr_balances_every_robot(robot):
    s = load_scenario(diagrams_dir() / f"{robot}_edge_lqr.yaml")
    r = simulate(s)
    out = r.summary()
    assert out["balanced"], out
    assert out["max_tilt_deg"] == pytest.approx(5.0, abs=0.1)
    assert out["final_tilt_deg"] < 0.1


def test_eth_corner_lqr_with_six_accelerometers_recovers_from_5_degrees():
    s = load_scenario(diagrams_dir() / "cubli_eth_corner_lqr.yaml")
    r = simulate(s)
    out = r.summary()
    assert out["balanced"] and not out["fallen"], out
    assert out["max_tilt_deg"] < 7.0


@pytest.mark.parametrize("robot, pivot, eq", [
    ("cube1d", "hinge", "upright"), ("cubli_usp", "hinge", "upright"),
    ("cubli_eth", "hinge", "upright"), ("cubli_usp", "ball", "corner"), ("cubli_eth", "ball", "corner"),
])
@pytest.mark.parametrize("period", [0.0, 0.005])
def test_lqr_design_is_stabilizing_on_the_controllable_part(robot, pivot, eq, period):
    d = design_lqr(robot, pivot, eq, period=period)
    ev = d.closed_loop_eigenvalues()
    n_unc = len(d.kept) - d.controllable_dim
    # The uncontrollable modes (the corner's vertical momentum) stay at 0; all others
    # are strictly stable, in continuous time and sampled at 5 ms.
    assert np.sum(np.abs(ev) < 1e-9) == n_unc
    assert np.all(ev.real[np.abs(ev) >= 1e-9] < -1e-3)
    z = d.discrete_closed_loop_eigenvalues(0.005)
    assert np.sum(np.abs(z - 1) < 1e-9) == n_unc
    assert np.all(np.abs(z[np.abs(z - 1) >= 1e-9]) < 1.0)
    if pivot == "ball":
        assert n_unc == 1  # paper 001 section VI: the angular momentum about the vertical


def test_lqr_integrator_adds_stable_states():
    d = design_lqr("cubli_eth", "ball", "corner", period=0.005, integrator=True)
    assert len(d.integrated) == 2  # roll and pitch
    z = d.discrete_closed_loop_eigenvalues()
    assert np.all(np.abs(z[np.abs(z - 1) >= 1e-9]) < 1.0)


def test_lqr_rejects_bad_input():
    with pytest.raises(ValueError, match=r"pivot: LQR is designed on 'hinge' or 'ball', got 'free'"):
        design_lqr("cube1d", "free", "edge")
    with pytest.raises(ValueError, match=r"max_tilt -1.0"):
        design_lqr("cube1d", "hinge", "upright", weights=LqrWeights(max_tilt=-1.0))


def _pid_tick(pid, ctx, theta, rate, wheel_speed=0.0):
    q = [math.cos(theta / 2), math.sin(theta / 2), 0.0, 0.0]  # R_WB = RotX(theta)
    pid.GetInputPort("quaternion").FixValue(ctx, q)
    pid.GetInputPort("angular_velocity").FixValue(ctx, [rate, 0.0, 0.0])
    pid.GetInputPort("wheel_angle").FixValue(ctx, [0.0])
    pid.GetInputPort("wheel_speed").FixValue(ctx, [wheel_speed])
    ctx.SetDiscreteState(pid.EvalUniquePeriodicDiscreteUpdate(ctx))
    ctx.SetTime(ctx.get_time() + pid.period)
    return pid.GetOutputPort("torque").Eval(ctx)[0]


def test_pid_terms_antiwindup_and_fall_latch():
    g = ParallelPidGains(angle=PidGains(kp=2.0, ki=10.0, kd=0.5), wheel=PidGains(kp=0.01, ki=0.0, kd=0.0))
    pid = ParallelPid("cube1d", np.eye(3), g, torque_limit=0.3)  # axle = body x here
    ctx = pid.CreateDefaultContext()
    u = _pid_tick(pid, ctx, 0.05, 0.2, wheel_speed=3.0)
    assert u == pytest.approx(2.0 * 0.05 + 0.5 * 0.2 + 0.01 * 3.0)  # no integral yet
    u2 = _pid_tick(pid, ctx, 0.05, 0.2, wheel_speed=3.0)
    assert u2 == pytest.approx(u + 10.0 * 0.005 * 0.05)  # one sample of integral
    for _ in range(400):  # saturated: the integral stops growing
        u = _pid_tick(pid, ctx, 0.2, 0.0)
    assert u == pytest.approx(0.3)
    u_back = _pid_tick(pid, ctx, -0.05, 0.0)
    assert u_back < 0.3  # unwinds at once, no stored windup
    # past 39 deg the output latches to zero
    assert _pid_tick(pid, ctx, 40 * DEG, 0.0) == 0.0
    assert _pid_tick(pid, ctx, 0.0, 0.0) == 0.0
    assert pid.GetOutputPort("fallen").Eval(ctx)[0] == 1.0


def test_pid_bad_gains_are_named():
    with pytest.raises(ValueError, match=r"angle_derivative: 'slope'"):
        ParallelPid("cube1d", np.eye(3), ParallelPidGains(angle_derivative="slope"))
    with pytest.raises(ValueError, match=r"wheel: 3 is not a wheel index"):
        ParallelPid("cube1d", np.eye(3), wheel=3)
    with pytest.raises(ValueError, match=r"period: 0.0 must be positive"):
        ParallelPid("cube1d", np.eye(3), period=0.0)


def test_scenario_errors_name_file_key_and_choices(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("robot: cube1d\nestimatr: ahrs\n")
    with pytest.raises(ScenarioError, match=r"s.yaml: .*estimatr"):
        load_scenario(p)
    p.write_text("robot: cube1d\ncontroller: {type: magic}\n")
    with pytest.raises(ScenarioError, match=r"controller.type: 'magic' is not one of none, pid, lqr"):
        load_scenario(p)
    p.write_text("robot: cube1d\nplant: {pivot: ball}\ninitial: {equilibrium: upright}\n")
    with pytest.raises(ScenarioError, match=r"initial.equilibrium: 'upright' is not one of corner, hanging"):
        load_scenario(p)
    p.write_text("robot: cube1d\nduration: -1\n")
    with pytest.raises(ScenarioError, match=r"duration: -1.0 must be a positive"):
        load_scenario(p)


def test_every_shipped_scenario_loads():
    files = sorted(diagrams_dir().glob("*.yaml"))
    assert files
    for f in files:
        s = load_scenario(f)
        assert s.name == f.stem


def test_cubli_usp_exp1_with_noise_and_the_complementary_filter():
    """Paper 003 Exp. 1 through the one-IMU complementary filter with MPU-6050-class
    noise: released 10 deg off the corner, it settles (|omega| < 0.05 rad/s) in under
    1 s and the wheel speeds decay (below 5 % of their peak) in under 6 s."""
    from cubli_drake.diagram import build_scenario_diagram

    s = load_scenario(diagrams_dir() / "cubli_usp_corner_fl.yaml")
    r = simulate(s)
    assert s.estimator == "complementary" and s.sensors.noise
    release = s.initial.hold_until
    cube = build_scenario_diagram(s).cube
    nq, vs = cube.plant.num_positions(), cube.pivot_joint.velocity_start()
    w = np.linalg.norm(r.states[nq + vs: nq + vs + 3], axis=0)
    after = r.times > release
    moving = r.times[after & (w > 0.05)]
    assert moving.max() - release < 1.0
    wheels = np.max(np.abs(r.wheel_speed), axis=0)
    peak = wheels[after].max()
    spinning = r.times[after & (wheels > 0.05 * peak)]
    assert peak > 50.0 and spinning.max() - release < 6.0
    assert r.summary()["balanced"]


def test_float_rpy_equals_drakes_roll_pitch_yaw():
    """The LQR's per-tick roll-pitch-yaw (float math) against Drake's RollPitchYaw."""
    from pydrake.math import RollPitchYaw, RotationMatrix

    from cubli_drake.control.lqr import rpy_from_rotation

    rng = np.random.default_rng(3)
    for _ in range(200):
        rpy = rng.uniform([-np.pi, -1.4, -np.pi], [np.pi, 1.4, np.pi])
        R = RotationMatrix(RollPitchYaw(rpy)).matrix()
        np.testing.assert_allclose(rpy_from_rotation(R), RollPitchYaw(RotationMatrix(R)).vector(),
                                   atol=1e-12)


@pytest.mark.parametrize("robot_file,tilt_deg,start", [
    ("cube1d_edge_lqr", None, 0.0),      # balances
    ("cube1d_edge_lqr", 34.0, 0.0),      # beyond the 32.3 deg it can catch (test_roa): the fall latch
    ("cubli_usp_edge_lqr", None, 0.05),  # a start time
])
def test_cpp_state_feedback_equals_the_python_lqr(robot_file, tilt_deg, start):
    """The true-state edge LQR as C++ systems (control.state_feedback_cpp) against the
    Python LqrController in the same diagram: the same trajectory, torque and fall flag."""
    from cubli_drake.scenario import load_scenario
    from cubli_drake.simulate import simulate

    s = load_scenario(f"diagrams/{robot_file}.yaml")
    s.duration = 2.0
    s.controller.start = start
    if tilt_deg is not None:
        s.initial.tilt_deg = tilt_deg
    py = simulate(s, cpp_blocks=False)
    cpp = simulate(s, cpp_blocks=True)
    assert py.states.shape == cpp.states.shape
    np.testing.assert_allclose(cpp.states, py.states, atol=1e-9)
    np.testing.assert_allclose(cpp.torque, py.torque, atol=1e-9)
    assert cpp.fallen == py.fallen == (tilt_deg is not None)
    np.testing.assert_array_equal(cpp.logs["fallen"], py.logs["fallen"])
    if start > 0:
        k = np.searchsorted(py.times, start - 1e-9)
        cmd = cpp.logs["command"]
        assert np.all(cmd[:, :k] == 0.0) and np.any(cmd[:, k + 1:] != 0.0)
        np.testing.assert_allclose(cmd, py.logs["command"], atol=1e-9)


def test_cpp_state_feedback_refuses_what_it_cannot_do():
    from pydrake.systems.framework import DiagramBuilder

    from cubli_drake.control.lqr import LqrController, design_lqr
    from cubli_drake.control.state_feedback_cpp import cpp_state_feedback_blocker
    from cubli_drake.plant import PlantConfig, add_cube_plant

    def cube(pivot="hinge", time_step=1e-3, robot="cube1d"):
        return add_cube_plant(DiagramBuilder(), robot, PlantConfig(pivot=pivot, time_step=time_step))

    hinge = LqrController(design_lqr("cube1d", "hinge", "upright", period=0.005))
    assert cpp_state_feedback_blocker(hinge, cube(), "true_state", False) is None
    assert "estimator 'ahrs'" in cpp_state_feedback_blocker(hinge, cube(), "ahrs", False)
    assert "jump" in cpp_state_feedback_blocker(hinge, cube(), "true_state", True)
    assert "continuous plant" in cpp_state_feedback_blocker(hinge, cube(time_step=0.0), "true_state", False)
    usp = LqrController(design_lqr("cubli_usp", "hinge", "upright", period=0.005))
    assert "not the design's" in cpp_state_feedback_blocker(usp, cube("ball", robot="cubli_usp"), "true_state", False)
    corner = LqrController(design_lqr("cubli_eth", "ball", "corner", period=0.005))
    assert "pivot 'ball'" in cpp_state_feedback_blocker(corner, cube("ball", robot="cubli_eth"), "true_state", False)


def test_true_state_lqr_on_a_continuous_plant_falls_back_to_python():
    """A discrete SymbolicVectorSystem aborts in a diagram with continuous state, so the
    continuous sysid plant with the true state keeps the Python controller, and runs."""
    from cubli_drake.diagram import build_scenario_diagram
    from cubli_drake.scenario import load_scenario
    from cubli_drake.simulate import simulate

    s = load_scenario("diagrams/cubli_eth_edge_sysid.yaml")
    s.estimator = "true_state"
    s.duration = 0.3
    assert build_scenario_diagram(s).controller_in_diagram
    assert not simulate(s).fallen


def test_a_robot_without_a_torque_limit_gets_an_unlimited_controller():
    """torque_limit inf (a spec with none): the PID and LQR build, and the C++ LQR path
    equals the Python one (its clamp stands in a huge finite bound)."""
    import math

    from cubli_drake.control.lqr import LqrController, design_lqr
    from cubli_drake.scenario import load_scenario
    from cubli_drake.simulate import simulate

    pid = ParallelPid("cube1d", np.eye(3), torque_limit=math.inf)
    assert pid._limit == math.inf
    LqrController(design_lqr("cube1d", "hinge", "upright", period=0.005), torque_limit=math.inf)
    with pytest.raises(ValueError, match="torque_limit: nan"):
        ParallelPid("cube1d", np.eye(3), torque_limit=math.nan)
    s = load_scenario("diagrams/cube1d_edge_lqr.yaml")
    s.duration, s.initial.tilt_deg, s.motor = 1.0, 30.0, False
    s.controller.torque_limit = 1e9  # effectively none
    a, b = simulate(s, cpp_blocks=False), simulate(s, cpp_blocks=True)
    np.testing.assert_allclose(b.states, a.states, atol=1e-9)
    assert not a.fallen
