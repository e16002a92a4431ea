"""Attitude estimators: each outputs a unit quaternion and the body's angular velocity.

All three share one fusion core (``TiltFusion``): integrate the bias-corrected gyro with
the quaternion kinematics, and pull the estimate toward a measured "up" direction with a
PI law on the cross-product error (Mahony et al. 2008).  They differ in how they measure
"up" and the angular velocity:

- ``Ahrs``: paper 000 section 3.1 (Fig. 10): one IMU, its (low-pass filtered)
  accelerometer taken as "up", PI gains K_P = 2.0, K_I = 0.001 (eq. 21), first-order
  quaternion update (eqs. 9-10), Euler angles by eq. (8).
- ``ComplementaryFilter``: paper 003 section V: one IMU anywhere on the body; the
  centripetal and tangential accelerations of its lever arm about the pivot are removed
  before use, so it needs no sensor at the pivot.
- ``MultiAccelerometerTilt``: paper 001 section V (Trimpe and D'Andrea 2010): several
  accelerometers at known positions p_i; M = Q P (eq. 34), Q_hat = M X_hat with
  X_hat = P^T (P P^T)^-1 (eq. 35), and "up" = first column of Q_hat (eq. 36): exact for
  any rotation about the fixed pivot, whatever the motion.  Fused with the mean gyro.

``TrueState`` puts the plant's true state on the same outputs, so every controller also
runs on the truth (analysis, and separating estimation from control errors).

Gyro bias: averaged over a start-up window (default 1 s; the cube at rest or balancing),
then tracked by the integral term; the estimate is the ``gyro_bias`` output (body frame).
The attitude starts from the first "up" sample and is filtered throughout.

Bad input: a measurement with a NaN or infinity (or a zero "up") is not used: ``valid``
is 0 for that sample and ``invalid_count`` counts them.  If only "up" is bad (an
accelerometer dropout) and the start-up window is over, the attitude propagates on the
gyro alone (the fusion step without the correction; the bias estimate held); if the
gyro is bad, the attitude is held and ``angular_velocity`` is NaN, so that a controller
sees the bad sample (``cubli_drake.laws.controller``: it holds still, and latches a
fault if the dropout lasts).  ``docs/faults.md``.
"""

import math
from typing import List, Sequence

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.eigen_geometry import Quaternion_
from pydrake.math import RigidTransform, RollPitchYaw_, RotationMatrix_

from ..model import scalar
from ..model.rotations import E_Z, cross3, euler_eq8, rotation_taking
from .base import Law, LawError, check_positive, ports

ESTIMATOR_KINDS = ("ahrs", "complementary", "multi_accelerometer")
STATE_OUTPUTS = ("quaternion", "angular_velocity")


def fusion_step(q, integral, bias, up, omega, kp, ki, T):
    """One Mahony step in plain scalar arithmetic (it runs at 200 Hz per estimator;
    numpy's per-call overhead on 3-vectors was most of its cost; the entries are taken as
    Python scalars, the same IEEE arithmetic as numpy's).  The caller checks that ``up``
    is not zero.  Returns (q, integral)."""
    q, integral, bias, up, omega = (v.tolist() if isinstance(v, np.ndarray) else v
                                    for v in (q, integral, bias, up, omega))
    w0, x0, y0, z0 = q
    # estimated up in the body frame: the third row of R_WB
    vx, vy, vz = 2 * (x0 * z0 - w0 * y0), 2 * (y0 * z0 + w0 * x0), 1 - 2 * (x0 * x0 + y0 * y0)
    n = scalar.sqrt(up[0] * up[0] + up[1] * up[1] + up[2] * up[2])
    ax, ay, az = up[0] / n, up[1] / n, up[2] / n
    ex, ey, ez = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx  # a x v
    ix, iy, iz = integral[0] + ex * T, integral[1] + ey * T, integral[2] + ez * T
    wx = omega[0] - bias[0] + kp * ex + ki * ix
    wy = omega[1] - bias[1] + kp * ey + ki * iy
    wz = omega[2] - bias[2] + kp * ez + ki * iz
    # Paper 000 eqs. (9)-(10): q + T/2 q (x) (0, w), then renormalize.
    h = 0.5 * T
    w1 = w0 + h * (-x0 * wx - y0 * wy - z0 * wz)
    x1 = x0 + h * (w0 * wx + y0 * wz - z0 * wy)
    y1 = y0 + h * (w0 * wy + z0 * wx - x0 * wz)
    z1 = z0 + h * (w0 * wz + x0 * wy - y0 * wx)
    m = scalar.sqrt(w1 * w1 + x1 * x1 + y1 * y1 + z1 * z1)
    return (w1 / m, x1 / m, y1 / m, z1 / m), (ix, iy, iz)


class TiltFusion(Law):
    """Gyro integration with a PI pull toward a measured "up"; subclasses measure "up".

    State: quaternion (4), integral of the error (3), start-up bias (3), start-up gyro
    sum (3), spare (3), sample count (1), invalid count (1), last sample valid (1).
    Outputs: ``quaternion``, ``angular_velocity`` (body, bias removed: it reads the
    current gyro input), ``gyro_bias`` (body), ``euler`` (paper 000 eq. 8), ``valid``,
    ``invalid_count``.
    """

    _Q, _I, _B, _SG, _SU, _N, _BAD, _OK = (slice(0, 4), slice(4, 7), slice(7, 10),
                                            slice(10, 13), slice(13, 16), 16, 17, 18)
    SIZE = 19
    feedthrough = frozenset({"angular_velocity"})
    gyro_input = "gyro"  # the input the rate reads (subclasses with several IMUs: "gyros")

    @property
    def feedthrough_inputs(self):
        return {"angular_velocity": frozenset({self.gyro_input})}

    def __init__(self, name: str, period: float, kp: float, ki: float, bias_window: float = 1.0):
        self.name = name
        self.period = check_positive(name, "period", period)
        self.kp = check_positive(name, "kp", kp, allow_zero=True)
        self.ki = check_positive(name, "ki", ki, allow_zero=True)
        check_positive(name, "bias_window", bias_window, allow_zero=True)
        self.window = int(round(bias_window / period))
        self.outputs = ports(("quaternion", 4), ("angular_velocity", 3), ("gyro_bias", 3),
                             ("euler", 3), ("valid", 1), ("invalid_count", 1))

    def initial_state(self) -> np.ndarray:
        x0 = np.zeros(self.SIZE)
        x0[0] = 1.0
        return x0

    def state_names(self) -> List[str]:
        n = self.name
        return ([f"{n}.q{c}" for c in "wxyz"] + [f"{n}.integral_{a}" for a in "xyz"]
                + [f"{n}.startup_bias_{a}" for a in "xyz"] + [f"{n}.gyro_sum_{a}" for a in "xyz"]
                + [f"{n}.spare{i}" for i in range(3)] + [f"{n}.samples", f"{n}.invalid", f"{n}.valid"])

    # Subclasses: (up_B, omega_B), both raw (omega still carries the bias).
    def measure(self, x, u):
        raise NotImplementedError

    def rate(self, u) -> np.ndarray:
        """The raw body rate alone (for the ``angular_velocity`` output)."""
        raise NotImplementedError

    def bias(self, x) -> np.ndarray:
        return x[self._B] - self.ki * x[self._I]

    def _startup(self, x, n: int, omega) -> None:
        """Start-up bias estimate: the mean gyro over the window, applied at its end.

        It assumes the robot still (held, or lying) or balancing with little net motion;
        a scenario that releases a tilted robot holds it first (``initial.hold_until``),
        as paper 001's Cubli "must be started while holding the Cubli near the
        equilibrium position" (Fig. 1 caption).
        """
        x[self._SG] += omega
        if n + 1 == self.window:
            x[self._B] = x[self._SG] / self.window

    def update(self, x, u, t):
        x = x.copy()
        ok = scalar.all_finite(*u.values())  # a NaN or infinity in a sample: not used
        if ok:
            up, omega = self.measure(x, u)
            uu = up @ up
            ok = scalar.isfinite(uu) and scalar.value(uu) > 1e-12 and scalar.all_finite(omega)
        if not ok:
            x[self._BAD] += 1
            x[self._OK] = 0.0
            if scalar.value(x[self._N]) >= self.window and scalar.all_finite(u[self.gyro_input]):
                omega = self.rate(u)
                if scalar.all_finite(omega):  # "up" is bad: propagate on the gyro alone
                    x[self._Q], _ = fusion_step(x[self._Q], x[self._I], self.bias(x), E_Z,
                                                omega, 0.0, 0.0, self.period)
            return x
        x[self._OK] = 1.0
        n = int(scalar.value(x[self._N]))
        if n < self.window:
            self._startup(x, n, omega)
            x[self._N] = n + 1
            if n == 0:
                x[self._Q] = rotation_taking(scalar.values(up), E_Z)
                return x
        x[self._Q], x[self._I] = fusion_step(
            x[self._Q], x[self._I], x[self._B], up, omega, self.kp, self.ki, self.period)
        return x

    def output(self, x, u, t):
        omega = self.rate(u) if scalar.all_finite(u[self.gyro_input]) else None
        if omega is None or not scalar.all_finite(omega):
            omega = np.full(3, np.nan)  # a NaN or infinity in the gyro sample: no rate
        q = x[self._Q]
        return (q, omega - self.bias(x), self.bias(x), euler_eq8(q), x[self._OK:self._OK + 1],
                x[self._BAD:self._BAD + 1])

    def internal_states(self) -> List[int]:
        return list(range(0, 7))


class Ahrs(TiltFusion):
    """Paper 000's AHRS (section 3.1, Fig. 10) on one IMU.

    Inputs ``accel`` and ``gyro`` in the sensor frame S, already filtered as the paper
    does (25 Hz low-pass on the accelerometer, 40 Hz Butterworth on the gyro;
    ``cubli_drake.laws.filters``).  ``X_BS`` is the IMU's pose on the body.
    """

    KP = 2.0  # paper 000 eq. (21), AHRS PI
    KI = 0.001
    ACCEL_CUTOFF_HZ = 25.0  # paper 000 section 3.4
    GYRO_CUTOFF_HZ = 40.0  # paper 000 eq. (21)

    def __init__(self, X_BS: RigidTransform, period: float = 0.005, kp: float = KP,
                 ki: float = KI, bias_window: float = 1.0, name: str = "ahrs"):
        super().__init__(name, period, kp, ki, bias_window)
        self.R_BS = X_BS.rotation().matrix()
        self.inputs = ports(("accel", 3), ("gyro", 3))

    def measure(self, x, u):
        return self.R_BS @ u["accel"], self.R_BS @ u["gyro"]

    def rate(self, u):
        return self.R_BS @ u["gyro"]


class ComplementaryFilter(TiltFusion):
    """Paper 003's quaternion complementary filter: one IMU anywhere on the body.

    The accelerometer at p (from the pivot O) reads a_p - g with
    a_p = alpha x p + omega x (omega x p) for a body turning about the fixed pivot;
    that term, from the gyro and its finite difference, is removed before the reading
    is taken as "up".  Crossover: ``kp`` [rad/s] (paper 003 gives no value; 1 rad/s).
    State: the fusion's, then the last bias-corrected rate (3).
    """

    def __init__(self, X_BS: RigidTransform, period: float = 0.005, kp: float = 1.0,
                 ki: float = 0.02, bias_window: float = 1.0, name: str = "complementary"):
        super().__init__(name, period, kp, ki, bias_window)
        self.R_BS = X_BS.rotation().matrix()
        self.p = X_BS.translation().copy()
        self.inputs = ports(("accel", 3), ("gyro", 3))

    def initial_state(self) -> np.ndarray:
        return np.concatenate([super().initial_state(), np.zeros(3)])

    def state_names(self) -> List[str]:
        return super().state_names() + [f"{self.name}.last_rate_{a}" for a in "xyz"]

    def rate(self, u):
        return self.R_BS @ u["gyro"]

    def measure(self, x, u):
        f = self.R_BS @ u["accel"]
        omega = self.rate(u)
        w = omega - self.bias(x)
        alpha = (w - x[self.SIZE:]) / self.period
        lever = cross3(alpha, self.p) + cross3(w, cross3(w, self.p))
        return f - lever, omega

    def update(self, x, u, t):
        # The fusion step, then the rate for the next alpha (both from this tick's inputs
        # and the state before the update).
        nxt = super().update(x, u, t)
        w = self.rate(u) - self.bias(x)
        if scalar.all_finite(w):
            nxt[self.SIZE:] = w
        return nxt


class MultiAccelerometerTilt(TiltFusion):
    """Paper 001 section V: "up" from N >= 4 non-coplanar accelerometers (eqs. 34-36).

    Inputs ``accels`` and ``gyros`` (3 N each): the N sensors' readings stacked, each in
    its own sensor frame; ``X_BS`` lists the poses (positions from the pivot O, in the
    body).  Eq. (36) and the mean rate are each one product with a 3 x 3N matrix built
    offline.
    """

    gyro_input = "gyros"

    def __init__(self, X_BS: Sequence[RigidTransform], period: float = 0.005,
                 kp: float = Ahrs.KP, ki: float = Ahrs.KI, bias_window: float = 1.0,
                 name: str = "multi_accelerometer"):
        super().__init__(name, period, kp, ki, bias_window)
        if len(X_BS) < 4:
            raise LawError(f"{name}: X_BS: {len(X_BS)} accelerometers; eq. (35) needs at least 4")
        R = [X.rotation().matrix() for X in X_BS]
        P = np.vstack([np.ones(len(X_BS)), np.column_stack([X.translation() for X in X_BS])])
        if np.linalg.matrix_rank(P) < 4:
            raise LawError(f"{name}: X_BS: the accelerometer positions are coplanar; "
                           "P P^T is singular")
        self.x_hat = P.T @ np.linalg.inv(P @ P.T)  # eq. (35), offline
        n = self.num_sensors = len(X_BS)
        # up_B = sum_i x_hat[i, 0] R_BS_i a_i (eq. 36); omega_B = mean_i R_BS_i g_i.
        self.W_up = np.hstack([self.x_hat[i, 0] * R[i] for i in range(n)])
        self.W_rate = np.hstack(R) / n
        self.inputs = ports(("accels", 3 * n), ("gyros", 3 * n))

    def measure(self, x, u):
        return self.W_up @ u["accels"], self.rate(u)  # eq. (36)

    def rate(self, u):
        return self.W_rate @ u["gyros"]


class TrueState(Law):
    """The plant's true state on an estimator's outputs: ``quaternion`` (4, [w, x, y, z]
    of R_WB), ``angular_velocity`` (3, body frame), ``wheel_angle`` and ``wheel_speed``
    (n, relative to the body), from input ``plant_state`` ([q; v] of the plant).

    The pivot's kinematics with Drake's own rotation types (so that on the ball and the
    free pivot the values are the plant's to the bit): hinge, R_WB = Rx(theta) R_MB; ball
    (Drake's BallRpyJoint), R_WB = Rz(yaw) Ry(pitch) Rx(roll) and v the world angular
    velocity; free, q holds the quaternion and v starts with the world angular velocity.
    Checked against the plant's kinematics in the tests.  Outputs read the input (no
    state): a controller sampling them reads the plant at its tick.
    """

    feedthrough = frozenset({"quaternion", "angular_velocity", "wheel_angle", "wheel_speed"})

    def __init__(self, pivot: str, nx: int, pivot_q: int, pivot_v: int, wheel_q: Sequence[int],
                 wheel_v: Sequence[int], R_MB=None, period: float = 0.005, name: str = "true_state"):
        if pivot not in ("hinge", "ball", "free"):
            raise LawError(f"{name}: pivot {pivot!r} is not hinge, ball or free")
        self.name, self.pivot, self.period = name, pivot, period
        self.pq, self.pv = int(pivot_q), int(pivot_v)
        self.wq, self.wv = list(wheel_q), list(wheel_v)
        self.R_MB = None if R_MB is None else np.asarray(R_MB, float)
        self._R_MB = None  # R_MB as a Drake RotationMatrix, made at first use
        n = len(self.wq)
        self.inputs = ports(("plant_state", nx))
        self.outputs = ports(("quaternion", 4), ("angular_velocity", 3), ("wheel_angle", n),
                             ("wheel_speed", n))

    @staticmethod
    def of(cube, period: float = 0.005, name: str = "true_state") -> "TrueState":
        """The law for a ``CubePlant``."""
        plant = cube.plant
        nq = plant.num_positions()
        pivot = cube.config.pivot
        R_MB = None
        if pivot == "free":
            pq, pv = cube.body.floating_positions_start(), nq + cube.body.floating_velocities_start_in_v()
        else:
            pq, pv = cube.pivot_joint.position_start(), nq + cube.pivot_joint.velocity_start()
            if pivot == "hinge":
                R_MB = cube.X_BM.rotation().inverse().matrix()
        return TrueState(pivot, nq + plant.num_velocities(), pq, pv,
                         [j.position_start() for j in cube.wheel_joints],
                         [nq + j.velocity_start() for j in cube.wheel_joints], R_MB, period, name)

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def update(self, x, u, t):
        return x

    def rotation(self, s):
        """R_WB (a Drake RotationMatrix of the state's scalar type)."""
        T = float
        if scalar.is_autodiff(s):
            T, s = AutoDiffXd, scalar.to_autodiff(s)
        if self.pivot == "free":
            # Drake's discrete plant lets |q| drift (~1e-4 after a brake's lock); the
            # rotation needs a unit quaternion.
            q = s[self.pq:self.pq + 4]
            return RotationMatrix_[T](Quaternion_[T](q / scalar.sqrt(q @ q)))
        if self.pivot == "hinge":
            if T is float:
                if self._R_MB is None:
                    self._R_MB = RotationMatrix_[float](self.R_MB)
                return RotationMatrix_[float].MakeXRotation(s[self.pq]).multiply(self._R_MB)
            return RotationMatrix_[T].MakeXRotation(s[self.pq]).multiply(RotationMatrix_[T](self.R_MB))
        return RollPitchYaw_[T](s[self.pq:self.pq + 3]).ToRotationMatrix()

    def output(self, x, u, t):
        s = u["plant_state"]
        R = self.rotation(s)
        ad = scalar.is_autodiff(s)
        if self.pivot == "hinge" and not ad:
            # R^T [w, 0, 0] as Drake computes it (each entry r_0i w + r_1i 0 + r_2i 0, which
            # rounds like Drake's fused product), without building R^T.
            M, w = R.matrix().tolist(), float(s[self.pv])
            w_B = np.array([M[0][i] * w + M[1][i] * 0.0 + M[2][i] * 0.0 for i in range(3)])
        else:
            w_W = np.array([s[self.pv], 0.0, 0.0]) if self.pivot == "hinge" else s[self.pv:self.pv + 3]
            w_B = R.inverse().multiply(scalar.to_autodiff(w_W) if ad else w_W)
        return R.ToQuaternion().wxyz(), w_B, s[self.wq], s[self.wv]
