"""The linear Euler-angle PD baseline of paper 003 Exp. 3 (Fig. 27).

Paper 003 eqs. (118)-(120): for small errors the feedback-linearizing law is a linear
roll/pitch/yaw PD "dynamically linearized at the reference".  This controller is that
linearization, with the same gains (``FeedbackLinearization``'s eq. (134) gains, which
reduce to eq. (125) at alpha = 0):

    e      = roll, pitch, yaw of R_RB = R_WR^T R_WB      (the body relative to the reference)
    e_dot  = their rates, from w_RB = R_RB w - w_r
    u      = -k_p e - k_d e_dot + w_r_dot - k_pw theta_w - k_dw w_w        (eq. 120)
    tau    = tau_g0 + K_g e - Ibar_c u  [+ tau_f(w_w) if friction_compensation]

where tau_g0 + K_g e is the gravity torque linearized at the reference
(K_g = m [r_c]x [g_R]x, from the plant's mass properties) and the gyroscopic terms,
second order at rest, are dropped.  At the reference its Jacobian equals the feedback
linearization's, so the two have the same linearized closed loop
(``tests/test_feedback_linearization.py``); they differ only for large errors.

Friction compensation is off by default: sign(w) is not linear.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from .feedback_linearization import (
    CornerAttitudeController,
    Reference,
    _normalized,
    quat_to_rotation,
    skew,
)


class EulerPd(CornerAttitudeController):
    """Linear Euler-angle PD plus wheel feedback, gains equal to the FL's linear equivalent.

    Same constructor and ports as ``FeedbackLinearization``, except that
    ``friction_compensation`` defaults to False.
    """

    def __init__(self, robot="cubli_usp", *, friction_compensation: bool = False, **kwargs):
        super().__init__(robot, friction_compensation=friction_compensation, **kwargs)
        m = self.model
        g_W = np.array([0.0, 0.0, -m.gravity])
        # Gravity in the reference frame: the same for every yaw of the reference.
        g_R = quat_to_rotation(self.q_ref).T @ g_W
        self.tau_g0 = m.mass * np.cross(m.r_c, g_R)
        self.K_g = m.mass * skew(m.r_c) @ skew(g_R)

    def euler_error(self, q, w, ref: Reference):
        """(roll, pitch, yaw) of R_RB and their time derivatives."""
        R_WB = quat_to_rotation(_normalized(q))
        R_RB = quat_to_rotation(ref.q).T @ R_WB
        rpy = RollPitchYaw(RotationMatrix(R_RB))
        w_RB_R = R_RB @ np.asarray(w, float) - ref.w
        return rpy.vector(), np.asarray(rpy.CalcRpyDtFromAngularVelocityInParent(w_RB_R))

    def commanded_acceleration(self, q, w, th_w, w_w, ref: Reference) -> np.ndarray:
        g = self.gains
        e, e_dot = self.euler_error(q, w, ref)
        return (-g.kp * e - g.kd * e_dot + ref.w_dot
                - g.kpw * np.asarray(th_w, float) - g.kdw * np.asarray(w_w, float))

    def torque_law(self, q, w, th_w, w_w, ref: Reference) -> np.ndarray:
        e, _ = self.euler_error(q, w, ref)
        u = self.commanded_acceleration(q, w, th_w, w_w, ref)
        return self.tau_g0 + self.K_g @ e - self.model.Ibar_c @ u + self.friction_feedforward(w_w)
