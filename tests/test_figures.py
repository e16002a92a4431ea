"""The figures of the shipped scenarios (``cubli_drake.viz.figures``): each draws the panels
of the paper figure its scenario corresponds to, from the run's logged signals; the
jump's mode labels do not overlap and its inset zooms on the brake, flight and catch."""

import itertools
import math
import re

import matplotlib.pyplot as plt
import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix

from cubli_drake.model.plant import equilibrium_pose
from cubli_drake.scenario.builder import DEFAULT_LOGS, build
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import diagrams_dir, load_scenario
from cubli_drake.viz import figures
from cubli_drake.viz.figures import RPM, figure_kind, figure_logs, make_figure, plot_scenario

# Each shipped scenario's figure kind and the y labels of its panels, top to bottom: the
# panels of paper 000 Figs. 15-17 / 18-20, paper 001 Figs. 9-12, paper 003 Figs. 24-28.
EDGE = ["tilt about the axle [deg]", "tilt rate [deg/s]", "wheel speed [rpm]"]
CORNER = ["attitude [deg]", "angular velocity [rad/s]", "wheel angle [rad]", "wheel speed [rpm]",
          "wheel torque [N m]"]
CHAIN = ["mode", "tilt [deg]", "wheel speed [rpm]", "wheel torque [N m]"]
EXPECTED = {
    "cube1d_jump_balance": ("jump", ["mode", "tilt about the axle [deg]", "wheel speed [rpm]",
                                     "tilt rate [deg/s]"]),
    "cube1d_balance_pid": ("edge", EDGE),
    "cube1d_edge_lqr": ("edge", EDGE),
    "cubli_usp_edge_lqr": ("edge", EDGE),
    "cubli_eth_edge_lqr": ("edge", EDGE),
    "cubli_eth_edge_sysid": ("edge", EDGE),
    "cubli_eth_jump": ("jump", ["mode", "tilt [deg]", "wheel speed [rpm]", "angular speed [deg/s]"]),
    "cubli_eth_corner_lqr": ("corner_lqr", ["roll, pitch [deg]", "motor current [A]",
                                            "angular velocity [rad/s]", "wheel speed [rpm]"]),
    "cubli_usp_corner_fl": ("corner", CORNER),
    "cubli_usp_yaw_tracking": ("corner", CORNER),
    "cubli_usp_disturbance": ("corner", CORNER),
    "cubli_eth_face_to_corner": ("chain", CHAIN),
    "cubli_eth_corner_recovery": ("chain", CHAIN),
}


def _run(name, *overrides):
    s = load_scenario(diagrams_dir() / f"{name}.yaml", list(overrides))
    return run(s, logs=DEFAULT_LOGS + figure_logs(s))


@pytest.fixture(scope="module")
def short_runs():
    """Every shipped scenario for 0.5 s (the figures, not the experiments)."""
    return {name: _run(name, "duration=0.5") for name in EXPECTED}


def _panels(fig):
    """The figure's panels (not the insets), top to bottom."""
    return sorted((ax for ax in fig.axes if ax.get_ylabel()), key=lambda ax: -ax.get_position().y1)


def _line(ax, label=None, index=0):
    lines = [ln for ln in ax.get_lines() if label is None or ln.get_label() == label]
    return np.asarray(lines[index].get_ydata(), float)


def test_every_shipped_scenario_names_its_paper_figure():
    names = sorted(p.stem for p in diagrams_dir().glob("*.yaml"))
    assert names == sorted(EXPECTED)
    for name in names:
        s = load_scenario(diagrams_dir() / f"{name}.yaml")
        assert figure_kind(s) == EXPECTED[name][0], name
        title = " ".join(figures.figure_title(s).split())  # wrapped to the figure's width
        assert re.search(r"paper 00[013] Figs?\. \d", title) and s.description in title, (name, title)
        if s.paper_figure:
            assert s.paper_figure in title


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_the_figure_has_the_papers_panels_and_plots_the_logged_signals(name, short_runs, tmp_path):
    r = short_runs[name]
    fig = make_figure(r)
    assert fig._suptitle.get_text() == figures.figure_title(r.scenario)
    panels = _panels(fig)
    assert [ax.get_ylabel() for ax in panels] == EXPECTED[name][1]
    assert panels[-1].get_xlabel() == "time [s]"
    kind = EXPECTED[name][0]
    by_label = {ax.get_ylabel(): ax for ax in panels}
    t = r.times
    np.testing.assert_array_equal(panels[-1].get_lines()[0].get_xdata(), t)
    speed = by_label["wheel speed [rpm]"]
    for i in range(r.wheel_speed.shape[0]):
        np.testing.assert_array_equal(_line(speed, index=i), r.wheel_speed[i] * RPM)
    if kind in ("edge", "jump"):
        tilt_ax, rate_ax = (panels[0], panels[1]) if kind == "edge" else (panels[1], panels[3])
        if r.scenario.plant.pivot == "hinge":
            # the signed tilt and its rate are the hinge's own coordinates (upright = 0)
            sd = build(r.scenario)
            j = sd.cube.pivot_joint
            nq = sd.cube.plant.num_positions()
            np.testing.assert_allclose(_line(tilt_ax), np.degrees(r.states[j.position_start()]),
                                       atol=1e-9)
            np.testing.assert_allclose(_line(rate_ax), np.degrees(r.states[nq + j.velocity_start()]),
                                       atol=1e-9)
        else:
            np.testing.assert_array_equal(_line(tilt_ax), np.degrees(r.tilt))
    if kind == "corner":
        att = by_label["attitude [deg]"]
        np.testing.assert_array_equal(_line(att, "inclination"), np.degrees(r.tilt))
        np.testing.assert_array_equal(_line(att, "yaw"), np.degrees(r.attitude[2]))
        np.testing.assert_array_equal(_line(att, "yaw reference"), np.degrees(r.yaw_reference))
        torque = by_label["wheel torque [N m]"]
        for i in range(3):
            np.testing.assert_array_equal(_line(torque, index=i), r.logs["torque"][i])
            np.testing.assert_array_equal(_line(by_label["wheel angle [rad]"], index=i), r.wheel_angle[i])
            np.testing.assert_array_equal(_line(by_label["angular velocity [rad/s]"], index=i),
                                          r.body_rate[i])
    if kind == "chain":
        tilt_ax = by_label["tilt [deg]"]
        np.testing.assert_array_equal(_line(tilt_ax, "from the corner pose"), np.degrees(r.tilt))
        np.testing.assert_array_equal(_line(tilt_ax, "from the edge pose"), np.degrees(r.tilt_from_edge))
        # lying on the face at t = 0: 45 deg from the edge's up, 54.7 from the corner's
        np.testing.assert_allclose(np.degrees([r.tilt_from_edge[0], r.tilt[0]]),
                                   [45.0, math.degrees(math.acos(1 / math.sqrt(3)))], atol=0.5)
        for i in range(3):
            np.testing.assert_array_equal(_line(by_label["wheel torque [N m]"], index=i), r.torque[i])
    if kind == "corner_lqr":
        np.testing.assert_array_equal(_line(panels[0], "roll $\\gamma$"), np.degrees(r.attitude[0]))
        np.testing.assert_array_equal(_line(panels[0], "pitch $\\beta$"), np.degrees(r.attitude[1]))
        for i in range(3):
            np.testing.assert_array_equal(_line(panels[1], index=i), r.logs["motor_current"][i])
    plt.close(fig)


def test_plot_scenario_writes_the_figure(short_runs, tmp_path):
    path = plot_scenario(short_runs["cubli_usp_yaw_tracking"], tmp_path / "f" / "yaw.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000


def test_the_attitude_and_rates_are_drakes(short_runs):
    """The yaw, roll and pitch against Drake's RollPitchYaw of R_WB R_WE^T, and the body
    rate against the rotation's finite difference (a second method)."""
    r = short_runs["cubli_usp_yaw_tracking"]
    sd = build(r.scenario)
    plant, body = sd.cube.plant, sd.cube.body
    R_WE = equilibrium_pose(sd.cube, r.scenario.target_equilibrium()).rotation()
    ctx = plant.CreateDefaultContext()
    Rs = []
    for k in range(len(r.times)):
        plant.SetPositionsAndVelocities(ctx, r.states[:, k])
        R = plant.EvalBodyPoseInWorld(ctx, body).rotation()
        Rs.append(R.matrix())
        rpy = RollPitchYaw(R.multiply(R_WE.inverse())).vector()
        np.testing.assert_allclose(r.attitude[:2, k], rpy[:2], atol=1e-12)
        assert math.remainder(r.attitude[2, k] - rpy[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    h = r.times[1] - r.times[0]
    for k in range(10, len(Rs) - 1, 17):
        dR = Rs[k].T @ Rs[k + 1]  # body frame: R(t + h) = R(t) exp([w_B] h)
        w_fd = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (2 * h)
        np.testing.assert_allclose(w_fd, 0.5 * (r.body_rate[:, k] + r.body_rate[:, k + 1]), atol=2e-3)


def test_the_yaw_reference_is_paper_003_exp2s_sinusoid(short_runs):
    """Exp. 2 (true state): the plotted reference is the latched yaw plus 30 deg
    sin(2 pi 0.2 t), and the yaw follows it."""
    r = short_runs["cubli_usp_yaw_tracking"]
    c = r.scenario.controller
    expected = r.yaw_reference[0] + math.radians(c.yaw_amplitude_deg) * np.sin(
        2 * math.pi * c.yaw_frequency_hz * r.times)
    np.testing.assert_allclose(r.yaw_reference, expected, atol=1e-9)
    assert np.ptp(r.yaw_reference) > math.radians(10.0)
    assert np.max(np.abs(r.attitude[2] - r.yaw_reference)) < math.radians(3.0)


def test_the_corner_lqr_figure_asks_for_the_motor_current():
    s = load_scenario(diagrams_dir() / "cubli_eth_corner_lqr.yaml", ["duration=0.05"])
    assert figure_logs(s) == ("motor_current",)
    with pytest.raises(ValueError, match="motor_current.*figure_logs"):
        make_figure(run(s))


@pytest.fixture(scope="module")
def jump():
    """The demo's jump: brake at about 6.0 s, caught at about 6.1 s."""
    return _run("cube1d_jump_balance", "duration=6.6")


def test_the_demo_figures_mode_labels_do_not_overlap(jump):
    fig = make_figure(jump)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    band = _panels(fig)[0]
    legend = band.get_legend()
    shown = [m["mode"] for m in jump.summary()["modes"]]
    assert [t.get_text() for t in legend.get_texts()] == list(dict.fromkeys(shown))
    assert {"brake", "flight", "balance"} <= set(shown)
    boxes = [t.get_window_extent(renderer) for t in legend.get_texts()]
    boxes.append(fig._suptitle.get_window_extent(renderer))
    for a, b in itertools.combinations(boxes, 2):
        assert not a.overlaps(b), (a, b)
    # the labels are the legend's only: no mode name printed on an axis
    for ax in fig.axes:
        assert not [t for t in ax.texts if t.get_text() in shown]
    # and the legend sits above the band, below the title
    band_box = band.get_window_extent(renderer)
    assert all(b.y0 >= band_box.y1 - 1 for b in boxes[:-1])
    assert all(b.y1 <= boxes[-1].y0 + 1 for b in boxes[:-1])


def test_the_demo_figures_inset_zooms_on_the_jump(jump):
    out = jump.summary()
    t_brake, t_catch = out["brake_time_s"], out["capture_time_s"]
    assert 0.05 < t_catch - t_brake < 0.3
    fig = make_figure(jump)
    panels = _panels(fig)
    insets = {ax.get_ylabel(): ax.child_axes for ax in panels if ax.child_axes}
    assert sorted(insets) == ["tilt about the axle [deg]", "tilt rate [deg/s]"]
    for label, (ins,) in insets.items():
        lo, hi = ins.get_xlim()
        assert lo <= t_brake and t_catch <= hi and hi - lo < 0.5
        x, y = ins.get_lines()[0].get_data()
        k = (jump.times >= lo) & (jump.times <= hi)
        np.testing.assert_array_equal(x, jump.times[k])
        np.testing.assert_array_equal(y, _line([ax for ax in panels if ax.get_ylabel() == label][0])[k])
    (ins,) = insets["tilt about the axle [deg]"]
    y = ins.get_lines()[0].get_ydata()
    # the window holds the lift-off: the tilt leaves the floor (-45 deg) inside it
    assert y[0] == pytest.approx(-45.0, abs=0.5) and y[-1] > -20.0


def test_readme_links_each_shipped_scenarios_committed_figure():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    for name in EXPECTED:
        png = root / "docs" / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
        assert f"(docs/figures/{name}.png)" in readme, name
