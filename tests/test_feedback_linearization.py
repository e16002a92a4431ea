"""Paper 003's quaternion feedback linearization (FL) and its linear Euler-angle PD baseline.

Every model term of the controllers comes from the plant; these tests check each against
Drake (gravity generalized forces, mass matrix, time derivatives, Linearize), then the
closed loop: linearized poles against the design of eq. (134), and nonlinear simulations
of paper 003's experiments on the ball pivot with the true state.

Simulation set-up (``simulate``): discrete plant at 1 ms on the ball pivot, no joint
damping; the wheel-bearing friction of eq. (76) with Table 2's values is applied by a
helper (``WheelLoads``) on the wheel joints, so that the controllers' friction
compensation has something to cancel.  Exp. 3's disturbance is extra torque on the x and
y motors (on the wheel joints, so the body feels -0.2 N m about body x and y), as the
paper applied it; like any motor torque it is internal and leaves the angular momentum
unchanged.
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
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from cubli_drake.analysis import linearize
from cubli_drake.control.euler_pd import EulerPd
from cubli_drake.control.feedback_linearization import (
    CubeModel,
    FeedbackLinearization,
    FlGains,
    SinusoidalYaw,
    designed_roll_pitch_poles,
    fl_gains,
    quat_conj,
    quat_multiply,
    wheel_friction_torque,
    yaw_poles,
    yaw_twist,
)
from cubli_drake.plant import (
    PlantConfig,
    add_cube_plant,
    build_cube_diagram,
    equilibrium_pose,
    mass_properties,
    set_equilibrium,
)
from cubli_drake.robots import load_robot
from paper_values import G, USP, USP_FRICTION

ROBOT = "cubli_usp"
CONTROLLERS = [FeedbackLinearization, EulerPd]


# ------------------------------------------------------------------------ helpers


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


class BallTrueState(LeafSystem):
    """Plant state -> the four controller inputs (``ball_inputs``)."""

    def __init__(self, cube):
        super().__init__()
        self._cube = cube
        n = cube.plant.num_positions() + cube.plant.num_velocities()
        self._x = self.DeclareVectorInputPort("plant_state", n)
        for i, (name, size) in enumerate(
            [("quaternion", 4), ("angular_velocity", 3), ("wheel_angle", 3), ("wheel_speed", 3)]
        ):
            self.DeclareVectorOutputPort(name, size, lambda c, o, i=i: o.SetFromVector(
                ball_inputs(self._cube, self._x.Eval(c))[i]))


class WheelLoads(LeafSystem):
    """Generalized forces on the wheel joints: -tau_f(w_w) of eq. (76) (Table 2) and an
    optional pulse ``(t0, duration, torques)`` of extra motor torque."""

    def __init__(self, cube, friction=True, pulse=None):
        super().__init__()
        plant = cube.plant
        self._nq, self._nv = plant.num_positions(), plant.num_velocities()
        self._wv = cube.wheel_speed_indices()
        self._friction = cube.robot.wheel_friction if friction else None
        self._pulse = pulse
        self._x = self.DeclareVectorInputPort("plant_state", self._nq + self._nv)
        self.DeclareVectorOutputPort("generalized_force", self._nv, self._calc)

    def _calc(self, context, out):
        x = self._x.Eval(context)
        f = np.zeros(self._nv)
        if self._friction is not None:
            f[self._wv] -= wheel_friction_torque(x[[self._nq + i for i in self._wv]], self._friction)
        if self._pulse is not None:
            t0, duration, torque = self._pulse
            if t0 <= context.get_time() < t0 + duration:
                f[self._wv] += torque
        out.SetFromVector(f)


def corner_rotation(cube, tilt_deg=0.0, axis=(1.0, 0.4, 0.0), yaw=0.0) -> RotationMatrix:
    """The corner equilibrium turned by ``yaw`` about the vertical, then tilted."""
    tilt = RotationMatrix(AngleAxis(math.radians(tilt_deg), np.asarray(axis) / np.linalg.norm(axis)))
    return tilt.multiply(RotationMatrix.MakeZRotation(yaw)).multiply(
        equilibrium_pose(cube, "corner").rotation())


def simulate(controller, duration, *, tilt_deg=0.0, axis=(1.0, 0.4, 0.0), yaw=0.0, pulse=None,
             time_step=1e-3):
    builder = DiagramBuilder()
    cube = add_cube_plant(builder, ROBOT, PlantConfig(pivot="ball", time_step=time_step,
                                                      joint_damping=False))
    truth = builder.AddSystem(BallTrueState(cube))
    loads = builder.AddSystem(WheelLoads(cube, pulse=pulse))
    builder.AddSystem(controller)
    state = cube.plant.get_state_output_port()
    builder.Connect(state, truth.get_input_port(0))
    builder.Connect(state, loads.get_input_port(0))
    builder.Connect(loads.get_output_port(0), cube.plant.get_applied_generalized_force_input_port())
    for name in ("quaternion", "angular_velocity", "wheel_angle", "wheel_speed"):
        builder.Connect(truth.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(controller.GetOutputPort("torque"), cube.plant.get_actuation_input_port())
    period = controller.period
    logs = {
        "x": LogVectorOutput(state, builder, period),
        "tau": LogVectorOutput(controller.GetOutputPort("torque"), builder, period),
        "fallen": LogVectorOutput(controller.GetOutputPort("fallen"), builder, period),
        "ref": LogVectorOutput(controller.GetOutputPort("reference_quaternion"), builder, period),
    }
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = cube.plant.GetMyMutableContextFromRoot(context)
    set_equilibrium(cube, plant_context, "corner")
    R = corner_rotation(cube, tilt_deg, axis, yaw)
    cube.pivot_joint.set_angles(plant_context, RollPitchYaw(R).vector())
    simulator.AdvanceTo(duration)
    out = {k: log.FindLog(context) for k, log in logs.items()}
    t = out["x"].sample_times()
    X = out["x"].data().T
    up = controller.model.up_B
    quats, w_B, w_w = [], [], []
    for x in X:
        q, w, _, ww = ball_inputs(cube, x)
        quats.append(q)
        w_B.append(w)
        w_w.append(ww)
    quats = np.array(quats)
    tilt = np.array([math.degrees(math.acos(np.clip((RotationMatrix(
        RollPitchYaw(x[:3])).matrix() @ up)[2], -1.0, 1.0))) for x in X])
    return SimpleNamespace(
        t=t, x=X, q=quats, w=np.array(w_B), w_w=np.array(w_w), tilt_deg=tilt,
        tau=out["tau"].data().T, fallen=out["fallen"].data().T[:, 0],
        q_ref=out["ref"].data().T, cube=cube,
    )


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
    return linearize(ROBOT, "ball", "corner", joint_damping=False)


def torque_jacobian(controller, cube, x0, h=1e-6):
    """Central differences of the controller's held torque (one tick through the System)
    with respect to the plant state."""
    context = controller.CreateDefaultContext()

    def torque(x):
        for i, value in enumerate(ball_inputs(cube, x)):
            controller.get_input_port(i).FixValue(context, value)
        return np.array(controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value())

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
    mp = mass_properties(ROBOT)
    c = FeedbackLinearization(ROBOT)
    m = c.model
    assert m.mass == mp.mass
    np.testing.assert_array_equal(m.r_c, mp.p_BoBcm)
    np.testing.assert_array_equal(m.I_O, mp.I_O)
    np.testing.assert_array_equal(m.I_w, mp.wheel_axial)
    np.testing.assert_allclose(m.Ibar_c, mp.I_O - np.diag(mp.wheel_axial), rtol=0, atol=1e-18)
    # The default omega_n is the plant's open-loop corner pole, from Drake's Linearize.
    pole = max(e.real for e in corner_lin.eigenvalues())
    assert c.omega_n == pytest.approx(pole, rel=1e-6)
    assert c.omega_n == pytest.approx(8.2538, abs=1e-4)  # docs/paper-notes.md
    # Gains from eq. (134) with the plant's gamma and delta.
    assert c.gains == fl_gains(c.zeta, c.omega_n, c.alpha, m.gamma, m.delta)
    assert m.delta == pytest.approx(m.mass * G * np.linalg.norm(mp.p_BoBcm) / mp.wheel_axial[0])
    # Friction of eq. (76) from the spec: Table 2.
    f = load_robot(ROBOT).wheel_friction
    assert (f.coulomb, f.viscous, f.drag) == (
        USP_FRICTION["tau_c"], USP_FRICTION["b_w"], USP_FRICTION["c_d"])
    # Defaults: 5 ms, 0.5 N m (spec), zeta = sqrt(2)/2, alpha = 0.2.
    assert (c.period, c.torque_limit, c.zeta, c.alpha) == (0.005, 0.5, math.sqrt(2) / 2, 0.2)


def test_inertia_equals_the_plant_mass_matrix():
    """In body-frame velocities [w_B; w_w] the plant's mass matrix is
    [[I_O, I_w], [I_w, I_w]]: the controller's I_O and I_w (so Ibar_c = I_O - I_w)."""
    diagram, cube = build_cube_diagram(ROBOT, PlantConfig(pivot="ball", time_step=0.0,
                                                          joint_damping=False))
    plant = cube.plant
    context = plant.CreateDefaultContext()
    m = CubeModel.from_robot(ROBOT)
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
    diagram, cube = build_cube_diagram(ROBOT, PlantConfig(pivot="ball", time_step=0.0))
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


def test_gravity_term_equals_plant_gravity_generalized_forces():
    """The gravity torque the law compensates, at several orientations, against Drake's
    CalcGravityGeneralizedForces on the ball pivot (world-frame torque about O, since
    the joint's velocities are w_W), mapped to the body frame."""
    diagram, cube = build_cube_diagram(ROBOT, PlantConfig(pivot="ball", time_step=0.0,
                                                          joint_damping=False))
    plant = cube.plant
    context = plant.CreateDefaultContext()
    c = FeedbackLinearization(ROBOT, friction_compensation=False)
    c.gains = FlGains(0.0, 0.0, 0.0, 0.0)  # leave only the compensation terms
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
    m = CubeModel.from_robot(ROBOT)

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
    diagram, cube = build_cube_diagram(ROBOT, PlantConfig(pivot="ball", time_step=0.0,
                                                          joint_damping=False))
    plant = cube.plant
    root = diagram.CreateDefaultContext()
    context = plant.GetMyMutableContextFromRoot(root)
    c = FeedbackLinearization(ROBOT, friction_compensation=False, yaw_reference=SinusoidalYaw())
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
    expected = np.array([1, -1, 0]) * (f.coulomb + f.viscous * np.abs(w) + f.drag * w**2)
    np.testing.assert_allclose(wheel_friction_torque(w, f), expected, rtol=1e-15)
    on = FeedbackLinearization(ROBOT)
    off = FeedbackLinearization(ROBOT, friction_compensation=False)
    q = corner_rotation(build_cube_diagram(ROBOT, PlantConfig(pivot="ball"))[1], 3.0).ToQuaternion().wxyz()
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
    _, cube = build_cube_diagram(ROBOT, PlantConfig(pivot="ball", time_step=0.0,
                                                    joint_damping=False))
    c = cls(ROBOT, yaw_from_first_sample=False, friction_compensation=False)
    K = torque_jacobian(c, cube, lin.x0)
    ev = np.linalg.eigvals(lin.A + lin.B @ K)
    design = designed_roll_pitch_poles(c.zeta, c.omega_n, c.alpha)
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
    _, cube = build_cube_diagram(ROBOT, PlantConfig(pivot="ball", time_step=0.0))
    kw = dict(yaw_from_first_sample=False, friction_compensation=False)
    K_fl = torque_jacobian(FeedbackLinearization(ROBOT, **kw), cube, corner_lin.x0)
    K_pd = torque_jacobian(EulerPd(ROBOT, **kw), cube, corner_lin.x0)
    np.testing.assert_allclose(K_pd, K_fl, rtol=0, atol=1e-6 * np.max(np.abs(K_fl)))


# ------------------------------------------------------------ nonlinear simulations


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_exp1_release_10deg_settles(cls):
    """Paper 003 Exp. 1: released 10 deg from the corner, the cube settles in under 1 s and
    the wheel speeds decay in ~5 s.  Measured (drake 1.51 and 1.58): FL settles
    (|w| < 0.05 rad/s) at 0.905 s, wheels below 5 % of their 182 rad/s peak at 3.81 s;
    EulerPd 0.885 s and 4.42 s (181 rad/s)."""
    r = simulate(cls(ROBOT), 6.0, tilt_deg=10.0)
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


@pytest.mark.parametrize("cls, peak_deg", [(FeedbackLinearization, 5.47), (EulerPd, 3.86)])
def test_exp3_disturbance_02Nm_02s_on_x_and_y_motors(cls, peak_deg):
    """Paper 003 Exp. 3: 0.2 N m for 0.2 s added on the x and y motors.  The paper's
    linear controller did not recover; on this plant with the true state both do.
    Measured peak tilt: FL 5.47 deg, EulerPd 3.86 deg."""
    r = simulate(cls(ROBOT), 3.0, pulse=(0.5, 0.2, np.array([0.2, 0.2, 0.0])))
    assert r.tilt_deg.max() == pytest.approx(peak_deg, abs=0.5)
    assert r.tilt_deg[-1] < 0.5
    assert not r.fallen.any()


def test_exp3_larger_disturbance_separates_fl_from_pd():
    """At 0.5 N m for 0.2 s FL recovers (peak tilt 25.7 deg) and EulerPd falls: the
    paper's conclusion, at a larger disturbance than its 0.2 N m."""
    pulse = (0.5, 0.2, np.array([0.5, 0.5, 0.0]))
    fl = simulate(FeedbackLinearization(ROBOT), 3.0, pulse=pulse)
    assert 15.0 < fl.tilt_deg.max() < 35.0
    assert fl.tilt_deg[-1] < 2.0 and not fl.fallen.any()
    pd = simulate(EulerPd(ROBOT), 3.0, pulse=pulse)
    assert pd.fallen[-1] == 1.0
    assert np.all(pd.tau[-1] == 0.0)


def test_exp2_sinusoidal_yaw_reference():
    """Paper 003 Exp. 2: a 30 deg, 0.2 Hz yaw reference about the vertical, from an
    initial yaw of 40 deg (the first sample sets the reference's yaw).  Measured: yaw
    error <= 1.48 deg (the start, where the sine asks for full speed from rest), 0.29 deg
    after 1 s; wheel speeds <= 14.0 rad/s, no growth from one period to the next."""
    r = simulate(FeedbackLinearization(ROBOT, yaw_reference=SinusoidalYaw(math.radians(30), 0.2)),
                 10.0, yaw=0.7)
    ref_yaw0 = yaw_twist(quat_multiply(r.q_ref[0], quat_conj(FeedbackLinearization(ROBOT).q_ref)))
    assert ref_yaw0 == pytest.approx(0.7, abs=1e-9)
    err = np.degrees([yaw_twist(quat_multiply(q, quat_conj(qr))) for q, qr in zip(r.q, r.q_ref)])
    assert np.max(np.abs(err)) < 2.5
    assert np.max(np.abs(err[r.t > 1.0])) < 0.6
    # the reference did move the body: 30 deg each way
    body_yaw = np.degrees([yaw_twist(quat_multiply(q, quat_conj(r.q_ref[0]))) for q in r.q])
    assert body_yaw.max() == pytest.approx(30.0, abs=1.0)
    assert body_yaw.min() == pytest.approx(-30.0, abs=1.0)
    wheel = np.max(np.abs(r.w_w), axis=1)
    assert wheel.max() < 20.0
    first, second = wheel[(r.t > 0) & (r.t <= 5)], wheel[r.t > 5]
    assert second.max() < 1.05 * first.max()
    assert r.tilt_deg.max() < 0.5
    assert not r.fallen.any()


# ------------------------------------------------------------ the discrete system


def _controller_alone(c, q, w=np.zeros(3), th_w=np.zeros(3), w_w=np.zeros(3)):
    simulator = Simulator(c)
    context = simulator.get_mutable_context()
    for i, v in enumerate((q, w, th_w, w_w)):
        c.get_input_port(i).FixValue(context, v)
    return simulator, context


def _corner_q(tilt_deg=0.0, yaw=0.0, axis=(1.0, 0.4, 0.0)):
    _, cube = build_cube_diagram(ROBOT, PlantConfig(pivot="ball"))
    return corner_rotation(cube, tilt_deg, axis, yaw).ToQuaternion().wxyz()


def test_yaw_from_first_sample():
    """At the corner but 0.7 rad off in yaw: with the default the reference takes the
    first sample's yaw and no torque is needed; without it the controller turns the cube."""
    q = _corner_q(yaw=0.7)
    for cls in CONTROLLERS:
        c = cls(ROBOT)
        simulator, context = _controller_alone(c, q)
        simulator.AdvanceTo(0.02)
        assert np.max(np.abs(c.GetOutputPort("torque").Eval(context))) < 1e-12
        c2 = cls(ROBOT, yaw_from_first_sample=False)
        simulator, context = _controller_alone(c2, q)
        simulator.AdvanceTo(0.02)
        assert np.max(np.abs(c2.GetOutputPort("torque").Eval(context))) > 0.1
        # ... unless the reference's yaw is set by hand
        c3 = cls(ROBOT, yaw_from_first_sample=False)
        simulator, context = _controller_alone(c3, q)
        c3.set_reference_yaw(context, 0.7)
        simulator.AdvanceTo(0.02)
        assert np.max(np.abs(c3.GetOutputPort("torque").Eval(context))) < 1e-12


def test_torque_is_held_between_ticks():
    c = FeedbackLinearization(ROBOT)
    simulator, context = _controller_alone(c, _corner_q())
    simulator.Initialize()  # the initialization tick latches the reference at t = 0
    c.get_input_port(0).FixValue(context, _corner_q(2.0))
    simulator.AdvanceTo(0.0051)  # the tick at 5 ms samples the 2 deg tilt
    held = c.GetOutputPort("torque").Eval(context).copy()
    assert np.max(np.abs(held)) > 0.01
    c.get_input_port(0).FixValue(context, _corner_q(4.0))
    simulator.AdvanceTo(0.0099)
    np.testing.assert_array_equal(c.GetOutputPort("torque").Eval(context), held)
    simulator.AdvanceTo(0.0101)
    assert np.max(np.abs(c.GetOutputPort("torque").Eval(context) - held)) > 0.01


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_saturation(cls):
    q = _corner_q(15.0)
    c = cls(ROBOT, friction_compensation=False)
    raw = c.torque_law(q, np.array([2.0, -1.0, 0.5]), np.zeros(3), np.zeros(3), c.reference_at(0.0))
    assert np.max(np.abs(raw)) > 0.5
    simulator, context = _controller_alone(c, q, w=np.array([2.0, -1.0, 0.5]))
    simulator.AdvanceTo(0.001)
    tau = c.GetOutputPort("torque").Eval(context)
    np.testing.assert_allclose(tau, np.clip(raw, -0.5, 0.5), atol=1e-12)
    assert np.max(np.abs(tau)) == 0.5
    c = cls(ROBOT, torque_limit=0.1, friction_compensation=False)
    simulator, context = _controller_alone(c, q)
    simulator.AdvanceTo(0.001)
    assert np.max(np.abs(c.GetOutputPort("torque").Eval(context))) == pytest.approx(0.1)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_bad_sample_gives_zero_torque(cls):
    c = cls(ROBOT)
    simulator, context = _controller_alone(c, _corner_q(5.0))
    simulator.AdvanceTo(0.001)
    assert np.max(np.abs(c.GetOutputPort("torque").Eval(context))) > 0.01
    c.get_input_port(1).FixValue(context, [math.nan, 0.0, 0.0])
    simulator.AdvanceTo(0.006)
    np.testing.assert_array_equal(c.GetOutputPort("torque").Eval(context), np.zeros(3))
    c.get_input_port(1).FixValue(context, np.zeros(3))
    c.get_input_port(0).FixValue(context, np.zeros(4))
    simulator.AdvanceTo(0.011)
    np.testing.assert_array_equal(c.GetOutputPort("torque").Eval(context), np.zeros(3))
    assert c.GetOutputPort("fallen").Eval(context)[0] == 0.0


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_fall_detector_latches(cls):
    c = cls(ROBOT)
    simulator, context = _controller_alone(c, _corner_q(0.0))
    simulator.Initialize()
    c.get_input_port(0).FixValue(context, _corner_q(35.0))  # inside the 39 deg limit
    simulator.AdvanceTo(0.011)
    assert c.GetOutputPort("fallen").Eval(context)[0] == 0.0
    assert np.max(np.abs(c.GetOutputPort("torque").Eval(context))) > 0.1
    c.get_input_port(0).FixValue(context, _corner_q(40.0))  # beyond it
    simulator.AdvanceTo(0.021)
    assert c.GetOutputPort("fallen").Eval(context)[0] == 1.0
    np.testing.assert_array_equal(c.GetOutputPort("torque").Eval(context), np.zeros(3))
    c.get_input_port(0).FixValue(context, _corner_q(1.0))  # back up: stays off
    simulator.AdvanceTo(0.1)
    assert c.GetOutputPort("fallen").Eval(context)[0] == 1.0
    np.testing.assert_array_equal(c.GetOutputPort("torque").Eval(context), np.zeros(3))
    # the tilt is measured from the reference, whatever the yaw
    c2 = cls(ROBOT, fall_limit=math.radians(10.0))
    simulator, context = _controller_alone(c2, _corner_q(12.0, yaw=2.0))
    simulator.AdvanceTo(0.001)
    assert c2.GetOutputPort("fallen").Eval(context)[0] == 1.0


@pytest.mark.parametrize("cls", CONTROLLERS)
@pytest.mark.parametrize("name, value", [
    ("zeta", 0.0), ("zeta", -0.5), ("omega_n", 0.0), ("omega_n", -8.0),
    ("alpha", -0.1), ("period", 0.0), ("period", -0.005), ("zeta", math.nan),
])
def test_bad_parameters_raise(cls, name, value):
    with pytest.raises(ValueError, match=rf"^{name}: {value!r}"):
        cls(ROBOT, **{name: value})


def test_bad_reference_and_limits_raise():
    with pytest.raises(ValueError, match="reference"):
        FeedbackLinearization(ROBOT, reference="edge")
    with pytest.raises(ValueError, match="reference"):
        FeedbackLinearization(ROBOT, reference=[0, 0, 0, 0])
    with pytest.raises(ValueError, match="torque_limit"):
        FeedbackLinearization(ROBOT, torque_limit=0.0)
    with pytest.raises(ValueError, match="fall_limit"):
        FeedbackLinearization(ROBOT, fall_limit=-1.0)
    with pytest.raises(ValueError, match="yaw_reference.frequency"):
        SinusoidalYaw(0.5, 0.0)
    with pytest.raises(ValueError, match="wheel axes"):
        FeedbackLinearization("cube1d")
    FeedbackLinearization(ROBOT, alpha=0.0)  # alpha = 0 is eq. (125): allowed
