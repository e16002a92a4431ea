"""IMU and encoder models: sign convention, noise statistics, errors, validation."""

import math

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cubli_drake.plant import PlantConfig, add_cube_plant, set_equilibrium
from cubli_drake.robots import EncoderSpec, ImuMount
from cubli_drake.sensors import (
    AxisErrors,
    ImuConfig,
    SensorConfigError,
    add_imu,
    add_wheel_encoders,
    mpu6050_accel,
    mpu6050_gyro,
)

G = 9.81


def rig(robot="cubli_eth", pivot="free", equilibrium="lying", configs=None, torque=None,
        duration=2.0, seed=1, encoders=None, tilt=0.0):
    """Simulate the robot at rest (or under constant wheel torques), logging every IMU."""
    b = DiagramBuilder()
    cube = add_cube_plant(b, robot, PlantConfig(pivot=pivot))
    mounts = cube.robot.imus
    imus = [add_imu(b, cube, m, (configs or {}).get(m.name)) for m in mounts]
    enc = add_wheel_encoders(b, cube, encoders) if encoders is not None else None
    u = torque if torque is not None else np.zeros(cube.plant.num_actuators())
    src = b.AddSystem(ConstantVectorSource(np.asarray(u, float)))
    b.Connect(src.get_output_port(), cube.plant.get_actuation_input_port())
    T = 1.0 / mounts[0].rate
    logs = {m.name: (LogVectorOutput(h.accel, b, T), LogVectorOutput(h.gyro, b, T), LogVectorOutput(h.bias, b, T))
            for m, h in zip(mounts, imus)}
    enc_logs = (LogVectorOutput(enc.angle, b, 1 / encoders.rate), LogVectorOutput(enc.speed, b, 1 / encoders.rate)) if enc else None
    state_log = LogVectorOutput(cube.plant.get_state_output_port(), b, cube.plant.time_step())
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    d.SetRandomContext(ctx, RandomGenerator(seed))
    pc = cube.plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, equilibrium)
    if tilt:
        cube.pivot_joint.set_angle(pc, cube.pivot_joint.get_angle(pc) + tilt)
    sim.AdvanceTo(duration)
    out = {k: tuple(l.FindLog(ctx).data() for l in v) for k, v in logs.items()}
    enc_out = tuple(l.FindLog(ctx) for l in enc_logs) if enc_logs else None
    return cube, out, enc_out, state_log.FindLog(ctx)


def seen_by_sensor(states, n, rate=200.0, h=1e-3):
    """The plant states behind each logged sensor sample (timing measured, both drakes).

    A logger publishes at t_k before the discrete updates due at t_k, so the sample
    logged at t_k was taken by the sensor's update at t_{k-1}; that update reads the
    plant's sampled output ports, which hold the state one plant step later, the 1 ms
    state log's entry at t_{k-1} + h.
    """
    stride = int(round(1 / (rate * h)))
    k = np.arange(n)
    idx = np.where(k == 0, 0, (k - 1) * stride + 1)
    return states.data()[:, idx]


def test_accelerometer_at_rest_reads_plus_g_up():
    """Ideal sensors on the six faces of a cube lying on face -z: the top one (z up)
    reads (0, 0, +g), the bottom one (z down) (0, 0, -g), the side ones +g along their
    local axis that points up."""
    ideal = {m.name: ImuConfig.ideal() for m in __import__("cubli_drake.robots", fromlist=["x"]).load_robot("cubli_eth").imus}
    cube, out, _, _ = rig(configs=ideal, duration=0.5)
    top = out["imu_z1"][0][:, -1]
    bottom = out["imu_z0"][0][:, -1]
    np.testing.assert_allclose(top, [0, 0, G], atol=2e-3)
    np.testing.assert_allclose(bottom, [0, 0, -G], atol=2e-3)
    side = out["imu_x1"][0][:, -1]  # rpy (0, +90 deg, 0): local x points to world -z
    np.testing.assert_allclose(side, [-G, 0, 0], atol=2e-3)
    for name in out:  # gyro at rest (the contact still settles by ~2e-5 rad/s)
        np.testing.assert_allclose(out[name][1][:, -1], 0.0, atol=1e-4)


def test_mpu6050_noise_bias_and_quantization_statistics():
    cube, out, _, _ = rig(duration=5.0)
    acc, gyr, bias = out["imu_z1"]
    g, a = mpu6050_gyro(), mpu6050_accel()
    T = 1 / 200.0
    # white noise: std = density / sqrt(T) (quantization adds lsb^2/12, small)
    sg = math.sqrt((g.noise_density / math.sqrt(T)) ** 2 + g.lsb ** 2 / 12)
    sa = math.sqrt((a.noise_density / math.sqrt(T)) ** 2 + a.lsb ** 2 / 12)
    np.testing.assert_allclose(gyr.std(axis=1), sg, rtol=0.1)
    np.testing.assert_allclose(acc.std(axis=1), sa, rtol=0.1)
    # mean = bias (+ g on z for the accelerometer)
    np.testing.assert_allclose(gyr.mean(axis=1), bias[3:, -1], atol=4 * sg / math.sqrt(gyr.shape[1]) + 1e-4)
    np.testing.assert_allclose(acc.mean(axis=1) - [0, 0, G], bias[:3, -1], atol=4 * sa / math.sqrt(acc.shape[1]) + 2e-3)
    # every sample sits on the LSB grid
    np.testing.assert_allclose(gyr / g.lsb, np.round(gyr / g.lsb), atol=1e-6)


def test_same_seed_same_noise_other_seed_other_noise():
    _, a, _, _ = rig(duration=0.2, seed=7)
    _, b, _, _ = rig(duration=0.2, seed=7)
    _, c, _, _ = rig(duration=0.2, seed=8)
    np.testing.assert_array_equal(a["imu_z1"][1], b["imu_z1"][1])
    assert not np.array_equal(a["imu_z1"][1], c["imu_z1"][1])


def test_scale_error_and_saturation():
    """A gyro with +5 % scale error and a 50 deg/s range on a wheel-less spin test:
    cube1d on its hinge released from 30 deg falls fast enough to saturate it."""
    gyro = AxisErrors(scale_error=[0.05, 0.05, 0.05], full_scale=math.radians(50))
    cfg = {"imu": ImuConfig(rate=200.0, gyro=gyro, accel=AxisErrors())}
    cube, out, _, states = rig("cube1d", "hinge", "upright", configs=cfg, duration=1.0, tilt=0.05)
    gyr = out["imu"][1]
    # the hinge axis is body x and the IMU's axes are the body's
    w_true = seen_by_sensor(states, gyr.shape[1])[cube.plant.num_positions() + cube.pivot_joint.velocity_start()]
    unsat = np.abs(w_true) < math.radians(40)
    np.testing.assert_allclose(gyr[0, unsat][1:], 1.05 * w_true[unsat][1:], atol=1e-9)
    assert np.max(np.abs(gyr[0])) == pytest.approx(math.radians(50))
    assert np.max(np.abs(w_true)) > math.radians(60)


def test_encoder_quantizes_and_differences():
    enc = EncoderSpec(counts_per_rev=48, rate=200.0, velocity="difference")
    torque = [0.05]
    cube, _, (angle, speed), states = rig("cube1d", "hinge", "lying", torque=torque, duration=1.0, encoders=enc)
    step = 2 * math.pi / 48
    a = angle.data()[0]
    np.testing.assert_allclose(a / step, np.round(a / step), atol=1e-9)
    true = seen_by_sensor(states, len(a))[cube.wheel_joints[0].position_start()]
    assert np.all(true[1:] - a[1:] >= -1e-12)
    assert np.all(true[1:] - a[1:] < step + 1e-12)
    s = speed.data()[0]
    np.testing.assert_allclose(s[1:], np.diff(a) / (1 / 200.0), atol=1e-9)


def test_encoder_driver_mode_has_the_configured_noise():
    enc = EncoderSpec(counts_per_rev=48, rate=200.0, velocity="driver", speed_noise=0.5)
    cube, _, (angle, speed), states = rig("cube1d", "hinge", "lying", duration=2.0, encoders=enc)
    assert np.std(speed.data()[0][1:]) == pytest.approx(0.5, rel=0.15)


@pytest.mark.parametrize("xyz", [[0.2, 0.05, 0.05], [-0.01, 0.05, 0.05]])
def test_imu_outside_the_body_is_rejected(xyz):
    b = DiagramBuilder()
    cube = add_cube_plant(b, "cubli_usp", PlantConfig(pivot="ball"))
    with pytest.raises(SensorConfigError, match=r"imu 'bad'.xyz .* lies outside the body"):
        add_imu(b, cube, ImuMount(name="bad", xyz=xyz, rpy=[0, 0, 0]))


@pytest.mark.parametrize("rate", [0.0, -200.0])
def test_non_positive_rate_is_rejected(rate):
    b = DiagramBuilder()
    cube = add_cube_plant(b, "cubli_usp", PlantConfig(pivot="ball"))
    with pytest.raises(SensorConfigError, match=rf"imu 'imu'.rate: {rate!r} must be a positive rate"):
        add_imu(b, cube, cube.robot.imus[0], ImuConfig(rate=rate))
