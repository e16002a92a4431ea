"""The scenario layer: the typed loader, the overrides, the one builder, the one run."""

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from cubli_drake.control import config as kinds
from cubli_drake.model.robot import RobotSpecError, models_dir
from cubli_drake.scenario.builder import build
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import ScenarioError, apply_overrides, diagrams_dir, load_scenario


def test_every_shipped_scenario_loads_with_its_tagged_kinds():
    files = sorted(diagrams_dir().glob("*.yaml"))
    assert len(files) == 13
    for f in files:
        s = load_scenario(f)
        assert s.name == f.stem and s.source == str(f)
        assert s.controller.kind in kinds.CONTROLLER_KINDS
        assert s.estimator.kind in kinds.ESTIMATOR_KINDS
    s = load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml")
    assert isinstance(s.controller, kinds.Pid) and isinstance(s.estimator, kinds.Ahrs)
    assert s.jump is not None and s.jump.target_speed_rpm == 3000.0
    # Drake's own MultibodyPlantConfig, with cubli-drake's defaults where unset.
    assert s.plant.multibody.time_step == 0.001 and s.plant.multibody.contact_model == "point"


def test_scenario_errors_name_file_key_and_choices(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("robot: cube1d\nestimatr: !Ahrs {}\n")
    with pytest.raises(ScenarioError, match=r"s.yaml: .*estimatr"):
        load_scenario(p)
    p.write_text("robot: cube1d\ncontroller: !Magic {}\n")
    with pytest.raises(ScenarioError, match=r"s.yaml: .*'Magic' did not match .*Pid"):
        load_scenario(p)
    p.write_text("robot: cube1d\nplant: {pivot: ball}\ninitial: {equilibrium: upright}\n")
    with pytest.raises(ScenarioError, match=r"initial.equilibrium: 'upright' is not one of corner, hanging"):
        load_scenario(p)
    p.write_text("robot: cube1d\nduration: -1\n")
    with pytest.raises(ScenarioError, match=r"duration: -1.0 must be a positive"):
        load_scenario(p)
    p.write_text("robot: cube1d\ncontroller: !Lqr {balance: side}\n")
    with pytest.raises(ScenarioError, match=r"controller.balance: 'side' is not one of edge, corner"):
        load_scenario(p)
    p.write_text("robot: cubli_usp\nplant: {pivot: hinge}\ncontroller: !FeedbackLinearization {}\n")
    with pytest.raises(ScenarioError, match=r"FeedbackLinearization balances on a corner"):
        load_scenario(p)
    p.write_text("robot: cube1d\nplant: {multibody: {time_step: -1.0}}\n")
    with pytest.raises(ScenarioError, match=r"plant.multibody.time_step: -1.0"):
        load_scenario(p)


def test_overrides_go_through_the_loader_and_the_validation():
    s = load_scenario(diagrams_dir() / "cube1d_balance_pid.yaml",
                      ["controller.gains.angle.kp=7.5", "initial.tilt_deg=2", "duration=3"])
    assert isinstance(s.controller, kinds.Pid)
    assert s.controller.gains.angle.kp == 7.5
    assert s.controller.gains.angle.kd == 0.658  # the rest of the kind is kept
    assert s.controller.period == 0.005 and s.initial.tilt_deg == 2.0 and s.duration == 3.0
    apply_overrides(s, ["controller=!Lqr {balance: edge}"])
    assert isinstance(s.controller, kinds.Lqr)
    apply_overrides(s, ["jump.target_speed_rpm=2000"])  # an absent section, from its defaults
    assert s.jump.target_speed_rpm == 2000.0 and s.jump.spin_up_time == 5.0
    with pytest.raises(ScenarioError, match=r"--set 'duration=-2'.*duration: -2.0 must be a positive"):
        apply_overrides(s, ["duration=-2"])
    with pytest.raises(ScenarioError, match=r"'nope' is not a field of Scenario"):
        apply_overrides(s, ["nope.x=1"])
    with pytest.raises(ScenarioError, match=r"'kq' is not a field of PidGains|unknown"):
        load_scenario(diagrams_dir() / "cube1d_balance_pid.yaml", ["controller.gains.angle.kq=1"])
    with pytest.raises(ScenarioError, match=r"expected key.path=value"):
        apply_overrides(s, ["duration"])


def test_a_robot_path_is_taken_relative_to_the_scenario_file(tmp_path, monkeypatch):
    """A user's robot beside their scenario, run from another folder."""
    robot = tmp_path / "myrobot"
    robot.mkdir()
    for f in ("cube1d.urdf", "cube1d.yaml", "package.xml"):
        shutil.copy(models_dir() / f, robot / f)
    (robot / "edge.yaml").write_text("robot: cube1d.yaml\ncontroller: !Lqr {}\n"
                                     "initial: {tilt_deg: 3.0}\nduration: 0.2\n")
    monkeypatch.chdir(tmp_path)
    out = run(load_scenario("myrobot/edge.yaml")).summary()
    assert out["robot"] == "cube1d.yaml" and not out["fallen"]
    (robot / "bad.yaml").write_text("robot: nothere.yaml\n")
    with pytest.raises(RobotSpecError, match=r"nothere.yaml.*named in myrobot/bad.yaml.*does not exist"):
        build(load_scenario("myrobot/bad.yaml"))


def test_package_uris_and_absolute_paths_reach_the_same_robot(tmp_path):
    """A scenario's robot and a spec's urdf as package://cubli_drake/... URIs or absolute
    paths: the same robot, so the same run bit for bit as by id; an unknown package is an
    error naming the field, the URI and the file."""
    text = "controller: !Lqr {}\ninitial: {tilt_deg: 3.0}\nduration: 0.3\n"
    by_id = tmp_path / "by_id.yaml"
    by_id.write_text("robot: cube1d\n" + text)
    (tmp_path / "by_uri.yaml").write_text("robot: package://cubli_drake/cube1d.yaml\n" + text)
    spec = (models_dir() / "cube1d.yaml").read_text()
    assert "urdf: cube1d.urdf" in spec
    (tmp_path / "mycube.yaml").write_text(
        spec.replace("urdf: cube1d.urdf", "urdf: package://cubli_drake/cube1d.urdf"))
    (tmp_path / "abs.yaml").write_text(f"robot: {tmp_path / 'mycube.yaml'}\n" + text)
    ref = run(load_scenario(by_id)).summary()["final_tilt_deg"]
    for name in ("by_uri.yaml", "abs.yaml"):
        assert run(load_scenario(tmp_path / name)).summary()["final_tilt_deg"] == ref, name
    (tmp_path / "bad.yaml").write_text("robot: package://nowhere/cube1d.yaml\n" + text)
    with pytest.raises(RobotSpecError, match=r"robot: 'package://nowhere/cube1d.yaml' \(named in "
                                             r".*bad.yaml\): unknown package 'nowhere'"):
        build(load_scenario(tmp_path / "bad.yaml"))


def test_settling_time_counts_from_the_release():
    """A tilt held at 10 deg until the release at 1 s, then decaying as 10 deg
    exp(-(t - 1)/tau): within the 0.5 deg tolerance from t - 1 = tau ln 20 on, so the
    settling time is the first 5 ms sample at or after that, counted from the release,
    and time_to_balance_s is the same instant from t = 0."""
    import math

    import numpy as np

    from cubli_drake.scenario.schema import Scenario
    from cubli_drake.scenario.scoring import SimulationResult

    s = Scenario(duration=3.0)
    s.initial.hold_until = 1.0
    tau = 0.2
    t = np.arange(0, 3.0 + 1e-9, 0.005)
    tilt = np.radians(np.where(t < 1.0, 10.0, 10.0 * np.exp(-(t - 1.0) / tau)))
    r = SimulationResult(s, t, tilt, np.zeros((1, len(t))), np.zeros((1, len(t))),
                         np.zeros((2, len(t))), None, False, 1.0)
    out = r.summary()
    expected = t[np.argmax(t - 1.0 >= tau * math.log(20.0) - 1e-12)] - 1.0
    assert out["released_at_s"] == 1.0 and out["settling_tolerance_deg"] == 0.5
    assert out["settling_time_s"] == pytest.approx(expected, abs=1e-12)
    assert out["time_to_balance_s"] == pytest.approx(1.0 + expected, abs=1e-12)
    assert abs(expected - tau * math.log(20.0)) < 0.005
    # already within the tolerance when released: settled at once
    r.tilt = np.radians(np.where(t < 1.0, 0.1, 0.0))
    assert r.summary()["settling_time_s"] == 0.0


def test_the_builder_puts_the_initial_state_in_the_default_context():
    """The plant's default pose is the scenario's initial pose (no step to forget), the
    simulator starts from the whole initial state, and Initialize takes the sensors'
    first samples."""
    s = load_scenario(diagrams_dir() / "cubli_eth_corner_lqr.yaml")
    s.initial.angular_velocity = [0.1, -0.2, 0.05]
    sd = build(s)
    plant = sd.cube.plant
    nq = plant.num_positions()
    default = plant.GetPositions(plant.GetMyContextFromRoot(sd.diagram.CreateDefaultContext()))
    np.testing.assert_array_equal(default, sd.initial_state[:nq])
    sim = sd.simulator()
    x = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(sim.get_context()))
    np.testing.assert_array_equal(x, sd.initial_state)
    assert np.any(sd.initial_state[nq:] != 0)
    # The first IMU sample exists at t = 0: about 9.8 m/s^2 of specific force.
    accel = sd.station.GetOutputPort("imus.accel").Eval(
        sd.station.diagram.GetMyContextFromRoot(sim.get_context()))
    assert np.linalg.norm(accel[:3]) == pytest.approx(9.81, abs=0.2)


def test_a_run_is_reproducible_from_its_seed():
    s = load_scenario(diagrams_dir() / "cube1d_balance_pid.yaml", ["duration=1.5"])
    a, b = run(s), run(s)
    assert np.array_equal(a.states, b.states)
    apply_overrides(s, ["random_seed=7"])
    c = run(s)
    assert not np.array_equal(a.logs["estimated_quaternion"], c.logs["estimated_quaternion"])


@pytest.mark.parametrize("name, overrides", [
    ("cubli_usp_corner_fl", ["duration=3"]),  # paper 003 Exp. 1: ball pivot, 10 deg
    ("cube1d_edge_lqr", ["duration=1.5", "initial.hold_until=0.5", "controller.start=0.5"]),
])
def test_the_hand_holds_the_pose_exactly_then_lets_go(name, overrides):
    """The hand hold (C++ in the station) cancels the plant's gravity at the held pose:
    while held the tilt is the initial tilt to 1e-9 rad and the pivot is at rest (no sag
    under gravity); the pivot first moves in the plant step after ``hold_until``, and
    the controller then settles the cube."""
    s = load_scenario(diagrams_dir() / f"{name}.yaml", overrides + ["log_period=0.001"])
    r = run(s)
    release = s.initial.hold_until
    held = r.times <= release + 1e-12
    assert np.max(np.abs(r.tilt[held] - math.radians(s.initial.tilt_deg))) < 1e-9
    sd = build(s)
    nq, j = sd.cube.plant.num_positions(), sd.cube.pivot_joint
    v = r.states[nq + j.velocity_start(): nq + j.velocity_start() + j.num_velocities()]
    assert np.max(np.abs(v[:, held])) < 1e-12  # exactly 0 on drake 1.51, ~1e-17 rad/s on 1.58
    k = int(np.argmax(~held))  # the first sample after the release
    assert r.times[k] == pytest.approx(release + 0.001, abs=1e-12) and np.max(np.abs(v[:, k])) > 1e-6
    assert r.summary()["released_at_s"] == release
    assert r.summary()["final_tilt_deg"] < 0.5


def test_the_ideal_brake_locks_the_wheel_within_a_plant_step_and_keeps_the_momentum():
    """brake_test with the ideal pad (paper 000 eq. 22): the wheel's speed relative to the
    body drops to ~0 at the first step after the engage tick, and the angular momentum
    about the axle is the same before and after."""
    from cubli_drake.model.physics import angular_momentum_about_origin

    s = load_scenario(diagrams_dir() / "cube1d_edge_lqr.yaml",
                      ["controller=!NoController {}", "brake.kind=ideal", "brake.servo_delay=0.0",
                       "brake.hold_time=0.0", "brake_test.start=0.02", "initial.wheel_speed=[200.0]",
                       "initial.tilt_deg=0.0", "duration=0.06", "log_period=0.001"])
    r = run(s)
    w = r.wheel_speed[0]
    k_on = int(np.argmax(r.logs["brake_engaged"][0] > 0.5))
    assert abs(w[k_on - 1]) > 150.0 and abs(w[k_on + 2]) < 1e-6 * 200.0
    sd = build(s)
    plant = sd.cube.plant
    ctx = plant.CreateDefaultContext()
    H = []
    for k in (k_on - 1, k_on + 2):
        plant.SetPositionsAndVelocities(ctx, r.states[:, k])
        H.append(angular_momentum_about_origin(sd.cube, ctx)[0])
    # Gravity acts over the 3 ms between the samples; the lock itself is internal.
    assert H[1] == pytest.approx(H[0], rel=2e-2)
