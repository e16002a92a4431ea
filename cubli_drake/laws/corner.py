"""Corner attitude controllers of paper 003: quaternion feedback linearization and its
linear Euler-angle baseline.

Feedback linearization (paper 003 section IV, eqs. (99), (117), (126)-(127)), every model
term from the plant's mass properties (``cubli_drake.model.reduced.CubeModel``):

1. (eq. 99) tau = -w x (I_O w + I_w w_w) + tau_g(q) + tau_f(w_w) - Ibar_c u gives
   w_dot = u exactly (tested against the plant's own accelerations).
2. (eq. 126, Paielli and Bach 1993) with the quaternion error q_e = conj(q) o q_r
   (= q_BR), its Gibbs vector sigma_e = q_e,vec / q_e0 and the rate error
   w_e = R_BR w_r - w:

       u = 2 (k_p - |w_e|^2 / 4) sigma_e + k_d w_e + w_e x w + R_BR w_r_dot
           - k_pw theta_w - k_dw w_w.

   For regulation this is eq. (127) with its signs read from the linearized loop (129).
3. Gains: eq. (134), ``cubli_drake.control.feedback_linearization.fl_gains``.

The linear Euler-angle PD (paper 003 Exp. 3, eqs. (118)-(120), Fig. 27) is that law
"dynamically linearized at the reference", with the same gains:

    e = roll, pitch, yaw of R_RB;   e_dot from w_RB = R_RB w - w_r
    u = -k_p e - k_d e_dot + w_r_dot - k_pw theta_w - k_dw w_w              (eq. 120)
    tau = tau_g0 + K_g e - Ibar_c u  [+ tau_f(w_w)]

with tau_g0 + K_g e the gravity torque linearized at the reference (K_g = m [r_c]x [g_R]x)
and the gyroscopic terms, second order at rest, dropped.  At the reference its Jacobian
equals the feedback linearization's; they differ only for large errors.

The errors of paper 003 that these laws correct (the factor 2 in the gravity term of
eqs. (72), (77), (99); gamma for relative wheel speeds; omega_n0) are documented in
``cubli_drake.control.feedback_linearization`` and docs/paper-notes.md.

Frames: quaternions are [w, x, y, z] of R_WB; angular velocity in the body frame; wheel i
spins about body axis i; tau_i > 0 accelerates wheel i, the body feels -tau_i.
"""

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import RollPitchYaw_, RotationMatrix_

from ..model import scalar
from ..model.reduced import CubeModel, wheel_friction_torque
from ..model.robot import WheelFriction
from ..model.rotations import (
    E_Z,
    cross3,
    quat_about_z,
    quat_conj,
    quat_multiply,
    quat_to_rotation,
    rotation_taking,
    skew,
    unit_quaternion,
    yaw_twist,
)
from .base import LawError
from .controller import ControllerLaw


@dataclass(frozen=True)
class FlGains:
    """Paper 003 eq. (134)'s gains."""

    kp: float  # [1/s^2]
    kd: float  # [1/s]
    kpw: float  # [1/s^2]
    kdw: float  # [1/s]


@dataclass(frozen=True)
class SinusoidalYaw:
    """Yaw reference about the world vertical, psi(t) = amplitude sin(2 pi f t + phase)
    added to the reference's yaw (paper 003 Exp. 2); t from the first sample."""

    amplitude: float = math.radians(30.0)  # [rad]
    frequency: float = 0.2  # [Hz]
    phase: float = 0.0  # [rad]

    def __post_init__(self):
        if not math.isfinite(self.amplitude):
            raise LawError(f"yaw_reference.amplitude: {self.amplitude!r} must be finite")
        if not (math.isfinite(self.frequency) and self.frequency > 0):
            raise LawError(f"yaw_reference.frequency: {self.frequency!r} must be > 0 and finite")
        if not math.isfinite(self.phase):
            raise LawError(f"yaw_reference.phase: {self.phase!r} must be finite")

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


def corner_quaternion(up_B) -> np.ndarray:
    """q_WR of the corner equilibrium: the smallest rotation taking up_B to world z
    (paper 003's q_u of eq. (82) for a cube with r_c along the diagonal)."""
    return rotation_taking(up_B, E_Z)


class CornerAttitude(ControllerLaw):
    """What both corner laws share: the reference (latched yaw, optional sinusoidal yaw),
    the tilt from it, the friction feedforward.  Subclasses implement ``torque_law``.

    Extra output ``reference_quaternion`` (4): the current reference q_WR.  The first
    sample latches the reference's yaw (``yaw_from_first_sample``) and the start time of
    the yaw reference.  Ticks at Initialize too.  Internal state: [latched, yaw0, t0].
    """

    def __init__(self, model: CubeModel, gains: FlGains, q_ref, *, friction: WheelFriction = None,
                 friction_compensation: bool = True, yaw_from_first_sample: bool = True,
                 yaw_reference: Optional[SinusoidalYaw] = None, name: str = "controller_corner",
                 **kwargs):
        super().__init__(name, 3, tick_at_initialization=True, **kwargs)
        self.model = model
        self.gains = gains
        try:
            q = np.asarray(q_ref, float)
        except (TypeError, ValueError):
            q = np.full(1, np.nan)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) == 0:
            raise LawError(f"{name}: reference: {q_ref!r} must be a nonzero quaternion [w, x, y, z]")
        self.q_ref = q / np.linalg.norm(q)
        self.yaw_from_first_sample = bool(yaw_from_first_sample)
        if yaw_reference is not None and not isinstance(yaw_reference, SinusoidalYaw):
            raise LawError(f"{name}: yaw_reference: {yaw_reference!r} must be a SinusoidalYaw or None")
        self.yaw_reference = yaw_reference
        self.friction_compensation = bool(friction_compensation)
        self.friction = friction or WheelFriction()
        self._fixed = None  # the fixed reference for the latched yaw (no yaw reference)

    def num_gains(self) -> int:
        return 4

    def gain_names(self) -> List[str]:
        return [f.name for f in dataclasses.fields(FlGains)]

    def gain_vector(self) -> np.ndarray:
        return np.array([getattr(self.gains, n) for n in self.gain_names()])

    def with_gains(self, gains) -> "CornerAttitude":
        law = copy.copy(self)
        law.gains = FlGains(*(float(v) for v in gains))
        return law

    def extra_outputs(self):
        return (("reference_quaternion", 4),)

    @property
    def time_outputs(self):
        return frozenset({"reference_quaternion"})

    def initial_internal(self):
        return np.zeros(3)

    def internal_names(self) -> List[str]:
        return ["reference_latched", "reference_yaw", "reference_t0"]

    # ------------------------------------------------------------------ reference
    def reference_at(self, t: float, yaw0: float = 0.0, t0: float = 0.0) -> Reference:
        """q_WR(t) = Rz(yaw0 + psi(t - t0)) q_ref; w_r and w_r_dot in the reference frame."""
        if self.yaw_reference is None:  # a fixed reference: one per latched yaw
            if self._fixed is None or self._fixed[0] != yaw0:
                q = quat_multiply(quat_about_z(yaw0), self.q_ref)
                self._fixed = (yaw0, Reference(q, np.zeros(3), np.zeros(3)))
            return self._fixed[1]
        psi, psi_d, psi_dd = self.yaw_reference(t - t0)
        q = quat_multiply(quat_about_z(yaw0 + psi), self.q_ref)
        R_RW = quat_to_rotation(q).T
        return Reference(q, R_RW @ (E_Z * psi_d), R_RW @ (E_Z * psi_dd))

    def _reference(self, z, t) -> Reference:
        return self.reference_at(scalar.value(t), scalar.value(z[1]), scalar.value(z[2]))

    def extra(self, z, t):
        t = scalar.value(t)
        latched = scalar.value(z[0]) > 0.5
        yaw0, t0 = (scalar.value(z[1]), scalar.value(z[2])) if latched else (0.0, t)
        return (self.reference_at(t, yaw0, t0).q,)

    # ------------------------------------------------------------------- the tick
    def measure(self, z, u, t):
        return u["quaternion"], u["angular_velocity"], u["wheel_angle"], u["wheel_speed"]

    def latch(self, z, m, t):
        if scalar.value(z[0]) < 0.5:
            q = scalar.values(m[0])
            yaw0 = yaw_twist(quat_multiply(q, quat_conj(self.q_ref))) if self.yaw_from_first_sample else 0.0
            return np.array([1.0, float(yaw0), scalar.value(t)])
        return z

    def tilt(self, z, m, t):
        """Angle between the centre-of-mass direction and the reference's [rad]."""
        q = m[0]
        q_r = self._reference(z, t).q
        up = self.model.up_B
        a = quat_to_rotation(q) @ up
        b = quat_to_rotation(q_r) @ up
        c = cross3(a, b)
        return scalar.atan2(scalar.sqrt(c @ c), a @ b)

    def control(self, z, m, t):
        q, w, th_w, w_w = m
        return self.torque_law(q, w, th_w, w_w, self._reference(z, t))

    def torque_law(self, q, w, th_w, w_w, ref: Reference):
        """The unsaturated wheel torques [N m]."""
        raise NotImplementedError

    def friction_feedforward(self, w_w):
        if not self.friction_compensation:
            return np.zeros(3)
        return wheel_friction_torque(w_w, self.friction)


class FeedbackLinearization(CornerAttitude):
    """Paper 003's quaternion feedback linearization with wheel feedback, eqs. (99),
    (126), gains (134); see the module docstring."""

    def __init__(self, model, gains, q_ref, name: str = "controller_feedback_linearization", **kw):
        super().__init__(model, gains, q_ref, name=name, **kw)

    def commanded_acceleration(self, q, w, th_w, w_w, ref: Reference):
        """u of eq. (126): the body angular acceleration the law asks for [rad/s^2]."""
        g = self.gains
        q = unit_quaternion(q)
        q_e = quat_multiply(quat_conj(q), ref.q)  # q_BR
        if scalar.value(q_e[0]) < 0.0:
            q_e = -q_e  # the short way round (sigma_e is the same)
        sigma = q_e[1:] / max(q_e[0], 1e-9)
        R_BR = quat_to_rotation(q_e)
        w_e = R_BR @ ref.w - w
        return (2.0 * (g.kp - 0.25 * (w_e @ w_e)) * sigma + g.kd * w_e + cross3(w_e, w)
                + R_BR @ ref.w_dot - g.kpw * th_w - g.kdw * w_w)

    def torque_law(self, q, w, th_w, w_w, ref: Reference):
        m = self.model
        q = unit_quaternion(q)
        u = self.commanded_acceleration(q, w, th_w, w_w, ref)
        return (-m.gyroscopic(w, w_w) + m.gravity_torque(quat_to_rotation(q))
                + self.friction_feedforward(w_w) - m.Ibar_c @ u)


class EulerPd(CornerAttitude):
    """Linear Euler-angle PD plus wheel feedback, gains equal to the feedback
    linearization's linear equivalent (module docstring).  Friction compensation is off
    by default: sign(w) is not linear."""

    def __init__(self, model, gains, q_ref, name: str = "controller_euler_pd",
                 friction_compensation: bool = False, **kw):
        super().__init__(model, gains, q_ref, name=name, friction_compensation=friction_compensation, **kw)
        g_W = np.array([0.0, 0.0, -model.gravity])
        # Gravity in the reference frame: the same for every yaw of the reference.
        g_R = quat_to_rotation(self.q_ref).T @ g_W
        self.tau_g0 = model.mass * np.cross(model.r_c, g_R)
        self.K_g = model.mass * skew(model.r_c) @ skew(g_R)

    def euler_error(self, q, w, ref: Reference):
        """(roll, pitch, yaw) of R_RB and their time derivatives."""
        ad = scalar.is_autodiff(np.asarray(q)) or scalar.is_autodiff(np.asarray(w))
        T = AutoDiffXd if ad else float
        R_WB = quat_to_rotation(unit_quaternion(q))
        R_RB = quat_to_rotation(ref.q).T @ R_WB
        w_RB_R = R_RB @ w - ref.w
        if ad:  # Drake's AutoDiffXd functions take arrays of AutoDiffXd only
            R_RB, w_RB_R = scalar.to_autodiff(R_RB), scalar.to_autodiff(w_RB_R)
        rpy = RollPitchYaw_[T](RotationMatrix_[T](R_RB))
        return rpy.vector(), np.asarray(rpy.CalcRpyDtFromAngularVelocityInParent(w_RB_R))

    def commanded_acceleration(self, q, w, th_w, w_w, ref: Reference):
        g = self.gains
        e, e_dot = self.euler_error(q, w, ref)
        return -g.kp * e - g.kd * e_dot + ref.w_dot - g.kpw * th_w - g.kdw * w_w

    def torque_law(self, q, w, th_w, w_w, ref: Reference):
        e, _ = self.euler_error(q, w, ref)
        u = self.commanded_acceleration(q, w, th_w, w_w, ref)
        return self.tau_g0 + self.K_g @ e - self.model.Ibar_c @ u + self.friction_feedforward(w_w)
