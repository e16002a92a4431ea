"""Design of the quaternion feedback linearization for a three-wheel cube on its corner
(paper 003): its gains, from the plant.  The law itself is ``cubli_drake.laws.corner``.

The law (paper 003 section IV, eqs. (99), (117), (126)-(127), gains (134)), with every
model term taken from the plant's mass properties (``cubli_drake.model.reduced.CubeModel``)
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

import math
from typing import Tuple

import numpy as np

from ..laws.base import LawError
from ..laws.corner import FlGains
from ..model.reduced import CubeModel


def _check(name: str, value, *, allow_zero: bool = False) -> float:
    """A finite positive (or non-negative) number, else LawError naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LawError(f"{name}: {value!r} is not a number") from None
    ok = v >= 0.0 if allow_zero else v > 0.0
    if not (math.isfinite(v) and ok):
        raise LawError(f"{name}: {value!r} must be {'>= 0' if allow_zero else '> 0'} and finite")
    return v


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


def design_gains(model: CubeModel, zeta: float = math.sqrt(2) / 2, omega_n: float = 0.0,
                 alpha: float = 0.2) -> FlGains:
    """Eq. (134)'s gains for ``model`` (``omega_n`` 0: the plant's corner pole)."""
    return fl_gains(zeta, omega_n or model.corner_pole, alpha, model.gamma, model.delta)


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
