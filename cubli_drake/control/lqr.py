"""LQR design for balancing on an edge or a corner from Drake's linearization (paper 001
VI).  The law that applies the gain is ``cubli_drake.laws.lqr``.

Design (``design_lqr``):
1. Drake's ``Linearize`` of the plant at the equilibrium (``cubli_drake.model.linear``):
   the hinge for an edge, the ball pivot for the corner.
2. Drop the states that no other state depends on and that a robot need not hold:
   the wheel angles and, on the corner, the yaw (paper 001 eq. 37: "the dynamics of the
   unobservable yaw angle is an open integrator").
3. Remove the uncontrollable modes by an orthogonal change of coordinates onto the
   controllable subspace (paper 001: the angular momentum about the vertical), design
   there with Drake's ``LinearQuadraticRegulator`` (continuous) or, at the controller
   period, ``DiscreteTimeLinearQuadraticRegulator`` on the ZOH discretization, and map
   the gain back.
4. Optional integrator on the tilt angles, to cancel a constant sensor bias (paper 001
   Figs. 9-12 run "with an integrator as in [8]").

Weights by Bryson's rule: ``max_tilt`` [rad], ``max_rate`` [rad/s], ``max_wheel_speed``
[rad/s] and the torque limit set the diagonal of Q and R.
"""

import math
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
from pydrake.systems.controllers import (
    DiscreteTimeLinearQuadraticRegulator,
    LinearQuadraticRegulator,
)

from ..laws.base import LawError
from ..laws.controller import DEFAULT_PERIOD
from ..model.linear import controllable_basis, linearize, zoh
from ..model.robot import RobotSpec


@dataclass
class LqrWeights:
    max_tilt: float = math.radians(3.0)
    max_rate: float = 1.0
    max_wheel_speed: float = 200.0
    max_integral: float = math.radians(1.0)  # rad s, integrator states
    torque_scale: float = 0.0  # 0: the robot's torque limit

    def validate(self):
        for name in ("max_tilt", "max_rate", "max_wheel_speed", "max_integral"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise LawError(f"lqr weights: {name} {v!r} must be positive")
        if not (math.isfinite(self.torque_scale) and self.torque_scale >= 0):
            raise LawError(f"lqr weights: torque_scale {self.torque_scale!r} must be >= 0")


@dataclass
class LqrDesign:
    robot: str
    pivot: str
    equilibrium: str
    state_names: List[str]  # the full Drake state
    x0: np.ndarray
    K: np.ndarray  # (nu, n_full [+ n_int]) on x - x0 (and the integrator states)
    A: np.ndarray  # continuous full model (with integrator rows if any)
    B: np.ndarray
    period: float  # 0 = continuous design
    integrated: List[int] = field(default_factory=list)  # state indices integrated
    kept: List[int] = field(default_factory=list)
    controllable_dim: int = 0

    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Continuous A - B K, restricted to the fed-back states (the dropped ones are
        pure integrators of the others, eigenvalue 0, which the loop does not use)."""
        idx = self.kept + list(range(len(self.state_names), self.A.shape[0]))
        Acl = self.A - self.B @ self.K
        return np.linalg.eigvals(Acl[np.ix_(idx, idx)])

    def discrete_closed_loop_eigenvalues(self, period: Optional[float] = None) -> np.ndarray:
        T = period or self.period or DEFAULT_PERIOD
        idx = self.kept + list(range(len(self.state_names), self.A.shape[0]))
        Ad, Bd = zoh(self.A[np.ix_(idx, idx)], self.B[idx], T)
        return np.linalg.eigvals(Ad - Bd @ self.K[:, idx])


def _state_kind(name: str, wheel_prefixes) -> str:
    if name.startswith("pivot_"):
        if name.endswith(("_q", "_qx", "_qy", "_qz")):
            return "yaw" if name.endswith("_qz") else "tilt"
        return "rate"
    if any(name.startswith(p) for p in wheel_prefixes):
        return "wheel_angle" if name.endswith("_q") else "wheel_speed"
    raise LawError(f"state {name!r}: LQR needs the hinge or ball pivot")


def design_lqr(
    spec: RobotSpec,
    pivot: str,
    equilibrium: str,
    period: float = 0.0,
    weights: Optional[LqrWeights] = None,
    integrator: bool = False,
) -> LqrDesign:
    """LQR gain at an edge (hinge) or corner (ball) equilibrium; see the module docs."""
    if pivot not in ("hinge", "ball"):
        raise LawError(f"pivot: LQR is designed on 'hinge' or 'ball', got {pivot!r}")
    weights = weights or LqrWeights()
    weights.validate()
    if not (math.isfinite(period) and period >= 0):
        raise LawError(f"period: {period!r} must be >= 0 (0 = continuous design)")
    lin = linearize(spec, pivot, equilibrium, time_step=0.0)
    names = lin.state_names
    n = len(names)
    prefixes = tuple(j + "_" for j in spec.wheel_joints)
    kinds = [_state_kind(s, prefixes) for s in names]
    kept = [i for i, k in enumerate(kinds) if k not in ("wheel_angle", "yaw")]
    A, B = lin.A, lin.B
    integrated = [i for i, k in enumerate(kinds) if k == "tilt"] if integrator else []
    ni = len(integrated)
    # Augment: z' = x_tilt.
    Aa = np.zeros((n + ni, n + ni))
    Aa[:n, :n] = A
    for r, i in enumerate(integrated):
        Aa[n + r, i] = 1.0
    Ba = np.vstack([B, np.zeros((ni, B.shape[1]))])
    idx = kept + list(range(n, n + ni))
    Ar, Br = Aa[np.ix_(idx, idx)], Ba[idx]
    scale = {"tilt": weights.max_tilt, "rate": weights.max_rate,
             "wheel_speed": weights.max_wheel_speed}
    q_diag = [1.0 / scale[kinds[i]] ** 2 for i in kept] + [1.0 / weights.max_integral ** 2] * ni
    torque = weights.torque_scale or spec.motor.torque_limit or 1.0
    R = np.eye(B.shape[1]) / torque ** 2
    V = controllable_basis(Ar, Br)
    Ac, Bc = V.T @ Ar @ V, V.T @ Br
    Qc = V.T @ np.diag(q_diag) @ V
    if period > 0:
        Ad, Bd = zoh(Ac, Bc, period)
        Kc, _ = DiscreteTimeLinearQuadraticRegulator(Ad, Bd, Qc, R)
    else:
        Kc, _ = LinearQuadraticRegulator(Ac, Bc, Qc, R)
    K = np.zeros((B.shape[1], n + ni))
    K[:, idx] = Kc @ V.T
    design = LqrDesign(robot=spec.name, pivot=pivot, equilibrium=equilibrium, state_names=names,
                       x0=lin.x0, K=K, A=Aa, B=Ba, period=period, integrated=integrated,
                       kept=kept, controllable_dim=V.shape[1])
    # LinearQuadraticRegulator can return a non-stabilizing K when modes are
    # uncontrollable: check on the controllable subsystem.
    ev = np.linalg.eigvals(Ac - Bc @ Kc) if period == 0 else np.abs(np.linalg.eigvals(Ad - Bd @ Kc))
    bad = np.any(ev.real >= 0) if period == 0 else np.any(ev >= 1.0)
    if bad:
        raise RuntimeError(f"LQR for {spec.name} {pivot} {equilibrium} does not stabilize: {ev}")
    return design
