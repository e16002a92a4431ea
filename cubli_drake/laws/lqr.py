"""Linear state feedback about an equilibrium: the LQR of paper 001 section VI.

u = -K (x - x0) (and -K_z z for the tilt integrators, z' = x_tilt - x0_tilt), x the full
plant state the design uses, built from the estimate.  The gain comes from
``cubli_drake.control.lqr.design_lqr`` (Drake's LQR on the plant's linearization); this
law only applies it.

Hinge designs use the tilt about the edge (yaw-free); corner designs use the roll and
pitch of R_WB and the world-frame angular velocity, with the estimate's world yaw aligned
on the first sample to the design's (the estimators have no heading; paper 001 eq. (37):
"the dynamics of the unobservable yaw angle is an open integrator", so yaw is not fed
back).
"""

import copy
import math
from typing import List, Sequence

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from ..model import scalar
from ..model.rotations import hinge_angle_and_rate, quat_to_rotation, rpy_from_rotation, up_in_body
from .base import LawError
from .controller import ControllerLaw


class Lqr(ControllerLaw):
    """``design``: anything with ``pivot`` ('hinge' or 'ball'), ``x0`` (the full plant
    state at the equilibrium), ``K`` (nu x (nx + n_integrators)), ``state_names`` (the
    plant's) and ``integrated`` (indices of the integrated tilt states); ``wheel_joints``
    the robot's wheel joint names, ``R_BM`` the hinge's axle frame in the body.
    Internal state: [integrators (n_i), yaw aligned, yaw offset]."""

    def __init__(self, design, wheel_joints: Sequence[str], R_BM=None, name: str = "controller_lqr",
                 **kwargs):
        self.design = design
        self.ni = len(design.integrated)
        super().__init__(name, len(wheel_joints), **kwargs)
        nx = len(design.x0)
        self.x0 = np.asarray(design.x0, float)
        self.K_x = np.ascontiguousarray(design.K[:, :nx])
        self.K_z = np.ascontiguousarray(design.K[:, nx:])
        names = list(design.state_names)
        self.wheel_q = [names.index(f"{j}_q") for j in wheel_joints]
        self.wheel_w = [names.index(f"{j}_w") for j in wheel_joints]
        self.integrated = list(design.integrated)
        self.pivot = design.pivot
        if self.pivot == "hinge":
            if R_BM is None:
                raise LawError(f"{name}: a hinge design needs the axle frame R_BM")
            self.R_BM = np.asarray(R_BM, float)
            self.i_theta = names.index("pivot_hinge_q")
            self.i_rate = names.index("pivot_hinge_w")
        elif self.pivot == "ball":
            self.i_rpy = [names.index(f"pivot_ball_q{a}") for a in "xyz"]
            self.i_w = [names.index(f"pivot_ball_w{a}") for a in "xyz"]
            self.yaw0 = float(self.x0[self.i_rpy[2]])
            self.up0 = RotationMatrix(RollPitchYaw(self.x0[self.i_rpy])).matrix().T @ [0, 0, 1.0]
        else:
            raise LawError(f"{name}: design pivot {self.pivot!r}: LQR runs on a hinge or ball design")

    def num_gains(self) -> int:
        return int(np.size(self.design.K))

    def gain_names(self) -> List[str]:
        cols = list(self.design.state_names) + [f"integral_{self.design.state_names[i]}"
                                                 for i in self.integrated]
        return [f"K[{r}].{c}" for r in range(self.design.K.shape[0]) for c in cols]

    def gain_vector(self) -> np.ndarray:
        return np.concatenate([self.K_x, self.K_z], axis=1).ravel()

    def with_gains(self, gains) -> "Lqr":
        K = np.asarray(gains, float).reshape(self.design.K.shape)
        nx = len(self.x0)
        law = copy.copy(self)
        law.K_x, law.K_z = np.ascontiguousarray(K[:, :nx]), np.ascontiguousarray(K[:, nx:])
        return law

    def initial_internal(self):
        return np.zeros(self.ni + 2)

    def internal_names(self) -> List[str]:
        names = self.design.state_names
        return [f"integral_{names[i]}" for i in self.integrated] + ["yaw_aligned", "yaw_offset"]

    def internal_states(self) -> List[int]:
        n1 = self.num_wheels + 1
        return list(range(n1, n1 + self.ni))

    def _yaw_offset(self, z, R) -> float:
        if scalar.value(z[self.ni]) > 0.5:
            return z[self.ni + 1]
        return self.yaw0 - scalar.atan2(R[1, 0], R[0, 0])

    def measure(self, z, u, t):
        """(x, q, yaw offset): the design's state built from the inputs."""
        x = self.x0.astype(object) if scalar.is_autodiff(u["quaternion"]) else self.x0.copy()
        q = u["quaternion"]
        w_B = u["angular_velocity"]
        yaw = 0.0
        if self.pivot == "hinge":
            x[self.i_theta], x[self.i_rate] = hinge_angle_and_rate(q, w_B, self.R_BM)
        else:
            R = quat_to_rotation(q)
            yaw = self._yaw_offset(z, R)
            c, s = scalar.cos(yaw), scalar.sin(yaw)
            R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R
            x[self.i_rpy] = rpy_from_rotation(R)
            x[self.i_w] = R @ w_B
        x[self.wheel_q] = u["wheel_angle"]
        x[self.wheel_w] = u["wheel_speed"]
        return x, q, yaw

    def latch(self, z, m, t):
        if self.pivot == "ball" and scalar.value(z[self.ni]) < 0.5:
            z = z.copy() if not scalar.is_autodiff(z) else np.array(z, dtype=object)
            z[self.ni], z[self.ni + 1] = 1.0, m[2]
        return z

    def tilt(self, z, m, t):
        x, q, _ = m
        if self.pivot == "hinge":
            return x[self.i_theta] - self.x0[self.i_theta]
        up = up_in_body(q)
        return math.acos(max(-1.0, min(1.0, float(scalar.value(up @ self.up0)))))

    def control(self, z, m, t):
        dx = m[0] - self.x0
        if self.pivot == "ball":  # yaw is not fed back; keep the angle difference small
            dx[self.i_rpy[2]] = 0.0
        if not self.ni:
            return -(self.K_x @ dx)
        return -(self.K_x @ dx) - self.K_z @ z[:self.ni]

    def advance(self, z, m, tau, t):
        if not self.ni:
            return z
        x = m[0]
        dz = np.array([x[i] - self.x0[i] for i in self.integrated])
        out = np.array(z, dtype=object) if scalar.is_autodiff(dz) else z.copy()
        out[:self.ni] = z[:self.ni] + self.period * dz
        return out
