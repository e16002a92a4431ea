"""The edge model the identification fits (paper 001 eqs. (16), (21)-(24)), in the four
ratios it can identify, and the plant's true values of its parameters.

The dynamics are ``cubli_drake.model.reduced.EdgeModel`` (the one reduced edge model):
``EdgeModel.from_ratios(ratios).linear()`` is eq. (23) on (theta, theta', wheel speed)
with the current input; ``EdgeModel.from_robot(spec)`` gives the plant's Theta, Theta_w
and m l.  Here: the identifiable ratios, the parameters they give once one scale is
known, and the housing's geometry that turns m l into r_h.
"""

from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

from ...model.linear import zoh
from ...model.plant import GRAVITY, PlantConfig, build_cube_diagram
from ...model.reduced import EdgeModel
from ...model.robot import RobotSpec
from .errors import SysidError

OUTPUTS = ("theta", "theta_dot", "wheel_speed")  # G_1, G_2, G_3 of eq. (24)
OUTPUT_UNITS = {"theta": "rad/A", "theta_dot": "rad/s/A", "wheel_speed": "rad/s/A"}
RATIO_NAMES = ("Theta_hat/K_m", "Theta_w/K_m", "C_w/K_m", "M_g/K_m")
PARAMETER_NAMES = ("K_m", "C_w", "Theta", "Theta_w", "r_h", "m_l")
PARAMETER_UNITS = {"K_m": "N m/A", "C_w": "N m s/rad", "Theta": "kg m^2",
                   "Theta_w": "kg m^2", "r_h": "m", "m_l": "kg m"}
SCALE_CHOICES = ("K_m", "Theta_w", "Theta", "m_l")


def edge_state_space(ratios: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of eq. (23), state (theta, theta_dot, theta_w_dot), input current,
    from the identifiable ratios (a, b, c, d) = (Theta_hat, Theta_w, C_w, M g) / K_m:
    ``EdgeModel.from_ratios(ratios).linear()``."""
    return EdgeModel.from_ratios(ratios).linear()


def edge_frf(ratios: Sequence[float], freqs_hz: np.ndarray, sample_time: float = 0.0,
             outputs: Sequence[str] = OUTPUTS) -> np.ndarray:
    """G(w) of eq. (24) for ``outputs`` (n_out, K): continuous if ``sample_time`` is 0,
    else the zero-order-hold discretization at ``sample_time`` evaluated on e^{j w T}."""
    A, B = edge_state_space(ratios)
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    rows = [OUTPUTS.index(o) for o in outputs]
    if sample_time > 0:
        A, B = zoh(A, B, sample_time)
        z = np.exp(1j * w * sample_time)
    else:
        z = 1j * w
    eye = np.eye(A.shape[0])
    X = np.stack([np.linalg.solve(zk * eye - A, B) for zk in z], axis=1)  # (3, K)
    return X[rows]


@dataclass
class EdgeParameters:
    """The edge model's physical parameters (SI) and the identifiable ratios they give."""

    K_m: float
    C_w: float
    Theta: float
    Theta_w: float
    m_l: float  # M: mass times the centre of mass's distance from the edge [kg m]
    gravity: float = GRAVITY

    def ratios(self) -> np.ndarray:
        return np.array([self.Theta - self.Theta_w, self.Theta_w, self.C_w,
                         self.m_l * self.gravity]) / self.K_m

    @staticmethod
    def from_ratios(ratios: Sequence[float], fix: str, value: float,
                    gravity: float = GRAVITY) -> "EdgeParameters":
        """The parameters with the unobservable scale taken from ``fix`` = ``value``."""
        a, b, c, d = (float(v) for v in ratios)
        if fix == "K_m":
            K = value
        elif fix == "Theta_w":
            K = value / b
        elif fix == "Theta":
            K = value / (a + b)
        elif fix == "m_l":
            K = value * gravity / d
        else:
            raise SysidError(f"fix: {fix!r} is not one of {', '.join(SCALE_CHOICES)}")
        return EdgeParameters(K_m=K, C_w=c * K, Theta=(a + b) * K, Theta_w=b * K,
                              m_l=d * K / gravity, gravity=gravity)

    def as_dict(self) -> Dict[str, float]:
        return {"K_m": self.K_m, "C_w": self.C_w, "Theta": self.Theta,
                "Theta_w": self.Theta_w, "m_l": self.m_l}


@dataclass
class EdgeGeometry:
    """What r_h needs beside M, and the plant's true values (cubli_drake.model)."""

    edge_axis_B: np.ndarray  # unit, body frame
    wheel_index: int  # the wheel whose axis is the edge's
    housing_mass: float
    housing_r: float  # true housing CoM distance from the edge [m]
    wheel_masses: np.ndarray
    wheel_d: np.ndarray  # wheel centres' distances from the edge toward the CoM [m]
    truth: EdgeParameters

    def r_h(self, m_l: float) -> float:
        return float((m_l - self.wheel_masses @ self.wheel_d) / self.housing_mass)


def edge_geometry(spec: RobotSpec, gravity: Optional[float] = None) -> EdgeGeometry:
    """True edge parameters from the plant: Theta, Theta_w and M = m l from
    ``EdgeModel.from_robot`` (Drake's inertia about the edge through the pivot corner O,
    the wheel's axial moment, the total mass and centre of mass); r_h from the housing
    body's own mass and centre of mass; K_m and C_w from the robot spec
    (motor.torque_constant, wheel_friction.viscous).
    """
    if not isinstance(spec, RobotSpec):
        raise TypeError(f"edge_geometry: spec must be a RobotSpec (load_robot), got {spec!r}")
    edge = EdgeModel.from_robot(spec, gravity=gravity)
    if edge.coupling < 0:
        raise SysidError(f"robot {spec.name!r}: the wheel along the edge spins against the axle's "
                         "direction; the ratio model (eq. 16) takes it along")
    _, cube = build_cube_diagram(spec, PlantConfig.of("hinge", time_step=0.0))
    R_BM = cube.X_BM.rotation().matrix()
    e, n = R_BM[:, 0], R_BM[:, 2]  # the hinge edge through O; toward the CoM across it

    def perp(p):
        p = np.asarray(p, float)
        return p - (p @ e) * e

    plant, body = cube.plant, cube.body
    ctx = plant.CreateDefaultContext()  # wheel angles 0: wheel frames as in the URDF
    masses, d = [], []
    for joint in cube.wheel_joints:
        w = joint.child_body()
        X_BW = plant.CalcRelativeTransform(ctx, body.body_frame(), w.body_frame())
        masses.append(w.default_mass())
        d.append(float(perp(X_BW.multiply(w.default_com())) @ n))
    truth = EdgeParameters(
        K_m=float(spec.motor.torque_constant), C_w=float(spec.wheel_friction.viscous),
        Theta=edge.inertia, Theta_w=edge.wheel_inertia, m_l=edge.ml, gravity=edge.gravity)
    return EdgeGeometry(edge_axis_B=e, wheel_index=edge.wheel_index, housing_mass=float(body.default_mass()),
                        housing_r=float(np.linalg.norm(perp(body.default_com()))),
                        wheel_masses=np.array(masses), wheel_d=np.array(d), truth=truth)
