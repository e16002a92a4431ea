"""The one builder: a Scenario -> the station, the firmware laws, loggers, Meshcat.

``build(scenario)`` resolves the robot once, computes the initial state, builds the
station (``cubli_drake.station``) and wires the firmware outside it, in firmware order:

    station samples -> [filters] -> estimator -> [wheel observer] -> controller
        -> [jump supervisor | chain supervisor | catch | excitation] -> station commands

every law on one board per rate (``form="board"``, the default) or one LeafSystem per
law (``form="laws"``); both give the same trajectory bit for bit.  Every experiment
(simulate, the sweeps, sysid, the region of attraction, the benchmarks) builds through
here and runs through ``cubli_drake.scenario.run``.

Initialization lives here and in Drake's Initialize: the plant's default positions are
the scenario's initial pose, the sensors take their first samples at Initialize, and
``ScenarioDiagram.simulator()`` (what ``run`` uses) also applies the seed, the initial
velocities and the SimulatorConfig.  A diagram run by hand needs
``ScenarioDiagram.set_initial_state(context)`` after ``SetRandomContext`` only for the
initial velocities.
"""

import copy
import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (ConstantVectorSource, DiscreteTimeDelay, LogVectorOutput,
                                        Multiplexer, TrajectorySource)
from pydrake.trajectories import PiecewisePolynomial

from ..control import config as kinds
from ..control.factory import add_estimator, make_controller, torque_limit
from ..laws.encoder import WheelSpeedObserver, coarse_wheel_speed
from ..laws.excitation import TableExcitation
from ..laws.faults import IMU_FAULTS, BrakeFails, EncoderDropout, MotorDead, MotorStuck, tag
from ..laws.chain import ChainSupervisor
from ..laws.supervisor import CatchSupervisor, JumpSupervisor
from ..model import physics
from ..model.plant import (
    CubePlant,
    PlantConfigError,
    build_cube_diagram,
    edge_axle_frame,
    equilibrium_pose,
    mass_properties,
    nearest_support,
    set_equilibrium,
)
from ..model.perturbation import perturbed_robot
from ..model.robot import RobotSpec, load_robot
from ..model.stage_design import stage_spin_up
from ..station.station import HandHold, Station, StationConfig, make_station
from ..systems.wiring import Wiring, build_wiring, exported_input
from .schema import Scenario, ScenarioError

STATION_OUTPUTS = ("plant_state", "imus.accel", "imus.gyro", "encoder.angle", "encoder.speed")
# What every run logs (when the scenario has it); more with build(logs=...).
DEFAULT_LOGS = ("plant_state", "torque", "command", "fallen", "estimated_quaternion", "mode",
                "attempts", "brake_engaged", "caught", "corner_attempts", "shutdown", "held_samples",
                "invalid_count", "reference_quaternion")
OPTIONAL_LOGS = ("estimated_angular_velocity", "measured_wheel_speed", "motor_current",
                 "excitation", "controller_quaternion", "controller_angular_velocity",
                 "gyro_bias_estimate", "imu_bias")


class SignalLogs:
    """The logged signals of a built diagram: one ``Multiplexer`` of them into one
    ``VectorLogSink`` (Drake charges every leaf system at every plant step, so one logger
    rather than one per signal).  ``names`` in the order stacked; ``read(context)`` gives
    the sample times and each signal's samples (rows = the signal's entries)."""

    def __init__(self, names: Sequence[str], sizes: Sequence[int], sink):
        self.names = list(names)
        self.sink = sink
        edges = np.cumsum([0, *sizes])
        self._rows = {n: slice(int(a), int(b)) for n, a, b in zip(self.names, edges[:-1], edges[1:])}

    def __contains__(self, name: str) -> bool:
        return name in self._rows

    def __iter__(self):
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def read(self, context):
        """(sample times, {signal: its samples}) logged so far in the root ``context``."""
        log = self.sink.FindLog(context)
        data = log.data()
        return log.sample_times(), {n: data[rows] for n, rows in self._rows.items()}


@dataclass
class ScenarioDiagram:
    """What ``build`` made: the Diagram, the station, the laws and the loggers."""

    diagram: object
    station: Station
    scenario: Scenario
    spec: RobotSpec  # the firmware's (nominal) robot; the plant's is cube.robot (plant_robot)
    wiring: Wiring  # the firmware laws outside the station
    initial_state: np.ndarray  # the plant's [q; v] at t = 0
    logs: Optional[SignalLogs] = None  # the logged signals
    ports: Dict[str, object] = field(default_factory=dict)  # every firmware law output
    controller: Optional[object] = None  # the controller law
    estimator: Optional[object] = None  # the estimator law (None for the true state)
    supervisor: Optional[object] = None  # the jump supervisor law

    @property
    def cube(self) -> CubePlant:
        return self.station.cube

    def set_initial_state(self, root_context) -> None:
        """The scenario's initial plant state (after ``SetRandomContext``, which resets it)."""
        plant = self.cube.plant
        plant_context = plant.GetMyMutableContextFromRoot(root_context)
        plant.SetPositionsAndVelocities(plant_context, self.initial_state)

    def simulator(self, initialize: bool = True) -> Simulator:
        """A Simulator for the diagram with the scenario's SimulatorConfig, seed and
        initial state; ``initialize``: also Drake's Initialize (the sensors' first
        samples)."""
        simulator = Simulator(self.diagram)
        ApplySimulatorConfig(self.scenario.simulator_config, simulator)
        context = simulator.get_mutable_context()
        self.diagram.SetRandomContext(context, RandomGenerator(self.scenario.random_seed))
        self.set_initial_state(context)
        if initialize:
            simulator.Initialize()
        return simulator


def resolve_robot(s: Scenario) -> RobotSpec:
    """The scenario's robot, a path taken relative to the scenario's file."""
    return load_robot(s.robot, relative_to=s.source or None)


def plant_robot(s: Scenario, spec: Optional[RobotSpec] = None) -> RobotSpec:
    """The robot the plant is built from: the scenario's (``spec``, else
    ``resolve_robot``) as ``s.perturbation`` makes it (``model.perturbation``); the
    firmware keeps the nominal spec.  The station and the closed-loop analysis both take
    their plant from here."""
    spec = spec if spec is not None else resolve_robot(s)
    return spec if s.perturbation is None else perturbed_robot(spec, s.perturbation)


def actuation_delay_steps(s: Scenario) -> int:
    """The perturbation's actuation delay in plant steps (a delay line at the plant's
    step between the commands and the station); 0 without one."""
    d = 0.0 if s.perturbation is None else s.perturbation.actuation_delay
    if d == 0.0:
        return 0
    h = s.plant.multibody.time_step
    where = s.source or s.name or "scenario"
    n = d / h if h > 0 else math.nan
    if not (h > 0 and abs(n - round(n)) <= 1e-6 * max(1.0, n)):
        raise ScenarioError(f"{where}: perturbation.actuation_delay: {d!r} s must be a whole "
                            f"number of plant steps (plant.multibody.time_step {h!r} s > 0)")
    return int(round(n))


def initial_plant_state(cube: CubePlant, s: Scenario) -> np.ndarray:
    """The scenario's initial state [q; v]: its equilibrium, tilted about world x by
    ``initial.tilt_deg`` (on the free pivot about the support point it rests on), with its
    angular velocity (world) and wheel speeds; or, on the free pivot with an
    ``initial.orientation``, that pose at rest with its lowest point ``height`` up."""
    plant = cube.plant
    pc = plant.CreateDefaultContext()
    ini = s.initial
    set_equilibrium(cube, pc, ini.equilibrium)
    tilt = math.radians(ini.tilt_deg)
    w = np.asarray(ini.angular_velocity, float)
    pivot = cube.config.pivot
    if pivot == "hinge":
        angle = cube.pivot_joint.get_angle(pc) + tilt
        lo, hi = (float(cube.pivot_joint.position_lower_limit()),
                  float(cube.pivot_joint.position_upper_limit()))
        if not lo - 1e-9 <= angle <= hi + 1e-9:
            where = s.source or s.name or "scenario"
            raise ScenarioError(
                f"{where}: initial.tilt_deg: {ini.tilt_deg!r} from {ini.equilibrium!r} puts the "
                f"hinge at {math.degrees(angle):.2f} deg, outside its range "
                f"[{math.degrees(lo):.2f}, {math.degrees(hi):.2f}] deg (the faces on the floor): "
                "the cube would start inside the floor")
        cube.pivot_joint.set_angle(pc, angle)
        cube.pivot_joint.set_angular_rate(pc, float(w[0]))
    elif ini.orientation:
        q = np.asarray(ini.orientation, float)
        R = RigidTransform(Quaternion(q / np.linalg.norm(q)), np.zeros(3))
        plant.SetFreeBodyPose(pc, cube.body, R)
        plant.SetVelocities(pc, np.zeros(plant.num_velocities()))
        lift = ini.height - physics.lowest_point_height(cube, pc)
        plant.SetFreeBodyPose(pc, cube.body, RigidTransform(R.rotation(), [0.0, 0.0, lift]))
    else:
        X = equilibrium_pose(cube, ini.equilibrium)
        axis = np.asarray(ini.tilt_axis or [1.0, 0.0, 0.0], float)
        R = RotationMatrix(AngleAxis(tilt, axis / np.linalg.norm(axis))).multiply(X.rotation())
        if pivot == "ball":
            cube.pivot_joint.set_angles(pc, RollPitchYaw(R).vector())
            cube.pivot_joint.set_angular_velocity(pc, w)
        else:  # tilt about the support point the equilibrium rests on (world origin)
            sp = nearest_support(cube, np.zeros(3))
            c_W = X.multiply(sp.p_B)
            p = c_W - R.multiply(sp.p_B)
            plant.SetFreeBodyPose(pc, cube.body, RigidTransform(R, p))
            # Turning about the support point c: v_Bo = w x (p_Bo - c).
            plant.SetFreeBodySpatialVelocity(pc, cube.body, SpatialVelocity(w=w, v=np.cross(w, p - c_W)))
    if len(ini.wheel_speed) > len(cube.wheel_joints):
        raise ScenarioError(f"{s.source or s.name}: initial.wheel_speed: {ini.wheel_speed!r} has "
                            f"{len(ini.wheel_speed)} speeds for {len(cube.wheel_joints)} wheels")
    for joint, speed in zip(cube.wheel_joints, ini.wheel_speed):
        joint.set_angular_rate(pc, float(speed))
    return plant.GetPositionsAndVelocities(pc).copy()


def controller_wheel(s: Scenario, spec: RobotSpec) -> int:
    """The wheel an edge controller drives: the jump's braked wheel, else the first."""
    if s.jump is not None and spec.brakes:
        return spec.wheel_joints.index(spec.brakes[0].wheel_joint)
    return 0


def scenario_controller(s: Scenario, cube: CubePlant, gated: Optional[bool] = None,
                        tunable: bool = False):
    """The scenario's controller law, as ``build`` wires it (``gated`` by a supervisor's
    hand-over in a jump or a catch, unless given; ``tunable``: its gains from an input);
    None for ``!NoController``.  The closed-loop analysis linearizes this same law."""
    if gated is None:
        gated = s.jump is not None or s.catch is not None
    return make_controller(s.controller, cube, gated=gated, wheel=controller_wheel(s, cube.robot),
                           tunable=tunable)


def _period(s: Scenario, spec: RobotSpec) -> float:
    c = s.controller
    return c.period if isinstance(c, kinds.ControllerCommon) else spec.controller_period


def _brake_indices(spec: RobotSpec, indices: Sequence[int], where: str) -> List[int]:
    if not spec.brakes:
        raise ScenarioError(f"{where}: robot {spec.name!r} has no brake in its spec (brakes)")
    out = list(indices) or list(range(len(spec.brakes)))
    for i in out:
        if not 0 <= i < len(spec.brakes):
            raise ScenarioError(f"{where}: brake index {i!r} is not one of 0..{len(spec.brakes) - 1}")
    return out


def _check_faults(s: Scenario, spec: RobotSpec, estimated: bool, commands_brakes: bool,
                  where: str) -> None:
    """Each fault's indices name a part of the robot that the run has."""
    for i, f in enumerate(s.faults):
        at = f"{where}: faults[{i}] ({tag(f)})"
        if isinstance(f, IMU_FAULTS):
            if not estimated:
                raise ScenarioError(f"{at}: the estimator !TrueState reads no IMU: give an "
                                    "estimator (!Ahrs, !ComplementaryFilter, !MultiAccelerometer)")
            if f.imu >= len(spec.imus):
                raise ScenarioError(f"{at}.imu: {f.imu!r} is not an IMU of robot {spec.name!r} "
                                    f"(0..{len(spec.imus) - 1})")
        if isinstance(f, EncoderDropout):
            if not estimated:
                raise ScenarioError(f"{at}: the estimator !TrueState reads no encoder: give an "
                                    "estimator (!Ahrs, !ComplementaryFilter, !MultiAccelerometer)")
            for k, w in enumerate(f.wheels):
                if w >= spec.num_wheels:
                    raise ScenarioError(f"{at}.wheels[{k}]: {w!r} is not a wheel of robot "
                                        f"{spec.name!r} (0..{spec.num_wheels - 1})")
        if isinstance(f, (MotorDead, MotorStuck)) and f.motor >= spec.num_wheels:
            raise ScenarioError(f"{at}.motor: {f.motor!r} is not a motor of robot {spec.name!r} "
                                f"(0..{spec.num_wheels - 1})")
        if isinstance(f, BrakeFails):
            if not commands_brakes:
                raise ScenarioError(f"{at}: nothing commands the brakes: needs a jump, catch or "
                                    "brake_test")
            if f.brake >= len(spec.brakes):
                raise ScenarioError(f"{at}.brake: {f.brake!r} is not a brake of robot "
                                    f"{spec.name!r} ({len(spec.brakes)} brakes)")


def _add_chain(wiring: Wiring, s: Scenario, cube: CubePlant, c, inputs: dict, edge_torque: str,
               where: str, go: dict) -> ChainSupervisor:
    """The whole jump-up (``cubli_drake.laws.chain``): the corner LQR (gated, on the same
    estimate as the edge controller) and the chain supervisor around the jump supervisor.
    The spin-up speeds are the plant's stage thresholds (``model.stage_design``) times the
    ``corner`` block's factors."""
    spec = cube.robot
    k = s.corner
    corner_law = make_controller(kinds.Lqr(balance="corner", period=c.period,
                                           fall_limit_deg=k.lqr_fall_deg),
                                 cube, gated=True, name="controller_corner")
    wiring.add(corner_law, **dict(inputs, enable="chain_supervisor.corner_enable"))
    jump_config = copy.copy(s.jump)
    if k.edge_speed_factor > 0:
        jump_config.target_speed_rpm = stage_spin_up(spec, "edge").speed * k.edge_speed_factor * 60 / (2 * math.pi)
    b_idx = _brake_indices(spec, [0], f"{where}: jump")[0]
    _brake_indices(spec, k.brakes, f"{where}: corner")
    jump = JumpSupervisor(spec.num_wheels, controller_wheel(s, spec), edge_axle_frame(spec).rotation().matrix(),
                          jump_config, c.period, torque_limit(c, spec), num_brakes=len(spec.brakes),
                          brake=b_idx, triggered=bool(go))
    up = {name: equilibrium_pose(cube, name).rotation().matrix().T @ [0.0, 0.0, 1.0]
          for name in ("edge", "corner")}
    faces = [np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])]  # z = 0 or y = 0 face down
    speeds = stage_spin_up(spec, "corner").wheel_speeds * k.speed_factor
    return wiring.add(ChainSupervisor(jump, k, speeds, up["edge"], up["corner"], faces),
                      quaternion=inputs["quaternion"], angular_velocity=inputs["angular_velocity"],
                      wheel_speed=inputs["wheel_speed"], edge_torque=edge_torque,
                      corner_torque=f"{corner_law.name}.torque", **go)


def build(s: Scenario, meshcat=None, form: str = "board",
          logs: Sequence[str] = DEFAULT_LOGS, interactive: bool = False) -> ScenarioDiagram:
    """The scenario's whole diagram (module docstring).  ``logs``: the signals logged at
    ``log_period`` (those the scenario has, of ``DEFAULT_LOGS`` and ``OPTIONAL_LOGS``).
    ``meshcat``: a Meshcat to draw the run in; the plant then has its geometry (a
    SceneGraph, ``PlantConfig.for_visualizer``), which ``plant.scene_graph: false`` refuses.
    ``interactive`` (``cubli_drake.scenario.play``): the diagram exports the inputs
    ``disturbance_torque`` (the station's), ``controller_gains`` (the tunable law's
    ``gains``) and, with a jump, ``jump_go`` (the supervisor's ``go``: it waits for it)."""
    s.validate()
    where = s.source or s.name or "scenario"
    plant_config = s.plant
    if meshcat is not None:
        try:
            plant_config = s.plant.for_visualizer()
        except PlantConfigError as e:
            raise ScenarioError(f"{where}: meshcat: plant.{e}") from None
    spec = resolve_robot(s)  # the firmware's (nominal) robot
    real = plant_robot(s, spec)  # the plant's
    _, scratch = build_cube_diagram(real, s.plant)
    x0 = initial_plant_state(scratch, s)  # from the real plant's equilibrium
    # The firmware is designed on the nominal plant.
    nominal = scratch if real is spec else build_cube_diagram(spec, s.plant)[1]
    delay_steps = actuation_delay_steps(s)
    period = _period(s, spec)
    h = s.plant.multibody.time_step
    if h > 0:
        n = period / h  # plant steps per tick
        if not (n >= 1 - 1e-9 and abs(n - round(n)) <= 1e-6 * n):
            source = "controller.period" if isinstance(s.controller, kinds.ControllerCommon) \
                else f"robot {spec.name!r} controller_period"
            raise ScenarioError(
                f"{where}: plant.multibody.time_step: {h!r} s must divide the {period!r} s tick "
                f"({source}): a whole number of plant steps per tick")
    c = s.controller
    has_controller = not isinstance(c, kinds.NoController)
    estimated = not isinstance(s.estimator, kinds.TrueState)
    commands_brakes = any(x is not None for x in (s.jump, s.catch, s.brake_test))
    _check_faults(s, spec, estimated, commands_brakes, where)
    station = make_station(real, StationConfig(
        plant=plant_config, motor=s.motor and has_controller, motor_current="motor_current" in logs,
        imus=estimated, imu_noise=s.sensors.noise,
        imu_config=s.sensors.imu,
        encoders=estimated, brakes=commands_brakes, brake=s.brake, disturbances=list(s.disturbances),
        hold=HandHold(until=s.initial.hold_until), rocking=s.rocking, initial_state=x0,
        period=period, faults=list(s.faults), push_input=interactive), form=form)
    cube = station.cube
    cube.plant.SetDefaultPositions(x0[:cube.plant.num_positions()])
    b = DiagramBuilder()
    b.AddSystem(station.diagram)
    sources = {name: station.GetOutputPort(name) for name in STATION_OUTPUTS if station.HasOutputPort(name)}
    for imu in station.imu_names:
        for kind in ("accel", "gyro"):
            sources[f"{imu}.{kind}"] = station.GetOutputPort(f"{imu}.{kind}")

    wiring = Wiring()
    signals: Dict[str, str] = {}  # logged signal -> its source
    controller = estimator = supervisor = None
    command_src = None
    if has_controller or estimated:
        # The estimator, and the wheels' angles and speeds.
        q_src, w_src = add_estimator(wiring, s.estimator, station, s.sensors.bias_window, period)
        signals["controller_quaternion"], signals["controller_angular_velocity"] = q_src, w_src
        if estimated:
            estimator = wiring.laws[-1]
            wheel_angle, wheel_speed = "encoder.angle", "encoder.speed"
            signals["estimated_quaternion"] = q_src
            signals["estimated_angular_velocity"] = w_src
            signals["gyro_bias_estimate"] = f"{estimator.name}.gyro_bias"
            signals["invalid_count"] = f"{estimator.name}.invalid_count"
        else:
            wheel_angle, wheel_speed = "true_state.wheel_angle", "true_state.wheel_speed"
    if has_controller:
        gated = s.jump is not None or s.catch is not None
        controller = scenario_controller(s, nominal, tunable=interactive)
        if interactive:
            sources["controller_gains"] = exported_input(b, "controller_gains", controller.num_gains())
            inputs_extra = {"gains": "controller_gains"}
        else:
            inputs_extra = {}
        wheel = controller_wheel(s, spec)
        if estimated and coarse_wheel_speed(spec.encoder):
            axial = float(np.min(mass_properties(spec).wheel_axial))
            friction = type(spec.wheel_friction)(viscous=spec.wheel_friction.viscous)
            wiring.add(WheelSpeedObserver(spec.num_wheels, axial, controller.period, friction=friction),
                       angle="encoder.angle", torque=f"{controller.name}.torque")
            wheel_angle, wheel_speed = "wheel_speed_observer.angle", "wheel_speed_observer.speed"
        signals["measured_wheel_speed"] = wheel_speed
        inputs = dict(quaternion=q_src, angular_velocity=w_src, wheel_angle=wheel_angle,
                      wheel_speed=wheel_speed)
        if gated:
            inputs["enable"] = ("jump_supervisor.balance_enable" if s.jump is not None
                                else "catch_supervisor.balance_enable")
            if s.corner is not None:
                inputs["enable"] = "chain_supervisor.edge_enable"
        wiring.add(controller, **inputs, **inputs_extra)
        signals["fallen"] = f"{controller.name}.fallen"
        signals["shutdown"] = f"{controller.name}.shutdown"
        signals["held_samples"] = f"{controller.name}.held"
        if any(p.name == "reference_quaternion" for p in controller.outputs):
            signals["reference_quaternion"] = f"{controller.name}.reference_quaternion"
        command_src = f"{controller.name}.torque"
        go = {}
        if interactive and s.jump is not None:
            sources["jump_go"] = exported_input(b, "jump_go", 1)
            go = {"go": "jump_go"}
        if s.jump is not None and s.corner is not None:
            supervisor = _add_chain(wiring, s, nominal, c, inputs, command_src, where, go)
            command_src = "chain_supervisor.command"
            signals.update(mode="chain_supervisor.mode", attempts="chain_supervisor.attempts",
                           corner_attempts="chain_supervisor.corner_attempts")
        elif s.jump is not None:
            b_idx = _brake_indices(spec, [0], f"{where}: jump")[0]
            limit = torque_limit(c, spec)
            supervisor = wiring.add(
                JumpSupervisor(spec.num_wheels, wheel, edge_axle_frame(spec).rotation().matrix(), s.jump,
                               c.period, limit, num_brakes=len(spec.brakes), brake=b_idx,
                               triggered=interactive),
                quaternion=q_src, angular_velocity=w_src, wheel_speed=wheel_speed,
                balance_torque=command_src, **go)
            command_src = "jump_supervisor.command"
            signals.update(mode="jump_supervisor.mode", attempts="jump_supervisor.attempts")
        if s.catch is not None:
            up = equilibrium_pose(nominal, s.catch.equilibrium).rotation().matrix().T @ [0.0, 0.0, 1.0]
            true_q = q_src
            if estimated:
                raise ScenarioError(f"{where}: catch: runs on the true state (estimator: !TrueState)")
            wiring.add(CatchSupervisor(up, math.radians(s.catch.capture_deg), len(spec.brakes),
                                       _brake_indices(spec, s.catch.brakes, f"{where}: catch"), c.period),
                       quaternion=true_q)
            signals["caught"] = "catch_supervisor.caught"
        if s.excitation is not None:
            e = s.excitation
            wiring.add(TableExcitation(e.samples, e.dc, e.start, e.dc_start, spec.num_wheels, e.wheel,
                                       e.gain, c.period), torque=command_src)
            command_src = "excitation.command"
            signals["excitation"] = "excitation.reference"
    signals["command"] = command_src
    ports = build_wiring(b, wiring, sources, form=form)

    # The commands into the station.
    if interactive:
        b.ExportInput(station.GetInputPort("disturbance_torque"), "disturbance_torque")
    cmd_in = station.GetInputPort("wheel_torque_command")
    if command_src is not None and delay_steps:
        # The line samples the command at each plant step before the tick's update at the
        # same instant, which is one step of delay by itself: n - 1 more in its buffer
        # (measured: tests/test_robustness.py, against the analysis' delay).
        delay = b.AddSystem(DiscreteTimeDelay(s.plant.multibody.time_step, delay_steps - 1, cmd_in.size()))
        delay.set_name("actuation_delay")
        b.Connect(ports[command_src], delay.get_input_port())
        b.Connect(delay.get_output_port(), cmd_in)
    elif command_src is not None:
        b.Connect(ports[command_src], cmd_in)
    else:
        zero = b.AddSystem(ConstantVectorSource(np.zeros(cmd_in.size())))
        zero.set_name("motors_off")
        b.Connect(zero.get_output_port(), cmd_in)
    if station.num_brakes and commands_brakes:
        brake_in = station.GetInputPort("brake_command")
        if s.corner is not None:
            b.Connect(ports["chain_supervisor.brake_command"], brake_in)
        elif s.jump is not None:
            b.Connect(ports["jump_supervisor.brake_command"], brake_in)
        elif s.catch is not None:
            b.Connect(ports["catch_supervisor.brake_command"], brake_in)
        else:
            on = np.zeros(station.num_brakes)
            on[_brake_indices(spec, s.brake_test.brakes, f"{where}: brake_test")] = 1.0
            t0 = s.brake_test.start
            if t0 > 0.0:  # off, then on from t0
                traj = PiecewisePolynomial.ZeroOrderHold([0.0, t0, t0 + 1.0],
                                                         np.column_stack([0.0 * on, on, on]))
                cmd = b.AddSystem(TrajectorySource(traj, 0, True))
            else:
                cmd = b.AddSystem(ConstantVectorSource(on))
            cmd.set_name("brake_schedule")
            b.Connect(cmd.get_output_port(), brake_in)
    elif commands_brakes:
        _brake_indices(spec, [], where)

    # Loggers.
    out_ports = {"plant_state": station.GetOutputPort("plant_state"),
                 "torque": station.GetOutputPort("wheel_torque")}
    if station.HasOutputPort("motor_current"):
        out_ports["motor_current"] = station.GetOutputPort("motor_current")
    if station.imu_names and "imu_bias" in logs:  # every IMU's true biases, stacked
        mux = b.AddSystem(Multiplexer([6] * len(station.imu_names)))
        mux.set_name("imu_biases")
        for k, imu in enumerate(station.imu_names):
            b.Connect(station.GetOutputPort(f"{imu}.bias"), mux.get_input_port(k))
        out_ports["imu_bias"] = mux.get_output_port()
    if station.num_brakes:
        out_ports["brake_engaged"] = station.GetOutputPort("brake_engaged")
    for name, src in signals.items():
        if src is not None:
            out_ports[name] = ports[src] if src in ports else sources[src]
    logged = [name for name in dict.fromkeys(logs) if name in out_ports]
    signal_logs = None
    if logged:
        sizes = [out_ports[name].size() for name in logged]
        mux = b.AddSystem(Multiplexer(sizes))
        mux.set_name("logged_signals")
        for k, name in enumerate(logged):
            b.Connect(out_ports[name], mux.get_input_port(k))
        sink = LogVectorOutput(mux.get_output_port(), b, s.log_period)
        sink.set_name("log")
        signal_logs = SignalLogs(logged, sizes, sink)
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        from ..viz.meshcat import MeshcatExtras

        MeshcatVisualizer.AddToBuilder(b, station.GetOutputPort("query_object"), meshcat)
        has_brake = "brake_engaged" in out_ports
        extras = b.AddSystem(MeshcatExtras(meshcat, cube, with_estimate="estimated_quaternion" in out_ports,
                                           with_brake=has_brake))
        extras.set_name("meshcat_extras")
        b.Connect(out_ports["plant_state"], extras.GetInputPort("plant_state"))
        if "estimated_quaternion" in out_ports:
            b.Connect(out_ports["estimated_quaternion"], extras.GetInputPort("estimated_quaternion"))
        if has_brake:
            b.Connect(out_ports["brake_engaged"], extras.GetInputPort("brake_engaged"))
    diagram = b.Build()
    diagram.set_name(s.name or "scenario")
    return ScenarioDiagram(diagram, station, s, spec, wiring, x0, signal_logs, ports,
                           controller=controller, estimator=estimator, supervisor=supervisor)
