"""Paper 003's quaternion feedback linearization (FL) and its linear Euler-angle PD baseline.

Every model term of the laws comes from the plant; these tests check each against
Drake (gravity generalized forces, mass matrix, time derivatives, Linearize), then the
closed loop: linearized poles against the design of eq. (134), and nonlinear simulations
of paper 003's experiments on the ball pivot with the true state.

The laws are ``cubli_drake.laws.corner``'s, built as a scenario builds them
(``make_law``, checked against ``cubli_drake.control.factory.make_controller``); the
tick-level checks call the law (``update``/``output``) or run it as one Drake system
(``LawSystem``).

Simulation set-up (``simulate``): the scenario builder and run on
diagrams/cubli_usp_disturbance.yaml (discrete plant at 1 ms on the ball pivot, true
state, the spec's current-driven motor).  The wheel-bearing friction of eq. (76) with
Table 2's values is the station's: Coulomb and drag in the motor model (sign(w)
smoothed to tanh(w / 0.1 rad/s)), the viscous part as the wheel joints' damping; so the
laws' friction compensation has something to cancel.  Exp. 3's disturbance is extra
torque on the x and y motors (on the wheel joints, so the body feels -0.2 N m about body
x and y), as the paper applied it; like any motor torque it is internal and leaves the
angular momentum unchanged.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator

from cubli_drake.control import config as kinds
from cubli_drake.control.factory import make_controller
from cubli_drake.control.feedback_linearization import (
    design_gains,
    designed_roll_pitch_poles,
    fl_gains,
    yaw_poles,
)
from cubli_drake.laws.base import LawError
from cubli_drake.laws.corner import (
    EulerPd,
    FeedbackLinearization,
    FlGains,
    SinusoidalYaw,
    corner_quaternion,
)
from cubli_drake.laws.estimators import TrueState
from cubli_drake.model.linear import linearize
from cubli_drake.model.plant import (
    PlantConfig,
    build_cube_diagram,
    equilibrium_pose,
    mass_properties,
)
from cubli_drake.model.reduced import CubeModel, ReducedModelError, wheel_friction_torque
from cubli_drake.model.robot import load_robot
from cubli_drake.model.rotations import quat_conj, quat_multiply, yaw_twist
from cubli_drake.scenario.builder import build
from cubli_drake.scenario.run import advance
from cubli_drake.scenario.schema import diagrams_dir, load_scenario
from cubli_drake.scenario.scoring import score
from cubli_drake.station.station import Disturbance
from cubli_drake.systems import LawSystem
from paper_values import G, USP, USP_FRICTION

ROBOT = "cubli_usp"
SPEC = load_robot(ROBOT)
CONTROLLERS = [FeedbackLinearization, EulerPd]
KIND = {FeedbackLinearization: kinds.FeedbackLinearization, EulerPd: kinds.EulerPd}


# ------------------------------------------------------------------------ helpers


def ball_cube(time_step=1e-3, **options):
    return build_cube_diagram(SPEC, PlantConfig.of("ball", time_step=time_step, **options))


CUBE = ball_cube()[1]


def make_law(cls=FeedbackLinearization, *, zeta=math.sqrt(2) / 2, omega_n=0.0, alpha=0.2,
             gains=None, **kw):
    """The law as ``make_controller`` builds it (gains designed by eq. (134) from the
    plant, the corner reference, the spec's friction and torque limit), with the
    law's own options (``yaw_from_first_sample``, ``fall_limit``, ...) in ``kw``."""
    model = CubeModel.from_robot(SPEC)
    kw.setdefault("torque_limit", SPEC.motor.torque_limit)
    return cls(model, gains or design_gains(model, zeta, omega_n, alpha),
               corner_quaternion(model.up_B), friction=SPEC.wheel_friction, **kw)


def ball_inputs(cube, x):
    """The controller inputs from the ball-pivot plant state [q; v], exactly.

    The BallRpyJoint's positions are the body's roll-pitch-yaw in the world and its
    velocities the angular velocity w_WB expressed in the world (checked in
    ``test_ball_joint_velocity_is_world_angular_velocity``)."""
    plant = cube.plant
    nq = plant.num_positions()
    iq = cube.pivot_joint.position_start()
    iv = nq + cube.pivot_joint.velocity_start()
    R = RotationMatrix(RollPitchYaw(x[iq:iq + 3]))
    q = R.ToQuaternion().wxyz()
    w_B = R.matrix().T @ x[iv:iv + 3]
    th_w = x[cube.wheel_position_indices()]
    w_w = x[[nq + i for i in cube.wheel_speed_indices()]]
    return q, w_B, th_w, w_w


def law_inputs(q, w=np.zeros(3), th_w=np.zeros(3), w_w=np.zeros(3)):
    return dict(quaternion=np.asarray(q, float), angular_velocity=np.asarray(w, float),
                wheel_angle=np.asarray(th_w, float), wheel_speed=np.asarray(w_w, float))


def latch_indices(law):
    """Where the law's state (torque, fallen, internal: controller.py) keeps the
    reference's latch: (latched flag, yaw, start time)."""
    names = law.state_names()
    return [names.index(f"{law.name}.reference_{k}") for k in ("latched", "yaw", "t0")]


def one_tick(law, u, t=0.0, x=None):
    """The law's state after one tick from ``x`` (default its initial state)."""
    return law.update(law.initial_state() if x is None else x, u, t)


def corner_rotation(cube, tilt_deg=0.0, axis=(1.0, 0.4, 0.0), yaw=0.0) -> RotationMatrix:
    """The corner equilibrium turned by ``yaw`` about the vertical, then tilted."""
    tilt = RotationMatrix(AngleAxis(math.radians(tilt_deg), np.asarray(axis) / np.linalg.norm(axis)))
    return tilt.multiply(RotationMatrix.MakeZRotation(yaw)).multiply(
        equilibrium_pose(cube, "corner").rotation())


def corner_scenario(cls, duration, *, disturbance=None, **controller):
    """diagrams/cubli_usp_disturbance.yaml with the controller ``cls``'s kind (fields
    ``controller``) and the disturbance (start, duration, motor torques) or none."""
    s = load_scenario(diagrams_dir() / "cubli_usp_disturbance.yaml")
    s.controller = KIND[cls](**controller)
    s.disturbances = [] if disturbance is None else [
        Disturbance(start=disturbance[0], duration=disturbance[1], torque=list(disturbance[2]),
                    applied_to="motors")]
    s.duration = duration
    return s


def simulate(s, *, rotation=None, form="board"):
    """Build and run ``s`` (the builder's run: ``sd.simulator()``, ``advance``, ``score``),
    from the corner turned to ``rotation`` (R_WB) if given; keeps the final context."""
    sd = build(s, form=form)
    if rotation is not None:
        x0 = sd.initial_state.copy()
        iq = sd.cube.pivot_joint.position_start()
        x0[iq:iq + 3] = RollPitchYaw(rotation).vector()
        sd.initial_state = x0
    simulator = sd.simulator()
    advance(sd, simulator)
    r = score(sd, simulator.get_context(), 0.0)
    inputs = [ball_inputs(sd.cube, x) for x in r.states.T]
    return SimpleNamespace(
        t=r.times, x=r.states.T, q=np.array([i[0] for i in inputs]),
        w=np.array([i[1] for i in inputs]), w_w=np.array([i[3] for i in inputs]),
        tilt_deg=np.degrees(r.tilt), tau=r.logs["command"].T, fallen=r.logs["fallen"][0],
        result=r, sd=sd, context=simulator.get_context())


def time_after_which(t, signal, threshold):
    """The first time after which |signal| stays below threshold (inf if never)."""
    above = np.nonzero(np.asarray(signal) >= threshold)[0]
    if len(above) == 0:
        return float(t[0])
    if above[-1] + 1 >= len(t):
        return math.inf
    return float(t[above[-1] + 1])


@pytest.fixture(scope="module")
def corner_lin():
    return linearize(SPEC, "ball", "corner", joint_damping=False)


def torque_jacobian(law, cube, x0, h=1e-6):
    """Central differences of the law's torque after one tick with respect to the
    plant state."""

    def torque(x):
        return one_tick(law, law_inputs(*ball_inputs(cube, x)))[:3]

    assert np.max(np.abs(torque(x0))) < 1e-12  # the equilibrium needs no torque
    return np.column_stack([(torque(x0 + h * e) - torque(x0 - h * e)) / (2 * h)
                            for e in np.eye(len(x0))])


def match_poles(computed, expected):
    """Pair each expected pole with a distinct computed one (least total distance)."""
    computed = np.asarray(computed)
    expected = np.asarray(expected)
    cost = np.abs(expected[:, None] - computed[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    return computed[cols], np.delete(computed, cols)


# ------------------------------------------------------------------ model and gains


@pytest.mark.parametrize("zeta, omega_n, alpha, gamma, delta", [
    (math.sqrt(2) / 2, 8.2538, 0.2, 105.755, 7136.4),
    (0.5, 12.0, 0.5, 80.0, 3000.0),
    (1.2, 3.0, 1.0, 10.0, 50.0),
])
def test_gain_formula_eq134_against_the_characteristic_polynomial(zeta, omega_n, alpha, gamma, delta):
    """Eq. (132)'s roll/pitch quartic s^4 + (k_d - gamma k_dw) s^3 + (k_p - gamma k_pw) s^2
    + delta k_dw s + delta k_pw must equal (s^2 + 2 zeta w_n s + w_n^2)(s + alpha zeta w_n)^2,
    expanded here by numpy, and the gains are solved from its coefficients."""
    c = np.polymul([1, 2 * zeta * omega_n, omega_n**2],
                   np.polymul([1, alpha * zeta * omega_n], [1, alpha * zeta * omega_n]))
    kdw, kpw = c[3] / delta, c[4] / delta
    expected = FlGains(kp=c[2] + gamma * kpw, kd=c[1] + gamma * kdw, kpw=kpw, kdw=kdw)
    g = fl_gains(zeta, omega_n, alpha, gamma, delta)
    for name in ("kp", "kd", "kpw", "kdw"):
        assert getattr(g, name) == pytest.approx(getattr(expected, name), rel=1e-12), name
    quartic = [1, g.kd - gamma * g.kdw, g.kp - gamma * g.kpw, delta * g.kdw, delta * g.kpw]
    assert np.sort_complex(np.roots(quartic)) == pytest.approx(
        np.sort_complex(designed_roll_pitch_poles(zeta, omega_n, alpha)), rel=1e-6)


def test_alpha_zero_gives_eq125():
    g = fl_gains(0.7, 9.0, 0.0, 100.0, 5000.0)
    assert (g.kp, g.kd, g.kpw, g.kdw) == pytest.approx((81.0, 2 * 0.7 * 9.0, 0.0, 0.0))


def test_model_terms_come_from_the_plant(corner_lin):
    mp = mass_properties(SPEC)
    config = kinds.FeedbackLinearization()
    c = make_controller(config, CUBE)  # what a scenario runs
    m = c.model
    assert m.mass == mp.mass
    np.testing.assert_array_equal(m.r_c, mp.p_BoBcm)
    np.testing.assert_array_equal(m.I_O, mp.I_O)
    np.testing.assert_array_equal(m.I_w, mp.wheel_axial)
    np.testing.assert_allclose(m.Ibar_c, mp.I_O - np.diag(mp.wheel_axial), rtol=0, atol=1e-18)
    # The default omega_n (0 in the config) is the plant's open-loop corner pole, from
    # Drake's Linearize.
    assert config.omega_n == 0.0
    pole = max(e.real for e in corner_lin.eigenvalues())
    assert m.corner_pole == pytest.approx(pole, rel=1e-6)
    assert m.corner_pole == pytest.approx(8.2538, abs=1e-4)  # docs/paper-notes.md
    # Gains from eq. (134) with the plant's gamma and delta.
    assert c.gains == fl_gains(config.zeta, m.corner_pole, config.alpha, m.gamma, m.delta)
    assert m.delta == pytest.approx(m.mass * G * np.linalg.norm(mp.p_BoBcm) / mp.wheel_axial[0])
    # Friction of eq. (76) from the spec: Table 2.
    f = load_robot(ROBOT).wheel_friction
    assert (f.coulomb, f.viscous, f.drag) == (
        USP_FRICTION["tau_c"], USP_FRICTION["b_w"], USP_FRICTION["c_d"])
    assert c.friction == f
    # Defaults: 5 ms, 0.5 N m (spec), zeta = sqrt(2)/2, alpha = 0.2.
    assert (c.period, c.torque_limit, config.zeta, config.alpha) == (0.005, 0.5, math.sqrt(2) / 2, 0.2)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_make_law_is_what_a_scenario_runs(cls):
    """The test's helper and the scenario factory build the same law: same terms, same
    torque at a tick away from the equilibrium (with friction compensation)."""
    a = make_controller(KIND[cls](friction_compensation=True), CUBE)
    b = make_law(cls, friction_compensation=True)
    assert type(a) is cls
    assert (a.gains, a.period, a.torque_limit, a.fall_limit, a.friction) == (
        b.gains, b.period, b.torque_limit, b.fall_limit, b.friction)
    np.testing.assert_array_equal(a.q_ref, b.q_ref)
    u = law_inputs(corner_rotation(CUBE, 3.0).ToQuaternion().wxyz(), [0.1, 0.2, -0.1],
                   [0.3, 0.0, -0.2], [100.0, -20.0, 5.0])
    np.testing.assert_array_equal(one_tick(a, u), one_tick(b, u))


def test_inertia_equals_the_plant_mass_matrix():
    """In body-frame velocities [w_B; w_w] the plant's mass matrix is
    [[I_O, I_w], [I_w, I_w]]: the controller's I_O and I_w (so Ibar_c = I_O - I_w)."""
    diagram, cube = ball_cube(0.0, joint_damping=False)
    plant = cube.plant
    context = plant.CreateDefaultContext()
    m = CubeModel.from_robot(SPEC)
    for rpy in ([0.3, -0.2, 1.0], [0.785, -0.615, -0.262], [-1.0, 0.4, 2.5]):
        x = np.zeros(12)
        x[:3] = rpy
        x[3:6] = [0.4, -1.0, 2.0]
        plant.SetPositionsAndVelocities(context, x)
        R = RotationMatrix(RollPitchYaw(rpy)).matrix()
        T = scipy.linalg.block_diag(R, np.eye(3))
        M = T.T @ plant.CalcMassMatrix(context) @ T
        np.testing.assert_allclose(M[:3, :3], m.I_O, rtol=0, atol=1e-15)
        np.testing.assert_allclose(M[:3, 3:], np.diag(m.I_w), rtol=0, atol=1e-15)
        np.testing.assert_allclose(M[3:, 3:], np.diag(m.I_w), rtol=0, atol=1e-15)


def test_ball_joint_velocity_is_world_angular_velocity():
    diagram, cube = ball_cube(0.0)
    plant = cube.plant
    context = plant.CreateDefaultContext()
    x = np.concatenate([[0.3, -0.5, 1.2, 0, 0, 0], [0.7, -0.2, 1.5, 3.0, 4.0, 5.0]])
    plant.SetPositionsAndVelocities(context, x)
    w_W = plant.EvalBodySpatialVelocityInWorld(context, cube.body).rotational()
    np.testing.assert_allclose(w_W, x[6:9], atol=1e-14)
    q, w_B, th_w, w_w = ball_inputs(cube, x)
    R_WB = plant.EvalBodyPoseInWorld(context, cube.body).rotation()
    np.testing.assert_allclose(R_WB.matrix() @ w_B, w_W, atol=1e-14)
    np.testing.assert_allclose(abs(R_WB.ToQuaternion().wxyz() @ q), 1.0, atol=1e-14)
    np.testing.assert_array_equal(w_w, [3.0, 4.0, 5.0])
    # The true-state law the closed loops run gives the same four inputs.
    truth = TrueState.of(cube).output(np.zeros(0), {"plant_state": x}, 0.0)
    for got, want in zip(truth, (q, w_B, th_w, w_w)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


def test_gravity_term_equals_plant_gravity_generalized_forces():
    """The gravity torque the law compensates, at several orientations, against Drake's
    CalcGravityGeneralizedForces on the ball pivot (world-frame torque about O, since
    the joint's velocities are w_W), mapped to the body frame."""
    diagram, cube = ball_cube(0.0, joint_damping=False)
    plant = cube.plant
    context = plant.CreateDefaultContext()
    # gains zero: leave only the compensation terms
    c = make_law(FeedbackLinearization, gains=FlGains(0.0, 0.0, 0.0, 0.0), friction_compensation=False)
    ref = c.reference_at(0.0)
    rng = np.random.default_rng(3)
    for rpy in [RollPitchYaw(equilibrium_pose(cube, "corner").rotation()).vector(),
                [0.0, 0.0, 0.0], *rng.uniform(-1.5, 1.5, (4, 3))]:
        x = np.zeros(12)
        x[:3] = rpy
        plant.SetPositionsAndVelocities(context, x)
        tau_W = plant.CalcGravityGeneralizedForces(context)
        np.testing.assert_allclose(tau_W[3:], 0.0, atol=1e-15)  # balanced wheels
        R = RotationMatrix(RollPitchYaw(rpy)).matrix()
        tau_B = R.T @ tau_W[:3]
        q, w, th, ww = ball_inputs(cube, x)
        np.testing.assert_allclose(c.model.gravity_torque(R), tau_B, rtol=0, atol=1e-14)
        np.testing.assert_allclose(c.torque_law(q, w, th, ww, ref), tau_B, rtol=0, atol=1e-14)


def test_paper003_gravity_term_is_twice_the_plant():
    """Eqs. (72)-(73), (99): mbar_c g l G(q) Gamma q, with paper 003's q (the quaternion
    of R_WB) and Table 1's masses, is -2 times the plant's gravity torque."""
    mbar_c = USP["m_s"] + 2 * USP["m_w"]
    Gamma = np.array([[1, 1, -1, 0], [1, -1, 0, 1], [-1, 0, -1, 1], [0, 1, 1, 1]], float)
    m = CubeModel.from_robot(SPEC)

    def G_of(q):  # eq. (17)
        qv = q[1:]
        skew = np.array([[0, -qv[2], qv[1]], [qv[2], 0, -qv[0]], [-qv[1], qv[0], 0]])
        return np.hstack([-qv[:, None], q[0] * np.eye(3) - skew])

    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        paper = mbar_c * G * USP["l"] * G_of(q) @ Gamma @ q
        tau_g = m.gravity_torque(RotationMatrix(Quaternion(q)).matrix())
        np.testing.assert_allclose(paper, -2.0 * tau_g, rtol=1e-9, atol=1e-12)
    # and the coefficient: m g |r_c| = mbar_c g l sqrt(3) / 2
    assert m.m_g_rc == pytest.approx(mbar_c * G * USP["l"] * math.sqrt(3) / 2, rel=1e-9)


def test_feedback_linearization_is_exact_on_the_plant():
    """With the FL torque applied, the plant's body angular acceleration is u (eq. 100),
    at states away from the equilibrium with spinning wheels.  The wheels accelerate at
    I_w^-1 tau - u (relative speeds), not at eq. (75)'s I_w^-1 tau."""
    diagram, cube = ball_cube(0.0, joint_damping=False)
    plant = cube.plant
    root = diagram.CreateDefaultContext()
    context = plant.GetMyMutableContextFromRoot(root)
    c = make_law(FeedbackLinearization, friction_compensation=False, yaw_reference=SinusoidalYaw())
    m = c.model
    x_eq = np.concatenate([RollPitchYaw(equilibrium_pose(cube, "corner").rotation()).vector(),
                           np.zeros(9)])
    rng = np.random.default_rng(1)
    for k in range(5):
        x = x_eq.copy()
        x[:3] += rng.uniform(-0.15, 0.15, 3)
        x[3:6] = rng.normal(0, 0.5, 3)
        x[6:9] = rng.uniform(-2, 2, 3)
        x[9:12] = rng.normal(0, 100, 3)
        plant.SetPositionsAndVelocities(context, x)
        q, w, th, ww = ball_inputs(cube, x)
        ref = c.reference_at(0.3 * k, yaw0=0.1)
        tau = c.torque_law(q, w, th, ww, ref)
        assert np.max(np.abs(tau)) < 0.5  # inside the URDF's effort limit, which clamps
        u = c.commanded_acceleration(q, w, th, ww, ref)
        diagram.get_input_port(0).FixValue(root, tau)
        vdot = plant.EvalTimeDerivatives(context).get_generalized_velocity().CopyToVector()
        R = RotationMatrix(RollPitchYaw(x[:3])).matrix()
        w_dot_B = R.T @ vdot[:3]  # d/dt (R^T w_W) = R^T w_W_dot (w x w = 0)
        np.testing.assert_allclose(w_dot_B, u, rtol=1e-10, atol=1e-10 * np.max(np.abs(u)))
        np.testing.assert_allclose(vdot[3:], tau / m.I_w - u, rtol=1e-10, atol=1e-8)
        assert np.max(np.abs(vdot[3:] - tau / m.I_w)) > 1.0


def test_friction_compensation_is_eq76():
    f = load_robot(ROBOT).wheel_friction
    w = np.array([100.0, -20.0, 0.0])
    # eq. (76) as printed: sign(w) (tau_c + b_w |w| + c_d w^2)
    expected = np.array([1, -1, 0]) * (f.coulomb + f.viscous * np.abs(w) + f.drag * w**2)
    np.testing.assert_allclose(wheel_friction_torque(w, f), expected, rtol=1e-15)
    on = make_law(FeedbackLinearization, friction_compensation=True)
    off = make_law(FeedbackLinearization, friction_compensation=False)
    q = corner_rotation(CUBE, 3.0).ToQuaternion().wxyz()
    args = (q, np.array([0.1, 0.2, -0.1]), np.zeros(3), w, on.reference_at(0.0))
    np.testing.assert_allclose(on.torque_law(*args) - off.torque_law(*args), expected, atol=1e-15)


# ------------------------------------------------------------------ linear closed loop


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_closed_loop_poles_are_the_designed_ones(cls, corner_lin):
    """A + B K with K the controller's torque Jacobian (central differences through one
    tick) contains the designed roll/pitch poles twice, within 1 %.  The other four are
    the yaw loop s^2 + (k_d - g k_dw) s + (k_p - g k_pw), g = I_O,diag / I_a, and a double
    zero: the vertical angular momentum, which no wheel torque changes, and its integral.
    The same holds (stable but for the double 1) for the ZOH loop at the 5 ms period."""
    lin = corner_lin
    _, cube = ball_cube(0.0, joint_damping=False)
    c = make_law(cls, yaw_from_first_sample=False, friction_compensation=False)
    K = torque_jacobian(c, cube, lin.x0)
    ev = np.linalg.eigvals(lin.A + lin.B @ K)
    design = designed_roll_pitch_poles(math.sqrt(2) / 2, c.model.corner_pole, 0.2)
    matched, rest = match_poles(ev, np.concatenate([design, design]))
    np.testing.assert_allclose(matched, np.concatenate([design, design]),
                               rtol=0, atol=0.01 * np.min(np.abs(design)))
    yaw = yaw_poles(c.gains, c.model)
    matched_yaw, none = match_poles(rest, yaw)
    assert len(none) == 0
    np.testing.assert_allclose(matched_yaw[:2], yaw[:2], rtol=0, atol=0.01 * np.abs(yaw[0]))
    assert np.all(np.abs(matched_yaw[2:]) < 1e-4)
    assert np.all(np.delete(ev, np.argsort(np.abs(ev))[:2]).real < -1.0)
    # Sampled-data loop: the controller holds the torque computed from the tick's sample.
    n, nu = lin.B.shape
    M = np.zeros((n + nu, n + nu))
    M[:n, :n], M[:n, n:] = lin.A, lin.B
    E = scipy.linalg.expm(M * c.period)
    z = np.linalg.eigvals(E[:n, :n] + E[:n, n:] @ K)
    mags = np.sort(np.abs(z))
    assert mags[-2:] == pytest.approx([1.0, 1.0], abs=1e-6)
    assert mags[-3] < 0.995


def test_euler_pd_is_the_linearization_of_fl(corner_lin):
    _, cube = ball_cube(0.0)
    kw = dict(yaw_from_first_sample=False, friction_compensation=False)
    K_fl = torque_jacobian(make_law(FeedbackLinearization, **kw), cube, corner_lin.x0)
    K_pd = torque_jacobian(make_law(EulerPd, **kw), cube, corner_lin.x0)
    np.testing.assert_allclose(K_pd, K_fl, rtol=0, atol=1e-6 * np.max(np.abs(K_fl)))


# ------------------------------------------------------------ nonlinear simulations


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_exp1_release_10deg_settles(cls):
    """Paper 003 Exp. 1: released 10 deg from the corner, the cube settles in under 1 s and
    the wheel speeds decay in ~5 s.  Measured (drake 1.51 and 1.58): FL settles
    (|w| < 0.05 rad/s) at 0.905 s, wheels below 5 % of their 182 rad/s peak at 3.805 s;
    EulerPd 0.885 s and 4.41 s (181 rad/s).  (Tilted about the horizontal axis
    (1, 0.4, 0), not the scenario's world x: both roll and pitch are excited.)"""
    r = simulate(corner_scenario(cls, 6.0), rotation=corner_rotation(CUBE, 10.0))
    assert r.tilt_deg[0] == pytest.approx(10.0, abs=1e-6)
    settle = time_after_which(r.t, np.linalg.norm(r.w, axis=1), 0.05)
    wheel = np.max(np.abs(r.w_w), axis=1)
    decay = time_after_which(r.t, wheel, 0.05 * wheel.max())
    assert settle < 1.0
    assert decay < 6.0
    assert 100.0 < wheel.max() < 300.0
    assert r.tilt_deg[-1] < 0.1
    assert np.max(np.abs(r.tau)) <= 0.5
    assert not r.fallen.any()


@pytest.mark.parametrize("cls, peak_deg", [(FeedbackLinearization, 5.45), (EulerPd, 3.86)])
def test_exp3_disturbance_02Nm_02s_on_x_and_y_motors(cls, peak_deg):
    """Paper 003 Exp. 3: 0.2 N m for 0.2 s added on the x and y motors.  The paper's
    linear controller did not recover; on this plant with the true state both do.
    Measured peak tilt: FL 5.45 deg, EulerPd 3.86 deg."""
    r = simulate(corner_scenario(cls, 3.0, disturbance=(0.5, 0.2, [0.2, 0.2, 0.0])))
    assert r.tilt_deg.max() == pytest.approx(peak_deg, abs=0.5)
    assert r.tilt_deg[-1] < 0.5
    assert not r.fallen.any()


def test_exp3_larger_disturbance_separates_fl_from_pd():
    """At 0.5 N m for 0.2 s FL recovers (peak tilt 26.4 deg) and EulerPd falls: the
    paper's conclusion, at a larger disturbance than its 0.2 N m."""
    pulse = (0.5, 0.2, [0.5, 0.5, 0.0])
    fl = simulate(corner_scenario(FeedbackLinearization, 3.0, disturbance=pulse))
    assert 15.0 < fl.tilt_deg.max() < 35.0
    assert fl.tilt_deg[-1] < 2.0 and not fl.fallen.any()
    pd = simulate(corner_scenario(EulerPd, 3.0, disturbance=pulse))
    assert pd.fallen[-1] == 1.0
    assert np.all(pd.tau[-1] == 0.0)


def test_exp2_sinusoidal_yaw_reference():
    """Paper 003 Exp. 2: a 30 deg, 0.2 Hz yaw reference about the vertical, from an
    initial yaw of 40 deg (the first sample sets the reference's yaw).  Measured: yaw
    error <= 1.48 deg (the start, where the sine asks for full speed from rest), 0.29 deg
    after 1 s; wheel speeds <= 14.0 rad/s, no growth from one period to the next.

    The reference is the law's: its latched yaw and start time read from the controller's
    state at the end (one LawSystem per law, ``form="laws"``), q_ref(t) from
    ``reference_at``, checked against the system's ``reference_quaternion`` output."""
    s = corner_scenario(FeedbackLinearization, 10.0, yaw_amplitude_deg=30.0, yaw_frequency_hz=0.2)
    r = simulate(s, rotation=corner_rotation(CUBE, yaw=0.7), form="laws")
    law = r.sd.controller
    assert law.yaw_reference == SinusoidalYaw(math.radians(30), 0.2)
    port = r.sd.ports[f"{law.name}.reference_quaternion"]
    system_context = port.get_system().GetMyContextFromRoot(r.context)
    latched, yaw0, t0 = system_context.get_discrete_state(0).CopyToVector()[latch_indices(law)]
    assert latched == 1.0 and t0 == 0.0
    q_ref = np.array([law.reference_at(t, yaw0, t0).q for t in r.t])
    np.testing.assert_allclose(port.Eval(system_context), law.reference_at(r.t[-1], yaw0, t0).q,
                               rtol=0, atol=1e-15)
    ref_yaw0 = yaw_twist(quat_multiply(q_ref[0], quat_conj(law.q_ref)))
    assert ref_yaw0 == pytest.approx(0.7, abs=1e-9)
    err = np.degrees([yaw_twist(quat_multiply(q, quat_conj(qr))) for q, qr in zip(r.q, q_ref)])
    assert np.max(np.abs(err)) < 2.5
    assert np.max(np.abs(err[r.t > 1.0])) < 0.6
    # the reference did move the body: 30 deg each way
    body_yaw = np.degrees([yaw_twist(quat_multiply(q, quat_conj(q_ref[0]))) for q in r.q])
    assert body_yaw.max() == pytest.approx(30.0, abs=1.0)
    assert body_yaw.min() == pytest.approx(-30.0, abs=1.0)
    wheel = np.max(np.abs(r.w_w), axis=1)
    assert wheel.max() < 20.0
    first, second = wheel[(r.t > 0) & (r.t <= 5)], wheel[r.t > 5]
    assert second.max() < 1.05 * first.max()
    assert r.tilt_deg.max() < 0.5
    assert not r.fallen.any()


# ------------------------------------------------------------ the discrete system


def _controller_alone(law, q, w=np.zeros(3), th_w=np.zeros(3), w_w=np.zeros(3)):
    """The law as one Drake system (``LawSystem``), its inputs fixed."""
    system = LawSystem(law)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    for name, v in law_inputs(q, w, th_w, w_w).items():
        system.GetInputPort(name).FixValue(context, v)
    return system, simulator, context


def _corner_q(tilt_deg=0.0, yaw=0.0, axis=(1.0, 0.4, 0.0)):
    return corner_rotation(CUBE, tilt_deg, axis, yaw).ToQuaternion().wxyz()


def test_yaw_from_first_sample():
    """At the corner but 0.7 rad off in yaw: with the default the reference takes the
    first sample's yaw and no torque is needed; without it the controller turns the cube."""
    q = _corner_q(yaw=0.7)
    for cls in CONTROLLERS:
        c = make_law(cls)
        system, simulator, context = _controller_alone(c, q)
        simulator.AdvanceTo(0.02)
        assert np.max(np.abs(system.GetOutputPort("torque").Eval(context))) < 1e-12
        c2 = make_law(cls, yaw_from_first_sample=False)
        system, simulator, context = _controller_alone(c2, q)
        simulator.AdvanceTo(0.02)
        assert np.max(np.abs(system.GetOutputPort("torque").Eval(context))) > 0.1
        # ... unless the reference's yaw is set by hand (the latch in the law's state)
        c3 = make_law(cls, yaw_from_first_sample=False)
        system, simulator, context = _controller_alone(c3, q)
        x = c3.initial_state()
        x[latch_indices(c3)] = [1.0, 0.7, 0.0]
        context.SetDiscreteState(0, x)
        simulator.AdvanceTo(0.02)
        assert np.max(np.abs(system.GetOutputPort("torque").Eval(context))) < 1e-12


def test_torque_is_held_between_ticks():
    c = make_law(FeedbackLinearization)
    system, simulator, context = _controller_alone(c, _corner_q())
    simulator.Initialize()  # the initialization tick latches the reference at t = 0
    quaternion = system.GetInputPort("quaternion")
    quaternion.FixValue(context, _corner_q(2.0))
    simulator.AdvanceTo(0.0051)  # the tick at 5 ms samples the 2 deg tilt
    held = system.GetOutputPort("torque").Eval(context).copy()
    assert np.max(np.abs(held)) > 0.01
    quaternion.FixValue(context, _corner_q(4.0))
    simulator.AdvanceTo(0.0099)
    np.testing.assert_array_equal(system.GetOutputPort("torque").Eval(context), held)
    simulator.AdvanceTo(0.0101)
    assert np.max(np.abs(system.GetOutputPort("torque").Eval(context) - held)) > 0.01


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_saturation(cls):
    q = _corner_q(15.0)
    w = np.array([2.0, -1.0, 0.5])
    c = make_law(cls, friction_compensation=False)
    raw = c.torque_law(q, w, np.zeros(3), np.zeros(3), c.reference_at(0.0))
    assert np.max(np.abs(raw)) > 0.5
    tau, fallen = c.output(one_tick(c, law_inputs(q, w)), {}, 0.0)[:2]
    np.testing.assert_allclose(tau, np.clip(raw, -0.5, 0.5), atol=1e-12)
    assert np.max(np.abs(tau)) == 0.5
    assert fallen[0] == 0.0
    c = make_law(cls, torque_limit=0.1, friction_compensation=False)
    tau = c.output(one_tick(c, law_inputs(q)), {}, 0.0)[0]
    assert np.max(np.abs(tau)) == pytest.approx(0.1)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_bad_sample_gives_zero_torque(cls):
    c = make_law(cls)
    system, simulator, context = _controller_alone(c, _corner_q(5.0))
    torque, fallen = system.GetOutputPort("torque"), system.GetOutputPort("fallen")
    simulator.AdvanceTo(0.001)
    assert np.max(np.abs(torque.Eval(context))) > 0.01
    system.GetInputPort("angular_velocity").FixValue(context, [math.nan, 0.0, 0.0])
    simulator.AdvanceTo(0.006)
    np.testing.assert_array_equal(torque.Eval(context), np.zeros(3))
    system.GetInputPort("angular_velocity").FixValue(context, np.zeros(3))
    system.GetInputPort("quaternion").FixValue(context, np.zeros(4))
    simulator.AdvanceTo(0.011)
    np.testing.assert_array_equal(torque.Eval(context), np.zeros(3))
    assert fallen.Eval(context)[0] == 0.0


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_fall_detector_latches(cls):
    c = make_law(cls)
    system, simulator, context = _controller_alone(c, _corner_q(0.0))
    torque, fallen = system.GetOutputPort("torque"), system.GetOutputPort("fallen")
    quaternion = system.GetInputPort("quaternion")
    simulator.Initialize()
    quaternion.FixValue(context, _corner_q(35.0))  # inside the 39 deg limit
    simulator.AdvanceTo(0.011)
    assert fallen.Eval(context)[0] == 0.0
    assert np.max(np.abs(torque.Eval(context))) > 0.1
    quaternion.FixValue(context, _corner_q(40.0))  # beyond it
    simulator.AdvanceTo(0.021)
    assert fallen.Eval(context)[0] == 1.0
    np.testing.assert_array_equal(torque.Eval(context), np.zeros(3))
    quaternion.FixValue(context, _corner_q(1.0))  # back up: stays off
    simulator.AdvanceTo(0.1)
    assert fallen.Eval(context)[0] == 1.0
    np.testing.assert_array_equal(torque.Eval(context), np.zeros(3))
    # the tilt is measured from the reference, whatever the yaw
    c2 = make_law(cls, fall_limit=math.radians(10.0))
    x = one_tick(c2, law_inputs(_corner_q(12.0, yaw=2.0)))
    assert c2.output(x, {}, 0.0)[1][0] == 1.0
    internal = x[c2.num_wheels + 1:]
    assert c2.tilt(internal, (_corner_q(12.0, yaw=2.0),), 0.0) == pytest.approx(math.radians(12.0))


@pytest.mark.parametrize("cls", CONTROLLERS)
@pytest.mark.parametrize("name, value", [
    ("zeta", 0.0), ("zeta", -0.5), ("omega_n", -8.0),
    ("alpha", -0.1), ("period", 0.0), ("period", -0.005), ("zeta", math.nan),
])
def test_bad_parameters_raise(cls, name, value):
    """Through the scenario's kind and factory; the law's own checks prefix the law's
    name (``controller_feedback_linearization: period: 0.0 ...``)."""
    with pytest.raises(ValueError, match=rf"(^|: ){name}: {value!r}"):
        make_controller(KIND[cls](**{name: value}), CUBE)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_omega_n_zero_is_the_plant_pole(cls):
    """omega_n = 0 (a scenario's default) is not an error but the plant's corner pole."""
    c = make_controller(KIND[cls](omega_n=0.0), CUBE)
    m = c.model
    assert c.gains == make_controller(KIND[cls](omega_n=m.corner_pole), CUBE).gains
    assert c.gains == fl_gains(math.sqrt(2) / 2, m.corner_pole, 0.2, m.gamma, m.delta)


def test_bad_reference_and_limits_raise():
    model = CubeModel.from_robot(SPEC)
    gains = design_gains(model)
    for bad in ([0, 0, 0, 0], [1.0, 0.0, 0.0], [math.nan, 0.0, 0.0, 1.0]):
        with pytest.raises(LawError, match="reference"):
            FeedbackLinearization(model, gains, bad)
    with pytest.raises(ValueError):
        FeedbackLinearization(model, gains, "edge")  # not a quaternion
    with pytest.raises(ValueError, match="torque_limit"):
        make_law(FeedbackLinearization, torque_limit=0.0)
    with pytest.raises(ValueError, match="fall_limit"):
        make_law(FeedbackLinearization, fall_limit=-1.0)
    with pytest.raises(ValueError, match="fall_limit"):
        make_controller(kinds.FeedbackLinearization(fall_limit_deg=-1.0), CUBE)
    with pytest.raises(ValueError, match="yaw_reference.frequency"):
        SinusoidalYaw(0.5, 0.0)
    with pytest.raises(ReducedModelError, match="wheel axes"):
        make_controller(kinds.FeedbackLinearization(),
                        build_cube_diagram(load_robot("cube1d"), PlantConfig.of("ball"))[1])
    make_law(FeedbackLinearization, alpha=0.0)  # alpha = 0 is eq. (125): allowed
