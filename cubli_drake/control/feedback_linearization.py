"""Quaternion feedback linearization for a three-wheel cube on its corner (paper 003).

The law (paper 003 section IV, eqs. (99), (117), (126)-(127), gains (134)), with every
model term taken from the plant's mass properties (``cubli_drake.plant.mass_properties``)
rather than from the paper's closed forms, which carry errors (below):

1. Feedback linearization (eq. 99).  With the wheels symmetric about their axes, the
   plant's body equation is exactly

       Ibar_c w_dot = -w x (I_O w + I_w w_w) + tau_g(q) - tau + tau_f(w_w),

   (I_O: inertia about the pivot O with the wheels rigid; Ibar_c = I_O - I_w; I_w the
   wheels' axial moments; tau_g = m r_c x g_B the gravity torque about O, g_B the gravity
   in the body frame; tau_f eq. (76), the bearing friction on the wheels).  So

       tau = -w x (I_O w + I_w w_w) + tau_g(q) + tau_f(w_w) - Ibar_c u

   gives w_dot = u exactly (``tests/test_feedback_linearization.py`` checks it against
   the plant's own accelerations).
2. State regulator (eq. 126, Paielli and Bach 1993): the quaternion error
   q_e = conj(q) o q_r (= q_BR, the rotation from the body to the reference), its Gibbs
   vector sigma_e = q_e,vec / q_e0, the rate error w_e = R_BR w_r - w, and

       u = 2 (k_p - |w_e|^2 / 4) sigma_e + k_d w_e + w_e x w + R_BR w_r_dot
           - k_pw theta_w - k_dw w_w.

   For regulation (w_r = w_r_dot = 0) this is eq. (127) with its signs read from the
   linearized closed loop (129).
3. Gains (eq. 134) place the roll/pitch poles of the linearized loop at
   (s^2 + 2 zeta w_n s + w_n^2)(s + alpha zeta w_n)^2, with
   gamma = I_O,perp / I_a and delta = m g |r_c| / I_a from the plant (see below).

Discrepancies with paper 003 (the plant wins, numbers for cubli_usp):

- Eqs. (72), (77), (99): the gravity term mbar_c g l G(q) Gamma q (eq. (73)'s Gamma,
  mbar_c = m_s + 2 m_w) equals -2 tau_g: twice the plant's gravity torque, at every
  orientation (``test_paper003_gravity_term_is_twice_the_plant``).  Used as printed,
  eq. (99) would over-compensate gravity by a factor 2.  The plant's coefficient is
  m g |r_c| = 0.8920 N m (= mbar_c g l sqrt(3) / 2).  Same factor as eq. (94).
- Eq. (131): delta = mbar_c g l sqrt(3) / I_w = 2 m g |r_c| / I_w, the same factor 2.
  With it, eq. (134) would put the wheel poles at -0.479 +- 0.570j instead of the
  designed double pole -1.167, and the fast pair at -6.52 +- 6.42j, not -5.84 +- 5.84j.
- Eqs. (75), (77): w_w_dot = I_w^-1 tau is the equation of the wheel's absolute speed;
  the wheel speeds are relative to the body (eq. 44, and measured so), for which
  I_w (w_dot + w_w_dot) = tau.  With w_dot = u this gives gamma = I_O,perp / I_a =
  (Ibar_perp + I_a) / I_a = 105.755, not eq. (131)'s Ibar_perp / I_a = 104.755
  (and beta + 1 about the vertical).  With the paper's gamma the designed double pole
  -1.1673 splits into -1.1666 +- 0.0195j (the fast pair moves by 0.2 %).
- Eq. (94): omega_n0 is sqrt(2) too large (docs/paper-notes.md); the default omega_n is
  the plant's corner pole sqrt(m g |r_c| / Ibar_perp) = 8.2538 rad/s.
- Eq. (75) approximates w x (I_w (w + w_w)) by w x (I_w w_w); the law uses the exact
  term (the two agree when the three axial moments are equal, as in cubli_usp, since
  then w x I_w w = 0).
- Eq. (127) as printed puts "- k_d w_e" under "wheel feedback" and eq. (126) repeats
  the feedforward; the signs used are those of the linearized loop (129).

Frames: quaternions are [w, x, y, z] of R_WB (Drake's convention; paper 003's q is the
same quaternion: its R(q) of eq. (28) is R_BW).  Angular velocity: body frame.  Wheel i
spins about body axis i; tau_i > 0 accelerates wheel i, the body feels -tau_i.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple, Union

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..estimation import cross3, quat_from_up, quat_multiply, quat_to_rotation  # noqa: F401  (re-exported)
from ..plant import GRAVITY, mass_properties
from ..robots import RobotSpec, WheelFriction, load_robot
from .base import FALL_LIMIT  # paper 000 section 4.2 ("lying" beyond 39 deg)
E_Z = np.array([0.0, 0.0, 1.0])


# ------------------------------------------------------------------------ checks


def _check(name: str, value, *, allow_zero: bool = False) -> float:
    """A finite positive (or non-negative) number, else ValueError naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {value!r} is not a number") from None
    ok = v >= 0.0 if allow_zero else v > 0.0
    if not (math.isfinite(v) and ok):
        raise ValueError(f"{name}: {value!r} must be {'>= 0' if allow_zero else '> 0'} and finite")
    return v


# ------------------------------------------------------------------ quaternions


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_about_z(angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def yaw_twist(q: np.ndarray) -> float:
    """The twist angle about world z of the rotation q (swing-twist decomposition,
    q = swing o twist_z with the swing about a horizontal axis)."""
    w, z = q[0], q[3]
    if abs(w) < 1e-12 and abs(z) < 1e-12:
        return 0.0  # a half turn about a horizontal axis: no defined twist
    return 2.0 * math.atan2(z, w)


def _normalized(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    n = math.sqrt(float(q @ q))
    if not (math.isfinite(n) and n > 0):
        raise ValueError(f"quaternion {q!r} has no direction")
    return q / n


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


# ------------------------------------------------------------------------ model


@dataclass(frozen=True)
class CubeModel:
    """The rigid-body model the controllers use, all of it from the plant's URDF.

    ``I_O``: inertia about the pivot O, wheels rigid; ``I_w``: the wheels' axial
    moments (wheel i about body axis i); ``Ibar_c = I_O - diag(I_w)``.
    """

    mass: float
    r_c: np.ndarray  # centre of mass from O, body frame [m]
    I_O: np.ndarray
    I_w: np.ndarray
    gravity: float = GRAVITY

    @classmethod
    def from_robot(cls, robot: Union[str, RobotSpec], gravity: float = GRAVITY) -> "CubeModel":
        mp = mass_properties(robot)
        axes = np.asarray(mp.wheel_axes_B)
        if axes.shape != (3, 3) or not np.allclose(axes, np.eye(3), atol=1e-9):
            raise ValueError(
                f"robot: {load_robot(robot).name!r} has wheel axes {axes.tolist()}; these "
                "controllers need three wheels about the body x, y, z axes"
            )
        return cls(mp.mass, np.asarray(mp.p_BoBcm, float).copy(), np.asarray(mp.I_O, float).copy(),
                   np.asarray(mp.wheel_axial, float).copy(), _check("gravity", gravity))

    @functools.cached_property
    def Ibar_c(self) -> np.ndarray:
        """(Cached: the controllers use it at every tick.)"""
        return self.I_O - np.diag(self.I_w)

    @functools.cached_property
    def up_B(self) -> np.ndarray:
        """The body direction that points up at the corner equilibrium (r_c / |r_c|)."""
        return self.r_c / np.linalg.norm(self.r_c)

    @property
    def m_g_rc(self) -> float:
        """m g |r_c|: the gravity torque coefficient [N m] (paper: mbar_c g l sqrt(3)/2)."""
        return self.mass * self.gravity * float(np.linalg.norm(self.r_c))

    def gravity_torque(self, R_WB: np.ndarray) -> np.ndarray:
        """tau_g = m r_c x g_B about O, body frame [N m]."""
        g_B = R_WB.T @ np.array([0.0, 0.0, -self.gravity])
        return self.mass * cross3(self.r_c, g_B)

    def gyroscopic(self, w: np.ndarray, w_w: np.ndarray) -> np.ndarray:
        """w x H, H = I_O w + I_w w_w the angular momentum about O (body frame)."""
        return cross3(w, self.I_O @ w + self.I_w * w_w)

    def _plane_moment(self, I: np.ndarray) -> float:
        """Mean moment of I about the axes perpendicular to r_c (equal for a cube)."""
        d = self.up_B
        e1 = np.cross(d, [1.0, 0.0, 0.0])
        if np.linalg.norm(e1) < 1e-6:
            e1 = np.cross(d, [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(d, e1)
        P = np.column_stack([e1, e2])
        return float(np.mean(np.linalg.eigvalsh(P.T @ I @ P)))

    @property
    def axial_wheel_moment(self) -> float:
        return float(np.mean(self.I_w))

    @property
    def Ibar_perp(self) -> float:
        """Ibar_c about a horizontal axis at the corner (paper: Ibar_cxx - Ibar_cxy)."""
        return self._plane_moment(self.Ibar_c)

    @property
    def I_O_perp(self) -> float:
        return self._plane_moment(self.I_O)

    @property
    def I_O_diag(self) -> float:
        """I_O about r_c (the vertical at the corner)."""
        d = self.up_B
        return float(d @ self.I_O @ d)

    @property
    def corner_pole(self) -> float:
        """The open-loop unstable pole on the corner, sqrt(m g |r_c| / Ibar_perp) [rad/s]."""
        return math.sqrt(self.m_g_rc / self.Ibar_perp)

    @property
    def gamma(self) -> float:
        """Eq. (131)'s gamma for relative wheel speeds: I_O,perp / I_a."""
        return self.I_O_perp / self.axial_wheel_moment

    @property
    def gamma_yaw(self) -> float:
        """The same about the vertical: I_O,diag / I_a (eq. (131)'s beta, + 1)."""
        return self.I_O_diag / self.axial_wheel_moment

    @property
    def delta(self) -> float:
        """Eq. (131)'s delta from the plant: m g |r_c| / I_a [1/s^2]."""
        return self.m_g_rc / self.axial_wheel_moment


def wheel_friction_torque(w_w: np.ndarray, friction: WheelFriction) -> np.ndarray:
    """Paper 003 eq. (76): sign(w) (tau_c + b_w |w| + c_d w^2), per wheel [N m]."""
    w_w = np.asarray(w_w, float)
    a = np.abs(w_w)
    return np.sign(w_w) * (friction.coulomb + friction.viscous * a + friction.drag * a * a)


# ------------------------------------------------------------------------ gains


@dataclass(frozen=True)
class FlGains:
    kp: float  # [1/s^2]
    kd: float  # [1/s]
    kpw: float  # [1/s^2]
    kdw: float  # [1/s]


def validate_design(zeta: float, omega_n: float, alpha: float) -> Tuple[float, float, float]:
    return (_check("zeta", zeta), _check("omega_n", omega_n),
            _check("alpha", alpha, allow_zero=True))


def fl_gains(zeta: float, omega_n: float, alpha: float, gamma: float, delta: float) -> FlGains:
    """Paper 003 eq. (134)."""
    zeta, omega_n, alpha = validate_design(zeta, omega_n, alpha)
    _check("gamma", gamma)
    _check("delta", delta)
    kpw = alpha**2 * zeta**2 * omega_n**4 / delta
    kdw = 2 * alpha * zeta * omega_n**3 * (1 + alpha * zeta**2) / delta
    kp = omega_n**2 * (1 + alpha * zeta**2 * (4 + alpha)) + gamma * kpw
    kd = 2 * zeta * omega_n * (1 + alpha) + gamma * kdw
    return FlGains(kp, kd, kpw, kdw)


def designed_roll_pitch_poles(zeta: float, omega_n: float, alpha: float) -> np.ndarray:
    """The four roots of (s^2 + 2 zeta w_n s + w_n^2)(s + alpha zeta w_n)^2."""
    zeta, omega_n, alpha = validate_design(zeta, omega_n, alpha)
    p = np.polymul([1.0, 2 * zeta * omega_n, omega_n**2],
                   np.polymul([1.0, alpha * zeta * omega_n], [1.0, alpha * zeta * omega_n]))
    return np.roots(p)


def yaw_poles(gains: FlGains, model: CubeModel) -> np.ndarray:
    """The linearized loop about the vertical: s^2 (s^2 + (k_d - g k_dw) s + (k_p - g k_pw)),
    g = I_O,diag / I_a; the double zero is the conserved vertical angular momentum."""
    g = model.gamma_yaw
    return np.concatenate([np.roots([1.0, gains.kd - g * gains.kdw, gains.kp - g * gains.kpw]),
                           [0.0, 0.0]])


# --------------------------------------------------------------------- reference


@dataclass(frozen=True)
class SinusoidalYaw:
    """Yaw reference about the world vertical, psi(t) = amplitude sin(2 pi f t + phase)
    added to the reference's yaw (paper 003 Exp. 2); t from the first sample."""

    amplitude: float = math.radians(30.0)  # [rad]
    frequency: float = 0.2  # [Hz]
    phase: float = 0.0  # [rad]

    def __post_init__(self):
        if not math.isfinite(self.amplitude):
            raise ValueError(f"yaw_reference.amplitude: {self.amplitude!r} must be finite")
        _check("yaw_reference.frequency", self.frequency)
        if not math.isfinite(self.phase):
            raise ValueError(f"yaw_reference.phase: {self.phase!r} must be finite")

    def __call__(self, t: float) -> Tuple[float, float, float]:
        w = 2 * math.pi * self.frequency
        a = w * t + self.phase
        return (self.amplitude * (math.sin(a) - math.sin(self.phase)),
                self.amplitude * w * math.cos(a),
                -self.amplitude * w * w * math.sin(a))


@dataclass(frozen=True)
class Reference:
    """The reference at one instant: q_WR, and w_r, w_r_dot expressed in the reference frame."""

    q: np.ndarray
    w: np.ndarray
    w_dot: np.ndarray


# -------------------------------------------------------------------- controller


class CornerAttitudeController(LeafSystem):
    """What both corner controllers share: ports, zero-order hold, saturation, reference,
    fall detector.  Subclasses implement ``torque_law``.

    Inputs: ``quaternion`` (4, [w, x, y, z] of R_WB), ``angular_velocity`` (3, body frame),
    ``wheel_angle`` (3) and ``wheel_speed`` (3), relative to the body.
    Outputs: ``torque`` (3) [N m], held between ticks, saturated at +-torque_limit;
    ``fallen`` (1), latched; ``reference_quaternion`` (4), the current reference q_WR.

    Each tick (every ``period``, and once at initialization) computes the torque from the
    inputs and stores it in discrete state.  The first sample latches the reference's yaw
    (``yaw_from_first_sample``) and the start time of the yaw reference.
    """

    def __init__(
        self,
        robot: Union[str, RobotSpec] = "cubli_usp",
        *,
        zeta: float = math.sqrt(2) / 2,
        omega_n: Optional[float] = None,
        alpha: float = 0.2,
        period: Optional[float] = None,
        torque_limit: Optional[float] = None,
        reference: Union[str, Sequence[float]] = "corner",
        yaw_from_first_sample: bool = True,
        yaw_reference: Optional[SinusoidalYaw] = None,
        friction_compensation: bool = True,
        fall_limit: float = FALL_LIMIT,
        gravity: float = GRAVITY,
        start: float = 0.0,
    ):
        super().__init__()
        spec = load_robot(robot)
        self._spec = spec
        self.model = CubeModel.from_robot(spec, gravity)
        if omega_n is None:
            omega_n = self.model.corner_pole
        self.zeta, self.omega_n, self.alpha = validate_design(zeta, omega_n, alpha)
        self.gains = fl_gains(self.zeta, self.omega_n, self.alpha, self.model.gamma, self.model.delta)
        self.period = _check("period", spec.controller_period if period is None else period)
        if torque_limit is None:
            torque_limit = spec.motor.torque_limit if spec.motor.torque_limit > 0 else math.inf
        if not (isinstance(torque_limit, (int, float)) and torque_limit > 0):
            raise ValueError(f"torque_limit: {torque_limit!r} must be > 0")
        self.torque_limit = float(torque_limit)
        lim = float(fall_limit) if isinstance(fall_limit, (int, float)) else float("nan")
        if not (0.0 < lim <= math.pi):
            raise ValueError(f"fall_limit: {fall_limit!r} must be in (0, pi] rad")
        self.fall_limit = lim
        if not (isinstance(start, (int, float)) and math.isfinite(start) and start >= 0):
            raise ValueError(f"start: {start!r} must be >= 0 s")
        # Before ``start`` the output is zero and nothing latches (an estimator's start-up).
        self.start = float(start)
        if isinstance(reference, str):
            if reference != "corner":
                raise ValueError(f"reference: {reference!r} must be 'corner' or a quaternion")
            self.q_ref = _corner_quaternion(self.model.up_B)
        else:
            q = np.asarray(reference, float)
            if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) == 0:
                raise ValueError(f"reference: {reference!r} must be a nonzero quaternion [w, x, y, z]")
            self.q_ref = q / np.linalg.norm(q)
        self.yaw_from_first_sample = bool(yaw_from_first_sample)
        if yaw_reference is not None and not isinstance(yaw_reference, SinusoidalYaw):
            raise ValueError(f"yaw_reference: {yaw_reference!r} must be a SinusoidalYaw or None")
        self.yaw_reference = yaw_reference
        self.friction_compensation = bool(friction_compensation)
        self.friction = spec.wheel_friction

        self.DeclareVectorInputPort("quaternion", 4)
        self.DeclareVectorInputPort("angular_velocity", 3)
        self.DeclareVectorInputPort("wheel_angle", 3)
        self.DeclareVectorInputPort("wheel_speed", 3)
        self._torque_index = self.DeclareDiscreteState(3)
        self._fallen_index = self.DeclareDiscreteState(1)
        # [initialized, yaw of the reference, time of the first sample]
        self._latch_index = self.DeclareDiscreteState(3)
        self.DeclareStateOutputPort("torque", self._torque_index)
        self.DeclareStateOutputPort("fallen", self._fallen_index)
        self.DeclareVectorOutputPort("reference_quaternion", 4, self._calc_reference_output,
                                     {self.time_ticket(), self.xd_ticket()})
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    # ------------------------------------------------------------------ reference

    def reference_at(self, t: float, yaw0: float = 0.0, t0: float = 0.0) -> Reference:
        """q_WR(t) = Rz(yaw0 + psi(t - t0)) q_ref; w_r and w_r_dot in the reference frame."""
        if self.yaw_reference is None:  # a fixed reference: one per latched yaw
            cached = self.__dict__.get("_fixed_reference")
            if cached is None or cached[0] != yaw0:
                q = quat_multiply(quat_about_z(yaw0), self.q_ref)
                cached = (yaw0, Reference(q, np.zeros(3), np.zeros(3)))
                self.__dict__["_fixed_reference"] = cached
            return cached[1]
        psi, psi_d, psi_dd = self.yaw_reference(t - t0)
        q = quat_multiply(quat_about_z(yaw0 + psi), self.q_ref)
        R_RW = quat_to_rotation(q).T
        return Reference(q, R_RW @ (E_Z * psi_d), R_RW @ (E_Z * psi_dd))

    def set_reference_yaw(self, context, yaw: float, t0: float = 0.0) -> None:
        """Latch the reference's yaw and the yaw reference's start time by hand."""
        context.SetDiscreteState(self._latch_index, [1.0, float(yaw), float(t0)])

    def _latch(self, context, q: np.ndarray) -> np.ndarray:
        latch = np.array(context.get_discrete_state(self._latch_index).value())
        if latch[0] < 0.5:
            yaw0 = yaw_twist(quat_multiply(q, quat_conj(self.q_ref))) if self.yaw_from_first_sample else 0.0
            latch = np.array([1.0, yaw0, context.get_time()])
        return latch

    def _calc_reference_output(self, context, output: BasicVector):
        latch = context.get_discrete_state(self._latch_index).value()
        yaw0, t0 = (latch[1], latch[2]) if latch[0] > 0.5 else (0.0, context.get_time())
        output.SetFromVector(self.reference_at(context.get_time(), yaw0, t0).q)

    def tilt(self, q: np.ndarray, q_r: np.ndarray) -> float:
        """Angle between the centre of mass direction and the reference's [rad]."""
        up = self.model.up_B
        a = quat_to_rotation(q) @ up
        b = quat_to_rotation(q_r) @ up
        c = cross3(a, b)
        return math.atan2(math.sqrt(float(c @ c)), float(a @ b))

    # ------------------------------------------------------------------ the tick

    def _update(self, context, discrete_state):
        if context.get_time() < self.start - 1e-12:
            return
        q = np.asarray(self.get_input_port(0).Eval(context), float)
        w = np.asarray(self.get_input_port(1).Eval(context), float)
        th_w = np.asarray(self.get_input_port(2).Eval(context), float)
        w_w = np.asarray(self.get_input_port(3).Eval(context), float)
        qq = float(q @ q)
        ok = math.isfinite(qq + float(w.sum() + th_w.sum() + w_w.sum())) and qq > 1e-18
        if not ok:  # a bad sample: hold still, never send NaN to a motor
            discrete_state.get_mutable_vector(self._torque_index).SetFromVector(np.zeros(3))
            return
        q = q / math.sqrt(qq)
        latch = self._latch(context, q)
        discrete_state.get_mutable_vector(self._latch_index).SetFromVector(latch)
        ref = self.reference_at(context.get_time(), latch[1], latch[2])
        fallen = context.get_discrete_state(self._fallen_index).value()[0] > 0.5
        if not fallen and self.tilt(q, ref.q) > self.fall_limit:
            fallen = True
        tau = np.zeros(3)
        if not fallen:
            tau = np.asarray(self.torque_law(q, w, th_w, w_w, ref), float)
            if not math.isfinite(float(tau.sum())):
                tau = np.zeros(3)
            tau = np.minimum(np.maximum(tau, -self.torque_limit), self.torque_limit)
        discrete_state.get_mutable_vector(self._fallen_index).SetFromVector([1.0 if fallen else 0.0])
        discrete_state.get_mutable_vector(self._torque_index).SetFromVector(tau)

    def torque_law(self, q, w, th_w, w_w, ref: Reference) -> np.ndarray:
        """The unsaturated wheel torques [N m]."""
        raise NotImplementedError

    def friction_feedforward(self, w_w: np.ndarray) -> np.ndarray:
        if not self.friction_compensation:
            return np.zeros(3)
        return wheel_friction_torque(w_w, self.friction)


class FeedbackLinearization(CornerAttitudeController):
    """Paper 003's quaternion feedback linearization with wheel feedback, eqs. (99), (126),
    gains (134); see the module docstring.

    ``FeedbackLinearization(robot="cubli_usp", *, zeta=sqrt(2)/2, omega_n=None (the plant's
    corner pole), alpha=0.2, period=None (the spec's, 5 ms), torque_limit=None (the spec's
    motor.torque_limit), reference="corner" or a quaternion q_WR, yaw_from_first_sample=True,
    yaw_reference=None or SinusoidalYaw(...), friction_compensation=True, fall_limit=39 deg)``
    """

    def commanded_acceleration(self, q, w, th_w, w_w, ref: Reference) -> np.ndarray:
        """u of eq. (126): the body angular acceleration the law asks for [rad/s^2]."""
        g = self.gains
        q = _normalized(q)
        q_e = quat_multiply(quat_conj(q), ref.q)  # q_BR
        if q_e[0] < 0.0:
            q_e = -q_e  # the short way round (sigma_e is the same)
        sigma = q_e[1:] / max(q_e[0], 1e-9)
        R_BR = quat_to_rotation(q_e)
        w_e = R_BR @ ref.w - w
        return (2.0 * (g.kp - 0.25 * float(w_e @ w_e)) * sigma + g.kd * w_e + cross3(w_e, w)
                + R_BR @ ref.w_dot - g.kpw * np.asarray(th_w) - g.kdw * np.asarray(w_w))

    def torque_law(self, q, w, th_w, w_w, ref: Reference) -> np.ndarray:
        m = self.model
        q = _normalized(q)
        u = self.commanded_acceleration(q, w, th_w, w_w, ref)
        return (-m.gyroscopic(w, w_w) + m.gravity_torque(quat_to_rotation(q))
                + self.friction_feedforward(w_w) - m.Ibar_c @ u)


def _corner_quaternion(up_B: np.ndarray) -> np.ndarray:
    """q_WR of the corner equilibrium: the smallest rotation taking up_B to world z
    (paper 003's q_u of eq. (82) for a cube with r_c along the diagonal)."""
    return quat_from_up(up_B)
