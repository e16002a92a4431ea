"""The robustness study (cubli_drake.experiments.robustness) and its plant hooks
(cubli_drake.model.perturbation, Scenario.perturbation)."""

import copy
import json
import math

import numpy as np
import pytest

from cubli_drake.analysis.closed_loop import closed_loop_analysis
from cubli_drake.experiments.robustness import (
    PARAMETERS,
    RobustnessResult,
    Sample,
    UncertaintyRanges,
    badness,
    max_delay_steps,
    perturbed_scenario,
    robustness,
    run_sample,
    sample_uncertainty,
    sensitivity,
    wilson_interval,
)
from cubli_drake.laws.imu import G0
from cubli_drake.model.plant import equilibrium_state
from cubli_drake.scenario.builder import build
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import ScenarioError, apply_overrides, diagrams_dir, load_scenario
from cubli_drake.station.drive import motor_law


def scenario(name, *overrides):
    return load_scenario(diagrams_dir() / f"{name}.yaml", list(overrides))


PERTURBED = ("perturbation={mass_scale: 1.08, inertia_scale: 0.93, com_offset: [0.001, -0.0015, 0.0005], "
             "imu_misalignment_deg: [0.6, 0.0, 0.8], torque_constant_scale: 0.9, actuation_delay: 0.002}")


# ----------------------------------------------------------------------------- sampling


def test_sampling_respects_the_stated_ranges():
    s = scenario("cube1d_balance_pid")
    draws = sample_uncertainty(s, 300, seed=3)
    P = {k: np.array([d.parameters[k] for d in draws]) for k in PARAMETERS}
    for key in ("mass_scale", "inertia_scale", "torque_constant_scale"):
        assert np.all(np.abs(P[key] - 1.0) <= 0.10) and np.ptp(P[key]) > 0.15
    com = np.stack([P[f"com_offset_{a}_mm"] for a in "xyz"], axis=1)
    assert np.max(np.linalg.norm(com, axis=1)) <= 2.0 and np.max(np.linalg.norm(com, axis=1)) > 1.8
    mis = np.stack([P[f"imu_misalignment_{a}_deg"] for a in "xyz"], axis=1)
    assert np.max(np.linalg.norm(mis, axis=1)) <= 1.0
    for a in "xyz":
        assert np.max(np.abs(P[f"accel_bias_{a}_mg"])) <= 5.0 + 1e-9
    # The delay: whole 1 ms plant steps, 0 to 4 ms for the 5 ms tick, every one drawn.
    assert max_delay_steps(s) == 4
    assert set(np.round(P["actuation_delay_ms"], 9)) == {0.0, 1.0, 2.0, 3.0, 4.0}
    # The overrides say the same: the scenario they make carries the sampled values.
    p = perturbed_scenario(s, draws[7])
    assert p.perturbation.mass_scale == draws[7].parameters["mass_scale"]
    assert math.isclose(1e3 * p.perturbation.actuation_delay, draws[7].parameters["actuation_delay_ms"])
    nominal_bias = [0.003 * G0, -0.002 * G0, 0.004 * G0]  # laws/imu.py's MPU-6050 residual
    assert np.allclose(np.array(p.sensors.imu.accel.bias) - nominal_bias,
                       [1e-3 * G0 * draws[7].parameters[f"accel_bias_{a}_mg"] for a in "xyz"])
    # Reproducible from the seed, different for another.
    assert sample_uncertainty(s, 5, seed=3)[4].overrides == draws[4].overrides
    assert sample_uncertainty(s, 5, seed=4)[4].overrides != draws[4].overrides
    # Zero uncertainty draws the nominal robot.
    for d in sample_uncertainty(s, 3, seed=1, ranges=UncertaintyRanges.zero()):
        assert d.parameters["mass_scale"] == 1.0 and d.parameters["actuation_delay_ms"] == 0.0
        assert all(d.parameters[f"com_offset_{a}_mm"] == 0.0 for a in "xyz")


# ---------------------------------------------------------------------- the hooks


def test_a_perturbation_reaches_the_plant_and_not_the_firmware():
    s = scenario("cubli_eth_corner_lqr")
    p = apply_overrides(copy.deepcopy(s), [PERTURBED])
    nominal, real = build(copy.deepcopy(s)), build(p)
    plant_n, plant_r = nominal.cube.plant, real.cube.plant
    cn, cr = plant_n.CreateDefaultContext(), plant_r.CreateDefaultContext()
    assert math.isclose(plant_r.CalcTotalMass(cr), 1.08 * plant_n.CalcTotalMass(cn), rel_tol=1e-12)
    # The body's centre of mass moved by the offset (body frame), its inertia scaled.
    body_n, body_r = nominal.cube.body, real.cube.body
    assert np.allclose(body_r.default_com() - body_n.default_com(), [0.001, -0.0015, 0.0005], atol=1e-15)
    In = body_n.default_unit_inertia().CopyToFullMatrix3() * body_n.default_mass()
    Ir = body_r.default_unit_inertia().CopyToFullMatrix3() * body_r.default_mass()
    # (unit inertia about the body origin: shift to the COM to compare central inertias)
    def central(I, m, c):
        return I - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    assert np.allclose(central(Ir, body_r.default_mass(), body_r.default_com()),
                       0.93 * central(In, body_n.default_mass(), body_n.default_com()), rtol=1e-10)
    # The motors deliver 0.9 of the command (ETH: a current-controlled driver).
    law = motor_law(real.cube)
    assert law.torque_constant_scale == 0.9
    assert np.allclose(law.evaluate([0.05, -0.02, 0.01], [0.0, 0.0, 0.0])["motor_torque"],
                       [0.045, -0.018, 0.009], rtol=1e-14)
    # The IMUs are rotated by 1 deg on their mounts; the estimator keeps the mounts.
    accel = [real.diagram.GetSubsystemByName("station").GetSubsystemByName(f"{m.name}_accelerometer")
             for m in real.cube.robot.imus]
    for sensor, mount in zip(accel, real.cube.robot.imus):
        R = real.station.imu_poses[mount.name].rotation().inverse().multiply(sensor.pose().rotation())
        angle = math.degrees(R.ToAngleAxis().angle())
        assert math.isclose(angle, 1.0, rel_tol=1e-9)
        assert real.station.imu_poses[mount.name].IsExactlyEqualTo(nominal.station.imu_poses[mount.name])
    # The delay line: 2 plant steps between the controller and the station.
    delay = real.diagram.GetSubsystemByName("actuation_delay")
    assert delay.num_input_ports() == 1
    assert not nominal.diagram.HasSubsystemNamed("actuation_delay")
    # The controller keeps its nominal design (the same gain, the nominal equilibrium).
    assert np.array_equal(real.controller.K_x, nominal.controller.K_x)
    assert np.array_equal(real.controller.x0, nominal.controller.x0)
    # The scoring measures the tilt from the real plant's balance point, which moved.
    x_n = equilibrium_state(nominal.cube, "corner")
    x_r = equilibrium_state(real.cube, "corner")
    assert np.max(np.abs(x_r - x_n)) > 1e-3


def test_a_perturbation_reaches_the_linear_verdict():
    """The closed-loop analysis takes its plant from the same hook: the ETH edge's torque
    driver delivers 0.9 of the command (B scaled exactly), the plant is linearized at
    the real (moved) equilibrium, and the delay line is the loop's delay."""
    s = scenario("cubli_eth_edge_lqr")
    n = closed_loop_analysis(s)
    r = closed_loop_analysis(apply_overrides(copy.deepcopy(s), [
        "perturbation={torque_constant_scale: 0.9, actuation_delay: 0.003}"]))
    assert np.allclose(r.B, 0.9 * n.B, rtol=1e-12, atol=0)
    assert r.delay == pytest.approx(0.003, abs=1e-15) and n.delay == 0.0
    assert np.array_equal(r.Du, n.Du)  # the controller is the nominal one
    # Heavier links: the tilt row's gravity stiffness grows (m g l over the axle inertia).
    m = closed_loop_analysis(apply_overrides(copy.deepcopy(s), ["perturbation={mass_scale: 1.1}"]))
    i = n.plant_state_names.index("pivot_hinge_q")
    vi = len(n.plant_state_names) // 2 + i
    assert m.A[vi, i] > 1.01 * n.A[vi, i] > 0


def test_actuation_delay_timing_matches_the_linear_loop():
    """The delay line of the builder and the analysis' delay are the same timing: with
    Drake's own discrete plant step (``discretization="drake"``) the linear loop
    reproduces the diagram released at 0.1 deg with 3 ms of delay to 1e-4 of the peak."""
    s = scenario("cube1d_edge_lqr", "perturbation={actuation_delay: 0.003}", "initial.tilt_deg=0.1",
                 "duration=1.0")
    r = closed_loop_analysis(s, discretization="drake")
    assert r.delay == pytest.approx(0.003)
    sd = build(s)
    sim = sd.simulator()
    pc = sd.cube.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    x_eq = equilibrium_state(sd.cube, "upright")
    T, h = s.controller.period, s.plant.time_step
    steps = int(round(1.0 / T))
    xs = []
    for k in range(steps + 1):
        sim.AdvanceTo(k * T + 0.5 * h)
        xs.append(sd.cube.plant.GetPositionsAndVelocities(pc) - x_eq)
    xs = np.array(xs)
    pred = r.simulate(xs[0], steps)
    i = r.plant_state_names.index("pivot_hinge_q")
    err = np.max(np.abs(pred[:, i] - xs[:, i])) / np.max(np.abs(xs[:, i]))
    assert err < 1e-4
    # A one-step error in the delay would be visible: the 2 ms model is far off.
    r2 = closed_loop_analysis(s, discretization="drake", delay=0.002)
    pred2 = r2.simulate(xs[0], steps)
    assert np.max(np.abs(pred2[:, i] - xs[:, i])) / np.max(np.abs(xs[:, i])) > 100 * err


def test_zero_uncertainty_gives_the_nominal_run_exactly():
    """Zero ranges: the perturbed URDF, the motor law and the IMU poses reproduce the
    nominal run to the bit (voltage motor + AHRS + IMU noise; torque motor + corner)."""
    for name, duration in (("cube1d_balance_pid", 1.5), ("cubli_usp_corner_fl", 0.5)):
        s = scenario(name, f"duration={duration}")
        (d,) = sample_uncertainty(s, 1, seed=0, ranges=UncertaintyRanges.zero())
        p = perturbed_scenario(s, d)
        assert p.perturbation is not None
        a, b = run(copy.deepcopy(s)), run(p)
        assert np.array_equal(a.states, b.states), name
        assert np.array_equal(a.tilt, b.tilt), name


# --------------------------------------------------------------------- the verdicts


def test_linear_verdict_agrees_with_the_simulation_on_an_unstable_sample():
    """cube1d's edge LQR tolerates a torque gain down to -17.5 dB (0.13) (with the voltage
    motor's back-EMF then under-compensated by the driver the bound on K_t is ~0.1); a
    motor at 0.05 of its constant is unstable for both the linear verdict and the
    simulation, a nominal one stable for both."""
    s = scenario("cube1d_edge_lqr", "duration=3.0")
    bad = Sample(0, {}, ["perturbation={torque_constant_scale: 0.05}"])
    ok = Sample(1, {}, ["perturbation={torque_constant_scale: 1.0}"])
    out_bad = run_sample((s, bad.overrides, True))
    out_ok = run_sample((s, ok.overrides, True))
    assert out_bad["linear"]["stable"] is False and out_bad["balanced"] is False
    assert out_bad["linear"]["spectral_radius"] > 1.0
    assert out_ok["linear"]["stable"] is True and out_ok["balanced"] is True
    assert out_ok["linear"]["spectral_radius"] < 1.0
    assert out_ok["linear"]["gain_reduction_margin_db"] == pytest.approx(-17.55, abs=0.05)


def test_a_fragile_controller_has_a_lower_success_fraction():
    """cubli_eth's edge LQR with its gain halved (controller.gain_scale 0.5) against the
    shipped one, over the same motor-constant draws (K_t 0.4-1.6 of nominal, released at
    1 deg): the shipped loop tolerates a torque gain down to -9.6 dB (0.33), the halved
    one only to -3.6 dB (0.66), so the halved one falls where the draws are below 0.66 and
    the shipped one does not; the linear verdict says which, sample by sample."""
    ranges = UncertaintyRanges.zero()
    ranges.torque_constant = 0.6
    out = {}
    for label, extra in (("shipped", []), ("halved", ["controller.gain_scale=0.5"])):
        s = scenario("cubli_eth_edge_lqr", "duration=2.0", "initial.tilt_deg=1.0", *extra)
        out[label] = robustness(s, samples=6, seed=0, ranges=ranges, processes=1)
    shipped, halved = out["shipped"], out["halved"]
    assert halved.successes < shipped.successes == 6
    k = np.array([d.parameters["torque_constant_scale"] for d in halved.samples])
    assert np.any(k < 0.66) and np.all(k > 0.33)
    for res in (shipped, halved):
        for run_, kk in zip(res.runs, k):
            assert run_["linear"]["stable"] == run_["balanced"], (kk, run_)
    fails = [not r["balanced"] for r in halved.runs]
    assert fails == list(k < 0.66)
    summary = halved.summary()
    assert summary["linear"]["agrees_with_simulation"] == 1.0
    # Sensitivity: a larger K_t helps, so its rank correlation with badness is negative.
    assert summary["sensitivity"]["torque_constant_scale"]["spearman"] < -0.8
    assert summary["sensitivity"]["mass_scale"]["spearman"] is None  # not varied
    # The true-state estimator: the IMU's errors cannot act, and are said to.
    assert summary["sensitivity"]["accel_bias_x_mg"]["inactive"] is True
    assert "imu_misalignment_z_deg" in summary["inactive_parameters"]


# ------------------------------------------------------------------ the statistics


def test_wilson_interval_known_values():
    # 8 of 10: the textbook 95 % Wilson interval [0.490, 0.943].
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    lo, hi = wilson_interval(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.7225, abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0


def test_sensitivity_finds_the_parameter_that_matters():
    """A known case: the badness rises with parameter 2, falls with parameter 0 and does
    not depend on parameter 1: Spearman near +1, -1/2-ish and 0."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (200, 3))
    score = np.exp(X[:, 2]) - 0.3 * X[:, 0] + 0.05 * rng.normal(size=200)
    out = sensitivity(X, score, ["a", "b", "c"])
    assert out["c"]["spearman"] > 0.9 and out["c"]["p_value"] < 1e-10
    assert out["a"]["spearman"] < -0.2
    assert abs(out["b"]["spearman"]) < 0.15
    # Failures rank above every success, and among themselves by how far they fell.
    runs = [{"balanced": True, "time_to_balance_s": 0.5, "max_tilt_deg": 5.0, "final_tilt_deg": 0.1},
            {"balanced": False, "time_to_balance_s": None, "max_tilt_deg": 45.0, "final_tilt_deg": 45.0},
            {"balanced": True, "time_to_balance_s": 2.0, "max_tilt_deg": 6.0, "final_tilt_deg": 0.2},
            {"balanced": False, "time_to_balance_s": None, "max_tilt_deg": 20.0, "final_tilt_deg": 20.0}]
    assert list(np.argsort(badness(runs))) == [0, 2, 3, 1]
    res = RobustnessResult("x", [Sample(i, {p: float(i) for p in PARAMETERS}, []) for i in range(4)],
                           runs, 0, UncertaintyRanges())
    sm = res.summary()
    assert [w["index"] for w in sm["worst_cases"]] == [1, 3, 2, 0]
    assert sm["success_fraction"] == 0.5


# -------------------------------------------------------------------- input and CLI


def test_bad_perturbations_are_refused_with_the_key():
    s = scenario("cube1d_edge_lqr")
    with pytest.raises(ScenarioError, match="perturbation.mass_scale"):
        apply_overrides(copy.deepcopy(s), ["perturbation.mass_scale=-1"])
    with pytest.raises(ScenarioError, match="perturbation.com_offset"):
        apply_overrides(copy.deepcopy(s), ["perturbation.com_offset=[0.001]"])
    with pytest.raises(ScenarioError, match="actuation_delay"):
        build(apply_overrides(copy.deepcopy(s), ["perturbation.actuation_delay=0.0015"]))
    with pytest.raises(ScenarioError, match="controller.gain_scale"):
        apply_overrides(copy.deepcopy(s), ["controller.gain_scale=0"])
    with pytest.raises(ValueError, match="perturbation: the scenario is already perturbed"):
        robustness(apply_overrides(copy.deepcopy(s), ["perturbation.mass_scale=1.1"]), samples=1)


def test_cli_robustness_json(capsys, tmp_path):
    from cubli_drake.cli import main

    rc = main(["robustness", "cube1d_edge_lqr", "--samples", "2", "--seed", "5", "--processes", "1",
               "--set", "duration=1.0", "--json", "--out", str(tmp_path / "rob")])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["samples"] == 2 and out["seed"] == 5
    assert out["confidence_method"].startswith("Wilson")
    assert set(out["sensitivity"]) == set(PARAMETERS)
    assert out["linear"]["analysed"] == 2
    assert (tmp_path / "rob" / "cube1d_edge_lqr_robustness.json").exists()
    with pytest.raises(SystemExit):
        main(["robustness", "cube1d_edge_lqr", "--samples", "0"])


@pytest.mark.slow
def test_dask_scheduler_runs_the_same_study_as_local_processes():
    """The same samples on a Dask LocalCluster (--scheduler) and on local processes: the
    same runs, bit for bit."""
    distributed = pytest.importorskip("dask.distributed")
    s = scenario("cube1d_edge_lqr", "duration=1.0")
    local = robustness(s, samples=2, seed=2, processes=2).summary()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = robustness(s, samples=2, seed=2, scheduler=cluster.scheduler_address).summary()
    assert remote["runs"] == local["runs"]
    assert remote["nominal"] == local["nominal"]
