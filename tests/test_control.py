"""Controllers: the laws tick by tick, the designs, and in closed loop through the builder."""

import math

import numpy as np
import pytest

from cubli_drake.control.lqr import LqrWeights, design_lqr
from cubli_drake.laws.base import LawError
from cubli_drake.laws.lqr import Lqr
from cubli_drake.laws.pid import ParallelPid, ParallelPidGains, PidGains
from cubli_drake.model.robot import load_robot
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import diagrams_dir, load_scenario

DEG = math.pi / 180


def test_cube1d_pid_with_ahrs_recovers_from_a_5_degree_strike():
    """Struck to ~5 deg (paper 000 section 5: 5.13 deg), back within 0.5 deg in under
    2 s, balanced for the whole 20 s, sensors and AHRS in the loop."""
    s = load_scenario(diagrams_dir() / "cube1d_balance_pid.yaml")
    r = run(s)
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
    out = run(load_scenario(diagrams_dir() / f"{robot}_edge_lqr.yaml")).summary()
    assert out["balanced"], out
    assert out["max_tilt_deg"] == pytest.approx(5.0, abs=0.1)
    assert out["final_tilt_deg"] < 0.1


def test_eth_corner_lqr_with_six_accelerometers_recovers_from_5_degrees():
    out = run(load_scenario(diagrams_dir() / "cubli_eth_corner_lqr.yaml")).summary()
    assert out["balanced"] and not out["fallen"], out
    assert out["max_tilt_deg"] < 7.0


@pytest.mark.parametrize("robot, pivot, eq", [
    ("cube1d", "hinge", "upright"), ("cubli_usp", "hinge", "upright"),
    ("cubli_eth", "hinge", "upright"), ("cubli_usp", "ball", "corner"), ("cubli_eth", "ball", "corner"),
])
@pytest.mark.parametrize("period", [0.0, 0.005])
def test_lqr_design_is_stabilizing_on_the_controllable_part(robot, pivot, eq, period):
    d = design_lqr(load_robot(robot), pivot, eq, period=period)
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
    d = design_lqr(load_robot("cubli_eth"), "ball", "corner", period=0.005, integrator=True)
    assert len(d.integrated) == 2  # roll and pitch
    z = d.discrete_closed_loop_eigenvalues()
    assert np.all(np.abs(z[np.abs(z - 1) >= 1e-9]) < 1.0)


def test_lqr_rejects_bad_input():
    with pytest.raises(LawError, match=r"pivot: LQR is designed on 'hinge' or 'ball', got 'free'"):
        design_lqr(load_robot("cube1d"), "free", "edge")
    with pytest.raises(LawError, match=r"max_tilt -1.0"):
        design_lqr(load_robot("cube1d"), "hinge", "upright", weights=LqrWeights(max_tilt=-1.0))


def _tick(law, x, theta, rate, wheel_speed=0.0, t=0.0):
    """One tick of an edge controller law at tilt theta about body x (R_WB = RotX)."""
    u = {"quaternion": np.array([math.cos(theta / 2), math.sin(theta / 2), 0.0, 0.0]),
         "angular_velocity": np.array([rate, 0.0, 0.0]), "wheel_angle": np.zeros(1),
         "wheel_speed": np.array([wheel_speed])}
    x = law.update(x, u, t)
    return x, float(law.output(x, {}, t)[0][0])


def test_pid_terms_antiwindup_and_fall_latch():
    """Paper 000 eqs. (19)-(20) term by term, the conditional integration, the clamp and
    the 39 deg latch (section 4.2)."""
    g = ParallelPidGains(angle=PidGains(kp=2.0, ki=10.0, kd=0.5), wheel=PidGains(kp=0.01, ki=0.0, kd=0.0))
    pid = ParallelPid(1, np.eye(3), g, torque_limit=0.3)  # axle = body x here
    x = pid.initial_state()
    x, u = _tick(pid, x, 0.05, 0.2, wheel_speed=3.0)
    assert u == pytest.approx(2.0 * 0.05 + 0.5 * 0.2 + 0.01 * 3.0)  # no integral yet
    x, u2 = _tick(pid, x, 0.05, 0.2, wheel_speed=3.0)
    assert u2 == pytest.approx(u + 10.0 * 0.005 * 0.05)  # one sample of integral
    for _ in range(400):  # saturated: the integral stops growing
        x, u = _tick(pid, x, 0.2, 0.0)
    assert u == pytest.approx(0.3)
    x, u_back = _tick(pid, x, -0.05, 0.0)
    assert u_back < 0.3  # unwinds at once, no stored windup
    # past 39 deg the output latches to zero
    x, u = _tick(pid, x, 40 * DEG, 0.0)
    assert u == 0.0
    x, u = _tick(pid, x, 0.0, 0.0)
    assert u == 0.0 and pid.output(x, {}, 0.0)[1][0] == 1.0


def test_controller_holds_still_on_a_bad_sample_and_does_not_latch():
    """A NaN sample: zero torque for that tick, the integrators untouched, and the next
    good sample is served as if the bad one had not come."""
    pid = ParallelPid(1, np.eye(3), torque_limit=0.3)
    x = pid.initial_state()
    x, u = _tick(pid, x, 0.05, 0.0)
    before = x.copy()
    x, u_bad = _tick(pid, x, math.nan, 0.0)
    assert u_bad == 0.0 and np.array_equal(x[2:-3], before[2:-3])  # internal state
    assert list(x[-3:]) == [1.0, 1.0, 0.0]  # held once, a streak of one, no shutdown
    _, u_good = _tick(pid, x, 0.05, 0.0)
    _, u_ref = _tick(pid, before, 0.05, 0.0)
    assert u_good == u_ref


def test_pid_bad_gains_are_named():
    with pytest.raises(LawError, match=r"angle_derivative: 'slope'"):
        ParallelPid(1, np.eye(3), ParallelPidGains(angle_derivative="slope"))
    with pytest.raises(LawError, match=r"wheel: 3 is not a wheel index"):
        ParallelPid(1, np.eye(3), wheel=3)
    with pytest.raises(LawError, match=r"period: 0.0 must be positive"):
        ParallelPid(1, np.eye(3), period=0.0)


def test_cubli_usp_exp1_with_noise_and_the_complementary_filter():
    """Paper 003 Exp. 1 through the one-IMU complementary filter with MPU-6050-class
    noise: released 10 deg off the corner, it settles (|omega| < 0.05 rad/s) in under
    1 s and the wheel speeds decay (below 5 % of their peak) in under 6 s."""
    from cubli_drake.model.plant import build_cube_diagram

    s = load_scenario(diagrams_dir() / "cubli_usp_corner_fl.yaml")
    r = run(s)
    assert s.estimator.kind == "complementary" and s.sensors.noise
    release = s.initial.hold_until
    _, cube = build_cube_diagram(load_robot("cubli_usp"), s.plant)
    nq, vs = cube.plant.num_positions(), cube.pivot_joint.velocity_start()
    w = np.linalg.norm(r.states[nq + vs: nq + vs + 3], axis=0)
    after = r.times > release
    moving = r.times[after & (w > 0.05)]
    assert moving.max() - release < 1.0
    wheels = np.max(np.abs(r.wheel_speed), axis=0)
    peak = wheels[after].max()
    spinning = r.times[after & (wheels > 0.05 * peak)]
    assert peak > 50.0 and spinning.max() - release < 6.0
    out = r.summary()
    assert out["balanced"]
    # the summary counts the settling from the release.  Paper 003 Fig. 24's "stabilized
    # in less than 1 second" is read from the angular velocities (asserted above: below
    # 0.05 rad/s 0.875 s after the release); the tilt, released at exactly 10 deg (the
    # hand does not sag), enters the 0.5 deg band at 1.010 s, on the slow tail of the
    # wheel mode (alpha = 0.2); 0.955-1.005 s for seeds 1-3, 1.145 s with the true state.
    assert out["released_at_s"] == release == 1.0
    assert out["settling_time_s"] == pytest.approx(out["time_to_balance_s"] - release, abs=1e-12)
    assert 0.9 < out["settling_time_s"] < 1.1 < out["time_to_balance_s"]


def test_float_rpy_equals_drakes_roll_pitch_yaw():
    """The LQR's per-tick roll-pitch-yaw (float math) against Drake's RollPitchYaw."""
    from pydrake.math import RollPitchYaw, RotationMatrix

    from cubli_drake.model.rotations import rpy_from_rotation

    rng = np.random.default_rng(3)
    for _ in range(200):
        rpy = rng.uniform([-np.pi, -1.4, -np.pi], [np.pi, 1.4, np.pi])
        R = RotationMatrix(RollPitchYaw(rpy)).matrix()
        np.testing.assert_allclose(rpy_from_rotation(R), RollPitchYaw(RotationMatrix(R)).vector(),
                                   atol=1e-12)


def test_lqr_law_is_minus_k_x_on_the_hinge():
    """The law applies u = -K (x - x0) with x built from the quaternion: at a tilt theta
    with rate and wheel speed, against the design's K by hand."""
    spec = load_robot("cube1d")
    from cubli_drake.model.plant import edge_axle_frame

    d = design_lqr(spec, "hinge", "upright", period=0.005)
    R_BM = edge_axle_frame(spec).rotation().matrix()
    law = Lqr(d, spec.wheel_joints, R_BM, torque_limit=math.inf)
    theta, rate, w = 0.03, -0.2, 12.0
    # R_WB = R_WM(theta) R_MB: the up direction in M rotated by theta about the edge.
    from pydrake.math import RotationMatrix

    R = RotationMatrix.MakeXRotation(theta).multiply(RotationMatrix(R_BM).inverse())
    u = {"quaternion": R.ToQuaternion().wxyz(), "angular_velocity": R_BM @ [rate, 0.0, 0.0],
         "wheel_angle": np.zeros(1), "wheel_speed": np.array([w])}
    x = law.update(law.initial_state(), u, 0.0)
    names = d.state_names
    dx = np.zeros(len(d.x0))
    dx[names.index("pivot_hinge_q")], dx[names.index("pivot_hinge_w")] = theta, rate
    dx[names.index("wheel_joint_w")] = w
    assert x[0] == pytest.approx(float(-(d.K[:, :len(d.x0)] @ dx)[0]), rel=1e-9)


def test_a_robot_without_a_torque_limit_gets_an_unlimited_controller():
    """torque_limit inf (a spec with none): the PID and LQR laws build, a NaN is refused."""
    spec = load_robot("cube1d")
    pid = ParallelPid(1, np.eye(3), torque_limit=math.inf)
    assert pid.torque_limit == math.inf
    Lqr(design_lqr(spec, "hinge", "upright", period=0.005), spec.wheel_joints, np.eye(3),
        torque_limit=math.inf)
    with pytest.raises(LawError, match="torque_limit: nan"):
        ParallelPid(1, np.eye(3), torque_limit=math.nan)
    s = load_scenario(diagrams_dir() / "cube1d_edge_lqr.yaml")
    s.duration, s.initial.tilt_deg, s.motor = 1.0, 30.0, False
    s.controller.torque_limit = 1e9  # effectively none
    assert not run(s).fallen
