"""DC motor and driver models between a controller and the plant's wheel actuation.

A controller outputs a wheel torque command [N m] per wheel; the plant's actuation input
takes the torque the motor actually puts on each wheel joint [N m] (the plant applies the
reaction to the body itself).  The models here sit between the two::

    builder = DiagramBuilder()
    cube = add_cube_plant(builder, load_robot("cube1d"), PlantConfig(pivot="hinge"))
    motor = make_motor(builder, cube)          # reads cube.robot.motor, wheel_friction
    builder.Connect(controller.get_output_port(), motor.command)
    # motor.torque already drives cube.plant.get_actuation_input_port()

Two models, picked by the robot spec's ``motor.model``:

``voltage`` (paper 000, eqs. (4)-(5)): a driver turns the torque command into an armature
    voltage, saturated at +-supply_voltage; the armature current follows from
    v = R_m i + L_a di/dt + K_e w, and the motor torque is K_t i.  Drivers:

    - ``compensated`` (default): v = R_m tau_cmd / K_t + K_e w.  Inside the voltage
      envelope the wheel gets exactly tau_cmd; the back-EMF term uses the true wheel
      speed (an ideal speed measurement in the driver).
    - ``pwm``: v = R_m tau_cmd / K_t, the plain PWM reading of paper 000 (the command is
      the stall torque the duty cycle would give); the back-EMF then takes
      K_t K_e w / R_m off the delivered torque, as in eq. (6).
    - ``voltage``: the command port takes the armature voltage [V] itself.

    The inductance is neglected by default, as the paper does.  The electrical time
    constant is L_a / R_m = 3.6e-3 / 0.8158 = 4.41 ms (cube1d): within one 5 ms controller
    period a current step reaches 1 - exp(-5 / 4.41) = 68 %, so the lag is not small
    against the period, but it is against the balance loop: the upright pendulum's pole is
    ~7.3 rad/s, where the lag costs 1.8 deg of phase (7.5 deg at 30 rad/s).  Neglecting it
    is justified for balancing and bounce-up, not for sub-period current transients.
    ``include_inductance=True`` adds it as a first-order current lag, discretised exactly
    (zero-order hold) at the plant's step.

``torque`` (papers 001 and 003): a current-controlled driver (ESCON 50/5 in paper 003)
    delivers the command, saturated at the torque limit (spec motor.torque_limit, or
    K_t * current_limit, the smaller if both are set; none if neither).

Both subtract the wheel-bearing friction of paper 003 eq. (76),
tau_f(w) = sign(w) (tau_c + b_w |w| + c_d w^2), from the motor torque, with two changes:

- The viscous part b_w w is left out when the plant already applies it:
  ``PlantConfig.joint_damping`` (default on) puts the spec's wheel_friction.viscous on the
  wheel joints as joint damping (plant.add_cube_plant), and a second copy here would
  double it.  ``include_viscous`` says which; ``make_motor`` defaults it to
  ``not cube.config.joint_damping``.
- sign(w) is replaced by tanh(w / w_s) on the Coulomb and drag terms, w_s =
  ``coulomb_speed_band`` (default 0.1 rad/s, ~1 rpm): smooth and odd, equal to eq. (76)
  to double precision for |w| > 20 w_s (to 0.5 % at 3 w_s), and differentiable at w = 0
  (Drake's Linearize works through it; its slope there is tau_c / w_s, 0.0246 N m s/rad
  for cubli_usp, which a linearization at w = 0 sees as damping).  The friction is
  evaluated from the speed at the start of each plant step (explicit), which is stable and
  monotone when h tau_c / (w_s I_w) < 1; cubli_usp at h = 1 ms: 0.20.  ``make_motor``
  refuses a band that breaks it.

Every block is a Drake C++ primitive (Gain, Adder, Saturation, MatrixGain, LinearSystem,
PassThrough) or a SymbolicVectorSystem (the friction), inside a named Diagram: nothing
runs in Python per step, and the whole motor converts to AutoDiffXd for Linearize.

Known approximation: the plant's URDF effort limit (cube1d 0.946 N m, cubli_usp 0.5 N m)
clamps the sum motor torque - friction, so a full-torque command against the wheel's
motion loses the friction part (< 1 % of the limit).  And a plant effect, not the motor's:
while the hinge body rests on its joint limit (lying), the SAP solve (apparently its
relative convergence tolerance, ~1e-6 of the momentum) swallows a wheel torque below
~1e-6 I_w w / h (1.7e-4 N m at 518 rad/s, h = 1 ms), so the no-load speed on the floor
settles 2e-4 short of V / K_e (tests/test_motor.py).

Paper 000's K_e and n (Table 1: K_e = 1.78e-2, n = 30) -- see KE_RESOLUTION below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.symbolic import MakeVectorVariable, tanh
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    Gain,
    LinearSystem,
    MatrixGain,
    PassThrough,
    Saturation,
    SymbolicVectorSystem,
)

from ..model.plant import mass_properties
from ..model.robot import MotorSpec, WheelFriction

KE_RESOLUTION = """\
Paper 000 Table 1 prints K_e = 1.78e-2 "v web^-1 s" and n = 30 ("pulley ratio"), and
eq. (5) multiplies the back-EMF, but not the torque, by n.  Readings at the 20 V supply
of section 5 (no-load wheel speed w_0 = V / (K_e n)):

  printed   K_e n = 0.534 V s/rad          w_0 = 37.5 rad/s  =   358 rpm   (Fig. 19: 3000)
  K_e/krpm  1.70e-4 V s/rad                w_0 = 1.18e5 rad/s             (absurd)
  K_e/rpm   0.170 V s/rad                  w_0 = 118 rad/s   =  1124 rpm  (< 3000)
  table     K_e = 1.78e-2 V s/rad, n = 1   w_0 = 1124 rad/s  = 10730 rpm
  si        K_e = K_t = 38.6e-3 V s/rad    w_0 = 518 rad/s   =  4948 rpm  (used)

For a DC (or trapezoidal brushless) motor in SI units the back-EMF constant equals the
torque constant, K_e [V s/rad] = K_t [N m/A]: the back-EMF power K_e w i must equal the
mechanical power K_t i w.  The printed value is 2.17 times smaller than K_t = 38.6e-3,
which would let the motor deliver 2.17 times the power it draws.  n cannot be a gear
between rotor and wheel either: a gear scales the wheel torque by n as well, which eq. (5)
does not, and the wheel speed is read from the motor's own encoder (section 2.3).
The code uses the 'si' reading: K_e = K_t = 38.6e-3 V s/rad, n = 1 (the spec's
back_emf_constant and gear_ratio are not used by the voltage model).  Then at 20 V:
no-load speed 518.1 rad/s (4948 rpm), stall torque K_t V / R_m = 0.9463 N m, and at
3000 rpm the back-EMF is 12.1 V, leaving 0.372 N m; mechanical time constant of the wheel
I_w R_m / (K_t K_e) = 0.179 s.  The other readings stay selectable (back_emf='table' or
'printed') to reproduce the inconsistency.
"""

MOTOR_MODELS = ("voltage", "torque")
DRIVERS = ("compensated", "pwm", "voltage")
BACK_EMF_READINGS = ("si", "table", "printed")
DEFAULT_COULOMB_SPEED_BAND = 0.1  # rad/s


class MotorConfigError(ValueError):
    """A motor option or constant is invalid; the message names the field and the value."""


def _check(where: str, name: str, value: float, positive: bool = False) -> None:
    ok = math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)
    if not ok:
        need = "positive" if positive else "non-negative"
        raise MotorConfigError(f"{where}: {name} must be {need} and finite, got {value!r}")


def _choice(where: str, name: str, value: str, allowed) -> None:
    if value not in allowed:
        raise MotorConfigError(
            f"{where}: {name} must be one of {', '.join(map(repr, allowed))}, got {value!r}"
        )


def _effective_limit(*limits: float) -> float:
    """The smallest positive limit; inf when none is set (0 means none)."""
    positive = [x for x in limits if x > 0.0]
    return min(positive) if positive else math.inf


# --------------------------------------------------------------------------- constants


@dataclass(frozen=True)
class VoltageMotorConstants:
    """Armature-circuit constants, wheel side, SI (paper 000 eqs. (4)-(5))."""

    torque_constant: float  # K_t [N m/A]
    resistance: float  # R_m [ohm]
    back_emf_constant: float  # K_e [V s/rad], times any ratio that applies
    supply_voltage: float  # [V]
    inductance: float = 0.0  # L_a [H]
    current_limit: float = 0.0  # [A]; 0 = none
    torque_limit: float = 0.0  # [N m]; 0 = none

    def validate(self, where: str = "voltage motor") -> None:
        for name in ("torque_constant", "resistance", "supply_voltage"):
            _check(where, name, getattr(self, name), positive=True)
        for name in ("back_emf_constant", "inductance", "current_limit", "torque_limit"):
            _check(where, name, getattr(self, name))

    @property
    def electrical_time_constant(self) -> float:
        """L_a / R_m [s]."""
        return self.inductance / self.resistance

    @property
    def no_load_speed(self) -> float:
        """V / K_e [rad/s] (inf without back-EMF)."""
        if self.back_emf_constant == 0.0:
            return math.inf
        return self.supply_voltage / self.back_emf_constant

    @property
    def stall_torque(self) -> float:
        """K_t V / R_m [N m], before the torque limit."""
        return self.torque_constant * self.supply_voltage / self.resistance

    @property
    def max_current(self) -> float:
        """The current the motor is held to [A]: current_limit, torque_limit / K_t."""
        return _effective_limit(self.current_limit, self.torque_limit / self.torque_constant)

    def steady_torque(self, voltage, speed):
        """Motor torque K_t i [N m] at armature voltage v and wheel speed w, L_a di/dt = 0.

        v is clipped at the supply and i at max_current, as the Drake system does.
        """
        v = np.clip(voltage, -self.supply_voltage, self.supply_voltage)
        i = (v - self.back_emf_constant * np.asarray(speed, float)) / self.resistance
        i = np.clip(i, -self.max_current, self.max_current)
        return self.torque_constant * i


def voltage_constants(motor: MotorSpec, back_emf: str = "si",
                      where: str = "motor") -> VoltageMotorConstants:
    """The voltage model's constants from a robot spec's motor (see KE_RESOLUTION).

    back_emf: ``si`` (K_e = K_t, no ratio; the default), ``table`` (spec K_e, no ratio),
    ``printed`` (spec K_e times gear_ratio, eq. (5) as printed).
    """
    _validate_motor_spec(motor, where)
    _choice(where, "back_emf", back_emf, BACK_EMF_READINGS)
    if back_emf == "si":
        k_e = motor.torque_constant
    elif back_emf == "table":
        k_e = motor.back_emf_constant
    else:
        k_e = motor.back_emf_constant * motor.gear_ratio
    c = VoltageMotorConstants(
        torque_constant=motor.torque_constant,
        resistance=motor.resistance,
        back_emf_constant=k_e,
        supply_voltage=motor.supply_voltage,
        inductance=motor.inductance,
        current_limit=motor.current_limit,
        torque_limit=motor.torque_limit,
    )
    c.validate(where)
    return c


@dataclass(frozen=True)
class TorqueMotorConstants:
    """A current-controlled driver: it delivers the command up to ``torque_limit``."""

    torque_limit: float = 0.0  # [N m]; 0 = none
    torque_constant: float = 0.0  # K_t [N m/A]; 0 = unknown (no current output)
    current_limit: float = 0.0  # [A]; 0 = none

    def validate(self, where: str = "torque motor") -> None:
        for name in ("torque_limit", "torque_constant", "current_limit"):
            _check(where, name, getattr(self, name))

    @property
    def max_torque(self) -> float:
        """min(torque_limit, K_t current_limit) over those set; inf if none."""
        return _effective_limit(self.torque_limit, self.torque_constant * self.current_limit)


def torque_constants(motor: MotorSpec, where: str = "motor") -> TorqueMotorConstants:
    _validate_motor_spec(motor, where)
    c = TorqueMotorConstants(
        torque_limit=motor.torque_limit,
        torque_constant=motor.torque_constant,
        current_limit=motor.current_limit,
    )
    c.validate(where)
    return c


def _validate_motor_spec(motor: MotorSpec, where: str) -> None:
    _choice(where, "motor.model", motor.model, MOTOR_MODELS)
    for name in ("torque_constant", "resistance", "inductance", "back_emf_constant",
                 "supply_voltage", "current_limit", "torque_limit"):
        _check(where, f"motor.{name}", getattr(motor, name))
    _check(where, "motor.gear_ratio", motor.gear_ratio, positive=True)


@dataclass(frozen=True)
class WheelFrictionModel:
    """Paper 003 eq. (76) with a smooth Coulomb term (module docstring).

    tau_f(w) = tanh(w / w_s) (tau_c + c_d w^2) + b_w w     (b_w w only if include_viscous)
    """

    coulomb: float = 0.0  # tau_c [N m]
    viscous: float = 0.0  # b_w [N m s/rad]
    drag: float = 0.0  # c_d [N m s^2/rad^2]
    include_viscous: bool = False
    speed_band: float = DEFAULT_COULOMB_SPEED_BAND  # w_s [rad/s]

    @staticmethod
    def from_spec(friction: WheelFriction, include_viscous: bool,
                  speed_band: float = DEFAULT_COULOMB_SPEED_BAND) -> "WheelFrictionModel":
        m = WheelFrictionModel(friction.coulomb, friction.viscous, friction.drag,
                               bool(include_viscous), speed_band)
        m.validate()
        return m

    def validate(self, where: str = "wheel friction") -> None:
        for name in ("coulomb", "viscous", "drag"):
            _check(where, f"wheel_friction.{name}", getattr(self, name))
        _check(where, "coulomb_speed_band", self.speed_band, positive=True)

    @property
    def is_zero(self) -> bool:
        b = self.viscous if self.include_viscous else 0.0
        return self.coulomb == 0.0 and self.drag == 0.0 and b == 0.0

    def torque(self, speed):
        """tau_f [N m] at wheel speed(s) w [rad/s], numpy; what the Drake system computes."""
        w = np.asarray(speed, float)
        f = np.tanh(w / self.speed_band) * (self.coulomb + self.drag * w * w)
        if self.include_viscous:
            f = f + self.viscous * w
        return f

    def _expressions(self, w):
        out = []
        for wi in w:
            e = tanh(wi / self.speed_band) * (self.coulomb + self.drag * wi * wi)
            if self.include_viscous:
                e = e + self.viscous * wi
            out.append(e)
        return out


# ----------------------------------------------------------------------------- systems


def _named(builder: DiagramBuilder, system, name: str):
    system = builder.AddSystem(system)
    system.set_name(name)
    return system


def _add_friction(builder, n, friction: Optional[WheelFrictionModel], speed_port,
                  torque_port):
    """Adds tau = motor torque - tau_f(w); exports "friction".  Returns the torque port."""
    if friction is None or friction.is_zero:
        zero = _named(builder, Gain(0.0, n), "wheel_friction")
        builder.Connect(speed_port, zero.get_input_port())
        builder.ExportOutput(zero.get_output_port(), "friction")
        return torque_port
    friction.validate()
    w = MakeVectorVariable(n, "w")
    f = _named(builder, SymbolicVectorSystem(input=w, output=friction._expressions(w)),
               "wheel_friction")
    builder.Connect(speed_port, f.get_input_port())
    builder.ExportOutput(f.get_output_port(), "friction")
    negate = _named(builder, Gain(-1.0, n), "friction_negate")
    builder.Connect(f.get_output_port(), negate.get_input_port())
    total = _named(builder, Adder(2, n), "net_wheel_torque")
    builder.Connect(torque_port, total.get_input_port(0))
    builder.Connect(negate.get_output_port(), total.get_input_port(1))
    return total.get_output_port()


def _saturation(builder, n, limit: float, name: str, port):
    if not math.isfinite(limit):
        return port
    sat = _named(builder, Saturation(-limit * np.ones(n), limit * np.ones(n)), name)
    builder.Connect(port, sat.get_input_port())
    return sat.get_output_port()


def build_voltage_motor(
    constants: VoltageMotorConstants,
    num_wheels: int,
    *,
    driver: str = "compensated",
    friction: Optional[WheelFrictionModel] = None,
    include_inductance: bool = False,
    time_step: float = 0.0,
    name: str = "voltage_motor",
) -> Diagram:
    """Driver + armature circuit + friction for ``num_wheels`` identical motors.

    Inputs: ``command`` (n; N m, or V with driver="voltage"), ``wheel_speed`` (n, rad/s,
    relative to the body).  Outputs: ``torque`` (n, N m, onto the wheel joints),
    ``motor_torque`` (K_t i), ``friction`` (tau_f), ``current`` (A), ``voltage`` (V,
    the saturated armature voltage).  With include_inductance the current is a state,
    discrete at ``time_step`` (> 0) or continuous (time_step = 0).
    """
    where = f"motor '{name}'"
    constants.validate(where)
    _choice(where, "driver", driver, DRIVERS)
    n = int(num_wheels)
    if n < 1:
        raise MotorConfigError(f"{where}: num_wheels must be >= 1, got {num_wheels!r}")
    _check(where, "time_step", time_step)
    K_t, R, K_e, V = (constants.torque_constant, constants.resistance,
                      constants.back_emf_constant, constants.supply_voltage)

    b = DiagramBuilder()
    cmd = _named(b, PassThrough(n), "command")
    speed = _named(b, PassThrough(n), "wheel_speed")
    b.ExportInput(cmd.get_input_port(), "command")
    b.ExportInput(speed.get_input_port(), "wheel_speed")

    # Driver: the armature voltage it asks for.
    if driver == "voltage":
        v_raw = cmd.get_output_port()
    else:
        to_volts = _named(b, Gain(R / K_t, n), "driver_gain")  # R_m / K_t [V / N m]
        b.Connect(cmd.get_output_port(), to_volts.get_input_port())
        v_raw = to_volts.get_output_port()
        if driver == "compensated":
            emf_ff = _named(b, Gain(K_e, n), "back_emf_compensation")
            b.Connect(speed.get_output_port(), emf_ff.get_input_port())
            v_sum = _named(b, Adder(2, n), "driver_voltage")
            b.Connect(v_raw, v_sum.get_input_port(0))
            b.Connect(emf_ff.get_output_port(), v_sum.get_input_port(1))
            v_raw = v_sum.get_output_port()
    supply = _named(b, Saturation(-V * np.ones(n), V * np.ones(n)), "supply_saturation")
    b.Connect(v_raw, supply.get_input_port())
    b.ExportOutput(supply.get_output_port(), "voltage")

    # Armature: v - K_e w across R_m (and L_a).
    emf = _named(b, Gain(-K_e, n), "back_emf")
    b.Connect(speed.get_output_port(), emf.get_input_port())
    drive = _named(b, Adder(2, n), "armature_voltage")
    b.Connect(supply.get_output_port(), drive.get_input_port(0))
    b.Connect(emf.get_output_port(), drive.get_input_port(1))
    eye = np.eye(n)
    if include_inductance and constants.inductance > 0.0:
        tau_e = constants.electrical_time_constant
        if time_step > 0.0:  # exact zero-order-hold discretisation
            a = math.exp(-time_step / tau_e)
            armature = LinearSystem(a * eye, (1.0 - a) / R * eye, eye, 0 * eye, time_step)
        else:
            armature = LinearSystem(-eye / tau_e, eye / constants.inductance, eye, 0 * eye)
    else:
        armature = Gain(1.0 / R, n)
    armature = _named(b, armature, "armature")
    b.Connect(drive.get_output_port(), armature.get_input_port())
    current = _saturation(b, n, constants.max_current, "current_limit",
                          armature.get_output_port())
    b.ExportOutput(current, "current")
    kt = _named(b, Gain(K_t, n), "torque_constant")
    b.Connect(current, kt.get_input_port())
    b.ExportOutput(kt.get_output_port(), "motor_torque")

    torque = _add_friction(b, n, friction, speed.get_output_port(), kt.get_output_port())
    b.ExportOutput(torque, "torque")
    diagram = b.Build()
    diagram.set_name(name)
    return diagram


def build_torque_motor(
    constants: TorqueMotorConstants,
    num_wheels: int,
    *,
    friction: Optional[WheelFrictionModel] = None,
    name: str = "torque_motor",
) -> Diagram:
    """A current-controlled driver + friction for ``num_wheels`` identical motors.

    Inputs: ``command`` (n, N m), ``wheel_speed`` (n, rad/s relative to the body).
    Outputs: ``torque`` (n, N m), ``motor_torque`` (the saturated command), ``friction``,
    and ``current`` (motor_torque / K_t [A]) when K_t is known.
    """
    where = f"motor '{name}'"
    constants.validate(where)
    n = int(num_wheels)
    if n < 1:
        raise MotorConfigError(f"{where}: num_wheels must be >= 1, got {num_wheels!r}")
    b = DiagramBuilder()
    cmd = _named(b, PassThrough(n), "command")
    speed = _named(b, PassThrough(n), "wheel_speed")
    b.ExportInput(cmd.get_input_port(), "command")
    b.ExportInput(speed.get_input_port(), "wheel_speed")
    motor_torque = _saturation(b, n, constants.max_torque, "torque_limit",
                               cmd.get_output_port())
    b.ExportOutput(motor_torque, "motor_torque")
    if constants.torque_constant > 0.0:
        amps = _named(b, Gain(1.0 / constants.torque_constant, n), "current")
        b.Connect(motor_torque, amps.get_input_port())
        b.ExportOutput(amps.get_output_port(), "current")
    torque = _add_friction(b, n, friction, speed.get_output_port(), motor_torque)
    b.ExportOutput(torque, "torque")
    diagram = b.Build()
    diagram.set_name(name)
    return diagram


# ----------------------------------------------------------------------------- factory


@dataclass
class MotorHandles:
    """What ``make_motor`` added.  Ports are the motor diagram's own."""

    system: Diagram
    command: object  # InputPort, n; connect the controller here (N m; V for driver "voltage")
    torque: object  # OutputPort, n, N m; already connected to the plant's actuation
    motor_torque: object  # OutputPort, n, N m; K_t i (before friction)
    friction: object  # OutputPort, n, N m; the friction tau_f subtracted
    current: Optional[object]  # OutputPort, n, A (None: torque model without K_t)
    voltage: Optional[object]  # OutputPort, n, V (voltage model only)
    wheel_speed: object  # OutputPort of the selector: wheel speeds relative to the body
    model: str
    driver: Optional[str]
    constants: object  # VoltageMotorConstants | TorqueMotorConstants
    friction_model: WheelFrictionModel


def make_motor(
    builder: DiagramBuilder,
    cube,
    *,
    name: str = "motor",
    model: Optional[str] = None,
    driver: str = "compensated",
    back_emf: str = "si",
    include_viscous: Optional[bool] = None,
    coulomb_speed_band: float = DEFAULT_COULOMB_SPEED_BAND,
    include_inductance: bool = False,
    connect: bool = True,
) -> MotorHandles:
    """Add the robot's motor model to ``builder`` and drive the plant's actuation with it.

    model: ``voltage`` or ``torque``; default the spec's motor.model.  driver and back_emf
    apply to the voltage model (module docstring, KE_RESOLUTION).  include_viscous:
    whether the motor applies the wheel's viscous friction; default: only when the plant
    does not (``not cube.config.joint_damping``).  connect=False leaves the plant's
    actuation input for the caller (e.g. to add a brake torque first).
    """
    spec = cube.robot
    where = f"robot {spec.name!r} motor '{name}'"
    model = spec.motor.model if model is None else model
    _choice(where, "motor.model", model, MOTOR_MODELS)
    n = len(cube.wheel_joints)
    if n == 0:
        raise MotorConfigError(f"{where}: the plant has no wheel joints (weld_wheels=True?)")
    if include_viscous is None:
        include_viscous = not cube.config.joint_damping
    friction = WheelFrictionModel(spec.wheel_friction.coulomb, spec.wheel_friction.viscous,
                                  spec.wheel_friction.drag, bool(include_viscous),
                                  coulomb_speed_band)
    friction.validate(where)
    _check_coulomb_band(cube, friction, where)

    if model == "voltage":
        constants = voltage_constants(spec.motor, back_emf, where)
        system = build_voltage_motor(
            constants, n, driver=driver, friction=friction,
            include_inductance=include_inductance, time_step=cube.plant.time_step(),
            name=name)
    else:
        constants = torque_constants(spec.motor, where)
        system = build_torque_motor(constants, n, friction=friction, name=name)
        driver = None
    builder.AddSystem(system)

    plant = cube.plant
    nq, nv = plant.num_positions(), plant.num_velocities()
    select = np.zeros((n, nq + nv))
    for i, joint in enumerate(cube.wheel_joints):
        select[i, nq + joint.velocity_start()] = 1.0
    selector = _named(builder, MatrixGain(select), f"{name}_wheel_speed_selector")
    builder.Connect(plant.get_state_output_port(), selector.get_input_port())
    builder.Connect(selector.get_output_port(), system.GetInputPort("wheel_speed"))

    if connect:
        builder.Connect(_to_actuation(builder, cube, name, system.GetOutputPort("torque")),
                        plant.get_actuation_input_port())

    def port(p):
        return system.GetOutputPort(p) if system.HasOutputPort(p) else None

    return MotorHandles(
        system=system,
        command=system.GetInputPort("command"),
        torque=system.GetOutputPort("torque"),
        motor_torque=system.GetOutputPort("motor_torque"),
        friction=system.GetOutputPort("friction"),
        current=port("current"),
        voltage=port("voltage"),
        wheel_speed=selector.get_output_port(),
        model=model,
        driver=driver,
        constants=constants,
        friction_model=friction,
    )


def actuation_map(cube) -> np.ndarray:
    """(num_actuators, n) matrix taking wheel torques (wheel_joints order) to actuation u."""
    B = cube.plant.MakeActuationMatrix()  # nv x nu
    P = np.zeros((B.shape[1], len(cube.wheel_joints)))
    for i, joint in enumerate(cube.wheel_joints):
        col = int(np.argmax(np.abs(B[joint.velocity_start(), :])))
        P[col, i] = 1.0
    return P


def _to_actuation(builder, cube, name, torque_port):
    P = actuation_map(cube)
    if P.shape[0] == P.shape[1] and np.array_equal(P, np.eye(P.shape[0])):
        return torque_port
    mapper = _named(builder, MatrixGain(P), f"{name}_actuation_map")
    builder.Connect(torque_port, mapper.get_input_port())
    return mapper.get_output_port()


def _check_coulomb_band(cube, friction: WheelFrictionModel, where: str) -> None:
    """Refuse a Coulomb band too narrow for the explicit friction at the plant's step."""
    h = cube.plant.time_step()
    if h <= 0.0 or friction.coulomb == 0.0:
        return
    I_w = float(np.min(mass_properties(cube.robot).wheel_axial))
    need = h * friction.coulomb / I_w
    if friction.speed_band < need:
        raise MotorConfigError(
            f"{where}: coulomb_speed_band {friction.speed_band!r} rad/s is too narrow for "
            f"the plant step {h} s (the friction would chatter); use >= {need:.3g} rad/s "
            f"(h tau_c / I_w)"
        )
