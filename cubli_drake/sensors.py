"""IMU and wheel-encoder models wired to a cube plant.

IMU = Drake's ``Accelerometer`` and ``Gyroscope`` (ideal, in the sensor frame S) followed
by ``ImuErrorModel``, a discrete system sampled at the IMU rate that adds the errors of a
MEMS part: white noise (given as a density), constant bias, bias random walk, scale error,
saturation and quantization.  The noise comes from Drake ``RandomSource`` systems, so a
simulation is reproducible from ``diagram.SetRandomContext(context, RandomGenerator(seed))``.

Sign convention (tested): an accelerometer reads specific force, the acceleration of the
sensor minus gravity, in its own frame.  At rest it reads +9.81 m/s^2 along the world's
up axis (gravity's reaction from the support), e.g. (0, 0, +9.81) for a sensor whose z
axis points up.  The gyroscope reads the body's angular velocity in the sensor frame.

Defaults are the InvenSense MPU-6050 (datasheet PS-MPU-6000A-00 rev. 3.4, section 6.1-6.2),
the IMU of papers 000 and 001, at full-scale ranges that a jumping cube needs:
  gyro:  +-2000 deg/s (FS_SEL = 3), 16.4 LSB/(deg/s), rate noise 0.005 deg/s/sqrt(Hz),
         zero-rate output tolerance +-20 deg/s, sensitivity tolerance +-3 %;
  accel: +-4 g (AFS_SEL = 1), 8192 LSB/g, noise 400 ug/sqrt(Hz),
         zero-g tolerance +-50 mg (x, y) and +-80 mg (z), sensitivity tolerance +-3 %.
The default gyro bias lies inside the ZRO tolerance and is what the estimators must
find.  The default accelerometer bias is a residual after the one-time calibration every
balancing cube needs (a few mg): the raw +-50 mg tolerance would tilt any single-IMU
estimate by bias / g (50 mg = 2.9 deg), which no filter can see.  The bias random walks
are not in the datasheet and are assumed (typical of consumer MEMS parts).
"""

import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain, Multiplexer, RandomSource
from pydrake.systems.sensors import Accelerometer, Gyroscope

from .plant import CubePlant
from .robots import EncoderSpec, ImuMount, validate_encoder

DEG = math.pi / 180.0
G0 = 9.80665  # m/s^2 per g, for datasheet units


class SensorConfigError(ValueError):
    """A sensor option is invalid; the message names the option and the value."""


@dataclass
class AxisErrors:
    """Error model of one 3-axis sensor (all SI: rad/s for a gyro, m/s^2 for an accel)."""

    noise_density: float = 0.0  # white noise [unit / sqrt(Hz)]
    bias: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # [unit]
    bias_random_walk: float = 0.0  # [unit / s / sqrt(Hz)] = [unit / sqrt(s)] per sqrt(s)
    scale_error: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # fraction
    full_scale: float = math.inf  # saturation at +-full_scale [unit]
    lsb: float = 0.0  # quantization step [unit]; 0 = none


def mpu6050_gyro() -> AxisErrors:
    return AxisErrors(
        noise_density=0.005 * DEG,  # 8.73e-5 rad/s/sqrt(Hz)
        bias=[0.5 * DEG, -0.3 * DEG, 0.2 * DEG],  # within the +-20 deg/s ZRO tolerance
        bias_random_walk=1e-5,  # rad/s/sqrt(s), assumed
        scale_error=[0.0, 0.0, 0.0],
        full_scale=2000 * DEG,
        lsb=DEG / 16.4,
    )


def mpu6050_accel() -> AxisErrors:
    return AxisErrors(
        noise_density=400e-6 * G0,  # 3.92e-3 m/s^2/sqrt(Hz)
        # residual after calibration (raw tolerance +-50 mg x, y; +-80 mg z): 0.2 deg of tilt
        bias=[0.003 * G0, -0.002 * G0, 0.004 * G0],
        bias_random_walk=1e-4,  # m/s^2/sqrt(s), assumed
        scale_error=[0.0, 0.0, 0.0],
        full_scale=4 * G0,
        lsb=G0 / 8192,
    )


@dataclass
class ImuConfig:
    """One IMU's sampling and errors.  ``ideal()`` turns every error off."""

    rate: float = 200.0  # Hz; paper 000 section 3.4
    gyro: AxisErrors = field(default_factory=mpu6050_gyro)
    accel: AxisErrors = field(default_factory=mpu6050_accel)

    @staticmethod
    def ideal(rate: float = 200.0) -> "ImuConfig":
        return ImuConfig(rate=rate, gyro=AxisErrors(), accel=AxisErrors())

    def validate(self, where: str = "imu") -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise SensorConfigError(f"{where}.rate: {self.rate!r} must be a positive rate in Hz")
        for kind in ("gyro", "accel"):
            e = getattr(self, kind)
            for name in ("noise_density", "bias_random_walk", "lsb"):
                v = getattr(e, name)
                if not (math.isfinite(v) and v >= 0):
                    raise SensorConfigError(f"{where}.{kind}.{name}: {v!r} must be >= 0")
            if not e.full_scale > 0:
                raise SensorConfigError(f"{where}.{kind}.full_scale: {e.full_scale!r} must be > 0")
            for name in ("bias", "scale_error"):
                if len(getattr(e, name)) != 3:
                    raise SensorConfigError(f"{where}.{kind}.{name}: needs 3 numbers")


class ImuErrorModel(LeafSystem):
    """Samples ideal accelerometer and gyroscope signals and adds a MEMS part's errors.

    One system serves N IMUs sampled at the same rate (one Python update per sample for
    all of them: six separate models cost six callbacks per tick; benchmarks/).
    Input ports: ``accel_true``, ``gyro_true`` (sensor frame), ``noise`` (12 independent
    unit Gaussians: white accel, white gyro, accel bias walk, gyro bias walk).
    Output ports: ``accel``, ``gyro`` (the held measurements) and ``bias`` (the true
    accel and gyro biases, 6, for scoring estimators).  With N > 1 every port name ends
    in ``_i`` (``accel_true_0`` ...), ``noise`` has 12 N entries, IMU by IMU, and
    ``accel_stacked`` / ``gyro_stacked`` (3 N) give all N readings at once.

    Discrete noise: a white density N sampled every T has standard deviation N / sqrt(T);
    a bias random walk of density K moves by K sqrt(T) per sample.
    """

    def __init__(self, config: "ImuConfig | Sequence[ImuConfig]"):
        super().__init__()
        configs = [config] if isinstance(config, ImuConfig) else list(config)
        if not configs:
            raise SensorConfigError("ImuErrorModel needs at least one ImuConfig")
        for i, c in enumerate(configs):
            c.validate(f"imu[{i}]")
        rates = {c.rate for c in configs}
        if len(rates) != 1:
            raise SensorConfigError(f"one ImuErrorModel samples at one rate; got {sorted(rates)} Hz")
        self._configs = configs
        self._config = configs[0]
        n = self._n = len(configs)
        self._period = 1.0 / configs[0].rate
        suffix = (lambda i: "") if n == 1 else (lambda i: f"_{i}")
        self._accel_in = [self.DeclareVectorInputPort(f"accel_true{suffix(i)}", 3) for i in range(n)]
        self._gyro_in = [self.DeclareVectorInputPort(f"gyro_true{suffix(i)}", 3) for i in range(n)]
        self._noise_in = self.DeclareVectorInputPort("noise", 12 * n)
        # State, IMU by IMU: [measurement (accel 3, gyro 3), bias (accel 3, gyro 3)].
        self._x0 = np.concatenate([np.concatenate([np.zeros(6), c.accel.bias, c.gyro.bias]) for c in configs])
        self._state = self.DeclareDiscreteState(self._x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        # The first sample exists at t = 0, so nobody reads an all-zero accelerometer.
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        xd = {self.xd_ticket()}
        for i in range(n):
            for name, lo, size in (("accel", 0, 3), ("gyro", 3, 3), ("bias", 6, 6)):
                k = 12 * i + lo
                self.DeclareVectorOutputPort(
                    f"{name}{suffix(i)}", size,
                    lambda c, o, k=k, size=size: o.SetFromVector(c.get_discrete_state(self._state).value()[k:k + size]),
                    prerequisites_of_calc=xd)
        if n > 1:  # all accelerometers, all gyros, stacked: one port read for N sensors
            acc = np.concatenate([np.arange(12 * i, 12 * i + 3) for i in range(n)])
            self.DeclareVectorOutputPort(
                "accel_stacked", 3 * n,
                lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[acc]),
                prerequisites_of_calc=xd)
            self.DeclareVectorOutputPort(
                "gyro_stacked", 3 * n,
                lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[acc + 3]),
                prerequisites_of_calc=xd)
        sqrt_T = math.sqrt(self._period)

        def per_axis(f):
            return np.concatenate([[f(c.accel)] * 3 + [f(c.gyro)] * 3 for c in configs])

        self._white = per_axis(lambda e: e.noise_density) / sqrt_T
        self._walk = per_axis(lambda e: e.bias_random_walk) * sqrt_T
        self._scale = 1.0 + np.concatenate([list(c.accel.scale_error) + list(c.gyro.scale_error) for c in configs])
        self._full = per_axis(lambda e: e.full_scale)
        self._lsb = per_axis(lambda e: e.lsb)
        self._quantized = (self._lsb > 0) if np.any(self._lsb > 0) else None
        # Index maps between the state layout (12 per IMU) and the measurement (6 per IMU).
        self._meas = np.concatenate([np.arange(12 * i, 12 * i + 6) for i in range(n)])
        self._bias = self._meas + 6
        self._white_noise = self._meas  # the noise vector has the same 12-per-IMU layout
        self._walk_noise = self._bias

    @property
    def period(self) -> float:
        return self._period

    @property
    def num_imus(self) -> int:
        return self._n

    def error_coefficients(self):
        """Per axis, 6 per IMU (accel x y z, gyro x y z): the white-noise standard
        deviation per sample, the bias step per unit Gaussian, 1 + scale error, the full
        scale and the quantization step (0: none)."""
        return self._white, self._walk, self._scale, self._full, self._lsb

    def initial_state(self) -> np.ndarray:
        """The discrete state before the first sample: IMU by IMU, 6 zero readings, then
        the accel and gyro biases."""
        return self._x0.copy()

    def _measure(self, context, bias, noise):
        true = np.concatenate([v for a, g in zip(self._accel_in, self._gyro_in)
                               for v in (a.Eval(context), g.Eval(context))])
        m = self._scale * true + bias + self._white * noise[self._white_noise]
        m = np.minimum(np.maximum(m, -self._full), self._full)
        if self._quantized is not None:
            q = self._quantized
            m[q] = np.round(m[q] / self._lsb[q]) * self._lsb[q]
        return m

    def _write(self, discrete_state, m, bias):
        x = np.empty(12 * self._n)
        x[self._meas] = m
        x[self._bias] = bias
        discrete_state.set_value(self._state, x)

    def _initialize(self, context, discrete_state):
        bias = context.get_discrete_state(self._state).value()[self._bias]
        self._write(discrete_state, self._measure(context, bias, np.zeros(12 * self._n)), bias)

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value()
        noise = self._noise_in.Eval(context)
        bias = x[self._bias] + self._walk * noise[self._walk_noise]
        self._write(discrete_state, self._measure(context, bias, noise), bias)


@dataclass
class ImuHandles:
    """What ``add_imu`` made: the measurement ports and the sensor's pose on the body."""

    name: str
    X_BS: RigidTransform
    accel: object  # OutputPort, sensor frame, m/s^2
    gyro: object  # OutputPort, sensor frame, rad/s
    bias: object  # OutputPort, the true biases (accel 3, gyro 3)
    error_model: "ImuErrorModel"  # or its compiled twin (``twin_of`` is the Python model)
    rate: float


def mount_pose(mount: ImuMount) -> RigidTransform:
    return RigidTransform(RollPitchYaw(mount.rpy), np.asarray(mount.xyz, float))


def add_imu(
    builder: DiagramBuilder,
    cube: CubePlant,
    mount: ImuMount,
    config: Optional[ImuConfig] = None,
) -> ImuHandles:
    """Add one IMU at ``mount`` (pose on the cube body) sampled at ``config.rate``."""
    return add_imus(builder, cube, [mount], [config])[0]


def add_ideal_imu(builder: DiagramBuilder, cube: CubePlant, mount: ImuMount, rate: float):
    """One IMU's ideal sensors and noise: Drake's Accelerometer and Gyroscope at
    ``mount``, wired to the plant, and the RandomSource of 12 unit Gaussians sampled at
    ``rate`` that an ``ImuErrorModel`` reads.  Returns (X_BS, accelerometer, gyroscope,
    noise source)."""
    plant = cube.plant
    X_BS = mount_pose(mount)
    accel = builder.AddSystem(Accelerometer(cube.body, X_BS, plant.gravity_field().gravity_vector()))
    accel.set_name(f"{mount.name}_accelerometer")
    gyro = builder.AddSystem(Gyroscope(cube.body, X_BS))
    gyro.set_name(f"{mount.name}_gyroscope")
    builder.Connect(plant.get_body_poses_output_port(), accel.get_body_poses_input_port())
    builder.Connect(plant.get_body_spatial_velocities_output_port(), accel.get_body_velocities_input_port())
    builder.Connect(plant.get_body_spatial_accelerations_output_port(), accel.get_body_accelerations_input_port())
    builder.Connect(plant.get_body_poses_output_port(), gyro.get_body_poses_input_port())
    builder.Connect(plant.get_body_spatial_velocities_output_port(), gyro.get_body_velocities_input_port())
    noise = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, 12, 1.0 / rate))
    noise.set_name(f"{mount.name}_noise")
    return X_BS, accel, gyro, noise


def add_imus(
    builder: DiagramBuilder,
    cube: CubePlant,
    mounts: Sequence[ImuMount],
    configs: Optional[Sequence[Optional[ImuConfig]]] = None,
    compiled: bool = False,
) -> List[ImuHandles]:
    """Add IMUs at ``mounts``; those sampled at the same rate share one error model.

    Each IMU keeps its own Drake Accelerometer, Gyroscope and RandomSource (so a seed
    gives the same noise however they are grouped); a Multiplexer feeds the noise to
    the shared model.  ``compiled``: an error model serving one IMU runs as its C++
    twin (``cubli_drake.compiled.sensors``; ``ImuHandles.error_model`` is then that
    block, with the Python model as its ``twin_of``); one serving several stays Python.
    """
    configs = list(configs) if configs is not None else [None] * len(mounts)
    if len(configs) != len(mounts):
        raise SensorConfigError(f"add_imus: {len(mounts)} mounts but {len(configs)} configs")
    configs = [c or ImuConfig(rate=m.rate) for m, c in zip(mounts, configs)]
    side = cube.robot.cube_side
    ideal = []
    for mount, config in zip(mounts, configs):
        config.validate(f"imu '{mount.name}'")
        if any(not (0.0 <= c <= side) for c in mount.xyz):
            raise SensorConfigError(
                f"imu '{mount.name}'.xyz {list(mount.xyz)} lies outside the body [0, {side}]^3"
            )
        ideal.append(add_ideal_imu(builder, cube, mount, config.rate))
    handles: List[Optional[ImuHandles]] = [None] * len(mounts)
    for rate in dict.fromkeys(c.rate for c in configs):
        group = [i for i, c in enumerate(configs) if c.rate == rate]
        errors = ImuErrorModel([configs[i] for i in group])
        errors.set_name(f"{mounts[group[0]].name}_errors" if len(group) == 1
                        else f"imu_errors_{int(rate) if float(rate).is_integer() else rate}hz")
        # One IMU: the twin's tick is 2.3x cheaper.  Several: numpy does their 6N axes in
        # one vector operation and the twin's Environment of 18N inputs costs as much
        # (benchmarks/compiled_blocks.py: 30.8 against 32.5 us per tick for six), so
        # such a model stays Python.
        if compiled and len(group) == 1:
            from .compiled.sensors import add_compiled_imu_errors

            errors = add_compiled_imu_errors(builder, errors)
        else:
            builder.AddSystem(errors)
        sfx = (lambda k: "") if len(group) == 1 else (lambda k: f"_{k}")
        if len(group) == 1:
            builder.Connect(ideal[group[0]][3].get_output_port(), errors.GetInputPort("noise"))
        else:
            mux = builder.AddSystem(Multiplexer([12] * len(group)))
            mux.set_name(errors.get_name() + "_noise")
            for k, i in enumerate(group):
                builder.Connect(ideal[i][3].get_output_port(), mux.get_input_port(k))
            builder.Connect(mux.get_output_port(), errors.GetInputPort("noise"))
        for k, i in enumerate(group):
            X_BS, accel, gyro, _ = ideal[i]
            builder.Connect(accel.get_measurement_output_port(), errors.GetInputPort(f"accel_true{sfx(k)}"))
            builder.Connect(gyro.get_measurement_output_port(), errors.GetInputPort(f"gyro_true{sfx(k)}"))
            handles[i] = ImuHandles(
                name=mounts[i].name,
                X_BS=X_BS,
                accel=errors.GetOutputPort(f"accel{sfx(k)}"),
                gyro=errors.GetOutputPort(f"gyro{sfx(k)}"),
                bias=errors.GetOutputPort(f"bias{sfx(k)}"),
                error_model=errors,
                rate=rate,
            )
    return handles


# ----------------------------------------------------------------------------- encoder


# The encoder's configuration is hardware, so it lives in the robot spec.
EncoderConfig = EncoderSpec


class WheelEncoder(LeafSystem):
    """Quantized wheel angles and a wheel-speed signal, sampled at ``config.rate``.

    Input ``wheel_state``: [angles (n); speeds (n)] relative to the body; input ``noise``
    (n unit Gaussians, driver mode).  Outputs ``angle`` (n, quantized to 2 pi / counts)
    and ``speed`` (n).
    """

    def __init__(self, num_wheels: int, config: EncoderConfig):
        super().__init__()
        validate_encoder(config, "encoder")
        self._n = num_wheels
        self._config = config
        self._period = 1.0 / config.rate
        self._step = 2 * math.pi / config.counts_per_rev
        self._state_in = self.DeclareVectorInputPort("wheel_state", 2 * num_wheels)
        self._noise_in = self.DeclareVectorInputPort("noise", num_wheels)
        self._x = self.DeclareDiscreteState(2 * num_wheels)  # [angle; speed]
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        n = num_wheels
        self.DeclareVectorOutputPort("angle", n, lambda c, o: o.SetFromVector(c.get_discrete_state(self._x).value()[:n]), prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("speed", n, lambda c, o: o.SetFromVector(c.get_discrete_state(self._x).value()[n:]), prerequisites_of_calc={self.xd_ticket()})

    @property
    def num_wheels(self) -> int:
        return self._n

    @property
    def period(self) -> float:
        return self._period

    @property
    def step(self) -> float:
        """The angle quantum 2 pi / counts [rad]."""
        return self._step

    @property
    def config(self) -> EncoderConfig:
        return self._config

    def _quantize(self, angle):
        return np.floor(angle / self._step) * self._step

    def _initialize(self, context, discrete_state):
        x = self._state_in.Eval(context)
        discrete_state.set_value(self._x, np.concatenate([self._quantize(x[: self._n]), np.zeros(self._n)]))

    def _update(self, context, discrete_state):
        x = self._state_in.Eval(context)
        prev = context.get_discrete_state(self._x).value()
        angle = self._quantize(x[: self._n])
        if self._config.velocity == "difference":
            speed = (angle - prev[: self._n]) / self._period
        else:
            speed = x[self._n:] + self._config.speed_noise * self._noise_in.Eval(context)
        discrete_state.set_value(self._x, np.concatenate([angle, speed]))


@dataclass
class EncoderHandles:
    angle: object
    speed: object
    system: "WheelEncoder"  # or its compiled twin


def add_wheel_encoders(
    builder: DiagramBuilder, cube: CubePlant, config: Optional[EncoderConfig] = None,
    compiled: bool = False,
) -> EncoderHandles:
    """Encoders on every wheel of ``cube``, reading the plant's state through a selector.
    ``compiled``: the encoder runs as its C++ twin (``cubli_drake.compiled.sensors``)."""
    config = config or cube.robot.encoder
    plant = cube.plant
    n = len(cube.wheel_joints)
    nq, nv = plant.num_positions(), plant.num_velocities()
    select = np.zeros((2 * n, nq + nv))
    for i, joint in enumerate(cube.wheel_joints):
        select[i, joint.position_start()] = 1.0
        select[n + i, nq + joint.velocity_start()] = 1.0
    selector = builder.AddSystem(MatrixGain(select))
    selector.set_name("wheel_state_selector")
    builder.Connect(plant.get_state_output_port(), selector.get_input_port())
    encoder = WheelEncoder(n, config)
    encoder.set_name("wheel_encoders")
    if compiled:
        from .compiled.sensors import add_compiled_encoder

        encoder = add_compiled_encoder(builder, encoder)
    else:
        builder.AddSystem(encoder)
    noise = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, n, 1.0 / config.rate))
    noise.set_name("wheel_encoder_noise")
    builder.Connect(selector.get_output_port(), encoder.GetInputPort("wheel_state"))
    builder.Connect(noise.get_output_port(), encoder.GetInputPort("noise"))
    return EncoderHandles(encoder.GetOutputPort("angle"), encoder.GetOutputPort("speed"), encoder)
