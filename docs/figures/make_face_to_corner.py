"""The Meshcat recording of the whole jump-up (paper 001 Fig. 2, face -> edge -> corner).

Run: PYTHONPATH=. .venv/bin/python docs/figures/make_face_to_corner.py   (about a minute)

Writes docs/figures/cubli_eth_face_to_corner.html, a self-contained page that replays
the run of ``cubli_eth_face_to_corner``.  The scenario's figure (like every shipped
scenario's) comes from make_figures.py.
"""

from pathlib import Path

from cubli_drake.scenario.builder import build
from cubli_drake.scenario.run import run_diagram
from cubli_drake.scenario.schema import diagrams_dir, load_scenario
from cubli_drake.viz.meshcat import start_meshcat, write_recording

HERE = Path(__file__).parent


def main():
    meshcat = start_meshcat()
    s = load_scenario(diagrams_dir() / "cubli_eth_face_to_corner.yaml")
    sd = build(s, meshcat)
    r = run_diagram(sd, meshcat=meshcat)
    write_recording(meshcat, HERE / "cubli_eth_face_to_corner.html")
    out = r.summary()
    print([(m["mode"], round(m["t_s"], 3)) for m in out["modes"]], out["balanced"])


if __name__ == "__main__":
    main()
