"""PBH per eigenvalue, observability with a sensor set, finite-horizon Gramian and ZOH
discretization (issue #6), each against a second method or a physical fact.  (Paper
000's printed eqs. (13)-(15) and (18) against the plant: tests/test_paper_checks.py.)"""

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal
from pydrake.math import RealContinuousLyapunovEquation, RealDiscreteLyapunovEquation

from cubli_drake.analysis.linear import (
    AnalysisError,
    controllability_gramian,
    linearize,
    measurement_model,
    observability_rank,
    pbh_table,
    pbh_uncontrollable,
    uncontrollable_modes,
    unobservable_modes,
)
from cubli_drake.model.linear import zoh
from cubli_drake.model.plant import PlantConfig, add_cube_plant, build_cube_diagram, set_equilibrium
from cubli_drake.model.robot import load_robot
from cubli_drake.station.sensors import mount_pose
from paper_values import G


# ------------------------------------------------------------------ PBH per eigenvalue


@pytest.mark.parametrize("robot", ["cubli_usp", "cubli_eth"])
def test_pbh_table_flags_exactly_the_kalman_uncontrollable_eigenvalue(robot):
    """Two methods: the PBH rank at each eigenvalue against the Kalman decomposition.

    On the corner the uncontrollable part is the vertical angular momentum H_z and the
    yaw it drives (paper 001 section VI, paper 003 section III): a 2x2 Jordan block at
    s = 0, so PBH sees one missing direction (geometric multiplicity 1) where Kalman
    counts two modes (algebraic multiplicity 2).
    """
    lin = linearize(load_robot(robot), "ball", "corner")
    table = pbh_table(lin.A, lin.B, lin.time_step)
    assert sum(p["multiplicity"] for p in table) == lin.state_dim
    failing = [p for p in table if not p["controllable"]]
    assert len(failing) == 1
    (zero,) = failing
    assert abs(complex(*zero["eigenvalue"])) < 1e-6
    assert zero["deficiency"] == 1
    assert zero["sigma_min"] < 1e-14
    kalman = uncontrollable_modes(lin)
    assert len(kalman) == lin.state_dim - lin.controllability_rank() == 2
    assert all(abs(complex(*m["eigenvalue"])) < 1e-5 for m in kalman)
    # Every other eigenvalue is controllable with a margin of many orders.
    assert min(p["sigma_min"] for p in table if p["controllable"]) > 1e-6


@pytest.mark.parametrize("case", [
    ("cubli_usp", "free", "lying"),    # stiff contact, |A| ~ 1e6: wheel poles 0.085 from zero
    ("cubli_usp", "free", "corner"),   # also an uncontrollable contact-vibration pair
    ("cubli_usp", "hinge", "lying"),   # discrete plant on the joint limit
    ("cube1d", "hinge", "upright"),
    ("cubli_usp", "ball", "hanging"),
])
def test_pbh_and_kalman_agree_on_every_pivot(case):
    """The PBH table fails exactly at the eigenvalues of the Kalman-uncontrollable block,
    with at most as many missing directions as modes (geometric <= algebraic)."""
    robot, pivot, equilibrium = case
    lin = linearize(load_robot(robot), pivot, equilibrium)
    table = pbh_table(lin.A, lin.B, lin.time_step)
    kalman = [complex(*m["eigenvalue"]) for m in uncontrollable_modes(lin)]
    failing = [p for p in table if not p["controllable"]]
    assert sum(p["multiplicity"] for p in table) == lin.state_dim
    for p in failing:  # each failing eigenvalue is a Kalman one ...
        assert min(abs(complex(*p["eigenvalue"]) - k) for k in kalman) < 1e-3 * max(1.0, abs(complex(*p["eigenvalue"])))
    for k in kalman:  # ... and each Kalman one fails PBH
        assert min(abs(complex(*p["eigenvalue"]) - k) for p in failing) < 1e-3 * max(1.0, abs(k))
    assert 0 < sum(p["deficiency"] for p in failing) <= len(kalman) or kalman == failing == []


def test_pbh_table_on_textbook_systems():
    """A diagonal system whose second mode the input does not reach; and a slow pole
    beside a fast one, which a clustering tolerance relative to |A| would merge with 0."""
    A = np.diag([-1.0, -2.0, 3.0])
    B = np.array([[1.0], [0.0], [1.0]])
    table = pbh_table(A, B)
    assert [p["controllable"] for p in table] == [False, True, True]
    assert table[0]["eigenvalue"] == [-2.0, 0.0]
    assert [m["eigenvalue"] for m in pbh_uncontrollable(A, B)] == [[-2.0, 0.0]]
    A = np.diag([0.0, -5e-4, -1000.0])
    B = np.array([[1.0], [0.0], [1.0]])
    assert [(p["eigenvalue"][0], p["controllable"]) for p in pbh_table(A, B)] == [
        (-1000.0, True), (-5e-4, False), (0.0, True)]


def test_cube1d_upright_every_eigenvalue_passes_pbh():
    lin = linearize(load_robot("cube1d"), "hinge", "upright")
    assert all(p["controllable"] for p in pbh_table(lin.A, lin.B, lin.time_step))
    assert lin.controllability_rank() == 4


# ------------------------------------------------------------------------ observability


def test_gyroscope_row_is_the_hinge_rate_along_the_axle():
    """A gyro on a hinged body reads theta_dot times the axle direction in its frame:
    C_gyro = axis_S e_(hinge rate)^T, D_gyro = 0."""
    lin = linearize(load_robot("cube1d"), "hinge", "upright", sensors=["gyroscope"])
    _, cube = build_cube_diagram(load_robot("cube1d"), PlantConfig(pivot="hinge"))
    R_SB = mount_pose(cube.robot.imus[0]).rotation().inverse()
    axis_S = R_SB.multiply(cube.X_BM.rotation()).multiply([1.0, 0.0, 0.0])  # axle frame x
    expected = np.zeros((3, lin.state_dim))
    expected[:, lin.state_names.index("pivot_hinge_w")] = axis_S
    np.testing.assert_allclose(lin.C, expected, atol=1e-12)
    np.testing.assert_allclose(lin.D, 0.0, atol=1e-12)


def test_accelerometer_linearization_matches_finite_differences():
    """Drake's autodiff C, D of the accelerometer against central differences of the
    same diagram's output (a second method), cube1d upright."""
    from pydrake.systems.framework import DiagramBuilder

    lin = linearize(load_robot("cube1d"), "hinge", "upright", sensors=["accelerometer"])
    builder = DiagramBuilder()
    cube = add_cube_plant(builder, load_robot("cube1d"),
                          PlantConfig.of("hinge", time_step=0.0, use_sampled_output_ports=False))
    builder.ExportInput(cube.plant.get_actuation_input_port(), "actuation")
    measurement_model(["accelerometer"])(builder, cube)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = cube.plant.GetMyMutableContextFromRoot(context)
    set_equilibrium(cube, pc, "upright")
    x0 = cube.plant.GetPositionsAndVelocities(pc).copy()

    def y(x, u):
        cube.plant.SetPositionsAndVelocities(pc, x)
        diagram.get_input_port(0).FixValue(context, [u])
        return diagram.get_output_port(0).Eval(context).copy()

    eps = 1e-6
    C = np.column_stack([(y(x0 + eps * e, 0.0) - y(x0 - eps * e, 0.0)) / (2 * eps)
                         for e in np.eye(len(x0))])
    D = ((y(x0, eps) - y(x0, -eps)) / (2 * eps))[:, None]
    np.testing.assert_allclose(lin.C, C, atol=1e-6)
    np.testing.assert_allclose(lin.D, D, atol=1e-5)
    # The tilt row carries gravity: a level accelerometer's horizontal axis sees g per rad.
    q = lin.state_names.index("pivot_hinge_q")
    assert np.linalg.norm(lin.C[:, q]) > 0.5 * G


def test_cube1d_gyroscope_alone_cannot_see_the_wheel_angle():
    """Nothing depends on the wheel's angle, so only an encoder angle reveals it; the
    gyro sees the tilt through the unstable dynamics, and the wheel speed through the
    reaction torque's coupling."""
    lin = linearize(load_robot("cube1d"), "hinge", "upright", sensors=["gyroscope"])
    assert observability_rank(lin) == 3
    (mode,) = unobservable_modes(lin)
    assert abs(complex(*mode["eigenvalue"])) < 1e-9
    assert mode["dominant_states"] == ["wheel_joint_q"]
    full = linearize(load_robot("cube1d"), "hinge", "upright", sensors=["gyroscope", "encoder_angle"])
    assert observability_rank(full) == 4
    assert unobservable_modes(full) == []


@pytest.mark.parametrize("robot", ["cubli_usp", "cubli_eth"])
def test_corner_imu_and_encoders_cannot_see_the_yaw(robot):
    """On the corner gravity is symmetric about the vertical, so no IMU or encoder sees a
    rotation about it (paper 003 section III): one unobservable mode at s = 0, the yaw."""
    lin = linearize(load_robot(robot), "ball", "corner", sensors=["imu", "encoder"])
    assert observability_rank(lin) == lin.state_dim - 1
    (mode,) = unobservable_modes(lin)
    assert abs(complex(*mode["eigenvalue"])) < 1e-9
    assert mode["dominant_states"][0] == "pivot_ball_qz"
    # The direction is the yaw alone: the vertical rotation moves no other state.
    v = np.abs(np.array([complex(*c) for c in mode["state_vector"]]))
    assert v[lin.state_names.index("pivot_ball_qz")] == pytest.approx(1.0)
    assert np.sum(v) == pytest.approx(1.0, abs=1e-6)


def test_unknown_sensor_and_missing_sensors_are_named():
    with pytest.raises(AnalysisError, match="'lidar'"):
        linearize(load_robot("cube1d"), "hinge", "upright", sensors=["lidar"])
    lin = linearize(load_robot("cube1d"), "hinge", "upright")
    with pytest.raises(AnalysisError, match="sensor set"):
        observability_rank(lin)


# ------------------------------------------------------------------------------ Gramian


def test_gramian_van_loan_equals_quadrature_and_solves_the_lyapunov_ode():
    """Two methods on the unstable cube1d model: Van Loan's exact block exponential
    against adaptive quadrature of e^{At} B B^T e^{A^T t}; and dW/dT = A W + W A^T + B B^T."""
    lin = linearize(load_robot("cube1d"), "hinge", "upright")
    A, B, T = lin.A, lin.B, 0.3
    W = controllability_gramian(A, B, T)

    def integrand(t):
        E = scipy.linalg.expm(A * t) @ B
        return (E @ E.T).ravel()

    Wq, _ = scipy.integrate.quad_vec(integrand, 0.0, T, epsrel=1e-11, epsabs=0.0)
    np.testing.assert_allclose(W, Wq.reshape(W.shape), rtol=1e-8, atol=1e-10 * np.abs(W).max())
    h = 1e-5
    dW = (controllability_gramian(A, B, T + h) - controllability_gramian(A, B, T - h)) / (2 * h)
    np.testing.assert_allclose(dW, A @ W + W @ A.T + B @ B.T, rtol=1e-5, atol=1e-6 * np.abs(dW).max())


def test_gramian_converges_to_drakes_lyapunov_solution_for_a_stable_loop():
    """For a stable A the infinite-horizon Gramian solves A W + W A^T + B B^T = 0
    (Drake's RealContinuousLyapunovEquation); the discrete sum solves A W A^T - W + B B^T = 0."""
    lin = linearize(load_robot("cube1d"), "hinge", "upright")
    from pydrake.systems.controllers import LinearQuadraticRegulator

    K, _ = LinearQuadraticRegulator(lin.A, lin.B, np.diag([100, 1e-3, 1, 1e-2]), np.eye(1))
    Acl = lin.A - lin.B @ K
    W_inf = RealContinuousLyapunovEquation(Acl.T, lin.B @ lin.B.T)
    np.testing.assert_allclose(controllability_gramian(Acl, lin.B, 60.0), W_inf,
                               rtol=1e-6, atol=1e-9 * np.abs(W_inf).max())
    Ad = scipy.linalg.expm(Acl * 0.005)
    Wd_inf = RealDiscreteLyapunovEquation(Ad.T, lin.B @ lin.B.T)
    np.testing.assert_allclose(controllability_gramian(Ad, lin.B, 60.0, time_step=0.005), Wd_inf,
                               rtol=1e-6, atol=1e-9 * np.abs(Wd_inf).max())


def test_gramian_rejects_a_bad_horizon():
    with pytest.raises(AnalysisError, match="horizon"):
        controllability_gramian(np.eye(2), np.ones((2, 1)), -1.0)


# ------------------------------------------------------------------------- discretization


def test_zoh_drake_equals_scipy_and_the_block_exponential():
    """Three methods: Drake's DiscreteTimeApproximation, scipy's cont2discrete, and
    expm([[A, B], [0, 0]] h)."""
    lin = linearize(load_robot("cube1d"), "hinge", "upright", sensors=["gyroscope"])
    h = 0.005
    disc = lin.discretize(h)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((lin.A, lin.B, lin.C, lin.D), h, method="zoh")
    np.testing.assert_allclose(disc.A, Ad, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(disc.B, Bd, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(disc.C, Cd, atol=1e-13)
    Ad2, Bd2 = zoh(lin.A, lin.B, h)
    np.testing.assert_allclose(disc.A, Ad2, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(disc.B, Bd2, rtol=1e-10, atol=1e-13)
    Ad3, bd3 = zoh(lin.A, lin.B[:, 0], h)  # a vector B gives a vector B_d
    assert bd3.shape == (lin.state_dim,)
    np.testing.assert_array_equal(bd3, Bd2[:, 0])
    np.testing.assert_array_equal(Ad3, Ad2)
    # z = e^{s h}: the discrete model's poles map back onto the continuous ones.
    np.testing.assert_allclose(np.sort(disc.eigenvalues().real), np.sort(lin.eigenvalues().real),
                               rtol=1e-8, atol=1e-8)
    with pytest.raises(AnalysisError, match="continuous"):
        disc.discretize(h)
    with pytest.raises(AnalysisError, match="period"):
        lin.discretize(0.0)
