"""Attitude estimators: accuracy at rest and in fast motion, bias, bad input, the maths.

The studies are Scenarios through the one builder and run function
(cubli_drake.experiments.estimator_study); the estimator laws (cubli_drake.laws) are also
tested on their own, in a Drake diagram through LawSystem or called directly."""

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from cubli_drake.experiments.estimator_study import run_estimator_study
from cubli_drake.laws.base import LawError
from cubli_drake.laws.encoder import WheelSpeedObserver
from cubli_drake.laws.estimators import Ahrs, MultiAccelerometerTilt
from cubli_drake.laws.imu import ImuConfig, ImuErrors, mpu6050_accel, mpu6050_gyro
from cubli_drake.model.plant import mass_properties
from cubli_drake.model.robot import WheelFriction, load_robot
from cubli_drake.model.rotations import (
    E_Z,
    euler_eq8,
    quat_multiply,
    quat_to_rotation,
    rotation_taking,
    skew,
    tilt_error,
)
from cubli_drake.station.sensors import mount_pose
from cubli_drake.systems import LawSystem

CONVERGED = 2.0  # s: the 1 s start-up window, then 1 s of convergence
ESTIMATORS = ["ahrs", "complementary", "multi_accelerometer"]


@pytest.fixture(scope="module")
def eth_at_rest():
    return run_estimator_study("cubli_eth", "rest", duration=10.0, seed=3)


@pytest.fixture(scope="module")
def eth_rocking():
    return run_estimator_study("cubli_eth", "rocking", duration=7.0, seed=4)


def _same_sensors(study):
    """One run per estimator, the same station and seed: the IMUs' true biases, which walk
    with the same noise vector that draws the white noise, agree to the bit (and walk)."""
    first = study.scores["ahrs"].imu_bias
    assert first.shape[0] == 6 * len(load_robot(study.robot).imus)
    assert np.all(np.ptp(first, axis=1) > 0)
    for name, score in study.scores.items():
        np.testing.assert_array_equal(score.imu_bias, first, err_msg=name)


# Each study fixture is used by one test only, so that pytest-xdist's workers do not each
# run it.
def test_estimators_at_rest(eth_at_rest):
    """Tilt error below 0.5 deg RMS after convergence, the gyro bias within 10 % after
    10 s, every estimator on the same sensor noise."""
    _same_sensors(eth_at_rest)
    assert set(eth_at_rest.scores) == set(ESTIMATORS)
    for name, s in eth_at_rest.scores.items():
        assert s.rms_tilt_error_deg(after=CONVERGED) < 0.5, name
        assert s.bias_relative_error(at=9.99) < 0.10, name
        # and it is a real estimate: the true bias is far from zero
        assert np.linalg.norm(s.bias_true[:, -1]) > math.radians(0.3), name
        assert s.invalid_count <= 1, name  # the AHRS's first filtered sample is zero


@pytest.mark.parametrize("robot", ["cube1d", "cubli_usp"])
def test_single_imu_robots_at_rest(robot):
    r = run_estimator_study(robot, "rest", duration=4.0, seed=5, estimators=("ahrs", "complementary"))
    assert set(r.scores) == {"ahrs", "complementary"}
    for s in r.scores.values():
        assert s.rms_tilt_error_deg(after=CONVERGED) < 0.5
        assert s.bias_relative_error(at=3.99) < 0.10


def test_accelerometer_bias_tilts_a_single_imu_by_bias_over_g():
    """A raw (uncalibrated) 50 mg x bias: the estimate leans to g_up + b, by the angle
    between the two (2.4 deg here: only the part of b across "up" tilts it).  The IMU
    error law feeds the AHRS law, cubli_usp hanging from its corner (the scenario schema
    has no per-IMU error configuration to run this through the station)."""
    spec = load_robot("cubli_usp")
    accel = mpu6050_accel()
    accel.bias = [0.05 * 9.80665, 0.0, 0.0]
    accel.noise_density = 0.0
    imu = ImuErrors([ImuConfig(rate=200.0, gyro=mpu6050_gyro(), accel=accel)])
    X_BS = mount_pose(spec.imus[0])
    R_BS = X_BS.rotation().matrix()
    ahrs = Ahrs(X_BS, period=imu.period, bias_window=1.0)
    up_B = -mass_properties(spec).p_BoBcm  # hanging: the diagonal points down
    up_B /= np.linalg.norm(up_B)
    # At rest the accelerometer reads +g along up, in its own frame; the gyro reads zero.
    u_imu = {"accel_true_0": R_BS.T @ (9.81 * up_B), "gyro_true_0": np.zeros(3), "noise": np.zeros(12)}
    x_imu, x_est = imu.initial_state(), ahrs.initial_state()
    R_WB = quat_to_rotation(rotation_taking(up_B, E_Z))  # any attitude with this up
    errors = []
    for k in range(int(4.0 / imu.period)):
        x_imu = imu.update(x_imu, u_imu, k * imu.period)
        a, g = imu.output(x_imu, u_imu, k * imu.period)[:2]
        x_est = ahrs.update(x_est, {"accel": a, "gyro": g}, k * imu.period)
        q = ahrs.output(x_est, {"accel": a, "gyro": g}, k * imu.period)[0]
        if k * imu.period >= CONVERGED:
            errors.append(tilt_error(q, R_WB))
    err = math.degrees(math.sqrt(np.mean(np.square(errors))))
    f = 9.81 * up_B + R_BS @ np.array(accel.bias)
    expected = math.degrees(math.acos(f @ up_B / np.linalg.norm(f)))
    assert expected > 2.0
    assert err == pytest.approx(expected, rel=0.05)


def test_rocking_multi_accelerometer_beats_single_imu(eth_rocking):
    """Paper 001's claim: +-20 deg at 2 Hz on the hinge."""
    _same_sensors(eth_rocking)
    assert eth_rocking.true_tilt_deg.max() > 19.0
    e = {n: s.rms_tilt_error_deg(after=CONVERGED) for n, s in eth_rocking.scores.items()}
    assert e["multi_accelerometer"] < 0.5 * e["ahrs"], e
    # The lever-arm compensation of the complementary filter also helps.
    assert e["complementary"] < 0.5 * e["ahrs"], e


# ------------------------------------------------------------------ bad input


def _ahrs_harness():
    """The AHRS law as a Drake system (LawSystem), its inputs fixed."""
    builder = DiagramBuilder()
    system = builder.AddSystem(LawSystem(Ahrs(RigidTransform(), period=0.005, bias_window=0.05)))
    builder.ExportInput(system.GetInputPort("accel"), "accel")
    builder.ExportInput(system.GetInputPort("gyro"), "gyro")
    for name in ("quaternion", "valid", "invalid_count"):
        builder.ExportOutput(system.GetOutputPort(name), name)
    diagram = builder.Build()
    return diagram, system, diagram.CreateDefaultContext()


def _step(diagram, system, ctx, accel, gyro, n):
    diagram.GetInputPort("accel").FixValue(ctx, accel)
    diagram.GetInputPort("gyro").FixValue(ctx, gyro)
    sub = system.GetMyMutableContextFromRoot(ctx)
    for _ in range(n):
        sub.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(sub))
        ctx.SetTime(ctx.get_time() + system.law.period)


def test_nan_measurement_holds_the_estimate_and_is_flagged():
    diagram, system, ctx = _ahrs_harness()
    out = lambda name: diagram.GetOutputPort(name).Eval(ctx)  # noqa: E731
    up = np.array([0.0, 0.3, 1.0])
    _step(diagram, system, ctx, 9.81 * up / np.linalg.norm(up), [0.01, 0.0, 0.0], 200)
    q_good = out("quaternion").copy()
    assert out("valid")[0] == 1.0
    # accelerometer NaN: the attitude runs on the gyro alone, 0.2 rad/s more than the
    # bias (the start-up mean, 0.01) for 5 samples of 5 ms turns it by 5 mrad
    _step(diagram, system, ctx, [np.nan, 0.0, 9.81], [0.21, 0.0, 0.0], 5)
    q_gyro = out("quaternion").copy()
    assert 2 * math.acos(min(1.0, abs(q_gyro @ q_good))) == pytest.approx(5 * 0.005 * 0.2, rel=1e-3)
    # gyro infinite: held
    _step(diagram, system, ctx, [0.0, 0.0, 9.81], [np.inf, 0.0, 0.0], 3)
    q_held = out("quaternion")
    np.testing.assert_array_equal(q_held, q_gyro)
    assert np.all(np.isfinite(q_held))
    assert out("valid")[0] == 0.0
    assert out("invalid_count")[0] == 8
    _step(diagram, system, ctx, 9.81 * up / np.linalg.norm(up), [0.01, 0.0, 0.0], 1)
    assert out("valid")[0] == 1.0
    assert np.all(np.isfinite(out("quaternion")))


def test_bad_estimator_parameters_are_named():
    with pytest.raises(LawError, match=r"period: 0.0 must be positive"):
        Ahrs(RigidTransform(), period=0.0)
    with pytest.raises(LawError, match=r"kp: -1.0"):
        Ahrs(RigidTransform(), kp=-1.0)
    with pytest.raises(LawError, match=r"3 accelerometers; eq. \(35\) needs at least 4"):
        MultiAccelerometerTilt([RigidTransform()] * 3)
    coplanar = [RigidTransform([x, y, 0.0]) for x, y in ((0, 0), (1, 0), (0, 1), (1, 1))]
    with pytest.raises(LawError, match=r"coplanar"):
        MultiAccelerometerTilt(coplanar)
    with pytest.raises(ValueError, match=r"motion: 'spin' is not 'rest' or 'rocking'"):
        run_estimator_study("cubli_eth", "spin")


# ------------------------------------------------------------------ the maths


def test_quaternion_helpers_agree_with_drake():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = RotationMatrix(Quaternion(q)).matrix()
        np.testing.assert_allclose(quat_to_rotation(q), R, atol=1e-12)
        p = rng.normal(size=4)
        p /= np.linalg.norm(p)
        Rp = RotationMatrix(Quaternion(p)).matrix()
        np.testing.assert_allclose(quat_to_rotation(quat_multiply(p, q)), Rp @ R, atol=1e-12)
        # eq. (8) is roll-pitch-yaw (about x, y, z) in Drake's convention
        rpy = RollPitchYaw(RotationMatrix(R)).vector()
        np.testing.assert_allclose(euler_eq8(q), rpy, atol=1e-9)
        up = rng.normal(size=3)
        np.testing.assert_allclose(quat_to_rotation(rotation_taking(up, E_Z)) @ (up / np.linalg.norm(up)),
                                   [0, 0, 1], atol=1e-12)


def test_multi_accelerometer_up_is_exact_for_any_rotation_about_the_pivot():
    """Eqs. (33)-(36): m_i = R~ p_i + g_B with R~ = alpha^ + omega^2; the least-squares
    "up" recovers g_B exactly, whatever omega and alpha."""
    poses = [mount_pose(m) for m in load_robot("cubli_eth").imus]
    est = MultiAccelerometerTilt(poses)
    x = est.initial_state()
    rng = np.random.default_rng(1)
    for _ in range(5):
        up_B = rng.normal(size=3)
        up_B *= 9.81 / np.linalg.norm(up_B)
        w, a = rng.normal(size=3) * 5, rng.normal(size=3) * 50
        Rt = skew(a) + skew(w) @ skew(w)
        # The specific force at each sensor (body frame), read in its own frame.
        u = {"accels": np.concatenate([X.rotation().matrix().T @ (Rt @ X.translation() + up_B) for X in poses]),
             "gyros": np.concatenate([X.rotation().matrix().T @ w for X in poses])}
        up, omega = est.measure(x, u)
        np.testing.assert_allclose(up, up_B, atol=1e-10)
        np.testing.assert_allclose(omega, w, atol=1e-12)


def test_wheel_speed_observer_tracks_a_spin_up_with_coarse_encoder():
    """48 counts/rev (Hall sensors, cubli_usp): differencing is quantized to 26 rad/s at
    200 Hz; the observer, fed the applied torque, tracks the speed within 1 rad/s."""
    I_w, T, tau, b_w = 1.25e-4, 0.005, 0.01, 1.06e-5
    obs = WheelSpeedObserver(1, I_w, T, bandwidth=30.0, friction=WheelFriction(viscous=b_w))
    x = obs.initial_state()
    step = 2 * math.pi / 48
    theta = w = 0.0
    errors = []
    for k in range(400):
        # truth: I w' = tau - b_w w, integrated finely over one sample
        for _ in range(50):
            w += (tau - b_w * w) / I_w * (T / 50)
            theta += w * (T / 50)
        u = {"angle": np.array([math.floor(theta / step) * step]), "torque": np.array([tau])}
        x = obs.update(x, u, k * T)
        if k > 100:
            errors.append(obs.output(x, u, k * T)[1][0] - w)
    assert w > 100.0  # it spun up
    assert np.sqrt(np.mean(np.square(errors))) < 1.0
