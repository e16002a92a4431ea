"""The command line, run as a user runs it (subprocess)."""

import json
import math
import subprocess
import sys
from pathlib import Path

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


def test_analyze_sensors_gramian_and_discretization():
    out = json.loads(run("analyze", "--robot", "cube1d", "--pivot", "hinge", "--equilibrium", "upright",
                         "--sensors", "gyroscope", "--gramian-horizon", "0.2",
                         "--discretize", "0.005", "--json").stdout)
    assert out["observability_rank"] == 3
    assert out["unobservable_modes"][0]["dominant_states"] == ["wheel_joint_q"]
    assert [p["controllable"] for p in out["pbh"]] == [True] * 4
    assert out["controllability_gramian"]["most_controllable"][0] == "wheel_joint_w"
    # z = e^{s h} for the unstable pole: the ZOH model keeps the plant's physics.
    s_max = max(re for re, _ in out["open_loop_eigenvalues"])
    z_max = max(re for re, _ in out["discretization"]["eigenvalues_z"])
    assert z_max == pytest.approx(math.exp(s_max * 0.005), rel=1e-9)
    bad = run("analyze", "--robot", "cube1d", "--pivot", "hinge", "--equilibrium", "upright",
              "--sensors", "imu,lidar", check=False)
    assert bad.returncode == 2 and "'imu,lidar'" in bad.stderr and "lidar" in bad.stderr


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
    from pathlib import Path

    # every shipped scenario, by the name simulate takes
    shipped = sorted(p.stem for p in Path(out["scenarios_dir"]).glob("*.yaml"))
    assert out["scenarios"] == shipped and "cube1d_jump_balance" in shipped


def test_demo_jumps_balances_and_writes_its_files(tmp_path):
    out = json.loads(run("demo", "--duration", "10", "--out", str(tmp_path), "--json").stdout)
    assert out["jumped"] and out["balanced"]
    assert [m["mode"] for m in out["modes"]][-1] == "balance"
    files = out["files"]
    png = tmp_path / "cube1d_jump_balance.png"
    assert files["figure"] == str(png) and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (tmp_path / "cube1d_jump_balance.html").read_text()
    assert "<html" in html.lower() and "animation" in html  # the recorded animation
    assert "digraph" in (tmp_path / "cube1d_jump_balance_diagram.dot").read_text()
    import xml.etree.ElementTree as ET

    svg = tmp_path / "cube1d_jump_balance_diagram.svg"
    assert files["diagram_svg"] == str(svg) and ET.parse(svg).getroot().tag.endswith("svg")


def test_simulate_json_keys_and_logs(tmp_path):
    out = json.loads(run("simulate", "diagrams/cube1d_edge_lqr.yaml", "--json", "--quiet",
                         "--out", str(tmp_path)).stdout)
    for key in ("balanced", "final_tilt_deg", "max_tilt_deg", "time_to_balance_s",
                "max_wheel_speed_rpm", "wall_time_s", "realtime_factor"):
        assert key in out
    assert out["balanced"]
    import numpy as np

    assert (tmp_path / "cube1d_edge_lqr.png").read_bytes()[:4] == b"\x89PNG"
    logs = np.load(tmp_path / "cube1d_edge_lqr_logs.npz")
    assert logs["tilt_rad"].shape == logs["time_s"].shape
    assert abs(np.degrees(logs["tilt_rad"][0]) - 5.0) < 0.1
    # the same set of files as the demo, each listed in the summary where it was written
    assert set(out["files"]) == {"logs", "figure", "diagram", "diagram_svg"}
    assert all(Path(f).parent == tmp_path and Path(f).is_file() for f in out["files"].values())
    assert "digraph" in Path(out["files"]["diagram"]).read_text()


def test_simulate_a_shipped_scenario_by_name_with_overrides():
    out = json.loads(run("simulate", "cube1d_edge_lqr", "--set", "initial.tilt_deg=2.0",
                         "--set", "controller.period=0.01", "--duration", "1.0", "--json",
                         "--quiet").stdout)
    assert out["max_tilt_deg"] == pytest.approx(2.0, abs=1e-6) and out["duration_s"] == 1.0
    bad = run("simulate", "cube1d_edge_lqr", "--set", "controller.period=-1", "--quiet", check=False)
    assert bad.returncode == 2 and "controller.period" in bad.stderr and "-1" in bad.stderr
    missing = run("simulate", "no_such_scenario", check=False)
    assert missing.returncode == 2 and "cube1d_jump_balance" in missing.stderr


def test_simulate_reports_estimator_error():
    out = json.loads(run("simulate", "diagrams/cubli_eth_corner_lqr.yaml", "--json", "--quiet").stdout)
    assert 0.0 < out["estimator_rms_error_deg"] < 0.5


def test_sweep_jump_threshold_json():
    out = json.loads(run("sweep", "jump-threshold", "--robot", "cube1d", "--brake", "ideal",
                         "--json").stdout)
    assert abs(out["relative_difference"]) < 0.05
    assert out["threshold_rpm"] == pytest.approx(out["eq23_threshold_rpm"], rel=0.05)


def test_analyze_closed_loop_of_shipped_scenario_and_a_destabilized_one(tmp_path):
    out = json.loads(run("analyze", "diagrams/cube1d_edge_lqr.yaml", "--closed-loop", "--json").stdout)
    assert out["stable"] is True
    # strictly stable but for the wheel angle, which nothing feeds back (a pure integrator)
    assert sum(abs(re) < 1e-9 for re, im in out["closed_loop_eigenvalues"]) == len(out["marginal_modes"]) == 1
    assert max(re for re, im in out["closed_loop_eigenvalues"]) < 1e-9
    bad = tmp_path / "bad.yaml"
    # an angle gain below m g l (0.85 N m/rad) cannot hold the cube up
    bad.write_text("robot: cube1d\nplant: {pivot: hinge}\ncontroller: !Pid\n"
                   "  gains: {angle: {kp: 0.5, ki: 0.0, kd: 0.3}, wheel: {kp: 0.0, ki: 0.0, kd: 0.0}}\n"
                   "initial: {equilibrium: upright}\n")
    proc = run("analyze", str(bad), "--closed-loop", "--json", check=False)
    assert proc.returncode == 0
    assert json.loads(proc.stdout)["stable"] is False


def test_sysid_cli_quick(tmp_path):
    out = json.loads(run("sysid", "diagrams/cubli_eth_edge_sysid.yaml", "--quick", "--json",
                         "--out", str(tmp_path)).stdout)
    for name, p in out["parameters"].items():
        if not p["fixed"]:
            assert abs(p["identified"] / p["true"] - 1) < 0.05, (name, p)
    assert (tmp_path / "sysid_bode.png").exists()


def test_analyze_closed_loop_with_region_of_attraction():
    out = json.loads(run("analyze", "diagrams/cube1d_edge_lqr.yaml", "--closed-loop", "--roa",
                         "--json").stdout)
    assert out["stable"]
    assert 0 < out["roa_certified_deg"] <= out["roa_empirical_deg"]
