"""Reduced models of a cube robot, every term taken from its MultibodyPlant.

- ``EdgeModel``: the cube on an edge axle with the wheel along the axle (paper 000
  eq. (3), paper 001 eqs. (16), (21)-(24)): the one planar model behind the region of
  attraction certificate, the system identification and the jump-up threshold.
- ``CubeModel``: the rigid body on its corner with three wheels (paper 003 section III),
  the model the feedback linearization and its linear baseline use.
- ``wheel_friction_torque``: paper 003 eq. (76), the wheel bearing friction.

The tests check each against the plant (``linearize``, ``EvalTimeDerivatives``).
"""

import functools
import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from .plant import GRAVITY, PlantConfig, build_cube_diagram, mass_properties
from .robot import RobotSpec, WheelFriction
from . import scalar
from .rotations import cross3


class ReducedModelError(ValueError):
    """The robot does not fit the reduced model; the message says what is missing."""


# ---------------------------------------------------------------------------- the edge


@dataclass(frozen=True)
class EdgeModel:
    """A cube on its edge axle, the wheel along the axle, on x = (theta, theta', w).

    Paper 000 eq. (3) with the plant's own numbers::

        [I_C   a I_W] [theta'']   [m l g sin(theta) - C_P theta']
        [a I_W   I_W] [w'     ] = [u - C_w w                    ]

    I_C the whole robot's moment about the axle (wheels rigid), I_W the wheel's axial
    moment, a = +-1 the wheel axis along the axle, m l the mass times the centre of mass's
    distance from the axle, C_P and C_w the pivot damping and the wheel's viscous
    friction (the plant's joint damping), u the wheel torque.  Other wheels (cubli_eth's
    two across the edge) turn with the body.  Eq. (3) as printed divides by I_C^O; the
    plant's mass matrix gives I_C^O - I_W (docs/paper-notes.md).
    """

    robot: str
    inertia: float  # I_C^O about the axle, wheels rigid [kg m^2]
    wheel_inertia: float  # I_W, the wheel's axial moment [kg m^2]
    coupling: float  # a: the wheel axis . the axle (+-1)
    ml: float  # m l [kg m]
    gravity: float  # [m/s^2]
    pivot_damping: float  # C_P [N m s/rad]
    wheel_damping: float  # C_w [N m s/rad]
    lying_angle: float = math.pi / 4  # |hinge angle| at which a face reaches the floor [rad]
    wheel_index: int = 0  # which of the robot's wheels is along the axle

    @staticmethod
    def from_robot(spec: RobotSpec, joint_damping: bool = True,
                   gravity: Optional[float] = None) -> "EdgeModel":
        """The model's terms from the robot's MultibodyPlant (``mass_properties``)."""
        mp = mass_properties(spec)
        _, cube = build_cube_diagram(spec, PlantConfig.of("hinge", time_step=0.0))
        axle = cube.X_BM.rotation().matrix()[:, 0]  # the hinge axis, in the body frame
        along = [i for i, a in enumerate(mp.wheel_axes_B) if abs(float(a @ axle)) > 1 - 1e-9]
        if len(along) != 1:
            raise ReducedModelError(
                f"robot {spec.name!r}: {len(along)} of its {spec.num_wheels} wheels spin about "
                "the edge axle; the edge model needs exactly one")
        k = along[0]
        com = mp.p_BoBcm - (mp.p_BoBcm @ axle) * axle  # from the axle
        return EdgeModel(
            robot=spec.name,
            inertia=float(axle @ mp.I_O @ axle),
            wheel_inertia=float(mp.wheel_axial[k]),
            coupling=float(np.sign(mp.wheel_axes_B[k] @ axle)),
            ml=float(mp.mass * np.linalg.norm(com)),
            gravity=GRAVITY if gravity is None else float(gravity),
            pivot_damping=float(spec.pivot_damping) if joint_damping else 0.0,
            wheel_damping=float(spec.wheel_friction.viscous) if joint_damping else 0.0,
            lying_angle=float(min(abs(a) for a in cube.lying_angles)),
            wheel_index=k,
        )

    @staticmethod
    def from_ratios(ratios: Sequence[float], gravity: float = GRAVITY) -> "EdgeModel":
        """The model in units of the motor constant (paper 001 eq. (16) divided by K_m):
        ratios (Theta_hat, Theta_w, C_w, M g) / K_m with Theta_hat = Theta - Theta_w, so
        that its input u is the motor current [A]."""
        a, b, c, d = (float(v) for v in ratios)
        return EdgeModel(robot="", inertia=a + b, wheel_inertia=b, coupling=1.0,
                         ml=d / gravity, gravity=gravity, pivot_damping=0.0, wheel_damping=c)

    def mass_matrix(self) -> np.ndarray:
        c = self.coupling * self.wheel_inertia
        return np.array([[self.inertia, c], [c, self.wheel_inertia]])

    def accelerations(self, sin_theta, rate, wheel_speed, torque):
        """(theta'', w') from sin(theta) (or its polynomial), the rates and the wheel
        torque; numpy arrays or pydrake.symbolic Expressions."""
        Minv = np.linalg.inv(self.mass_matrix())
        g1 = self.ml * self.gravity * sin_theta - self.pivot_damping * rate
        g2 = torque - self.wheel_damping * wheel_speed
        return Minv[0, 0] * g1 + Minv[0, 1] * g2, Minv[1, 0] * g1 + Minv[1, 1] * g2

    def linear(self) -> Tuple[np.ndarray, np.ndarray]:
        """(A, B) on (theta, theta', w) with input u: the Jacobian at upright."""
        Minv = np.linalg.inv(self.mass_matrix())
        G = Minv @ [self.ml * self.gravity, 0.0]
        D = Minv @ np.diag([self.pivot_damping, self.wheel_damping])
        A = np.array([[0.0, 1.0, 0.0],
                      [G[0], -D[0, 0], -D[0, 1]],
                      [G[1], -D[1, 0], -D[1, 1]]])
        return A, np.array([0.0, Minv[0, 1], Minv[1, 1]])

    @property
    def pendulum_rate(self) -> float:
        """The upright's unstable pole without damping, sqrt(A[1, 0]) [rad/s]."""
        return math.sqrt(max(self.linear()[0][1, 0], 1e-12))

    def jump_speed(self) -> float:
        """Paper 000 eq. (23): the wheel speed [rad/s] from which an impulsive brake lifts
        the cube from lying (45 deg) to upright, by conservation of angular momentum about
        the axle through the brake and of energy after it::

            w_w = sqrt((2 - sqrt 2) I_C g (m l)) / I_W
        """
        return math.sqrt((2 - math.sqrt(2)) * self.inertia * self.gravity * self.ml) / self.wheel_inertia


# -------------------------------------------------------------------------- the corner


def wheel_friction_torque(w_w, friction: WheelFriction) -> np.ndarray:
    """Paper 003 eq. (76): sign(w) (tau_c + b_w |w| + c_d w^2), per wheel [N m].

    Written as tau_c sign(w) + b_w w + c_d w |w| (the same function), so that on
    AutoDiffXd its slope at w = 0 is the viscous b_w (sign has zero slope)."""
    w_w = np.asarray(w_w) if scalar.is_autodiff(w_w) else np.asarray(w_w, float)
    return (friction.coulomb * np.sign(w_w) + friction.viscous * w_w
            + friction.drag * w_w * np.abs(w_w))


@dataclass(frozen=True)
class CubeModel:
    """The rigid body on its corner with three wheels about the body axes, all from the
    plant's URDF (paper 003 section III).

    ``I_O``: inertia about the pivot O, wheels rigid; ``I_w``: the wheels' axial moments
    (wheel i about body axis i); ``Ibar_c = I_O - diag(I_w)``.  With the wheels symmetric
    about their axes the body's equation is exactly

        Ibar_c w_dot = -w x (I_O w + I_w w_w) + tau_g(q) - tau + tau_f(w_w)

    (tau_g = m r_c x g_B the gravity torque about O, tau the wheel torques, tau_f eq. 76).
    """

    mass: float
    r_c: np.ndarray  # centre of mass from O, body frame [m]
    I_O: np.ndarray
    I_w: np.ndarray
    gravity: float = GRAVITY

    @classmethod
    def from_robot(cls, spec: RobotSpec, gravity: float = GRAVITY) -> "CubeModel":
        mp = mass_properties(spec)
        axes = np.asarray(mp.wheel_axes_B)
        if axes.shape != (3, 3) or not np.allclose(axes, np.eye(3), atol=1e-9):
            raise ReducedModelError(
                f"robot: {spec.name!r} has wheel axes {axes.tolist()}; the corner model needs "
                "three wheels about the body x, y, z axes")
        if not (math.isfinite(gravity) and gravity > 0):
            raise ReducedModelError(f"gravity: {gravity!r} must be > 0 and finite")
        return cls(mp.mass, np.asarray(mp.p_BoBcm, float).copy(), np.asarray(mp.I_O, float).copy(),
                   np.asarray(mp.wheel_axial, float).copy(), float(gravity))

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

    def gravity_torque(self, R_WB) -> np.ndarray:
        """tau_g = m r_c x g_B about O, body frame [N m]."""
        g_B = R_WB.T @ np.array([0.0, 0.0, -self.gravity])
        return self.mass * cross3(self.r_c, g_B)

    def gyroscopic(self, w, w_w) -> np.ndarray:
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
        """Paper 003 eq. (131)'s gamma for relative wheel speeds: I_O,perp / I_a."""
        return self.I_O_perp / self.axial_wheel_moment

    @property
    def gamma_yaw(self) -> float:
        """The same about the vertical: I_O,diag / I_a (eq. (131)'s beta, + 1)."""
        return self.I_O_diag / self.axial_wheel_moment

    @property
    def delta(self) -> float:
        """Paper 003 eq. (131)'s delta from the plant: m g |r_c| / I_a [1/s^2]."""
        return self.m_g_rc / self.axial_wheel_moment
