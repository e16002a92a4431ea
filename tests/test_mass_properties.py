"""The URDFs carry the papers' mass properties: computed by Drake, compared to the tables."""

import math

import numpy as np
import pytest

from cubli_drake.model.plant import PlantConfig, build_cube_diagram, mass_properties
from cubli_drake.model.robot import load_robot
from paper_values import CUBE1D, USP, usp_Ibar_c

REL = 1e-9


def parsed_plant(robot):
    """The robot as the project's plant parses it (wheels free): (plant, model instance).

    The ball pivot adds a joint and no body, so every link's inertia is the URDF's."""
    _, cube = build_cube_diagram(load_robot(robot), PlantConfig.of("ball", time_step=0.0))
    return cube.plant, cube.model


def body_only_inertia_about_O(robot):
    """Rotational inertia of the body link alone about the pivot corner O (body frame)."""
    spec = load_robot(robot)
    plant, model = parsed_plant(robot)
    ctx = plant.CreateDefaultContext()
    body = plant.GetBodyByName(spec.body, model)
    M = plant.CalcSpatialInertia(ctx, body.body_frame(), [body.index()])
    return M.CalcRotationalInertia().CopyToFullMatrix3(), M.get_mass()


def test_cube1d_matches_paper000_table1():
    p = CUBE1D
    mp = mass_properties(load_robot("cube1d"))
    assert mp.mass == pytest.approx(p["m_P"] + p["m_w"], rel=REL)
    # Distance of the centre of mass from the axle (the body x axis through O).
    d = math.hypot(mp.p_BoBcm[1], mp.p_BoBcm[2])
    expected_d = (p["m_P"] * p["l_P"] + p["m_w"] * p["l_w"]) / (p["m_P"] + p["m_w"])
    assert d == pytest.approx(expected_d, rel=REL)
    # Paper 000 eq. (2): I_C^O = I_P^O + I_W + m_W l_w^2 about the axle.
    I_CO = p["I_PO"] + p["I_w"] + p["m_w"] * p["l_w"] ** 2
    assert mp.I_O[0, 0] == pytest.approx(I_CO, rel=REL)
    # The body alone about the axle is I_P^O (Table 1).
    I_body, m_body = body_only_inertia_about_O("cube1d")
    assert m_body == pytest.approx(p["m_P"], rel=REL)
    assert I_body[0, 0] == pytest.approx(p["I_PO"], rel=REL)
    assert mp.wheel_axial == pytest.approx([p["I_w"]], rel=REL)
    np.testing.assert_allclose(mp.wheel_axes_B, [[1.0, 0.0, 0.0]])


def test_cubli_usp_matches_paper003_table1_and_eqs_57_58():
    p = USP
    mp = mass_properties(load_robot("cubli_usp"))
    m_c = p["m_s"] + 3 * p["m_w"]  # eq. (64)
    assert mp.mass == pytest.approx(m_c, rel=REL)
    # eq. (65): r_c = (m_s r_s + m_w sum r_wi) / m_c, r_s = (l/2)(1,1,1), sum r_wi = l (1,1,1)
    r_c = (p["m_s"] * p["l"] / 2 + p["m_w"] * p["l"]) / m_c * np.ones(3)
    np.testing.assert_allclose(mp.p_BoBcm, r_c, rtol=REL)
    # eqs. (56)-(58): Ibar_c = I_co - I_w.
    Ibar = mp.I_O - np.diag(mp.wheel_axial)
    diag, off = usp_Ibar_c()
    np.testing.assert_allclose(np.diag(Ibar), [diag] * 3, rtol=REL)
    for i, j in ((0, 1), (0, 2), (1, 2)):
        assert Ibar[i, j] == pytest.approx(off, rel=REL)
    assert mp.wheel_axial == pytest.approx([p["I_wxx"]] * 3, rel=REL)
    np.testing.assert_allclose(mp.wheel_axes_B, np.eye(3))


def test_cubli_usp_wheel_carries_the_physical_transverse_moment():
    """Table 1's transverse moment breaks the triangle inequality; the URDF's does not
    and is the thin-disc value (docs/paper-notes.md)."""
    assert USP["I_wxx"] > 2 * USP["I_wyy_table"]
    plant, model = parsed_plant("cubli_usp")
    wheel = plant.GetBodyByName("wheel_1", model)
    I = wheel.default_rotational_inertia()
    moments = np.diag(I.CopyToFullMatrix3())
    np.testing.assert_allclose(moments, [USP["I_wxx"], USP["I_wyy"], USP["I_wyy"]], rtol=REL)
    assert I.CouldBePhysicallyValid()


def test_cubli_eth_matches_its_documented_parameters():
    """cubli_eth.urdf's header: 0.15 m, housing 0.80 kg, wheels 0.204 kg / 0.57e-3 kg m^2."""
    mp = mass_properties(load_robot("cubli_eth"))
    assert mp.mass == pytest.approx(0.80 + 3 * 0.204, rel=REL)
    s = 0.15
    # Wheel i sits on the axis through face centre i, 20 mm inside: its centre has
    # coordinate 0.02 along axis i and s/2 along the other two.
    r = (0.80 * s / 2 + 0.204 * (0.02 + 2 * s / 2)) / mp.mass
    np.testing.assert_allclose(mp.p_BoBcm, [r, r, r], rtol=REL)
    assert mp.wheel_axial == pytest.approx([0.57e-3] * 3, rel=REL)


@pytest.mark.parametrize("robot", ["cube1d", "cubli_usp", "cubli_eth"])
def test_every_link_is_physical_in_drake(robot):
    plant, model = parsed_plant(robot)
    for index in plant.GetBodyIndices(model):
        body = plant.get_body(index)
        assert body.default_mass() > 0
        assert body.default_spatial_inertia().IsPhysicallyValid(), body.name()
