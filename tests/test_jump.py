"""Brake and jump-up (paper 000 sections 2.2, 3.5, 4): momentum transfer, threshold,
the full spin-brake-fly-catch-balance sequence, and failure handling; paper 001 Fig. 2b's
edge to corner.  Every run is a Scenario through the one builder and run function."""

import math

import numpy as np
import pytest

from cubli_drake.control.config import NoController
from cubli_drake.experiments.sweep import RPM, jump_once, jump_threshold
from cubli_drake.laws.brake import BrakeConfig
from cubli_drake.laws.supervisor import STOPPED
from cubli_drake.model import physics
from cubli_drake.model.plant import PlantConfig
from cubli_drake.model.reduced import EdgeModel
from cubli_drake.model.robot import load_robot
from cubli_drake.scenario.builder import build
from cubli_drake.scenario.run import run, run_diagram
from cubli_drake.scenario.schema import BrakeTest, InitialState, Scenario, diagrams_dir, load_scenario
from paper_values import CUBE1D, G

DEG = math.pi / 180


def test_eq23_from_the_plant_matches_table1():
    p = CUBE1D
    I_CO = p["I_PO"] + p["I_w"] + p["m_w"] * p["l_w"] ** 2
    ml = p["m_P"] * p["l_P"] + p["m_w"] * p["l_w"]
    table = math.sqrt((2 - math.sqrt(2)) * I_CO * G * ml) / p["I_w"]
    assert EdgeModel.from_robot(load_robot("cube1d")).jump_speed() == pytest.approx(table, rel=1e-9)
    assert table * RPM == pytest.approx(2605.7, abs=0.1)  # below the paper's 3000 rpm


def test_ideal_brake_passes_the_wheel_momentum_to_the_body_eq22():
    """I_w w_w = I_C^O w_P (eq. 22): the ideal pad's deadbeat torque -w / (h M^-1_ww)
    locks the wheel within one plant step and conserves the momentum about the axle."""
    spec = load_robot("cube1d")
    s = Scenario(robot="cube1d", plant=PlantConfig.of("hinge", gravity=0.0, joint_damping=False),
                 duration=0.01, controller=NoController(),
                 brake=BrakeConfig(kind="ideal", servo_delay=0.0, hold_time=0.0),
                 brake_test=BrakeTest(start=0.0, brakes=[0]),
                 initial=InitialState(equilibrium="upright", wheel_speed=[300.0]), log_period=0.001)
    sd = build(s)
    r = run_diagram(sd)
    m = EdgeModel.from_robot(spec, joint_damping=False)
    I_C, I_W, h = m.inertia, m.wheel_inertia, s.plant.time_step
    # The 2 x 2 mass matrix [[I_C, a I_W], [a I_W, I_W]] has M^-1_ww = I_C / (I_W (I_C - I_W)).
    assert sd.station.lock_gain[0] == pytest.approx(I_W * (I_C - I_W) / (h * I_C), rel=1e-9)
    nq = sd.cube.plant.num_positions()
    wheel = r.states[nq + sd.cube.wheel_joints[0].velocity_start()]
    rate = r.states[nq + sd.cube.pivot_joint.velocity_start()]
    assert wheel[0] == 300.0 and abs(wheel[-1]) < 1e-9
    assert rate[-1] == pytest.approx(m.coupling * I_W * 300.0 / I_C, rel=1e-9)
    # The plant's own angular momentum about the axle (world x), before and after.
    ctx = sd.cube.plant.CreateDefaultContext()
    H = []
    for k in (0, -1):
        sd.cube.plant.SetPositionsAndVelocities(ctx, r.states[:, k])
        H.append(physics.angular_momentum_about_origin(sd.cube, ctx)[0])
    assert H[1] == pytest.approx(H[0], rel=1e-9)


@pytest.mark.parametrize("h", [1e-3, 5e-4])
def test_ideal_brake_threshold_converges_to_eq23_without_losses(h):
    """With no joint damping only the discrete integrator dissipates: the cube never gets
    up below eq. (23) (energy is not created), and it gets up at 1 + 4 h/s times eq. (23)
    (measured: 1 + 3.4 h/s), so the excess vanishes as the plant step shrinks."""
    spec = load_robot("cube1d")
    plant = PlantConfig.of("hinge", time_step=h, joint_damping=False)
    w23 = EdgeModel.from_robot(spec, joint_damping=False).jump_speed()
    assert not jump_once("cube1d", "ideal", w23, plant=plant).reached_upright
    assert jump_once("cube1d", "ideal", w23 * (1 + 4.0 * h), plant=plant).reached_upright


def test_ideal_brake_threshold_agrees_with_eq23():
    """With the spec's pivot damping and wheel friction the threshold lies above eq. (23)
    by the losses only: the integrator's (+0.34 %, above), the dampings during the
    flight, and the wheel's viscous loss b_w h / I_w (0.18 %) in the one plant step before
    the pad engages (its servo ticks at t = 0 after the plant's step).  Measured: +0.99 %
    (the old implicit-damping brake, engaged from the first step: +0.79 %)."""
    r = jump_threshold("cube1d", "ideal", processes=1, bisections=6)
    assert r.closed_form == EdgeModel.from_robot(load_robot("cube1d")).jump_speed()
    assert 1.0 < r.threshold / r.closed_form < 1.02, r.summary()
    # below the threshold it falls back; the highest tilt grows with speed
    runs = sorted(r.runs, key=lambda x: x.speed)
    below = [x.max_tilt for x in runs if not x.reached_upright]
    assert below == sorted(below)


def test_modelled_brake_needs_more_speed_than_ideal():
    """The modelled pad (5 N m of friction) takes ~7 ms to stop the wheel while the body
    already turns: measured 2788 rpm against the ideal brake's 2631 rpm."""
    ideal = jump_threshold("cube1d", "ideal", processes=1, bisections=5).threshold
    modelled = jump_threshold("cube1d", "modelled", processes=1, bisections=5).threshold
    assert ideal < modelled < 1.2 * ideal


def test_cube1d_jumps_up_and_balances_with_the_ahrs():
    s = load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml")
    r = run(s)
    out = r.summary()
    assert out["jumped"] and out["balanced"] and not out["fallen"], out
    names = [m["mode"] for m in out["modes"]]
    assert names == ["lying", "spin_up", "brake", "flight", "balance"]
    assert out["brake_time_s"] == pytest.approx(1.0 + 5.0, abs=0.1)  # start-up + 5 s spin-up
    # balanced within 0.5 deg for the last 10 s
    assert out["time_to_balance_s"] <= s.duration - 10.0
    last = r.times >= s.duration - 10.0
    assert np.max(np.abs(r.tilt[last])) < 0.5 * DEG
    assert 2900 < out["max_wheel_speed_rpm"] < 3100
    assert out["estimator_rms_error_deg"] < 1.0


def test_ideal_brake_jump_scenario():
    s = load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml")
    s.brake.kind = "ideal"
    s.duration = 12.0
    out = run(s).summary()
    assert out["jumped"] and out["balanced"], out


@pytest.mark.parametrize("case", ["weak_brake", "slow_wheel"])
def test_failed_jump_retries_then_stops(case):
    s = load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml")
    sup = s.jump
    sup.spin_up_time, sup.retries, sup.retry_factor = 1.0, 1, 1.05
    if case == "weak_brake":
        s.brake.friction_torque = 0.05  # N m: cannot stop the wheel in time
    else:
        sup.target_speed_rpm = 1500.0  # well below eq. (23)'s 2606 rpm
    s.duration = 9.0
    r = run(s)
    out = r.summary()
    assert not out["jumped"]
    assert out["attempts"] == 2  # the first try and one retry
    assert r.logs["mode"][0, -1] == STOPPED
    names = [m["mode"] for m in out["modes"]]
    assert names.count("failed") == 2 and names[-1] == "stopped"
    assert np.all(np.isfinite(r.states))


def test_cubli_eth_jumps_from_face_to_edge_on_the_ground():
    """Paper 001 Fig. 2a on the free pivot (ground contact with friction), the
    six-accelerometer estimator in the loop: it pivots on its bottom edge, lands on
    the edge and the edge LQR balances it there."""
    s = load_scenario(diagrams_dir() / "cubli_eth_jump.yaml")
    sd = build(s)
    r = run_diagram(sd)
    out = r.summary()
    assert out["jumped"] and out["balanced"], out
    assert [m["mode"] for m in out["modes"]] == ["lying", "spin_up", "brake", "flight", "balance"]
    # it stayed on its edge: the two edge spheres on the ground, not sliding away
    cube = sd.cube
    ctx = cube.plant.CreateDefaultContext()
    cube.plant.SetPositionsAndVelocities(ctx, r.states[:, -1])
    assert abs(physics.lowest_point_height(cube, ctx)) < 1e-3
    X = physics.body_pose(cube, ctx)
    assert np.linalg.norm(X.translation()[:2]) < 0.02  # m: where it started, within 2 cm


@pytest.fixture
def normalized_true_state(monkeypatch):
    """WORKAROUND, to delete once ``laws.estimators.TrueState.rotation`` normalizes the
    free body's quaternion itself: Drake's discrete plant lets |q| drift from 1 (2e-4
    after one step at the 5 rad/s a brake lock gives), and ``Quaternion_`` rejects
    |q| - 1 > 1e-5 ("Quaternion is not normalized"); the plant's own kinematics
    (EvalBodyPoseInWorld) use q / |q|."""
    from cubli_drake.laws.estimators import TrueState
    from cubli_drake.model import scalar

    rotation = TrueState.rotation

    def normalized(self, s):
        if self.pivot == "free":
            s = np.array(s, dtype=object if scalar.is_autodiff(s) else float)
            q = s[self.pq:self.pq + 4]
            s[self.pq:self.pq + 4] = q / scalar.sqrt(q @ q)
        return rotation(self, s)

    monkeypatch.setattr(TrueState, "rotation", normalized)


def test_cubli_eth_edge_to_corner_window(normalized_true_state):
    """Paper 001 Fig. 2b (cubli_drake.experiments.edge_to_corner): braking wheels 2 and 3
    together from the edge reaches the corner and the corner LQR catches it within a
    window of wheel speeds (measured 194-222 rad/s; the old hand-built loop: 192-224);
    too slow falls back to the edge, too fast tips to a face."""
    from cubli_drake.experiments.edge_to_corner import edge_to_corner

    ok = edge_to_corner(210.0, duration=3.0)
    assert ok.caught and ok.closest_deg < 1.0, ok
    assert 0.0 < ok.capture_time < 0.2
    slow = edge_to_corner(170.0, duration=2.0)
    # never within the capture angle, and back on the edge: 90 - 54.74 deg from the corner
    assert not slow.caught and math.isnan(slow.capture_time)
    assert slow.final_tilt_deg == pytest.approx(35.26, abs=0.5)
    fast = edge_to_corner(260.0, duration=2.0)
    # captured on the way through, but over the corner and onto a face: 54.74 deg
    assert not fast.caught and fast.final_tilt_deg == pytest.approx(54.74, abs=0.5)
