"""A regular (non-editable) install: the wheel holds every package and data file, and the
installed command works from a folder outside the checkout."""

import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "cubli_drake"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """The wheel of this checkout, built the way `pip install .` builds it (setuptools from
    the test environment, so no network)."""
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
         "--quiet", "-w", str(out), str(ROOT)],
        capture_output=True, text=True, timeout=300, cwd=out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    wheels = list(out.glob("cubli_drake-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def test_the_wheel_holds_every_package_and_shipped_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    modules = {str(p.relative_to(ROOT)) for p in PACKAGE.rglob("*.py")
               if "__pycache__" not in p.parts}
    assert modules and modules - names == set(), sorted(modules - names)
    data = {f"cubli_drake/models/{p.name}" for p in (ROOT / "urdf").iterdir()
            if p.suffix in (".urdf", ".yaml", ".xml")}
    data |= {f"cubli_drake/diagrams/{p.name}" for p in (ROOT / "diagrams").glob("*.yaml")}
    assert len(data) >= 18 and data - names == set(), sorted(data - names)


def _site_dirs():
    paths = sysconfig.get_paths()
    return sorted({paths["purelib"], paths["platlib"]})


@pytest.mark.slow
def test_installed_wheel_runs_from_another_folder(wheel, tmp_path):
    """A fresh virtual environment, the wheel installed into it (the test environment's
    Drake, numpy, scipy and matplotlib reached through a .pth file, so nothing is
    downloaded, and the checkout itself not on the path), then the command run from an
    empty folder: it lists the shipped scenarios from the installed package and simulates
    one by name; nothing is written into the installed package."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    # Plain path lines: the directories join sys.path, but the .pth files inside them
    # (the checkout's editable-install hook among them) are not run.
    (site / "test_environment.pth").write_text("\n".join(_site_dirs()) + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", str(wheel)],
                   check=True, timeout=300)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    cli = str(venv / "bin" / "cubli-drake")

    def run(*args):
        proc = subprocess.run([cli, *args], cwd=work, env=env, capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return proc.stdout

    where = subprocess.run([str(py), "-c", "import cubli_drake; print(cubli_drake.__file__)"],
                           cwd=work, env=env, check=True, capture_output=True, text=True).stdout
    installed = Path(where.strip()).parent
    assert installed.is_relative_to(venv), f"imported {where} instead of the installed package"
    before = sorted(str(p) for p in installed.rglob("*") if "__pycache__" not in p.parts)

    listing = json.loads(run("list", "--json"))
    assert Path(listing["scenarios_dir"]) == installed / "diagrams"
    assert listing["scenarios"] == sorted(p.stem for p in (ROOT / "diagrams").glob("*.yaml"))

    summary = json.loads(run("simulate", "cube1d_edge_lqr", "--duration", "1.0", "--quiet", "--json"))
    assert summary["scenario"] == "cube1d_edge_lqr" and summary["balanced"], summary

    # a scenario of the user's own, with its robot spec beside it, run from the folder above
    own = work / "myrobot"
    own.mkdir()
    spec = (installed / "models" / "cube1d.yaml").read_text()
    (own / "mycube.yaml").write_text(spec.replace("urdf: cube1d.urdf",
                                                  f"urdf: {installed / 'models' / 'cube1d.urdf'}"))
    scenario = (installed / "diagrams" / "cube1d_edge_lqr.yaml").read_text()
    (own / "edge.yaml").write_text(scenario.replace("robot: cube1d", "robot: mycube.yaml"))
    mine = json.loads(run("simulate", "myrobot/edge.yaml", "--duration", "1.0", "--quiet", "--json"))
    # the same robot and scenario through the user's files: the same run, bit for bit
    assert mine["robot"] == "mycube.yaml" and mine["balanced"], mine
    assert mine["final_tilt_deg"] == summary["final_tilt_deg"], (mine, summary)

    after = sorted(str(p) for p in installed.rglob("*") if "__pycache__" not in p.parts)
    assert after == before, "the run wrote into the installed package"
    assert sorted(p.name for p in work.iterdir()) == ["myrobot"], "the run wrote into the folder"
