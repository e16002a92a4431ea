"""Meshcat: bound to localhost, headless, and the recording shows the cube (a screenshot
of the exported HTML in headless Chromium, which .ci/run installs)."""

import shutil
import subprocess

import pytest

from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import diagrams_dir, load_scenario
from cubli_drake.viz.meshcat import start_meshcat, write_recording

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    meshcat = start_meshcat()  # localhost
    s = load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml")
    s.duration = 8.0
    result = run(s, meshcat=meshcat)
    path = write_recording(meshcat, tmp_path_factory.mktemp("rec") / "jump.html")
    return meshcat, path, result


def test_meshcat_binds_localhost_and_records(recording):
    meshcat, path, result = recording
    # what was recorded is the scenario's jump: up (brake at 6.0 s) and balanced by 8 s
    summary = result.summary()
    assert summary["jumped"] and summary["balanced"], summary
    assert meshcat.web_url().startswith("http://localhost:")
    html = path.read_text()
    assert "animation" in html and len(html) > 100_000  # the scene and its packed animation


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed (.ci/run installs it)")
def test_screenshot_of_the_recording_shows_the_cube(recording, tmp_path):
    _, path, _ = recording
    shot = _screenshot(path, tmp_path)
    import matplotlib.image

    img = matplotlib.image.imread(str(shot))[..., :3]
    # the wheel is orange (0.85, 0.35, 0.1): count such pixels near the centre
    h, w, _ = img.shape
    centre = img[h // 4: 3 * h // 4, w // 4: 3 * w // 4]
    orange = (centre[..., 0] > 0.6) & (centre[..., 1] < 0.5) & (centre[..., 2] < 0.4)
    assert orange.sum() > 300, f"only {orange.sum()} orange pixels: no wheel on screen"


def test_a_scene_graph_only_with_a_visualizer_or_contact():
    """The hinge scenario's station has no SceneGraph (its query_object refuses with the
    option's name) unless built with a Meshcat; the free pivot's always has one; an
    explicit plant.scene_graph: false refuses the Meshcat."""
    from pydrake.geometry import MeshcatVisualizer

    from cubli_drake.scenario.builder import build
    from cubli_drake.scenario.schema import ScenarioError, apply_overrides
    from cubli_drake.station.station import StationError

    def names(sd):
        return [s.get_name() for s in sd.station.diagram.GetSystems()]

    s = load_scenario(diagrams_dir() / "cube1d_edge_lqr.yaml")
    plain = build(s)
    assert "scene_graph" not in names(plain) and not plain.cube.has_scene_graph
    assert not plain.station.HasOutputPort("query_object")
    with pytest.raises(StationError, match=r"query_object: .*plant.scene_graph None on pivot 'hinge'"):
        plain.station.GetOutputPort("query_object")
    meshcat = start_meshcat()
    drawn = build(s, meshcat=meshcat)
    assert "scene_graph" in names(drawn) and drawn.station.HasOutputPort("query_object")
    assert any(isinstance(x, MeshcatVisualizer) for x in drawn.diagram.GetSystems())
    assert s.plant.scene_graph is None  # the scenario itself is left as it was
    # YAML's off (a boolean), as a user would write it
    off = apply_overrides(load_scenario(diagrams_dir() / "cube1d_edge_lqr.yaml"), ["plant.scene_graph=off"])
    assert "scene_graph" not in names(build(off))
    with pytest.raises(ScenarioError, match=r"meshcat: plant.scene_graph: False, but a visualizer"):
        build(off, meshcat=meshcat)
    free = build(load_scenario(diagrams_dir() / "cubli_eth_jump.yaml"))
    assert "scene_graph" in names(free)
    with pytest.raises(ScenarioError, match=r"plant.scene_graph=maybe.*scene_graph"):
        apply_overrides(load_scenario(diagrams_dir() / "cube1d_edge_lqr.yaml"), ["plant.scene_graph=maybe"])


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed (.ci/run installs it)")
def test_the_play_page_has_its_controls_and_shows_the_cube(tmp_path):
    """``cubli-drake play``'s live page (the Meshcat server of a PlaySession, the jump
    scenario): the browser's DOM holds every button, gain slider and readout of the
    session, and a screenshot shows the cube."""
    from cubli_drake.scenario import play

    meshcat = start_meshcat()
    session = play.PlaySession(load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml"), meshcat)
    session.run(0.5, realtime=False)
    labels = [play.PUSH, play.RESET, play.STOP, play.JUMP, play.PUSH_IMPULSE, play.PUSH_DIRECTION,
              play.TILT, play.wheel_readout(0), play.mode_readout("lying")] + [k.label for k in session.knobs]
    assert any(label.startswith("PID") for label in labels)
    dom = _chromium(meshcat.web_url(), tmp_path, "dom").read_text()
    missing = [label for label in labels if label not in dom]
    assert not missing, f"the page lacks {missing}"
    import matplotlib.image

    img = matplotlib.image.imread(str(_chromium(meshcat.web_url(), tmp_path, "shot")))[..., :3]
    h, w, _ = img.shape
    centre = img[h // 4: 3 * h // 4, w // 4: 3 * w // 4]
    # the orange wheel (0.85, 0.35, 0.1), here seen through the estimate's translucent
    # blue ghost: clearly redder than green and blue (the floor and sky are grey-green)
    r, g, b = centre[..., 0], centre[..., 1], centre[..., 2]
    wheel = (r > 0.5) & (r > g + 0.12) & (r > b + 0.12)
    assert wheel.sum() > 300, f"only {wheel.sum()} wheel pixels: no wheel on screen"


def _screenshot(page, tmp_path, attempts=3, timeout=90):
    return _chromium(page.as_uri(), tmp_path, "shot", attempts, timeout)


def _chromium(uri, tmp_path, what, attempts=3, timeout=90):
    """Headless Chromium on ``uri``: a screenshot (``what`` "shot", the PNG's path) or the
    DOM after the page's scripts ran ("dom", a file holding it). Chromium now and then
    hangs (one CI run waited 120 s for a screenshot that takes 5-20 s here); each attempt
    runs in its own process group, which is killed whole on a timeout, with a fresh
    profile, and the next attempt starts clean. Fails after ``attempts`` hangs or on any
    Chromium error."""
    import os
    import signal

    for attempt in range(attempts):
        shot = tmp_path / f"{what}{attempt}.png"
        dom = tmp_path / f"{what}{attempt}.html"
        log = tmp_path / f"chromium_{what}{attempt}.log"
        action = [f"--screenshot={shot}"] if what == "shot" else ["--dump-dom"]
        with open(log, "wb") as err, open(dom, "wb") as out:
            proc = subprocess.Popen(
                [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
                 "--enable-unsafe-swiftshader", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 f"--user-data-dir={tmp_path / f'profile_{what}{attempt}'}", "--window-size=900,700",
                 "--virtual-time-budget=8000", *action, uri],
                stdout=out if what == "dom" else err, stderr=err, start_new_session=True)
            try:
                rc = proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                continue
        result = shot if what == "shot" else dom
        assert rc == 0 and result.exists() and result.stat().st_size > 0, \
            f"chromium exit {rc}: {log.read_text()[-2000:]}"
        return result
    pytest.fail(f"chromium hung {attempts} times ({timeout} s each); last log: "
                f"{log.read_text()[-2000:]}")
