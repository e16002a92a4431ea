"""Brake and jump-up (paper 000 sections 2.2, 3.5, 4): momentum transfer, threshold,
the full spin-brake-fly-catch-balance sequence, and failure handling."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from cubli_drake.events import IDEAL_DAMPING, STOPPED
from cubli_drake.plant import PlantConfig, add_cube_plant, mass_properties, set_equilibrium
from cubli_drake.scenario import diagrams_dir, load_scenario
from cubli_drake.simulate import simulate
from cubli_drake.sweep import RPM, eq23_threshold, jump_threshold
from paper_values import CUBE1D, G

DEG = math.pi / 180


def test_eq23_from_the_plant_matches_table1():
    p = CUBE1D
    I_CO = p["I_PO"] + p["I_w"] + p["m_w"] * p["l_w"] ** 2
    ml = p["m_P"] * p["l_P"] + p["m_w"] * p["l_w"]
    table = math.sqrt((2 - math.sqrt(2)) * I_CO * G * ml) / p["I_w"]
    assert eq23_threshold("cube1d") == pytest.approx(table, rel=1e-9)
    assert table * RPM == pytest.approx(2605.7, abs=0.1)  # below the paper's 3000 rpm


def test_ideal_brake_passes_the_wheel_momentum_to_the_body_eq22():
    """I_w w_w = I_C^O w_P (eq. 22): locked within one step, momentum conserved."""
    b = DiagramBuilder()
    cube = add_cube_plant(b, "cube1d", PlantConfig(pivot="hinge", gravity=0.0, joint_damping=False))
    zero = b.AddSystem(ConstantVectorSource([0.0]))
    b.Connect(zero.get_output_port(), cube.plant.get_actuation_input_port())
    sim = Simulator(b.Build())
    pc = cube.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    set_equilibrium(cube, pc, "upright")
    wheel = cube.wheel_joints[0]
    wheel.set_angular_rate(pc, 300.0)
    wheel.SetDamping(pc, IDEAL_DAMPING)
    sim.AdvanceTo(0.01)
    mp = mass_properties("cube1d")
    expected = mp.wheel_axial[0] * 300.0 / mp.I_O[0, 0]
    # the body turns the other way from the wheel's relative spin... in absolute terms
    # the wheel's momentum I_w (w_P + w_rel) is shared: w_P = I_w w0 / I_C^O
    assert abs(wheel.get_angular_rate(pc)) < 1e-3
    assert cube.pivot_joint.get_angular_rate(pc) == pytest.approx(expected, rel=1e-3)


def test_ideal_brake_threshold_agrees_with_eq23():
    r = jump_threshold("cube1d", "ideal", processes=2, bisections=6)
    assert r.threshold == pytest.approx(r.closed_form, rel=0.05)
    # below the threshold it falls back; the highest tilt grows with speed
    runs = sorted(r.runs, key=lambda x: x.speed)
    below = [x.max_tilt for x in runs if not x.reached_upright]
    assert below == sorted(below)


def test_modelled_brake_needs_more_speed_than_ideal():
    ideal = jump_threshold("cube1d", "ideal", processes=2, bisections=5).threshold
    modelled = jump_threshold("cube1d", "modelled", processes=2, bisections=5).threshold
    assert ideal < modelled < 1.2 * ideal


def test_cube1d_jumps_up_and_balances_with_the_ahrs():
    s = load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml")
    r = simulate(s)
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
    s.jump.brake.kind = "ideal"
    s.duration = 12.0
    out = simulate(s).summary()
    assert out["jumped"] and out["balanced"], out


@pytest.mark.parametrize("case", ["weak_brake", "slow_wheel"])
def test_failed_jump_retries_then_stops(case):
    s = load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml")
    sup = s.jump.supervisor
    sup.spin_up_time, sup.retries, sup.retry_factor = 1.0, 1, 1.05
    if case == "weak_brake":
        s.jump.brake.friction_torque = 0.05  # N m: cannot stop the wheel in time
    else:
        sup.target_speed_rpm = 1500.0  # well below eq. (23)'s 2606 rpm
    s.duration = 9.0
    r = simulate(s)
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
    r = simulate(s)
    out = r.summary()
    assert out["jumped"] and out["balanced"], out
    assert [m["mode"] for m in out["modes"]] == ["lying", "spin_up", "brake", "flight", "balance"]
    # it stayed on its edge: the two edge spheres on the ground, not sliding away
    from cubli_drake.diagram import build_scenario_diagram
    from cubli_drake import physics

    cube = build_scenario_diagram(s).cube
    ctx = cube.plant.CreateDefaultContext()
    cube.plant.SetPositionsAndVelocities(ctx, r.states[:, -1])
    assert abs(physics.lowest_point_height(cube, ctx)) < 1e-3
    X = physics.body_pose(cube, ctx)
    assert np.linalg.norm(X.translation()[:2]) < 0.02  # m: where it started, within 2 cm


def test_cubli_eth_edge_to_corner_window():
    """Paper 001 Fig. 2b, attempted (cubli_drake.edge_to_corner): braking wheels 2 and 3
    together from the edge reaches the corner and the corner LQR catches it within a
    window of wheel speeds; too slow falls back to the edge, too fast tips to a face."""
    from cubli_drake.edge_to_corner import edge_to_corner

    ok = edge_to_corner(210.0, duration=3.0)
    assert ok.caught and ok.closest_deg < 1.0, ok
    slow = edge_to_corner(170.0, duration=2.0)
    assert not slow.caught and slow.final_tilt_deg == pytest.approx(35.26, abs=0.5)  # back on the edge
    fast = edge_to_corner(260.0, duration=2.0)
    assert not fast.caught and fast.final_tilt_deg == pytest.approx(54.74, abs=0.5)  # on a face
