"""IMU and encoder models: sign convention, noise statistics, errors, timing, validation.

The sensors as the station builds them (Drake's ideal Accelerometer and Gyroscope, the
noise sources, the error laws ``laws.imu.ImuErrors`` and ``laws.encoder.Encoder``), and
the IMU error law on its own where a test needs an error model the station does not
offer (a scale error, a narrow range)."""

import math
import re

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cubli_drake.laws.base import LawError
from cubli_drake.laws.encoder import Encoder
from cubli_drake.laws.imu import AxisErrors, ImuConfig, ImuErrors, mpu6050_accel, mpu6050_gyro
from cubli_drake.model.plant import PlantConfig, add_cube_plant, set_equilibrium
from cubli_drake.model.robot import EncoderSpec, ImuMount, load_robot
from cubli_drake.station.sensors import SensorConfigError, add_ideal_imu
from cubli_drake.station.station import StationConfig, make_station
from cubli_drake.systems import LawSystem

G = 9.81


def rig(robot="cubli_eth", pivot="free", equilibrium="lying", noise=True, torque=None,
        duration=2.0, seed=1, encoder=None, tilt=0.0, form="board", logged=None):
    """The robot's station at rest (or under constant wheel torques on the plant's
    actuation, no motor model), logging the IMUs named in ``logged`` (default all), the
    encoder (with ``encoder``, which replaces the spec's) and the plant state.

    Returns (cube, {imu: (accel, gyro, bias) data}, (angle log, speed log) or None,
    state log).
    """
    spec = load_robot(robot)
    if encoder is not None:
        spec.encoder = encoder
    station = make_station(spec, StationConfig(plant=PlantConfig(pivot=pivot), motor=False,
                                               imus=True, imu_noise=noise,
                                               encoders=encoder is not None),
                           form=form)
    cube = station.cube
    b = DiagramBuilder()
    s = b.AddSystem(station.diagram)
    u = torque if torque is not None else np.zeros(cube.plant.num_actuators())
    src = b.AddSystem(ConstantVectorSource(np.asarray(u, float)))
    b.Connect(src.get_output_port(), s.GetInputPort("wheel_torque_command"))
    if station.num_brakes:
        off = b.AddSystem(ConstantVectorSource(np.zeros(station.num_brakes)))
        b.Connect(off.get_output_port(), s.GetInputPort("brake_command"))
    T = 1.0 / spec.imus[0].rate
    logs = {name: tuple(LogVectorOutput(s.GetOutputPort(f"{name}.{kind}"), b, T)
                        for kind in ("accel", "gyro", "bias"))
            for name in (station.imu_names if logged is None else logged)}
    enc_logs = None
    if encoder is not None:
        enc_logs = (LogVectorOutput(s.GetOutputPort("encoder.angle"), b, 1.0 / encoder.rate),
                    LogVectorOutput(s.GetOutputPort("encoder.speed"), b, 1.0 / encoder.rate))
    state_log = LogVectorOutput(s.GetOutputPort("plant_state"), b, cube.plant.time_step())
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    d.SetRandomContext(ctx, RandomGenerator(seed))
    pc = cube.plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, equilibrium)
    if tilt:
        cube.pivot_joint.set_angle(pc, cube.pivot_joint.get_angle(pc) + tilt)
    sim.AdvanceTo(duration)
    out = {k: tuple(log.FindLog(ctx).data() for log in v) for k, v in logs.items()}
    enc_out = tuple(log.FindLog(ctx) for log in enc_logs) if enc_logs else None
    return cube, out, enc_out, state_log.FindLog(ctx)


def imu_law_rig(robot, pivot, equilibrium, config, duration=1.0, tilt=0.0, seed=1):
    """One IMU of the spec with the error law ``ImuErrors([config])`` as its own
    LawSystem, on the plant with zero actuation: (cube, accel, gyro, state log)."""
    b = DiagramBuilder()
    cube = add_cube_plant(b, load_robot(robot), PlantConfig(pivot=pivot))
    mount = cube.robot.imus[0]
    ideal = add_ideal_imu(b, cube, mount, config.rate)
    errors = b.AddSystem(LawSystem(ImuErrors([config], [mount.name], name=f"{mount.name}_errors")))
    b.Connect(ideal.accelerometer.get_measurement_output_port(), errors.GetInputPort("accel_true_0"))
    b.Connect(ideal.gyroscope.get_measurement_output_port(), errors.GetInputPort("gyro_true_0"))
    b.Connect(ideal.noise.get_output_port(), errors.GetInputPort("noise"))
    src = b.AddSystem(ConstantVectorSource(np.zeros(cube.plant.num_actuators())))
    b.Connect(src.get_output_port(), cube.plant.get_actuation_input_port())
    T = 1.0 / config.rate
    acc_log = LogVectorOutput(errors.GetOutputPort("accel_0"), b, T)
    gyro_log = LogVectorOutput(errors.GetOutputPort("gyro_0"), b, T)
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
    return cube, acc_log.FindLog(ctx).data(), gyro_log.FindLog(ctx).data(), state_log.FindLog(ctx)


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
    cube, out, _, _ = rig(noise=False, duration=0.5)
    assert sorted(out) == sorted(m.name for m in cube.robot.imus) and len(out) == 6
    top = out["imu_z1"][0][:, -1]
    bottom = out["imu_z0"][0][:, -1]
    np.testing.assert_allclose(top, [0, 0, G], atol=2e-3)
    np.testing.assert_allclose(bottom, [0, 0, -G], atol=2e-3)
    side = out["imu_x1"][0][:, -1]  # rpy (0, +90 deg, 0): local x points to world -z
    np.testing.assert_allclose(side, [-G, 0, 0], atol=2e-3)
    for name in out:  # gyro at rest (the contact still settles by ~2e-5 rad/s)
        np.testing.assert_allclose(out[name][1][:, -1], 0.0, atol=1e-4)
        np.testing.assert_array_equal(out[name][2], 0.0)  # ideal: no bias


def test_mpu6050_noise_bias_and_quantization_statistics():
    cube, out, _, _ = rig(duration=5.0, logged=["imu_z1"])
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
    _, b, _, _ = rig(duration=0.2, seed=7, logged=["imu_z1"])
    _, c, _, _ = rig(duration=0.2, seed=8, logged=["imu_z1"])
    np.testing.assert_array_equal(a["imu_z1"][1], b["imu_z1"][1])
    assert not np.array_equal(a["imu_z1"][1], c["imu_z1"][1])
    # The error laws on one board or one LawSystem each: the same samples, bit for bit.
    _, d, _, _ = rig(duration=0.2, seed=7, form="laws")
    for name in a:
        for k in range(3):
            np.testing.assert_array_equal(a[name][k], d[name][k])


def test_scale_error_and_saturation():
    """A gyro with +5 % scale error and a 50 deg/s range on a wheel-less spin test:
    cube1d on its hinge released from 30 deg falls fast enough to saturate it."""
    gyro = AxisErrors(scale_error=[0.05, 0.05, 0.05], full_scale=math.radians(50))
    cfg = ImuConfig(rate=200.0, gyro=gyro, accel=AxisErrors())
    cube, _, gyr, states = imu_law_rig("cube1d", "hinge", "upright", cfg, duration=1.0, tilt=0.05)
    # the hinge axis is body x and the IMU's axes are the body's
    w_true = seen_by_sensor(states, gyr.shape[1])[cube.plant.num_positions() + cube.pivot_joint.velocity_start()]
    unsat = np.abs(w_true) < math.radians(40)
    np.testing.assert_allclose(gyr[0, unsat][1:], 1.05 * w_true[unsat][1:], atol=1e-9)
    assert np.max(np.abs(gyr[0])) == pytest.approx(math.radians(50))
    assert np.max(np.abs(w_true)) > math.radians(60)


@pytest.mark.parametrize("form", ["board", "laws"])
def test_encoder_quantizes_and_differences(form):
    enc = EncoderSpec(counts_per_rev=48, rate=200.0, velocity="difference")
    torque = [0.05]
    cube, _, (angle, speed), states = rig("cube1d", "hinge", "lying", torque=torque, duration=1.0,
                                          encoder=enc, form=form)
    step = 2 * math.pi / 48
    a = angle.data()[0]
    np.testing.assert_allclose(a / step, np.round(a / step), atol=1e-9)
    true = seen_by_sensor(states, len(a))[cube.wheel_joints[0].position_start()]
    assert np.all(true[1:] - a[1:] >= -1e-12)
    assert np.all(true[1:] - a[1:] < step + 1e-12)
    assert a[-1] > 10 * step  # the wheel turned through many counts
    s = speed.data()[0]
    np.testing.assert_allclose(s[1:], np.diff(a) / (1 / 200.0), atol=1e-9)


def test_encoder_driver_mode_has_the_configured_noise():
    enc = EncoderSpec(counts_per_rev=48, rate=200.0, velocity="driver", speed_noise=0.5)
    cube, _, (angle, speed), states = rig("cube1d", "hinge", "lying", duration=2.0, encoder=enc)
    assert np.std(speed.data()[0][1:]) == pytest.approx(0.5, rel=0.15)


def test_encoder_law_floors_to_counts_and_differences_over_one_period():
    """The law alone: floor quantization (never above the true angle), the first sample
    at Initialize with zero speed, then counts differenced over the period."""
    law = Encoder(1, EncoderSpec(counts_per_rev=48, rate=200.0, velocity="difference"))
    step = 2 * math.pi / 48
    x = law.initialize(law.initial_state(), {"wheel_state": np.array([2.5 * step, 7.0]),
                                              "noise": np.zeros(1)}, 0.0)
    np.testing.assert_allclose(x, [2 * step, 0.0], atol=1e-15)
    x = law.update(x, {"wheel_state": np.array([5.99 * step, 7.0]), "noise": np.zeros(1)}, 0.005)
    np.testing.assert_allclose(law.output(x, {}, 0.005), [[5 * step], [3 * step / 0.005]], rtol=1e-12)
    x = law.update(x, {"wheel_state": np.array([-0.01 * step, 0.0]), "noise": np.zeros(1)}, 0.01)
    assert law.output(x, {}, 0.01)[0][0] == pytest.approx(-step)


@pytest.mark.parametrize("xyz", [[0.2, 0.05, 0.05], [-0.01, 0.05, 0.05]])
def test_imu_outside_the_body_is_rejected(xyz):
    spec = load_robot("cubli_usp")
    spec.imus = [ImuMount(name="bad", xyz=xyz, rpy=[0, 0, 0])]
    with pytest.raises(SensorConfigError,
                       match=r"imu 'bad'.xyz " + re.escape(str(xyz)) + r" lies outside the body"):
        make_station(spec, StationConfig(plant=PlantConfig(pivot="ball")))


@pytest.mark.parametrize("rate", [0.0, -200.0])
def test_non_positive_rate_is_rejected(rate):
    with pytest.raises(LawError, match=rf"imu 'imu'\.rate: {rate!r} must be a positive rate"):
        ImuErrors([ImuConfig(rate=rate)], ["imu"], name="imu_errors")
    # The same through the station, for a spec IMU at that rate: the message names it.
    spec = load_robot("cubli_usp")
    spec.imus[0].rate = rate
    name = spec.imus[0].name
    with pytest.raises(LawError, match=rf"imu '{name}'\.rate: {rate!r} must be a positive rate"):
        make_station(spec, StationConfig(plant=PlantConfig(pivot="ball")))
