"""Issue #6: the region of attraction of cube1d's edge LQR, certified (SOS through Drake's
RegionOfAttraction on a polynomial model) and empirical (bisection on the diagram)."""

import dataclasses
import json
import math

import numpy as np
import pytest

from cubli_drake.analysis import roa
from cubli_drake.model.linear import linearize
from cubli_drake.model.plant import PlantConfig, build_cube_diagram
from cubli_drake.model.reduced import EdgeModel
from cubli_drake.model.robot import load_robot
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import diagrams_dir, load_scenario

SCENARIO = diagrams_dir() / "cube1d_edge_lqr.yaml"


@pytest.fixture(scope="module")
def result():
    """One full analysis (certificate + parallel bisection), shared by the tests."""
    return roa.roa_analysis(SCENARIO)


@pytest.fixture(scope="module")
def loop():
    return roa.closed_loop_from_scenario(SCENARIO)


def _drake_linearization():
    lin = linearize(load_robot("cube1d"), "hinge", "upright", time_step=0.0)
    idx = [lin.state_names.index(n) for n in ("pivot_hinge_q", "pivot_hinge_w", "wheel_joint_w")]
    return lin.A[np.ix_(idx, idx)], lin.B[idx, 0], lin


def test_polynomial_model_jacobian_equals_drake_linearization(loop):
    """The Taylor model's Jacobian at upright (symbolic, from the SymbolicVectorSystem
    that RegionOfAttraction gets) equals Drake's Linearize of the MultibodyPlant."""
    from pydrake.symbolic import Evaluate, Jacobian, MakeVectorVariable

    A_drake, B_drake, lin = _drake_linearization()
    # The wheel angle is a pure integrator the model leaves out: nothing depends on it.
    assert np.all(lin.A[:, lin.state_names.index("wheel_joint_q")] == 0)
    x = MakeVectorVariable(3, "x")
    u = MakeVectorVariable(1, "u")[0]
    m = loop.model
    acc, wdot = m.accelerations(roa.taylor_sin(x[0], 3), x[1], x[2], u)
    f = np.array([x[1], acc, wdot])
    at0 = {x[0]: 0.0, x[1]: 0.0, x[2]: 0.0, u: 0.0}
    A_poly = Evaluate(Jacobian(f, x), at0)
    B_poly = Evaluate(Jacobian(f, [u]), at0)[:, 0]
    scale = np.max(np.abs(A_drake))
    np.testing.assert_allclose(A_poly, A_drake, rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(B_poly, B_drake, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(m.linear()[0], A_drake, rtol=1e-9, atol=1e-12 * scale)
    # The closed-loop vertex system (no saturation, no remainder) as Drake builds it.
    system, w = roa.vertex_system(loop, 3)
    f_cl = np.array([system.dynamics_for_variable(wi) for wi in w])
    J = Evaluate(Jacobian(f_cl, w), {wi: 0.0 for wi in w})
    np.testing.assert_allclose(J, A_drake - np.outer(B_drake, loop.K), rtol=1e-9, atol=1e-9)
    # The loop's model is the one reduced edge model of the robot.
    assert roa.EdgeModel is EdgeModel and m == EdgeModel.from_robot(load_robot("cube1d"))
    # The model's terms come from the plant: I_C^O - I_W is what eq. (3) should divide by.
    assert A_drake[1, 0] == pytest.approx(m.ml * m.gravity / (m.inertia - m.wheel_inertia), rel=1e-9)


def test_exact_sin_model_equals_the_plant_away_from_upright(loop):
    """With sin itself, the model is the plant's dynamics at any state above the floor."""
    diagram, cube = build_cube_diagram(load_robot("cube1d"), PlantConfig.of("hinge", time_step=0.0))
    plant = cube.plant
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    rng = np.random.default_rng(3)
    for _ in range(5):
        th, rate, w, u = rng.uniform([-0.7, -5, -300, -0.9], [0.7, 5, 300, 0.9])
        cube.pivot_joint.set_angle(pc, th)
        cube.pivot_joint.set_angular_rate(pc, rate)
        cube.wheel_joints[0].set_angle(pc, rng.uniform(-3, 3))
        cube.wheel_joints[0].set_angular_rate(pc, w)
        diagram.get_input_port(0).FixValue(ctx, [u])
        vdot = plant.EvalTimeDerivatives(pc).get_generalized_velocity().CopyToVector()
        i, j = cube.pivot_joint.velocity_start(), cube.wheel_joints[0].velocity_start()
        acc, wdot = loop.model.accelerations(math.sin(th), rate, w, u)
        assert acc == pytest.approx(vdot[i], rel=1e-9, abs=1e-9)
        assert wdot == pytest.approx(vdot[j], rel=1e-9, abs=1e-9)


def test_taylor_remainder_bound():
    t = np.linspace(-0.8, 0.8, 2001)
    for order in (1, 3, 5):
        c = roa.taylor_remainder_slope(0.8, order)
        assert np.all(np.abs(np.sin(t) - roa.taylor_sin(t, order)) <= c * np.abs(t) + 1e-15)
    with pytest.raises(ValueError, match="odd"):
        roa.taylor_sin(0.1, 4)


def test_solvers_are_open_and_available():
    for name in ("Clarabel", "CSDP", "SCS"):
        _, picked = roa.pick_solver(name)
        assert picked == name
    assert roa.pick_solver()[1] == "Clarabel"


def test_certified_region_lies_inside_the_empirical_one(result):
    s = result.summary()
    json.dumps(s)  # JSON-ready, as `cubli-drake analyze FILE --closed-loop --json` prints it
    for key in ("roa_certified_deg", "roa_empirical_deg", "rho", "solver", "taylor_order"):
        assert key in s
    assert s["solver"] in ("Clarabel", "CSDP", "SCS") and s["taylor_order"] == 3
    assert 0 < s["rho"] <= 1.0
    assert 2.0 < s["roa_certified_deg"] <= s["roa_empirical_deg"], s
    assert s["certified_inside_empirical"]
    # Every vertex polynomial system certifies at least the level used.
    assert len(s["vertex_rho"]) == 4 and min(s["vertex_rho"]) >= s["rho"]
    # The exact nonlinear saturated loop decreases V on the certified set (samples).
    assert s["vdot_max_sampled"] < 0
    # The certified set stays above the floor and inside the Taylor bound it assumed.
    assert s["certified_extents"]["theta"] <= math.radians(s["theta_bound_deg"]) * (1 + 1e-6)
    assert s["theta_bound_deg"] <= 39.0 + 1e-9  # the fall limit (the floor is at 45)
    # The bisection bracket: recovered at roa_empirical_deg, fell just above it.
    emp = result.empirical
    assert emp.failed_deg - emp.recovered_deg <= 0.1 + 1e-9
    assert emp.non_monotonic == []
    assert 20.0 < s["roa_empirical_deg"] < 45.0
    assert s["empirical_runs"] == len(emp.runs)
    # A job carries its scenario as YAML text to the worker: the run it reports is the
    # one the Scenario itself gives, in this process, to the last bit.
    (job,) = [r for r in emp.runs if r.tilt_deg == emp.recovered_deg]
    direct = roa.sweep_scenario(result.source)
    direct.initial.tilt_deg = job.tilt_deg
    out = run(direct).summary()
    assert (out["balanced"], out["max_tilt_deg"]) == (True, job.max_tilt_deg)


def test_destabilizing_gain_gives_no_certificate(loop, result):
    """Too little tilt gain: gravity wins (the linearization is unstable); neither the
    pipeline nor Drake's RegionOfAttraction on its own finds a certificate."""
    weak = dataclasses.replace(loop, K=loop.K * np.array([0.03, 1.0, 1.0]))
    assert np.max(np.linalg.eigvals(weak.linear_closed_loop()).real) > 0
    cert = roa.certify(weak)
    assert cert.rho == 0.0 and cert.certified_tilt == 0.0
    assert "not stable" in cert.reason
    sid, _ = roa.pick_solver()
    # The good certificate's V is no Lyapunov function for the weak gain (V' is not
    # negative definite at 0), and Drake's own candidate (Lyapunov equation) fails its SOS.
    rho, _, info = roa.region_of_attraction_level(weak, 3, 1.0, 0.0, result.certificate.P, sid)
    assert rho == 0.0 and "not negative definite" in info
    rho, _, info = roa.region_of_attraction_level(weak, 3, 1.0, 0.0, None, sid)
    assert rho == 0.0 and "RegionOfAttraction found no certificate" in info
    assert cert.rho_taylor_unsaturated == 0.0


def test_uncertifiable_scenarios_say_what_is_supported():
    for name in ("cube1d_balance_pid", "cubli_eth_corner_lqr", "cubli_eth_edge_lqr"):
        out = roa.roa_analysis(diagrams_dir() / f"{name}.yaml", empirical=False).summary()
        assert out["roa_certified_deg"] is None
        assert "supported: a hinge scenario" in out["certificate_note"]
    # cubli_eth on its edge: the one edge model fits (its wheel 1 spins about the axle,
    # the body x axis; wheels 2 and 3 turn with the body), but the certificate's loop is
    # written for a single wheel.
    eth = EdgeModel.from_robot(load_robot("cubli_eth"))
    assert (eth.wheel_index, eth.coupling) == (0, 1.0)
    with pytest.raises(NotImplementedError, match="3 wheels; supported: a hinge scenario"):
        roa.closed_loop_from_scenario(diagrams_dir() / "cubli_eth_edge_lqr.yaml")
    with pytest.raises(ValueError, match="jump scenario"):
        roa.roa_analysis(diagrams_dir() / "cube1d_jump_balance.yaml", empirical=False)
    s = load_scenario(SCENARIO)
    s.controller.integrator = True
    with pytest.raises(NotImplementedError, match="line of equilibria"):
        roa.closed_loop_from_scenario(s)


def test_empirical_roa_of_a_corner_scenario_brackets_recovery():
    """No certificate for the feedback linearization on the corner, but the empirical
    region runs on its full diagram (complementary filter, hand hold), and independent
    runs either side of the bracket recover and fall."""
    s = load_scenario(diagrams_dir() / "cubli_usp_corner_fl.yaml")
    s.duration = 3.0
    r = roa.roa_analysis(s, resolution_deg=2.0, directions=False)
    out = r.summary()
    assert out["roa_certified_deg"] is None and out["certified_inside_empirical"] is None
    assert out["certificate_note"].startswith(roa.CORNER_NOTE) and "empirical_directions" not in out
    lo, hi = out["roa_empirical_deg"], out["empirical_first_failure_deg"]
    assert 10.0 <= lo < hi <= lo + 2.0 + 1e-9
    # It recovers up to the 39 deg fall cut-off of paper 000 section 4.2: the latch bounds it.
    assert out["empirical_limited_by_fall_limit"] == (lo >= s.controller.fall_limit_deg - 3.0)
    for tilt, recovers in ((lo - 1.0, True), (hi + 1.0, False)):
        t = roa.sweep_scenario(s)
        t.initial.tilt_deg = tilt
        assert run(t).summary()["balanced"] == recovers, tilt


def test_figure_of_a_tiny_grid(result, tmp_path):
    out = roa.plot_roa_slice(result, tmp_path / "roa.png", tilts_deg=[5.0, 40.0], rates=[0.0],
                             processes=1)
    assert (tmp_path / "roa.png").stat().st_size > 10_000
    assert [r["balanced"] for r in out["runs"]] == [True, False]
