"""Regenerate the figures of docs/ from the shipped scenarios.

One figure per shipped scenario (``<scenario>.png``, the panels of the paper figure it
corresponds to, ``cubli_drake.viz.figures``), paper 003 Exp. 3's comparison, the jump
threshold and the identification's Bode plot (paper 001 Fig. 8).

Run: .venv/bin/python docs/figures/make_figures.py   (a few minutes)
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cubli_drake.control import config as kinds  # noqa: E402
from cubli_drake.experiments.sweep import jump_threshold  # noqa: E402
from cubli_drake.analysis.sysid import make_figure as sysid_figure  # noqa: E402
from cubli_drake.scenario.builder import DEFAULT_LOGS  # noqa: E402
from cubli_drake.scenario.run import run  # noqa: E402
from cubli_drake.scenario.schema import diagrams_dir, load_scenario  # noqa: E402
from cubli_drake.viz.figures import figure_logs, plot_scenario  # noqa: E402

HERE = Path(__file__).parent


def response(name):
    s = load_scenario(diagrams_dir() / f"{name}.yaml")
    r = run(s, logs=DEFAULT_LOGS + figure_logs(s))
    plot_scenario(r, HERE / f"{name}.png")
    return r.summary()


def exp3():
    """Paper 003 Exp. 3 (Figs. 27-28): FL against the linear PD, 0.2 and 0.5 N m."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    rows = []
    for torque, ax in ((0.2, axes[0]), (0.5, axes[1])):
        for kind, style in ((kinds.FeedbackLinearization, "C0"), (kinds.EulerPd, "C3")):
            s = load_scenario(diagrams_dir() / "cubli_usp_disturbance.yaml")
            s.controller = kind(period=s.controller.period)
            ctrl = s.controller.kind
            s.disturbances[0].torque = [torque, torque, 0.0]
            r = run(s)
            out = r.summary()
            rows.append({"torque_Nm": torque, "controller": ctrl, "peak_tilt_deg": out["max_tilt_deg"],
                         "recovered": out["balanced"]})
            label = f"{ctrl}: peak {out['max_tilt_deg']:.1f} deg, {'recovers' if out['balanced'] else 'falls'}"
            ax.plot(r.times, np.degrees(r.tilt), style, label=label)
        ax.axvspan(1.0, 1.2, color="0.9")
        ax.set_ylabel("tilt [deg]")
        ax.set_title(f"{torque} N m for 0.2 s on the x and y motors", fontsize=9)
        ax.legend(fontsize=8)
    axes[1].set_xlabel("time [s]")
    fig.suptitle("paper 003 Exp. 3: Fig. 27 (linear, euler_pd) against Fig. 28 (nonlinear, "
                 "feedback_linearization)", fontsize=10)
    fig.tight_layout()
    fig.savefig(HERE / "cubli_usp_exp3.png", dpi=110)
    plt.close(fig)
    return rows


def threshold():
    fig, ax = plt.subplots(figsize=(7, 4))
    out = {}
    for brake, style in (("ideal", "C0o-"), ("modelled", "C1s-")):
        r = jump_threshold("cube1d", brake, processes=2)
        s = r.summary()
        out[brake] = {k: s[k] for k in ("threshold_rpm", "eq23_threshold_rpm", "relative_difference")}
        runs = [x for x in s["runs"] if not x["reached_upright"]] + [x for x in s["runs"] if x["reached_upright"]]
        runs.sort(key=lambda x: x["speed_rpm"])
        ax.plot([x["speed_rpm"] for x in runs], [min(x["max_tilt_deg"], 0.0) for x in runs], style,
                label=f"{brake} brake: threshold {s['threshold_rpm']:.0f} rpm", ms=3)
        w23 = s["eq23_threshold_rpm"]
    ax.axvline(w23, color="k", ls="--", lw=1, label=f"eq. (23) from the plant: {w23:.0f} rpm")
    ax.set_xlabel("wheel speed at the brake [rpm]")
    ax.set_ylabel("highest tilt reached [deg] (0 = upright)")
    ax.set_title("cube1d jump-up from lying (-45 deg) on the hinge", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "cube1d_jump_threshold.png", dpi=110)
    plt.close(fig)
    return out


def main():
    results = {p.stem: response(p.stem) for p in sorted(diagrams_dir().glob("*.yaml"))}
    results["exp3"] = exp3()
    results["threshold"] = threshold()
    results["sysid"] = sysid_figure(HERE / "cubli_eth_sysid_bode.png")[1]
    (HERE / "figures.json").write_text(json.dumps(results, indent=1, default=str))
    print(json.dumps({"exp3": results["exp3"], "threshold": results["threshold"]}, indent=1))


if __name__ == "__main__":
    main()
