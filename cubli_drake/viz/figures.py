"""Figures (matplotlib, PNG) and the diagram's wiring.

``plot_response``: tilt, tilt rate and wheel speed against time, as paper 000 Figs.
15-20 and paper 003 Figs. 24-28, with the jump supervisor's modes shaded.
"""

import math
from pathlib import Path

import numpy as np

RPM = 60.0 / (2 * math.pi)
MODE_COLORS = ("0.95", "#fde2c8", "#f8b4b4", "#d7e8fb", "#d9f2d9", "#eeeeee", "#dddddd",
               # the chain's corner stage (cubli_drake.laws.chain)
               "#fcd9a8", "#f4a3a3", "#bfe6bf", "#e6d3f5")


def plot_response(result, path: Path, title: str = "") -> Path:
    """Three stacked panels of a ``SimulationResult``; returns the PNG's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..laws.chain import CHAIN_MODE_NAMES as MODE_NAMES

    t = result.times
    tilt = np.degrees(result.tilt)
    rate = np.gradient(tilt, t) if len(t) > 1 else np.zeros_like(tilt)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    mode = result.logs.get("mode")
    if mode is not None:
        m = np.round(mode[0]).astype(int)
        edges = np.flatnonzero(np.diff(m)) + 1
        starts = np.concatenate([[0], edges])
        ends = np.concatenate([edges, [len(m) - 1]])
        for a, b in zip(starts, ends):
            for ax in axes:
                ax.axvspan(t[a], t[b], color=MODE_COLORS[m[a] % len(MODE_COLORS)], lw=0)
            axes[0].text(t[a], 1.0, MODE_NAMES[m[a]], transform=axes[0].get_xaxis_transform(),
                         fontsize=7, va="bottom")
    axes[0].plot(t, tilt, "k")
    axes[0].set_ylabel("tilt from upright [deg]")
    axes[1].plot(t, rate, "C0")
    axes[1].set_ylabel("tilt rate [deg/s]")
    for i in range(result.wheel_speed.shape[0]):
        axes[2].plot(t, result.wheel_speed[i] * RPM, label=f"wheel {i + 1}")
    axes[2].set_ylabel("wheel speed [rpm]")
    axes[2].set_xlabel("time [s]")
    if result.wheel_speed.shape[0] > 1:
        axes[2].legend(fontsize=8)
    if title:
        axes[0].set_title(title, fontsize=10, pad=14)
    return save_figure(fig, path, dpi=110)


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Lay out, write as PNG (creating the folder), close; returns the path."""
    import matplotlib.pyplot as plt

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
