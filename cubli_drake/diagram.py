"""Scenario -> Drake Diagram, every block named.

plant -> sensors -> (filters) -> estimator -> controller -> motor -> plant, with the
plant's true state on the same ports as an estimator's when ``estimator: true``.
"""

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, LogVectorOutput

from .control.base import DiscreteController
from .control.lqr import LqrController, design_lqr
from .control.motor import make_motor
from .control.euler_pd import EulerPd
from .control.feedback_linearization import FeedbackLinearization, SinusoidalYaw
from .control.pid import ParallelPid
from .control.state_feedback_cpp import add_cpp_state_feedback, cpp_state_feedback_blocker
from .compiled.block import CompiledBlock
from .estimation import WheelSpeedObserver
from .events import BrakeActuator, JumpSupervisor, add_brake
from .estimator_wiring import add_estimators
from .plant import CubePlant, add_cube_plant, edge_axle_frame
from .robots import load_robot
from .scenario import Scenario
from .sensors import ImuConfig, add_wheel_encoders
from .true_state import TrueState

STATE_PORTS = ("quaternion", "angular_velocity", "wheel_angle", "wheel_speed")


def add_disturbances(builder, cube: CubePlant, windows):
    """Torques in time windows as plant generalized forces, from a C++ TrajectorySource
    (a zero-order-hold piecewise polynomial: nothing in Python runs per plant step).

    ``applied_to: body``: a torque on the body [N m, world frame].  Hinge: the component
    along the axle (world x); ball: the joint's velocities are the world angular
    velocity, so the torque is its generalized force; free: the floating body's first
    three velocities are the world angular velocity, likewise.
    ``applied_to: motors``: extra torque on each wheel joint (the wheel gets +tau, the body
    -tau), as paper 003 Exp. 3 applies its disturbance "on the x and y motors".
    """
    from pydrake.trajectories import PiecewisePolynomial
    from pydrake.systems.primitives import TrajectorySource

    nv = cube.plant.num_velocities()
    pivot = cube.config.pivot
    if pivot == "hinge":
        rows, axes = [cube.pivot_joint.velocity_start()], np.array([[1.0, 0.0, 0.0]])
    else:
        s = (cube.pivot_joint.velocity_start() if pivot == "ball"
             else cube.body.floating_velocities_start_in_v())
        rows, axes = [s, s + 1, s + 2], np.eye(3)
    wheel_v = [j.velocity_start() for j in cube.wheel_joints]

    def force(d):
        f = np.zeros(nv)
        torque = np.asarray(d.torque, float)
        if d.applied_to == "motors":
            for v, tau in zip(wheel_v, torque):
                f[v] += tau
        else:
            f[rows] += axes @ torque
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


class HoldPose(LeafSystem):
    """A hand holding the pivot joint at its initial angles until ``until`` seconds.

    A stiff PD (natural frequency 50 rad/s, damping ratio 1 for a 0.02 kg m^2 body) on
    the pivot's generalized coordinates, latched to the pose at the first evaluation.
    """

    def __init__(self, cube: CubePlant, until: float, stiffness: float = 50.0, damping: float = 2.0):
        super().__init__()
        plant = cube.plant
        self._nq, self._nv = plant.num_positions(), plant.num_velocities()
        j = cube.pivot_joint
        self._q = list(range(j.position_start(), j.position_start() + j.num_positions()))
        self._v = list(range(j.velocity_start(), j.velocity_start() + j.num_velocities()))
        self._until = until
        self._kp, self._kd = stiffness, damping
        self._state = self.DeclareVectorInputPort("plant_state", self._nq + self._nv)
        self._q0 = self.DeclareDiscreteState(len(self._q))
        self.DeclareInitializationDiscreteUpdateEvent(self._latch)
        self.DeclareVectorOutputPort("generalized_force", self._nv, self._calc)

    @property
    def until(self) -> float:
        return self._until

    @property
    def stiffness(self) -> float:
        return self._kp

    @property
    def damping(self) -> float:
        return self._kd

    @property
    def num_positions(self) -> int:
        return self._nq

    @property
    def num_velocities(self) -> int:
        return self._nv

    @property
    def position_indices(self):
        return list(self._q)

    @property
    def velocity_indices(self):
        return list(self._v)

    def _latch(self, context, discrete_state):
        discrete_state.set_value(self._q0, self._state.Eval(context)[self._q])

    def _calc(self, context, out):
        f = np.zeros(self._nv)
        if context.get_time() < self._until:
            x = self._state.Eval(context)
            q0 = context.get_discrete_state(self._q0).value()
            f[self._v] = -self._kp * (x[self._q] - q0) - self._kd * x[self._nq:][self._v]
        out.SetFromVector(f)


@dataclass
class ScenarioDiagram:
    diagram: object
    cube: CubePlant
    scenario: Scenario
    controller: Optional[DiscreteController]
    estimator: Optional[LeafSystem]  # None when the controller sees the true state
    state_source: Optional[LeafSystem]  # TrueState, when a Python controller reads the true state
    brake: Optional[BrakeActuator] = None
    supervisor: Optional[JumpSupervisor] = None
    loggers: Dict[str, object] = field(default_factory=dict)  # VectorLogSinks by name
    controller_in_diagram: bool = True  # False: its C++ equivalent runs instead
    # The compiled twins in the diagram (cubli_drake.compiled); ``initialize`` sets the
    # state of those that sample at t = 0 (``simulate.set_initial_state`` calls it).
    compiled_blocks: List[object] = field(default_factory=list)  # CompiledBlock, CompiledHoldPose

    def initialize(self, root_context) -> None:
        """After the plant's initial state is set: what the Python blocks'
        initialization events do (the IMU's and the encoder's first samples, the hand
        hold's pose)."""
        for block in self.compiled_blocks:
            block.initialize(root_context)


def _controller(s: Scenario, cube: CubePlant) -> Optional[DiscreteController]:
    c = s.controller
    gated = s.jump.enabled
    spec = cube.robot
    limit = c.torque_limit or None
    fall = math.radians(c.fall_limit_deg)
    if c.type == "none":
        return None
    if c.type == "pid":
        if cube.config.pivot == "ball":
            raise ValueError("controller.type pid balances on an edge: use the hinge or free pivot")
        R_BM = edge_axle_frame(spec).rotation().matrix()
        wheel = spec.wheel_joints.index(spec.brakes[0].wheel_joint) if (gated and spec.brakes) else 0
        return ParallelPid(spec, R_BM, c.pid, c.period, limit, fall, wheel=wheel, start=c.start, gated=gated)
    if c.type == "lqr":
        pivot, eq = ("ball", "corner") if s.initial.equilibrium == "corner" else ("hinge", "upright")
        design = design_lqr(spec, pivot, eq, period=0.0 if c.lqr_continuous else c.period,
                            weights=c.lqr_weights, integrator=c.lqr_integrator)
        return LqrController(design, c.period, limit, fall, start=c.start, gated=gated)
    if c.type in ("feedback_linearization", "euler_pd"):
        cls = FeedbackLinearization if c.type == "feedback_linearization" else EulerPd
        yaw = (SinusoidalYaw(amplitude=math.radians(c.yaw_amplitude_deg), frequency=c.yaw_frequency_hz)
               if c.yaw_amplitude_deg != 0 else None)
        return cls(spec, zeta=c.zeta, omega_n=c.omega_n or None, alpha=c.alpha, period=c.period,
                   torque_limit=limit, fall_limit=fall, yaw_reference=yaw, start=c.start)
    raise ValueError(f"controller.type: {c.type!r}")


def add_state_sources(b: DiagramBuilder, cube: CubePlant, s: Scenario, compiled: bool = False):
    """The ports ``STATE_PORTS`` a controller reads, as the scenario's ``estimator`` says:
    the plant's true state (``TrueState``), or the estimator's attitude and rate with the
    wheel encoders' angles and speeds.  Returns (sources by port name, estimator or None,
    TrueState or None, the compiled blocks added).  ``compiled``: a single IMU's error
    model and the encoders as their C++ twins (``cubli_drake.compiled``)."""
    if s.estimator == "true_state":
        truth = b.AddSystem(TrueState(cube))
        truth.set_name("true_state")
        b.Connect(cube.plant.get_state_output_port(), truth.get_input_port())
        return {p: truth.GetOutputPort(p) for p in STATE_PORTS}, None, truth, []
    imu = None if s.sensors.noise else ImuConfig.ideal()
    handles = add_estimators(b, cube, [s.estimator], imu_config=imu,
                             bias_window=s.sensors.bias_window, compiled=compiled)
    estimator = handles.estimators[s.estimator]
    enc = add_wheel_encoders(b, cube, compiled=compiled)
    blocks = [x for x in dict.fromkeys([h.error_model for h in handles.imus] + [enc.system])
              if isinstance(x, CompiledBlock)]
    sources = {"quaternion": estimator.GetOutputPort("quaternion"),
               "angular_velocity": estimator.GetOutputPort("angular_velocity"),
               "wheel_angle": enc.angle, "wheel_speed": enc.speed}
    return sources, estimator, None, blocks


def coarse_wheel_speed(spec) -> bool:
    """Hall sensors alone (differenced, < 512 counts/rev): speed steps of 2 pi / (counts T),
    which need paper 003's wheel-speed observer."""
    return spec.encoder.velocity == "difference" and spec.encoder.counts_per_rev < 512


def build_scenario_diagram(s: Scenario, meshcat=None, cpp_blocks: bool = True) -> ScenarioDiagram:
    """The scenario's whole diagram.

    ``cpp_blocks``: every block with a C++ equivalent runs as one, the same law without
    Python at each tick: a true-state edge LQR (``control.state_feedback_cpp``), and the
    compiled twins (``cubli_drake.compiled``) of a single IMU's error model, the
    encoders, the parallel PID, the jump supervisor, the brake and the hand hold.  False, or a continuous plant, keeps every Python system.  ``ScenarioDiagram.controller`` is
    the Python controller either way, in the diagram only in the Python case
    (``controller_in_diagram``).  Running the diagram yourself: after
    ``SetRandomContext`` (which resets every state) and after setting the plant's initial
    state, call ``ScenarioDiagram.initialize(context)``: it writes the compiled IMU's
    and encoder's first samples and the hand hold's pose, what the Python blocks'
    initialization events do (``simulate.set_initial_state`` calls it).  Without it
    those twins start from zero readings and a zero pose, and the run differs.  (An
    automatic version, a Python system sampling at Drake's Initialize, cost 8 us per
    plant step in cube1d_balance_pid: ~1 us per step for each Python system, idle.)
    """
    from .compiled.control import add_compiled_pid

    spec = load_robot(s.robot)
    b = DiagramBuilder()
    cube = add_cube_plant(b, spec, s.plant)
    plant = cube.plant
    # Drake's SymbolicVectorSystem aborts the process in a diagram with continuous
    # state (it is asked for time derivatives it has not): a continuous plant keeps
    # every Python block.
    cpp_blocks = cpp_blocks and plant.time_step() > 0
    controller = _controller(s, cube)
    cpp = (cpp_blocks and controller is not None
           and cpp_state_feedback_blocker(controller, cube, s.estimator, s.jump.enabled) is None)
    ctrl = None  # the controller's system in the diagram: Python, or its compiled twin
    if controller is not None and not cpp:
        controller.set_name(f"controller_{s.controller.type}")
        if cpp_blocks and isinstance(controller, ParallelPid):
            ctrl = add_compiled_pid(b, controller)
        else:
            ctrl = b.AddSystem(controller)
    ports: Dict[str, object] = {"plant_state": plant.get_state_output_port()}

    truth = estimator = None
    sources: Dict[str, object] = {}
    compiled = [ctrl] if isinstance(ctrl, CompiledBlock) else []
    # TrueState only when a Python system reads it: an idle Python system still costs
    # ~1 us per plant step (benchmarks/overhead_breakdown.py).
    if s.estimator != "true_state" or (controller is not None and not cpp):
        sources, estimator, truth, blocks = add_state_sources(b, cube, s, compiled=cpp_blocks)
        compiled += blocks
    if estimator is not None:
        ports["estimated_quaternion"] = estimator.GetOutputPort("quaternion")
        if coarse_wheel_speed(spec) and controller is not None:
            f = spec.wheel_friction
            axial = float(np.min(_wheel_axial(spec)))
            obs = b.AddSystem(WheelSpeedObserver(spec.num_wheels, axial, controller.period,
                                                 viscous=f.viscous))
            obs.set_name("wheel_speed_observer")
            b.Connect(sources["wheel_angle"], obs.GetInputPort("angle"))
            b.Connect(ctrl.GetOutputPort("torque"), obs.GetInputPort("torque"))
            sources["wheel_angle"] = obs.GetOutputPort("angle")
            sources["wheel_speed"] = obs.GetOutputPort("speed")

    brake = supervisor = None
    if cpp:
        command, ports["fallen"] = add_cpp_state_feedback(b, cube, controller)
        ports["command"] = command
    elif controller is not None:
        for p in STATE_PORTS:
            b.Connect(sources[p], ctrl.GetInputPort(p))
        command = ctrl.GetOutputPort("torque")
        ports["fallen"] = ctrl.GetOutputPort("fallen")
        if s.jump.enabled:
            supervisor, brake, command = _add_jump(b, s, cube, ctrl, sources, ports, cpp_blocks)
            compiled += [x for x in (supervisor, brake) if isinstance(x, CompiledBlock)]
        ports["command"] = command
    else:
        from pydrake.systems.primitives import ConstantVectorSource

        zero = b.AddSystem(ConstantVectorSource(np.zeros(plant.num_actuators())))
        zero.set_name("motors_off")
        command = zero.get_output_port()
    motor = _add_motor(b, cube) if (s.motor and controller is not None) else None
    if motor is not None:  # the motor model drives the plant's actuation itself
        b.Connect(command, motor.command)
        ports["torque"] = motor.torque
    else:
        b.Connect(command, plant.get_actuation_input_port())
        ports["torque"] = command

    forces = []
    if brake is not None:
        forces.append(ports.pop("brake_force"))
    if s.disturbances:
        forces.append(add_disturbances(b, cube, s.disturbances))
    if s.initial.hold_until > 0:
        hold = HoldPose(cube, s.initial.hold_until)
        hold.set_name("hand_hold")
        if cpp_blocks:  # its force is read at every plant step: in C++, not Python
            from .compiled.hold import CompiledHoldPose

            hold = CompiledHoldPose(b, hold)
            compiled.append(hold)
        else:
            b.AddSystem(hold)
        b.Connect(plant.get_state_output_port(), hold.get_input_port())
        forces.append(hold.get_output_port())
    if len(forces) == 1:
        b.Connect(forces[0], plant.get_applied_generalized_force_input_port())
    elif forces:
        from pydrake.systems.primitives import Adder

        add = b.AddSystem(Adder(len(forces), plant.num_velocities()))
        add.set_name("applied_forces")
        for i, f in enumerate(forces):
            b.Connect(f, add.get_input_port(i))
        b.Connect(add.get_output_port(), plant.get_applied_generalized_force_input_port())

    loggers = {}
    for key, port in ports.items():
        loggers[key] = LogVectorOutput(port, b, s.log_period)
        loggers[key].set_name(f"log_{key}")
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        from .meshcat_extras import MeshcatExtras

        MeshcatVisualizer.AddToBuilder(b, cube.scene_graph, meshcat)
        extras = b.AddSystem(MeshcatExtras(meshcat, cube, with_estimate=estimator is not None,
                                           with_brake=brake is not None))
        extras.set_name("meshcat_extras")
        b.Connect(plant.get_state_output_port(), extras.GetInputPort("plant_state"))
        if estimator is not None:
            b.Connect(estimator.GetOutputPort("quaternion"), extras.GetInputPort("estimated_quaternion"))
        if brake is not None:
            b.Connect(brake.GetOutputPort("engaged"), extras.GetInputPort("brake_engaged"))
    diagram = b.Build()
    diagram.set_name(s.name or "scenario")
    return ScenarioDiagram(diagram, cube, s, controller, estimator, truth, brake=brake,
                           supervisor=supervisor, loggers=loggers,
                           controller_in_diagram=controller is not None and not cpp and ctrl is controller,
                           compiled_blocks=compiled)


def _add_jump(b, s: Scenario, cube: CubePlant, controller, sources, ports, compiled: bool = False):
    """The jump supervisor between the balance controller and the motor, and the brake
    (``compiled``: their C++ twins)."""
    from .compiled.events import add_compiled_brake, add_compiled_supervisor

    spec = cube.robot
    if not spec.brakes:
        raise ValueError(f"jump.enabled: robot {spec.name!r} has no brake in its spec (brakes)")
    bs = spec.brakes[0]
    cfg = s.jump.brake
    wheel = spec.wheel_joints.index(bs.wheel_joint)
    limit = s.controller.torque_limit or spec.motor.torque_limit or math.inf
    R_BM = edge_axle_frame(spec).rotation().matrix()
    sup = JumpSupervisor(spec.num_wheels, wheel, R_BM, s.jump.supervisor, s.controller.period, limit)
    sup.set_name("jump_supervisor")
    sup = add_compiled_supervisor(b, sup) if compiled else b.AddSystem(sup)
    for p in ("quaternion", "angular_velocity", "wheel_speed"):
        b.Connect(sources[p], sup.GetInputPort(p))
    b.Connect(sup.GetOutputPort("balance_enable"), controller.GetInputPort("enable"))
    total = b.AddSystem(Adder(2, spec.num_wheels))  # gated balance torque + spin-up torque
    total.set_name("motor_command")
    b.Connect(controller.GetOutputPort("torque"), total.get_input_port(0))
    b.Connect(sup.GetOutputPort("spin_command"), total.get_input_port(1))
    brake = BrakeActuator(
        cube, bs.wheel_joint, cfg, s.controller.period,
        servo_delay=cfg.servo_delay or bs.servo_delay,
        friction_torque=cfg.friction_torque or bs.friction_torque,
        hold_time=cfg.hold_time or bs.hold_time)
    brake.set_name("brake")
    brake = add_compiled_brake(b, brake) if compiled else b.AddSystem(brake)
    b.Connect(sup.GetOutputPort("brake_command"), brake.GetInputPort("command"))
    ports["brake_force"] = add_brake(b, cube, brake)
    ports["mode"] = sup.GetOutputPort("mode")
    ports["attempts"] = sup.GetOutputPort("attempts")
    ports["brake_engaged"] = brake.GetOutputPort("engaged")
    ports["brake_damping"] = brake.GetOutputPort("damping")
    return sup, brake, total.get_output_port()


def _wheel_axial(spec):
    from .plant import mass_properties

    return mass_properties(spec).wheel_axial


def _add_motor(builder, cube):
    """The robot's motor and driver model; it drives the plant's actuation itself."""
    return make_motor(builder, cube)
