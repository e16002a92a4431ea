"""The plant's linear model at a named equilibrium, from Drake's ``Linearize``.

Nothing here re-derives the dynamics by hand: ``linearize`` builds the MultibodyPlant in
the requested pivot mode, sets it at the equilibrium (``plant.EQUILIBRIA``) and asks
Drake.  Closed-form values from the papers are checked against it in the tests.  The
linear algebra every layer above shares lives here too: the controllable subspace (one
Krylov routine) and the zero-order-hold discretization (one ``zoh``).

Analyses of a ``Linearization`` (PBH tables, Gramians, observability, the JSON summary)
are in ``cubli_drake.analysis.linear``.
"""

from dataclasses import dataclass, field
from typing import Callable, List, Optional

import numpy as np
import scipy.linalg
import scipy.optimize
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, Linearize

try:  # drake >= 1.x keeps it in pydrake.systems.primitives
    from pydrake.systems.primitives import OutputPortSelection
except ImportError:  # pragma: no cover
    from pydrake.systems.framework import OutputPortSelection

from .plant import CubePlant, PlantConfig, add_cube_plant, equilibrium_pose, set_equilibrium
from .robot import RobotSpec

DEFAULT_DISCRETE_STEP = 1e-3  # s; used where only a discrete plant has the equilibrium
# Relative tolerance of the Krylov rank test.  Exactly uncontrollable modes (a conserved
# momentum) sit at ~1e-16; weakly controllable ones (a body pressed on a stiff joint
# limit, ~1e-7 here) are still controllable in the linear model.
KRYLOV_RTOL = 1e-10


class LinearizationError(RuntimeError):
    """The requested linearization is not defined; the message says why."""


@dataclass
class Linearization:
    """x_dot = A x + B u (continuous) or x[k+1] = A x[k] + B u[k] (time_step > 0), u the
    motor torques, about the state x0.

    With measurements (``linearize(..., measurements=...)``) also y = C x + D u.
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
        return sorted_eigenvalues(ev)

    def controllability_rank(self) -> int:
        return controllable_subspace_dim(self.A, self.B)

    def discretize(self, period: float) -> "Linearization":
        """The zero-order-hold discretization at ``period`` (continuous models only), with
        Drake's DiscreteTimeApproximation: exact for an input held over each period."""
        if self.time_step > 0:
            raise LinearizationError(
                f"discretize needs a continuous model; this one is discrete (h = {self.time_step} s)")
        if not np.isfinite(period) or period <= 0:
            raise LinearizationError(f"discretization period must be a positive time in s, got {period!r}")
        n, m = self.B.shape
        C = self.C if self.C is not None else np.zeros((0, n))
        D = self.D if self.D is not None else np.zeros((C.shape[0], m))
        disc = DiscreteTimeApproximation(LinearSystem(self.A, self.B, C, D), period)
        return Linearization(
            robot=self.robot, pivot=self.pivot, equilibrium=self.equilibrium,
            A=np.asarray(disc.A()), B=np.asarray(disc.B()), x0=self.x0, time_step=period,
            state_names=self.state_names, equilibrium_residual=self.equilibrium_residual,
            C=np.asarray(disc.C()) if self.C is not None else None,
            D=np.asarray(disc.D()) if self.C is not None else None,
            sensors=self.sensors, output_names=self.output_names)


def sorted_eigenvalues(ev) -> np.ndarray:
    ev = np.asarray(ev, dtype=complex)
    return ev[np.lexsort((ev.imag, ev.real))]


def zoh(A: np.ndarray, B: np.ndarray, T: float):
    """Exact zero-order-hold discretization: (A_d, B_d) from expm([[A, B], [0, 0]] T).
    ``B`` may be a matrix or a vector (then B_d is a vector)."""
    vector = np.ndim(B) == 1
    B2 = np.asarray(B, float).reshape(A.shape[0], -1)
    n, m = B2.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B2
    E = scipy.linalg.expm(M * T)
    Ad, Bd = E[:n, :n], E[:n, n:]
    return (Ad, Bd[:, 0]) if vector else (Ad, Bd)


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


def state_names(cube: CubePlant) -> List[str]:
    """The plant's state names, in the order of its state vector."""
    plant = cube.plant
    try:
        return list(plant.GetStateNames(False))
    except TypeError:  # older signature
        return list(plant.GetStateNames())


# A measurement model for ``linearize``: adds systems to the builder that read the plant
# and exports one output port "measurements"; returns the names of its entries.
Measurements = Callable[[DiagramBuilder, CubePlant], List[str]]


def linearize(
    spec: RobotSpec,
    pivot: str,
    equilibrium: str,
    time_step: Optional[float] = None,
    joint_damping: bool = True,
    measurements: Optional[Measurements] = None,
    sensors: List[str] = (),
) -> Linearization:
    """Drake's Linearize of the plant at a named equilibrium, input = motor torques.

    ``time_step`` None picks a continuous plant, except for ``lying`` on the hinge, which
    rests on a joint limit that only a discrete plant enforces.  ``measurements`` adds
    y = C x + D u (``sensors`` names them in the result).
    """
    if not isinstance(spec, RobotSpec):
        raise TypeError(f"linearize: spec must be a RobotSpec (load_robot), got {spec!r}")
    if time_step is None:
        time_step = DEFAULT_DISCRETE_STEP if (pivot, equilibrium) == ("hinge", "lying") else 0.0
    config = PlantConfig.of(pivot, time_step=time_step, use_sampled_output_ports=False,
                            joint_damping=joint_damping)
    builder = DiagramBuilder()
    cube = add_cube_plant(builder, spec, config)
    builder.ExportInput(cube.plant.get_actuation_input_port(), "actuation")
    output_names = measurements(builder, cube) if measurements is not None else []
    diagram = builder.Build()
    equilibrium_pose(cube, equilibrium)  # validates the name before any work
    context = diagram.CreateDefaultContext()
    plant_context = cube.plant.GetMyMutableContextFromRoot(context)
    set_equilibrium(cube, plant_context, equilibrium)
    diagram.get_input_port(0).FixValue(context, np.zeros(cube.plant.num_actuators()))
    if pivot == "free":
        if time_step > 0:
            raise LinearizationError(
                "free pivot: linearize the continuous plant (time_step 0); the discrete "
                "contact solver has no smooth static equilibrium")
        _settle_on_contact(cube, plant_context)
    elif time_step > 0:
        _settle_discrete(cube, plant_context)
    residual = _residual(cube, plant_context)
    with_outputs = measurements is not None
    try:
        lin = Linearize(
            diagram, context,
            input_port_index=diagram.get_input_port(0).get_index(),
            output_port_index=(diagram.get_output_port(0).get_index() if with_outputs
                               else OutputPortSelection.kNoOutput),
            equilibrium_check_tolerance=1e-6,
        )
    except RuntimeError as e:
        raise LinearizationError(
            f"{spec.name} {pivot} {equilibrium}: Drake's Linearize refused the operating "
            f"point (residual {residual:.3g}): {e}") from None
    return Linearization(
        robot=spec.name, pivot=pivot, equilibrium=equilibrium,
        A=np.asarray(lin.A()), B=np.asarray(lin.B()),
        x0=cube.plant.GetPositionsAndVelocities(plant_context).copy(),
        time_step=time_step, state_names=state_names(cube), equilibrium_residual=residual,
        C=np.asarray(lin.C()) if with_outputs else None,
        D=np.asarray(lin.D()) if with_outputs else None,
        sensors=list(sensors), output_names=output_names)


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
    from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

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
        accel, x0=[-1e-4, 0.0, 0.0], xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm")
    plant.SetFreeBodyPose(plant_context, cube.body, pose(sol.x))
