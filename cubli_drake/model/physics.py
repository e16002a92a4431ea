"""Physical quantities of a cube plant that tests, the demo and analysis share.

Energies and momenta come from the MultibodyPlant itself; these helpers only pick the
reference point and the frame.
"""

import numpy as np

from .plant import CubePlant, support_points


def total_energy(cube: CubePlant, plant_context) -> float:
    """Kinetic plus gravitational potential energy [J] (potential zero at z = 0)."""
    plant = cube.plant
    return float(plant.CalcKineticEnergy(plant_context) + plant.CalcPotentialEnergy(plant_context))


def angular_momentum_about_origin(cube: CubePlant, plant_context) -> np.ndarray:
    """The whole robot's angular momentum about the world origin (the pivot), in world."""
    h = cube.plant.CalcSpatialMomentumInWorldAboutPoint(
        plant_context, [cube.model], np.zeros(3)
    )
    return np.asarray(h.rotational())


def body_pose(cube: CubePlant, plant_context):
    return cube.plant.EvalBodyPoseInWorld(plant_context, cube.body)


def lowest_point_height(cube: CubePlant, plant_context) -> float:
    """Height [m] of the body's lowest collision point; negative is penetration."""
    X_WB = body_pose(cube, plant_context)
    return float(min(X_WB.multiply(s.p_B)[2] - s.radius for s in support_points(cube)))


def tilt_from_vertical(cube: CubePlant, plant_context, axis_B) -> float:
    """Angle [rad] between the body-fixed direction ``axis_B`` and the world's +z."""
    a = body_pose(cube, plant_context).rotation().multiply(np.asarray(axis_B, float))
    return float(np.arccos(np.clip(a[2] / np.linalg.norm(a), -1.0, 1.0)))


def face_down(cube: CubePlant, plant_context) -> tuple:
    """(face name, angle [rad] between that face's outward normal and -z).

    Faces are named by their outward normal in the body frame: "-x" is the face x = 0.
    """
    R = body_pose(cube, plant_context).rotation().matrix()
    best = None
    for i, axis in enumerate("xyz"):
        for sign in (-1, 1):
            n_W = sign * R[:, i]
            angle = float(np.arccos(np.clip(-n_W[2], -1.0, 1.0)))
            if best is None or angle < best[1]:
                best = (("-" if sign < 0 else "+") + axis, angle)
    return best
