"""The spin-up speed of each jump-up stage, from momentum and energy conservation about
the contact (paper 000 eq. (23), in 3-D; paper 001 Fig. 2).

A stage starts at rest at one pose (``up_from_B``: the world's up in the body frame) and
ends at rest at the next (``up_to_B``).  The wheels spin at w relative to the still body;
an impulsive brake locks them, conserving the angular momentum about the contact.  Right
after the lock the body (wheels rigid, spatial inertia I_C about the contact point C)
turns at omega about the axis n that carries up_from_B to up_to_B; the kinetic energy
1/2 omega^2 n^T I_C n must lift the centre of mass (m, r_c from C) by
dU = m g r_c . (up_to_B - up_from_B).  The body turns about -(up_from x up_to) in its own
frame (the world's up, seen from the body, turns the other way), so

    n = up_to_B x up_from_B / |.|,  omega = sqrt(2 dU / (n^T I_C n)).

- ``edge`` (face to edge, Fig. 2a): C is on the edge the cube lies on, which holds the
  body like an axle: only the momentum along the edge e (n = e) counts, the edge's
  impulse absorbs the rest.  The wheels need h . e = (e^T I_C e) omega, which is paper
  000 eq. (23), w_W = sqrt((2 - sqrt 2) I_C^O g m l) / I_W, for a wheel along e and a
  45 deg lift.
- ``corner`` (edge to corner, Fig. 2b): C is the corner that stays on the floor, a ball
  joint: omega = I_C^-1 h, so the wheels' momentum must be h = I_C n omega for the body to
  turn about n (toward the corner pose) and not off to the side.

Wheel speeds: the least-norm speeds (relative to the body) whose momentum
sum_i I_w,i w_i a_i gives the needed h (along e only, for an edge).  The plant version
(``stage_spin_up``) takes m, r_c and I_C from the robot's MultibodyPlant
(``mass_properties``: Drake's spatial inertia of body and wheels about O, shifted to C).
"""

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from pydrake.multibody.tree import RotationalInertia, SpatialInertia

from .plant import PlantConfig, build_cube_diagram, equilibrium_pose, mass_properties, nearest_support
from .robot import RobotSpec

GRAVITY = 9.81
STAGES = {"edge": ("lying", "edge"), "corner": ("edge", "corner")}


@dataclass(frozen=True)
class StageSpinUp:
    """The threshold of one stage (module docstring)."""

    contact: str  # "edge" (an axle) or "corner" (a ball)
    axis_B: np.ndarray  # n, the body's rotation axis right after the lock (body frame)
    inertia: float  # n^T I_C n [kg m^2]
    lift: float  # dU [J]
    omega: float  # body rate right after the lock [rad/s]
    momentum_B: np.ndarray  # the wheels' momentum needed before the lock [N m s], body frame
    wheel_speeds: np.ndarray  # rad/s per wheel, relative to the body (least norm)

    @property
    def speed(self) -> float:
        """|wheel_speeds| [rad/s]: one wheel's speed (edge) or the pair's magnitude (corner)."""
        return float(np.linalg.norm(self.wheel_speeds))


def spin_up_threshold(mass: float, r_c_B, I_C_B, up_from_B, up_to_B, wheel_axes_B: Sequence,
                      wheel_axial: Sequence[float], hinge_axis_B=None,
                      gravity: float = GRAVITY) -> StageSpinUp:
    """The stage's threshold (module docstring) from mass properties about the contact C:
    ``r_c_B`` the centre of mass from C, ``I_C_B`` the 3x3 inertia about C (wheels rigid),
    both in the body frame; ``hinge_axis_B`` the contact edge's direction (None: a corner)."""
    u = np.asarray(up_from_B, float) / np.linalg.norm(up_from_B)
    v = np.asarray(up_to_B, float) / np.linalg.norm(up_to_B)
    I = np.asarray(I_C_B, float)
    r_c = np.asarray(r_c_B, float)
    cross = np.cross(v, u)
    if np.linalg.norm(cross) < 1e-9:
        raise ValueError("spin_up_threshold: the two poses have the same up direction")
    n = cross / np.linalg.norm(cross)
    lift = mass * gravity * float(r_c @ (v - u))
    if not lift > 0:
        raise ValueError(f"spin_up_threshold: the stage lowers the centre of mass ({lift:.4g} J)")
    A = np.column_stack([np.asarray(a, float) * Iw for a, Iw in zip(wheel_axes_B, wheel_axial)])
    if hinge_axis_B is not None:
        e = np.asarray(hinge_axis_B, float) / np.linalg.norm(hinge_axis_B)
        if abs(abs(float(e @ n)) - 1.0) > 1e-6:
            raise ValueError("spin_up_threshold: the edge does not carry one pose to the other")
        n = e * math.copysign(1.0, float(e @ n))
        inertia = float(n @ I @ n)
        omega = math.sqrt(2.0 * lift / inertia)
        h = n * inertia * omega  # only h . e counts; least norm: along e
        speeds = np.linalg.pinv((n @ A)[None, :]) @ [inertia * omega]
    else:
        inertia = float(n @ I @ n)
        omega = math.sqrt(2.0 * lift / inertia)
        h = I @ n * omega
        speeds = np.linalg.pinv(A) @ h
        if np.linalg.norm(A @ speeds - h) > 1e-9 * max(1.0, np.linalg.norm(h)):
            raise ValueError("spin_up_threshold: the wheels cannot carry the momentum the corner needs")
    return StageSpinUp("edge" if hinge_axis_B is not None else "corner", n, inertia, lift, omega,
                       h, np.asarray(speeds, float).ravel())


def stage_spin_up(spec: RobotSpec, stage: str, gravity: float = GRAVITY) -> StageSpinUp:
    """``spin_up_threshold`` of ``stage`` ('edge': lying on the z = 0 face to the x edge
    through O; 'corner': that edge to the corner O) with the robot's MultibodyPlant: the
    poses are the free pivot's equilibria, the contact the support sphere at O (an edge:
    the x edge through it), the inertia Drake's spatial inertia about O shifted there."""
    if stage not in STAGES:
        raise ValueError(f"stage: {stage!r} is not one of {', '.join(STAGES)}")
    mp = mass_properties(spec)
    _, cube = build_cube_diagram(spec, PlantConfig.of("free"))
    up = {name: equilibrium_pose(cube, name).rotation().matrix().T @ [0.0, 0.0, 1.0]
          for name in STAGES[stage]}
    p_C = nearest_support(cube, np.zeros(3)).p_B
    M_O = SpatialInertia.MakeFromCentralInertia(
        mp.mass, mp.p_BoBcm,
        RotationalInertia(*_central(mp)))
    I_C = M_O.Shift(p_C).CalcRotationalInertia().CopyToFullMatrix3()
    hinge = np.array([1.0, 0.0, 0.0]) if stage == "edge" else None
    first, second = STAGES[stage]
    return spin_up_threshold(mp.mass, mp.p_BoBcm - p_C, I_C, up[first], up[second],
                             mp.wheel_axes_B, mp.wheel_axial, hinge, gravity)


def _central(mp) -> tuple:
    """(Ixx, Iyy, Izz, Ixy, Ixz, Iyz) about the centre of mass, from I_O (parallel axes)."""
    c = mp.p_BoBcm
    I = mp.I_O - mp.mass * (float(c @ c) * np.eye(3) - np.outer(c, c))
    return I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]
