"""The whole jump-up (paper 001 Fig. 2): the figure and the Meshcat recording.

Run: PYTHONPATH=. .venv/bin/python docs/figures/make_face_to_corner.py   (about a minute)

Writes docs/figures/cubli_eth_face_to_corner.png (the tilt from the edge and the corner
poses, the three wheel speeds and the supervisor's mode against time, a dotted line at
each transition) and
docs/figures/cubli_eth_face_to_corner.html (the Meshcat recording of the same run, a
self-contained page), and the figure of the recovery scenario (cubli_eth_corner_recovery).
"""

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cubli_drake.laws.chain import CHAIN_MODE_NAMES  # noqa: E402
from cubli_drake.model.plant import equilibrium_pose  # noqa: E402
from cubli_drake.model.rotations import tilt_between  # noqa: E402
from cubli_drake.scenario.builder import build  # noqa: E402
from cubli_drake.scenario.run import run_diagram  # noqa: E402
from cubli_drake.scenario.schema import diagrams_dir, load_scenario  # noqa: E402
from cubli_drake.viz.figures import RPM, save_figure  # noqa: E402
from cubli_drake.viz.meshcat import start_meshcat, write_recording  # noqa: E402

HERE = Path(__file__).parent


def plot_chain(sd, r, path, title):
    """Tilt from the edge and the corner poses, wheel speeds and the supervisor's mode
    against time, a dotted line at each transition."""
    plant, cube = sd.cube.plant, sd.cube
    ups = {eq: equilibrium_pose(cube, eq).rotation().matrix().T @ [0, 0, 1.0] for eq in ("edge", "corner")}
    ctx = plant.CreateDefaultContext()
    tilt = {eq: np.empty(len(r.times)) for eq in ups}
    for k in range(len(r.times)):
        plant.SetPositionsAndVelocities(ctx, r.states[:, k])
        up = plant.EvalBodyPoseInWorld(ctx, cube.body).rotation().matrix().T @ [0, 0, 1.0]
        for eq in ups:
            tilt[eq][k] = math.degrees(tilt_between(up, ups[eq]))
    mode = np.round(r.logs["mode"][0]).astype(int)
    changes = np.flatnonzero(np.diff(mode)) + 1
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True,
                             gridspec_kw={"height_ratios": [2, 2, 1.6]})
    axes[0].plot(r.times, tilt["edge"], "C0", label="from the edge pose")
    axes[0].plot(r.times, tilt["corner"], "C3", label="from the corner pose")
    axes[0].set_ylabel("tilt [deg]")
    axes[0].legend(fontsize=8)
    for i in range(r.wheel_speed.shape[0]):
        axes[1].plot(r.times, r.wheel_speed[i] * RPM, label=f"wheel {i + 1}")
    axes[1].set_ylabel("wheel speed [rpm]")
    axes[1].legend(fontsize=8)
    used = sorted(set(mode))
    axes[2].step(r.times, [used.index(m) for m in mode], "k", where="post")
    axes[2].set_yticks(range(len(used)), [CHAIN_MODE_NAMES[m] for m in used], fontsize=8)
    axes[2].set_ylabel("mode")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        for k in changes:
            ax.axvline(r.times[k], color="0.6", ls=":", lw=0.8)
    axes[0].set_title(title, fontsize=9)
    return save_figure(fig, path)


def main():
    meshcat = start_meshcat()
    for name in ("cubli_eth_face_to_corner", "cubli_eth_corner_recovery"):
        s = load_scenario(diagrams_dir() / f"{name}.yaml")
        meshcat.Delete()
        sd = build(s, meshcat)
        r = run_diagram(sd, meshcat=meshcat)
        plot_chain(sd, r, HERE / f"{name}.png", title=s.description)
        if name == "cubli_eth_face_to_corner":  # one recording (2.8 MB) is enough for the repo
            write_recording(meshcat, HERE / f"{name}.html")
        out = r.summary()
        print(name, [(m["mode"], round(m["t_s"], 3)) for m in out["modes"]], out["balanced"])


if __name__ == "__main__":
    main()
