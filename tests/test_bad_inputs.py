"""Bad inputs on the four surfaces (scenario files, robot specs, the command line, the
Python API): each ends in a one-line error that names the file, the key or flag and the
value, with exit code 2 on the command line (no traceback), or the library's own
exception type. Add a case whenever a new input appears."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cubli_drake.cli import dumps, main
from cubli_drake.model.robot import RobotSpecError, load_robot, models_dir
from cubli_drake.scenario.builder import build
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import Scenario, ScenarioError, apply_overrides, diagrams_dir, load_scenario

EDGE = str(diagrams_dir() / "cube1d_edge_lqr.yaml")

# (case id, scenario file text, substrings the message must hold). "{file}" is the file.
SCENARIOS = [
    ("empty", "", ["{file}", "is empty"]),
    ("comments only", "# nothing\n\n", ["{file}", "is empty"]),
    ("duration not a number", "duration: abc\n", ["{file}", "duration", "'abc'", "not a number"]),
    ("duration negative", "duration: -1\n", ["{file}", "duration", "-1"]),
    ("duration zero", "duration: 0\n", ["{file}", "duration", "0"]),
    ("duration nan", "duration: .nan\n", ["{file}", "duration", "nan"]),
    ("log period longer than the run", "duration: 1\nlog_period: 5\n", ["{file}", "log_period", "5.0"]),
    ("log period negative", "log_period: -0.1\n", ["{file}", "log_period", "-0.1"]),
    ("seed negative", "random_seed: -3\n", ["{file}", "random_seed", "-3"]),
    ("seed too large", "random_seed: 99999999999\n", ["{file}", "random_seed", "99999999999"]),
    ("duplicate key", "duration: 1\nduration: 2\n", ["{file}", "line 2", "'duration'", "twice"]),
    ("duplicate key in a flow mapping", "initial: {tilt_deg: 1, tilt_deg: 2}\n",
     ["{file}", "'tilt_deg'", "twice"]),
    ("unknown key", "durration: 1\n", ["{file}", "'durration' is not a key of Scenario", "duration"]),
    ("unknown nested key", "initial: {tilt_degs: 3}\n",
     ["{file}", "'tilt_degs' is not a key of initial", "tilt_deg"]),
    ("unknown key of a tagged kind", "controller: !Lqr {perod: 0.01}\n",
     ["{file}", "'perod' is not a key of controller (!Lqr)", "period"]),
    ("unknown key two levels down", "controller: !Lqr {weights: {qq: 1}}\n",
     ["{file}", "'qq' is not a key of controller.weights", "max_tilt"]),
    ("seed not an integer", "random_seed: 1.5\n", ["{file}", "random_seed", "1.5", "not an integer"]),
    ("unknown controller tag", "controller: !Nope {}\n", ["{file}", "Nope", "controller"]),
    ("unknown estimator tag", "estimator: !Nope {}\n", ["{file}", "Nope", "estimator"]),
    ("yaml syntax", "duration: [1, 2\n", ["{file}"]),
    ("equilibrium", "initial: {equilibrium: sideways}\n", ["{file}", "initial.equilibrium", "sideways"]),
    ("tilt inside the floor", "initial: {tilt_deg: 90}\n", ["{file}", "initial.tilt_deg", "90", "floor"]),
    ("tilt nan", "initial: {tilt_deg: .nan}\n", ["{file}", "initial.tilt_deg", "nan"]),
    ("tilt not a number", "initial: {tilt_deg: ten}\n", ["{file}", "initial.tilt_deg", "'ten'"]),
    ("angular velocity length", "initial: {angular_velocity: [1, 2]}\n",
     ["{file}", "initial.angular_velocity", "[1.0, 2.0]"]),
    ("angular velocity nan", "initial: {angular_velocity: [.nan, 0, 0]}\n",
     ["{file}", "initial.angular_velocity[0]", "nan"]),
    ("angular velocity entry not a number", "initial: {angular_velocity: [1, a, 2]}\n",
     ["{file}", "initial.angular_velocity[1]", "'a'"]),
    ("wheel speeds for another robot", "initial: {wheel_speed: [1, 2, 3]}\n",
     ["{file}", "initial.wheel_speed", "3 speeds for 1 wheels"]),
    ("hold negative", "initial: {hold_until: -1}\n", ["{file}", "initial.hold_until", "-1"]),
    ("orientation on the hinge", "initial: {orientation: [1, 0, 0, 0]}\n", ["{file}", "initial.orientation"]),
    ("pivot", "plant: {pivot: wobble}\n", ["{file}", "pivot", "wobble"]),
    ("time step too long", "plant: {multibody: {time_step: 0.5}}\n",
     ["{file}", "plant.multibody.time_step", "0.5", "0.005"]),
    ("time step not dividing the tick", "plant: {multibody: {time_step: 0.003}}\n",
     ["{file}", "plant.multibody.time_step", "0.003"]),
    ("controller period", "controller: !Lqr {period: -0.005}\n", ["{file}", "controller.period", "-0.005"]),
    ("torque limit", "controller: !Lqr {torque_limit: -1}\n", ["{file}", "controller.torque_limit", "-1"]),
    ("fall limit", "controller: !Lqr {fall_limit_deg: 200}\n", ["{file}", "controller.fall_limit_deg", "200"]),
    ("corner LQR on the hinge", "controller: !Lqr {balance: corner}\n", ["{file}", "controller.balance", "corner"]),
    ("PID on the ball", "robot: cubli_usp\nplant: {pivot: ball}\ninitial: {equilibrium: corner}\n"
     "controller: !Pid {}\n", ["{file}", "plant.pivot", "ball"]),
    ("FL on the hinge", "robot: cubli_usp\ncontroller: !FeedbackLinearization {}\n",
     ["{file}", "plant.pivot", "hinge"]),
    ("robot id", "robot: nosuchrobot\n", ["{file}", "robot", "nosuchrobot"]),
    ("robot file missing", "robot: missing.yaml\n", ["missing.yaml", "named in {file}", "does not exist"]),
    ("robot package unknown", "robot: package://nowhere/x.yaml\n", ["{file}", "robot", "nowhere"]),
    ("disturbance start", "disturbances: [{start: -1, duration: 1, torque: [0, 0, 0]}]\n",
     ["{file}", "disturbances[0]", "start=-1"]),
    ("disturbance target", "disturbances: [{start: 1, duration: 1, torque: [0, 0, 0], applied_to: elbow}]\n",
     ["{file}", "disturbances[0].applied_to", "elbow"]),
    ("disturbance torque nan", "disturbances: [{start: 1, duration: 1, torque: [.nan, 0, 0]}]\n",
     ["{file}", "disturbances[0].torque[0]", "nan"]),
    ("rocking with a controller", "controller: !Lqr {}\nrocking: {}\n", ["{file}", "rocking"]),    # faults (docs/faults.md)
    ("fault unknown kind", "faults: [!GyroExplodes {start: 1}]\n", ["{file}", "GyroExplodes", "faults"]),
    ("fault not a list", "faults: !MotorDead {start: 1}\n", ["{file}", "faults"]),
    ("fault start not a number", "faults: [!MotorDead {start: soon}]\n", ["{file}", "faults", "'soon'"]),
    ("fault unknown key", "faults: [!MotorDead {strat: 1}]\n", ["{file}", "'strat'", "start"]),
    ("fault start negative", "faults: [!MotorDead {start: -1}]\n",
     ["{file}", "faults[0] (!MotorDead).start", "-1"]),
    ("fault start infinite", "faults: [!MotorDead {start: .inf}]\n",
     ["{file}", "faults[0] (!MotorDead).start", "inf"]),
    ("fault duration negative", "faults: [!MotorDead {start: 1, duration: -0.1}]\n",
     ["{file}", "faults[0] (!MotorDead).duration", "-0.1"]),
    ("fault duration zero", "faults: [!BrakeFails {duration: 0}]\n",
     ["{file}", "faults[0] (!BrakeFails).duration", "0"]),
    ("fault duration nan", "faults: [!MotorDead {duration: .nan}]\n",
     ["{file}", "faults[0] (!MotorDead).duration", "nan"]),
    ("fault motor beyond the wheels", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!MotorDead {motor: 1}]\n",
     ["{file}", "faults[0] (!MotorDead).motor", "1", "cube1d", "0..0"]),
    ("fault stuck motor beyond the wheels", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!MotorStuck {motor: 5}]\n",
     ["{file}", "faults[0] (!MotorStuck).motor", "5"]),
    ("fault motor index negative", "faults: [!MotorDead {motor: -1}]\n",
     ["{file}", "faults[0] (!MotorDead).motor", "-1"]),
    ("fault stuck direction", "faults: [!MotorStuck {direction: 2}]\n",
     ["{file}", "faults[0] (!MotorStuck).direction", "2", "1 or -1"]),
    ("fault dropout mode", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!ImuDropout {mode: zeros}]\n",
     ["{file}", "faults[0] (!ImuDropout).mode", "zeros", "nan, none"]),
    ("fault dropout sensor", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!ImuDropout {sensor: magnetometer}]\n",
     ["{file}", "faults[0] (!ImuDropout).sensor", "magnetometer", "gyro"]),
    ("fault imu beyond the robot's", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!StuckGyro {imu: 3}]\n",
     ["{file}", "faults[0] (!StuckGyro).imu", "3", "cube1d"]),
    ("fault imu without an estimator", "faults: [!ImuDropout {start: 1}]\n",
     ["{file}", "faults[0] (!ImuDropout)", "!TrueState"]),
    ("fault bias length", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!GyroBiasStep {bias: [0.1]}]\n",
     ["{file}", "faults[0] (!GyroBiasStep).bias", "[0.1]", "3 numbers"]),
    ("fault bias nan", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!GyroBiasStep {bias: [0, .nan, 0]}]\n",
     ["{file}", "faults[0] (!GyroBiasStep).bias[1]", "nan"]),
    ("fault saturation range zero", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!AccelSaturation {range: 0}]\n",
     ["{file}", "faults[0] (!AccelSaturation).range", "0"]),
    ("fault saturation range negative", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!AccelSaturation {range: -9.8}]\n",
     ["{file}", "faults[0] (!AccelSaturation).range", "-9.8"]),
    ("fault encoder wheel beyond the robot's", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!EncoderDropout {wheels: [0, 2]}]\n",
     ["{file}", "faults[0] (!EncoderDropout).wheels[1]", "2"]),
    ("fault brake with nothing braking", "estimator: !Ahrs {}\ncontroller: !Pid {}\nfaults: [!BrakeFails {}]\n",
     ["{file}", "faults[0] (!BrakeFails)", "jump"]),
    ("fault brake beyond the robot's", "estimator: !Ahrs {}\ncontroller: !Pid {}\njump: {}\ninitial: {equilibrium: lying}\n"
     "faults: [!BrakeFails {brake: 1}]\n", ["{file}", "faults[0] (!BrakeFails).brake", "1"]),
    ("fault second entry", "faults: [!MotorDead {}, !BrakeFails {duration: -2}]\n",
     ["{file}", "faults[1] (!BrakeFails).duration", "-2"]),
    ("controller fault_after negative", "controller: !Pid {fault_after: -0.1}\n",
     ["{file}", "controller.fault_after", "-0.1"]),
]


def _cli(argv, cwd=None):
    """(exit code, stderr) of the command line run in this process: an exception that
    escapes main (a traceback for the user) fails the test."""
    import contextlib
    import io

    err = io.StringIO()
    old = os.getcwd()
    try:
        if cwd:
            os.chdir(cwd)
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(argv)
            except SystemExit as e:  # argparse's usage errors
                code = e.code
    finally:
        os.chdir(old)
    return code, err.getvalue()


def _one_error_line(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("[")]
    assert "Traceback" not in text, text
    assert lines, "no message"
    return lines[-1]


@pytest.mark.parametrize("case,text,needles", SCENARIOS, ids=[c[0] for c in SCENARIOS])
def test_bad_scenario_file(tmp_path, case, text, needles):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    code, err = _cli(["simulate", str(path), "--quiet"])
    message = _one_error_line(err)
    assert code == 2, (code, err)
    assert message.startswith("cubli-drake simulate: error: "), message
    for needle in needles:
        assert needle.format(file=path) in message, (needle, message)


def test_bad_scenario_paths(tmp_path):
    folder = tmp_path / "adir"
    folder.mkdir()
    for target, needle in ((folder, "is a folder"), (tmp_path / "no.yaml", "does not exist"),
                           ("nosuchscenario", "not a shipped scenario")):
        code, err = _cli(["simulate", str(target)])
        assert code == 2 and needle in _one_error_line(err) and str(target) in err, err


def _spec_case(tmp_path, edit):
    spec = (models_dir() / "cube1d.yaml").read_text()
    assert "urdf: cube1d.urdf" in spec and "cube_side: 0.15556349186104" in spec
    spec = spec.replace("urdf: cube1d.urdf", f"urdf: {models_dir() / 'cube1d.urdf'}")
    (tmp_path / "myrobot.yaml").write_text(edit(spec))
    (tmp_path / "s.yaml").write_text("robot: myrobot.yaml\nduration: 0.1\n")
    code, err = _cli(["simulate", str(tmp_path / "s.yaml"), "--quiet"])
    assert code == 2, (code, err)
    return _one_error_line(err)


ROBOT_SPECS = [
    ("empty", lambda s: "", ["myrobot.yaml", "is empty"]),
    ("duplicate key", lambda s: s + "cube_side: 0.2\n", ["myrobot.yaml", "'cube_side'", "twice"]),
    ("number", lambda s: s.replace("cube_side: 0.15556349186104", "cube_side: wide"),
     ["myrobot.yaml", "cube_side", "'wide'", "not a number"]),
    ("unknown key", lambda s: s + "colour: red\n", ["myrobot.yaml", "colour"]),
    ("urdf missing", lambda s: s.replace(f"urdf: {models_dir() / 'cube1d.urdf'}", "urdf: nothere.urdf"),
     ["myrobot.yaml", "nothere.urdf", "does not exist"]),
    ("urdf package", lambda s: s.replace(f"urdf: {models_dir() / 'cube1d.urdf'}", "urdf: package://nowhere/a.urdf"),
     ["urdf", "nowhere"]),
    ("negative size", lambda s: s.replace("cube_side: 0.15556349186104", "cube_side: -0.1"),
     ["cube_side", "-0.1"]),
]


@pytest.mark.parametrize("case,edit,needles", ROBOT_SPECS, ids=[c[0] for c in ROBOT_SPECS])
def test_bad_robot_spec(tmp_path, case, edit, needles):
    message = _spec_case(tmp_path, edit)
    for needle in needles:
        assert needle in message, (needle, message)


FLAGS = [
    ("port too large", ["simulate", EDGE, "--meshcat", "--port", "99999"], ["--port 99999", "1-65535"]),
    ("port zero", ["simulate", EDGE, "--meshcat", "--port", "0"], ["--port 0"]),
    ("port not a number", ["simulate", EDGE, "--port", "http"], ["--port 'http'"]),
    ("sysid processes zero", ["sysid", str(diagrams_dir() / "cubli_eth_edge_sysid.yaml"), "--processes", "0"],
     ["--processes 0", "at least 1"]),
    ("sweep processes negative", ["sweep", "jump-threshold", "--processes", "-1"], ["--processes -1"]),
    ("processes not a number", ["sweep", "jump-threshold", "--processes", "many"], ["--processes 'many'"]),
    ("duration zero", ["simulate", EDGE, "--duration", "0"], ["duration", "0.0"]),
    ("duration negative", ["simulate", EDGE, "--duration", "-5"], ["duration", "-5"]),
    ("duration not a number", ["simulate", EDGE, "--duration", "long"], ["--duration", "'long'"]),
    ("set without =", ["simulate", EDGE, "--set", "duration"], ["--set 'duration'", "key.path=value"]),
    ("set unknown key", ["simulate", EDGE, "--set", "nope.x=1"], ["'nope' is not a field"]),
    ("set bad value", ["simulate", EDGE, "--set", "duration=abc"], ["duration=abc", "abc"]),
    ("set nan", ["simulate", EDGE, "--set", "initial.tilt_deg=.nan"], ["initial.tilt_deg", "nan"]),
    ("host", ["simulate", EDGE, "--meshcat", "--host", "no.such.host.invalid"],
     ["--host 'no.such.host.invalid'", "cannot be resolved"]),
    ("form", ["simulate", EDGE, "--form", "fast"], ["--form", "'fast'"]),
    ("analyze robot", ["analyze", "--robot", "nosuch", "--pivot", "hinge", "--equilibrium", "upright"],
     ["nosuch"]),
    ("analyze equilibrium for the pivot", ["analyze", "--robot", "cubli_usp", "--pivot", "ball",
                                           "--equilibrium", "upright"], ["'upright' is not one of corner, hanging"]),
    ("unknown command", ["fly"], ["'fly'"]),
]


@pytest.mark.parametrize("case,argv,needles", FLAGS, ids=[c[0] for c in FLAGS])
def test_bad_flag(case, argv, needles):
    code, err = _cli(argv)
    message = _one_error_line(err)
    assert code == 2, (code, err)
    for needle in needles:
        assert needle in message, (needle, message)


def test_bad_out_folders(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    code, err = _cli(["simulate", EDGE, "--duration", "0.1", "--quiet", "--out", str(afile)])
    assert code == 2 and f"--out {str(afile)!r}: exists and is not a folder" in _one_error_line(err)
    assert afile.read_text() == "x"
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):  # root writes anywhere: use a path under a file instead
            target = afile / "sub"
        else:
            target = locked / "out"
        code, err = _cli(["simulate", EDGE, "--duration", "0.1", "--quiet", "--out", str(target)])
        assert code == 2 and f"--out {str(target)!r}: cannot write" in _one_error_line(err), err
    finally:
        locked.chmod(0o700)


def test_bad_api_calls(tmp_path):
    with pytest.raises(ScenarioError, match=r"duration: -1.0 must be a positive"):
        run(Scenario(duration=-1.0))
    with pytest.raises(RobotSpecError, match=r"unknown robot id 'nosuch'"):
        load_robot("nosuch")
    with pytest.raises(ScenarioError, match=r"is a folder"):
        load_scenario(tmp_path)
    s = load_scenario(EDGE)
    with pytest.raises(ScenarioError, match=r"initial.tilt_deg: nan must be a finite number"):
        apply_overrides(s, ["initial.tilt_deg=.nan"])
    s = load_scenario(EDGE)
    s.initial.wheel_speed = [1.0, 2.0]
    with pytest.raises(ScenarioError, match=r"initial.wheel_speed: \[1.0, 2.0\] has 2 speeds for 1 wheels"):
        build(s)
    s = load_scenario(EDGE)
    s.random_seed = -1
    with pytest.raises(ScenarioError, match=r"random_seed: -1"):
        build(s)
    with pytest.raises(TypeError, match=r"a RobotSpec is already loaded"):
        load_robot(load_robot("cube1d"))


def test_json_is_always_valid():
    text = dumps({"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -float("inf")}})
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": {"d": None}}
    import numpy as np

    assert json.loads(dumps({"x": np.float64("nan"), "y": np.float64(2.5)})) == {"x": None, "y": 2.5}


def test_a_rerun_replaces_the_scenarios_old_files_and_keeps_the_others(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "cube1d_edge_lqr.html").write_text("an old recording")  # this scenario's, stale
    (out / "other_summary.json").write_text("{}")  # another scenario's
    code, err = _cli(["simulate", EDGE, "--duration", "0.2", "--quiet", "--out", str(out)])
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == [
        "cube1d_edge_lqr.png", "cube1d_edge_lqr_diagram.dot", "cube1d_edge_lqr_diagram.svg",
        "cube1d_edge_lqr_logs.npz", "cube1d_edge_lqr_summary.json", "other_summary.json"]
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
    assert json.loads((out / "cube1d_edge_lqr_summary.json").read_text())["duration_s"] == 0.2


@pytest.mark.parametrize("sig,code,word", [(signal.SIGINT, 130, "interrupted"),
                                           (signal.SIGTERM, 143, "terminated")])
def test_a_signal_mid_run_writes_nothing(tmp_path, sig, code, word):
    """Ctrl-C or SIGTERM during the run: one line with the simulated time reached, the
    exit code of the signal, no output folder and no temporary one left."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    proc = subprocess.Popen([sys.executable, "-m", "cubli_drake", "simulate", "cube1d_jump_balance",
                             "--out", "out"], cwd=tmp_path, env=env, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline:  # wait until the simulation runs
        time.sleep(0.5)
        if list(tmp_path.glob(".out.*.partial")):
            break
    time.sleep(2.0)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    last = _one_error_line(err)
    assert last.startswith(f"cubli-drake simulate: {word} at t = ") and last.endswith("nothing written"), last
    assert sorted(p.name for p in tmp_path.iterdir()) == [], list(tmp_path.iterdir())
