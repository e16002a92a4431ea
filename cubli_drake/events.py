"""The brake and the jump-up supervisor (paper 000 sections 2.2, 3.5, 4.1-4.2, Figs. 13-14).

Both are periodic state machines (Drake discrete updates at the controller period), not
witness functions, which never fire on a discrete plant (design.md).

``BrakeActuator``: a servo-triggered pad on one wheel.  Command, then ``servo_delay``,
then the pad is on for ``hold_time`` (or until released), then off.
- ``modelled``: a friction torque -T_b tanh(w / w_s) on the wheel joint (the reaction
  acts on the body through the joint), output as a generalized force.  w_s is kept
  above T_b h / I_w so that the explicit force is stable at the plant step h.
- ``ideal``: the impulsive limit.  The pad locks the wheel to the body within one plant
  step, conserving angular momentum (eq. 22): it is the wheel joint's damping, set very
  high while the pad is on, which Drake's SAP solver treats implicitly.  Joint damping
  is a plant parameter, so ``simulate`` applies the brake's ``damping`` output to the
  plant context at each controller tick.  ``Joint.Lock`` is not used: it zeroes the
  wheel's velocity and destroys the momentum the jump needs (design.md).

``JumpSupervisor`` (Figs. 13-14) modes, logged on ``mode``:
  LYING (0) -> SPIN_UP (1) -> BRAKE (2) -> FLIGHT (3) -> BALANCE (4); FAILED (5) when it
  fell back, then a retry with more speed, or STOPPED (6).
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from .control.base import check_positive, hinge_angle_and_rate

LYING, SPIN_UP, BRAKE, FLIGHT, BALANCE, FAILED, STOPPED = range(7)
MODE_NAMES = ("lying", "spin_up", "brake", "flight", "balance", "failed", "stopped")
IDEAL_DAMPING = 1e6  # N m s / rad: "locked" within a 1 ms SAP step (implicit damping)


@dataclass
class BrakeConfig:
    kind: str = "modelled"  # "modelled" (friction torque) or "ideal" (impulsive lock)
    servo_delay: float = 0.0  # s; 0 = the robot spec's
    friction_torque: float = 0.0  # N m; 0 = the robot spec's
    hold_time: float = 0.0  # s; 0 = the robot spec's
    slip_speed: float = 10.0  # rad/s, w_s of the tanh friction

    def validate(self, where="brake"):
        if self.kind not in ("modelled", "ideal"):
            raise ValueError(f"{where}.kind: {self.kind!r} is not 'modelled' or 'ideal'")
        for name in ("servo_delay", "friction_torque", "hold_time", "slip_speed"):
            check_positive(f"{where}.{name}", getattr(self, name), allow_zero=True)


class BrakeActuator(LeafSystem):
    """The pad's state machine.  Input ``command`` (1: >0.5 engage); outputs ``engaged``
    (1) and ``damping`` (1, N m s/rad for the ideal mode).  ``add_brake`` turns
    ``engaged`` into the friction torque with Drake primitives (nothing in Python runs
    on every plant step)."""

    def __init__(self, cube, wheel_joint: str, config: BrakeConfig, period: float,
                 servo_delay: float, friction_torque: float, hold_time: float):
        super().__init__()
        config.validate()
        plant = cube.plant
        joint = plant.GetJointByName(wheel_joint, cube.model)
        self._nq, self._nv = plant.num_positions(), plant.num_velocities()
        self._v = joint.velocity_start()
        self._kind = config.kind
        self._period = period
        self._delay, self._T_b, self._hold = servo_delay, friction_torque, hold_time
        from .plant import mass_properties

        axial = float(mass_properties(cube.robot).wheel_axial[cube.robot.wheel_joints.index(wheel_joint)])
        h = plant.time_step() or 1e-3
        self._w_s = max(config.slip_speed, 1.5 * friction_torque * h / axial)
        self._cmd = self.DeclareVectorInputPort("command", 1)
        # [commanded at (s, -1 = not), engaged 0/1]
        self._x = self.DeclareDiscreteState([-1.0, 0.0])
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "damping", 1, lambda c, o: o.SetFromVector([IDEAL_DAMPING if (self._kind == "ideal" and self._on(c)) else 0.0]),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("engaged", 1, lambda c, o: o.SetFromVector([float(self._on(c))]),
                                     prerequisites_of_calc={self.xd_ticket()})

    @property
    def kind(self) -> str:
        return self._kind

    @property
    def period(self) -> float:
        return self._period

    @property
    def slip_speed(self) -> float:
        return self._w_s

    def _on(self, context) -> bool:
        return context.get_discrete_state(self._x).value()[1] > 0.5

    def _update(self, context, discrete_state):
        t0, on = context.get_discrete_state(self._x).value()
        t = context.get_time()
        want = self._cmd.Eval(context)[0] > 0.5
        if not want:
            discrete_state.set_value(self._x, [-1.0, 0.0])
            return
        if t0 < 0:
            t0 = t  # the servo starts moving
        # Both edges with a tolerance: tick times carry rounding, and an edge that
        # falls on a tick must not depend on it.
        on = 1.0 if (t - t0 >= self._delay - 1e-12
                     and (self._hold <= 0 or t - t0 < self._delay + self._hold - 1e-12)) else 0.0
        discrete_state.set_value(self._x, [t0, on])

    @property
    def friction_torque(self) -> float:
        return self._T_b

    @property
    def servo_delay(self) -> float:
        return self._delay

    @property
    def hold_time(self) -> float:
        """s; 0: on until the command is released."""
        return self._hold

    @property
    def wheel_velocity_index(self) -> int:
        return self._v


def add_brake(builder, cube, actuator: "BrakeActuator"):
    """The pad's friction on the wheel joint as a plant generalized force (nv), from
    ``actuator``'s ``engaged`` and the plant state: -engaged T_b tanh(w / w_s) for the
    modelled pad, zero for the ideal one (its lock is the joint damping).  Built from
    MatrixGain, Multiplexer and a SymbolicVectorSystem, so it runs in C++."""
    from pydrake.symbolic import Variable, tanh
    from pydrake.systems.primitives import MatrixGain, Multiplexer, SymbolicVectorSystem

    plant = cube.plant
    engaged = actuator.GetOutputPort("engaged")
    actuator = getattr(actuator, "twin_of", actuator)  # a compiled twin: its configuration
    nq, nv = plant.num_positions(), plant.num_velocities()
    pick = np.zeros((1, nq + nv))
    pick[0, nq + actuator.wheel_velocity_index] = 1.0
    speed = builder.AddSystem(MatrixGain(pick))
    speed.set_name("brake_wheel_speed")
    builder.Connect(plant.get_state_output_port(), speed.get_input_port())
    mux = builder.AddSystem(Multiplexer([1, 1]))
    mux.set_name("brake_inputs")
    builder.Connect(engaged, mux.get_input_port(0))
    builder.Connect(speed.get_output_port(), mux.get_input_port(1))
    gain = actuator.friction_torque if actuator.kind == "modelled" else 0.0
    if plant.time_step() > 0:
        on, w = Variable("engaged"), Variable("w")
        out = [0.0 * on] * nv
        out[actuator.wheel_velocity_index] = -gain * on * tanh(w / actuator.slip_speed)
        friction = builder.AddSystem(SymbolicVectorSystem(input=[on, w], output=out))
    else:  # a SymbolicVectorSystem aborts a continuous diagram (docs/architecture.md)
        friction = builder.AddSystem(_PadFriction(nv, actuator.wheel_velocity_index, gain,
                                                  actuator.slip_speed))
    friction.set_name("brake_friction")
    builder.Connect(mux.get_output_port(), friction.get_input_port())
    return friction.get_output_port()


class _PadFriction(LeafSystem):
    """-gain engaged tanh(w / w_s) on one velocity: ``add_brake``'s friction on a
    continuous plant, where its SymbolicVectorSystem cannot be."""

    def __init__(self, nv: int, index: int, gain: float, slip_speed: float):
        super().__init__()
        self._nv, self._i, self._gain, self._ws = nv, index, gain, slip_speed
        self.DeclareVectorInputPort("engaged_and_speed", 2)
        self.DeclareVectorOutputPort("generalized_force", nv, self._calc)

    def _calc(self, context, out):
        on, w = self.get_input_port().Eval(context)
        f = np.zeros(self._nv)
        f[self._i] = -self._gain * on * math.tanh(w / self._ws)
        out.SetFromVector(f)


@dataclass
class JumpConfig:
    target_speed_rpm: float = 3000.0  # paper 000 section 5, Fig. 19
    spin_up_time: float = 5.0  # s; section 4.2 ("after the reaction wheels rotates for 5 s")
    lying_deg: float = 39.0  # |theta| beyond: lying (section 4.2)
    capture_deg: float = 39.0  # hand over when |theta| falls below (window -6 .. -39 deg)
    capture_min_deg: float = 6.0
    speed_gain: float = 0.05  # N m / (rad/s), the spin-up speed loop
    settle_time: float = 0.6  # s lying still after a brake: the jump failed
    retries: int = 2
    retry_factor: float = 1.15  # target speed multiplied on each retry
    max_speed_rpm: float = 4500.0
    start: float = 1.0  # s; wait for the estimators' start-up window before anything


class JumpSupervisor(LeafSystem):
    """Paper 000 Figs. 13-14 as a state machine on the hinge (the tilt about the axle).

    Inputs: ``quaternion``, ``angular_velocity`` (estimate), ``wheel_speed``.  Outputs:
    ``spin_command`` (the spin-up torque, held), ``brake_command``, ``balance_enable``
    (the balance controller's gate: it outputs zero while off, so the motor command is
    the sum of the two, an Adder), ``mode``, ``attempts``, ``target_speed``.
    """

    def __init__(self, num_wheels: int, wheel: int, R_BM, config: JumpConfig, period: float,
                 torque_limit: float):
        super().__init__()
        self._n, self._wheel = num_wheels, wheel
        self._R_BM = np.asarray(R_BM, float)
        self._c = config
        self._T = check_positive("period", period)
        self._limit = torque_limit
        self.quaternion = self.DeclareVectorInputPort("quaternion", 4)
        self.angular_velocity = self.DeclareVectorInputPort("angular_velocity", 3)
        self.wheel_speed = self.DeclareVectorInputPort("wheel_speed", num_wheels)
        # [mode, mode entered at, attempts, target speed rad/s, spin sign, motor cmd]
        w0 = config.target_speed_rpm * 2 * math.pi / 60
        self._x0 = [float(LYING), 0.0, 0.0, w0, 1.0, 0.0]
        self._x = self.DeclareDiscreteState(self._x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._T, 0.0, self._update)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("spin_command", num_wheels, self._spin, prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("brake_command", 1, lambda c, o: o.SetFromVector([1.0 if self._mode(c) == BRAKE else 0.0]), prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("balance_enable", 1, lambda c, o: o.SetFromVector([1.0 if self._mode(c) == BALANCE else 0.0]), prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("mode", 1, lambda c, o: o.SetFromVector([self._mode(c)]), prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("attempts", 1, lambda c, o: o.SetFromVector([self._s(c)[2]]), prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("target_speed", 1, lambda c, o: o.SetFromVector([self._s(c)[3]]), prerequisites_of_calc=xd)

    @property
    def config(self) -> JumpConfig:
        return self._c

    @property
    def period(self) -> float:
        return self._T

    @property
    def num_wheels(self) -> int:
        return self._n

    @property
    def wheel(self) -> int:
        return self._wheel

    @property
    def torque_limit(self) -> float:
        return self._limit

    @property
    def R_BM(self) -> np.ndarray:
        return self._R_BM

    def initial_state(self):
        """[mode, mode entered at, attempts, target speed rad/s, spin sign, motor cmd]."""
        return list(self._x0)

    def _s(self, context):
        return context.get_discrete_state(self._x).value()

    def _mode(self, context) -> int:
        return int(round(self._s(context)[0]))

    def _tilt(self, context):
        q = self.quaternion.Eval(context)
        return hinge_angle_and_rate(q / math.sqrt(float(q @ q)), self.angular_velocity.Eval(context), self._R_BM)

    def _spin(self, context, out):
        u = np.zeros(self._n)
        if self._mode(context) == SPIN_UP:
            u[self._wheel] = self._s(context)[5]
        out.SetFromVector(u)

    def _update(self, context, discrete_state):
        mode, since, attempts, target, sign, _ = self._s(context)
        mode = int(round(mode))
        c, t = self._c, context.get_time()
        theta, rate = self._tilt(context)
        w = float(self.wheel_speed.Eval(context)[self._wheel])
        lying = abs(theta) > math.radians(c.lying_deg)
        cmd = 0.0

        def go(new):
            return new, t

        if mode == LYING:
            if lying and t >= c.start - 1e-12:
                sign = -math.copysign(1.0, theta)  # the reaction presses it on the floor
                mode, since = go(SPIN_UP)
        elif mode == SPIN_UP:
            ramp = min(1.0, (t - since) / max(c.spin_up_time, 1e-9))
            w_ref = sign * target * ramp
            cmd = max(-self._limit, min(self._limit, c.speed_gain * (w_ref - w)))
            if ramp >= 1.0 and abs(w) >= 0.98 * target:
                mode, since = go(BRAKE)  # motor off, pad on (Fig. 13)
        elif mode == BRAKE:
            if not lying and abs(theta) < math.radians(c.capture_deg):
                mode, since = go(FLIGHT)
            elif t - since > c.settle_time and lying and abs(rate) < 0.05:
                mode, since = go(FAILED)
        elif mode == FLIGHT:
            if abs(theta) < math.radians(c.capture_deg) and (
                    abs(theta) >= math.radians(c.capture_min_deg) or theta * rate < 0):
                mode, since = go(BALANCE)
            elif lying and t - since > c.settle_time:
                mode, since = go(FAILED)
        elif mode == BALANCE:
            if lying:
                mode, since = go(FAILED)
        elif mode == FAILED:
            if attempts < c.retries and target * c.retry_factor <= c.max_speed_rpm * 2 * math.pi / 60:
                attempts += 1
                target *= c.retry_factor
                mode, since = go(LYING)
            else:
                mode, since = go(STOPPED)
        discrete_state.set_value(self._x, [mode, since, attempts, target, sign, cmd])
