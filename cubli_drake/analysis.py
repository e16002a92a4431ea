"""Equilibria, linearization and controllability of a cube robot, through Drake.

The linear model always comes from Drake's ``Linearize`` of the MultibodyPlant at a
named equilibrium (``cubli_drake.plant.EQUILIBRIA``); nothing here re-derives the
dynamics by hand.  Closed-form values from the papers are checked against it in tests.
"""

from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
import scipy.optimize
from pydrake.systems.primitives import Linearize

try:  # drake >= 1.x keeps it in pydrake.systems.primitives
    from pydrake.systems.primitives import OutputPortSelection
except ImportError:  # pragma: no cover
    from pydrake.systems.framework import OutputPortSelection

from .plant import (
    CubePlant,
    PlantConfig,
    build_cube_diagram,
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
    """x_dot = A x + B u (continuous) or x[k+1] = A x[k] + B u[k] (time_step > 0)."""

    robot: str
    pivot: str
    equilibrium: str
    A: np.ndarray
    B: np.ndarray
    x0: np.ndarray
    time_step: float
    state_names: List[str] = field(default_factory=list)
    equilibrium_residual: float = 0.0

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

    def summary(self) -> dict:
        """The JSON object of ``cubli-drake analyze`` (keys from design.md)."""
        return {
            "robot": self.robot,
            "pivot": self.pivot,
            "equilibrium": self.equilibrium,
            "time_step": self.time_step,
            "state_dim": self.state_dim,
            "state_names": self.state_names,
            "open_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues()],
            "controllability_rank": int(self.controllability_rank()),
            "uncontrollable_modes": self.uncontrollable_modes(),
            "equilibrium_residual": float(self.equilibrium_residual),
            "note": NOTES.get(self.pivot, ""),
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
) -> Linearization:
    """Drake's Linearize of the plant at a named equilibrium, input = motor torques.

    ``time_step`` None picks a continuous plant, except for ``lying`` on the hinge,
    which rests on a joint limit that only a discrete plant enforces.
    """
    if time_step is None:
        time_step = DEFAULT_DISCRETE_STEP if (pivot, equilibrium) == ("hinge", "lying") else 0.0
    config = PlantConfig(
        pivot=pivot,
        time_step=time_step,
        joint_damping=joint_damping,
        use_sampled_output_ports=False,
    )
    diagram, cube = build_cube_diagram(robot, config)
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
            output_port_index=OutputPortSelection.kNoOutput,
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
