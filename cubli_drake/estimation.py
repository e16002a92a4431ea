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

Gyro bias: averaged over a start-up window (default 1 s; the cube at rest or balancing),
then tracked by the integral term.  The estimate is in ``gyro_bias`` (body frame).
The attitude starts from the first "up" sample and is filtered throughout.

Bad input: a measurement with a NaN or infinity (or a zero "up") is not used: the
estimate is held, ``valid`` is 0 for that sample, and ``invalid_count`` counts them.

Frames: quaternions are [w, x, y, z] of R_WB (body to world, Drake's convention); paper
000's eq. (8) angles are about body x, y, z.  Accelerometers read specific force, +g up.
"""

import math
from typing import Sequence

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

E_Z = np.array([0.0, 0.0, 1.0])


# ----------------------------------------------------------------- quaternion helpers


def cross3(a, b) -> np.ndarray:
    """a x b of 3-vectors; 10x cheaper than np.cross on 3-vectors (benchmarks/README.md),
    which matters in code that runs at every controller tick."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def quat_multiply(p, q) -> np.ndarray:
    """Hamilton product p (x) q of [w, x, y, z] quaternions (paper 003 eq. 13)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ])


def quat_to_rotation(q: np.ndarray) -> np.ndarray:
    """R_WB of a unit quaternion [w, x, y, z] (paper 000 eq. 7)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (w * y + x * z)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_from_up(up_B: np.ndarray) -> np.ndarray:
    """The zero-yaw-ish quaternion whose R_WB maps the body vector ``up_B`` to +z."""
    u = up_B / np.linalg.norm(up_B)
    axis = np.cross(u, E_Z)
    s, c = np.linalg.norm(axis), float(u @ E_Z)
    if s < 1e-12:
        return np.array([1.0, 0, 0, 0]) if c > 0 else np.array([0.0, 1.0, 0, 0])
    angle = math.atan2(s, c)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis / s])


def euler_eq8(q: np.ndarray) -> np.ndarray:
    """Paper 000 eq. (8): the angles about body x (theta_P), y (theta_R), z (theta_Y)."""
    q0, q1, q2, q3 = q
    return np.array([
        math.atan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2)),
        math.asin(max(-1.0, min(1.0, 2 * (q0 * q2 - q1 * q3)))),
        math.atan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3)),
    ])


def tilt_error(q_est: np.ndarray, R_WB_true: np.ndarray) -> float:
    """Angle [rad] between the estimated and the true "up" in the body (yaw ignored)."""
    up_est = quat_to_rotation(q_est).T @ E_Z
    up_true = R_WB_true.T @ E_Z
    return float(math.acos(max(-1.0, min(1.0, up_est @ up_true))))


# --------------------------------------------------------------------- fusion core


def _fusion_step(q, integral, bias, up, omega, kp, ki, T):
    """One Mahony step in plain float arithmetic (it runs at 200 Hz per estimator; numpy's
    per-call overhead on 3-vectors was most of its cost).  Returns (q, integral)."""
    w0, x0, y0, z0 = q
    # estimated up in the body frame: the third row of R_WB
    vx, vy, vz = 2 * (x0 * z0 - w0 * y0), 2 * (y0 * z0 + w0 * x0), 1 - 2 * (x0 * x0 + y0 * y0)
    n = math.sqrt(up[0] * up[0] + up[1] * up[1] + up[2] * up[2])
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
    m = math.sqrt(w1 * w1 + x1 * x1 + y1 * y1 + z1 * z1)
    return (w1 / m, x1 / m, y1 / m, z1 / m), (ix, iy, iz)


class TiltFusion(LeafSystem):
    """Gyro integration with a PI pull toward a measured "up"; subclasses measure "up".

    Discrete state: quaternion (4), integral of the error (3), start-up bias (3),
    start-up gyro sum (3), spare (3), sample count (1), invalid count (1), last sample
    valid (1).
    Output ports: ``quaternion``, ``angular_velocity`` (body, bias removed),
    ``gyro_bias`` (body), ``euler`` (paper 000 eq. 8), ``valid``, ``invalid_count``.
    """

    _Q, _I, _B, _SG, _SU, _N, _BAD, _OK = (slice(0, 4), slice(4, 7), slice(7, 10),
                                            slice(10, 13), slice(13, 16), 16, 17, 18)
    _SIZE = 19

    def __init__(self, period: float, kp: float, ki: float, bias_window: float = 1.0):
        super().__init__()
        for name, value in (("period", period), ("kp", kp), ("ki", ki), ("bias_window", bias_window)):
            if not (math.isfinite(value) and (value > 0 if name == "period" else value >= 0)):
                raise ValueError(f"{name}: {value!r} must be {'positive' if name == 'period' else '>= 0'}")
        self._T = period
        self._kp = kp
        self._ki = ki
        self._window = int(round(bias_window / period))
        x0 = np.zeros(self._SIZE)
        x0[0] = 1.0
        self._x = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("quaternion", 4, self._out_q, prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("angular_velocity", 3, self._out_w, prerequisites_of_calc=xd | {self.all_input_ports_ticket()})
        self.DeclareVectorOutputPort("gyro_bias", 3, self._out_bias, prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("euler", 3, lambda c, o: o.SetFromVector(euler_eq8(self._q(c))), prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("valid", 1, lambda c, o: o.SetFromVector([self._state(c)[self._OK]]), prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("invalid_count", 1, lambda c, o: o.SetFromVector([self._state(c)[self._BAD]]), prerequisites_of_calc=xd)

    def _startup(self, x: np.ndarray, n: int, omega: np.ndarray) -> None:
        """Start-up bias estimate: the mean gyro over the window, applied at its end.

        It assumes the robot still (held, or lying) or balancing with little net motion;
        a scenario that releases a tilted robot holds it first (``initial.hold_until``),
        as paper 001's Cubli "must be started while holding the Cubli near the
        equilibrium position" (Fig. 1 caption).
        """
        x[self._SG] += omega
        if n + 1 == self._window:
            x[self._B] = x[self._SG] / self._window

    # Subclasses: return (up_B, omega_B), both raw (omega still carries the bias).
    def measure(self, context):
        raise NotImplementedError

    def rate(self, context) -> np.ndarray:
        """The raw body rate alone (for the ``angular_velocity`` output); subclasses
        override it where "up" costs more than the rate."""
        return self.measure(context)[1]

    @property
    def period(self) -> float:
        return self._T

    def _state(self, context) -> np.ndarray:
        return context.get_discrete_state(self._x).value()

    def _q(self, context) -> np.ndarray:
        return self._state(context)[self._Q]

    def _bias(self, x: np.ndarray) -> np.ndarray:
        return x[self._B] - self._ki * x[self._I]

    def _out_q(self, context, out):
        out.SetFromVector(self._q(context))

    def _out_bias(self, context, out):
        out.SetFromVector(self._bias(self._state(context)))

    def _out_w(self, context, out):
        omega = self.rate(context)
        if not math.isfinite(float(omega.sum())):
            omega = np.zeros(3)
        out.SetFromVector(omega - self._bias(self._state(context)))

    def _update(self, context, discrete_state):
        x = self._state(context).copy()
        with np.errstate(invalid="ignore", over="ignore"):  # NaN/inf input: handled below
            up, omega = self.measure(context)
        uu = float(up @ up)
        if not (math.isfinite(uu + float(omega.sum())) and uu > 1e-12):
            x[self._BAD] += 1
            x[self._OK] = 0.0
            discrete_state.set_value(self._x, x)
            return
        x[self._OK] = 1.0
        n = int(x[self._N])
        if n < self._window:
            self._startup(x, n, omega)
            x[self._N] = n + 1
            if n == 0:
                x[self._Q] = quat_from_up(up)
                discrete_state.set_value(self._x, x)
                return
        x[self._Q], x[self._I] = _fusion_step(
            x[self._Q], x[self._I], x[self._B], up, omega, self._kp, self._ki, self._T)
        discrete_state.set_value(self._x, x)


# ---------------------------------------------------------------------- estimators


class Ahrs(TiltFusion):
    """Paper 000's AHRS (section 3.1, Fig. 10) on one IMU.

    Input ports ``accel`` and ``gyro`` in the sensor frame S, already filtered as the
    paper does (25 Hz low-pass on the accelerometer, 40 Hz Butterworth on the gyro; see
    cubli_drake.filters).  ``X_BS`` is the IMU's pose on the body.
    """

    KP = 2.0  # paper 000 eq. (21), AHRS PI
    KI = 0.001

    def __init__(self, X_BS: RigidTransform, period: float = 0.005, kp: float = KP,
                 ki: float = KI, bias_window: float = 1.0):
        super().__init__(period, kp, ki, bias_window)
        self._R_BS = X_BS.rotation().matrix()
        self._accel = self.DeclareVectorInputPort("accel", 3)
        self._gyro = self.DeclareVectorInputPort("gyro", 3)

    def measure(self, context):
        return self._R_BS @ self._accel.Eval(context), self._R_BS @ self._gyro.Eval(context)

    def rate(self, context) -> np.ndarray:
        return self._R_BS @ self._gyro.Eval(context)


class ComplementaryFilter(TiltFusion):
    """Paper 003's quaternion complementary filter: one IMU anywhere on the body.

    The accelerometer at p (from the pivot O) reads a_p - g with
    a_p = alpha x p + omega x (omega x p) for a body turning about the fixed pivot;
    that term, from the gyro and its finite difference, is removed before the reading
    is taken as "up".  Crossover: ``kp`` [rad/s] (paper 003 gives no value; 1 rad/s).
    """

    def __init__(self, X_BS: RigidTransform, period: float = 0.005, kp: float = 1.0,
                 ki: float = 0.02, bias_window: float = 1.0):
        super().__init__(period, kp, ki, bias_window)
        self._R_BS = X_BS.rotation().matrix()
        self._p = X_BS.translation().copy()
        self._accel = self.DeclareVectorInputPort("accel", 3)
        self._gyro = self.DeclareVectorInputPort("gyro", 3)
        self._prev = self.DeclareDiscreteState(3)  # last bias-corrected rate

    def _rate(self, context):
        return self._R_BS @ self._gyro.Eval(context)

    def rate(self, context) -> np.ndarray:
        return self._rate(context)

    def _update(self, context, discrete_state):
        # One callback per tick: the fusion step, then the rate for the next alpha (both
        # from this tick's inputs and the state before the update).
        super()._update(context, discrete_state)
        w = self._rate(context) - self._bias(self._state(context))
        if math.isfinite(float(w.sum())):
            discrete_state.set_value(self._prev, w)

    def measure(self, context):
        f = self._R_BS @ self._accel.Eval(context)
        omega = self._rate(context)
        w = omega - self._bias(self._state(context))
        alpha = (w - context.get_discrete_state(self._prev).value()) / self.period
        lever = cross3(alpha, self._p) + cross3(w, cross3(w, self._p))
        return f - lever, omega


class MultiAccelerometerTilt(TiltFusion):
    """Paper 001 section V: "up" from N >= 4 non-coplanar accelerometers (eqs. 34-36).

    Input ports ``accels`` and ``gyros`` (3 N each): the N sensors' readings stacked,
    each in its own sensor frame; ``X_BS`` lists the poses (positions from the pivot O,
    in the body).  Eq. (36) and the mean rate are each one product with a 3 x 3N matrix
    built offline.
    """

    def __init__(self, X_BS: Sequence[RigidTransform], period: float = 0.005,
                 kp: float = Ahrs.KP, ki: float = Ahrs.KI, bias_window: float = 1.0):
        super().__init__(period, kp, ki, bias_window)
        if len(X_BS) < 4:
            raise ValueError(f"X_BS: {len(X_BS)} accelerometers; eq. (35) needs at least 4")
        self._R = [X.rotation().matrix() for X in X_BS]
        P = np.vstack([np.ones(len(X_BS)), np.column_stack([X.translation() for X in X_BS])])
        if np.linalg.matrix_rank(P) < 4:
            raise ValueError("X_BS: the accelerometer positions are coplanar; P P^T is singular")
        self._x_hat = P.T @ np.linalg.inv(P @ P.T)  # eq. (35), offline
        n = len(X_BS)
        # up_B = sum_i x_hat[i, 0] R_BS_i a_i (eq. 36); omega_B = mean_i R_BS_i g_i.
        self._W_up = np.hstack([self._x_hat[i, 0] * self._R[i] for i in range(n)])
        self._W_rate = np.hstack(self._R) / n
        self._accels = self.DeclareVectorInputPort("accels", 3 * n)
        self._gyros = self.DeclareVectorInputPort("gyros", 3 * n)

    @property
    def num_sensors(self) -> int:
        return len(self._R)

    def measure(self, context):
        return self._W_up @ self._accels.Eval(context), self.rate(context)  # eq. (36)

    def rate(self, context) -> np.ndarray:
        return self._W_rate @ self._gyros.Eval(context)


# ---------------------------------------------------------------- wheel observer


class WheelSpeedObserver(LeafSystem):
    """Paper 003 section V: a second-order observer per wheel from the applied torque.

    Predict with I_w w' = tau - tau_f(w) (friction of eq. 76, Table 2), correct with the
    measured angle.  Gains place both error poles at exp(-bandwidth T):
    l1 = 1 - z0^2, l2 = (1 - z0)^2 / T.  Inputs ``angle`` (measured, n) and ``torque``
    (applied, n); outputs ``angle`` and ``speed`` (estimated).
    """

    def __init__(self, num_wheels: int, inertia: float, period: float, bandwidth: float = 60.0,
                 coulomb: float = 0.0, viscous: float = 0.0, drag: float = 0.0):
        super().__init__()
        for name, value in (("inertia", inertia), ("period", period), ("bandwidth", bandwidth)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: {value!r} must be positive")
        self._n, self._I, self._T = num_wheels, inertia, period
        self._friction = (coulomb, viscous, drag)
        z0 = math.exp(-bandwidth * period)
        self._l1, self._l2 = 1 - z0 * z0, (1 - z0) ** 2 / period
        self._angle_in = self.DeclareVectorInputPort("angle", num_wheels)
        self._torque_in = self.DeclareVectorInputPort("torque", num_wheels)
        self._x = self.DeclareDiscreteState(2 * num_wheels)
        self._primed = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        n = num_wheels
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("angle", n, lambda c, o: o.SetFromVector(c.get_discrete_state(self._x).value()[:n]), prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("speed", n, lambda c, o: o.SetFromVector(c.get_discrete_state(self._x).value()[n:]), prerequisites_of_calc=xd)

    def friction(self, w: np.ndarray) -> np.ndarray:
        """Paper 003 eq. (76)."""
        tau_c, b_w, c_d = self._friction
        return np.sign(w) * (tau_c + b_w * np.abs(w) + c_d * w * w)

    def _update(self, context, discrete_state):
        if context.get_discrete_state(self._primed).value()[0] < 0.5:
            # The first sample starts the estimate at the measured angle, at rest.  (At
            # initialization the encoder's own first sample may not be there yet: Drake
            # runs all initialization events on the state before any of them.)
            discrete_state.set_value(self._x, np.concatenate([self._angle_in.Eval(context), np.zeros(self._n)]))
            discrete_state.set_value(self._primed, [1.0])
            return
        x = context.get_discrete_state(self._x).value()
        n, T = self._n, self._T
        theta, w = x[:n], x[n:]
        tau = self._torque_in.Eval(context)
        theta_p = theta + T * w
        w_p = w + T * (tau - self.friction(w)) / self._I
        e = self._angle_in.Eval(context) - theta_p
        if not np.all(np.isfinite(e)):
            discrete_state.set_value(self._x, np.concatenate([theta_p, w_p]))
            return
        discrete_state.set_value(self._x, np.concatenate([theta_p + self._l1 * e, w_p + self._l2 * e]))


ESTIMATORS = ("ahrs", "complementary", "multi_accelerometer")

