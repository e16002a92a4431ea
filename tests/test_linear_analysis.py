"""PBH per eigenvalue, observability with a sensor set, finite-horizon Gramian and ZOH
discretization (issue #6), each against a second method or a physical fact, and paper
000's printed eqs. (13)-(15) and (18) against the plant."""

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal
from pydrake.math import RealContinuousLyapunovEquation, RealDiscreteLyapunovEquation

from cubli_drake.analysis import (
    AnalysisError,
    controllability_gramian,
    discretize_zoh,
    linearize,
    pbh_table,
    pbh_uncontrollable,
)
from cubli_drake import paper_checks
from paper_values import CUBE1D, G


# ------------------------------------------------------------------ PBH per eigenvalue


@pytest.mark.parametrize("robot", ["cubli_usp", "cubli_eth"])
def test_pbh_table_flags_exactly_the_kalman_uncontrollable_eigenvalue(robot):
    """Two methods: the PBH rank at each eigenvalue against the Kalman decomposition.

    On the corner the uncontrollable part is the vertical angular momentum H_z and the
    yaw it drives (paper 001 section VI, paper 003 section III): a 2x2 Jordan block at
    s = 0, so PBH sees one missing direction (geometric multiplicity 1) where Kalman
    counts two modes (algebraic multiplicity 2).
    """
    lin = linearize(robot, "ball", "corner")
    table = lin.pbh()
    assert sum(p["multiplicity"] for p in table) == lin.state_dim
    failing = [p for p in table if not p["controllable"]]
    assert len(failing) == 1
    (zero,) = failing
    assert abs(complex(*zero["eigenvalue"])) < 1e-6
    assert zero["deficiency"] == 1
    assert zero["sigma_min"] < 1e-14
    kalman = lin.uncontrollable_modes()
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
    lin = linearize(*case)
    table = lin.pbh()
    kalman = [complex(*m["eigenvalue"]) for m in lin.uncontrollable_modes()]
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
    lin = linearize("cube1d", "hinge", "upright")
    assert all(p["controllable"] for p in lin.pbh())
    assert lin.controllability_rank() == 4


# ------------------------------------------------------------------------ observability


def test_gyroscope_row_is_the_hinge_rate_along_the_axle():
    """A gyro on a hinged body reads theta_dot times the axle direction in its frame:
    C_gyro = axis_S e_(hinge rate)^T, D_gyro = 0."""
    from cubli_drake.plant import PlantConfig, build_cube_diagram
    from cubli_drake.sensors import mount_pose

    lin = linearize("cube1d", "hinge", "upright", sensors=["gyroscope"])
    _, cube = build_cube_diagram("cube1d", PlantConfig(pivot="hinge"))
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

    from cubli_drake.analysis import _add_measurements
    from cubli_drake.plant import PlantConfig, add_cube_plant, set_equilibrium

    lin = linearize("cube1d", "hinge", "upright", sensors=["accelerometer"])
    builder = DiagramBuilder()
    cube = add_cube_plant(builder, "cube1d", PlantConfig(pivot="hinge", time_step=0.0,
                                                          use_sampled_output_ports=False))
    builder.ExportInput(cube.plant.get_actuation_input_port(), "actuation")
    _add_measurements(builder, cube, ["accelerometer"])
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
    lin = linearize("cube1d", "hinge", "upright", sensors=["gyroscope"])
    assert lin.observability_rank() == 3
    (mode,) = lin.unobservable_modes()
    assert abs(complex(*mode["eigenvalue"])) < 1e-9
    assert mode["dominant_states"] == ["wheel_joint_q"]
    full = linearize("cube1d", "hinge", "upright", sensors=["gyroscope", "encoder_angle"])
    assert full.observability_rank() == 4
    assert full.unobservable_modes() == []


@pytest.mark.parametrize("robot", ["cubli_usp", "cubli_eth"])
def test_corner_imu_and_encoders_cannot_see_the_yaw(robot):
    """On the corner gravity is symmetric about the vertical, so no IMU or encoder sees a
    rotation about it (paper 003 section III): one unobservable mode at s = 0, the yaw."""
    lin = linearize(robot, "ball", "corner", sensors=["imu", "encoder"])
    assert lin.observability_rank() == lin.state_dim - 1
    (mode,) = lin.unobservable_modes()
    assert abs(complex(*mode["eigenvalue"])) < 1e-9
    assert mode["dominant_states"][0] == "pivot_ball_qz"
    # The direction is the yaw alone: the vertical rotation moves no other state.
    v = np.abs(np.array([complex(*c) for c in mode["state_vector"]]))
    assert v[lin.state_names.index("pivot_ball_qz")] == pytest.approx(1.0)
    assert np.sum(v) == pytest.approx(1.0, abs=1e-6)


def test_unknown_sensor_and_missing_sensors_are_named():
    with pytest.raises(AnalysisError, match="'lidar'"):
        linearize("cube1d", "hinge", "upright", sensors=["lidar"])
    lin = linearize("cube1d", "hinge", "upright")
    with pytest.raises(AnalysisError, match="sensor set"):
        lin.observability_rank()


# ------------------------------------------------------------------------------ Gramian


def test_gramian_van_loan_equals_quadrature_and_solves_the_lyapunov_ode():
    """Two methods on the unstable cube1d model: Van Loan's exact block exponential
    against adaptive quadrature of e^{At} B B^T e^{A^T t}; and dW/dT = A W + W A^T + B B^T."""
    lin = linearize("cube1d", "hinge", "upright")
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
    lin = linearize("cube1d", "hinge", "upright")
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
    lin = linearize("cube1d", "hinge", "upright", sensors=["gyroscope"])
    h = 0.005
    disc = lin.discretize(h)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((lin.A, lin.B, lin.C, lin.D), h, method="zoh")
    np.testing.assert_allclose(disc.A, Ad, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(disc.B, Bd, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(disc.C, Cd, atol=1e-13)
    Ad2, Bd2 = paper_checks.zoh(lin.A, lin.B, h)
    np.testing.assert_allclose(disc.A, Ad2, rtol=1e-10, atol=1e-13)
    # z = e^{s h}: the discrete model's poles map back onto the continuous ones.
    np.testing.assert_allclose(np.sort(disc.eigenvalues().real), np.sort(lin.eigenvalues().real),
                               rtol=1e-8, atol=1e-8)
    with pytest.raises(AnalysisError, match="continuous"):
        disc.discretize(h)
    with pytest.raises(AnalysisError, match="period"):
        discretize_zoh(lin, 0.0)


# --------------------------------------------------------------- paper 000 eqs. (12)-(18)


@pytest.fixture(scope="module")
def paper_model():
    return paper_checks.paper000_model()


def test_paper000_model_gravity_term_is_the_plant_not_eq_12(paper_model):
    """A(2,1) = (m_P l_P + m_w l_w) g / (I_P^O + m_w l_w^2) = 54.19 (plant) against eq.
    (12)'s denominator I_C^O = I_P^O + I_w + m_w l_w^2, 53.08 (docs/paper-notes.md)."""
    p = CUBE1D
    mgl = (p["m_P"] * p["l_P"] + p["m_w"] * p["l_w"]) * G
    I_C = p["I_PO"] + p["I_w"] + p["m_w"] * p["l_w"] ** 2
    assert paper_model.A[1, 0] == pytest.approx(mgl / (p["I_PO"] + p["m_w"] * p["l_w"] ** 2), rel=1e-9)
    assert paper_model.A[1, 0] == pytest.approx(54.1892, abs=5e-4)  # quoted in paper-notes
    assert mgl / I_C == pytest.approx(53.0818, abs=5e-4)  # eq. (12)'s value, quoted there
    # The input row: the torque K_t u reaches the body through its inertia I_P^O + m_w l_w^2.
    assert paper_model.B[1, 0] == pytest.approx(-p["K_t"] / (p["I_PO"] + p["m_w"] * p["l_w"] ** 2),
                                                rel=1e-6)


def test_paper000_gramian_direction_holds_but_its_values_do_not(paper_model):
    """Eqs. (13)-(15): the paper's conclusion (the wheel speed is the most controllable
    direction, v3 ~ theta_W_dot) holds at every horizon from 5 ms to 0.5 s, and v3 lies
    within 3 deg of the printed one.  Its numbers do not: at the horizon whose largest
    eigenvalue is the printed 65.55 (4.54 ms), the two small eigenvalues are 4.6e-11 and
    4.8e-8, against 1e-4 and 8.5e-3 printed (docs/paper-notes.md)."""
    for T in (0.005, 0.05, 0.2, 0.5):
        g = paper_checks.compare_gramian(paper_model, T)
        assert g["most_controllable"] == "theta_W_dot"
    g = paper_checks.compare_gramian(paper_model)
    assert g["horizon"] == pytest.approx(4.54e-3, rel=0.01)
    assert g["eigenvalues"][2] == pytest.approx(65.5521, rel=1e-6)  # the horizon's definition
    assert g["eigenvector_angle_deg"][2] < 3.0
    assert g["eigenvalues"][0] < 1e-3 * paper_checks.W_C_EIG_PRINTED[0]
    assert g["eigenvalues"][1] < 1e-3 * paper_checks.W_C_EIG_PRINTED[1]
    # Beyond ~0.04 s theta_P is the least controllable direction, as eq. (15)'s v1 says;
    # below it theta_P_dot is.
    assert paper_checks.compare_gramian(paper_model, 0.05)["least_controllable"] == "theta_P"
    assert paper_checks.compare_gramian(paper_model, 0.03)["least_controllable"] == "theta_P_dot"


def test_paper000_eq18_is_not_the_plant_at_any_period(paper_model):
    """Eq. (18) against the ZOH of the plant at T_d = 5 ms: A_d(2,1) is 0.271, printed
    3.23.  Solving each printed entry for its own period gives 1.8 ms (A_d(3,3)) to 61 ms
    (A_d(3,1)): eq. (18) is not the plant's ZOH at any one period."""
    d = paper_checks.compare_discretization(paper_model, 0.005)
    Ad = np.array(d["A_d"])
    assert Ad[0, 0] == pytest.approx(1.00068, abs=2e-5)
    assert Ad[1, 0] == pytest.approx(0.2709, abs=5e-4)
    periods = [h for row in d["implied_period_A_d"] for h in row if h is not None]
    periods += [h for h in d["implied_period_B_d"] if h is not None]
    assert min(periods) < 0.002 and max(periods) > 0.055
    assert d["implied_period_A_d"][0][1] == pytest.approx(0.0202, rel=0.01)  # A_d(1,2) ~ h


def test_paper000_eq18_is_a_20ms_zoh_of_a_smaller_inertia():
    """What eq. (18) is instead: logm(A_d) / 20 ms has eq. (12)'s structure, and three
    independent entries give one body inertia, 5.30e-3 kg m^2 (Table 1's model has
    I_P^O + m_w l_w^2 = 1.566e-2); its 20 ms ZOH reproduces every printed entry."""
    m = paper_checks.model_behind_eq18(0.02)
    A = np.array(m["A"])
    assert A[2, 0] == pytest.approx(-A[1, 0], rel=1e-5)  # eq. (12): the wheel row mirrors the body's
    assert abs(A[0, 0]) < 0.01 and A[0, 1] == pytest.approx(1.0, abs=0.002)
    inertia = list(m["inertia"].values())
    assert max(inertia) / min(inertia) < 1.005
    assert np.mean(inertia) == pytest.approx(5.30e-3, rel=0.005)
    assert m["zoh_error_A_d"] < 3e-4 and m["zoh_error_B_d"] < 3e-4  # printed to 4 decimals
