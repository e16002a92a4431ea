"""Open-loop poles from Drake's Linearize against closed form from the papers' tables."""

import math

import numpy as np
import pytest

from cubli_drake.analysis.linear import pbh_uncontrollable, uncontrollable_modes
from cubli_drake.model import physics
from cubli_drake.model.linear import controllable_subspace_dim, linearize
from cubli_drake.model.plant import PlantConfig, build_cube_diagram, mass_properties, set_equilibrium
from cubli_drake.model.robot import load_robot
from paper_values import CUBE1D, G, usp_Ibar_c, usp_m_g_rc

REL = 1e-6  # the issue asks 0.5 %; the plant carries the tables exactly


def unstable(ev, tol=1e-6):
    return sorted(e.real for e in ev if e.real > tol)


def test_cube1d_upright_on_hinge_wheel_free():
    """sqrt((m_P l_P + m_w l_w) g / (I_P^O + m_w l_w^2)), paper 000 Table 1.

    With no motor torque and no friction the wheel keeps its absolute spin, so its own
    moment I_w drops out of the pendulum's inertia (paper 000 eq. 3 with T_R = 0 and
    C_w = 0 couples the two only through I_w(theta_P'' + theta_W'') = 0).
    """
    p = CUBE1D
    lin = linearize(load_robot("cube1d"), "hinge", "upright", joint_damping=False)
    expected = math.sqrt(
        (p["m_P"] * p["l_P"] + p["m_w"] * p["l_w"]) * G / (p["I_PO"] + p["m_w"] * p["l_w"] ** 2)
    )
    (pole,) = unstable(lin.eigenvalues())
    assert pole == pytest.approx(expected, rel=REL)
    assert lin.state_dim == 4
    assert lin.controllability_rank() == 4


def test_cubli_usp_corner_double_pole():
    """sqrt(m g |r_c| / I_horizontal), paper 003 Table 1 and eqs. (57)-(58), a double pole."""
    lin = linearize(load_robot("cubli_usp"), "ball", "corner", joint_damping=False)
    diag, off = usp_Ibar_c()
    I_horizontal = diag - off  # eigenvalue of Ibar_c across the diagonal (double)
    expected = math.sqrt(usp_m_g_rc() / I_horizontal)
    poles = unstable(lin.eigenvalues())
    assert len(poles) == 2
    assert poles == pytest.approx([expected, expected], rel=REL)
    # and the stable mirror pair
    stable = sorted(e.real for e in lin.eigenvalues() if e.real < -1e-6)
    assert stable == pytest.approx([-expected, -expected], rel=REL)


def test_corner_pole_matches_plant_mass_properties_for_every_3d_cube():
    """The same closed form, with m, |r_c| and I taken from the plant: a second method."""
    for robot in ("cubli_usp", "cubli_eth"):
        mp = mass_properties(load_robot(robot))
        Ibar = mp.I_O - np.diag(mp.wheel_axial)
        d = mp.p_BoBcm / np.linalg.norm(mp.p_BoBcm)
        # moment about any horizontal axis through O at the corner pose: perpendicular to d
        e = np.cross(d, [1.0, 0.0, 0.0])
        e /= np.linalg.norm(e)
        I_h = e @ Ibar @ e
        expected = math.sqrt(mp.mass * G * np.linalg.norm(mp.p_BoBcm) / I_h)
        lin = linearize(load_robot(robot), "ball", "corner", joint_damping=False)
        assert unstable(lin.eigenvalues()) == pytest.approx([expected] * 2, rel=1e-6)


def test_paper003_eq94_is_sqrt2_too_large():
    """Eq. (94) prints omega_n0 = sqrt(mbar g l sqrt(3) / (I_xx - I_xy)); the plant says half."""
    diag, off = usp_Ibar_c()
    paper_94 = math.sqrt((0.40 + 2 * 0.15) * G * 0.15 * math.sqrt(3) / (diag - off))
    lin = linearize(load_robot("cubli_usp"), "ball", "corner", joint_damping=False)
    pole = unstable(lin.eigenvalues())[0]
    assert paper_94 / pole == pytest.approx(math.sqrt(2), rel=1e-6)


def test_corner_uncontrollable_mode_is_vertical_angular_momentum():
    """Paper 001 section VI, paper 003 section III: on the corner the angular momentum
    about the vertical is conserved, so no wheel torque can change it."""
    lin = linearize(load_robot("cubli_usp"), "ball", "corner", joint_damping=False)
    assert lin.state_dim == 12
    assert lin.controllability_rank() < lin.state_dim
    modes = uncontrollable_modes(lin)
    assert modes, "expected an uncontrollable mode"
    # Two modes at 0: H_z and its integral (a Jordan chain), n - rank of them.
    assert len(modes) == lin.state_dim - lin.controllability_rank() == 2
    zero = [m for m in modes if abs(complex(*m["eigenvalue"])) < 1e-6]
    assert len(zero) == 2
    # The left eigenvector, in velocity coordinates, is the vertical angular momentum:
    # H_z = e_z . (I_co w + I_w w_wheels along their axes).
    w = np.array([re for re, im in zero[0]["left_vector"]])
    names = lin.state_names
    vel = [i for i, n in enumerate(names) if n.endswith(("_wx", "_wy", "_wz", "_w"))]
    assert np.linalg.norm(w[vel]) > 0.99 * np.linalg.norm(w)
    _, cube = build_cube_diagram(load_robot("cubli_usp"), PlantConfig.of("ball", time_step=0.0))
    ctx = cube.plant.CreateDefaultContext()
    set_equilibrium(cube, ctx, "corner")
    # H_z is linear in v: its gradient, one unit velocity at a time.
    grad = []
    for k in range(cube.plant.num_velocities()):
        v = np.zeros(cube.plant.num_velocities())
        v[k] = 1.0
        cube.plant.SetVelocities(ctx, v)
        grad.append(physics.angular_momentum_about_origin(cube, ctx)[2])
    grad = np.array(grad)
    nq = cube.plant.num_positions()
    w_v = w[nq:]
    cos = abs(w_v @ grad) / (np.linalg.norm(w_v) * np.linalg.norm(grad))
    assert cos == pytest.approx(1.0, abs=1e-6)


def test_edge_balancing_is_controllable_with_one_wheel():
    for robot in ("cube1d", "cubli_usp", "cubli_eth"):
        lin = linearize(load_robot(robot), "hinge", "upright", joint_damping=False)
        assert lin.controllability_rank() == lin.state_dim
        assert len(unstable(lin.eigenvalues())) == 1


def test_pbh_finds_modes_next_to_controllable_ones():
    """A mode at -0.5 beside a fast controllable one (the reviewer's counterexample to
    merging eigenvalues by an absolute radius), and a Jordan chain at 0."""
    A = np.diag([0.0, -0.5, -1e6])
    B = np.array([[1.0], [0.0], [1.0]])
    modes = pbh_uncontrollable(A, B)
    assert [m["eigenvalue"] for m in modes] == [[-0.5, 0.0]]
    J = np.array([[0, 1, 0], [0, 0, 0], [0, 0, -1.0]])
    Bj = np.array([[0.0], [0.0], [1.0]])
    modes = pbh_uncontrollable(J, Bj)
    assert len(modes) == 2 and all(abs(m["eigenvalue"][0]) < 1e-12 for m in modes)
    for m in modes:
        w = np.array([complex(re, im) for re, im in m["left_vector"]])
        assert np.allclose(w @ Bj, 0) and np.allclose(w @ J, 0 * w)
    # scaling an input does not change the rank (each column is normalized)
    assert controllable_subspace_dim(np.zeros((2, 2)), np.diag([1.0, 1e-11])) == 2


def test_controllable_subspace_of_a_known_system():
    # Two decoupled integrators, one actuated: rank 2 of 4.
    A = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]], float)
    B = np.array([[0], [1], [0], [0]], float)
    assert controllable_subspace_dim(A, B) == 2
    B2 = np.array([[0, 0], [1, 0], [0, 0], [0, 1]], float)
    assert controllable_subspace_dim(A, B2) == 4
