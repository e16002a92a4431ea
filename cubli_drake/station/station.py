"""The station: the robot's hardware as one Diagram with named ports.

In the manner of the manipulation course's ``MakeHardwareStation``: everything that is
the robot and its world (the MultibodyPlant, with a SceneGraph where the run needs one
(``PlantConfig.scene_graph``), the motors and drivers, the brake pads, the IMUs and
encoders with their error models, the disturbances and the hand that holds it at the
start) is inside; estimators, controllers and supervisors connect outside, to its
ports:

inputs
    ``wheel_torque_command`` (n) [N m]: to the motor drivers (the plant's actuation
    directly with ``motor: false``);
    ``brake_command`` (one per brake in the spec; > 0.5 engages), when there are brakes;
    ``disturbance_torque`` (3) [N m, world frame, on the body], with
    ``StationConfig.push_input``: added to the disturbance windows.
outputs
    ``plant_state`` ([q; v]); ``wheel_torque`` (n, the torque on the wheel joints);
    ``motor_current`` (n, A, with ``StationConfig.motor_current``, where the motor model
    knows it); ``brake_engaged`` (per brake); for each IMU ``<name>.accel``,
    ``<name>.gyro`` (its samples, sensor frame) and ``<name>.bias`` (its true biases);
    ``imus.accel`` and ``imus.gyro`` (all IMUs stacked); ``encoder.angle``,
    ``encoder.speed``; ``query_object`` (SceneGraph's, for visualizers; only where the
    plant has geometry, ``PlantConfig.scene_graph``).

The sensor error laws and the brake servos run as laws (``cubli_drake.laws``) on the
station's own board, or one LeafSystem each (``form="laws"``), and so do the faults
(``StationConfig.faults``, ``cubli_drake.laws.faults``): a sensor fault between the
sensor's error law and its sample port, a motor fault between ``wheel_torque_command``
and the drive, a brake fault between ``brake_command`` and the servos.  Every force on the
plant is Drake C++ (no Python runs at every plant step): the drive, the disturbance
windows and the hand.  The drive is one Multiplexer (``drive.DriveInputs``: the torque
command, the brakes' engaged flags, the plant state) read by one SymbolicVectorSystem
for the motors' torques (onto the actuation) and, with brakes, one for the pads' torque
(onto the applied generalized forces: a pad is not the motor, its torque must not pass
the actuation's effort limits).  Build it with ``make_station(spec, config)``.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Multiplexer,
    PassThrough,
    TrajectoryAffineSystem,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from ..laws.brake import BrakeConfig, BrakeServo, lock_gain, pad_torque, slip_speed
from ..laws.encoder import Encoder
from ..laws.faults import SignalFault, windows_on
from ..laws.imu import ImuConfig, ImuErrors
from ..model.plant import CubePlant, PlantConfig, add_cube_plant, mass_properties
from ..model.robot import RobotSpec
from ..systems.wiring import Wiring, build_wiring, exported_input
from .drive import DriveInputs, make_motor, motor_law
from .sensors import add_ideal_imu, add_wheel_state_selector

DISTURBANCE_TARGETS = ("body", "motors")


class StationError(ValueError):
    """The station cannot be built as configured; the message names the option."""


@dataclass
class Disturbance:
    """A torque from ``start`` for ``duration`` seconds: on the body [N m, world frame]
    (``applied_to: body``) or added on each wheel's motor [N m] (``applied_to: motors``,
    as paper 003 Exp. 3 applies its disturbance "on the x and y motors")."""

    start: float = 1.0
    duration: float = 0.01
    torque: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    applied_to: str = "body"


@dataclass
class HandHold:
    """A hand holding the pivot joint at the initial pose until ``until`` seconds: the
    plant's gravity at that pose cancelled, plus a stiff PD (natural frequency 50 rad/s,
    damping ratio 1 for a 0.02 kg m^2 body) on the pivot's generalized coordinates against
    anything else."""

    until: float = 0.0
    stiffness: float = 50.0
    damping: float = 2.0


@dataclass
class HingeRocking:
    """A prescribed motion on the hinge: a generalized force that makes it follow
    theta(t) = A sin(2 pi f (t - start)) about upright (zero before ``start``), to test
    estimators under fast motion."""

    amplitude_deg: float = 20.0
    frequency_hz: float = 2.0
    omega: float = 60.0  # rad/s, natural frequency of the tracking (damping ratio 1)
    start: float = 0.0


class HingeRocker(LeafSystem):
    """``HingeRocking``'s force: tau = I (theta_ref'' + k_d e' + k_p e) - tau_gravity on the
    hinge, I the robot's moment about the axle (the plant's mass properties), the plant's
    own gravity generalized force cancelled.  Output ``generalized_force`` (nv).  A
    Python system read at every plant step: for experiments, not for the default diagram."""

    def __init__(self, cube: CubePlant, rocking: HingeRocking):
        super().__init__()
        plant = cube.plant
        nq, nv = plant.num_positions(), plant.num_velocities()
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()
        self._state = self.DeclareVectorInputPort("state", nq + nv)
        j = cube.pivot_joint
        self._nq, self._nv, self._qi, self._vi = nq, nv, j.position_start(), j.velocity_start()
        self._I = float(mass_properties(cube.robot).I_O[0, 0])
        self._A = math.radians(rocking.amplitude_deg)
        self._w = 2 * math.pi * rocking.frequency_hz
        self._kp, self._kd = rocking.omega ** 2, 2 * rocking.omega
        self._start = rocking.start
        self.DeclareVectorOutputPort("generalized_force", nv, self._calc)

    def _calc(self, context, out):
        x = self._state.Eval(context)
        t = context.get_time() - self._start
        on = 1.0 if t >= 0.0 else 0.0  # held at zero before the start
        ref = on * self._A * math.sin(self._w * t)
        ref_d = on * self._A * self._w * math.cos(self._w * t)
        ref_dd = -on * self._A * self._w ** 2 * math.sin(self._w * t)
        e = ref - x[self._qi]
        e_d = ref_d - x[self._nq + self._vi]
        self._plant.SetPositions(self._scratch, x[: self._nq])
        gravity = self._plant.CalcGravityGeneralizedForces(self._scratch)
        tau = np.zeros(self._nv)
        tau[self._vi] = self._I * (ref_dd + self._kd * e_d + self._kp * e) - gravity[self._vi]
        out.SetFromVector(tau)


@dataclass
class StationConfig:
    """What the station holds besides the robot."""

    plant: PlantConfig = field(default_factory=PlantConfig)
    motor: bool = True  # the motor and driver model (else the command is the actuation)
    motor_current: bool = False  # export motor_current (one more SymbolicVectorSystem)
    imus: bool = True  # the spec's IMUs with their error laws
    imu_noise: bool = True  # the IMUs' errors (imu_config's), or ideal sampled sensors
    imu_config: Optional[ImuConfig] = None  # the errors of every IMU; None: MPU-6050's
    encoders: bool = True
    brakes: bool = True  # the spec's brake pads (their servo laws and torque)
    brake: BrakeConfig = field(default_factory=BrakeConfig)
    disturbances: List[Disturbance] = field(default_factory=list)
    # An input ``disturbance_torque`` (3, world frame, on the body), added to the
    # disturbance windows: a live push (``cubli-drake play``).
    push_input: bool = False
    hold: HandHold = field(default_factory=HandHold)
    rocking: Optional[HingeRocking] = None  # a prescribed hinge motion (experiments)
    # The plant state the hand holds (the run's initial state); required for a hold.
    initial_state: Optional[np.ndarray] = None
    period: float = 0.005  # the brake servos' tick [s] (the controller period)
    # Faults (cubli_drake.laws.faults: ImuDropout, ..., BrakeFails), each a SignalFault
    # law where it acts: on a sensor's samples, the motors' command, the brakes' command.
    faults: List[object] = field(default_factory=list)


@dataclass
class Station:
    """What ``make_station`` built: the Diagram and handles to its parts."""

    diagram: object
    cube: CubePlant
    config: StationConfig
    wiring: Wiring  # the station's own laws (sensor errors, brake servos)
    imu_names: List[str] = field(default_factory=list)
    imu_poses: Dict[str, object] = field(default_factory=dict)  # name -> X_BS
    brake_joints: List[str] = field(default_factory=list)
    lock_gain: Optional[List[float]] = None  # the ideal pads' damping [N m s/rad]

    def GetInputPort(self, name):
        return self.diagram.GetInputPort(name)

    def GetOutputPort(self, name):
        if name == "query_object" and not self.cube.has_scene_graph:
            raise StationError(
                f"query_object: the station's plant has no SceneGraph (plant.scene_graph "
                f"{self.cube.config.scene_graph!r} on pivot {self.cube.config.pivot!r}); set "
                "plant.scene_graph: true, or build the scenario with a visualizer")
        return self.diagram.GetOutputPort(name)

    def HasOutputPort(self, name) -> bool:
        return self.diagram.HasOutputPort(name)

    @property
    def num_brakes(self) -> int:
        return len(self.brake_joints)


def body_torque_map(cube: CubePlant) -> np.ndarray:
    """The (nv x 3) map from a torque on the body [N m, world frame] to the plant's
    generalized forces: on the hinge its component along the axle (world x); on the ball
    pivot the joint's velocities are the world angular velocity, so the torque is its
    generalized force; on the free pivot the floating body's first three velocities are
    the world angular velocity, likewise."""
    nv = cube.plant.num_velocities()
    pivot = cube.config.pivot
    if pivot == "hinge":
        rows, axes = [cube.pivot_joint.velocity_start()], np.array([[1.0, 0.0, 0.0]])
    else:
        s = (cube.pivot_joint.velocity_start() if pivot == "ball"
             else cube.body.floating_velocities_start_in_v())
        rows, axes = [s, s + 1, s + 2], np.eye(3)
    M = np.zeros((nv, 3))
    M[rows] = axes
    return M


def _push_input(builder, cube: CubePlant):
    """The ``disturbance_torque`` input (3, a torque on the body [N m, world frame]) as
    plant generalized forces: a C++ MatrixGain of ``body_torque_map``, the same map as the
    ``body`` disturbance windows."""
    from pydrake.systems.primitives import MatrixGain

    gain = builder.AddSystem(MatrixGain(body_torque_map(cube)))
    gain.set_name("disturbance_torque")
    builder.ExportInput(gain.get_input_port(), "disturbance_torque")
    return gain.get_output_port()


def _disturbance_source(builder, cube: CubePlant, windows: List[Disturbance]):
    """The disturbance windows as plant generalized forces from a C++ TrajectorySource (a
    zero-order-hold piecewise polynomial).  ``body``: hinge, the component along the axle
    (world x); ball, the joint's velocities are the world angular velocity, so the torque
    is its generalized force; free, the floating body's first three velocities are the
    world angular velocity, likewise (``body_torque_map``).  ``motors``: the wheel gets
    +tau, the body -tau."""
    nv = cube.plant.num_velocities()
    body = body_torque_map(cube)
    wheel_v = [j.velocity_start() for j in cube.wheel_joints]

    def force(d):
        f = np.zeros(nv)
        torque = np.asarray(d.torque, float)
        if d.applied_to == "motors":
            for v, tau in zip(wheel_v, torque):
                f[v] += tau
        else:
            f += body @ torque
        return f

    # Breakpoints at every window edge; the force on each interval is the sum of the
    # windows covering it.
    edges = sorted({0.0} | {d.start for d in windows} | {d.start + d.duration for d in windows})
    values = []
    for t0 in edges:
        f = np.zeros(nv)
        for d in windows:
            if d.start <= t0 < d.start + d.duration:
                f += force(d)
        values.append(f)
    times = edges + [edges[-1] + 1.0]
    values.append(np.zeros(nv))
    traj = PiecewisePolynomial.ZeroOrderHold(times, np.column_stack(values))
    src = builder.AddSystem(TrajectorySource(traj, 0, True))  # holds the last value after
    src.set_name("disturbance")
    return src.get_output_port()


def _hand_hold(builder, cube: CubePlant, hold: HandHold, x0: np.ndarray):
    """The hand as C++ systems: f = -tau_g(q0) - k_p (q - q0) - k_d v on the pivot's
    coordinates for t < until, zero after: an Adder forms x - [q0; 0] and a
    TrajectoryAffineSystem applies the gain D(t) and the offset y0(t) = -tau_g(q0) (both
    zero from ``until`` on).  The offset is the plant's own gravity generalized force at
    the held pose, so the pose is an exact equilibrium of the held plant: the hand keeps
    the initial tilt, with no sag."""
    plant = cube.plant
    nq, nv = plant.num_positions(), plant.num_velocities()
    j = cube.pivot_joint
    q_idx = list(range(j.position_start(), j.position_start() + j.num_positions()))
    v_idx = list(range(j.velocity_start(), j.velocity_start() + j.num_velocities()))
    offset = np.zeros(nq + nv)
    offset[q_idx] = -np.asarray(x0, float)[q_idx]
    const = builder.AddSystem(ConstantVectorSource(offset))
    const.set_name("hand_hold_pose")
    diff = builder.AddSystem(Adder(2, nq + nv))
    diff.set_name("hand_hold_error")
    builder.Connect(plant.get_state_output_port(), diff.get_input_port(0))
    builder.Connect(const.get_output_port(), diff.get_input_port(1))
    D = np.zeros((nv, nq + nv))
    for qi, vi in zip(q_idx, v_idx):
        D[vi, qi] = -hold.stiffness
        D[vi, nq + vi] = -hold.damping
    # Gravity at the held pose, cancelled on the pivot's coordinates: at q0 and rest the
    # hand's force is exactly -tau_g(q0), so the plant's own gravity term leaves no
    # residual for the PD to balance by deflecting (without it the PD sags by
    # tau_g / k_p: 0.14 deg at paper 003 Exp. 1's 10 deg).
    pc = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(pc, np.asarray(x0, float))
    tau_g = plant.CalcGravityGeneralizedForces(pc)
    feedforward = np.zeros((nv, 1))
    feedforward[v_idx, 0] = -tau_g[v_idx]
    breaks = [0.0, hold.until, hold.until + 1.0]
    Dt = PiecewisePolynomial.ZeroOrderHold(breaks, [D, np.zeros_like(D), np.zeros_like(D)])
    y0 = PiecewisePolynomial.ZeroOrderHold(breaks, [feedforward, np.zeros_like(feedforward),
                                                    np.zeros_like(feedforward)])
    system = builder.AddSystem(TrajectoryAffineSystem(
        PiecewisePolynomial(np.zeros((0, 0))), PiecewisePolynomial(np.zeros((0, nq + nv))),
        PiecewisePolynomial(np.zeros((0, 1))), PiecewisePolynomial(np.zeros((nv, 0))),
        Dt, y0, 0.0))
    system.set_name("hand_hold")
    builder.Connect(diff.get_output_port(), system.get_input_port())
    return system.get_output_port()


def _inverse_wheel_inertia(cube: CubePlant, joint) -> float:
    """M^-1 at the wheel's velocity: the plant's inverse mass matrix (the wheel being
    symmetric about its axis, it does not depend on the pose)."""
    ctx = cube.plant.CreateDefaultContext()
    M = cube.plant.CalcMassMatrix(ctx)
    v = joint.velocity_start()
    return float(np.linalg.inv(M)[v, v])


def make_station(spec: RobotSpec, config: Optional[StationConfig] = None, form: str = "board",
                 name: str = "station") -> Station:
    """The robot's station Diagram (module docstring)."""
    if not isinstance(spec, RobotSpec):
        raise TypeError(f"make_station: spec must be a RobotSpec (load_robot), got {spec!r}")
    config = config or StationConfig()
    b = DiagramBuilder()
    cube = add_cube_plant(b, spec, config.plant)
    plant = cube.plant
    continuous = plant.time_step() == 0.0
    n = len(cube.wheel_joints)
    wiring = Wiring()
    sources: Dict[str, object] = {}
    station = Station(None, cube, config, wiring)

    # Sensors: ideal IMUs and their error laws, one law per sampling rate.
    mounts = spec.imus if config.imus else []
    ideal = []
    for mount in mounts:
        rate = mount.rate
        imu = add_ideal_imu(b, cube, mount, rate)
        ideal.append(imu)
        station.imu_names.append(mount.name)
        station.imu_poses[mount.name] = imu.X_BS
        sources[f"{mount.name}.accel_true"] = imu.accelerometer.get_measurement_output_port()
        sources[f"{mount.name}.gyro_true"] = imu.gyroscope.get_measurement_output_port()
    groups = {}
    for k, mount in enumerate(mounts):
        groups.setdefault(mount.rate, []).append(k)
    imu_outputs = {}  # imu name -> (law name, index in its law)
    for rate, members in groups.items():
        errors = config.imu_config if config.imu_config is not None else ImuConfig()
        configs = [dataclasses.replace(errors, rate=rate) if config.imu_noise else ImuConfig.ideal(rate)
                   for _ in members]
        names = [mounts[k].name for k in members]
        law_name = (f"{names[0]}_errors" if len(members) == 1
                    else f"imu_errors_{int(rate) if float(rate).is_integer() else rate}hz")
        law = ImuErrors(configs, names, name=law_name)
        if len(members) == 1:
            noise = f"{names[0]}.noise"
            sources[noise] = ideal[members[0]].noise.get_output_port()
        else:
            mux = b.AddSystem(Multiplexer([12] * len(members)))
            mux.set_name(f"{law_name}_noise")
            for i, k in enumerate(members):
                b.Connect(ideal[k].noise.get_output_port(), mux.get_input_port(i))
            noise = f"{law_name}_noise"
            sources[noise] = mux.get_output_port()
        inputs = {"noise": noise}
        for i, k in enumerate(members):
            inputs[f"accel_true_{i}"] = f"{mounts[k].name}.accel_true"
            inputs[f"gyro_true_{i}"] = f"{mounts[k].name}.gyro_true"
            imu_outputs[mounts[k].name] = (law_name, i)
        wiring.add(law, **inputs)
    # IMU faults: between the error law and the sample ports.
    imu_samples = {}  # (imu name, accel | gyro) -> the wiring source of its samples
    for k, mount in enumerate(mounts):
        law_name, i = imu_outputs[mount.name]
        for kind in ("accel", "gyro"):
            src = f"{law_name}.{kind}_{i}"
            windows = windows_on(config.faults, f"imu.{kind}", spec.imus.index(mount))
            if windows:
                fault = wiring.add(SignalFault(f"{mount.name}_{kind}_fault", 3, windows,
                                               1.0 / mount.rate), signal=src)
                src = f"{fault.name}.signal"
            imu_samples[mount.name, kind] = src
    imu_faulted = any(v != f"{imu_outputs[m][0]}.{kind}_{imu_outputs[m][1]}"
                      for (m, kind), v in imu_samples.items())

    # Encoders.
    if config.encoders and n:
        sources["wheel_state"] = add_wheel_state_selector(b, cube)
        from pydrake.common import RandomDistribution
        from pydrake.systems.primitives import RandomSource

        enc_noise = b.AddSystem(RandomSource(RandomDistribution.kGaussian, n, 1.0 / spec.encoder.rate))
        enc_noise.set_name("wheel_encoder_noise")
        sources["encoder_noise"] = enc_noise.get_output_port()
        wiring.add(Encoder(n, spec.encoder, name="encoder"), wheel_state="wheel_state",
                   noise="encoder_noise")
    encoder_samples = {kind: f"encoder.{kind}" for kind in ("angle", "speed")}
    for kind in encoder_samples if config.encoders and n else ():
        windows = windows_on(config.faults, f"encoder.{kind}", size=n)
        if windows:
            fault = wiring.add(SignalFault(f"encoder_{kind}_fault", n, windows, 1.0 / spec.encoder.rate),
                               signal=f"encoder.{kind}")
            encoder_samples[kind] = f"{fault.name}.signal"

    # Motor faults: on the command, between the station's input and the drive.
    motor_on = bool(config.motor and n)
    motor_windows = windows_on(config.faults, "motor", size=n,
                               full_command=_full_command(cube) if n else math.nan)
    if motor_windows:
        sources["wheel_torque_command"] = exported_input(b, "wheel_torque_command", n)
        wiring.add(SignalFault("motor_fault", n, motor_windows, config.period),
                   signal="wheel_torque_command")

    # Brakes: the servo laws, their command an exported input.
    brakes = spec.brakes if config.brakes else []
    forces = []
    if brakes:
        cfg = config.brake
        cfg.validate("brake")
        delays = [cfg.resolved(bs)[0] for bs in brakes]
        holds = [cfg.resolved(bs)[2] for bs in brakes]
        sources["brake_command"] = exported_input(b, "brake_command", len(brakes))
        brake_src = "brake_command"
        windows = windows_on(config.faults, "brake", size=len(brakes))
        if windows:
            fault = wiring.add(SignalFault("brake_fault", len(brakes), windows, config.period),
                               signal="brake_command")
            brake_src = f"{fault.name}.signal"
        wiring.add(BrakeServo(delays, holds, config.period, name="brake"), command=brake_src)
        station.brake_joints = [bs.wheel_joint for bs in brakes]

    ports = build_wiring(b, wiring, sources, form=form, prefix=f"{name}_")

    # The drive: one multiplexer for the motor law and the pads.
    drive = None
    if motor_on or brakes:
        extra = [("brake_engaged", len(brakes))] if brakes else []
        drive = DriveInputs(b, cube, n if motor_on else 0, extra, name="drive_inputs")
    if brakes:
        forces.append(_pad_torque_system(b, station, drive, continuous))
        b.Connect(ports["brake.engaged"], drive.input_port("brake_engaged"))
        b.ExportOutput(ports["brake.engaged"], "brake_engaged")

    # The motors and drivers, or the command straight to the actuation.
    if motor_on:
        knows_current = "current" in motor_law(cube).signal_names
        motor = make_motor(b, cube, inputs=drive,
                           signals=["current"] if config.motor_current and knows_current else [])
        b.ExportOutput(motor.torque, "wheel_torque")
        if motor.current is not None:
            b.ExportOutput(motor.current, "motor_current")
        if motor_windows:
            b.Connect(ports["motor_fault.signal"], motor.command)
        else:
            b.ExportInput(motor.command, "wheel_torque_command")
    else:
        through = b.AddSystem(PassThrough(plant.num_actuators()))
        through.set_name("wheel_torque" if motor_windows else "wheel_torque_command")
        b.Connect(through.get_output_port(), plant.get_actuation_input_port())
        if motor_windows:
            b.Connect(ports["motor_fault.signal"], through.get_input_port())
        else:
            b.ExportInput(through.get_input_port(), "wheel_torque_command")
        b.ExportOutput(through.get_output_port(), "wheel_torque")

    # The environment: disturbances and the hand.
    if config.disturbances:
        forces.append(_disturbance_source(b, cube, config.disturbances))
    if config.push_input:
        forces.append(_push_input(b, cube))
    if config.hold.until > 0:
        if config.initial_state is None:
            raise StationError("hand hold: StationConfig.initial_state (the pose it holds) is not set")
        if cube.config.pivot == "free":
            raise StationError("hand hold: needs the hinge or ball pivot (a joint to hold)")
        forces.append(_hand_hold(b, cube, config.hold, config.initial_state))
    if config.rocking is not None:
        if cube.config.pivot != "hinge":
            raise StationError("rocking: needs the hinge pivot")
        rocker = b.AddSystem(HingeRocker(cube, config.rocking))
        rocker.set_name("hinge_rocker")
        b.Connect(plant.get_state_output_port(), rocker.get_input_port())
        forces.append(rocker.get_output_port())
    if len(forces) == 1:
        b.Connect(forces[0], plant.get_applied_generalized_force_input_port())
    elif forces:
        total = b.AddSystem(Adder(len(forces), plant.num_velocities()))
        total.set_name("applied_forces")
        for i, f in enumerate(forces):
            b.Connect(f, total.get_input_port(i))
        b.Connect(total.get_output_port(), plant.get_applied_generalized_force_input_port())

    # Outputs.
    b.ExportOutput(plant.get_state_output_port(), "plant_state")
    if cube.has_scene_graph:
        b.ExportOutput(cube.scene_graph.get_query_output_port(), "query_object")
    for imu_name, (law_name, i) in imu_outputs.items():
        b.ExportOutput(ports[f"{law_name}.bias_{i}"], f"{imu_name}.bias")
        for kind in ("accel", "gyro"):
            b.ExportOutput(ports[imu_samples[imu_name, kind]], f"{imu_name}.{kind}")
    if mounts:
        if len(groups) == 1 and not imu_faulted:
            law_name = next(iter(imu_outputs.values()))[0]
            for kind in ("accel", "gyro"):
                b.ExportOutput(ports[f"{law_name}.{kind}"], f"imus.{kind}")
        else:  # IMUs at different rates: stack them with Multiplexers
            for kind in ("accel", "gyro"):
                mux = b.AddSystem(Multiplexer([3] * len(mounts)))
                mux.set_name(f"imus_{kind}")
                for k, m in enumerate(mounts):
                    b.Connect(ports[imu_samples[m.name, kind]], mux.get_input_port(k))
                b.ExportOutput(mux.get_output_port(), f"imus.{kind}")
    if config.encoders and n:
        b.ExportOutput(ports[encoder_samples["angle"]], "encoder.angle")
        b.ExportOutput(ports[encoder_samples["speed"]], "encoder.speed")
    diagram = b.Build()
    diagram.set_name(name)
    station.diagram = diagram
    return station


def _full_command(cube: CubePlant) -> float:
    """A stuck driver's command (``MotorLaw.full_command``); the spec's torque limit, else
    inf, for a robot whose motor model does not build."""
    try:
        return motor_law(cube).full_command
    except ValueError:
        return cube.robot.motor.torque_limit or math.inf


def _pad_torque_system(b, station: Station, drive: DriveInputs, continuous: bool):
    """The pads' torque on their wheels as plant generalized forces (nv), from the
    engaged flags and the wheel speeds of the drive's multiplexer: the modelled friction
    or the ideal lock (``cubli_drake.laws.brake``).  Returns its output port."""
    from pydrake.symbolic import tanh

    cube, cfg = station.cube, station.config.brake
    plant, spec = cube.plant, cube.robot
    nv = plant.num_velocities()
    joints = [plant.GetJointByName(bs.wheel_joint, cube.model) for bs in spec.brakes]  # all of them
    on = drive.variables["brake_engaged"]
    w = [drive.state_velocity(j) for j in joints]
    out = [0.0 * on[0]] * nv
    axial = mass_properties(spec).wheel_axial
    gains = []
    for i, (bs, j) in enumerate(zip(spec.brakes, joints)):
        if cfg.kind == "ideal":
            g = lock_gain(plant.time_step(), _inverse_wheel_inertia(cube, j))
            gains.append(g)
            out[j.velocity_start()] = -g * on[i] * w[i]
        else:
            T_b = cfg.resolved(bs)[1]
            k = spec.wheel_joints.index(bs.wheel_joint)
            ws = slip_speed(cfg.slip_speed, T_b, plant.time_step(), float(axial[k]))
            out[j.velocity_start()] = pad_torque(on[i], w[i], T_b, ws, tanh)
    if gains:
        station.lock_gain = gains
    return drive.add_map(b, "brake_friction", out, continuous=continuous).get_output_port()
