"""Quaternions and rotations: the one home of every attitude helper.

Conventions: a quaternion is [w, x, y, z] of R_WB (body to world, Drake's convention and
paper 003's q: its R(q) of eq. (28) is R_BW); angular velocities are in the body frame
unless a name says otherwise.  Every function is scalar-generic (floats or AutoDiffXd,
``cubli_drake.model.scalar``) unless its docstring says it takes floats; on floats each
is plain float arithmetic, cheap enough for a 5 ms law.
"""

import math

import numpy as np

from . import scalar

E_Z = np.array([0.0, 0.0, 1.0])


def _items(a):
    """The entries of a small vector as Python scalars (floats, or AutoDiffXd objects):
    scalar arithmetic on them is the same IEEE arithmetic as on numpy's float64 scalars,
    several times cheaper per operation."""
    return a.tolist() if isinstance(a, np.ndarray) else a


def cross3(a, b) -> np.ndarray:
    """a x b of 3-vectors; ten times cheaper than np.cross on 3-vectors, which matters in
    code that runs at every controller tick."""
    a0, a1, a2 = _items(a)
    b0, b1, b2 = _items(b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def skew(v) -> np.ndarray:
    """[v]x, the matrix with [v]x w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def quat_multiply(p, q) -> np.ndarray:
    """Hamilton product p (x) q of [w, x, y, z] quaternions (paper 003 eq. 13)."""
    pw, px, py, pz = _items(p)
    qw, qx, qy, qz = _items(q)
    return np.array([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ])


def quat_conj(q) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_about_z(angle) -> np.ndarray:
    """The rotation by ``angle`` about the world (or body) z axis."""
    return np.array([scalar.cos(angle / 2), 0.0, 0.0, scalar.sin(angle / 2)])


def quat_to_rotation(q) -> np.ndarray:
    """R_WB of a unit quaternion [w, x, y, z] (paper 000 eq. 7)."""
    w, x, y, z = _items(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (w * y + x * z)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def unit_quaternion(q) -> np.ndarray:
    """q / |q| (the caller checks that |q| > 0 and is finite)."""
    q = np.asarray(q) if scalar.is_autodiff(q) else np.asarray(q, float)
    return q / scalar.sqrt(q @ q)


def up_components(q):
    """The third row of R_WB (paper 000 eq. 7), the world's up in the body frame, as
    three scalars."""
    w, x, y, z = _items(q)
    return 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)


def up_in_body(q) -> np.ndarray:
    """The world's up expressed in the body frame, for a unit quaternion of R_WB."""
    return np.array(up_components(q))


def hinge_angle_and_rate(q, omega_B, R_BM):
    """Tilt about an edge axle (frame M: x along the edge, z toward the centre of mass at
    upright) and its rate, from a unit quaternion and the body rate.

    Yaw-free: only the up direction enters, so an estimator's arbitrary heading does not
    matter.  theta = 0 upright; the rate is omega's component along the edge.
    """
    u0, u1, u2 = up_components(q)
    R = R_BM.tolist() if hasattr(R_BM, "tolist") else R_BM
    # up_M = R_BM^T up_B: only its y and z; the rate is omega's component along M's x.
    uy = R[0][1] * u0 + R[1][1] * u1 + R[2][1] * u2
    uz = R[0][2] * u0 + R[1][2] * u1 + R[2][2] * u2
    w0, w1, w2 = _items(omega_B)
    rate = R[0][0] * w0 + R[1][0] * w1 + R[2][0] * w2
    return scalar.atan2(uy, uz), rate


def yaw_twist(q) -> float:
    """The twist angle about world z of the rotation q (swing-twist decomposition,
    q = swing (x) twist_z with the swing about a horizontal axis)."""
    w, z = q[0], q[3]
    if abs(scalar.value(w)) < 1e-12 and abs(scalar.value(z)) < 1e-12:
        return 0.0  # a half turn about a horizontal axis: no defined twist
    return 2.0 * scalar.atan2(z, w)


def rpy_from_rotation(R) -> np.ndarray:
    """Drake's roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix; equal
    to ``RollPitchYaw(RotationMatrix(R)).vector()`` away from pitch = +-90 deg (tested)."""
    if scalar.is_autodiff(np.asarray(R)):
        c = scalar.sqrt(R[0, 0] * R[0, 0] + R[1, 0] * R[1, 0])
    else:
        c = math.hypot(R[0, 0], R[1, 0])
    return np.array([scalar.atan2(R[2, 1], R[2, 2]), scalar.atan2(-R[2, 0], c),
                     scalar.atan2(R[1, 0], R[0, 0])])


def _taking(u, v):
    """(angle, axis, |axis|) of the smallest rotation taking direction u to v, the axis
    u x v not yet normalized (floats)."""
    u = np.asarray(u, float) / np.linalg.norm(u)
    v = np.asarray(v, float) / np.linalg.norm(v)
    c = float(u @ v)
    axis = np.cross(u, v)
    s = float(np.linalg.norm(axis))
    if s < 1e-9:
        # Parallel: no rotation.  Antiparallel: the axis is lost to round-off, and any
        # axis perpendicular to u serves, with the angle pi.
        if c > 0.0:
            return 0.0, np.array([0.0, 0.0, 1.0]), 1.0
        perp = np.cross(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(u, [0.0, 1.0, 0.0])
        return math.pi, perp, float(np.linalg.norm(perp))
    return math.atan2(s, c), axis, s


def axis_angle_taking(u, v):
    """(angle, unit axis) of the smallest rotation that takes the direction u to v
    (floats): about u x v by the angle between them."""
    angle, axis, s = _taking(u, v)
    return angle, axis / s


def rotation_taking(u, v) -> np.ndarray:
    """The quaternion [w, x, y, z] of the smallest rotation taking direction u to v."""
    angle, axis, s = _taking(u, v)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis / s])


def euler_eq8(q) -> np.ndarray:
    """Paper 000 eq. (8): the angles about body x (theta_P), y (theta_R), z (theta_Y)."""
    q0, q1, q2, q3 = (scalar.value(v) for v in q)
    return np.array([
        math.atan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2)),
        math.asin(max(-1.0, min(1.0, 2 * (q0 * q2 - q1 * q3)))),
        math.atan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3)),
    ])


def tilt_between(up_a, up_b) -> float:
    """The angle [rad] between two unit directions (floats)."""
    return math.acos(max(-1.0, min(1.0, float(np.dot(up_a, up_b)))))


def tilt_error(q_est, R_WB_true) -> float:
    """Angle [rad] between the estimated and the true "up" in the body (yaw ignored)."""
    return tilt_between(quat_to_rotation(q_est).T @ E_Z, np.asarray(R_WB_true).T @ E_Z)
