"""The whole jump-up (paper 001 Fig. 2): the figure and the Meshcat recording.

Run: PYTHONPATH=. .venv/bin/python docs/figures/make_face_to_corner.py   (about a minute)

Writes docs/figures/cubli_eth_face_to_corner.png (tilt from the corner pose, tilt rate and
the three wheel speeds against time, each supervisor mode shaded and named) and
docs/figures/cubli_eth_face_to_corner.html (the Meshcat recording of the same run, a
self-contained page), and the same for the recovery scenario (cubli_eth_corner_recovery).
"""

from pathlib import Path

from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import diagrams_dir, load_scenario
from cubli_drake.viz.figures import plot_response
from cubli_drake.viz.meshcat import start_meshcat, write_recording

HERE = Path(__file__).parent


def main():
    meshcat = start_meshcat()
    for name in ("cubli_eth_face_to_corner", "cubli_eth_corner_recovery"):
        s = load_scenario(diagrams_dir() / f"{name}.yaml")
        meshcat.Delete()
        r = run(s, meshcat=meshcat)
        plot_response(r, HERE / f"{name}.png", title=s.description + " (tilt: from the corner pose)")
        write_recording(meshcat, HERE / f"{name}.html")
        out = r.summary()
        print(name, [(m["mode"], round(m["t_s"], 3)) for m in out["modes"]], out["balanced"])


if __name__ == "__main__":
    main()
