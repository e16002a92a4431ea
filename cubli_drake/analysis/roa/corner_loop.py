"""The polynomial model of a cube's 3-D closed loop on its corner under paper 003's
quaternion feedback linearization, and its neutral directions: the ground a region of
attraction certificate for the corner stands on (issue #18; the certificate itself is not
built yet: docs/verification.md says what is missing and why).

The model, on z = (sigma, w, w_w, theta_w) (12 numbers)
    sigma = q_e,vec / q_e0 is the Gibbs vector of the attitude error q_e = conj(q) o q_r
    (= q_BR, the law's own error), w the body rate, w_w and theta_w the wheel speeds and
    angles (relative to the body).  With it the law (``laws.corner.FeedbackLinearization``,
    paper 003 eq. (126) for regulation, the gains of ``design_gains``, eq. (134)) is a
    polynomial, u = 2 (k_p - |w|^2 / 4) sigma - k_d w - k_pw theta_w - k_dw w_w, and so
    are the kinematics, sigma' = -(w + w x sigma + sigma (sigma . w)) / 2.  The plant's
    body and wheel equations (``model.reduced.CubeModel``, every term from the URDF's mass
    properties) are

        Ibar_c w' = -w x (I_O w + I_w w_w) + tau_g - n,     I_w (w' + w_w') = n,
        theta_w' = w_w,

    n the wheel torque net of the bearing friction.  The gravity torque, with
    R(sigma) d (d the corner's up direction in the body), is
    tau_g = -2 m g |r_c| h (sigma_perp + (d . sigma) d x sigma), h = 1 / (1 + |sigma|^2):
    polynomial but for the factor h (in [1 / (1 + max |sigma|^2), 1] on a bounded set).

Saturation and friction
    The law commands tau_c = tau_0 + tau_f(w_w) (tau_0 = -w x H + tau_g - Ibar_c u, tau_f
    the eq. (76) feed-forward); the motor delivers sat(tau_c) (+-``torque_limit``), the
    bearings take tau_f back: n = sat(tau_0 + tau_f) - tau_f.  Unsaturated n = tau_0;
    otherwise n has tau_0's sign and L - tau_f,max <= |n| <= |tau_0|: per wheel
    n_i = phi_i tau_0,i with phi_i in [alpha, 1] on |tau_0,i| <= (L - tau_f,max) / alpha
    (a sector bound, as the hinge certificate's).  ``dynamics(z, phi, h)`` is the vertex
    polynomial system, ``true_dynamics`` the exact clipped loop.

Checked (tests/test_roa_corner.py): the polynomial torque equals the law object that
``control.factory.make_controller`` builds for the scenario; ``true_dynamics`` equals the
ball-pivot MultibodyPlant's ``EvalTimeDerivatives`` with that torque and the friction
applied; the kinematics equal the quaternion's.

The neutral directions (``coordinates``)
    The loop has no isolated equilibrium: the vertical angular momentum H_z is conserved
    by every vertex system (gravity has no vertical torque about the pivot), and every
    yaw error is an equilibrium when the wheel angles balance it (u = 0 at sigma = s d,
    theta_w = (2 k_p / k_pw) s d, w = w_w = 0: a straight line in these coordinates).  The
    linearization has a double eigenvalue 0 (a Jordan block).  ``coordinates`` splits the
    state into the stable invariant subspace of the linearization (10), the coordinate
    along the line (l) and the linear part of H_z (h_z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ...control.factory import make_controller
from ...laws.corner import FeedbackLinearization
from ...model.plant import PlantConfig, build_cube_diagram
from ...model.rotations import quat_conj, quat_multiply
from ...scenario.builder import resolve_robot
from .common import as_scenario

SUPPORTED = ("the model: a ball-pivot scenario at the corner with controller !FeedbackLinearization "
             "(fixed reference: no yaw reference), friction compensation on or no wheel "
             "Coulomb friction, no jump, catch, brake test or excitation")
STATE_NAMES = tuple([f"sigma_{a}" for a in "xyz"] + [f"w_{a}" for a in "xyz"]
                    + [f"wheel_speed_{i}" for i in (1, 2, 3)]
                    + [f"wheel_angle_{i}" for i in (1, 2, 3)])


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]], dtype=object if _sym(a, b) else float)


def _sym(*xs) -> bool:
    return any(np.asarray(x).dtype == object for x in xs)


@dataclass
class CornerLoop:
    """The corner closed loop of a feedback-linearization scenario (module docstring)."""

    law: FeedbackLinearization  # the law the simulation runs (make_controller)
    torque_limit: float  # [N m]
    scenario: str = ""

    @property
    def model(self):
        return self.law.model

    @property
    def d(self) -> np.ndarray:
        """The corner's up direction in the body (the reference's up, r_c / |r_c|)."""
        return self.law.model.up_B

    @property
    def line_ratio(self) -> float:
        """k = 2 k_p / k_pw: the equilibria are sigma = s d, theta_w = k s d."""
        return 2.0 * self.law.gains.kp / self.law.gains.kpw

    # --------------------------------------------------------------- the terms
    def acceleration(self, z):
        """u of eq. (126) for regulation (the law's commanded body acceleration)."""
        g = self.law.gains
        s, w, ww, th = z[0:3], z[3:6], z[6:9], z[9:12]
        return 2.0 * (g.kp - 0.25 * (w @ w)) * s - g.kd * w - g.kpw * th - g.kdw * ww

    def gravity_polynomial(self, z):
        """tau_g / h: -2 m g |r_c| (sigma_perp + (d . sigma) d x sigma)."""
        d = self.d
        s = z[0:3]
        sd = s @ d
        return -2.0 * self.model.m_g_rc * (s - sd * d + sd * _cross(d, s))

    def gravity_factor(self, z):
        """h = 1 / (1 + |sigma|^2) (numbers only)."""
        s = np.asarray(z[0:3], float)
        return 1.0 / (1.0 + np.sum(s * s, axis=0))

    def momentum(self, z):
        m = self.model
        w, ww = z[3:6], z[6:9]
        return m.I_O @ w + m.I_w * ww

    def tau0(self, z, h):
        """The commanded torque without the friction feed-forward."""
        m = self.model
        w = z[3:6]
        return (-_cross(w, self.momentum(z)) + h * self.gravity_polynomial(z)
                - m.Ibar_c @ self.acceleration(z))

    def dynamics(self, z, phi=(1.0, 1.0, 1.0), h=None):
        """z' with n = phi tau_0 (per wheel) and tau_g = h times its polynomial; h None:
        the exact 1 / (1 + |sigma|^2) (numbers only).  z: symbolic or numbers."""
        m = self.model
        h = self.gravity_factor(z) if h is None else h
        s, w, ww = z[0:3], z[3:6], z[6:9]
        n = np.asarray(phi) * self.tau0(z, h)
        wdot = np.linalg.inv(m.Ibar_c) @ (-_cross(w, self.momentum(z)) + h * self.gravity_polynomial(z) - n)
        wwdot = n / m.I_w - wdot
        sdot = -0.5 * (w + _cross(w, s) + s * (s @ w))
        return np.concatenate([sdot, wdot, wwdot, np.asarray(ww)])

    def true_dynamics(self, z):
        """z' of the exact loop: the law's command tau_0 + tau_f clipped at the torque
        limit, the bearings' friction tau_f taken back, h exact (numbers only)."""
        z = np.asarray(z, float)
        h = self.gravity_factor(z)
        tf = self.law.friction_feedforward(z[6:9])
        tau = np.clip(self.tau0(z, h) + tf, -self.torque_limit, self.torque_limit)
        n = tau - tf  # the plant's bearings take tau_f back (friction compensated)
        m = self.model
        w, ww, s = z[3:6], z[6:9], z[0:3]
        wdot = np.linalg.inv(m.Ibar_c) @ (-np.cross(w, self.momentum(z)) + h * self.gravity_polynomial(z) - n)
        return np.concatenate([-0.5 * (w + np.cross(w, s) + s * (s @ w)), wdot,
                               n / m.I_w - wdot, ww])

    def commanded_torque(self, z):
        """The law's unsaturated torque at z (numbers): tau_0 + tau_f."""
        z = np.asarray(z, float)
        return self.tau0(z, self.gravity_factor(z)) + self.law.friction_feedforward(z[6:9])

    def vertical_momentum(self, z):
        """(1 + |sigma|^2) H . up_B, up_B = R(sigma) d: zero exactly when H_z = 0."""
        d = self.d
        s = z[0:3]
        D = 1.0 + s @ s
        up = D * d + 2.0 * (_cross(s, _cross(s, d)) + _cross(s, d))
        return self.momentum(z) @ up

    def quaternion(self, z) -> np.ndarray:
        """q_WB of the state (the fixed reference of the latched yaw 0)."""
        s = np.asarray(z[0:3], float)
        q_e = np.concatenate([[1.0], s]) / math.sqrt(1.0 + s @ s)
        return quat_multiply(self.law.q_ref, quat_conj(q_e))

    def equilibrium_line(self) -> np.ndarray:
        v = np.zeros(12)
        v[0:3] = self.d
        v[9:12] = self.line_ratio * self.d
        return v


def corner_loop_from_scenario(scenario) -> CornerLoop:
    """The CornerLoop of a supported scenario (NotImplementedError naming what is not)."""
    from ...control import config as cfg

    s = as_scenario(scenario)
    c = s.controller
    problems = []
    if s.plant.pivot != "ball":
        problems.append(f"plant.pivot {s.plant.pivot!r}")
    if s.initial.equilibrium != "corner":
        problems.append(f"initial.equilibrium {s.initial.equilibrium!r}")
    if not isinstance(c, cfg.FeedbackLinearization):
        problems.append(f"controller.kind {c.kind!r}")
    elif c.yaw_amplitude_deg != 0:
        problems.append("controller.yaw_amplitude_deg (a moving reference)")
    for key in ("jump", "catch", "brake_test", "excitation"):
        if getattr(s, key, None) is not None:
            problems.append(key)
    spec = resolve_robot(s)
    if isinstance(c, cfg.FeedbackLinearization) and not c.friction_compensation \
            and spec.wheel_friction.coulomb != 0:
        problems.append("wheel Coulomb friction without friction compensation")
    if problems:
        raise NotImplementedError(f"corner loop: {s.source or s.name}: {'; '.join(problems)} "
                                  f"not supported; supported: {SUPPORTED}")
    _, cube = build_cube_diagram(spec, PlantConfig.of("ball", time_step=0.0))
    law = make_controller(c, cube)
    return CornerLoop(law, law.torque_limit, s.name)


# ------------------------------------------------------------------------- coordinates


def jacobian(loop: CornerLoop, h: float = 1e-6) -> np.ndarray:
    """The linearization at the origin (central differences of a cubic: exact to
    round-off)."""
    J = np.zeros((12, 12))
    for i in range(12):
        e = np.zeros(12)
        e[i] = h
        J[:, i] = (loop.dynamics(e) - loop.dynamics(-e)) / (2 * h)
    return J


def default_scales(loop: CornerLoop) -> np.ndarray:
    """sigma 0.2 (23 deg), w 2 rad/s, wheel speeds the momentum of that rate, wheel
    angles the line's k times sigma's scale."""
    m = loop.model
    ww = 2.0 * m.I_O_perp / m.axial_wheel_moment
    return np.array([0.2] * 3 + [2.0] * 3 + [ww] * 3 + [0.2 * loop.line_ratio] * 3)


@dataclass
class Coordinates:
    """y = M (z / S): a (10), then l, then h_z; z = S * (Minv y)."""

    S: np.ndarray
    M: np.ndarray
    Minv: np.ndarray
    A_s: np.ndarray  # the stable part, a' = A_s a + ...
    eigenvalues: np.ndarray  # of the linearization (physical units)

    def z(self, y):
        return self.S * (self.Minv @ y)

    def y(self, z):
        return self.M @ (np.asarray(z) / self.S)


def coordinates(loop: CornerLoop, S: Optional[np.ndarray] = None) -> Coordinates:
    """The split of the scaled state z / S (``default_scales``) by the linearization A:
    rows W_s spanning the left invariant subspace that annihilates A's generalized null
    space (so a = W_s z has a' = A_s a + higher order, A_s stable), then l (zero on the
    stable subspace, 1 along the equilibrium line) and h_z (the linear part of the
    vertical momentum, normalized).  ValueError unless A has exactly a double
    eigenvalue 0 and the rest stable."""
    S = default_scales(loop) if S is None else np.asarray(S, float)
    A = jacobian(loop)
    At = np.diag(1 / S) @ A @ np.diag(S)
    ev = np.linalg.eigvals(A)
    zero = np.abs(ev) < 1e-6 * np.max(np.abs(ev))
    if np.count_nonzero(zero) != 2 or np.max(ev[~zero].real) >= 0:
        raise ValueError(f"corner loop: expected a double eigenvalue 0 and the rest stable, "
                         f"got eigenvalues {np.sort_complex(ev)}")
    A2 = At @ At
    U, sv, Vt = np.linalg.svd(A2)
    E_s = U[:, :10]  # range(A^2): the stable invariant subspace
    E_0 = Vt[10:].T  # null(A^2): the generalized null space
    W_s = np.linalg.svd(E_0.T)[2][2:]  # rows annihilating E_0 (left invariant)
    W_0 = np.linalg.svd(E_s.T)[2][10:]  # rows annihilating E_s
    gh = np.zeros(12)
    gh[3:6] = loop.d @ loop.model.I_O
    gh[6:9] = loop.d * loop.model.I_w
    gh = gh * S  # in scaled coordinates
    # grad h_z lies in W_0's span (H_z is conserved); l: the rest of the span.
    gh_in = W_0.T @ (W_0 @ gh)
    if np.linalg.norm(gh_in - gh) > 1e-6 * np.linalg.norm(gh):
        raise ValueError("corner loop: the vertical momentum is not a left null vector")
    gh = gh / np.linalg.norm(gh)
    cands = [W_0[0] - (W_0[0] @ gh) * gh, W_0[1] - (W_0[1] @ gh) * gh]
    gl = max(cands, key=np.linalg.norm)
    line = loop.equilibrium_line() / S
    gl = gl / (gl @ line)
    M = np.vstack([W_s, gl, gh])
    Minv = np.linalg.inv(M)
    A_s = W_s @ At @ W_s.T
    return Coordinates(S, M, Minv, A_s, ev)
