"""Linear analysis of the plant at an equilibrium: controllability (Kalman and PBH),
observability with a chosen sensor set, the finite-horizon controllability Gramian and the
zero-order-hold model, and the JSON summary of ``cubli-drake analyze``.

The linear model itself is Drake's ``Linearize`` of the MultibodyPlant
(``cubli_drake.model.linear.linearize``); the measurements for observability go through
the station's own ideal sensors (``cubli_drake.station.sensors``: Drake's Accelerometer
and Gyroscope at the spec's IMU mounts, the encoders' joint readings).
"""

import math
from typing import List, Optional, Sequence

import numpy as np
import scipy.linalg
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer

from ..model.linear import (
    KRYLOV_RTOL,
    Linearization,
    LinearizationError,
    controllable_basis,
    controllable_subspace_dim,
    sorted_eigenvalues,
)
from ..model.linear import linearize as linearize_plant
from ..model.plant import CubePlant
from ..model.robot import RobotSpec
from ..station.sensors import add_ideal_imu, wheel_rows

NOTES = {
    "free": ("free pivot: compliant point contact whose regularized friction has zero "
             "force and zero gradient at zero slip, so this linear model is a cube on "
             "ice (its tilt poles are those of a frictionless sliding base); use the "
             "ball or hinge pivot for a sticking contact"),
}


AnalysisError = LinearizationError  # the requested analysis is not defined; the message says why


def uncontrollable_modes(lin: Linearization) -> List[dict]:
    """PBH: eigenvalues s with rank [sI - A, B] < n, with their left eigenvectors."""
    return pbh_uncontrollable(lin.A, lin.B, lin.time_step, lin.state_names)


def _require_outputs(lin: Linearization) -> None:
    if lin.C is None:
        raise AnalysisError(
            "observability needs a sensor set: linearize(..., sensors=[...]) with "
            f"names from {sorted(SENSOR_SETS)}")


def observability_rank(lin: Linearization) -> int:
    """Dimension of the observable subspace from the chosen sensors (Krylov, dual)."""
    _require_outputs(lin)
    return controllable_subspace_dim(lin.A.T, lin.C.T)


def unobservable_modes(lin: Linearization) -> List[dict]:
    """Eigenvalues the sensors cannot see, each with its state direction v (A v = s v,
    C v = 0): the dual of ``uncontrollable_modes``."""
    _require_outputs(lin)
    modes = pbh_uncontrollable(lin.A.T, lin.C.T, lin.time_step, lin.state_names)
    for m in modes:
        m["state_vector"] = m.pop("left_vector")
    return modes


def summary(lin: Linearization) -> dict:
    """The JSON object of ``cubli-drake analyze`` (its documented keys)."""
    out = {
        "robot": lin.robot,
        "pivot": lin.pivot,
        "equilibrium": lin.equilibrium,
        "time_step": lin.time_step,
        "state_dim": lin.state_dim,
        "state_names": lin.state_names,
        "open_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in lin.eigenvalues()],
        "controllability_rank": int(lin.controllability_rank()),
        "uncontrollable_modes": uncontrollable_modes(lin),
        "pbh": pbh_table(lin.A, lin.B, lin.time_step),
        "equilibrium_residual": float(lin.equilibrium_residual),
        "note": NOTES.get(lin.pivot, ""),
    }
    if lin.C is not None:
        out.update({
            "sensors": list(lin.sensors),
            "output_names": list(lin.output_names),
            "observability_rank": int(observability_rank(lin)),
            "unobservable_modes": unobservable_modes(lin),
        })
    return out


def _matrix(M: np.ndarray) -> List[List[float]]:
    return [[float(v) for v in row] for row in np.atleast_2d(M)]


def controllability_gramian(
    A: np.ndarray, B: np.ndarray, horizon: float, time_step: float = 0.0
) -> np.ndarray:
    """Finite-horizon controllability Gramian.

    Continuous: W(T) = int_0^T e^{A t} B B^T e^{A^T t} dt, by Van Loan's block
    exponential and doubling (no quadrature).  It is defined for the unstable A of a
    balancing cube, where the infinite-horizon Gramian does not exist.  Discrete
    (``time_step`` h > 0): W_N = sum_{k<N} A^k B B^T (A^T)^k with N = round(T / h).
    """
    if not np.isfinite(horizon) or horizon <= 0:
        raise AnalysisError(f"gramian horizon must be a positive time in s, got {horizon!r}")
    n = A.shape[0]
    if time_step > 0:
        steps = int(round(horizon / time_step))
        if steps < 1:
            raise AnalysisError(
                f"gramian horizon {horizon} s is shorter than the time step {time_step} s"
            )
        W = np.zeros((n, n))
        M = B.copy()
        for _ in range(steps):
            W += M @ M.T
            M = A @ M
        return 0.5 * (W + W.T)
    # Van Loan (1978) on a short piece T0 = T / 2^k with |A| T0 <= 1, where the block
    # exponential is well conditioned: expm([[-A, B B^T], [0, A^T]] T0) = [[., F12],
    # [0, F22]], F22 = e^{A^T T0}, W(T0) = F22^T F12.  Then double: W(2t) = W(t) +
    # e^{A t} W(t) e^{A^T t}.  (One exponential over the whole T overflows e^{-A T}
    # for a stable A.)
    k = max(0, int(np.ceil(np.log2(max(np.linalg.norm(A, 1) * horizon, 1e-300)))))
    t0 = horizon / 2.0**k
    # B scaled to unit norm (W is quadratic in B): the exponential's accuracy is relative
    # to the whole block, and a large B B^T would swamp e^{A t0} in it.
    scale = max(np.linalg.norm(B, 2), 1e-300)
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = (B / scale) @ (B / scale).T
    M[n:, n:] = A.T
    E = scipy.linalg.expm(M * t0)
    W = E[n:, n:].T @ E[:n, n:]
    Phi = E[n:, n:].T  # e^{A t0}
    for _ in range(k):
        W = W + Phi @ W @ Phi.T
        Phi = Phi @ Phi
    return 0.5 * (W + W.T) * scale**2


def gramian_summary(W: np.ndarray, horizon: float, state_names: Sequence[str]) -> dict:
    """Eigen-decomposition of a Gramian: the directions easiest and hardest to reach.

    An eigenvalue is the squared state distance per unit input energy along its
    eigenvector (paper 000 section 3.3); the eigenvectors are sign-fixed so that the
    largest entry is positive.
    """
    ev, V = np.linalg.eigh(W)
    V = V * np.sign(V[np.argmax(np.abs(V), axis=0), range(V.shape[1])])
    return {
        "horizon": float(horizon),
        "matrix": _matrix(W),
        "eigenvalues": [float(e) for e in ev],
        "eigenvectors": _matrix(V),  # columns, in the order of the eigenvalues
        "most_controllable": [state_names[i] for i in np.argsort(-np.abs(V[:, -1]))[:2]]
        if state_names else [],
        "condition_number": float(ev[-1] / ev[0]) if ev[0] > 0 else float("inf"),
    }


def discretization_summary(disc: "Linearization") -> dict:
    return {
        "period": disc.time_step,
        "method": "zero-order hold (Drake DiscreteTimeApproximation)",
        "A_d": _matrix(disc.A),
        "B_d": _matrix(disc.B),
        "eigenvalues_z": [[float(z.real), float(z.imag)] for z in sorted_eigenvalues(np.linalg.eigvals(disc.A))],
        "controllability_rank": int(disc.controllability_rank()),
    }


def pbh_uncontrollable(
    A: np.ndarray,
    B: np.ndarray,
    time_step: float = 0.0,
    state_names: Optional[List[str]] = None,
) -> List[dict]:
    """The uncontrollable modes: eigenvalues of A on the complement of the controllable
    subspace, each with a left eigenvector w (w^T A = s w^T, w^T B = 0).

    In the orthonormal Kalman coordinates [V, V_perp] A is block upper triangular, so
    the eigenvalues of V_perp^T A V_perp are exactly the modes the input cannot move
    (the PBH test fails for each), with their algebraic multiplicity, and
    w = V_perp w_u for a left eigenvector w_u of that block.  On a corner: the angular
    momentum about the vertical (paper 001 section VI, paper 003 section III).
    """
    n = A.shape[0]
    V = controllable_basis(A, B)
    if V.shape[1] >= n:
        return []
    # The complement: the null space of V^T (orthonormal, n - r columns).
    perp = scipy.linalg.null_space(V.T)
    Au = perp.T @ A @ perp
    ev, W = np.linalg.eig(Au.T)  # left eigenvectors of Au
    out = []
    for k in np.argsort(ev.real):
        s = complex(ev[k])
        w = perp @ W[:, k]
        w = w / w[np.argmax(np.abs(w))]
        ct = np.log(s) / time_step if time_step > 0 else s
        mode = {
            "eigenvalue": [float(ct.real), float(ct.imag)],
            "left_vector": [[float(c.real), float(c.imag)] for c in w],
        }
        if state_names:
            big = np.argsort(-np.abs(w))[:4]
            mode["dominant_states"] = [state_names[i] for i in big if abs(w[i]) > 1e-3]
        out.append(mode)
    return out


def _cluster_eigenvalues(ev: np.ndarray, tol: float) -> List[List[complex]]:
    """Group numerically equal eigenvalues (lists of the raw roots), sorted by real part.

    A 2x2 Jordan block (an angle and its rate at a neutral equilibrium) splits into
    roots ~sqrt(eps |A|) apart; ``tol`` is a small multiple of that, far below the
    spacing of distinct poles (a stiff contact model has |A| ~ 1e6 and wheel-damping
    poles 0.085 from zero).
    """
    left = list(sorted_eigenvalues(ev))
    out = []
    while left:
        e = left.pop(0)
        group = [e] + [f for f in left if abs(f - e) <= tol]
        left = [f for f in left if abs(f - e) > tol]
        out.append([complex(g) for g in group])
    return out


# Relative tolerance of the PBH rank.  Exactly uncontrollable modes give sigma_min ~1e-16
# (1e-24 on stiff contact models); the weakest controllable ones (the cube pressed on the
# floor, discrete plant) ~1e-11.
PBH_RTOL = 1e-13


def pbh_table(
    A: np.ndarray, B: np.ndarray, time_step: float = 0.0, rtol: float = PBH_RTOL
) -> List[dict]:
    """The Popov-Belevitch-Hautus test at each distinct eigenvalue lambda of A.

    rank [lambda I - A, B] < n exactly when the mode at lambda is uncontrollable; the
    deficiency is the number of independent uncontrollable eigenvectors there.  Columns
    are scaled as in ``controllable_basis`` (A by |A|, each input on its own), and
    ``sigma_min`` is the smallest singular value of the scaled matrix, a measure of how
    weakly a mode is controllable.  Numerically equal roots (``_cluster_eigenvalues``)
    are listed once with their algebraic multiplicity; the test is made at each root and
    at their mean, and the worst result is reported.  Eigenvalues are given in
    continuous time (s = log z / h for a discrete model).
    """
    n = A.shape[0]
    norm_A = max(np.linalg.norm(A, 2), 1e-300)
    cols = np.linalg.norm(B, axis=0)
    Bs = B[:, cols > 0] / cols[cols > 0]
    ev = np.linalg.eigvals(A)
    tol = 100.0 * math.sqrt(np.finfo(float).eps * max(1.0, norm_A))
    out = []
    for group in _cluster_eigenvalues(ev, tol):
        lam = complex(np.mean(group))
        worst_rank, worst_sigma = n, math.inf
        for point in [lam] + (group if len(group) > 1 else []):
            M = np.hstack([(point * np.eye(n) - A) / norm_A, Bs])
            sv = np.linalg.svd(M, compute_uv=False)
            worst_rank = min(worst_rank, int(np.sum(sv > rtol * sv[0])))
            worst_sigma = min(worst_sigma, float(sv[n - 1] / sv[0]))
        ct = np.log(lam) / time_step if time_step > 0 else lam
        out.append({
            "eigenvalue": [float(ct.real), float(ct.imag)],
            "multiplicity": len(group),
            "pbh_rank": worst_rank,
            "deficiency": n - worst_rank,
            "sigma_min": worst_sigma,
            "controllable": worst_rank == n,
        })
    return out


# Sensor sets for observability, linearized through Drake's own sensor systems.  "imu"
# is every IMU of the robot spec; the encoder reads each wheel's angle and speed
# relative to the body (paper 000 section 2.3, paper 001 section V).
SENSOR_SETS = {
    "accelerometer": ("accelerometer",),
    "gyroscope": ("gyroscope",),
    "imu": ("accelerometer", "gyroscope"),
    "encoder_angle": ("encoder_angle",),
    "encoder_speed": ("encoder_speed",),
    "encoder": ("encoder_angle", "encoder_speed"),
}


def expand_sensors(sensors: Sequence[str]) -> List[str]:
    """The measurement parts of named sensor sets (``SENSOR_SETS``); an unknown name is
    an AnalysisError naming it and the choices."""
    parts: List[str] = []
    for name in sensors:
        if name not in SENSOR_SETS:
            raise AnalysisError(f"unknown sensor {name!r}; choose from {sorted(SENSOR_SETS)}")
        parts += [p for p in SENSOR_SETS[name] if p not in parts]
    return parts


def measurement_model(parts: Sequence[str]):
    """A ``model.linear.linearize`` measurement callback: the ideal measurements of
    ``parts`` (the station's ideal IMUs and the encoder's joint rows) as one exported
    vector; it returns their names."""

    def add(builder: DiagramBuilder, cube: CubePlant) -> List[str]:
        plant = cube.plant
        if ("accelerometer" in parts or "gyroscope" in parts) and not cube.robot.imus:
            raise AnalysisError(f"robot {cube.robot.name!r} has no IMU in its spec (imus: [])")
        ports, names = [], []
        for mount in cube.robot.imus:
            if "accelerometer" not in parts and "gyroscope" not in parts:
                break
            imu = add_ideal_imu(builder, cube, mount)
            if "accelerometer" in parts:
                ports.append(imu.accelerometer.get_measurement_output_port())
                names += [f"{mount.name}.accel_{a}" for a in "xyz"]
            if "gyroscope" in parts:
                ports.append(imu.gyroscope.get_measurement_output_port())
                names += [f"{mount.name}.gyro_{a}" for a in "xyz"]
        kinds = [k for k, part in (("angle", "encoder_angle"), ("speed", "encoder_speed")) if part in parts]
        rows = wheel_rows(cube, kinds) if kinds else []
        for kind in kinds:
            names += [f"{j.name()}.{kind}" for j in cube.wheel_joints]
        if rows:
            select = np.zeros((len(rows), plant.num_multibody_states()))
            select[range(len(rows)), rows] = 1.0
            enc = builder.AddSystem(MatrixGain(select))
            builder.Connect(plant.get_state_output_port(), enc.get_input_port())
            ports.append(enc.get_output_port())
        mux = builder.AddSystem(Multiplexer([p.size() for p in ports]))
        for i, p in enumerate(ports):
            builder.Connect(p, mux.get_input_port(i))
        builder.ExportOutput(mux.get_output_port(), "measurements")
        return names

    return add


def linearize(spec: RobotSpec, pivot: str, equilibrium: str, time_step: Optional[float] = None,
              joint_damping: bool = True, sensors: Sequence[str] = ()) -> Linearization:
    """``model.linear.linearize`` with y = C x + D u for the named sensor sets (``SENSOR_SETS``):
    the ideal measurements through Drake's Accelerometer, Gyroscope and the encoder's
    joint readings."""
    parts = expand_sensors(sensors)
    return linearize_plant(spec, pivot, equilibrium, time_step=time_step, joint_damping=joint_damping,
                           measurements=measurement_model(parts) if parts else None,
                           sensors=list(sensors))
