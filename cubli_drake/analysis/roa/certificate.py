"""The certified region of attraction: a quadratic Lyapunov function V(x) = x' P x whose
sublevel set {V <= rho} is proven, by sum-of-squares programs that Drake's
``RegionOfAttraction`` solves on polynomial models of the closed loop, to lie in the
region of attraction of the edge-balancing LQR (issue #6).

The polynomial model, on x = (theta, theta', w) with w the wheel speed
    ``cubli_drake.model.reduced.EdgeModel`` (paper 000 eq. (3) with the plant's own
    numbers: I_C^O, I_W, m l from ``cubli_drake.model.plant.mass_properties``, C_P and C_w
    the spec's pivot damping and wheel viscous friction, the plant's joint damping), in
    which sin(theta) becomes its Taylor polynomial T_n, n = ``taylor_order`` (3).  Tests
    check the model's Jacobian against Drake's ``linearize`` and its exact-sin dynamics
    against the plant's ``EvalTimeDerivatives``.  The wheel angle is left out: nothing
    depends on it and the LQR does not feed it back.

What the certificate covers, and how the non-polynomial parts are handled
    The loop is continuous time with the true state: the controller's 5 ms sampling, the
    discrete plant's one-step torque delay and the motor's electrical lag are not in it
    (the empirical sweep, ``cubli_drake.analysis.roa.empirical``, has them all).  Two
    parts of the loop are not polynomial; both are bounded, not ignored:

    - Input saturation.  The delivered torque for a command v is v while |v| is within
      u_eff(w) = min(torque limit, K_t (V_s - K_e |w|) / R_m) (the compensated voltage
      driver loses torque to back-EMF, paper 000 eqs. (4)-(5); a torque motor has a flat
      limit), and has v's sign and at least u_eff otherwise.  So in the slab
      |K x| <= u_eff(w_b) / alpha with |w| <= w_b it is phi v with phi in [alpha, 1]
      (a sector bound).
    - Taylor truncation.  For |theta| <= theta_b, sin(theta) = T_n(theta) + psi theta with
      |psi| <= c = theta_b^(n+1) / (n+2)! (Lagrange remainder).

    V' is affine in (phi, psi), so V' < 0 on the set for the true loop whenever it is for
    the four "vertex" polynomial systems phi in {alpha, 1}, psi in {-c, +c}.  ``certify``:

    1. picks P by a semidefinite program (the invariant-ellipsoid LMI for a saturated
       loop): maximize the tilt extent of {x' P x <= 1} subject to A' P + P A < 0 for the
       linear loop at phi in {alpha, 1} and sin(theta)/theta in
       {sin(theta_b)/theta_b - c, 1 + c} (the whole sin as a sector, which leaves the
       Taylor terms room), with the ellipsoid inside the slab, in |w| <= w_b and in
       |theta| <= theta_b (at most the floor and the controller's fall limit, beyond
       which the model does not hold); scanned over alpha and w_b, refined locally;
    2. runs ``RegionOfAttraction`` with ``lyapunov_candidate`` x' P x on each vertex
       polynomial system (a ``SymbolicVectorSystem``); it returns V / rho_v, rho_v the
       largest level on which V' < 0 (Drake's S-procedure (V - rho)(x'x)^d - lambda V'
       is SOS);
    3. rho = min(1, rho_v): the slab, theta_b and w_b hold at level 1.

    The result holds for the exact sin and the saturated motor, for the continuous-time
    loop, up to the SDP solver's tolerance (drake >= 1.58 also re-checks each SOS
    certificate numerically).  RegionOfAttraction assumes, and drake 1.51 and 1.58 do
    not check, that V' is negative definite at the origin; without it an unstable loop
    gets a level > 0, so it is checked before each call (A_v' P + P A_v < 0).
    Cross-checks: each rho_v is compared with the level at which sampled V' of that
    vertex first turns non-negative (a larger rho_v is rejected as a numerical failure);
    V' of the exact nonlinear saturated loop is sampled on the certified set
    (``vdot_max_sampled`` < 0); the tests check certified <= empirical.
    For comparison only, ``roa_taylor_unsaturated_deg`` is what Drake's default
    (Lyapunov-equation candidate, Q = I in scaled coordinates) certifies for the Taylor
    model without saturation: it ignores the torque limit and reaches past the floor.

Solvers: Clarabel, else CSDP, else SCS (``pick_solver``; open source, no license).
Clarabel certifies the shipped scenario on drake 1.51 and 1.58; on 1.58 SCS's solution
of the saturated vertices fails Drake's certificate check (too inaccurate).

Not supported (NotImplementedError, ``SUPPORTED``): other pivots and equilibria, robots
with more than one wheel (the edge model itself takes cubli_eth, whose two other wheels
turn with the body; the certificate's loop and gain extraction are written for one) or a
wheel off the axle direction, wheel Coulomb/drag friction, jumps, catches, brake tests,
excitations, the PID and the LQR with its tilt integrator.  With integrators the loop
has a line of equilibria (the integral and the wheel speed trade off: u = C_w w), so the
closed loop's linearization has an eigenvalue 0 and there is no asymptotically stable
point to certify; the empirical sweep alone (``empirical_roa``) still works for any
scenario.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np

from ...control.lqr import design_lqr
from ...model.reduced import EdgeModel, ReducedModelError
from ...scenario.builder import resolve_robot
from ...scenario.schema import Scenario
from ...station.drive import torque_constants, voltage_constants
from .common import as_scenario, finite, report

SOLVER_PREFERENCE = ("Clarabel", "CSDP", "SCS")
_SOLVER_CLASSES = {"Clarabel": "ClarabelSolver", "CSDP": "CsdpSolver", "SCS": "ScsSolver"}
SUPPORTED = ("a hinge scenario at the upright equilibrium with controller !Lqr "
             "(no integrator), a robot with one wheel along the axle (cube1d) and no wheel "
             "Coulomb/drag friction, no jump, catch, brake test or excitation")
STATE_NAMES = ("theta", "theta_dot", "wheel_speed")


# ------------------------------------------------------------------------------ solvers


def pick_solver(name: Optional[str] = None):
    """(solver_id, name) of an open-source SDP solver: ``name``, or the first available
    of Clarabel, CSDP, SCS.  None of them needs a license."""
    from pydrake import solvers

    names = [name] if name else list(SOLVER_PREFERENCE)
    for n in names:
        if n not in _SOLVER_CLASSES:
            raise ValueError(f"solver: {n!r} is not one of {', '.join(SOLVER_PREFERENCE)}")
        cls = getattr(solvers, _SOLVER_CLASSES[n], None)
        if cls is not None and cls().available() and cls().enabled():
            return cls.id(), n
    raise RuntimeError(f"no SDP solver among {', '.join(names)} is available in this drake")


def _solver(name: str):
    from pydrake import solvers

    return getattr(solvers, _SOLVER_CLASSES[name])()


# ------------------------------------------------------------------- the polynomial loop


def taylor_sin(theta, order: int):
    """sin's Taylor polynomial of odd ``order`` about 0 (floats, arrays or Expressions)."""
    if order < 1 or order % 2 == 0:
        raise ValueError(f"taylor_order: {order!r} must be an odd positive integer")
    out = 0.0 * theta
    for k in range(1, order + 1, 2):
        out = out + ((-1) ** ((k - 1) // 2) / math.factorial(k)) * theta ** k
    return out


def taylor_remainder_slope(theta_bound: float, order: int) -> float:
    """c with |sin t - T_n(t)| <= c |t| for |t| <= theta_bound: theta_b^(n+1) / (n+2)!."""
    return theta_bound ** (order + 1) / math.factorial(order + 2)


@dataclass
class ClosedLoop:
    """x' = f(x) + B sat(-K x) on x = (theta, theta', w)."""

    model: EdgeModel
    K: np.ndarray  # (3,): commanded torque u = -K x [N m]
    torque_limit: float  # the controller's clip and the motor's current limit [N m]
    back_emf_slope: float  # K_t K_e / R_m: torque the voltage envelope loses per rad/s
    stall_torque: float  # K_t V_s / R_m [N m]; inf for a torque motor
    gain_source: str  # how K was obtained
    fall_limit: float = math.pi  # the controller switches off beyond this tilt [rad]

    n = 3
    state_names = list(STATE_NAMES)

    def torque_envelope(self, wheel_speed_bound: float) -> float:
        """u_eff(w_b): the torque delivered in either direction for any |w| <= w_b."""
        volt = self.stall_torque - self.back_emf_slope * wheel_speed_bound
        return max(0.0, min(self.torque_limit, volt))

    @property
    def no_load_speed(self) -> float:
        return self.stall_torque / self.back_emf_slope if self.back_emf_slope > 0 else math.inf

    def matrices(self):
        """(A, B, G): the open loop's Jacobian, its input column and the column by which
        the gravity term m l g theta enters."""
        A, B = self.model.linear()
        G = np.zeros(3)
        G[1:] = np.linalg.inv(self.model.mass_matrix()) @ [self.model.ml * self.model.gravity, 0.0]
        return A, B, G

    def linear_closed_loop(self, phi: float = 1.0, psi: float = 0.0) -> np.ndarray:
        """A + psi G e1' - phi B K: the loop with sin(theta) -> (1 + psi) theta and the
        delivered torque phi times the command."""
        A, B, G = self.matrices()
        return A + psi * np.outer(G, [1.0, 0.0, 0.0]) - phi * np.outer(B, self.K)

    def polynomial_dynamics(self, x, order: int, phi: float = 1.0, psi: float = 0.0):
        """A vertex polynomial system: sin -> T_n + psi theta, sat(v) -> phi v
        (x: symbolic, or numpy with states along the first axis)."""
        u = -(float(self.K[0]) * x[0] + float(self.K[1]) * x[1] + float(self.K[2]) * x[2])
        acc, wdot = self.model.accelerations(taylor_sin(x[0], order) + psi * x[0], x[1], x[2], phi * u)
        if isinstance(acc, (float, np.ndarray)):
            return np.array([x[1], acc, wdot], dtype=float)
        return np.array([x[1], acc, wdot], dtype=object)

    def true_dynamics(self, X: np.ndarray) -> np.ndarray:
        """The exact-sin, saturated loop on the columns of X (3, N).

        The command is clipped at the torque limit and at the compensated voltage
        driver's envelope K_t (V_s -+ K_e w) / R_m in each direction.
        """
        X = np.asarray(X, float)
        v = -(self.K @ X)
        w = X[2]
        up = np.minimum(self.torque_limit, self.stall_torque - self.back_emf_slope * w)
        down = np.minimum(self.torque_limit, self.stall_torque + self.back_emf_slope * w)
        u = np.clip(v, -np.maximum(down, 0.0), np.maximum(up, 0.0))
        acc, wdot = self.model.accelerations(np.sin(X[0]), X[1], w, u)
        return np.vstack([X[1], acc, wdot])


def closed_loop_from_scenario(scenario, gain: str = "continuous") -> ClosedLoop:
    """The closed loop that ``certify`` analyses, for a hinge LQR scenario.

    gain: ``continuous`` (default) designs the LQR in continuous time with the scenario's
    weights, ``design_lqr(spec, "hinge", "upright", period=0.0)``, the natural gain for
    a continuous-time certificate; ``scenario`` takes the gain the scenario's controller
    runs (the discrete design at its period unless ``continuous``), applied continuously.
    """
    if gain not in ("continuous", "scenario"):
        raise ValueError(f"gain: {gain!r} is not 'continuous' or 'scenario'")
    s = as_scenario(scenario)
    check_supported(s)
    spec = resolve_robot(s)
    if spec.wheel_friction.coulomb != 0.0 or spec.wheel_friction.drag != 0.0:
        raise NotImplementedError(f"roa: robot {spec.name!r} has wheel Coulomb/drag friction "
                                  f"(not polynomial); supported: {SUPPORTED}")
    if spec.num_wheels != 1:
        raise NotImplementedError(f"roa: robot {spec.name!r} has {spec.num_wheels} wheels; "
                                  f"supported: {SUPPORTED}")
    try:
        model = EdgeModel.from_robot(spec, s.plant.joint_damping, s.plant.gravity)
    except ReducedModelError as e:
        raise NotImplementedError(f"roa: {e}; supported: {SUPPORTED}") from None
    c = s.controller
    # The controller's clip (control.factory.torque_limit), and the URDF effort limit on
    # the actuation.
    limit = c.torque_limit or spec.motor.torque_limit or math.inf
    if spec.motor.torque_limit > 0:
        limit = min(limit, spec.motor.torque_limit)
    stall, slope = math.inf, 0.0
    if s.motor:
        if spec.motor.model == "voltage":
            vc = voltage_constants(spec.motor, "si")  # what station.drive.make_motor builds
            stall = vc.stall_torque
            slope = vc.torque_constant * vc.back_emf_constant / vc.resistance
            limit = min(limit, vc.torque_constant * vc.max_current)
        else:
            limit = min(limit, torque_constants(spec.motor).max_torque)
    period = 0.0 if (gain == "continuous" or c.continuous) else c.period
    d = design_lqr(spec, "hinge", "upright", period=period, weights=c.weights)
    names = d.state_names
    wheel = spec.wheel_joints[model.wheel_index]
    K = np.asarray(d.K[0, [names.index("pivot_hinge_q"), names.index("pivot_hinge_w"),
                           names.index(f"{wheel}_w")]], float)
    if d.K[0, names.index(f"{wheel}_q")] != 0.0:
        raise NotImplementedError("roa: the LQR feeds back the wheel angle")
    return ClosedLoop(model, K, limit, slope, stall, f"design_lqr(period={period:g})",
                      fall_limit=math.radians(c.fall_limit_deg))


def check_supported(s: Scenario) -> None:
    """NotImplementedError naming what the certificate does not cover (``SUPPORTED``)."""
    problems = []
    if s.plant.pivot != "hinge":
        problems.append(f"plant.pivot {s.plant.pivot!r}")
    if s.initial.equilibrium != "upright":
        problems.append(f"initial.equilibrium {s.initial.equilibrium!r}")
    if s.controller.kind != "lqr":
        problems.append(f"controller.kind {s.controller.kind!r}")
    elif s.controller.integrator:
        problems.append("controller.integrator (a line of equilibria: no stable point)")
    for key in ("jump", "catch", "brake_test", "excitation"):
        if getattr(s, key) is not None:
            problems.append(key)
    if problems:
        raise NotImplementedError(
            f"roa: {s.source or s.name or 'scenario'}: {'; '.join(problems)} not supported "
            f"by the certificate; supported: {SUPPORTED}")


# ------------------------------------------------------------------------- certificate


@dataclass
class Certificate:
    """{x : x' P x <= rho} lies in the region of attraction (rho = 0: no certificate)."""

    loop: ClosedLoop
    P: np.ndarray  # physical units, on STATE_NAMES
    rho: float
    solver: str
    taylor_order: int
    alpha: float  # sector: the delivered torque is at least alpha times the command
    wheel_speed_bound: float  # w_b [rad/s]
    theta_bound: float  # theta_b [rad]
    torque_envelope: float  # u_eff(w_b) [N m]
    vertex_rho: List[float] = field(default_factory=list)
    vdot_max_sampled: float = math.nan  # max V'/V of the exact saturated loop on the set
    rho_taylor_unsaturated: float = 0.0
    P_taylor_unsaturated: Optional[np.ndarray] = None
    reason: str = ""  # why there is no certificate
    wall_time_s: float = 0.0

    @property
    def certified_tilt(self) -> float:
        """The largest initial tilt [rad], zero rate and wheel speed, inside the set."""
        return math.sqrt(self.rho / self.P[0, 0]) if self.rho > 0 else 0.0

    @property
    def taylor_unsaturated_tilt(self) -> float:
        if self.rho_taylor_unsaturated <= 0 or self.P_taylor_unsaturated is None:
            return 0.0
        return math.sqrt(self.rho_taylor_unsaturated / self.P_taylor_unsaturated[0, 0])

    def extents(self) -> np.ndarray:
        """Half-widths of the certified set along each state."""
        return np.sqrt(max(self.rho, 0.0) * np.diag(np.linalg.inv(self.P)))

    def summary(self) -> dict:
        sat = (f"sector bound: delivered torque in [{self.alpha:.3g}, 1] x command while "
               f"|K x| <= {self.torque_envelope:.4g} N m / {self.alpha:.3g} and |w| <= "
               f"{self.wheel_speed_bound:.4g} rad/s (torque limit and back-EMF envelope)")
        return {
            "roa_certified_deg": math.degrees(self.certified_tilt),
            "rho": float(self.rho),
            "lyapunov_P": self.P.tolist(),
            "state_names": list(STATE_NAMES),
            "gain_K": self.loop.K.tolist(),
            "gain_source": self.loop.gain_source,
            "solver": self.solver,
            "taylor_order": self.taylor_order,
            "saturation": sat if self.rho > 0 else "",
            "sector_alpha": float(self.alpha),
            "wheel_speed_bound_rad_s": finite(self.wheel_speed_bound),
            "torque_envelope_Nm": float(self.torque_envelope),
            "theta_bound_deg": math.degrees(self.theta_bound),
            "taylor_remainder_slope": taylor_remainder_slope(self.theta_bound, self.taylor_order),
            "vertex_rho": [float(r) for r in self.vertex_rho],
            "vdot_max_sampled": finite(self.vdot_max_sampled),
            "certified_extents": dict(zip(STATE_NAMES, self.extents().tolist())),
            "roa_taylor_unsaturated_deg": math.degrees(self.taylor_unsaturated_tilt),
            "rho_taylor_unsaturated": float(self.rho_taylor_unsaturated),
            "certificate_reason": self.reason,
            "certificate_wall_time_s": self.wall_time_s,
        }


def _scales(loop: ClosedLoop) -> np.ndarray:
    """State scales for well-conditioned programs: theta 0.5 rad, theta' that times the
    pendulum rate, w what that rate's momentum gives the wheel."""
    m = loop.model
    rate = 0.5 * m.pendulum_rate
    return np.array([0.5, rate, rate * m.inertia / m.wheel_inertia])


def _vertices(alpha: float, c: float) -> List[Tuple[float, float]]:
    phis = (alpha, 1.0) if alpha < 1.0 else (1.0,)
    psis = (-c, c) if c > 0 else (0.0,)
    return [(phi, psi) for phi in phis for psi in psis]


def _lmi_ellipsoid(loop: ClosedLoop, S: np.ndarray, alpha: float, w_b: float, theta_b: float,
                   order: int, solver_name: str, decay: float = 1e-3):
    """max t s.t. Q >= t e1 e1', A_v Q + Q A_v' <= -2 decay Q at the sector vertices,
    {y' Q^-1 y <= 1} (y = x / S) in |K x| <= u_eff(w_b) / alpha, |theta| <= theta_b and
    |w| <= w_b.  Returns (Q, t) or None."""
    from pydrake.solvers import MathematicalProgram

    u = loop.torque_envelope(w_b)
    if u <= 0:
        return None
    Si, Sd = np.diag(1.0 / S), np.diag(S)
    Ky = loop.K @ Sd
    prog = MathematicalProgram()
    Q = prog.NewSymmetricContinuousVariables(3, "Q")
    t = prog.NewContinuousVariables(1, "t")[0]
    with np.errstate(all="ignore"):  # numpy flags object (symbolic) products spuriously
        # The whole sin as a sector, sin(theta) = (1 + psi) theta with psi in
        # [sin(theta_b) / theta_b - 1, 0], widened by the Taylor remainder's c that the
        # polynomial vertex systems add: room for the Taylor terms they keep exactly.
        c = taylor_remainder_slope(theta_b, order)
        for phi in ((alpha, 1.0) if alpha < 1 else (1.0,)):
            for psi in (math.sin(theta_b) / theta_b - 1.0 - c, c):
                Ay = Si @ loop.linear_closed_loop(phi, psi) @ Sd
                prog.AddPositiveSemidefiniteConstraint(-(Ay @ Q + Q @ Ay.T + 2 * decay * Q))
        E = np.zeros((3, 3))
        E[0, 0] = 1.0
        prog.AddPositiveSemidefiniteConstraint(Q - t * E)
        prog.AddLinearConstraint(Ky @ Q @ Ky <= (u / alpha) ** 2)
        prog.AddLinearConstraint(Q[0, 0] <= (theta_b / S[0]) ** 2)
        if math.isfinite(w_b):
            prog.AddLinearConstraint(Q[2, 2] <= (w_b / S[2]) ** 2)
    prog.AddLinearCost(-t)
    res = _solver(solver_name).Solve(prog)
    if not res.is_success():
        return None
    Qv = res.GetSolution(Q)
    Qv = 0.5 * (Qv + Qv.T)
    if np.min(np.linalg.eigvalsh(Qv)) <= 1e-12 * max(1.0, np.max(np.abs(Qv))):
        return None
    return Qv, float(res.GetSolution(t))


def _best_lmi(loop, S, alpha, w_b, theta_b, order, solver_name):
    """(t, alpha, w_b, theta_b', Q): the LMI at theta_b, then with theta_b tightened to
    that ellipsoid's own tilt extent (a narrower sin sector; the first ellipsoid stays
    feasible, so this never shrinks it)."""
    r = _lmi_ellipsoid(loop, S, alpha, w_b, theta_b, order, solver_name)
    if r is None:
        return None
    tb = min(theta_b, S[0] * math.sqrt(r[0][0, 0]) * (1 + 1e-6))
    r2 = _lmi_ellipsoid(loop, S, alpha, w_b, tb, order, solver_name)
    if r2 is not None and r2[1] >= r[1]:
        return r2[1], alpha, w_b, tb, r2[0]
    return r[1], alpha, w_b, theta_b, r[0]


def vertex_system(loop: ClosedLoop, order: int, phi: float = 1.0, psi: float = 0.0,
                  S2: Optional[np.ndarray] = None):
    """The vertex polynomial loop as a ``SymbolicVectorSystem`` in w = x / S2 (S2 None:
    physical units).  Returns (system, state variables)."""
    from pydrake.symbolic import MakeVectorVariable
    from pydrake.systems.primitives import SymbolicVectorSystem

    S2 = np.ones(3) if S2 is None else np.asarray(S2, float)
    w = MakeVectorVariable(3, "w")
    with np.errstate(all="ignore"):  # numpy flags object (symbolic) products spuriously
        x = np.array([S2[i] * w[i] for i in range(3)], dtype=object)
        f = loop.polynomial_dynamics(x, order, phi, psi)
        dyn = np.array([(f[i] / S2[i]).Expand() for i in range(3)], dtype=object)
    return SymbolicVectorSystem(state=w, dynamics=dyn), w


def region_of_attraction_level(loop: ClosedLoop, order: int, phi: float, psi: float,
                               P: Optional[np.ndarray], solver_id):
    """Drake's ``RegionOfAttraction`` on one vertex polynomial system with the candidate
    V = x' P x (physical units), or for P None Drake's own candidate (the Lyapunov
    equation A' P + P A = -I in the coordinates of ``_scales``).

    Returns (rho, P, info): V <= rho certified, or rho = 0 and the reason in ``info``.
    The program runs in coordinates w = x / S2 in which {V <= 1} has unit half-widths,
    stretched by sqrt(rho_est) (rho_est: the smallest sampled level with V' >= 0) so that
    the level it looks for sits near |w| = 1: far levels are numerically hard.  A level
    above rho_est contradicts the samples and is rejected as a numerical failure.
    """
    from pydrake.systems.analysis import RegionOfAttraction, RegionOfAttractionOptions

    if P is None:
        S2 = _scales(loop)
    else:
        k = min(30.0, max(1.0, math.sqrt(_sampled_level(loop, order, phi, psi, P))))
        S2 = np.sqrt(np.diag(np.linalg.inv(P))) * k
    system, w = vertex_system(loop, order, phi, psi, S2)
    opts = RegionOfAttractionOptions()
    opts.state_variables = w
    opts.solver_id = solver_id
    if P is not None:
        Pw = np.diag(S2) @ P @ np.diag(S2)
        Pw = 0.5 * (Pw + Pw.T)
        # RegionOfAttraction assumes (and these drake versions do not check) that V' is
        # negative definite at the origin; without it the S-procedure's (x'x)^d factor
        # lets a numerically "feasible" level through for an unstable loop.
        A = np.diag(1.0 / S2) @ loop.linear_closed_loop(phi, psi) @ np.diag(S2)
        H = A.T @ Pw + Pw @ A
        if np.max(np.linalg.eigvalsh(H)) >= -1e-8 * np.max(np.abs(H)):
            return 0.0, P, ("V' is not negative definite at the origin for this vertex "
                            "(A' P + P A is not negative definite): no certificate")
        with np.errstate(all="ignore"):  # numpy flags object (symbolic) products spuriously
            opts.lyapunov_candidate = w.dot(Pw @ w)
    try:
        V = RegionOfAttraction(system, system.CreateDefaultContext(), opts)
        if P is None:  # the candidate Drake solved for
            from pydrake.math import RealContinuousLyapunovEquation

            A = np.diag(1.0 / S2) @ loop.linear_closed_loop(phi, psi) @ np.diag(S2)
            Pw = RealContinuousLyapunovEquation(A, np.eye(3))
            P = np.diag(1.0 / S2) @ Pw @ np.diag(1.0 / S2)
    except (RuntimeError, ValueError, SystemExit) as e:
        # drake 1.51 reports a failed DRAKE_THROW_UNLESS in RegionOfAttraction as SystemExit
        return 0.0, P, f"RegionOfAttraction found no certificate: {str(e).splitlines()[0][:300]}"
    v = V.Evaluate({w[0]: 1.0, w[1]: 0.0, w[2]: 0.0})
    if not (np.isfinite(v) and v > 0):
        return 0.0, P, "RegionOfAttraction returned a V that is not positive"
    rho = float(Pw[0, 0] / v)  # RegionOfAttraction returns V / rho
    rho_est = _sampled_level(loop, order, phi, psi, P)
    if rho > rho_est * (1 + 1e-3):
        return 0.0, P, (f"RegionOfAttraction's level {rho:.4g} exceeds the sampled level "
                        f"{rho_est:.4g} at which V' >= 0: a numerical failure")
    return rho, P, "ok"


def _sampled_level(loop: ClosedLoop, order: int, phi: float, psi: float, P: np.ndarray,
                   directions: int = 2000, seed: int = 1, cap: float = 1e4) -> float:
    """The smallest V = x' P x over sampled x != 0 with V'(x) >= 0 for the vertex
    polynomial system: an upper bound on its certifiable level (``cap`` if none)."""
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(np.linalg.inv(P))
    d = rng.normal(size=(3, directions))
    d /= np.linalg.norm(d, axis=0)
    radii = np.geomspace(1e-2, math.sqrt(cap), 80)
    X = ((L @ d)[:, :, None] * radii[None, None, :]).reshape(3, -1)
    F = loop.polynomial_dynamics(X, order, phi, psi)
    V = np.einsum("in,ij,jn->n", X, P, X)
    Vdot = 2 * np.einsum("in,ij,jn->n", X, P, F)
    bad = Vdot >= 0
    return float(np.min(V[bad])) if np.any(bad) else cap


def certify(loop: ClosedLoop, taylor_order: int = 3, solver: Optional[str] = None,
            alphas: Optional[Sequence[float]] = None,
            wheel_speed_fractions: Sequence[float] = (0.2, 0.35, 0.5, 0.65, 0.8),
            theta_bound: Optional[float] = None, candidates: int = 2, refine: bool = True,
            samples: int = 20000, progress: bool = False) -> Certificate:
    """The certified ellipsoid of ``loop`` (module docstring: an LMI picks P, then Drake's
    RegionOfAttraction certifies its level on each vertex polynomial system).

    alphas: sector lower bounds scanned (default 12 from 0.03 to 1).
    wheel_speed_fractions: w_b as fractions of the no-load speed (voltage motors only).
    theta_bound: theta_b [rad], at most (and by default) the floor's angle and the
    controller's fall limit, beyond which the model (no floor, the controller on) does
    not hold.  candidates: how many of the best LMI ellipsoids SOS may try.
    rho = 0 (and ``reason``) when there is no certificate.
    """
    t0 = time.perf_counter()
    taylor_sin(0.0, taylor_order)  # validates the order
    solver_id, solver_name = pick_solver(solver)
    S = _scales(loop)
    theta_b = min(loop.model.lying_angle, loop.fall_limit)
    if theta_bound is not None:
        theta_b = min(theta_b, float(theta_bound))
    alphas = list(np.geomspace(0.03, 1.0, 12)) if alphas is None else list(alphas)
    w_bs = ([f * loop.no_load_speed for f in wheel_speed_fractions]
            if loop.back_emf_slope > 0 else [math.inf])

    def done(cert):
        _taylor_baseline(cert, solver_id)
        cert.wall_time_s = time.perf_counter() - t0
        return cert

    def fail(reason):
        return done(Certificate(loop, np.eye(3), 0.0, solver_name, taylor_order, 1.0, 0.0,
                                theta_b, 0.0, reason=reason))

    if np.max(np.linalg.eigvals(loop.linear_closed_loop()).real) >= 0:
        return fail("the closed loop's linearization is not stable: no Lyapunov function")
    found = [r for a in alphas for wb in w_bs
             if (r := _best_lmi(loop, S, a, wb, theta_b, taylor_order, solver_name)) is not None]
    report(progress, f"certify: {len(found)} of {len(alphas) * len(w_bs)} LMI ellipsoids feasible")
    found.sort(key=lambda f: -f[0])
    if found and refine:  # a finer grid around the best (alpha, w_b)
        _, a0, wb0, _, _ = found[0]
        local_w = ([wb0 + d * loop.no_load_speed for d in (-0.1, -0.05, 0.0, 0.05, 0.1)]
                   if math.isfinite(wb0) else [wb0])
        for a in np.geomspace(a0 / 1.3, min(1.0, a0 * 1.3), 5):
            for wb in local_w:
                if math.isfinite(wb) and not 0 < wb < loop.no_load_speed:
                    continue
                r = _best_lmi(loop, S, a, wb, theta_b, taylor_order, solver_name)
                if r is not None:
                    found.append(r)
        found.sort(key=lambda f: -f[0])
    best, reasons = None, []
    for t, a, wb, tb, Qy in found[:candidates]:
        P = np.diag(1.0 / S) @ np.linalg.inv(Qy) @ np.diag(1.0 / S)
        P = 0.5 * (P + P.T)
        rhos = []
        for phi, psi in _vertices(a, taylor_remainder_slope(tb, taylor_order)):
            rho_v, _, info = region_of_attraction_level(loop, taylor_order, phi, psi, P, solver_id)
            rhos.append(rho_v)
            if rho_v <= 0:
                reasons.append(info)
                break
        rho = min(1.0, min(rhos))
        report(progress, f"certify: alpha {a:.3g}, w_b {wb:.4g} rad/s: LMI tilt "
                          f"{math.degrees(S[0] * math.sqrt(t)):.2f} deg, vertex levels "
                          f"{[round(r, 4) for r in rhos]}")
        if rho > 0:
            cand = Certificate(loop, P, rho, solver_name, taylor_order, a, wb, tb,
                               loop.torque_envelope(wb), vertex_rho=rhos)
            if best is None or cand.certified_tilt > best.certified_tilt:
                best = cand
            if rho >= 1.0:
                break
    if best is None:
        return fail("; ".join(reasons) or "no LMI ellipsoid is feasible")
    best.vdot_max_sampled = sample_vdot(best, samples)
    return done(best)


def _taylor_baseline(cert: Certificate, solver_id) -> None:
    """Drake's default candidate on the unsaturated Taylor model (comparison only)."""
    rho, P, _ = region_of_attraction_level(cert.loop, cert.taylor_order, 1.0, 0.0, None, solver_id)
    if rho > 0:
        cert.rho_taylor_unsaturated, cert.P_taylor_unsaturated = rho, P


def sample_vdot(cert: Certificate, samples: int = 20000, seed: int = 0) -> float:
    """max of V'(x) / V(x) over sampled x != 0 in {x' P x <= rho} for the exact-sin,
    saturated loop (``ClosedLoop.true_dynamics``); negative when the samples agree with
    the certificate.  Half the samples on the boundary, half inside."""
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(np.linalg.inv(cert.P))
    d = rng.normal(size=(3, samples))
    d /= np.linalg.norm(d, axis=0)
    r = np.ones(samples)
    r[samples // 2:] = rng.uniform(0.05, 1.0, samples - samples // 2) ** (1.0 / 3)
    X = math.sqrt(cert.rho) * (L @ d) * r
    F = cert.loop.true_dynamics(X)
    V = np.einsum("in,ij,jn->n", X, cert.P, X)
    Vdot = 2 * np.einsum("in,ij,jn->n", X, cert.P, F)
    return float(np.max(Vdot / V))


