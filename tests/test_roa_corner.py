"""Issue #18: the region of attraction of a cube on its corner, by direction (toward an
edge, toward a face), and the ``initial.tilt_axis`` the sweeps set."""

import math

import numpy as np
import pytest

from cubli_drake.analysis.roa import corner
from cubli_drake.model.plant import mass_properties
from cubli_drake.scenario.builder import initial_plant_state, resolve_robot
from cubli_drake.model.plant import PlantConfig, build_cube_diagram
from cubli_drake.scenario.schema import ScenarioError, diagrams_dir, load_scenario

USP = diagrams_dir() / "cubli_usp_corner_fl.yaml"


def test_directions_and_floor_contact_are_the_cube_geometry():
    """Toward an edge the edge reaches the floor after atan(1/sqrt 2) = 35.26 deg, toward
    a face (the opposite direction) its far corners after atan(sqrt 2) = 54.74 deg
    (closed forms for a cube standing on a corner, from the plant's support points)."""
    dirs = {d.name: d for d in corner.corner_directions(USP)}
    assert dirs["edge"].floor_deg == pytest.approx(math.degrees(math.atan(1 / math.sqrt(2))), abs=1e-9)
    assert dirs["face"].floor_deg == pytest.approx(math.degrees(math.atan(math.sqrt(2))), abs=1e-9)
    for d in dirs.values():
        assert d.direction[2] == 0 and np.linalg.norm(d.direction) == pytest.approx(1.0)
        np.testing.assert_allclose(d.tilt_axis, np.cross([0, 0, 1.0], d.direction), atol=1e-15)
    np.testing.assert_allclose(dirs["face"].direction, -dirs["edge"].direction)


@pytest.mark.parametrize("name", ["edge", "face"])
def test_tilt_axis_moves_the_centre_of_mass_toward_the_direction(name):
    """The builder's initial pose, tilted by 20 deg about ``initial.tilt_axis``: the
    centre of mass above the pivot is 20 deg off the vertical, toward the direction."""
    s = load_scenario(USP)
    d = {d.name: d for d in corner.corner_directions(s)}[name]
    s.initial.tilt_deg = 20.0
    s.initial.tilt_axis = d.tilt_axis.tolist()
    spec = resolve_robot(s)
    _, cube = build_cube_diagram(spec, PlantConfig.of("ball", time_step=0.0))
    ctx = cube.plant.CreateDefaultContext()
    cube.plant.SetPositionsAndVelocities(ctx, initial_plant_state(cube, s))
    X = cube.plant.EvalBodyPoseInWorld(ctx, cube.body)
    c = X.multiply(mass_properties(spec).p_BoBcm)
    assert math.degrees(math.atan2(math.hypot(c[0], c[1]), c[2])) == pytest.approx(20.0, abs=1e-9)
    np.testing.assert_allclose(c[:2] / np.linalg.norm(c[:2]), d.direction[:2], atol=1e-9)


def test_tilt_axis_errors_name_the_key():
    s = load_scenario(diagrams_dir() / "cube1d_edge_lqr.yaml")
    s.initial.tilt_axis = [1.0, 0.0, 0.0]
    with pytest.raises(ScenarioError, match=r"initial.tilt_axis: .* needs the ball or free pivot"):
        s.validate()


@pytest.mark.slow
def test_directional_region_brackets_on_a_coarse_grid():
    """A coarse sweep toward an edge: at rest 20 deg recovers and 50 deg does not; the
    fall latch (39 deg) stops the latched runs, and runs either side of the bracket agree."""
    r = corner.directional_roa(USP, names=("edge",), tilt_grid_deg=[20.0, 50.0],
                               rate_grid=[0.5, 20.0], tilt_resolution_deg=30.0,
                               rate_resolution=20.0, processes=1)["edge"]
    assert (r.tilt.lo, r.tilt.hi) == (20.0, 50.0)
    assert (r.rate.lo, r.rate.hi) == (0.5, 20.0)
    out = r.summary()
    assert out["floor_contact_deg"] == pytest.approx(35.26, abs=0.01)
    assert out["tilt_limited_by"] in ("fall_latch", "saturation", "dynamics")


# ------------------------------------------------------------- the corner polynomial model

from cubli_drake.analysis.roa import corner_loop as cc  # noqa: E402
from cubli_drake.model.rotations import quat_conj, quat_multiply  # noqa: E402


@pytest.fixture(scope="module")
def loop():
    return cc.corner_loop_from_scenario(USP)


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    return [np.concatenate([rng.normal(0, 0.25, 3), rng.normal(0, 1.5, 3), rng.normal(0, 150, 3),
                            rng.normal(0, 2, 3)]) for _ in range(n)]


def test_polynomial_law_is_the_law_the_simulation_runs(loop):
    """The certificate's polynomial torque (Gibbs vector, rational gravity) equals the
    FeedbackLinearization object that make_controller builds for the scenario, at
    sampled states far from the corner (gains from design_gains, eq. (134))."""
    ref = loop.law.reference_at(0.0)
    for z in _states(20):
        q = loop.quaternion(z)
        want = loop.law.torque_law(q, z[3:6], z[9:12], z[6:9], ref)
        np.testing.assert_allclose(loop.commanded_torque(z), want, rtol=1e-12, atol=1e-13)


def test_corner_model_equals_the_multibody_plant(loop):
    """The model's body and wheel accelerations (``true_dynamics``: the law's torque
    clipped, the bearing friction) against Drake's EvalTimeDerivatives of the ball-pivot
    MultibodyPlant with that torque and the friction applied, at sampled states."""
    from pydrake.math import RollPitchYaw, RotationMatrix
    from pydrake.common.eigen_geometry import Quaternion

    spec = resolve_robot(load_scenario(USP))
    diagram, cube = build_cube_diagram(spec, PlantConfig.of("ball", time_step=0.0, joint_damping=False))
    plant = cube.plant
    root = diagram.CreateDefaultContext()
    ctx = plant.GetMyMutableContextFromRoot(root)
    nq = plant.num_positions()
    iq, iv = cube.pivot_joint.position_start(), nq + cube.pivot_joint.velocity_start()
    iwq, iwv = cube.wheel_position_indices(), [nq + i for i in cube.wheel_speed_indices()]
    saturated = 0
    for z in _states(8, seed=2):
        R = RotationMatrix(Quaternion(loop.quaternion(z)))
        x = np.zeros(plant.num_multibody_states())
        x[iq:iq + 3] = RollPitchYaw(R).vector()
        x[iv:iv + 3] = R.matrix() @ z[3:6]
        x[iwq], x[iwv] = z[9:12], z[6:9]
        plant.SetPositionsAndVelocities(ctx, x)
        tf = loop.law.friction_feedforward(z[6:9])
        tau = np.clip(loop.commanded_torque(z), -loop.torque_limit, loop.torque_limit)
        saturated += np.any(np.abs(loop.commanded_torque(z)) > loop.torque_limit)
        diagram.get_input_port(0).FixValue(root, tau)
        gf = np.zeros(plant.num_velocities())  # the bearings' friction on the wheel joints
        gf[cube.wheel_speed_indices()] = -tf
        plant.get_applied_generalized_force_input_port().FixValue(ctx, gf)
        vdot = plant.EvalTimeDerivatives(ctx).get_generalized_velocity().CopyToVector()
        f = loop.true_dynamics(z)
        np.testing.assert_allclose(f[3:6], R.matrix().T @ vdot[:3], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(f[6:9], vdot[3:6], rtol=1e-9, atol=1e-7)
        # the kinematics: sigma' against the quaternion's, by a finite step of q' = q (0, w) / 2
        dt = 1e-7
        q = loop.quaternion(z)
        w = np.concatenate([[0.0], z[3:6]])
        q2 = q + 0.5 * dt * quat_multiply(q, w)
        q_e = quat_multiply(quat_conj(q2 / np.linalg.norm(q2)), loop.law.q_ref)
        np.testing.assert_allclose((q_e[1:] / q_e[0] - z[0:3]) / dt, f[0:3], rtol=1e-5, atol=1e-5)
    assert 0 < saturated < 8  # both regimes are checked


def test_the_corner_loop_has_a_line_of_equilibria_and_a_conserved_momentum(loop):
    """Why the hinge's certificate form (V' < 0 off an isolated equilibrium) cannot hold
    on the corner: the linearization has a double eigenvalue 0, every point of the line
    sigma = s d, theta_w = (2 k_p / k_pw) s d is an equilibrium of the nonlinear loop,
    and the vertical momentum is conserved by every vertex system of the inclusion."""
    co = cc.coordinates(loop)
    ev = np.sort(np.abs(co.eigenvalues))
    assert ev[1] < 1e-6 and ev[2] > 1.0
    # The split: a' = A_s a to first order with A_s stable, l and h_z constant to first
    # order, the line is l's unit direction.
    At = np.diag(1 / co.S) @ cc.jacobian(loop) @ np.diag(co.S)
    np.testing.assert_allclose(co.M[:10] @ At, co.A_s @ co.M[:10], atol=1e-9 * np.max(np.abs(At)))
    assert np.max(np.linalg.eigvals(co.A_s).real) < -1.0
    np.testing.assert_allclose(co.M[11] @ At, 0.0, atol=1e-9 * np.max(np.abs(At)))
    np.testing.assert_allclose(co.y(loop.equilibrium_line()), np.eye(12)[10], atol=1e-9)
    for s in (0.05, 0.3, -0.6):
        z = s * loop.equilibrium_line()
        assert np.max(np.abs(loop.true_dynamics(z))) < 1e-9 * max(1.0, np.max(np.abs(z)))
    h = 1e-6
    for z in _states(5, seed=4):
        for phi, g in (((1.0, 1.0, 1.0), None), ((0.3, 1.0, 0.6), 0.8)):
            # d/dt of H . up_B (up_B = R(sigma) d) along the vertex system
            zdot = loop.dynamics(z, phi, g)
            Hz = lambda zz: loop.vertical_momentum(zz) / (1 + zz[0:3] @ zz[0:3])
            rate = (Hz(z + h * zdot) - Hz(z - h * zdot)) / (2 * h)
            # the torque phi n is internal; h scales a torque perpendicular to up_B
            assert abs(rate) < 1e-6 * (1 + np.linalg.norm(zdot))


def test_rate_sweep_releases_at_once_with_the_true_state():
    """A hand hold would absorb an initial rate: the rate sweep releases at t = 0 with
    the controller on and the true state; the tilt sweep keeps the scenario's hold."""
    from cubli_drake.control import config as cfg
    from cubli_drake.analysis.roa.empirical import sweep_scenario

    s = sweep_scenario(load_scenario(USP))
    d = corner.corner_directions(s)[0]
    rate, tilt = corner._directed(s, d, "rate"), corner._directed(s, d, "tilt", 90.0)
    assert rate.initial.hold_until == 0 and rate.controller.start == 0
    assert isinstance(rate.estimator, cfg.TrueState)
    assert tilt.initial.hold_until == s.initial.hold_until == 1.0
    assert tilt.controller.fall_limit_deg == 90.0 and s.controller.fall_limit_deg == 39.0
    assert tilt.initial.tilt_axis == d.tilt_axis.tolist()
