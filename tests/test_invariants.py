"""Paper 003 section II.D on a continuous, frictionless plant: the model's invariants.

Each simulation uses Drake's RK5 with error control at accuracy 1e-10, so the
integration error (measured ~1e-7) sits well below the 1e-6 asserted.
"""

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RotationMatrix, RollPitchYaw
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig

from cubli_drake.control import config as kinds
from cubli_drake.model import physics
from cubli_drake.model.plant import PlantConfig, build_cube_diagram, mass_properties
from cubli_drake.model.robot import load_robot
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import InitialState, Scenario

RTOL = 1e-6
S3 = math.sqrt(3.0)
# Paper 003 eq. (82).  Used as Drake's R_WB they put the body diagonal along +z (q_u)
# or -z (q_s): the paper's R(q) of eq. (28) is body-from-inertial, i.e. R_WB^T.
Q_U = [math.sqrt(2 / 3 * (3 + S3)) / 2, math.sqrt((3 - S3) / 3) / 2, -math.sqrt((3 - S3) / 3) / 2, 0.0]
Q_S = [math.sqrt(2 / 3 * (3 - S3)) / 2, -math.sqrt((3 + S3) / 3) / 2, math.sqrt((3 + S3) / 3) / 2, 0.0]


ROBOT = "cubli_usp"
SIMULATOR = SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-10, max_step_size=0.01)


def plant_config(weld=False):
    """The continuous, frictionless ball pivot."""
    return PlantConfig.of("ball", time_step=0.0, joint_damping=False, weld_wheels=weld)


def make(robot=ROBOT, weld=False):
    diagram, cube = build_cube_diagram(load_robot(robot), plant_config(weld))
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    diagram.get_input_port(0).FixValue(ctx, np.zeros(cube.plant.num_actuators()))
    ApplySimulatorConfig(SIMULATOR, sim)
    return sim, cube, cube.plant.GetMyMutableContextFromRoot(ctx)


def set_orientation(cube, pc, R):
    cube.pivot_joint.set_angles(pc, RollPitchYaw(R).vector())


def sample_at(sim, times, fn):
    out = []
    for t in times:
        sim.AdvanceTo(t)
        out.append(fn())
    return np.array(out)


def test_energy_and_vertical_momentum_conserved_with_free_wheels():
    """Paper 003 Sims. 1-2: q(0) = identity, omega_c(0) = (1, 1, 1) rad/s; here the wheels
    also spin (20, -10, 5 rad/s) and are free."""
    sim, cube, pc = make()
    cube.pivot_joint.set_angular_velocity(pc, [1.0, 1.0, 1.0])
    for joint, w in zip(cube.wheel_joints, (20.0, -10.0, 5.0)):
        joint.set_angular_rate(pc, w)
    E0 = physics.total_energy(cube, pc)
    H0 = physics.angular_momentum_about_origin(cube, pc)
    times = np.linspace(0.05, 5.0, 100)
    out = sample_at(sim, times, lambda: [physics.total_energy(cube, pc),
                                   physics.angular_momentum_about_origin(cube, pc)[2]])
    E, Hz = out[:, 0], out[:, 1]
    assert np.max(np.abs(E - E0)) / abs(E0) < RTOL
    assert np.max(np.abs(Hz - H0[2])) / np.linalg.norm(H0) < RTOL
    # It did move: the potential/kinetic exchange is large compared to the tolerance.
    tilt = physics.tilt_from_vertical(cube, pc, mass_properties(load_robot(ROBOT)).p_BoBcm)
    assert tilt > math.radians(20)


def test_energy_and_vertical_momentum_conserved_through_the_builder():
    """The same invariants on the diagram a scenario builds (the station, no controller,
    the motors off): nothing in it may push on the plant.  From the corner tilted 20 deg
    about world x, omega (1, 1, 1) rad/s (world), wheels at (20, -10, 5) rad/s; the
    scenario's SimulatorConfig is the RK5 above."""
    s = Scenario(robot=ROBOT, plant=plant_config(), simulator_config=SIMULATOR,
                 controller=kinds.NoController(), duration=5.0, log_period=0.05,
                 initial=InitialState(equilibrium="corner", tilt_deg=20.0,
                                      angular_velocity=[1.0, 1.0, 1.0],
                                      wheel_speed=[20.0, -10.0, 5.0]))
    r = run(s)
    _, cube = build_cube_diagram(load_robot(ROBOT), plant_config())
    pc = cube.plant.CreateDefaultContext()

    def invariants(x):
        cube.plant.SetPositionsAndVelocities(pc, x)
        return physics.total_energy(cube, pc), physics.angular_momentum_about_origin(cube, pc)

    E0, H0 = invariants(r.states[:, 0])
    # the initial state is the scenario's
    np.testing.assert_allclose(cube.plant.GetVelocities(pc)[:3], [1.0, 1.0, 1.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(cube.plant.GetVelocities(pc)[3:], [20.0, -10.0, 5.0], rtol=0, atol=1e-15)
    assert math.degrees(r.tilt[0]) == pytest.approx(20.0, abs=1e-9)
    out = [invariants(x) for x in r.states.T]
    E = np.array([e for e, _ in out])
    Hz = np.array([h[2] for _, h in out])
    assert len(E) == 101
    assert np.max(np.abs(E - E0)) / abs(E0) < RTOL
    assert np.max(np.abs(Hz - H0[2])) / np.linalg.norm(H0) < RTOL
    assert np.max(r.tilt) > math.radians(40)  # it did move


def test_momentum_about_body_diagonal_conserved_with_wheels_fixed():
    """Paper 003 eq. (81) H_z': the cube is a symmetric top about its diagonal."""
    sim, cube, pc = make(weld=True)
    cube.pivot_joint.set_angular_velocity(pc, [1.0, 1.0, 1.0])
    d_B = np.ones(3) / S3

    def h_diag():
        R = physics.body_pose(cube, pc).rotation()
        return physics.angular_momentum_about_origin(cube, pc) @ R.multiply(d_B)

    mp = mass_properties(load_robot(ROBOT))
    Ibar = mp.I_O - np.diag(mp.wheel_axial)  # paper 003 eq. (56)

    def h_vertical_paper():
        """Eqs. (80)-(81): H_z = (Ibar_c w) . g', which leaves out the fixed wheels' spin."""
        R = physics.body_pose(cube, pc).rotation().matrix()
        w_B = R.T @ cube.pivot_joint.get_angular_velocity(pc)
        return (Ibar @ w_B) @ (R.T @ [0, 0, 1.0])

    H0 = physics.angular_momentum_about_origin(cube, pc)
    h0, hp0 = h_diag(), h_vertical_paper()
    out = sample_at(sim, np.linspace(0.05, 5.0, 100), lambda: [h_diag(), h_vertical_paper(),
              physics.angular_momentum_about_origin(cube, pc)[2]])
    assert np.max(np.abs(out[:, 0] - h0)) / np.linalg.norm(H0) < RTOL
    assert abs(h0) > 0.1 * np.linalg.norm(H0)
    # The plant's vertical momentum is conserved; the paper's eq. (80) version is not.
    assert np.max(np.abs(out[:, 2] - H0[2])) / np.linalg.norm(H0) < RTOL
    assert np.max(np.abs(out[:, 1] - hp0)) / np.linalg.norm(H0) > 1e-2


@pytest.mark.parametrize("q, duration", [(Q_S, 5.0), (Q_U, 1.5)], ids=["q_s", "q_u"])
def test_static_equilibria_stay_put(q, duration):
    """Paper 003 eq. (82).  q_u is unstable (poles +-8.25 rad/s): round-off of 1e-16 grows
    by e^(8.25 t), so 1.5 s keeps it below 1e-9; q_s is checked for 5 s."""
    sim, cube, pc = make()
    R0 = RotationMatrix(Quaternion(np.array(q) / np.linalg.norm(q)))
    set_orientation(cube, pc, R0)
    com = cube.plant.CalcCenterOfMassPositionInWorld(pc, [cube.model])
    assert abs(com[0]) < 1e-12 and abs(com[1]) < 1e-12  # CoM on the vertical through O
    sim.AdvanceTo(duration)
    R1 = physics.body_pose(cube, pc).rotation()
    angle = AngleAxis(R0.inverse().multiply(R1).matrix()).angle()
    assert angle < 1e-8
    assert np.max(np.abs(cube.plant.GetVelocities(pc))) < 1e-8


def test_steady_precession_matches_eq86():
    """Paper 003 eqs. (85)-(86) from the plant's own inertia and m g |r_c|, wheels fixed.

    Start 10 deg off the vertical spinning at 20 pi rad/s (the paper's Sim. 6) with the
    slow precession rate of eq. (86); a wrong rate or wrong inertia makes it nutate.
    """
    mp = mass_properties(load_robot(ROBOT))
    d_B = mp.p_BoBcm / np.linalg.norm(mp.p_BoBcm)
    moments, axes = np.linalg.eigh(mp.I_O)  # wheels rigid: the whole cube about O
    # symmetric top: one moment about the diagonal (I), a double one across it (I_o)
    k = int(np.argmax(np.abs(axes.T @ d_B)))
    I = moments[k]
    I_o = np.delete(moments, k).mean()
    mgr = mp.mass * 9.81 * np.linalg.norm(mp.p_BoBcm)
    theta, phi_dot = math.radians(10.0), 20 * math.pi
    disc = I**2 * phi_dot**2 - 4 * (I_o - I) * math.cos(theta) * mgr
    psi_dot = (I * phi_dot - math.sqrt(disc)) / (2 * (I_o - I) * math.cos(theta))

    sim, cube, pc = make(weld=True)
    R_up = RotationMatrix(Quaternion(np.array(Q_U) / np.linalg.norm(Q_U)))
    R0 = RotationMatrix.MakeXRotation(theta).multiply(R_up)
    set_orientation(cube, pc, R0)
    d_W = R0.multiply(d_B)
    cube.pivot_joint.set_angular_velocity(pc, psi_dot * np.array([0, 0, 1.0]) + phi_dot * d_W)

    def axis_state():
        a = physics.body_pose(cube, pc).rotation().multiply(d_B)
        return [math.acos(a[2]), math.atan2(a[1], a[0])]

    times = np.linspace(0.01, 2.0, 400)
    out = sample_at(sim, times, axis_state)
    nutation = out[:, 0]
    azimuth = np.unwrap(out[:, 1])
    assert np.max(np.abs(nutation - theta)) < math.radians(0.05)
    rate = np.polyfit(times, azimuth, 1)[0]
    assert rate == pytest.approx(psi_dot, rel=0.005)
    assert psi_dot == pytest.approx(4.28, abs=0.01)  # paper prints 4.40 (notes)
