"""Paper 000's printed linear-analysis numbers (Liao et al. 2020), recomputed from the plant.

Section 3.3 prints a controllability Gramian W_c (eq. 13), its eigenvalues (eq. 14) and
eigenvectors (eq. 15); section 3.4 a zero-order-hold discretization (A_d, B_d) (eq. 18).
Neither says its horizon or its period (the text says it "normalizes T_d = 1" but uses
T_d = 5 ms in section 5).  This module builds the paper's three-state model from Drake's
linearization of cube1d upright on its hinge, and compares; ``python -m
cubli_drake.analysis.paper_checks`` prints the table that docs/paper-notes.md quotes.

Paper 000's model (eqs. 11-12): x = [theta_P, theta_P_dot, theta_W_dot] (the wheel speed
relative to the body) and u the motor current, the wheel torque being K_t u (its B has
-K_t / I in the body row).  The plant's state also holds the wheel angle, on which nothing
depends, so dropping it is exact.
"""

import json
from dataclasses import dataclass
from typing import List, Optional

import numpy as np
import scipy.linalg

from ..model.linear import linearize, zoh  # zoh: (A_d, B_d) by expm([[A, B], [0, 0]] h)
from ..model.plant import GRAVITY
from ..model.robot import load_robot
from .linear import controllability_gramian

# Paper 000 eq. (13), (14), (15), (18), as printed.
W_C_PRINTED = np.array([[0.001, 0.0, -0.003], [0.0, 0.2367, -3.8605], [-0.003, -3.8605, 65.3239]])
W_C_EIG_PRINTED = np.array([0.0001, 0.0085, 65.5521])
W_C_VEC_PRINTED = np.array([[-0.9997, -0.0245, 0.0], [0.0245, 0.998, -0.0591], [0.0015, 0.0591, 0.9983]])
A_D_PRINTED = np.array([[1.0321, 0.0202, 0.0], [3.23, 1.0283, 0.0002], [-3.2249, -0.0282, 0.9967]])
B_D_PRINTED = np.array([-0.0015, -0.1467, 2.5552])
CONTROLLER_PERIOD = 0.005  # s; T_d, paper 000 section 5 (200 Hz)
PAPER_STATES = ["theta_P", "theta_P_dot", "theta_W_dot"]


@dataclass
class PaperModel:
    """Paper 000's three-state model, from the plant: x_dot = A x + B u, u in amperes."""

    A: np.ndarray
    B: np.ndarray  # (3, 1)
    torque_constant: float


def paper000_model(joint_damping: bool = True) -> PaperModel:
    """cube1d upright on the hinge, reduced to [theta_P, theta_P_dot, theta_W_dot], u = current."""
    spec = load_robot("cube1d")
    lin = linearize(spec, "hinge", "upright", time_step=0.0, joint_damping=joint_damping)
    names = lin.state_names
    keep = [names.index("pivot_hinge_q"), names.index("pivot_hinge_w"), names.index("wheel_joint_w")]
    dropped = names.index("wheel_joint_q")
    if np.any(lin.A[:, dropped] != 0.0):  # the reduction is exact only if nothing uses it
        raise AssertionError(f"the plant's dynamics depend on the wheel angle: {lin.A[:, dropped]}")
    kt = spec.motor.torque_constant  # N m / A; paper 000 Table 1
    return PaperModel(A=lin.A[np.ix_(keep, keep)], B=lin.B[keep, :] * kt, torque_constant=kt)


def implied_period(entry_of_period, printed: float, lo: float = 1e-4, hi: float = 0.2) -> Optional[float]:
    """The smallest h in [lo, hi] s at which ``entry_of_period(h)`` equals the printed
    value exactly (bisection); None if no h does.  (At its printed precision an entry
    allows a range of h: A_d(2,3) = 0.0002 holds from 3.9 to 6.6 ms.)"""
    grid = np.geomspace(lo, hi, 400)
    vals = np.array([entry_of_period(h) for h in grid]) - printed
    for k in range(len(grid) - 1):
        if vals[k] == 0.0:
            return float(grid[k])
        if vals[k] * vals[k + 1] < 0:
            a, b = grid[k], grid[k + 1]
            for _ in range(60):
                mid = 0.5 * (a + b)
                if (entry_of_period(mid) - printed) * vals[k] > 0:
                    a = mid
                else:
                    b = mid
            return float(0.5 * (a + b))
    return None


def _align(V: np.ndarray, ref: np.ndarray) -> List[float]:
    """Angle (deg) between each column of V and the same column of ref, sign-free."""
    out = []
    for k in range(V.shape[1]):
        c = abs(V[:, k] @ ref[:, k]) / (np.linalg.norm(V[:, k]) * np.linalg.norm(ref[:, k]))
        out.append(float(np.degrees(np.arccos(min(1.0, c)))))
    return out


def compare_gramian(model: PaperModel, horizon: Optional[float] = None) -> dict:
    """The plant's finite-horizon Gramian against eqs. (13)-(15).

    ``horizon`` None picks the T at which the largest eigenvalue equals the printed
    65.5521 (the paper's horizon is not stated); the comparison is then of shape: how
    the controllable directions and the small eigenvalues compare.
    """
    def largest(T):
        return float(np.linalg.eigvalsh(controllability_gramian(model.A, model.B, T))[-1])

    if horizon is None:
        horizon = implied_period(largest, W_C_EIG_PRINTED[-1], lo=1e-4, hi=1.0)
    W = controllability_gramian(model.A, model.B, horizon)
    ev, V = np.linalg.eigh(W)
    return {
        "horizon": horizon,
        "W": W.tolist(),
        "W_printed": W_C_PRINTED.tolist(),
        "eigenvalues": ev.tolist(),
        "eigenvalues_printed": W_C_EIG_PRINTED.tolist(),
        "eigenvector_angle_deg": _align(V, W_C_VEC_PRINTED),
        "most_controllable": PAPER_STATES[int(np.argmax(np.abs(V[:, -1])))],
        "least_controllable": PAPER_STATES[int(np.argmax(np.abs(V[:, 0])))],
    }


def compare_discretization(model: PaperModel, period: float = CONTROLLER_PERIOD) -> dict:
    """The ZOH model at ``period`` against eq. (18), and the period each printed entry implies."""
    Ad, Bd = zoh(model.A, model.B, period)
    implied_A = [[implied_period(lambda h, i=i, j=j: zoh(model.A, model.B, h)[0][i, j], A_D_PRINTED[i, j])
                  if A_D_PRINTED[i, j] not in (0.0, 1.0) else None for j in range(3)] for i in range(3)]
    implied_B = [implied_period(lambda h, i=i: zoh(model.A, model.B, h)[1][i, 0], B_D_PRINTED[i])
                 for i in range(3)]
    return {
        "period": period,
        "A_d": Ad.tolist(),
        "B_d": Bd[:, 0].tolist(),
        "A_d_printed": A_D_PRINTED.tolist(),
        "B_d_printed": B_D_PRINTED.tolist(),
        "implied_period_A_d": implied_A,
        "implied_period_B_d": implied_B,
    }


def model_behind_eq18(period: float = 0.02) -> dict:
    """The continuous model whose ZOH at ``period`` is eq. (18): A = logm(A_d) / h and
    B from B_d = int_0^h e^{A r} dr B.  With eq. (12)'s structure (row 1 = [0, 1, 0]),
    three entries each give the body's inertia about the axle:
    I = m g l / A(2,1) = C_P / -A(2,2) = K_t / -B(2), with Table 1's m g l, C_P, K_t.
    A_d(1,2) = 0.0202 ~ h points to h ~ 20 ms.
    """
    A = scipy.linalg.logm(A_D_PRINTED).real / period
    n = 3
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:] = A, np.eye(n)
    integral = scipy.linalg.expm(M * period)[:n, n:]
    B = np.linalg.solve(integral, B_D_PRINTED)
    structured = A.copy()
    structured[0] = [0.0, 1.0, 0.0]
    Ad, Bd = zoh(structured, B.reshape(3, 1), period)
    spec = load_robot("cube1d")
    mgl = (0.723 * 0.095 + 0.162 * 0.11) * GRAVITY  # paper 000 Table 1: m_P l_P + m_w l_w
    inertia = {"from A(2,1)": mgl / A[1, 0],
               "from A(2,2)": spec.pivot_damping / -A[1, 1],
               "from B(2)": spec.motor.torque_constant / -B[1]}
    return {"period": period, "A": A.tolist(), "B": B.tolist(), "inertia": inertia,
            "zoh_error_A_d": float(np.max(np.abs(Ad - A_D_PRINTED))),
            "zoh_error_B_d": float(np.max(np.abs(Bd[:, 0] - B_D_PRINTED)))}


def main() -> None:
    model = paper000_model()
    out = {
        "A": model.A.tolist(),
        "B": model.B[:, 0].tolist(),
        "gramian": compare_gramian(model),
        "gramian_at_controller_period": compare_gramian(model, CONTROLLER_PERIOD),
        "discretization": compare_discretization(model),
        "model_behind_eq18": model_behind_eq18(),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
