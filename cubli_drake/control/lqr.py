"""LQR balancing on an edge or a corner, designed from Drake's linearization (paper 001 VI).

Design (``design_lqr``):
1. Drake's ``Linearize`` of the plant at the equilibrium (``cubli_drake.analysis``):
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
import scipy.linalg
from pydrake.systems.controllers import (
    DiscreteTimeLinearQuadraticRegulator,
    LinearQuadraticRegulator,
)

from ..analysis import controllable_basis, linearize
from ..estimation import quat_to_rotation
from ..plant import edge_axle_frame
from ..robots import RobotSpec, load_robot
from .base import (DEFAULT_PERIOD, FALL_LIMIT, DiscreteController, hinge_angle_and_rate,
                   unit_quaternion, up_in_body)

from pydrake.math import RollPitchYaw, RotationMatrix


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
                raise ValueError(f"lqr weights: {name} {v!r} must be positive")
        if not (math.isfinite(self.torque_scale) and self.torque_scale >= 0):
            raise ValueError(f"lqr weights: torque_scale {self.torque_scale!r} must be >= 0")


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


def zoh(A: np.ndarray, B: np.ndarray, T: float):
    """Exact zero-order-hold discretization (matrix exponential of [[A, B], [0, 0]] T)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * T)
    return E[:n, :n], E[:n, n:]


def _state_kind(name: str, wheel_prefixes) -> str:
    if name.startswith("pivot_"):
        if name.endswith(("_q", "_qx", "_qy", "_qz")):
            return "yaw" if name.endswith("_qz") else "tilt"
        return "rate"
    if any(name.startswith(p) for p in wheel_prefixes):
        return "wheel_angle" if name.endswith("_q") else "wheel_speed"
    raise ValueError(f"state {name!r}: LQR needs the hinge or ball pivot")


def design_lqr(
    robot: "str | RobotSpec",
    pivot: str,
    equilibrium: str,
    period: float = 0.0,
    weights: Optional[LqrWeights] = None,
    integrator: bool = False,
) -> LqrDesign:
    """LQR gain at an edge (hinge) or corner (ball) equilibrium; see the module docs."""
    spec = load_robot(robot)
    if pivot not in ("hinge", "ball"):
        raise ValueError(f"pivot: LQR is designed on 'hinge' or 'ball', got {pivot!r}")
    weights = weights or LqrWeights()
    weights.validate()
    if not (math.isfinite(period) and period >= 0):
        raise ValueError(f"period: {period!r} must be >= 0 (0 = continuous design)")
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
    # uncontrollable (design.md): check on the controllable subsystem.
    ev = np.linalg.eigvals(Ac - Bc @ Kc) if period == 0 else np.abs(np.linalg.eigvals(Ad - Bd @ Kc))
    bad = np.any(ev.real >= 0) if period == 0 else np.any(ev >= 1.0)
    if bad:
        raise RuntimeError(f"LQR for {spec.name} {pivot} {equilibrium} does not stabilize: {ev}")
    return design


def rpy_from_rotation(R: np.ndarray) -> np.ndarray:
    """Drake's roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix, in
    float math; equal to ``RollPitchYaw(RotationMatrix(R)).vector()`` away from pitch =
    +-90 deg (tested), and free of its pybind11 round trips at every tick."""
    return np.array([math.atan2(R[2, 1], R[2, 2]),
                     math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0])),
                     math.atan2(R[1, 0], R[0, 0])])


class LqrController(DiscreteController):
    """u = -K (x - x0) (and -K_i z for the tilt integrator), x built from the estimate.

    Hinge designs use the tilt about the edge (yaw-free); corner designs use roll and
    pitch of R_WB and the world-frame angular velocity, with the estimate's world yaw
    aligned on the first sample to the design's (the estimators have no heading).
    """

    def __init__(self, design: LqrDesign, period: float = DEFAULT_PERIOD,
                 torque_limit: Optional[float] = None, fall_limit: float = FALL_LIMIT, start: float = 0.0,
                 gated: bool = False):
        spec = load_robot(design.robot)
        limit = torque_limit if torque_limit is not None else (spec.motor.torque_limit or math.inf)
        super().__init__(spec.num_wheels, period, limit, fall_limit, start, gated)
        self._d = design
        nx = len(design.x0)
        self._K_x = np.ascontiguousarray(design.K[:, :nx])
        self._K_z = np.ascontiguousarray(design.K[:, nx:])
        names = design.state_names
        self._wheel_q = [names.index(f"{j}_q") for j in spec.wheel_joints]
        self._wheel_w = [names.index(f"{j}_w") for j in spec.wheel_joints]
        self._z = self.DeclareDiscreteState(len(design.integrated))
        self._yaw = self.DeclareDiscreteState(2)  # [aligned?, offset]
        if design.pivot == "hinge":
            self._R_BM = edge_axle_frame(spec).rotation().matrix()
            self._i_theta = names.index("pivot_hinge_q")
            self._i_rate = names.index("pivot_hinge_w")
        else:
            self._i_rpy = [names.index(f"pivot_ball_q{a}") for a in "xyz"]
            self._i_w = [names.index(f"pivot_ball_w{a}") for a in "xyz"]
            self._yaw0 = float(design.x0[self._i_rpy[2]])
            self._up0 = RotationMatrix(RollPitchYaw(design.x0[self._i_rpy])).matrix().T @ [0, 0, 1.0]

    @property
    def design(self) -> LqrDesign:
        return self._d

    def _yaw_offset(self, context, R_WB: np.ndarray) -> float:
        y = context.get_discrete_state(self._yaw).value()
        if y[0] > 0.5:
            return float(y[1])
        return self._yaw0 - math.atan2(R_WB[1, 0], R_WB[0, 0])

    def state(self, context) -> np.ndarray:
        """The full Drake state the design uses, from the input ports."""
        return self.measure(context)[0]

    def measure(self, context):
        """(x, q, yaw offset): the design's state built from the ports, once per tick."""
        x = self._d.x0.copy()
        q = unit_quaternion(self.quaternion.Eval(context))
        w_B = self.angular_velocity.Eval(context)
        yaw = 0.0
        if self._d.pivot == "hinge":
            x[self._i_theta], x[self._i_rate] = hinge_angle_and_rate(q, w_B, self._R_BM)
        else:
            R = quat_to_rotation(q)
            yaw = self._yaw_offset(context, R)
            c, s = math.cos(yaw), math.sin(yaw)
            R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R
            x[self._i_rpy] = rpy_from_rotation(R)
            x[self._i_w] = R @ w_B
        x[self._wheel_q] = self.wheel_angle.Eval(context)
        x[self._wheel_w] = self.wheel_speed.Eval(context)
        return x, q, yaw

    def tilt(self, context, m) -> float:
        x, q, _ = m
        if self._d.pivot == "hinge":
            return float(x[self._i_theta] - self._d.x0[self._i_theta])
        up = up_in_body(q)
        return math.acos(max(-1.0, min(1.0, float(up @ self._up0))))

    def control(self, context, m) -> np.ndarray:
        dx = m[0] - self._d.x0
        if self._d.pivot == "ball":  # yaw is not fed back; keep the angle difference small
            dx[self._i_rpy[2]] = 0.0
        if not self._d.integrated:
            return -(self._K_x @ dx)
        z = context.get_discrete_state(self._z).value()
        return -(self._K_x @ dx) - self._K_z @ z

    def reset_internal_state(self, context, discrete_state):
        discrete_state.set_value(self._z, np.zeros(len(self._d.integrated)))
        discrete_state.set_value(self._yaw, [0.0, 0.0])

    def update_internal_state(self, context, discrete_state, m, torque):
        x, _, yaw = m
        if self._d.integrated:
            z = context.get_discrete_state(self._z).value()
            dz = np.array([x[i] - self._d.x0[i] for i in self._d.integrated])
            discrete_state.set_value(self._z, z + self.period * dz)
        if self._d.pivot == "ball":
            y = context.get_discrete_state(self._yaw).value()
            if y[0] < 0.5:
                discrete_state.set_value(self._yaw, [1.0, yaw])
