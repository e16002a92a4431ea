"""``cubli-drake play`` headless: the buttons and sliders driven through Drake's Meshcat
API (a button click as the browser sends it, a slider by ``SetSliderValue``), the loop
run in-process without real time, and the response checked against physics and the
laws' closed forms."""

import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from cubli_drake.control import config as kinds
from cubli_drake.control.lqr import design_lqr
from cubli_drake.laws.supervisor import LYING, SPIN_UP
from cubli_drake.model import physics
from cubli_drake.model.plant import edge_axle_frame
from cubli_drake.model.reduced import CubeModel
from cubli_drake.model.rotations import hinge_angle_and_rate
from cubli_drake.scenario.play import (
    JUMP,
    PUSH,
    PUSH_DIRECTION,
    PUSH_DURATION,
    PUSH_IMPULSE,
    RESET,
    STOP,
    TILT,
    PlaySession,
    mode_readout,
    wheel_readout,
)
from cubli_drake.scenario.schema import ScenarioError, diagrams_dir, load_scenario
from cubli_drake.viz.meshcat import start_meshcat

SHIPPED = sorted(p.stem for p in diagrams_dir().glob("*.yaml"))


@pytest.fixture(scope="module")
def meshcat():
    return start_meshcat()


def session(meshcat, name, **overrides) -> PlaySession:
    meshcat.DeleteAddedControls()
    meshcat.Delete()
    s = load_scenario(diagrams_dir() / f"{name}.yaml")
    for key, value in overrides.items():
        setattr(s, key, value)
    return PlaySession(s, meshcat)


def click(meshcat, name: str) -> None:
    """A click on the button ``name``, as the browser sends it: the msgpack map
    {"type": "button", "name": name} on the websocket."""
    n = name.encode()
    assert len(n) < 32
    before = meshcat.GetButtonClicks(name)
    meshcat._InjectWebsocketMessage(b"\x82\xa4type\xa6button\xa4name" + bytes([0xA0 | len(n)]) + n)
    assert meshcat.GetButtonClicks(name) == before + 1


def momentum(p: PlaySession):
    """(angular momentum about the pivot, gravity's torque about it) [world]."""
    cube, pc = p.sd.cube, p._plant_context
    plant = cube.plant
    r = plant.CalcCenterOfMassPositionInWorld(pc, [cube.model])
    m = plant.CalcTotalMass(pc, [cube.model])
    return (physics.angular_momentum_about_origin(cube, pc),
            np.cross(r, m * plant.gravity_field().gravity_vector()))


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_scenario_plays_and_a_push_is_its_impulse(meshcat, name):
    """Every shipped scenario plays (a jump's button starts it).  Balancing on the hinge
    or ball, a push changes the angular momentum about the pivot by its impulse (the
    axle's component on the hinge), plus gravity's torque impulse (trapezoid per plant
    step), to 0.5 %: the push goes into the plant through the station's input, in full,
    for PUSH_DURATION, then stops."""
    p = session(meshcat, name)
    p.run(1.2, realtime=False)  # past every hand hold (1 s)
    r = p.readout()
    assert np.isfinite(r["tilt_deg"]) and len(r["wheel_speed_rpm"]) == len(p.sd.cube.wheel_joints)
    assert meshcat.GetSliderValue(TILT) == pytest.approx(r["tilt_deg"], abs=0.01)
    pivot = p.sd.cube.config.pivot
    if p.sd.supervisor is not None:  # past its start, lying until the button
        assert p.lying
        click(meshcat, JUMP)
        p.run(0.1, realtime=False)
        assert p.readout()["mode_index"] == SPIN_UP
        return  # lying, the ground's contact or the hinge's limit pushes back: no push check
    assert pivot != "free"
    meshcat.SetSliderValue(PUSH_DIRECTION, 30.0)
    T = p.push_torque()
    J = T * PUSH_DURATION
    assert np.linalg.norm(J) == pytest.approx(meshcat.GetSliderValue(PUSH_IMPULSE) * 1e-3)
    assert J @ [math.cos(math.radians(30)), math.sin(math.radians(30)), 0] == pytest.approx(0, abs=1e-12)
    click(meshcat, PUSH)
    p.poll()
    h = p.sd.cube.plant.time_step() or 0.001  # a continuous plant: 1 ms trapezoids
    # the window's plant steps, and two more: the window's edges fall between the
    # steps' times within a rounding of the clock
    n = int(round(PUSH_DURATION / h)) + 2
    h0, g = momentum(p)
    gravity = np.zeros(3)
    for _ in range(n):
        p.step(h)
        g1 = momentum(p)[1]
        gravity += 0.5 * (g + g1) * h
        g = g1
    residual = (momentum(p)[0] - h0) - J - gravity
    rows = [0] if pivot == "hinge" else [0, 1, 2]
    assert np.all(np.abs(residual[rows]) < 0.005 * np.linalg.norm(J[rows])), (name, residual, J)
    np.testing.assert_array_equal(p.diagram.GetInputPort("disturbance_torque").Eval(p.context),
                                  np.zeros(3))  # and off after its window


def test_a_push_tilts_the_cube_and_it_recovers_and_reset_restores_it(meshcat):
    p = session(meshcat, "cube1d_balance_pid")
    p.run(2.0, realtime=False)
    calm = p.readout()
    assert calm["tilt_deg"] < 0.5 and calm["mode"] == "balancing"
    x_calm = p.sd.cube.plant.GetPositionsAndVelocities(p._plant_context).copy()
    click(meshcat, PUSH)
    peak = 0.0
    for _ in range(15):  # half a second
        p.run(1 / 30, realtime=False)
        peak = max(peak, p.readout()["tilt_deg"])
    # the default push: a kick of 1 rad/s, whose peak under the PID's double pole at
    # -15.6 1/s (laws/pid.py) is 1 / (15.6 e) rad = 1.35 deg (from about 0.1 deg)
    assert 0.7 < peak < 2.7, peak
    p.run(4.0, realtime=False)
    after = p.readout()
    tolerance = p.scenario.balance_tolerance_deg
    assert after["tilt_deg"] < tolerance and after["mode"] == "balancing", after
    # Reset: time 0, the scenario's initial state, and the same first 2 s again, bit for bit
    assert meshcat.HasPath("/cubli/trail")
    click(meshcat, RESET)
    p.poll()
    assert p.context.get_time() == 0.0
    assert not meshcat.HasPath("/cubli/trail")  # the old trail is gone
    np.testing.assert_array_equal(p.sd.cube.plant.GetPositionsAndVelocities(p._plant_context),
                                  p.sd.initial_state)
    p.run(2.0, realtime=False)
    np.testing.assert_array_equal(p.sd.cube.plant.GetPositionsAndVelocities(p._plant_context), x_calm)


def test_a_gain_slider_changes_the_pid_output_by_its_closed_form(meshcat):
    """From one state, the tick's torque with angle kp = a and = b differs by
    (b - a) e_theta (paper 000 eq. 19: u = K_P e + ...), e_theta the tilt about the axle
    of the estimate the controller reads; the gains input carries the sliders' values."""
    from pydrake.systems.analysis import InitializeParams, Simulator

    p = session(meshcat, "cube1d_balance_pid")
    p.simulator.AdvanceTo(2.0 - 0.0005)
    p.poll()
    saved = p.context.Clone()
    law = p.sd.controller
    label = "PID angle kp"
    kp0 = law.gains.angle.kp
    assert meshcat.GetSliderValue(label) == pytest.approx(kp0)
    q = p._eval(p.sd.ports["ahrs.quaternion"])
    w = p._eval(p.sd.ports["ahrs.angular_velocity"])
    e_theta, _ = hinge_angle_and_rate(q / np.linalg.norm(q), w, edge_axle_frame(p.sd.spec).rotation().matrix())
    torque = p.sd.ports[f"{law.name}.torque"]
    results = []
    for kp in (1.2 * kp0, 1.5 * kp0):
        p.context.SetTimeStateAndParametersFrom(saved)
        meshcat.SetSliderValue(label, kp)
        p.poll()
        kp_set = meshcat.GetSliderValue(label)
        g = p.diagram.GetInputPort("controller_gains").Eval(p.context)
        expected = law.gain_vector().copy()
        expected[0] = kp_set
        np.testing.assert_array_equal(g, expected)
        # the same state, over the tick at 2.0 s
        sim = Simulator(p.diagram, p.context.Clone())
        sim.Initialize(InitializeParams(suppress_initialization_events=True))
        sim.AdvanceTo(2.0 + 0.0005)
        results.append((kp_set, torque.Eval(torque.get_system().GetMyContextFromRoot(sim.get_context()))[law.wheel]))
    (ka, ua), (kb, ub) = results
    assert abs(e_theta) > 1e-5 and kb > ka  # a state where kp matters
    assert ub - ua == pytest.approx((kb - ka) * e_theta, rel=1e-9, abs=1e-15)


def test_the_lqr_and_fl_sliders_feed_their_designs(meshcat):
    """LQR: the max-tilt weight slider gives the law the K of the Bryson design with that
    weight (Drake's discrete LQR, ``design_lqr``); FL: the omega_n slider gives paper 003
    eq. (134)'s gains, written out here from the plant's gamma and delta."""
    p = session(meshcat, "cube1d_edge_lqr")
    c = p.scenario.controller
    meshcat.SetSliderValue("LQR max tilt [deg]", 6.0)
    p.poll()
    weights = kinds.LqrWeights(**{**c.weights.__dict__, "max_tilt": math.radians(6.0)})
    K = design_lqr(p.sd.spec, "hinge", "upright", period=c.period, weights=weights,
                   integrator=c.integrator).K
    g = p.diagram.GetInputPort("controller_gains").Eval(p.context)
    np.testing.assert_allclose(g, K.ravel(), rtol=1e-12)
    assert not np.allclose(g, p.sd.controller.gain_vector())  # it changed
    p.run(1.0, realtime=False)
    assert p.readout()["mode"] == "balancing"

    p = session(meshcat, "cubli_usp_corner_fl")
    c = p.scenario.controller
    model = CubeModel.from_robot(p.sd.spec)
    assert meshcat.GetSliderValue("FL omega_n [rad/s]") == pytest.approx(model.corner_pole, abs=0.05)
    meshcat.SetSliderValue("FL omega_n [rad/s]", 10.0)
    p.poll()
    z, wn, a, gam, dl = c.zeta, 10.0, c.alpha, model.gamma, model.delta
    kpw = a ** 2 * z ** 2 * wn ** 4 / dl
    kdw = 2 * a * z * wn ** 3 * (1 + a * z ** 2) / dl
    kp = wn ** 2 * (1 + a * z ** 2 * (4 + a)) + gam * kpw
    kd = 2 * z * wn * (1 + a) + gam * kdw
    np.testing.assert_allclose(p.diagram.GetInputPort("controller_gains").Eval(p.context),
                               [kp, kd, kpw, kdw], rtol=1e-12)
    p.run(2.5, realtime=False)  # released at 1 s from 10 deg, caught with the new gains
    assert p.readout()["tilt_deg"] < 3.0


def test_the_jump_button_starts_the_supervisor_by_its_own_rule(meshcat):
    """Lying, the supervisor waits for the button; pressed before its start time (1 s) it
    still waits for the start; then SPIN_UP and the wheel spins up.  Reset: lying again,
    and waiting for the button again."""
    p = session(meshcat, "cube1d_jump_balance")
    assert p.lying
    p.run(0.5, realtime=False)
    click(meshcat, JUMP)
    p.run(0.4, realtime=False)  # t = 0.9 s < start
    assert p.lying
    p.run(0.2, realtime=False)
    assert p.readout()["mode_index"] == SPIN_UP
    assert mode_readout("spin_up") in meshcat.GetButtonNames()
    assert mode_readout("lying") not in meshcat.GetButtonNames()
    p.run(1.0, realtime=False)
    assert abs(p.readout()["wheel_speed_rpm"][0]) > 100.0
    assert meshcat.GetSliderValue(wheel_readout(0)) == pytest.approx(p.readout()["wheel_speed_rpm"][0], abs=1)
    click(meshcat, RESET)
    p.run(1.5, realtime=False)
    assert p.readout()["mode_index"] == LYING and abs(p.readout()["wheel_speed_rpm"][0]) < 1.0


def test_stop_ends_the_loop_and_real_time_is_real(meshcat):
    """Stop ends ``run()`` (no duration: only Stop ends it; an alarm fails the test if
    it does not); in real time one second played takes at least one second."""
    p = session(meshcat, "cube1d_edge_lqr")
    start = time.monotonic()
    p.run(0.5, realtime=True)
    assert time.monotonic() - start >= 0.5 * 0.95 and p.played == pytest.approx(0.5)
    click(meshcat, STOP)
    previous = signal.signal(signal.SIGALRM, lambda *_: pytest.fail("Stop did not end the loop"))
    signal.alarm(60)
    try:
        p.run(realtime=True)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert p.stopped and p.played == pytest.approx(0.5)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "cubli_drake", "play", *args],
                          capture_output=True, text=True, timeout=300)


def test_the_play_command_runs_in_real_time_stops_on_ctrl_c_and_refuses_bad_input():
    start = time.monotonic()
    proc = _cli("cube1d_edge_lqr", "--duration", "0.5", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["played_s"] == pytest.approx(0.5) and out["mode"] == "balancing"
    assert out["tilt_deg"] < 1.0 and out["pushes"] == 0 and "K[0].pivot_hinge_q" in out["gains"]
    assert time.monotonic() - start >= 0.5
    assert "http://localhost:" in proc.stderr  # the page to open, on localhost
    bad = _cli("cube1d_edge_lqr", "--duration", "-1")
    assert bad.returncode == 2 and "--duration '-1': must be a positive number of seconds" in bad.stderr
    # Ctrl-C: the loop stops, the final readout is printed, exit code 0
    proc = subprocess.Popen([sys.executable, "-m", "cubli_drake", "play", "cube1d_balance_pid", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        while "[play]" not in (line := proc.stderr.readline()) and line:
            pass
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    out = json.loads(out)
    assert out["played_s"] == pytest.approx(out["t_s"]) and 0.5 < out["played_s"] < 30
    assert out["mode"] == "balancing"


def test_play_refuses_a_scenario_without_a_controller(meshcat):
    s = load_scenario(diagrams_dir() / "cube1d_edge_lqr.yaml")
    s.controller = kinds.NoController()
    with pytest.raises(ScenarioError, match=r"cube1d_edge_lqr.yaml: controller: !NoController: "
                                            r"nothing to play with"):
        PlaySession(s, meshcat)


@pytest.mark.parametrize("name", ["cube1d_balance_pid", "cubli_eth_corner_lqr", "cubli_usp_corner_fl"])
def test_a_tunable_law_with_other_gains_ticks_as_the_law_built_with_them(name):
    """One path: the tunable law fed the gain vector of another config ticks exactly as
    the law the factory builds from that config (PID, corner LQR with a redesigned K,
    feedback linearization with another omega_n), over ticks from random inputs."""
    import copy

    from cubli_drake.scenario.builder import build, scenario_controller

    s = load_scenario(diagrams_dir() / f"{name}.yaml")
    cube = build(s).cube
    other = copy.deepcopy(s)
    c = other.controller
    if isinstance(c, kinds.Pid):
        c.gains.angle.kp *= 1.3
        c.gains.wheel.ki *= 0.5
    elif isinstance(c, kinds.Lqr):
        c.weights.max_tilt *= 2.0
    else:
        c.omega_n = 11.0
    tunable = scenario_controller(s, cube, tunable=True)
    reference = scenario_controller(other, cube)
    gains = reference.gain_vector()
    assert not np.allclose(gains, scenario_controller(s, cube).gain_vector())
    rng = np.random.default_rng(0)
    x_t = tunable.initial_state()
    x_r = reference.initial_state()
    from cubli_drake.model.plant import equilibrium_pose

    # the target pose's R_WB, as an estimator would report it
    q_up = equilibrium_pose(cube, s.target_equilibrium()).rotation().ToQuaternion().wxyz()
    for k in range(20):
        t = 1.0 + k * tunable.period
        dq = rng.normal(scale=0.01, size=4)
        u = {"quaternion": q_up + dq, "angular_velocity": rng.normal(scale=0.1, size=3),
             "wheel_angle": rng.normal(size=tunable.num_wheels),
             "wheel_speed": rng.normal(scale=10.0, size=tunable.num_wheels)}
        if tunable.gated:
            u["enable"] = np.ones(1)
        x_r = reference.update(x_r, u, t)
        x_t = tunable.update(x_t, {**u, "gains": gains}, t)
        np.testing.assert_array_equal(x_t, x_r)
    assert np.any(x_t[:tunable.num_wheels] != 0.0)
