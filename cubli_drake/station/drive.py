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

The law is written once (``MotorLaw.signals``, ``WheelFrictionModel.torque``), generic
over the scalar: evaluated on numpy arrays it is the reference (``MotorLaw.evaluate``),
evaluated on ``pydrake.symbolic`` variables it is the expressions of the Drake systems.
In a station (``make_motor``) the whole drive is two C++ systems: a ``Multiplexer``
(``DriveInputs``: the command, the plant state, and whatever else a drive system reads,
e.g. the brakes' engaged flags) and one ``SymbolicVectorSystem`` computing every wheel's
torque from it; the motor's other signals (``motor_torque``, ``friction``, ``current``,
``voltage``) are one more SymbolicVectorSystem each, added only when asked for
(``signals=``).  Nothing runs in Python per step, and the systems convert to AutoDiffXd
for Linearize.  ``build_voltage_motor`` and ``build_torque_motor`` give the same law as a
Diagram of its own, with ``command`` and ``wheel_speed`` inputs and every signal as an
output, for tests and analysis.

Bit for bit the same arithmetic as the Drake primitives the drive was built from before
(Gain, Adder, Saturation, LinearSystem): the constants are the same doubles (R_m / K_t,
1 / R_m, ...), each product and sum is the same operation, and every saturation is a
min(max(x, lo), hi) (with +-inf where there is no limit, an exact identity that also
keeps Drake's symbolic simplifier from folding K_t into 1 / R_m).  Drake evaluates a
sum of more than two terms in its own order of terms (kind, then variable id); the only
such sum here, motor torque - Coulomb/drag friction - viscous friction, comes out in the
order the Adders had.  tests/test_motor.py checks both against the primitives, bit for
bit.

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
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
from pydrake import symbolic
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer, SymbolicVectorSystem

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

        v is clipped at the supply and i at max_current, as the Drake system does
        (``MotorLaw`` with the driver "voltage")."""
        return MotorLaw("voltage", self, driver="voltage").evaluate(voltage, speed)["motor_torque"]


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
class ScalarOps:
    """The functions besides + - * / that the motor law uses, for one kind of scalar:
    ``tanh``, ``square`` and ``clamp(x, lo, hi) = min(max(x, lo), hi)``.

    On numpy arrays (``NUMPY``) tanh and square are the C library's ``tanh`` and
    ``pow(x, 2)``, what Drake's symbolic evaluation calls: numpy's own ``np.tanh`` differs
    from it in the last bit for about one argument in ten, and ``x * x`` from
    ``pow(x, 2)`` for about one in 1e3.  So the numpy law gives the Drake systems'
    doubles exactly."""

    tanh: Callable
    square: Callable
    clamp: Callable


def _elementwise(f):
    def g(x, *args):
        if isinstance(x, np.ndarray):
            return np.array([f(v, *args) for v in x.ravel()], dtype=object).reshape(x.shape)
        return f(x, *args)
    return g


def _libm(f):
    return np.vectorize(f, otypes=[float])


NUMPY = ScalarOps(_libm(math.tanh), _libm(lambda x: math.pow(x, 2.0)),
                  np.clip)  # np.clip is minimum(maximum(x, lo), hi)
SYMBOLIC = ScalarOps(_elementwise(symbolic.tanh),
                     _elementwise(lambda x: x * x),  # Drake makes it pow(x, 2)
                     _elementwise(lambda x, lo, hi: symbolic.min(symbolic.max(x, lo), hi)))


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

    def torque(self, speed, ops: ScalarOps = NUMPY):
        """tau_f [N m] at wheel speed(s) w [rad/s]: on numpy arrays (the default ``ops``),
        or on symbolic variables (``ops=SYMBOLIC``), the Drake systems' expression."""
        if ops is NUMPY:
            speed = np.asarray(speed, float)
        f = ops.tanh(speed / self.speed_band) * (self.coulomb + self.drag * ops.square(speed))
        if self.include_viscous:
            f = f + self.viscous * speed
        return f


@dataclass(frozen=True)
class MotorLaw:
    """One robot's motor law, for identical motors on each wheel: the model (``voltage``
    or ``torque``), its constants, the driver (voltage model) and the wheel friction.
    ``motor_law(cube)`` builds it from a plant's robot spec and validates it; the Drake
    systems (``make_motor``, ``build_voltage_motor``, ``build_torque_motor``) evaluate
    ``signals`` on symbolic variables, ``evaluate`` on numpy arrays."""

    model: str
    constants: object  # VoltageMotorConstants | TorqueMotorConstants
    friction: WheelFrictionModel = WheelFrictionModel()
    driver: Optional[str] = None  # voltage model: compensated | pwm | voltage
    include_inductance: bool = False  # voltage model: the armature current is a state
    time_step: float = 0.0  # of that state: > 0 discrete (exact ZOH), 0 continuous
    # The motor's true K_t (and K_e) over ``constants``' (which the driver uses): the
    # spec's ``motor.torque_constant_scale``.  Voltage model: the back-EMF and the torque
    # per ampere; torque model: the delivered torque per commanded torque.
    torque_constant_scale: float = 1.0

    def validate(self, where: str = "motor") -> None:
        _choice(where, "motor.model", self.model, MOTOR_MODELS)
        self.constants.validate(where)
        self.friction.validate(where)
        _check(where, "time_step", self.time_step)
        _check(where, "motor.torque_constant_scale", self.torque_constant_scale, positive=True)
        if self.model == "voltage":
            _choice(where, "driver", self.driver, DRIVERS)

    @property
    def has_current_state(self) -> bool:
        """Whether the armature current is a state (voltage model with inductance)."""
        return (self.model == "voltage" and self.include_inductance
                and self.constants.inductance > 0.0)

    @property
    def signal_names(self) -> List[str]:
        """The signals ``signals`` returns, in this order."""
        if self.model == "voltage":
            return ["torque", "motor_torque", "friction", "current", "voltage"]
        names = ["torque", "motor_torque", "friction"]
        return names + (["current"] if self.constants.torque_constant > 0.0 else [])

    @property
    def full_command(self) -> float:
        """The command of a driver stuck at full output (``laws.faults.MotorStuck``): the
        supply voltage for the ``voltage`` driver, else the stall torque K_t V / R_m (the
        compensated driver then clips at the supply at any wheel speed up to no-load) or
        the current driver's torque limit, at most the spec's torque or current limit;
        inf when the motor has no limit."""
        c = self.constants
        if self.model == "voltage":
            if self.driver == "voltage":
                return c.supply_voltage
            return min(c.stall_torque, c.torque_constant * c.max_current)
        return c.max_torque

    def supply_voltage(self, command, speed, ops: ScalarOps = NUMPY):
        """The armature voltage [V]: the driver's, clipped at +-supply_voltage."""
        c = self.constants
        if self.driver == "voltage":
            v = command
        else:
            v = (c.resistance / c.torque_constant) * command  # R_m / K_t [V / N m]
            if self.driver == "compensated":
                v = v + c.back_emf_constant * speed
        return ops.clamp(v, -c.supply_voltage, c.supply_voltage)

    def armature_drive(self, voltage, speed):
        """v - K_e w [V], what drives the current through R_m (and L_a)."""
        return voltage + (-(self.torque_constant_scale * self.constants.back_emf_constant)) * speed

    def current_rate(self, current, drive):
        """The armature current's next value (discrete state) or its derivative
        (continuous) [A or A/s], from ``drive`` = v - K_e w."""
        c = self.constants
        tau_e = c.electrical_time_constant
        if self.time_step > 0.0:  # exact zero-order-hold discretisation
            a = math.exp(-self.time_step / tau_e)
            return a * current + ((1.0 - a) / c.resistance) * drive
        return (-1.0 / tau_e) * current + (1.0 / c.inductance) * drive

    def signals(self, command, speed, ops: ScalarOps = NUMPY, current=None) -> Dict[str, object]:
        """Every signal of the law at ``command`` (N m; V for driver "voltage") and wheel
        ``speed`` [rad/s, relative to the body]: ``torque`` (onto the wheel joint: motor
        torque - friction), ``motor_torque`` (K_t i, or the limited command), ``friction``
        (tau_f), ``current`` [A] and ``voltage`` [V, voltage model].  ``current``: the
        armature current state where it is one (``has_current_state``); else the steady
        current (L_a di/dt = 0)."""
        c = self.constants
        f = self.friction.torque(speed, ops)
        if self.model == "voltage":
            v = self.supply_voltage(command, speed, ops)
            i = (1.0 / c.resistance) * self.armature_drive(v, speed) if current is None else current
            i = ops.clamp(i, -c.max_current, c.max_current)
            tm = (self.torque_constant_scale * c.torque_constant) * i
            out = {"motor_torque": tm, "current": i, "voltage": v}
        else:
            tm = ops.clamp(command, -c.max_torque, c.max_torque)  # the driver's current
            current = (1.0 / c.torque_constant) * tm if c.torque_constant > 0.0 else None
            if self.torque_constant_scale != 1.0:
                tm = self.torque_constant_scale * tm
            out = {"motor_torque": tm}
            if current is not None:
                out["current"] = current
        out["friction"] = f
        out["torque"] = tm - f
        return out

    def evaluate(self, command, speed) -> Dict[str, np.ndarray]:
        """``signals`` on numpy arrays, the armature current steady."""
        return self.signals(np.asarray(command, float), np.asarray(speed, float))


def motor_law(cube, *, model: Optional[str] = None, driver: str = "compensated",
              back_emf: str = "si", include_viscous: Optional[bool] = None,
              coulomb_speed_band: float = DEFAULT_COULOMB_SPEED_BAND,
              include_inductance: bool = False, where: Optional[str] = None) -> MotorLaw:
    """The motor law of a plant's robot (``cube.robot``), validated: the spec's motor
    model unless ``model`` is given; driver and back_emf apply to the voltage model
    (module docstring, KE_RESOLUTION); include_viscous: whether the motor applies the
    wheel's viscous friction, default only when the plant does not
    (``not cube.config.joint_damping``)."""
    spec = cube.robot
    where = where or f"robot {spec.name!r} motor"
    model = spec.motor.model if model is None else model
    _choice(where, "motor.model", model, MOTOR_MODELS)
    if include_viscous is None:
        include_viscous = not cube.config.joint_damping
    friction = WheelFrictionModel(spec.wheel_friction.coulomb, spec.wheel_friction.viscous,
                                  spec.wheel_friction.drag, bool(include_viscous),
                                  coulomb_speed_band)
    friction.validate(where)
    _check_coulomb_band(cube, friction, where)
    if model == "voltage":
        _choice(where, "driver", driver, DRIVERS)
        law = MotorLaw("voltage", voltage_constants(spec.motor, back_emf, where), friction,
                       driver, include_inductance, cube.plant.time_step(),
                       torque_constant_scale=spec.motor.torque_constant_scale)
    else:
        law = MotorLaw("torque", torque_constants(spec.motor, where), friction,
                       torque_constant_scale=spec.motor.torque_constant_scale)
    law.validate(where)
    return law


# ----------------------------------------------------------------------------- systems


class SignalMux:
    """One ``Multiplexer`` of named parts and the symbolic variables of its output, for
    SymbolicVectorSystems that read any of the parts (``add_map``): several maps then
    share one multiplexer.  The variables are created in the multiplexer's order (Drake
    evaluates a product of two variables in the order of their ids)."""

    def __init__(self, builder: DiagramBuilder, parts: Sequence[Tuple[str, int]], name: str):
        self._index = {part: k for k, (part, _) in enumerate(parts)}
        if len(self._index) != len(parts) or any(size < 1 for _, size in parts):
            raise MotorConfigError(f"{name}: parts must have distinct names and sizes >= 1, "
                                   f"got {list(parts)}")
        self.name = name
        self.variables = {part: symbolic.MakeVectorVariable(size, part) for part, size in parts}
        self.mux = builder.AddSystem(Multiplexer([size for _, size in parts]))
        self.mux.set_name(name)

    def input_port(self, part: str):
        """The multiplexer's input for ``part``."""
        if part not in self._index:
            raise MotorConfigError(f"{self.name}: no part {part!r}; parts: {list(self._index)}")
        return self.mux.get_input_port(self._index[part])

    @property
    def vector(self) -> np.ndarray:
        """Every variable, in the multiplexer's order."""
        return np.concatenate([self.variables[p] for p in self._index])

    def add_map(self, builder: DiagramBuilder, name: str, outputs, state=(), dynamics=(),
                time_period: float = 0.0, continuous: bool = False):
        """A SymbolicVectorSystem y = f(parts) (``symbolic_system``) reading the multiplexer."""
        system = builder.AddSystem(symbolic_system(self.vector, outputs, state, dynamics,
                                                   time_period, continuous))
        system.set_name(name)
        builder.Connect(self.mux.get_output_port(), system.get_input_port())
        return system


class DriveInputs(SignalMux):
    """The drive's multiplexer: ``command`` (when ``num_commands`` > 0), the ``extra``
    parts (e.g. the brakes' engaged flags) and ``plant_state``, connected here to the
    plant's state output."""

    def __init__(self, builder: DiagramBuilder, cube, num_commands: int,
                 extra: Sequence[Tuple[str, int]] = (), name: str = "drive_inputs"):
        plant = cube.plant
        nx = plant.num_positions() + plant.num_velocities()
        parts = ([("command", num_commands)] if num_commands > 0 else []) + list(extra) \
            + [("plant_state", nx)]
        super().__init__(builder, parts, name)
        self.cube = cube
        builder.Connect(plant.get_state_output_port(), self.input_port("plant_state"))

    def state_velocity(self, joint):
        """The plant state's variable of ``joint``'s (first) velocity."""
        nq = self.cube.plant.num_positions()
        return self.variables["plant_state"][nq + joint.velocity_start()]

    def wheel_speeds(self) -> np.ndarray:
        """The variables of the wheel speeds (relative to the body), wheel_joints order."""
        return np.array([self.state_velocity(j) for j in self.cube.wheel_joints])


def symbolic_system(inputs, outputs, state=(), dynamics=(), time_period: float = 0.0,
                    continuous: bool = False) -> SymbolicVectorSystem:
    """A C++ map from symbolic expressions.  A stateless SymbolicVectorSystem aborts a
    diagram with continuous state (Drake asks it for time derivatives it has not got):
    with ``continuous`` (the plant is) and no state, it carries one dummy continuous
    state whose derivative is zero."""
    state, dynamics = list(state), list(dynamics)
    if not state and continuous:
        d = symbolic.Variable("dummy")
        state, dynamics, time_period = [d], [0.0 * d], 0.0
    if state:
        return SymbolicVectorSystem(state=state, input=inputs, dynamics=dynamics,
                                    output=outputs, time_period=time_period)
    return SymbolicVectorSystem(input=inputs, output=outputs)


def _law_systems(builder: DiagramBuilder, law: MotorLaw, inputs: SignalMux, command, speed,
                 signals: Sequence[str], name: str, continuous: bool) -> Dict[str, object]:
    """One SymbolicVectorSystem per signal of ``law`` on the multiplexer's variables
    (``command`` and ``speed`` among them): ``name`` for the torque, ``{name}_{signal}``
    for the others.  Returns {signal: system}."""
    with np.errstate(invalid="ignore"):  # Drake's NaN-boxed expressions raise the flag
        return _law_systems_unguarded(builder, law, inputs, command, speed, signals, name,
                                      continuous)


def _law_systems_unguarded(builder, law, inputs, command, speed, signals, name, continuous):
    current = state = dynamics = ()
    period = 0.0
    if law.has_current_state:  # each system carries its own copy of the current
        current = symbolic.MakeVectorVariable(len(command), "armature_current")
        state = list(current)
        drive = law.armature_drive(law.supply_voltage(command, speed, SYMBOLIC), speed)
        dynamics = list(law.current_rate(current, drive))
        period = law.time_step
    values = law.signals(command, speed, SYMBOLIC, current=current if state else None)
    systems = {}
    for signal in signals:
        if signal not in values:
            raise MotorConfigError(f"motor '{name}': no signal {signal!r} in the {law.model} "
                                   f"model; it has {', '.join(law.signal_names)}")
        out = list(values[signal])
        system_name = name if signal == "torque" else f"{name}_{signal}"
        systems[signal] = inputs.add_map(builder, system_name, out, state, dynamics, period,
                                         continuous)
    return systems


def _standalone(law: MotorLaw, num_wheels, name: str) -> Diagram:
    """The law as a Diagram of its own: inputs ``command`` and ``wheel_speed`` (n each),
    every signal an output."""
    where = f"motor '{name}'"
    n = int(num_wheels)
    if n < 1:
        raise MotorConfigError(f"{where}: num_wheels must be >= 1, got {num_wheels!r}")
    law.validate(where)
    b = DiagramBuilder()
    bus = SignalMux(b, [("command", n), ("wheel_speed", n)], "inputs")
    b.ExportInput(bus.input_port("command"), "command")
    b.ExportInput(bus.input_port("wheel_speed"), "wheel_speed")
    command, speed = bus.variables["command"], bus.variables["wheel_speed"]
    systems = _law_systems(b, law, bus, command, speed, law.signal_names, "law", False)
    for signal, system in systems.items():
        b.ExportOutput(system.get_output_port(), signal)
    diagram = b.Build()
    diagram.set_name(name)
    return diagram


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
    """Driver + armature circuit + friction for ``num_wheels`` identical motors, as a
    Diagram of its own.

    Inputs: ``command`` (n; N m, or V with driver="voltage"), ``wheel_speed`` (n, rad/s,
    relative to the body).  Outputs: ``torque`` (n, N m, onto the wheel joints),
    ``motor_torque`` (K_t i), ``friction`` (tau_f), ``current`` (A), ``voltage`` (V,
    the saturated armature voltage).  With include_inductance the current is a state,
    discrete at ``time_step`` (> 0) or continuous (time_step = 0).
    """
    where = f"motor '{name}'"
    constants.validate(where)
    _choice(where, "driver", driver, DRIVERS)
    law = MotorLaw("voltage", constants, friction or WheelFrictionModel(), driver,
                   include_inductance, time_step)
    return _standalone(law, num_wheels, name)


def build_torque_motor(
    constants: TorqueMotorConstants,
    num_wheels: int,
    *,
    friction: Optional[WheelFrictionModel] = None,
    name: str = "torque_motor",
) -> Diagram:
    """A current-controlled driver + friction for ``num_wheels`` identical motors, as a
    Diagram of its own.

    Inputs: ``command`` (n, N m), ``wheel_speed`` (n, rad/s relative to the body).
    Outputs: ``torque`` (n, N m), ``motor_torque`` (the saturated command), ``friction``,
    and ``current`` (motor_torque / K_t [A]) when K_t is known.
    """
    constants.validate(f"motor '{name}'")
    law = MotorLaw("torque", constants, friction or WheelFrictionModel())
    return _standalone(law, num_wheels, name)


def motor_diagram(law: MotorLaw, num_wheels: int, name: str = "motor") -> Diagram:
    """``law`` as a Diagram of its own (``build_voltage_motor``, ``build_torque_motor``):
    what the analysis differentiates."""
    return _standalone(law, num_wheels, name)


# ----------------------------------------------------------------------------- factory


@dataclass
class MotorHandles:
    """What ``make_motor`` added."""

    system: object  # the SymbolicVectorSystem of the wheel torques
    command: object  # InputPort, n; connect the controller here (N m; V for driver "voltage")
    torque: object  # OutputPort, n, N m, wheel_joints order; drives the plant's actuation
    inputs: DriveInputs  # the multiplexer the drive's systems read
    law: MotorLaw
    signals: Dict[str, object]  # the extra signals asked for: OutputPorts by name

    @property
    def model(self) -> str:
        return self.law.model

    @property
    def driver(self) -> Optional[str]:
        return self.law.driver

    @property
    def constants(self):
        return self.law.constants

    @property
    def friction_model(self) -> WheelFrictionModel:
        return self.law.friction

    @property
    def motor_torque(self):
        """OutputPort, n, N m; K_t i (before friction), if asked for (else None)."""
        return self.signals.get("motor_torque")

    @property
    def friction(self):
        """OutputPort, n, N m; the friction tau_f subtracted, if asked for."""
        return self.signals.get("friction")

    @property
    def current(self):
        """OutputPort, n, A, if asked for (and the model knows it)."""
        return self.signals.get("current")

    @property
    def voltage(self):
        """OutputPort, n, V (voltage model), if asked for."""
        return self.signals.get("voltage")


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
    signals: Sequence[str] = (),
    inputs: Optional[DriveInputs] = None,
    connect: bool = True,
) -> MotorHandles:
    """Add the robot's motor model to ``builder`` and drive the plant's actuation with it.

    Two systems: a ``DriveInputs`` multiplexer ([command; plant state]; pass ``inputs``
    to share one that has a ``command`` part with other drive systems) and the
    SymbolicVectorSystem ``name`` of the wheel torques (``motor_law`` for the options).
    ``signals``: more of the law's outputs to compute ("motor_torque", "friction",
    "current", "voltage"), one SymbolicVectorSystem each.  connect=False leaves the
    plant's actuation input for the caller.  Where the plant's actuators are not in
    wheel order (no shipped robot), a MatrixGain maps the torques to the actuation.
    """
    spec = cube.robot
    where = f"robot {spec.name!r} motor '{name}'"
    n = len(cube.wheel_joints)
    if n == 0:
        raise MotorConfigError(f"{where}: the plant has no wheel joints (weld_wheels=True?)")
    law = motor_law(cube, model=model, driver=driver, back_emf=back_emf,
                    include_viscous=include_viscous, coulomb_speed_band=coulomb_speed_band,
                    include_inductance=include_inductance, where=where)
    if inputs is None:
        inputs = DriveInputs(builder, cube, n, name=f"{name}_inputs")
    if "command" not in inputs.variables or len(inputs.variables["command"]) != n:
        raise MotorConfigError(f"{where}: inputs {inputs.name!r} need a command part of {n}")
    plant = cube.plant
    continuous = plant.time_step() == 0.0
    wanted = ["torque"] + [s for s in signals if s != "torque"]
    systems = _law_systems(builder, law, inputs, inputs.variables["command"],
                           inputs.wheel_speeds(), wanted, name, continuous)
    torque = systems["torque"].get_output_port()
    if connect:
        builder.Connect(_to_actuation(builder, cube, name, torque),
                        plant.get_actuation_input_port())
    return MotorHandles(
        system=systems["torque"],
        command=inputs.input_port("command"),
        torque=torque,
        inputs=inputs,
        law=law,
        signals={s: systems[s].get_output_port() for s in wanted if s != "torque"},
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
    mapper = builder.AddSystem(MatrixGain(P))
    mapper.set_name(f"{name}_actuation_map")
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
