"""Closed-loop verification (cubli_drake.analysis.closed_loop): every shipped controller is stable,
the linear loops agree with second methods (the LQR design's own closed loop, the feedback
linearization's designed poles, the nonlinear Drake diagram, a gain sweep of the real
controller), and deliberately broken controllers are reported unstable."""

import json
import math

import numpy as np
import pytest
import scipy.optimize

from cubli_drake.analysis.closed_loop import (
    _verdict,
    closed_loop_analysis,
    decompose,
    shipped_controller_scenarios,
)
from cubli_drake.analysis.linear import AnalysisError
from cubli_drake.control import config as kinds
from cubli_drake.control.feedback_linearization import designed_roll_pitch_poles
from cubli_drake.control.lqr import design_lqr
from cubli_drake.laws.lqr import Lqr
from cubli_drake.model.plant import GRAVITY, equilibrium_state, mass_properties
from cubli_drake.model.reduced import CubeModel
from cubli_drake.model.robot import load_robot
from cubli_drake.scenario.builder import build
from cubli_drake.scenario.schema import diagrams_dir, load_scenario

SHIPPED = shipped_controller_scenarios()
KEYS = ("closed_loop_eigenvalues", "stable", "state_dim", "marginal_modes", "margins",
        "discrete_eigenvalues", "discrete_eigenvalues_s", "period", "note")


def scenario(name):
    return load_scenario(diagrams_dir() / f"{name}.yaml")


def match(computed, expected):
    """Pair each expected eigenvalue with a distinct computed one (least total distance)."""
    computed, expected = np.asarray(computed), np.asarray(expected)
    rows, cols = scipy.optimize.linear_sum_assignment(np.abs(expected[:, None] - computed[None, :]))
    return computed[cols[np.argsort(rows)]]


def off_origin(ev, tol=1e-6):
    ev = np.asarray(ev)
    return ev[np.abs(ev) > tol]


@pytest.fixture(scope="module")
def edge_lqr():
    return closed_loop_analysis(scenario("cube1d_edge_lqr"))


# ------------------------------------------------------------------ shipped scenarios


def test_there_are_shipped_controller_scenarios():
    names = {p.stem for p in SHIPPED}
    assert {"cube1d_balance_pid", "cube1d_edge_lqr", "cubli_eth_corner_lqr",
            "cubli_usp_corner_fl"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_controller_scenario_is_stable(path):
    r = closed_loop_analysis(path)
    summary = r.summary()
    json.dumps(summary)  # JSON-able
    for key in KEYS:
        assert key in summary, key
    assert summary["stable"] is True, (summary["unstable_modes"], summary["note"])
    assert summary["stable_continuous"] is True
    assert summary["unstable_modes"] == []
    n = len(r.plant_state_names) + len(r.internal_state_names)
    assert summary["state_dim"] == n == len(summary["closed_loop_eigenvalues"])
    # The poles: every one in the open left half plane / inside the unit circle, except
    # the reported marginal modes at the origin / at z = 1.
    s = np.array([complex(*e) for e in summary["closed_loop_eigenvalues"]])
    z = np.array([complex(*e) for e in summary["discrete_eigenvalues"]])
    assert np.sum(np.abs(z - 1) > 1e-4 * r.period) == np.sum(np.abs(z) < 1 - 1e-6 * r.period)
    assert np.sum(np.abs(z - 1) <= 1e-4 * r.period) == len(summary["marginal_modes"])
    assert np.sum(np.abs(s) > 1e-4) == np.sum(s.real < -1e-6)
    assert np.sum(np.abs(s) <= 1e-4) == len(summary["continuous_marginal_modes"])
    for m in summary["marginal_modes"]:
        assert m["kind"] in ("conserved", "ignored_integrator") and m["meaning"]
    # z and s = log(z) / T describe the same poles.
    for zz, ss in zip(summary["discrete_eigenvalues"], summary["discrete_eigenvalues_s"]):
        if abs(complex(*zz)) > 1e-12:
            assert np.exp(complex(*ss) * r.period) == pytest.approx(complex(*zz), abs=1e-9)
    # Every loop of a stable scenario has margins, checked against its eigenvalues.
    assert len(summary["margins"]) == len(r.channel_names)
    for m in summary["margins"]:
        assert m["verified"] and m["nominal_stable"]
        assert m["gain_margin_db"] is None or m["gain_margin_db"] > 0
        assert m["gain_reduction_margin_db"] is None or m["gain_reduction_margin_db"] < 0
        assert m["phase_margin_deg"] is None or m["phase_margin_deg"] > 0


def test_marginal_modes_on_the_corner_are_the_vertical_momentum_and_ignored_angles():
    """cubli_eth on its corner under LQR: the angular momentum about the vertical (and its
    integral) is conserved, the LQR ignores the three wheel angles and the yaw; none of
    them makes the loop unstable, and every other pole is strictly stable."""
    r = closed_loop_analysis(scenario("cubli_eth_corner_lqr"))
    assert r.stable
    kinds = sorted(m["kind"] for m in r.discrete_marginal_modes)
    assert kinds == ["conserved"] * 2 + ["ignored_integrator"] * 3
    conserved = [m for m in r.discrete_marginal_modes if m["kind"] == "conserved"]
    assert all("pivot_ball_wz" in m["dominant_states"] for m in conserved)
    # Their left vectors span a space no wheel torque enters: w^T B = 0.
    W = np.array([m["left_vector"] for m in r.marginal_modes if m["kind"] == "conserved"])
    assert W.shape[0] == 2
    n = len(r.plant_state_names)
    assert np.max(np.abs(W[:, :n] @ r.B)) < 1e-9 * np.max(np.abs(r.B))
    ignored = {s for m in r.discrete_marginal_modes if m["kind"] == "ignored_integrator"
               for s in m["dominant_states"]}
    assert {"wheel_1_joint_q", "wheel_2_joint_q", "wheel_3_joint_q"} <= ignored
    # The rest of the spectrum, strictly inside.
    z = np.sort(np.abs(r.discrete_eigenvalues))
    assert z[-6] < 0.998 and np.allclose(z[-5:], 1.0, atol=1e-6)


def test_hinge_lqr_reports_the_wheel_angle_as_its_only_marginal_mode(edge_lqr):
    (m,) = edge_lqr.discrete_marginal_modes
    assert m["kind"] == "ignored_integrator" and m["dominant_states"] == ["wheel_joint_q"]


def test_pid_internal_states_are_part_of_the_loop():
    r = closed_loop_analysis(scenario("cube1d_balance_pid"))
    assert r.internal_state_names == [f"controller_pid.{n}" for n in (
        "sum_angle_error", "sum_wheel_error", "prev_angle_error", "prev_wheel_error")]
    g = r.controller.gains
    T = r.period
    # torque = kp e + ki T sum + kd rate + kp_w e_w + ki_w T sum_w (+ kd_w difference)
    names = r.plant_state_names
    # AutoDiffXd through the law: exact to rounding.
    assert r.Du[0, names.index("pivot_hinge_q")] == pytest.approx(g.angle.kp, rel=1e-12)
    assert r.Du[0, names.index("pivot_hinge_w")] == pytest.approx(g.angle.kd, rel=1e-12)
    assert r.Du[0, names.index("wheel_joint_w")] == pytest.approx(g.wheel.kp + g.wheel.kd / T, rel=1e-12)
    assert r.Dz[0, :2] == pytest.approx([g.angle.ki * T, g.wheel.ki * T], rel=1e-12)
    np.testing.assert_allclose(r.Fz, np.diag([1.0, 1.0, 0.0, 0.0]), atol=1e-9)
    assert r.stable


# --------------------------------------------------------------- second methods


@pytest.mark.parametrize("name", ["cube1d_edge_lqr", "cubli_eth_edge_lqr", "cubli_eth_corner_lqr"])
def test_lqr_loop_matches_the_design(name):
    """The LQR's torque Jacobian through its ports is -K, and the loop's poles are the
    design's own A - B K (continuous) and ZOH closed loop (sampled), but for the modes at
    the origin (the states the design drops)."""
    s = scenario(name)
    r = closed_loop_analysis(s)
    d = r.controller.design
    pivot, eq = ("ball", "corner") if s.controller.balance == "corner" else ("hinge", "upright")
    again = design_lqr(load_robot(s.robot), pivot, eq, period=s.controller.period, weights=s.controller.weights)
    np.testing.assert_allclose(again.K, d.K, rtol=1e-9, atol=1e-12)
    n = len(r.plant_state_names)
    np.testing.assert_allclose(r.Du, -d.K[:, :n], rtol=0, atol=1e-6 * np.max(np.abs(d.K)))
    want = off_origin(d.closed_loop_eigenvalues())
    got = off_origin(r.eigenvalues)
    assert len(got) == len(want)
    np.testing.assert_allclose(match(got, want), want, rtol=1e-6)
    zw = d.discrete_closed_loop_eigenvalues(s.controller.period)
    zw = zw[np.abs(zw - 1) > 1e-6]
    zg = r.discrete_eigenvalues[np.abs(r.discrete_eigenvalues - 1) > 1e-6]
    assert len(zg) == len(zw)
    np.testing.assert_allclose(match(zg, zw), zw, rtol=1e-6)


def test_feedback_linearization_poles_are_the_designed_ones():
    """(s^2 + 2 zeta wn s + wn^2)(s + alpha zeta wn)^2, twice (roll and pitch), within 1 %."""
    s = scenario("cubli_usp_corner_fl")
    r = closed_loop_analysis(s)
    c = s.controller
    omega_n = c.omega_n or CubeModel.from_robot(load_robot(s.robot)).corner_pole
    design = designed_roll_pitch_poles(c.zeta, omega_n, c.alpha)
    want = np.concatenate([design, design])
    got = match(r.eigenvalues, want)
    np.testing.assert_allclose(got, want, rtol=0, atol=0.01 * np.min(np.abs(design)))
    # The remaining four: the yaw loop, and the conserved vertical momentum (double zero).
    assert [m["kind"] for m in r.marginal_modes] == ["conserved", "conserved"]


# --------------------------------------------------------------- broken controllers


def _hinge_mgl(robot):
    mp = mass_properties(load_robot(robot))
    return mp.mass * GRAVITY * math.hypot(mp.p_BoBcm[1], mp.p_BoBcm[2])


def test_pid_with_angle_gain_below_mgl_is_unstable():
    """kp < m g l cannot hold the cube up: the s coefficient of the characteristic
    polynomial, I_w (kp - m g l), turns negative."""
    mgl = _hinge_mgl("cube1d")
    s = scenario("cube1d_balance_pid")
    assert s.controller.gains.angle.kp > mgl  # the shipped gain is above it
    s.controller.gains.angle.kp = 0.8 * mgl
    r = closed_loop_analysis(s)
    assert r.stable is False and r.stable_continuous is False
    assert r.unstable_modes and all(abs(z) >= 1 for z in r.unstable_modes)
    assert r.summary()["stable"] is False
    m = r.summary()["margins"][0]
    assert m["nominal_stable"] is False and m["gain_margin_db"] is None


def _lqr_with(law, K):
    """The same LQR law with another gain matrix."""
    import dataclasses as dc

    return Lqr(dc.replace(law.design, K=K), load_robot(law.design.robot).wheel_joints,
               getattr(law, "R_BM", None), period=law.period, torque_limit=law.torque_limit,
               fall_limit=law.fall_limit)


@pytest.mark.parametrize("name, state", [("cube1d_edge_lqr", "pivot_hinge_q"),
                                         ("cubli_eth_corner_lqr", "pivot_ball_wx")])
def test_lqr_with_a_flipped_gain_is_unstable(name, state):
    s = scenario(name)
    law = closed_loop_analysis(s).controller
    d = law.design
    K = d.K.copy()
    K[:, d.state_names.index(state)] *= -1.0
    r = closed_loop_analysis(s, controller=_lqr_with(law, K))
    assert r.stable is False and r.stable_continuous is False
    assert np.max(np.abs(r.discrete_eigenvalues)) > 1.0


def test_verdict_definition_on_small_examples():
    T = 0.005
    b, c = np.array([[1.0], [0.0]]), np.array([[1.0, 0.0]])
    # A mode at s = 0 that the loop neither reaches nor sees: marginal, still stable.
    ok, marginal, bad = _verdict(np.diag([-1.0, 0.0]), b, c, ["a", "b"], "continuous", T)
    assert ok and len(marginal) == 1 and marginal[0]["dominant_states"] == ["b"] and not bad
    # The same mode unstable: not stable, even though no feedback can move it.
    ok, _, bad = _verdict(np.diag([-1.0, 0.3]), b, c, ["a", "b"], "continuous", T)
    assert not ok and bad == [pytest.approx(0.3)]
    # A pole at the origin that the feedback acts on: not stable.
    ok, marginal, bad = _verdict(np.array([[0.0]]), np.eye(1), np.eye(1), ["a"], "continuous", T)
    assert not ok and not marginal
    # Discrete: z = 1 uncontrollable (conserved) is marginal; |z| = 1.01 is not.
    M = np.array([[0.5, 0.0], [0.2, 1.0]])  # the second state integrates the first
    bz, cz = np.array([[1.0], [0.0]]), np.array([[1.0, 0.0]])
    ok, marginal, _ = _verdict(M, bz, cz, ["a", "b"], "discrete", T)
    assert ok and [m["kind"] for m in marginal] == ["ignored_integrator"]
    dec = decompose(M, bz, cz)
    assert len(dec.minimal) == 1 and dec.minimal[0] == pytest.approx(0.5)


# -------------------------------------------------------------- against the diagram


def _simulate_samples(s, tilt, duration):
    """The plant state deviations that the controller's ticks sample, in the scenario's
    diagram (the one builder), released at ``tilt`` rad from the equilibrium (about the
    world x axis)."""
    import copy

    s = copy.deepcopy(s)
    s.initial.tilt_deg = math.degrees(tilt)
    sd = build(s)
    sim = sd.simulator()
    cube = sd.cube
    pc = cube.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    x_eq = equilibrium_state(cube, s.initial.equilibrium)
    x_init = sd.initial_state
    T, h = s.controller.period, s.plant.time_step
    steps = int(round(duration / T))
    out = []
    for k in range(steps + 1):
        if s.plant.multibody.use_sampled_output_ports:
            # The plant steps before the tick: the tick at kT reads x(kT + h), held on
            # (kT, kT + h]; sample mid-way to stay clear of rounding in event times.
            sim.AdvanceTo(k * T + 0.5 * h)
            out.append(cube.plant.GetPositionsAndVelocities(pc).copy())
        elif k == 0:
            out.append(x_init)  # the tick at 0 reads the initial state
        else:
            sim.AdvanceTo(k * T - 0.5 * h)  # x(kT), what the tick at kT reads
            out.append(cube.plant.GetPositionsAndVelocities(pc).copy())
    return np.array(out) - x_eq, steps


def _tilt_error(r, xs, steps, state="pivot_hinge_q"):
    pred = r.simulate(xs[0], steps)
    i = r.plant_state_names.index(state)
    return np.max(np.abs(pred[:, i] - xs[:, i])) / np.max(np.abs(xs[:, i]))


@pytest.fixture(scope="module")
def edge_release():
    s = scenario("cube1d_edge_lqr")
    xs, steps = _simulate_samples(s, math.radians(0.1), 1.0)
    return s, xs, steps


def test_sampled_data_prediction_matches_the_nonlinear_diagram(edge_release, edge_lqr):
    """cube1d edge LQR released at 0.1 deg: the ZOH sampled-data loop predicts the tilt
    over 1 s within 2 % of its peak (the rest is the discrete plant's integration error)."""
    s, xs, steps = edge_release
    assert edge_lqr.delay == 0.0
    assert _tilt_error(edge_lqr, xs, steps) < 0.02
    # And the tilt really decays: the prediction is not trivially small.
    assert abs(xs[-1, 0]) < 0.05 * abs(xs[0, 0])


def test_the_timing_is_exact(edge_release):
    """With Drake's own discrete plant step in place of the ZOH, the linear loop reproduces
    the diagram to 1e-5: the tick reads the state after the plant's step at the same
    instant and its torque acts at once.  The other timing (a one-step delay) is 100x off."""
    s, xs, steps = edge_release
    exact = closed_loop_analysis(s, discretization="drake")
    assert _tilt_error(exact, xs, steps) < 1e-5
    delayed = closed_loop_analysis(s, discretization="drake", delay=s.plant.time_step)
    assert delayed.delay == s.plant.time_step
    assert len(delayed.discrete_state_names) == len(delayed.state_names) + 1  # held torque
    assert _tilt_error(delayed, xs, steps) > 1e-3


def test_without_sampled_output_ports_the_torque_is_one_plant_step_late():
    s = scenario("cube1d_edge_lqr")
    s.plant.multibody.use_sampled_output_ports = False
    xs, steps = _simulate_samples(s, math.radians(0.1), 0.5)
    auto = closed_loop_analysis(s, discretization="drake")
    assert auto.delay == s.plant.time_step
    assert _tilt_error(auto, xs, steps) < 1e-5
    assert _tilt_error(closed_loop_analysis(s, discretization="drake", delay=0.0), xs, steps) > 1e-3


def test_corner_prediction_matches_the_nonlinear_diagram():
    """cubli_eth on its corner (ball pivot: roll-pitch-yaw and world angular velocity
    mapped to the controller's quaternion and body rates), true state, released at 0.1 and
    0.01 deg: the error is the nonlinearity (it drops 10x with the tilt)."""
    s = scenario("cubli_eth_corner_lqr")
    s.estimator = kinds.TrueState()
    s.controller.start = 0.0
    s.initial.hold_until = 0.0
    r = closed_loop_analysis(s, discretization="drake")
    errors = []
    for tilt_deg in (0.1, 0.01):
        xs, steps = _simulate_samples(s, math.radians(tilt_deg), 0.5)
        errors.append(max(_tilt_error(r, xs, steps, state) for state in ("pivot_ball_qx", "pivot_ball_qy")))
    assert errors[0] < 3e-3 and errors[1] < 0.2 * errors[0]
    assert _tilt_error(closed_loop_analysis(s), xs, steps, "pivot_ball_qx") < 0.02  # the ZOH model


def test_usp_edge_lqr_settles_where_the_wheel_carries_the_coulomb_friction():
    """cubli_usp's edge LQR is unstable with the Coulomb friction's slope at w = 0 (the
    smoothing band), stable for a turning wheel; the diagram leaves w = 0 and settles at
    w* = tau_c / (dtau/dw - b_w), upright."""
    s = scenario("cubli_usp_edge_lqr")
    turning = closed_loop_analysis(s)
    band = closed_loop_analysis(s, coulomb="band")
    assert turning.stable and not band.stable
    assert any(e.real > 1.0 and abs(e.imag) < 1e-9 for e in band.eigenvalues)
    i = turning.plant_state_names.index("wheel_1_joint_w")
    f = load_robot("cubli_usp").wheel_friction
    w_star = f.coulomb / (turning.Du[0, i] - f.viscous)
    xs, _ = _simulate_samples(s, math.radians(0.1), 4.0)
    assert abs(xs[-1, i]) == pytest.approx(abs(w_star), rel=0.01)
    assert abs(xs[-1, 0]) < 1e-6


# --------------------------------------------------------------------------- margins


def test_lqr_edge_margins_and_the_gain_sweep(edge_lqr):
    """The gain margin from the Nyquist crossings equals the gain factor at which the
    sampled-data loop of the real controller (its K scaled, through closed_loop_analysis's
    eigenvalue verdict) goes unstable, within 2 %; likewise the gain reduction margin."""
    (m,) = edge_lqr.margins
    assert m.gain_margin_db > 6.0 and m.gain_reduction_margin_db < -6.0
    assert 30.0 < m.phase_margin_deg < 90.0
    assert m.delay_margin_s > 0 and m.gain_crossovers_rad_s and m.verified
    s = scenario("cube1d_edge_lqr")
    law = edge_lqr.controller

    def stable(k):
        return closed_loop_analysis(s, controller=_lqr_with(law, k * law.design.K)).stable

    def bisect(lo, hi):  # stable at lo, unstable at hi (either order)
        for _ in range(12):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        return math.sqrt(lo * hi)

    k_up = 10 ** (m.gain_margin_db / 20)
    k_lo = 10 ** (m.gain_reduction_margin_db / 20)
    assert stable(1.0) and not stable(2 * k_up) and not stable(0.5 * k_lo)
    assert bisect(1.0, 2 * k_up) == pytest.approx(k_up, rel=0.02)
    assert bisect(1.0, 0.5 * k_lo) == pytest.approx(k_lo, rel=0.02)


def test_phase_margin_against_a_rotated_loop(edge_lqr):
    """At the gain crossover the return ratio L(e^{jwT}) has |L| = 1 and its phase is
    180 deg + the phase margin: recomputed here from the open-loop matrices."""
    r = edge_lqr
    (m,) = r.margins
    (w,) = m.gain_crossovers_rad_s
    b, c = r.Gamma_open[:, 0], r.C_open[0]
    M = r.Phi_closed - np.outer(b, c)
    z = np.exp(1j * w * r.period)
    L = -c @ np.linalg.solve(z * np.eye(len(b)) - M, b)
    assert abs(L) == pytest.approx(1.0, rel=1e-6)
    assert math.degrees(np.angle(L)) + 180.0 == pytest.approx(m.phase_margin_deg, abs=1e-4)


# ---------------------------------------------------------------------------- errors


def test_errors_name_the_field():
    s = scenario("cube1d_edge_lqr")
    s.controller = kinds.NoController()
    with pytest.raises(AnalysisError, match="NoController"):
        closed_loop_analysis(s)
    s = scenario("cube1d_edge_lqr")
    s.initial.equilibrium = "lying"
    with pytest.raises(AnalysisError, match="initial.equilibrium"):
        closed_loop_analysis(s)
    with pytest.raises(ValueError, match="coulomb"):
        closed_loop_analysis(scenario("cube1d_edge_lqr"), coulomb="sticky")
    with pytest.raises(ValueError, match="discretization"):
        closed_loop_analysis(scenario("cube1d_edge_lqr"), discretization="euler")
    with pytest.raises(AnalysisError, match="delay"):
        closed_loop_analysis(scenario("cube1d_edge_lqr"), delay=0.005)
    with pytest.raises(AnalysisError, match="coulomb 'band'"):
        closed_loop_analysis(scenario("cubli_usp_corner_fl"), coulomb="band")
    s = scenario("cube1d_edge_lqr")
    s.plant.multibody.time_step = 0.0
    with pytest.raises(AnalysisError, match="plant.time_step"):
        closed_loop_analysis(s, discretization="drake")
