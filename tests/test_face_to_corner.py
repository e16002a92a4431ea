"""Paper 001 Fig. 2, the whole jump-up in one run (cubli_drake.laws.chain): the stage
thresholds against closed forms, the chain from the face to the corner, the recovery from
a push, and the safe stop."""

import math

import numpy as np
import pytest
from pydrake.multibody.tree import SpatialInertia

from cubli_drake.laws.chain import CHAIN_MODE_NAMES, STOPPED
from cubli_drake.model.plant import mass_properties
from cubli_drake.model.reduced import EdgeModel
from cubli_drake.model.robot import load_robot
from cubli_drake.model.stage_design import spin_up_threshold, stage_spin_up
from cubli_drake.model.rotations import hinge_angle_and_rate
from cubli_drake.model.plant import edge_axle_frame
from cubli_drake.scenario.builder import build
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import diagrams_dir, load_scenario

CHAIN = ["lying", "spin_up", "brake", "flight", "balance", "corner_spin_up", "corner_brake",
         "corner_balance"]


def _uniform_cube(m=1.0, L=0.15):
    """A solid cube's mass properties about its corner O (Drake's SpatialInertia)."""
    M = SpatialInertia.SolidBoxWithMass(m, L, L, L).Shift(-np.full(3, L / 2))  # about O
    return M.CalcRotationalInertia().CopyToFullMatrix3(), np.full(3, L / 2)


def test_corner_threshold_of_a_uniform_cube_against_its_closed_form():
    """Edge to corner of a solid cube (m, L), wheels of axial moment I_w along the body axes:
    n = (0, -1, 1)/sqrt 2, n^T I_O n = 11/12 m L^2, dU = m g (sqrt 3 / 2) L (1 - sqrt(2/3)),
    so |h| = sqrt(2 (11/12 m L^2) dU) and the pair w2 = -w3 = |h| / (sqrt 2 I_w)."""
    m, L, Iw, g = 1.3, 0.15, 6e-4, 9.81
    I_O, c = _uniform_cube(m, L)
    r = spin_up_threshold(m, c, I_O, [0, 1, 1], [1, 1, 1], np.eye(3), [Iw] * 3, gravity=g)
    Ia = 11.0 / 12.0 * m * L ** 2
    dU = m * g * math.sqrt(3) / 2 * L * (1 - math.sqrt(2.0 / 3.0))
    h = math.sqrt(2 * Ia * dU)
    assert r.inertia == pytest.approx(Ia, rel=1e-12)
    assert r.lift == pytest.approx(dU, rel=1e-12)
    assert r.omega == pytest.approx(math.sqrt(2 * dU / Ia), rel=1e-12)
    np.testing.assert_allclose(r.wheel_speeds, [0.0, -h / math.sqrt(2) / Iw, h / math.sqrt(2) / Iw],
                               atol=1e-9)
    # face to edge about the x edge: paper 000 eq. (23) with I_C = 2/3 m L^2, l = L / sqrt 2
    e = spin_up_threshold(m, c, I_O, [0, 0, 1], [0, 1, 1], np.eye(3), [Iw] * 3, hinge_axis_B=[1, 0, 0],
                          gravity=g)
    w23 = math.sqrt((2 - math.sqrt(2)) * (2 / 3 * m * L ** 2) * g * m * L / math.sqrt(2)) / Iw
    np.testing.assert_allclose(e.wheel_speeds, [w23, 0.0, 0.0], rtol=1e-12)


def test_edge_stage_from_the_plant_is_eq23_of_the_edge_model():
    """The 3-D stage design about the edge through O reproduces the 2-D edge model's eq.
    (23) (EdgeModel.jump_speed, a second path from the plant); about the support spheres'
    centres (the free pivot's contact) it is lower, and the corner stage needs the pair of
    wheels 2 and 3 only, opposite and equal (the cube's symmetry)."""
    spec = load_robot("cubli_eth")
    mp = mass_properties(spec)
    at_O = spin_up_threshold(mp.mass, mp.p_BoBcm, mp.I_O, [0, 0, 1], [0, 1, 1], mp.wheel_axes_B,
                             mp.wheel_axial, hinge_axis_B=[1, 0, 0])
    assert at_O.speed == pytest.approx(EdgeModel.from_robot(spec).jump_speed(), rel=1e-9)
    assert stage_spin_up(spec, "edge").speed < at_O.speed
    corner = stage_spin_up(spec, "corner")
    assert abs(corner.wheel_speeds[0]) < 1e-9
    assert corner.wheel_speeds[1] == pytest.approx(-corner.wheel_speeds[2], rel=1e-12)
    assert 150.0 < corner.speed < 300.0


def test_ideal_brake_corner_threshold_agrees_with_the_design():
    """Paper 001 Fig. 2b from rest on the edge, no controller: with the impulsive (ideal)
    brake the lowest speed that carries the centre of mass over the corner lies within
    5 % below the momentum-and-energy threshold and not above it.  Below rather than
    above: the design pins the corner, while on the ground the lock's impulse makes it
    slide (8 mm along the edge), a looser constraint that leaves the body more of the
    wheels' energy (docs/paper-notes.md)."""
    from cubli_drake.experiments.face_to_corner import corner_reached

    w0 = stage_spin_up(load_robot("cubli_eth"), "corner").speed
    assert not corner_reached(0.95 * w0, "ideal")[2]
    assert corner_reached(1.0 * w0, "ideal")[2]


def _modes(out):
    return [m["mode"] for m in out["modes"]]


def test_face_to_corner_chain_reaches_the_corner():
    """lying -> spin-up -> brake -> flight -> edge balance -> corner spin-up -> brake ->
    corner balance, ending balanced on the corner; each catch inside its tilt window."""
    s = load_scenario(diagrams_dir() / "cubli_eth_face_to_corner.yaml")
    r = run(s)
    out = r.summary()
    assert _modes(out) == CHAIN, out["modes"]
    assert out["reached_corner"] and out["balanced"] and not out["fallen"], out
    assert out["duration_s"] <= 16.0
    t = {m["mode"]: m["t_s"] for m in out["modes"]}
    # the corner catch: the corner LQR took over within capture_deg of the corner pose
    k = int(np.searchsorted(r.times, t["corner_balance"]))
    assert 0.0 < math.degrees(r.tilt[k]) < s.corner.capture_deg + 1.0
    # the edge catch: inside the jump's window, |theta| below capture_deg (39 deg) about the edge
    k = int(np.searchsorted(r.times, t["balance"]))
    q = r.logs["estimated_quaternion"][:, k]
    theta, _ = hinge_angle_and_rate(q / np.linalg.norm(q), np.zeros(3),
                                    edge_axle_frame(load_robot("cubli_eth")).rotation().matrix())
    assert abs(math.degrees(theta)) < s.jump.capture_deg
    # the controllers switch: the corner wheels spin up while on the edge, and are stopped by
    # the brakes before the corner catch
    w = r.wheel_speed
    k0, k1 = (int(np.searchsorted(r.times, t[m])) for m in ("corner_spin_up", "corner_brake"))
    assert np.min(np.abs(w[1:, k1 - 1])) > 0.9 * s.corner.speed_factor * stage_spin_up(
        load_robot("cubli_eth"), "corner").speed / math.sqrt(2)
    assert np.max(np.abs(w[1:, k0])) < 10.0


def test_recovery_after_a_push_returns_to_the_corner():
    """A push knocks the cube off its corner; the supervisor catches it on the edge and
    goes up to the corner again, counting a corner retry."""
    s = load_scenario(diagrams_dir() / "cubli_eth_corner_recovery.yaml")
    r = run(s)
    out = r.summary()
    modes = _modes(out)
    assert modes[:len(CHAIN)] == CHAIN
    assert modes[len(CHAIN):] == ["falling", "balance", "corner_spin_up", "corner_brake", "corner_balance"]
    assert out["reached_corner"] and out["balanced"], out
    assert r.logs["corner_attempts"][0, -1] == 1
    pushed = r.times > s.disturbances[0].start
    assert np.max(r.tilt[pushed]) > math.radians(30.0)  # it did come down to the edge (35.3 deg)


def test_weak_brake_stops_safely():
    """Pads too weak to jump (0.4 N m instead of 3): the jump's bounded retries run out and
    the supervisor stops with every brake commanded, zero torque, the cube at rest on its face."""
    s = load_scenario(diagrams_dir() / "cubli_eth_face_to_corner.yaml", ["brake.friction_torque=0.4"])
    r = run(s)
    out = r.summary()
    assert _modes(out)[-1] == CHAIN_MODE_NAMES[STOPPED], out["modes"]
    assert out["attempts"] == s.jump.retries + 1
    t_stop = out["modes"][-1]["t_s"]
    after = r.times > t_stop + 0.01
    assert np.all(r.logs["command"][:, after] == 0.0)
    assert np.all(r.logs["brake_engaged"][:, r.times > t_stop + 0.05][:, 0] == 1.0)
    assert r.tilt[-1] > math.radians(50.0)  # on its face (54.7 deg from the corner pose)
    last = r.times > r.times[-1] - 0.5
    assert np.ptp(r.tilt[last]) < math.radians(0.2)  # at rest


def test_a_fall_over_the_corner_onto_a_face_it_cannot_jump_from_stops_safely():
    """A push about world -y tips the cube over its corner the other way, onto a face the
    jump does not start from (neither z = 0 nor y = 0 down): the supervisor does not jump
    again, and after ``stop_time`` lying there it stops with every brake commanded and zero
    torque, the cube at rest on that face."""
    push = "disturbances=[{start: 7.5, duration: 0.05, torque: [0.0, -1.5, 0.0]}]"
    s = load_scenario(diagrams_dir() / "cubli_eth_corner_recovery.yaml", [push, "duration=11.5"])
    r = run(s)
    out = r.summary()
    assert _modes(out)[len(CHAIN):] == ["falling", CHAIN_MODE_NAMES[STOPPED]], out["modes"]
    t_fall, t_stop = out["modes"][-2]["t_s"], out["modes"][-1]["t_s"]
    assert s.corner.stop_time <= t_stop - t_fall < s.corner.stop_time + 1.0
    assert out["attempts"] == 1 and not out["balanced"]
    after = r.times > t_stop + 0.01
    assert np.all(r.logs["command"][:, after] == 0.0)
    assert np.all(r.logs["brake_engaged"][:, r.times > t_stop + 0.05][:, 0] == 1.0)
    # on a face (54.7 deg from the corner's up), and not one of the two the jump starts from
    assert abs(math.degrees(r.tilt[-1]) - math.degrees(math.acos(1 / math.sqrt(3)))) < 1.0
    sd = build(s)
    plant, cube = sd.cube.plant, sd.cube
    ctx = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx, r.states[:, -1])
    up_B = plant.EvalBodyPoseInWorld(ctx, cube.body).rotation().matrix().T @ [0.0, 0.0, 1.0]
    assert min(math.degrees(math.acos(min(1.0, abs(up_B @ n)))) for n in ([0, 0, 1.0], [0, 1.0, 0])) > 10.0
    last = r.times > r.times[-1] - 0.5
    assert np.ptp(r.tilt[last]) < math.radians(0.2)  # at rest


@pytest.mark.slow
def test_recovery_from_a_face_jumps_again():
    """A push across the corner's diagonal lays the cube on its face z = 0: the supervisor
    sees it at rest on a face beside the jump's edge and jumps again from there, at the
    same speed (one more jump attempt), up to the corner."""
    push = "disturbances=[{start: 7.5, duration: 0.05, torque: [-3.464, 2.0, 0.0]}]"
    s = load_scenario(diagrams_dir() / "cubli_eth_corner_recovery.yaml", [push, "duration=16"])
    out = run(s).summary()
    modes = _modes(out)
    assert modes[len(CHAIN):] == ["falling"] + CHAIN, out["modes"]
    assert out["reached_corner"] and out["balanced"] and out["attempts"] == 2, out


def test_robustness_runner_small():
    """The benchmark's runner (benchmarks/face_to_corner_robustness.py) on one perturbed
    run: the drawn factors are within the spread, and the chain reaches the corner."""
    from cubli_drake.experiments.face_to_corner import robustness, table

    runs = robustness(1, 0.05, processes=1)
    r = runs[0]
    assert all(0.95 <= v <= 1.05 for v in (r.mass_scale, r.inertia_scale, r.brake_scale))
    assert r.mass_scale != 1.0
    assert r.success and r.modes[-1] == "corner_balance", r
    assert "success: 1/1 = 100 %" in table(runs)


def test_bad_corner_and_perturbation_inputs_name_the_key():
    from cubli_drake.scenario.builder import build
    from cubli_drake.scenario.schema import ScenarioError

    path = diagrams_dir() / "cubli_eth_face_to_corner.yaml"
    for item, words in (("perturbation.mass_scale=0", "perturbation.mass_scale"),
                        ("corner.capture_deg=-1", "capture_deg"),
                        ("controller=!Lqr {balance: corner}", "controller")):
        with pytest.raises(ScenarioError, match=words):
            load_scenario(path, [item])
    with pytest.raises(ScenarioError, match="corner"):
        load_scenario(diagrams_dir() / "cubli_eth_edge_lqr.yaml", ["corner.speed_factor=1.1"])
    with pytest.raises(ScenarioError, match=r"corner: brake index 7 is not one of 0\.\.2"):
        build(load_scenario(path, ["corner.brakes=[7]"]))
    # a chain scenario travels to a worker process as its YAML, perturbation included
    s = load_scenario(path, ["perturbation.inertia_scale=1.02"])
    import pickle
    t = pickle.loads(pickle.dumps(s))
    assert t.corner == s.corner and t.perturbation.inertia_scale == 1.02
