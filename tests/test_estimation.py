"""Attitude estimators: accuracy at rest and in fast motion, bias, bad input, the maths."""

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from cubli_drake.estimation import (
    Ahrs,
    MultiAccelerometerTilt,
    WheelSpeedObserver,
    euler_eq8,
    quat_from_up,
    quat_multiply,
    quat_to_rotation,
)
from cubli_drake.estimator_study import run_estimator_study
from cubli_drake.sensors import ImuConfig, mpu6050_accel, mpu6050_gyro

CONVERGED = 2.0  # s: the 1 s start-up window, then 1 s of convergence


@pytest.fixture(scope="module")
def eth_at_rest():
    return run_estimator_study("cubli_eth", "rest", duration=10.0, seed=3)


@pytest.fixture(scope="module")
def eth_rocking():
    return run_estimator_study("cubli_eth", "rocking", duration=7.0, seed=4)


@pytest.mark.parametrize("name", ["ahrs", "complementary", "multi_accelerometer"])
def test_tilt_error_at_rest_below_half_degree(eth_at_rest, name):
    s = eth_at_rest.scores[name]
    assert s.rms_tilt_error_deg(after=CONVERGED) < 0.5


@pytest.mark.parametrize("name", ["ahrs", "complementary", "multi_accelerometer"])
def test_gyro_bias_within_10_percent_after_10s(eth_at_rest, name):
    s = eth_at_rest.scores[name]
    assert s.bias_relative_error(at=9.99) < 0.10
    # and it is a real estimate: the true bias is far from zero
    assert np.linalg.norm(s.bias_true[:, -1]) > math.radians(0.3)


@pytest.mark.parametrize("robot", ["cube1d", "cubli_usp"])
def test_single_imu_robots_at_rest(robot):
    r = run_estimator_study(robot, "rest", duration=4.0, seed=5, estimators=("ahrs", "complementary"))
    for s in r.scores.values():
        assert s.rms_tilt_error_deg(after=CONVERGED) < 0.5
        assert s.bias_relative_error(at=3.99) < 0.10


def test_accelerometer_bias_tilts_a_single_imu_by_bias_over_g():
    """A raw (uncalibrated) 50 mg x bias: the estimate leans to g_up + b, by the angle
    between the two (2.4 deg here: only the part of b across "up" tilts it)."""
    accel = mpu6050_accel()
    accel.bias = [0.05 * 9.80665, 0.0, 0.0]
    accel.noise_density = 0.0
    cfg = ImuConfig(rate=200.0, gyro=mpu6050_gyro(), accel=accel)
    r = run_estimator_study("cubli_usp", "rest", duration=4.0, seed=6, imu_config=cfg,
                            estimators=("ahrs",))
    err = r.scores["ahrs"].rms_tilt_error_deg(after=CONVERGED)
    from cubli_drake.plant import mass_properties
    up_B = -mass_properties("cubli_usp").p_BoBcm  # hanging: the diagonal points down
    up_B /= np.linalg.norm(up_B)
    f = 9.81 * up_B + np.array(accel.bias)  # the IMU's axes are the body's (rpy 0)
    expected = math.degrees(math.acos(f @ up_B / np.linalg.norm(f)))
    assert expected > 2.0
    assert err == pytest.approx(expected, rel=0.05)


def test_rocking_multi_accelerometer_beats_single_imu(eth_rocking):
    """Paper 001's claim: +-20 deg at 2 Hz on the hinge."""
    assert eth_rocking.true_tilt_deg.max() > 19.0
    e = {n: s.rms_tilt_error_deg(after=CONVERGED) for n, s in eth_rocking.scores.items()}
    assert e["multi_accelerometer"] < 0.5 * e["ahrs"], e
    # The lever-arm compensation of the complementary filter also helps.
    assert e["complementary"] < 0.5 * e["ahrs"], e


# ------------------------------------------------------------------ bad input


def _ahrs_harness():
    ahrs = Ahrs(RigidTransform(), period=0.005, bias_window=0.05)
    ctx = ahrs.CreateDefaultContext()
    return ahrs, ctx


def _step(ahrs, ctx, accel, gyro, n):
    ahrs.GetInputPort("accel").FixValue(ctx, accel)
    ahrs.GetInputPort("gyro").FixValue(ctx, gyro)
    for _ in range(n):
        ctx.SetDiscreteState(ahrs.EvalUniquePeriodicDiscreteUpdate(ctx))
        ctx.SetTime(ctx.get_time() + ahrs.period)


def test_nan_measurement_holds_the_estimate_and_is_flagged():
    ahrs, ctx = _ahrs_harness()
    up = np.array([0.0, 0.3, 1.0])
    _step(ahrs, ctx, 9.81 * up / np.linalg.norm(up), [0.01, 0.0, 0.0], 200)
    q_good = ahrs.GetOutputPort("quaternion").Eval(ctx).copy()
    assert ahrs.GetOutputPort("valid").Eval(ctx)[0] == 1.0
    _step(ahrs, ctx, [np.nan, 0.0, 9.81], [0.01, 0.0, 0.0], 5)
    _step(ahrs, ctx, [0.0, 0.0, 9.81], [np.inf, 0.0, 0.0], 3)
    q_held = ahrs.GetOutputPort("quaternion").Eval(ctx)
    np.testing.assert_array_equal(q_held, q_good)
    assert np.all(np.isfinite(q_held))
    assert ahrs.GetOutputPort("valid").Eval(ctx)[0] == 0.0
    assert ahrs.GetOutputPort("invalid_count").Eval(ctx)[0] == 8
    _step(ahrs, ctx, 9.81 * up / np.linalg.norm(up), [0.01, 0.0, 0.0], 1)
    assert ahrs.GetOutputPort("valid").Eval(ctx)[0] == 1.0
    assert np.all(np.isfinite(ahrs.GetOutputPort("quaternion").Eval(ctx)))


def test_bad_estimator_parameters_are_named():
    with pytest.raises(ValueError, match=r"period: 0.0 must be positive"):
        Ahrs(RigidTransform(), period=0.0)
    with pytest.raises(ValueError, match=r"kp: -1.0"):
        Ahrs(RigidTransform(), kp=-1.0)
    with pytest.raises(ValueError, match=r"3 accelerometers; eq. \(35\) needs at least 4"):
        MultiAccelerometerTilt([RigidTransform()] * 3)
    coplanar = [RigidTransform([x, y, 0.0]) for x, y in ((0, 0), (1, 0), (0, 1), (1, 1))]
    with pytest.raises(ValueError, match=r"coplanar"):
        MultiAccelerometerTilt(coplanar)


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
        np.testing.assert_allclose(quat_to_rotation(quat_from_up(up)) @ (up / np.linalg.norm(up)),
                                   [0, 0, 1], atol=1e-12)


def test_multi_accelerometer_up_is_exact_for_any_rotation_about_the_pivot():
    """Eqs. (33)-(36): m_i = R~ p_i + g_B with R~ = alpha^ + omega^2; the least-squares
    "up" recovers g_B exactly, whatever omega and alpha."""
    from cubli_drake.robots import load_robot
    from cubli_drake.sensors import mount_pose

    poses = [mount_pose(m) for m in load_robot("cubli_eth").imus]
    est = MultiAccelerometerTilt(poses)
    ctx = est.CreateDefaultContext()
    rng = np.random.default_rng(1)
    skew = lambda v: np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    for _ in range(5):
        up_B = rng.normal(size=3)
        up_B *= 9.81 / np.linalg.norm(up_B)
        w, a = rng.normal(size=3) * 5, rng.normal(size=3) * 50
        Rt = skew(a) + skew(w) @ skew(w)
        # The specific force at each sensor (body frame), read in its own frame.
        est.GetInputPort("accels").FixValue(ctx, np.concatenate(
            [X.rotation().matrix().T @ (Rt @ X.translation() + up_B) for X in poses]))
        est.GetInputPort("gyros").FixValue(ctx, np.concatenate(
            [X.rotation().matrix().T @ w for X in poses]))
        up, omega = est.measure(ctx)
        np.testing.assert_allclose(up, up_B, atol=1e-10)
        np.testing.assert_allclose(omega, w, atol=1e-12)


def test_wheel_speed_observer_tracks_a_spin_up_with_coarse_encoder():
    """48 counts/rev (Hall sensors, cubli_usp): differencing is quantized to 26 rad/s at
    200 Hz; the observer, fed the applied torque, tracks the speed within 1 rad/s."""
    I_w, T, tau, b_w = 1.25e-4, 0.005, 0.01, 1.06e-5
    obs = WheelSpeedObserver(1, I_w, T, bandwidth=30.0, viscous=b_w)
    ctx = obs.CreateDefaultContext()
    step = 2 * math.pi / 48
    theta = w = 0.0
    errors = []
    for k in range(400):
        # truth: I w' = tau - b_w w, integrated finely over one sample
        for _ in range(50):
            w += (tau - b_w * w) / I_w * (T / 50)
            theta += w * (T / 50)
        obs.GetInputPort("angle").FixValue(ctx, [math.floor(theta / step) * step])
        obs.GetInputPort("torque").FixValue(ctx, [tau])
        ctx.SetDiscreteState(obs.EvalUniquePeriodicDiscreteUpdate(ctx))
        if k > 100:
            errors.append(obs.GetOutputPort("speed").Eval(ctx)[0] - w)
    assert w > 100.0  # it spun up
    assert np.sqrt(np.mean(np.square(errors))) < 1.0
