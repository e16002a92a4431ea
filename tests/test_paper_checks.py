"""Paper 000's printed linear-analysis numbers, eqs. (12)-(15) and (18) (Liao et al. 2020),
against the plant (``cubli_drake.analysis.paper_checks``, docs/paper-notes.md)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from cubli_drake.analysis import paper_checks
from paper_values import CUBE1D, G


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


def test_module_prints_the_comparison_as_json(paper_model):
    """``python -m cubli_drake.analysis.paper_checks`` (quoted by docs/paper-notes.md)
    prints the plant's model and both comparisons."""
    out = subprocess.run([sys.executable, "-m", "cubli_drake.analysis.paper_checks"],
                         capture_output=True, text=True, check=True).stdout
    table = json.loads(out)
    np.testing.assert_array_equal(table["A"], paper_model.A)
    assert table["gramian"]["horizon"] == pytest.approx(4.54e-3, rel=0.01)
    assert table["discretization"]["period"] == paper_checks.CONTROLLER_PERIOD
    assert set(table["model_behind_eq18"]["inertia"]) == {"from A(2,1)", "from A(2,2)", "from B(2)"}
