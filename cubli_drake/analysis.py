"""Equilibria, linearization and controllability of a cube robot, through Drake.

The linear model always comes from Drake's ``Linearize`` of the MultibodyPlant at a
named equilibrium (``cubli_drake.plant.EQUILIBRIA``); nothing here re-derives the
dynamics by hand.  Closed-form values from the papers are checked against it in tests.
"""

import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np
import scipy.linalg
import scipy.optimize
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, Linearize, MatrixGain, Multiplexer
from pydrake.systems.sensors import Accelerometer, Gyroscope

try:  # drake >= 1.x keeps it in pydrake.systems.primitives
    from pydrake.systems.primitives import OutputPortSelection
except ImportError:  # pragma: no cover
    from pydrake.systems.framework import OutputPortSelection

from .plant import (
    CubePlant,
    PlantConfig,
    add_cube_plant,
    equilibrium_pose,
    set_equilibrium,
)
from .robots import RobotSpec

DEFAULT_DISCRETE_STEP = 1e-3  # s; used where only a discrete plant has the equilibrium
NOTES = {
    "free": ("free pivot: compliant point contact whose regularized friction has zero "
             "force and zero gradient at zero slip, so this linear model is a cube on "
             "ice (its tilt poles are those of a frictionless sliding base); use the "
             "ball or hinge pivot for a sticking contact"),
}


class AnalysisError(RuntimeError):
    """The requested analysis is not defined; the message says why."""


@dataclass
class Linearization:
    """x_dot = A x + B u (continuous) or x[k+1] = A x[k] + B u[k] (time_step > 0).

    With a sensor set (``linearize(..., sensors=...)``) also y = C x + D u, the ideal
    (noise-free) measurements linearized through Drake's own sensor systems.
    """

    robot: str
    pivot: str
    equilibrium: str
    A: np.ndarray
    B: np.ndarray
    x0: np.ndarray
    time_step: float
    state_names: List[str] = field(default_factory=list)
    equilibrium_residual: float = 0.0
    C: Optional[np.ndarray] = None
    D: Optional[np.ndarray] = None
    sensors: List[str] = field(default_factory=list)
    output_names: List[str] = field(default_factory=list)

    @property
    def state_dim(self) -> int:
        return self.A.shape[0]

    def eigenvalues(self) -> np.ndarray:
        """Continuous-time eigenvalues; a discrete model's are mapped by s = log(z) / h."""
        ev = np.linalg.eigvals(self.A)
        if self.time_step > 0:
            with np.errstate(divide="ignore"):
                ev = np.log(ev.astype(complex)) / self.time_step
        return _sorted(ev)

    def controllability_rank(self) -> int:
        return controllable_subspace_dim(self.A, self.B)

    def uncontrollable_modes(self) -> List[dict]:
        """PBH test: eigenvalues s with rank [sI - A, B] < n, with their left eigenvectors."""
        return pbh_uncontrollable(self.A, self.B, self.time_step, self.state_names)

    def pbh(self) -> List[dict]:
        """The PBH rank test at every distinct eigenvalue (``pbh_table``)."""
        return pbh_table(self.A, self.B, self.time_step)

    def _require_outputs(self) -> None:
        if self.C is None:
            raise AnalysisError(
                "observability needs a sensor set: linearize(..., sensors=[...]) with "
                f"names from {sorted(SENSOR_SETS)}"
            )

    def observability_rank(self) -> int:
        """Dimension of the observable subspace from the chosen sensors (Krylov, dual)."""
        self._require_outputs()
        return controllable_subspace_dim(self.A.T, self.C.T)

    def unobservable_modes(self) -> List[dict]:
        """Eigenvalues the sensors cannot see, each with its state direction v (A v = s v,
        C v = 0): the dual of ``uncontrollable_modes``."""
        self._require_outputs()
        modes = pbh_uncontrollable(self.A.T, self.C.T, self.time_step, self.state_names)
        for m in modes:
            m["state_vector"] = m.pop("left_vector")
        return modes

    def controllability_gramian(self, horizon: float) -> np.ndarray:
        """W(T) = int_0^T e^{A t} B B^T e^{A^T t} dt (discrete: the sum over T / h steps)."""
        return controllability_gramian(self.A, self.B, horizon, self.time_step)

    def discretize(self, period: float) -> "Linearization":
        """The zero-order-hold discretization at ``period`` (continuous models only)."""
        return discretize_zoh(self, period)

    def summary(self) -> dict:
        """The JSON object of ``cubli-drake analyze`` (keys from design.md)."""
        out = {
            "robot": self.robot,
            "pivot": self.pivot,
            "equilibrium": self.equilibrium,
            "time_step": self.time_step,
            "state_dim": self.state_dim,
            "state_names": self.state_names,
            "open_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues()],
            "controllability_rank": int(self.controllability_rank()),
            "uncontrollable_modes": self.uncontrollable_modes(),
            "pbh": self.pbh(),
            "equilibrium_residual": float(self.equilibrium_residual),
            "note": NOTES.get(self.pivot, ""),
        }
        if self.C is not None:
            out.update({
                "sensors": list(self.sensors),
                "output_names": list(self.output_names),
                "observability_rank": int(self.observability_rank()),
                "unobservable_modes": self.unobservable_modes(),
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


def discretize_zoh(lin: "Linearization", period: float) -> "Linearization":
    """Zero-order-hold discretization at ``period``, with Drake's DiscreteTimeApproximation.

    x[k+1] = A_d x[k] + B_d u[k], A_d = e^{A h}, B_d = int_0^h e^{A r} dr B: exact for a
    linear plant whose input is held over each period (a controller at that rate).
    """
    if lin.time_step > 0:
        raise AnalysisError(
            f"discretize needs a continuous model; this one is discrete (h = {lin.time_step} s)"
        )
    if not np.isfinite(period) or period <= 0:
        raise AnalysisError(f"discretization period must be a positive time in s, got {period!r}")
    n, m = lin.B.shape
    C = lin.C if lin.C is not None else np.zeros((0, n))
    D = lin.D if lin.D is not None else np.zeros((C.shape[0], m))
    disc = DiscreteTimeApproximation(LinearSystem(lin.A, lin.B, C, D), period)
    return Linearization(
        robot=lin.robot,
        pivot=lin.pivot,
        equilibrium=lin.equilibrium,
        A=np.asarray(disc.A()),
        B=np.asarray(disc.B()),
        x0=lin.x0,
        time_step=period,
        state_names=lin.state_names,
        equilibrium_residual=lin.equilibrium_residual,
        C=np.asarray(disc.C()) if lin.C is not None else None,
        D=np.asarray(disc.D()) if lin.C is not None else None,
        sensors=lin.sensors,
        output_names=lin.output_names,
    )


def discretization_summary(disc: "Linearization") -> dict:
    return {
        "period": disc.time_step,
        "method": "zero-order hold (Drake DiscreteTimeApproximation)",
        "A_d": _matrix(disc.A),
        "B_d": _matrix(disc.B),
        "eigenvalues_z": [[float(z.real), float(z.imag)] for z in _sorted(np.linalg.eigvals(disc.A))],
        "controllability_rank": int(disc.controllability_rank()),
    }


def _sorted(ev: np.ndarray) -> np.ndarray:
    ev = np.asarray(ev, dtype=complex)
    return ev[np.lexsort((ev.imag, ev.real))]


# Relative tolerance of the Krylov rank test.  Exactly uncontrollable modes (a conserved
# momentum) sit at ~1e-16; weakly controllable ones (a body pressed on a stiff joint
# limit, ~1e-7 here) are still controllable in the linear model.
KRYLOV_RTOL = 1e-10


def controllable_basis(A: np.ndarray, B: np.ndarray, rtol: float = KRYLOV_RTOL) -> np.ndarray:
    """Orthonormal basis (columns) of the controllable subspace, by Krylov iteration.

    More robust than the rank of [B, AB, A^2 B, ...], whose columns span many orders of
    magnitude for a cube (wheel inertias are ~100x smaller than the body's).  Each input
    column is normalized on its own, and each new block A V (V orthonormal) is measured
    relative to |A|.
    """
    n = A.shape[0]
    norm_A = max(np.linalg.norm(A, 2), 1e-300)
    basis = np.zeros((n, 0))
    cols = np.linalg.norm(B, axis=0)
    block = B[:, cols > 0] / cols[cols > 0]
    for _ in range(n):
        if block.shape[1] == 0:
            break
        block = block - basis @ (basis.T @ block)
        u, s, _ = np.linalg.svd(block, full_matrices=False)
        new = u[:, s > rtol]
        if new.shape[1] == 0:
            break
        new, _ = np.linalg.qr(new - basis @ (basis.T @ new))
        basis = np.hstack([basis, new])
        if basis.shape[1] >= n:
            break
        block = A @ new / norm_A
    return basis[:, :n]


def controllable_subspace_dim(A: np.ndarray, B: np.ndarray, rtol: float = KRYLOV_RTOL) -> int:
    """Dimension of the controllable subspace (see ``controllable_basis``)."""
    return int(controllable_basis(A, B, rtol).shape[1])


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
    left = list(_sorted(ev))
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


def _expand_sensors(sensors: Sequence[str]) -> List[str]:
    parts: List[str] = []
    for name in sensors:
        if name not in SENSOR_SETS:
            raise AnalysisError(f"unknown sensor {name!r}; choose from {sorted(SENSOR_SETS)}")
        parts += [p for p in SENSOR_SETS[name] if p not in parts]
    return parts


def _add_measurements(builder: DiagramBuilder, cube: CubePlant, parts: Sequence[str]):
    """Ideal measurements of ``parts`` as one exported vector; returns its names."""
    from .sensors import mount_pose

    plant = cube.plant
    if ("accelerometer" in parts or "gyroscope" in parts) and not cube.robot.imus:
        raise AnalysisError(f"robot {cube.robot.name!r} has no IMU in its spec (imus: [])")
    ports, names = [], []
    for mount in cube.robot.imus:
        X_BS = mount_pose(mount)
        if "accelerometer" in parts:
            acc = builder.AddSystem(Accelerometer(cube.body, X_BS, plant.gravity_field().gravity_vector()))
            builder.Connect(plant.get_body_poses_output_port(), acc.get_body_poses_input_port())
            builder.Connect(plant.get_body_spatial_velocities_output_port(), acc.get_body_velocities_input_port())
            builder.Connect(plant.get_body_spatial_accelerations_output_port(),
                            acc.get_body_accelerations_input_port())
            ports.append(acc.get_measurement_output_port())
            names += [f"{mount.name}.accel_{a}" for a in "xyz"]
        if "gyroscope" in parts:
            gyro = builder.AddSystem(Gyroscope(cube.body, X_BS))
            builder.Connect(plant.get_body_poses_output_port(), gyro.get_body_poses_input_port())
            builder.Connect(plant.get_body_spatial_velocities_output_port(), gyro.get_body_velocities_input_port())
            ports.append(gyro.get_measurement_output_port())
            names += [f"{mount.name}.gyro_{a}" for a in "xyz"]
    nq = plant.num_positions()
    rows = []
    for j in cube.wheel_joints:
        if "encoder_angle" in parts:
            rows.append(j.position_start())
            names.append(f"{j.name()}.angle")
    for j in cube.wheel_joints:
        if "encoder_speed" in parts:
            rows.append(nq + j.velocity_start())
            names.append(f"{j.name()}.speed")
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


def _state_names(cube: CubePlant) -> List[str]:
    plant = cube.plant
    try:
        return list(plant.GetStateNames(False))
    except TypeError:  # older signature
        return list(plant.GetStateNames())


def linearize(
    robot: "str | RobotSpec",
    pivot: str,
    equilibrium: str,
    time_step: Optional[float] = None,
    joint_damping: bool = True,
    sensors: Sequence[str] = (),
) -> Linearization:
    """Drake's Linearize of the plant at a named equilibrium, input = motor torques.

    ``time_step`` None picks a continuous plant, except for ``lying`` on the hinge,
    which rests on a joint limit that only a discrete plant enforces.  ``sensors``
    (names from ``SENSOR_SETS``) adds y = C x + D u, the ideal measurements through
    Drake's Accelerometer, Gyroscope and the encoder's joint readings.
    """
    parts = _expand_sensors(sensors)
    if time_step is None:
        time_step = DEFAULT_DISCRETE_STEP if (pivot, equilibrium) == ("hinge", "lying") else 0.0
    config = PlantConfig(
        pivot=pivot,
        time_step=time_step,
        joint_damping=joint_damping,
        use_sampled_output_ports=False,
    )
    builder = DiagramBuilder()
    cube = add_cube_plant(builder, robot, config)
    builder.ExportInput(cube.plant.get_actuation_input_port(), "actuation")
    output_names = _add_measurements(builder, cube, parts) if parts else []
    diagram = builder.Build()
    # Validates the name before any work.
    equilibrium_pose(cube, equilibrium)
    context = diagram.CreateDefaultContext()
    plant_context = cube.plant.GetMyMutableContextFromRoot(context)
    set_equilibrium(cube, plant_context, equilibrium)
    u0 = np.zeros(cube.plant.num_actuators())
    diagram.get_input_port(0).FixValue(context, u0)
    if pivot == "free":
        if time_step > 0:
            raise AnalysisError(
                "free pivot: linearize the continuous plant (time_step 0); the discrete "
                "contact solver has no smooth static equilibrium"
            )
        _settle_on_contact(cube, plant_context)
    elif time_step > 0:
        _settle_discrete(cube, plant_context)
    residual = _residual(cube, plant_context)
    try:
        lin = Linearize(
            diagram,
            context,
            input_port_index=diagram.get_input_port(0).get_index(),
            output_port_index=(
                diagram.get_output_port(0).get_index() if parts else OutputPortSelection.kNoOutput
            ),
            equilibrium_check_tolerance=1e-6,
        )
    except RuntimeError as e:
        raise AnalysisError(
            f"{cube.robot.name} {pivot} {equilibrium}: Drake's Linearize refused the "
            f"operating point (residual {residual:.3g}): {e}"
        ) from None
    return Linearization(
        robot=cube.robot.name,
        pivot=pivot,
        equilibrium=equilibrium,
        A=np.asarray(lin.A()),
        B=np.asarray(lin.B()),
        x0=cube.plant.GetPositionsAndVelocities(plant_context).copy(),
        time_step=time_step,
        state_names=_state_names(cube),
        equilibrium_residual=residual,
        C=np.asarray(lin.C()) if parts else None,
        D=np.asarray(lin.D()) if parts else None,
        sensors=list(sensors),
        output_names=output_names,
    )


def _residual(cube: CubePlant, plant_context) -> float:
    """Max |x_dot| (continuous) or |x[k+1] - x[k]| / h (discrete) at the operating point."""
    plant = cube.plant
    if plant.time_step() > 0:
        x = plant.GetPositionsAndVelocities(plant_context).copy()
        nxt = plant.AllocateDiscreteVariables()
        plant.CalcForcedDiscreteVariableUpdate(plant_context, nxt)
        return float(np.max(np.abs(nxt.get_vector().value() - x)) / plant.time_step())
    xdot = plant.EvalTimeDerivatives(plant_context).CopyToVector()
    return float(np.max(np.abs(xdot)))


def _settle_discrete(cube: CubePlant, plant_context, steps: int = 2000) -> None:
    """Step a discrete plant in place until it rests, then zero its velocities.

    A rest on a joint limit (the hinge's floor) needs the constraint's small static
    penetration before it is a fixed point of the discrete dynamics.  The wheels keep a
    residual spin of ~1e-8 rad/s from the landing, which is dropped.
    """
    plant = cube.plant
    values = plant.AllocateDiscreteVariables()
    nv = plant.num_velocities()
    for _ in range(2):
        for _ in range(steps):
            plant.CalcForcedDiscreteVariableUpdate(plant_context, values)
            plant.SetPositionsAndVelocities(plant_context, values.get_vector().value())
        plant.SetVelocities(plant_context, np.zeros(nv))


def _settle_on_contact(cube: CubePlant, plant_context) -> None:
    """Find the static contact equilibrium near the nominal pose (free pivot, continuous).

    Compliant point contact needs a small penetration to carry the weight, and uneven
    support (e.g. the centre of mass off the middle of the edge) a small tilt.  Solve for
    (height, tilt about world x, tilt about world y) that zero the vertical and tilting
    accelerations.  Friction is zero at zero slip, so the rest vanishes by itself.
    """
    from pydrake.math import RigidTransform, RotationMatrix, RollPitchYaw

    plant = cube.plant
    X0 = plant.GetFreeBodyPose(plant_context, cube.body)

    def pose(p):
        dz, rx, ry = p
        R = RotationMatrix(RollPitchYaw(rx, ry, 0.0)).multiply(X0.rotation())
        return RigidTransform(R, X0.translation() + [0.0, 0.0, dz])

    def accel(p):
        plant.SetFreeBodyPose(plant_context, cube.body, pose(p))
        vdot = plant.EvalTimeDerivatives(plant_context).get_generalized_velocity().CopyToVector()
        v_start = cube.body.floating_velocities_start_in_v()
        w = vdot[v_start:v_start + 3]
        a = vdot[v_start + 3:v_start + 6]
        return np.array([a[2], w[0] * 0.1, w[1] * 0.1])

    sol = scipy.optimize.least_squares(
        accel, x0=[-1e-4, 0.0, 0.0], xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm"
    )
    plant.SetFreeBodyPose(plant_context, cube.body, pose(sol.x))
