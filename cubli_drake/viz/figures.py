"""Figures (matplotlib, PNG) and the diagram's wiring.

``plot_scenario(result, path)`` draws a run as the paper figure its scenario reproduces:
one figure function per figure kind, the kind chosen from the scenario by
``figure_kind`` (the table ``FIGURE_KINDS`` is the one place that says which paper
figure each kind's panels are):

- ``edge``: paper 000 Figs. 15-17 (balancing on an edge): tilt, tilt rate, wheel speed;
- ``jump``: paper 000 Figs. 18-20 (jump-up and balance): a band of the supervisor's modes
  (paper 000 Figs. 13-14), tilt (Fig. 18), wheel speed (Fig. 19), tilt rate (Fig. 20),
  the tilt and its rate each with a zoomed inset on the jump (brake, flight, catch);
- ``corner``: paper 003 Figs. 24-28 (feedback linearization on the corner): inclination,
  yaw and the yaw reference, body angular velocities, wheel angles, wheel speeds, wheel
  torques;
- ``corner_lqr``: paper 001 Figs. 9-12 (corner LQR): roll and pitch, motor currents,
  body angular velocities, wheel speeds.

The title is the scenario's ``description`` and its ``paper_figure`` (the paper figure
it corresponds to), or the kind's paper figures when it names none.  Every line is a
signal of the ``SimulationResult`` (``cubli_drake.scenario.scoring``), SI inside, turned
into degrees and rpm here.  ``figure_logs(scenario)`` names the signals a kind needs
beyond the run's default logs (``build(logs=...)``).
"""

import math
from pathlib import Path
from typing import Callable, Dict, NamedTuple, Tuple

import numpy as np

from ..laws.chain import CHAIN_MODE_NAMES as MODE_NAMES
from ..laws.supervisor import BALANCE, BRAKE

RPM = 60.0 / (2 * math.pi)
MODE_COLORS = ("0.85", "#fdbf6f", "#e31a1c", "#a6cee3", "#b2df8a", "#cab2d6", "0.55",
               # the chain's corner stage (cubli_drake.laws.chain)
               "#ff7f00", "#b15928", "#33a02c", "#fb9a99")
# The jump inset: from this long before the brake to this long after the catch [s].
INSET_BEFORE_S, INSET_AFTER_S = 0.05, 0.25


class FigureKind(NamedTuple):
    plot: Callable  # (fig, result) -> None
    paper: str  # the paper figures whose panels it draws
    logs: Tuple[str, ...]  # logged signals it needs beyond the run's defaults
    height: float  # the figure's height [in] (8 in wide)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ------------------------------------------------------------------ the panels
def _signed_tilt(result):
    """(tilt [rad], tilt rate [rad/s], what they are): on the hinge the signed angle about
    the axle (world x) and its rate, paper 000's theta_P; elsewhere the tilt from the
    target's up and the body's angular speed."""
    if result.scenario.plant.pivot == "hinge":
        return result.attitude[0], result.angular_velocity_W[0], "tilt about the axle"
    return result.tilt, np.linalg.norm(result.angular_velocity_W, axis=0), "tilt"


STYLES = ("-", "--", ":")  # lines that coincide (a corner's three axes) stay visible


def _lines(ax, t, values, scale, label, names):
    """One line per row of ``values`` times ``scale``, a legend when there are several."""
    for i in range(values.shape[0]):
        ax.plot(t, values[i] * scale, STYLES[i % len(STYLES)], color=f"C{i}", lw=1, label=names[i])
    ax.set_ylabel(label)
    if values.shape[0] > 1:
        ax.legend(fontsize=7, loc="best", ncol=values.shape[0])


def _wheels(ax, t, values, scale, label):
    _lines(ax, t, values, scale, label, [f"wheel {i + 1}" for i in range(values.shape[0])])


def _xyz(ax, t, values, scale, label, names=("x", "y", "z")):
    _lines(ax, t, values, scale, label, names)


def _plot_edge(fig, result):
    tilt, rate, what = _signed_tilt(result)
    t = result.times
    axes = fig.subplots(3, 1, sharex=True)
    axes[0].plot(t, np.degrees(tilt), "k", lw=1)
    axes[0].set_ylabel(f"{what} [deg]")
    axes[1].plot(t, np.degrees(rate), "C0", lw=1)
    axes[1].set_ylabel("tilt rate [deg/s]" if what != "tilt" else "angular speed [deg/s]")
    _wheels(axes[2], t, result.wheel_speed, RPM, "wheel speed [rpm]")
    axes[-1].set_xlabel("time [s]")


def mode_segments(times, mode):
    """[(mode index, t_start, t_end)] of the logged supervisor mode, one per run of equal
    modes (each ends where the next begins; the last at the last sample)."""
    m = np.round(np.asarray(mode)).astype(int)
    edges = np.flatnonzero(np.diff(m)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(m) - 1]])
    return [(int(m[a]), float(times[a]), float(times[b])) for a, b in zip(starts, ends)]


def jump_window(times, mode):
    """(t0, t1) of the jump inset: from ``INSET_BEFORE_S`` before the last brake to
    ``INSET_AFTER_S`` after the catch (the supervisor's hand-over to balance) that follows
    it, or to the end of the log without one; None without a brake."""
    segs = mode_segments(times, mode)
    brakes = [a for m, a, _ in segs if m == BRAKE]
    if not brakes:
        return None
    t_brake = brakes[-1]
    catches = [a for m, a, _ in segs if m == BALANCE and a >= t_brake]
    t_end = catches[0] + INSET_AFTER_S if catches else float(times[-1])
    return max(float(times[0]), t_brake - INSET_BEFORE_S), min(float(times[-1]), t_end)


def _mode_spans(ax, segs):
    for m, a, b in segs:
        ax.axvspan(a, b, color=MODE_COLORS[m % len(MODE_COLORS)], lw=0, alpha=0.35)


def _inset(ax, t, y, window, segs, style, above: bool):
    """A zoomed inset of (t, y) over ``window``, in the half of ``ax`` away from the data's
    end (above: the upper half)."""
    ins = ax.inset_axes([0.5, 0.56 if above else 0.08, 0.47, 0.38])
    _mode_spans(ins, segs)
    k = (t >= window[0]) & (t <= window[1])
    ins.plot(t[k], y[k], style, lw=1.2)
    ins.set_xlim(*window)
    ins.tick_params(labelsize=6)
    ax.indicate_inset_zoom(ins, edgecolor="0.4")
    return ins


def _mode_band(band, t, mode):
    """The supervisor's modes as coloured spans on ``band``, named in a legend above it
    (names in a legend cannot overlap, however short a mode); returns the segments."""
    from matplotlib.patches import Patch

    segs = mode_segments(t, mode)
    _mode_spans(band, segs)
    band.set_yticks([])
    band.set_ylabel("mode", rotation=0, ha="right", va="center")
    shown = list(dict.fromkeys(m for m, _, _ in segs))
    ncol = min(len(shown), 6)
    band.legend([Patch(color=MODE_COLORS[m % len(MODE_COLORS)], alpha=0.6) for m in shown],
                [MODE_NAMES[m] for m in shown], loc="lower left", bbox_to_anchor=(0.0, 1.05, 1.0, 0.3),
                mode="expand", ncol=ncol, fontsize=8, frameon=False, handlelength=1.5)
    return segs


def _plot_jump(fig, result):
    tilt, rate, what = _signed_tilt(result)
    t = result.times
    band, ax_tilt, ax_speed, ax_rate = fig.subplots(
        4, 1, sharex=True, gridspec_kw={"height_ratios": [0.35, 1, 1, 1]})
    segs = _mode_band(band, t, result.logs["mode"][0])
    tilt_deg, rate_deg = np.degrees(tilt), np.degrees(rate)
    ax_tilt.plot(t, tilt_deg, "k", lw=1)
    ax_tilt.set_ylabel(f"{what} [deg]")
    _wheels(ax_speed, t, result.wheel_speed, RPM, "wheel speed [rpm]")
    ax_rate.plot(t, rate_deg, "C0", lw=1)
    ax_rate.set_ylabel("tilt rate [deg/s]" if what != "tilt" else "angular speed [deg/s]")
    ax_rate.set_xlabel("time [s]")
    for ax in (ax_tilt, ax_speed, ax_rate):
        _mode_spans(ax, segs)
    window = jump_window(t, result.logs["mode"][0])
    if window is not None:
        for ax, y, style in ((ax_tilt, tilt_deg, "k"), (ax_rate, rate_deg, "C0")):
            lo, hi = ax.get_ylim()
            _inset(ax, t, y, window, segs, style, above=y[-1] < 0.5 * (lo + hi))


def _plot_chain(fig, result):
    """The whole jump-up (paper 001 Fig. 2): the modes, the tilt from the edge and from the
    corner equilibria (each stage's target), the wheel speeds and the wheel torques."""
    t = result.times
    band, ax_tilt, ax_speed, ax_torque = fig.subplots(
        4, 1, sharex=True, gridspec_kw={"height_ratios": [0.35, 1.2, 1, 1]})
    segs = _mode_band(band, t, result.logs["mode"][0])
    ax_tilt.plot(t, np.degrees(result.tilt_from_edge), "C0", lw=1, label="from the edge pose")
    ax_tilt.plot(t, np.degrees(result.tilt), "C3", lw=1, label="from the corner pose")
    ax_tilt.set_ylabel("tilt [deg]")
    ax_tilt.legend(fontsize=7, loc="best")
    _wheels(ax_speed, t, result.wheel_speed, RPM, "wheel speed [rpm]")
    _wheels(ax_torque, t, result.torque, 1.0, "wheel torque [N m]")
    ax_torque.set_xlabel("time [s]")
    for ax in (ax_tilt, ax_speed, ax_torque):
        _mode_spans(ax, segs)


def _plot_corner(fig, result):
    t = result.times
    axes = fig.subplots(5, 1, sharex=True)
    axes[0].plot(t, np.degrees(result.tilt), "k", lw=1, label="inclination")
    axes[0].plot(t, np.degrees(result.attitude[2]), "C1", lw=1, label="yaw")
    if result.yaw_reference is not None:
        axes[0].plot(t, np.degrees(result.yaw_reference), "C1--", lw=1, label="yaw reference")
    axes[0].set_ylabel("attitude [deg]")
    axes[0].legend(fontsize=7, loc="best", ncol=3)
    _xyz(axes[1], t, result.body_rate, 1.0, "angular velocity [rad/s]")
    _wheels(axes[2], t, result.wheel_angle, 1.0, "wheel angle [rad]")
    _wheels(axes[3], t, result.wheel_speed, RPM, "wheel speed [rpm]")
    _wheels(axes[4], t, result.torque, 1.0, "wheel torque [N m]")
    axes[-1].set_xlabel("time [s]")


def _plot_corner_lqr(fig, result):
    t = result.times
    if "motor_current" not in result.logs:
        raise ValueError(f"{result.scenario.name or 'scenario'}: the corner LQR figure (paper 001 "
                         "Fig. 10) needs the logged motor_current: run with "
                         "logs=DEFAULT_LOGS + figure_logs(scenario)")
    axes = fig.subplots(4, 1, sharex=True)
    _xyz(axes[0], t, result.attitude[:2], 180.0 / math.pi, "roll, pitch [deg]",
         names=("roll $\\gamma$", "pitch $\\beta$"))
    _wheels(axes[1], t, result.logs["motor_current"], 1.0, "motor current [A]")
    _xyz(axes[2], t, result.body_rate, 1.0, "angular velocity [rad/s]")
    _wheels(axes[3], t, result.wheel_speed, RPM, "wheel speed [rpm]")
    axes[-1].set_xlabel("time [s]")


FIGURE_KINDS: Dict[str, FigureKind] = {
    "edge": FigureKind(_plot_edge, "paper 000 Figs. 15-17", (), 6.5),
    "jump": FigureKind(_plot_jump, "paper 000 Figs. 18-20 (modes: Figs. 13-14)", (), 8.5),
    "chain": FigureKind(_plot_chain, "paper 001 Fig. 2 (a then b)", (), 8.5),
    "corner": FigureKind(_plot_corner, "paper 003 Figs. 24-28", (), 10.0),
    "corner_lqr": FigureKind(_plot_corner_lqr, "paper 001 Figs. 9-12", ("motor_current",), 8.5),
}


def figure_kind(scenario) -> str:
    """The figure kind (``FIGURE_KINDS``) of a scenario: a jump's; the corner feedback
    linearization's and its Euler-angle baseline's (paper 003); the corner LQR's (paper
    001); else balancing on an edge (paper 000).  The whole jump-up (a jump with a
    ``corner`` stage) has its own."""
    if scenario.jump is not None and scenario.corner is not None:
        return "chain"
    if scenario.jump is not None:
        return "jump"
    kind = scenario.controller.kind
    if kind in ("feedback_linearization", "euler_pd"):
        return "corner"
    if kind == "lqr" and scenario.controller.balance == "corner":
        return "corner_lqr"
    if scenario.plant.pivot == "ball":
        return "corner"
    return "edge"


def figure_logs(scenario) -> Tuple[str, ...]:
    """The signals the scenario's figure needs beyond the default logs."""
    return FIGURE_KINDS[figure_kind(scenario)].logs


def figure_title(scenario) -> str:
    """The scenario's description and the paper figure it corresponds to."""
    paper = scenario.paper_figure or f"panels of {FIGURE_KINDS[figure_kind(scenario)].paper}"
    import textwrap

    return "\n".join(textwrap.fill(line, 95) for line in (scenario.description or scenario.name, paper))


def make_figure(result):
    """The run's figure (a matplotlib Figure, laid out, not saved)."""
    plt = _pyplot()
    kind = FIGURE_KINDS[figure_kind(result.scenario)]
    fig = plt.figure(figsize=(8, kind.height))
    kind.plot(fig, result)
    fig.suptitle(figure_title(result.scenario), fontsize=10)
    fig.tight_layout()
    return fig


def plot_scenario(result, path: Path) -> Path:
    """``make_figure`` written as a PNG; returns its path."""
    return save_figure(make_figure(result), path, dpi=110, layout=False)


def save_figure(fig, path: Path, dpi: int = 110, layout: bool = True) -> Path:
    """Lay out (unless ``layout`` is False: already done), write as PNG (creating the
    folder), close; returns the path."""
    import matplotlib.pyplot as plt

    if layout:
        fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def export_diagram_graphviz(diagram, path: Path) -> Path:
    """The Diagram's wiring as Graphviz text (render with ``dot -Tpng``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(diagram.GetGraphvizString(max_depth=1))
    return path
