"""Faults as scenario data (docs/faults.md): each fault's documented behaviour, on both
block paths (the default board and one LeafSystem per law).

Short runs of cube1d on its hinge (paper 000's PID and AHRS at 5 ms); a fault starts at
1.5 s, after the AHRS's 1 s start-up."""

import math

import numpy as np
import pytest

from cubli_drake.laws.controller import DEFAULT_FAULT_AFTER
from cubli_drake.laws.faults import SignalFault, Window
from cubli_drake.laws.imu import G0
from cubli_drake.model.plant import mass_properties
from cubli_drake.scenario.builder import DEFAULT_LOGS, build, resolve_robot
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import apply_overrides, diagrams_dir, load_scenario
from cubli_drake.station.drive import motor_law

T = 0.005  # the controller's and the IMU's period [s]
START = 1.5
LOGS = DEFAULT_LOGS + ("estimated_angular_velocity",)


def balance(faults: str, *extra: str, duration: float = 2.5):
    s = load_scenario(diagrams_dir() / "cube1d_balance_pid.yaml")
    return apply_overrides(s, [f"duration={duration}", "disturbances=[]", f"faults=[{faults}]", *extra])


def at(r, t: float) -> int:
    """The log sample at time t."""
    k = int(np.argmin(np.abs(r.times - t)))
    assert abs(r.times[k] - t) < 1e-9
    return k


@pytest.fixture(scope="module")
def healthy():
    return run(balance(""), logs=LOGS)


def test_the_shutdown_reason_and_the_counts_are_logged_without_faults(healthy):
    out = healthy.summary()["faults"]
    assert out["injected"] == [] and out["controller"]["shut_down"] is False
    assert out["controller"]["shutdown_reason"] == "none" and out["controller"]["held_samples"] == 0
    # the AHRS's first filtered accelerometer sample is zero (the filter starts at rest)
    assert out["estimator_invalid_samples"] == 1


@pytest.mark.parametrize("form", ["board", "laws"])
def test_a_short_gyro_dropout_is_ridden_through(healthy, form):
    """20 ms of NaN gyro samples: the estimator flags exactly duration / period samples,
    the controller holds still on each and balances on."""
    r = run(balance(f"!ImuDropout {{start: {START}, duration: 0.02, sensor: gyro}}"), form=form, logs=LOGS)
    out = r.summary()
    dropped = round(0.02 / T)
    assert dropped == 4
    base = healthy.summary()["faults"]["estimator_invalid_samples"]
    assert out["faults"]["estimator_invalid_samples"] - base == dropped
    assert out["faults"]["controller"] == {"held_samples": dropped, "shut_down": False,
                                           "shutdown_reason": "none", "shutdown_time_s": None}
    assert out["balanced"], out
    # the held ticks: zero torque commanded on exactly those samples
    cmd = r.logs["command"][0]
    k = at(r, START + 2 * T)  # the gyro's Butterworth passes the first NaN one tick late
    assert np.all(cmd[k:k + dropped] == 0.0) and cmd[k - 1] != 0.0 and cmd[k + dropped] != 0.0


@pytest.mark.parametrize("form", ["board", "laws"])
def test_a_persistent_imu_dropout_cuts_the_torque_and_latches_a_fault(form):
    """NaN samples from 1.5 s on: never an abort; the controller holds still for
    fault_after, then cuts the torque for good with the reason fault-imu, logged."""
    r = run(balance(f"!ImuDropout {{start: {START}}}"), form=form, logs=LOGS)
    assert r.times[-1] == pytest.approx(2.5)
    ticks = round(DEFAULT_FAULT_AFTER / T)
    out = r.summary()["faults"]["controller"]
    assert out["shut_down"] and out["shutdown_reason"] == "fault-imu"
    assert out["held_samples"] == ticks
    # first bad tick at START + T (the Butterworth's delay), `ticks` held, latched at the
    # next tick, seen by the logger one tick later
    t_cut = START + T + ticks * T + T
    assert out["shutdown_time_s"] == pytest.approx(t_cut, abs=1e-9)
    k = at(r, t_cut)
    assert np.all(r.logs["shutdown"][0, :k] == 0) and np.all(r.logs["shutdown"][0, k:] == 2)
    assert np.all(r.logs["command"][0, k - ticks:] == 0.0) and r.logs["command"][0, k - ticks - 1] != 0.0
    assert np.all(np.isfinite(r.logs["command"])) and np.all(np.isfinite(r.torque))


@pytest.mark.parametrize("form", ["board", "laws"])
def test_nan_on_every_sensor_never_aborts(form):
    """A NaN gyro, accelerometer and encoder from the first tick: the run completes on
    both paths, the motors never see a NaN."""
    s = balance("!ImuDropout {start: 0.0}, !EncoderDropout {start: 0.0}", duration=0.5)
    r = run(s, form=form)
    assert r.times[-1] == pytest.approx(0.5)
    assert np.all(np.isfinite(r.torque)) and np.all(r.torque == 0.0)
    assert r.summary()["faults"]["controller"]["shut_down"]


def test_both_paths_run_the_same_faults_to_the_bit():
    s = balance(f"!ImuDropout {{start: {START}, duration: 0.03}}, !StuckGyro {{start: 1.7, duration: 0.1}}, "
                "!MotorDead {start: 1.9, duration: 0.05}, !EncoderDropout {start: 2.0, duration: 0.02, mode: none}",
                duration=2.2)
    a, b = run(s, form="board", logs=LOGS), run(s, form="laws", logs=LOGS)
    assert set(a.logs) == set(b.logs)
    for name in a.logs:
        np.testing.assert_array_equal(a.logs[name], b.logs[name], err_msg=name)


def test_an_accelerometer_dropout_is_ridden_through_on_the_gyro_alone(healthy):
    """0.5 s without accelerometer samples: every sample is flagged, the attitude runs on
    the gyro alone, the controller never holds and balances on."""
    r = run(balance(f"!ImuDropout {{start: {START}, duration: 0.5, sensor: accel}}"), logs=LOGS)
    out = r.summary()
    assert out["faults"]["estimator_invalid_samples"] - 1 == round(0.5 / T)
    assert out["faults"]["controller"]["held_samples"] == 0 and out["balanced"]
    # the estimate drifts little over half a second on the gyro
    k0, k1 = at(r, START), at(r, START + 0.5)
    drift = np.degrees(r.estimator_error[k0:k1] - healthy.estimator_error[k0:k1])
    assert np.max(np.abs(drift)) < 0.1


def test_a_silent_dropout_is_invisible_to_the_estimator(healthy):
    """mode none: no new samples, the last one stays in the registers: nothing flags it."""
    r = run(balance(f"!ImuDropout {{start: {START}, duration: 0.02, mode: none}}"), logs=LOGS)
    out = r.summary()["faults"]
    assert out["estimator_invalid_samples"] == 1 and out["controller"]["held_samples"] == 0
    assert r.summary()["balanced"]


def test_a_stuck_gyro_gives_a_constant_rate(healthy):
    """The gyro frozen for 0.3 s: after the Butterworth's transient the estimated rate is
    constant (the integral term's drift only) while the true rate is not."""
    r = run(balance(f"!StuckGyro {{start: {START}, duration: 0.3}}"), logs=LOGS)
    w = r.logs["estimated_angular_velocity"]
    k0, k1 = at(r, START + 0.1), at(r, START + 0.3)
    assert np.ptp(w[:, k0:k1], axis=1).max() < 1e-6
    assert np.ptp(healthy.logs["estimated_angular_velocity"][:, k0:k1], axis=1).max() > 1e-3
    assert r.summary()["balanced"]  # documented: a 0.3 s freeze while balancing is survived


def _held(faults: str, tilt_deg: float = 0.0, duration: float = 4.5):
    """cube1d held still by the hand, ideal sensors, the AHRS alone (no controller)."""
    s = load_scenario(diagrams_dir() / "cube1d_balance_pid.yaml")
    apply_overrides(s, [f"duration={duration}", "disturbances=[]", "controller=!NoController {}",
                        "sensors.noise=false", f"initial.tilt_deg={tilt_deg}",
                        f"initial.hold_until={duration + 1}", f"faults=[{faults}]"])
    return run(s)


def test_a_gyro_bias_step_tilts_the_estimate_by_bias_over_kp():
    """A rate bias b across the up direction on a still cube: the AHRS's PI (K_P = 2,
    paper 000 eq. 21; K_I = 0.001 negligible over 3 s) settles at an attitude error
    e(t) = (b / K_P)(1 - exp(-K_P (t - t0)))."""
    b, kp, t0 = 0.02, 2.0, 1.2
    sd = build(_held("").scenario)
    ctx = sd.cube.plant.CreateDefaultContext()
    sd.cube.plant.SetPositionsAndVelocities(ctx, sd.initial_state)
    up_B = sd.cube.plant.EvalBodyPoseInWorld(ctx, sd.cube.body).rotation().matrix().T @ [0, 0, 1.0]
    across = np.cross(up_B, [1.0, 0.0, 0.0])
    bias = b * across / np.linalg.norm(across)  # the IMU's frame is the body's (rpy 0)
    r = _held(f"!GyroBiasStep {{start: {t0}, bias: [{float(bias[0])!r}, {float(bias[1])!r}, {float(bias[2])!r}]}}")
    for t in (t0 + 0.5, t0 + 1.5, t0 + 3.0):
        expected = b / kp * (1 - math.exp(-kp * (t - t0)))
        assert r.estimator_error[at(r, t)] == pytest.approx(expected, rel=0.02), t
    assert r.estimator_error[at(r, t0 - 0.1)] < 1e-6


def test_accelerometer_saturation_tilts_the_estimate_to_the_clipped_direction():
    """A still cube tilted 20 deg, the accelerometer saturating at 0.5 g: the reading is
    g up_S clipped entry by entry, and the AHRS settles on its direction: the tilt error
    is the angle between g up_S and its clipped copy."""
    tilt, rng, t0 = 20.0, 0.5 * G0, 1.2
    r = _held(f"!AccelSaturation {{start: {t0}, range: {rng!r}}}", tilt_deg=tilt)
    sd = build(r.scenario)
    ctx = sd.cube.plant.CreateDefaultContext()
    sd.cube.plant.SetPositionsAndVelocities(ctx, sd.initial_state)
    R_WB = sd.cube.plant.EvalBodyPoseInWorld(ctx, sd.cube.body).rotation().matrix()
    f = 9.81 * (R_WB.T @ [0, 0, 1.0])  # the IMU's frame is the body's; sign: specific force
    clipped = np.clip(f, -rng, rng)
    assert np.any(clipped != f)
    expected = math.acos(f @ clipped / np.linalg.norm(f) / np.linalg.norm(clipped))
    assert math.degrees(expected) > 2.0
    assert r.estimator_error[-1] == pytest.approx(expected, rel=0.02)
    assert r.estimator_error[at(r, t0 - 0.1)] < 1e-3
    # balancing: a gain change on the estimated tilt, balanced through (documented)
    out = run(balance(f"!AccelSaturation {{start: {START}, range: {rng!r}}}")).summary()
    assert out["balanced"] and not out["faults"]["controller"]["shut_down"]


def test_a_persistent_encoder_dropout_latches_fault_encoder():
    r = run(balance(f"!EncoderDropout {{start: {START}}}"))
    out = r.summary()["faults"]["controller"]
    ticks = round(DEFAULT_FAULT_AFTER / T)
    # the encoder's samples reach the controller with no filter: first bad tick at START
    assert out["shutdown_reason"] == "fault-encoder" and out["held_samples"] == ticks
    assert out["shutdown_time_s"] == pytest.approx(START + ticks * T + T, abs=1e-9)


def test_a_short_encoder_dropout_is_ridden_through():
    r = run(balance(f"!EncoderDropout {{start: {START}, duration: 0.02}}"))
    out = r.summary()
    assert out["faults"]["controller"]["held_samples"] == 4 and out["balanced"]


def test_fault_after_sets_the_ride_through():
    """fault_after: 0 latches the first bad sample; .inf never latches."""
    f = f"!ImuDropout {{start: {START}, duration: 0.02, sensor: gyro}}"
    now = run(balance(f, "controller.fault_after=0")).summary()["faults"]["controller"]
    assert now["shutdown_reason"] == "fault-imu" and now["held_samples"] == 0
    never = run(balance(f"!ImuDropout {{start: {START}}}", "controller.fault_after=.inf",
                        duration=1.8)).summary()["faults"]["controller"]
    assert not never["shut_down"] and never["held_samples"] == round(0.3 / T) - 1


def test_a_dead_motor_puts_no_torque_on_the_wheel(healthy):
    """MotorDead for 0.1 s: the plant's actuation is the drive's at a zero command, which
    for cube1d (compensated driver, no Coulomb or drag friction) is exactly zero."""
    r = run(balance(f"!MotorDead {{start: {START}, duration: 0.1}}"))
    k0, k1 = at(r, START), at(r, START + 0.1)
    law = motor_law(build(r.scenario).cube)
    expected = law.evaluate(np.zeros(k1 - k0), r.wheel_speed[0, k0:k1])["torque"]
    np.testing.assert_array_equal(r.torque[0, k0:k1], expected)
    assert np.all(r.torque[0, k0:k1] == 0.0)
    assert r.torque[0, k0 - 1] != 0.0 and r.torque[0, k1] != 0.0
    assert r.summary()["balanced"]


def test_a_stuck_motor_gives_its_limit():
    """MotorStuck +1 for 50 ms: the actuation is the drive's at full command, K_t V / R_m
    at standstill less the back-EMF's K_t K_e w / R_m (the compensated driver clipped at
    the supply)."""
    r = run(balance(f"!MotorStuck {{start: {START}, duration: 0.05}}"))
    k0, k1 = at(r, START), at(r, START + 0.05)
    law = motor_law(build(r.scenario).cube)
    c = law.constants
    w = r.wheel_speed[0, k0:k1]
    expected = c.stall_torque - c.torque_constant * c.back_emf_constant * w / c.resistance
    np.testing.assert_allclose(r.torque[0, k0:k1], expected, rtol=1e-12)
    assert r.torque[0, k0] == pytest.approx(c.stall_torque, rel=0.01)  # 0.946 N m
    assert r.torque[0, k1] < 0.0  # the controller takes over again


def test_a_brake_that_does_not_engage_fails_the_jump_and_the_supervisor_stops():
    """cube1d's jump with the brake failing: the pad never engages, the wheel keeps its
    speed through the brake command, and the supervisor declares the jump failed once the
    cube has lain still for settle_time, then (no retries) stops."""
    def jump(faults):
        s = load_scenario(diagrams_dir() / "cube1d_jump_balance.yaml")
        apply_overrides(s, ["duration=2.5", "estimator=!TrueState {}",
                            "jump={spin_up_time: 1.0, start: 0.1, retries: 0}", f"faults=[{faults}]"])
        return run(s)

    good, bad = jump(""), jump("!BrakeFails {}")
    assert good.summary()["jumped"]
    out = bad.summary()
    t_brake = out["brake_time_s"]
    assert t_brake == good.summary()["brake_time_s"]
    assert np.all(bad.logs["brake_engaged"] == 0.0) and good.logs["brake_engaged"].max() == 1.0
    k0, k1 = at(bad, t_brake), at(bad, t_brake + 0.2)  # past the servo delay (0.05 s)
    w_bad, w_good = bad.wheel_speed[0], good.wheel_speed[0]
    # no pad: the wheel (its motor at zero current, the body still on the floor) only
    # spins down on its viscous friction C_w, w1 / w0 = exp(-C_w t / I_w)
    spec = resolve_robot(bad.scenario)
    decay = math.exp(-spec.wheel_friction.viscous * 0.2 / float(mass_properties(spec).wheel_axial[0]))
    assert w_bad[k1] / w_bad[k0] == pytest.approx(decay, rel=0.02)
    assert abs(w_good[k1]) < 0.1 * abs(w_good[k0])
    modes = [m["mode"] for m in out["modes"]]
    assert modes == ["lying", "spin_up", "brake", "failed", "stopped"]
    t_failed = out["modes"][3]["t_s"]
    settle = bad.scenario.jump.settle_time
    assert t_brake + settle < t_failed <= t_brake + settle + 2 * T
    assert not out["jumped"] and out["fallen"]


def test_the_signal_fault_law():
    """The law alone: windows apply from start (inclusive) to end (exclusive), in order."""
    law = SignalFault("f", 3, [Window(1.0, 2.0, "hold", (0,)), Window(1.0, 3.0, "offset", (1,), (0.5,)),
                               Window(2.5, 3.0, "clip", (2,), (1.0,)), Window(4.0, 5.0, "nan", (0, 2))], 0.5)
    x = law.initial_state()
    seen = []
    for k in range(12):
        t = 0.5 * k
        u = {"signal": np.array([t, t, -t])}
        seen.append(law.output(x, u, t)[0])
        x = law.update(x, u, t)
    seen = np.array(seen)
    np.testing.assert_array_equal(seen[:, 0][:8], [0.0, 0.5, 0.5, 0.5, 2.0, 2.5, 3.0, 3.5])
    np.testing.assert_array_equal(seen[:, 1][:8], [0.0, 0.5, 1.5, 2.0, 2.5, 3.0, 3.0, 3.5])
    np.testing.assert_array_equal(seen[:, 2][:8], [0.0, -0.5, -1.0, -1.5, -2.0, -1.0, -3.0, -3.5])
    assert np.all(np.isnan(seen[8:10, [0, 2]])) and not np.any(np.isnan(seen[8:10, 1]))
    assert not np.any(np.isnan(seen[10:]))
