"""The command line, run as a user runs it (subprocess)."""

import json
import math
import subprocess
import sys

import pytest

from paper_values import CUBE1D, G


def run(*args, check=True):
    proc = subprocess.run(
        [sys.executable, "-m", "cubli_drake", *args], capture_output=True, text=True, timeout=300
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_analyze_json_cube1d_upright():
    out = json.loads(run("analyze", "--robot", "cube1d", "--pivot", "hinge",
                         "--equilibrium", "upright", "--no-damping", "--json").stdout)
    assert out["state_dim"] == 4
    assert out["controllability_rank"] == 4
    p = CUBE1D
    expected = math.sqrt((p["m_P"] * p["l_P"] + p["m_w"] * p["l_w"]) * G
                         / (p["I_PO"] + p["m_w"] * p["l_w"] ** 2))
    unstable = [re for re, im in out["open_loop_eigenvalues"] if re > 1e-6]
    assert unstable == [pytest.approx(expected, rel=0.005)]


def test_analyze_json_corner_reports_uncontrollable_momentum():
    out = json.loads(run("analyze", "--robot", "cubli_eth", "--pivot", "ball",
                         "--equilibrium", "corner", "--json").stdout)
    assert out["state_dim"] == 12
    assert out["controllability_rank"] == 10
    assert any("pivot_ball_wz" in m["dominant_states"] for m in out["uncontrollable_modes"])
    assert len(out["open_loop_eigenvalues"]) == 12


def test_analyze_bad_robot_is_a_clear_error():
    proc = run("analyze", "--robot", "cubli_mars", "--pivot", "ball",
               "--equilibrium", "corner", "--json", check=False)
    assert proc.returncode == 2
    assert "unknown robot id 'cubli_mars'" in proc.stderr
    assert proc.stdout == ""


def test_analyze_equilibrium_must_fit_the_pivot():
    proc = run("analyze", "--robot", "cube1d", "--pivot", "ball",
               "--equilibrium", "upright", check=False)
    assert proc.returncode == 2
    assert "'upright' is not one of corner, hanging" in proc.stderr


def test_list_json():
    out = json.loads(run("list", "--json").stdout)
    assert set(out["robots"]) == {"cube1d", "cubli_usp", "cubli_eth"}
    assert out["pivots"]["free"] == ["lying", "edge", "corner"]


def test_demo_json_drops_every_robot_to_rest():
    out = json.loads(run("demo", "--duration", "2.0", "--json").stdout)
    assert [d["robot"] for d in out["drops"]] == ["cube1d", "cubli_usp", "cubli_eth"]
    for d in out["drops"]:
        assert d["nan_free"]
        assert d["rest_face_angle_deg"] < 0.5
        assert d["energy_max_J"] <= 1.01 * d["energy_initial_J"]
