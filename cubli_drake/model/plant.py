"""MultibodyPlant (and SceneGraph where needed) for a cube robot in one of three pivot modes.

- ``hinge``: the edge along the body x axis through the pivot corner O turns on an axle
  fixed in the world (paper 000's rig).  The floor is the joint's limit at the two lying
  angles; the joint angle is zero when the centre of mass is above the axle.
- ``ball``: the corner O is pinned to the world origin by a ball joint whose roll-pitch-yaw
  angles are the body's orientation in the world (papers 001 and 003, corner balancing).
  There is no floor.
- ``free``: a floating body with collision geometry against a ground box (top face at
  z = 0) with friction.  The cube can lie on a face, rock on an edge, balance on a corner
  and fly: the hybrid contact case.

Geometry (``PlantConfig.scene_graph``): only the free pivot touches anything (its contact
with the ground); on the hinge and the ball the collision spheres never touch, yet a
SceneGraph would update their poses and query them at every plant step.  So by default
(``None``, auto) the plant gets a SceneGraph on the free pivot only, and a visualizer
that needs one asks for it (``PlantConfig.for_visualizer``, which
``scenario.builder.build`` applies when given a Meshcat); ``true`` forces one, ``false``
refuses one (not on the free pivot).  A boolean, not "on"/"off" strings: YAML reads
those as booleans.  Without a SceneGraph the physics is the same to the bit (nothing
else reads geometry); ``support_points`` reads the collision geometry from the robot's
URDF either way.

Usage::

    builder = DiagramBuilder()
    cube = add_cube_plant(builder, load_robot("cube1d"), PlantConfig(pivot="hinge"))
    diagram = builder.Build()
"""


import copy
import dataclasses
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import List, Optional, Tuple

import numpy as np
from pydrake.geometry import (
    Box,
    HalfSpace,
    Role,
    SceneGraph,
    SceneGraphConfig,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ApplyMultibodyPlantConfig,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RollPitchYaw
from pydrake.multibody.tree import BallRpyJoint, FixedOffsetFrame, RevoluteJoint
from pydrake.systems.framework import DiagramBuilder

from . import rotations
from .robot import RobotSpec, models_dir

PIVOTS = ("hinge", "ball", "free")
EQUILIBRIA = {
    "hinge": ("lying", "upright", "edge"),
    "ball": ("corner", "hanging"),
    "free": ("lying", "edge", "corner"),
}
GRAVITY = 9.81  # m/s^2; paper 000 Table 1, paper 001 eq. (15)
GROUND_NAME = "ground"


class PlantConfigError(ValueError):
    """A plant option is invalid; the message names the option and the value."""


def default_multibody_config() -> MultibodyPlantConfig:
    """Drake's plant options as every cubli-drake plant starts from them: a 1 ms discrete
    SAP plant with point contact (Drake's defaults are hydroelastic contact and a 1 mm
    penetration allowance)."""
    return MultibodyPlantConfig(time_step=1e-3, contact_model="point",
                                discrete_contact_approximation="sap",
                                penetration_allowance=1e-4, use_sampled_output_ports=True)


@dataclass
class PlantConfig:
    """How to build the plant.  Every field can be set from a scenario file.

    ``multibody`` is Drake's own ``MultibodyPlantConfig`` (time_step, contact_model,
    discrete_contact_approximation, penetration_allowance, use_sampled_output_ports, ...),
    read from YAML with Drake's field names; the rest is what a cube robot adds.
    """

    pivot: str = "hinge"
    multibody: MultibodyPlantConfig = field(default_factory=default_multibody_config)
    # Point-contact stiffness [N/m] of geometries that set none (the corner spheres and
    # the ground), for discrete plants.  Drake's default.  At a 1 ms step SAP's near-rigid
    # regularization caps the effective stiffness well below it (the static sinking on
    # four spheres is ~0.02 mm, ~2e5 N/m), so it matters only for smaller steps.
    point_stiffness: float = 1e6
    # Ground friction coefficients (combined with the cube's own by Drake's rule).
    ground_static_friction: float = 0.8
    ground_dynamic_friction: float = 0.7
    # Apply the spec's pivot damping and wheel viscous friction as joint damping.
    joint_damping: bool = True
    # Weld the wheels to the body (paper 003 section II.D: "wheels fixed").
    weld_wheels: bool = False
    # Continuous plants are differentiated by Drake's Linearize; its contact needs
    # the hunt_crossley/point_stiffness defaults cleared (drake issue 22312).  Continuous
    # plants then take their stiffness from multibody.penetration_allowance: Drake sizes
    # it so that the weight sinks about that much [m].
    autodiff_safe_contact: bool = True
    gravity: float = GRAVITY
    # A SceneGraph with the robot's geometry: None = auto (the free pivot, whose contact
    # needs it, or a visualizer: ``for_visualizer``), True = always, False = never
    # (module docstring).
    scene_graph: Optional[bool] = None

    @staticmethod
    def of(pivot: str = "hinge", time_step: float = 1e-3, use_sampled_output_ports: bool = True,
           **options) -> "PlantConfig":
        """A config in one call: ``PlantConfig.of("ball", time_step=0.0)``."""
        mb = default_multibody_config()
        mb.time_step = time_step
        mb.use_sampled_output_ports = use_sampled_output_ports
        return PlantConfig(pivot=pivot, multibody=mb, **options)

    @property
    def time_step(self) -> float:
        """multibody.time_step [s]; 0 is a continuous plant."""
        return self.multibody.time_step

    @property
    def uses_scene_graph(self) -> bool:
        """Whether ``add_cube_plant`` gives the plant a SceneGraph: ``scene_graph`` True,
        or None (auto) on the free pivot (contact)."""
        return self.scene_graph is True or (self.scene_graph is None and self.pivot == "free")

    def for_visualizer(self) -> "PlantConfig":
        """This config with the SceneGraph a visualizer needs (auto becomes True)."""
        if self.scene_graph is False:
            raise PlantConfigError(
                "scene_graph: False, but a visualizer needs the plant's geometry (a "
                "SceneGraph for its query_object); leave it null (auto) or set it true")
        return dataclasses.replace(self, scene_graph=True)

    def validate(self) -> None:
        if self.pivot not in PIVOTS:
            raise PlantConfigError(
                f"pivot: {self.pivot!r} is not one of {', '.join(PIVOTS)}"
            )
        mb = self.multibody
        if not (np.isfinite(mb.time_step) and mb.time_step >= 0.0):
            raise PlantConfigError(
                f"multibody.time_step: {mb.time_step!r} must be >= 0 (0 = continuous)"
            )
        if not (np.isfinite(mb.penetration_allowance) and mb.penetration_allowance > 0):
            raise PlantConfigError(
                f"multibody.penetration_allowance: {mb.penetration_allowance!r} must be > 0"
            )
        for name in ("ground_static_friction", "ground_dynamic_friction"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise PlantConfigError(f"{name}: {value!r} must be >= 0")
        if self.ground_dynamic_friction > self.ground_static_friction:
            raise PlantConfigError(
                f"ground_dynamic_friction {self.ground_dynamic_friction!r} exceeds "
                f"ground_static_friction {self.ground_static_friction!r}"
            )
        if not (np.isfinite(self.point_stiffness) and self.point_stiffness > 0):
            raise PlantConfigError(f"point_stiffness: {self.point_stiffness!r} must be > 0")
        if not (np.isfinite(self.gravity) and self.gravity >= 0.0):
            raise PlantConfigError(f"gravity: {self.gravity!r} must be >= 0")
        if self.scene_graph not in (None, True, False):
            raise PlantConfigError(
                f"scene_graph: {self.scene_graph!r} is not true, false or null (auto)")
        if self.scene_graph is False and self.pivot == "free":
            raise PlantConfigError(
                "scene_graph: False on pivot 'free': the free pivot's contact with the "
                "ground needs the SceneGraph; leave it null (auto) or set it true")


@dataclass
class SupportPoint:
    """A collision sphere's centre in the body frame, and its radius (0 for a box corner)."""

    p_B: np.ndarray
    radius: float


@dataclass
class CubePlant:
    """The plant of one cube robot, with handles to the parts that the rest of the code uses."""

    plant: MultibodyPlant
    _scene_graph: Optional[SceneGraph]  # None without geometry (``scene_graph``)
    robot: RobotSpec
    config: PlantConfig
    model: object  # ModelInstanceIndex
    body: object  # RigidBody
    wheel_joints: List[RevoluteJoint]
    pivot_joint: Optional[object]  # RevoluteJoint (hinge) | BallRpyJoint (ball) | None
    # Hinge only: the body-fixed frame of the axle (x along the edge, z toward the CoM).
    X_BM: Optional[RigidTransform] = None
    lying_angles: Tuple[float, float] = (0.0, 0.0)

    @property
    def is_discrete(self) -> bool:
        return self.plant.time_step() > 0

    @property
    def has_scene_graph(self) -> bool:
        """Whether the plant has a SceneGraph (``PlantConfig.scene_graph``)."""
        return self._scene_graph is not None

    @property
    def scene_graph(self) -> SceneGraph:
        """The plant's SceneGraph; an error naming ``plant.scene_graph`` if it has none."""
        if self._scene_graph is None:
            raise PlantConfigError(
                f"scene_graph: {self.config.scene_graph!r} on pivot {self.config.pivot!r}: "
                "this plant has no SceneGraph (no query_object, no geometry poses); set "
                "plant.scene_graph: true, or pass a visualizer to the builder")
        return self._scene_graph

    def wheel_speed_indices(self) -> List[int]:
        """Indices of the wheel speeds in the plant's velocity vector."""
        return [j.velocity_start() for j in self.wheel_joints]

    def wheel_position_indices(self) -> List[int]:
        return [j.position_start() for j in self.wheel_joints]


def add_cube_plant(
    builder: DiagramBuilder,
    spec: RobotSpec,
    config: PlantConfig | None = None,
) -> CubePlant:
    """Add the robot's MultibodyPlant (named "plant") to ``builder``, finalized, and a
    SceneGraph ("scene_graph") where ``config.uses_scene_graph``."""
    if not isinstance(spec, RobotSpec):
        raise TypeError(f"add_cube_plant: spec must be a RobotSpec (load_robot), got {spec!r}")
    config = config or PlantConfig()
    config.validate()
    mb = copy.copy(config.multibody)
    if mb.time_step == 0.0:
        mb.discrete_contact_approximation = ""
    scene_graph = None
    try:
        if config.uses_scene_graph:
            plant, scene_graph = AddMultibodyPlant(mb, builder)
        else:  # what AddMultibodyPlant does, without the SceneGraph
            plant = MultibodyPlant(mb.time_step)
            ApplyMultibodyPlantConfig(mb, plant)
            plant.set_name("plant")
            plant = builder.AddSystem(plant)
    except Exception as e:  # drake names the bad option in its message
        raise PlantConfigError(f"plant.multibody {mb}: {e}") from None
    if scene_graph is not None:
        sg_config = SceneGraphConfig()
        if config.time_step == 0.0 and config.autodiff_safe_contact:
            sg_config.default_proximity_properties.hunt_crossley_dissipation = None
            sg_config.default_proximity_properties.point_stiffness = None
        else:
            sg_config.default_proximity_properties.point_stiffness = config.point_stiffness
        scene_graph.set_config(sg_config)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -config.gravity])

    model = _parse_robot(plant, spec, config.weld_wheels)
    body = plant.GetBodyByName(spec.body, model)
    wheel_joints = [] if config.weld_wheels else [
        plant.GetJointByName(name, model) for name in spec.wheel_joints
    ]
    if config.joint_damping:
        for joint in wheel_joints:
            joint.set_default_damping(spec.wheel_friction.viscous)

    cube = CubePlant(plant, scene_graph, spec, config, model, body, wheel_joints, None)
    damping = spec.pivot_damping if config.joint_damping else 0.0
    if config.pivot == "hinge":
        _add_hinge(cube, damping)
    elif config.pivot == "ball":
        cube.pivot_joint = plant.AddJoint(
            BallRpyJoint("pivot_ball", plant.world_frame(), body.body_frame(), damping)
        )
    else:
        _add_ground(plant, config)
    if scene_graph is not None:
        _register_ground_visual(plant)
    plant.Finalize()
    return cube


def build_cube_diagram(spec: RobotSpec, config: PlantConfig | None = None):
    """A diagram of just the plant (and its scene graph, if any), its actuation port
    exported.

    Returns ``(diagram, cube)``; for analysis and for tests.
    """
    builder = DiagramBuilder()
    cube = add_cube_plant(builder, spec, config)
    builder.ExportInput(cube.plant.get_actuation_input_port(), "actuation")
    builder.ExportOutput(cube.plant.get_state_output_port(), "state")
    return builder.Build(), cube


# --------------------------------------------------------------------------- parsing


def _parse_robot(plant: MultibodyPlant, spec: RobotSpec, weld_wheels: bool):
    parser = Parser(plant)
    # package:// URIs in the URDF: a package.xml beside it (a user's own package), and the
    # shipped models as package cubli_drake.
    packages = parser.package_map()
    beside = spec.urdf_path.parent / "package.xml"
    if beside.exists():
        packages.AddPackageXml(str(beside))
    if not packages.Contains("cubli_drake"):
        packages.AddPackageXml(str(models_dir() / "package.xml"))
    if not weld_wheels:
        (model,) = parser.AddModels(str(spec.urdf_path))
        return model
    (model,) = parser.AddModelsFromString(_welded_urdf(spec), "urdf")
    return model


def _welded_urdf(spec: RobotSpec) -> str:
    """The robot's URDF with every wheel joint fixed and its transmission dropped."""
    root = ET.parse(spec.urdf_path).getroot()
    for joint in root.findall("joint"):
        if joint.get("name") in spec.wheel_joints:
            joint.set("type", "fixed")
            for child in list(joint):
                if child.tag in ("axis", "limit", "dynamics"):
                    joint.remove(child)
    for tr in root.findall("transmission"):
        j = tr.find("joint")
        if j is not None and j.get("name") in spec.wheel_joints:
            root.remove(tr)
    return ET.tostring(root, encoding="unicode")


# ------------------------------------------------------------------- mass properties


@dataclass(frozen=True)
class MassProperties:
    """Of the whole robot (body and wheels), in the body frame, from a MultibodyPlant."""

    mass: float
    p_BoBcm: np.ndarray  # centre of mass from the pivot corner O [m]
    I_O: np.ndarray  # rotational inertia about O, wheels rigid with the body [kg m^2]
    wheel_axial: np.ndarray  # each wheel's moment about its spin axis [kg m^2]
    wheel_axes_B: np.ndarray  # (n, 3) spin axes in the body frame


@lru_cache(maxsize=None)
def _mass_properties_cached(urdf: str, urdf_text: str, body_name: str,
                            wheel_joints: Tuple[str, ...]) -> MassProperties:
    spec = RobotSpec(urdf=urdf, body=body_name, wheel_joints=list(wheel_joints))
    spec.spec_path = str(Path(urdf).parent / "spec.yaml")
    plant = MultibodyPlant(0.0)
    model = _parse_robot(plant, spec, weld_wheels=False)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    body = plant.GetBodyByName(spec.body, model)
    plant.SetFreeBodyPose(context, body, RigidTransform())
    bodies = plant.GetBodyIndices(model)
    mass = plant.CalcTotalMass(context, [model])
    com = plant.CalcCenterOfMassPositionInWorld(context, [model])
    I_O = plant.CalcSpatialInertia(context, body.body_frame(), bodies)
    axial, axes = [], []
    for name in spec.wheel_joints:
        joint = plant.GetJointByName(name, model)
        wheel = joint.child_body()
        axis_F = joint.revolute_axis()
        R_BF = joint.frame_on_parent().CalcPoseInBodyFrame(context).rotation()
        axis_B = R_BF.multiply(axis_F)
        # About the wheel frame's origin, which is on the spin axis (the joint's child
        # frame is the wheel frame): the axial moment the joint sees.
        I_Wcm = wheel.default_spatial_inertia().CalcRotationalInertia().CopyToFullMatrix3()
        R_BW = plant.CalcRelativeTransform(context, body.body_frame(), wheel.body_frame()).rotation()
        I_B = R_BW.matrix() @ I_Wcm @ R_BW.matrix().T
        axial.append(float(axis_B @ I_B @ axis_B))
        axes.append(axis_B)
    return MassProperties(
        mass=float(mass),
        p_BoBcm=np.asarray(com),
        I_O=I_O.CalcRotationalInertia().CopyToFullMatrix3(),
        wheel_axial=np.asarray(axial),
        wheel_axes_B=np.asarray(axes),
    )


def mass_properties(spec: RobotSpec) -> MassProperties:
    """Total mass, centre of mass and inertia about O, computed by Drake from the URDF.

    Cached on the URDF's path and text, so an edited URDF is read again."""
    path = spec.urdf_path
    return _mass_properties_cached(str(path), path.read_text(), spec.body,
                                   tuple(spec.wheel_joints))


# ------------------------------------------------------------------------ pivot modes


def _edge_frame(p_BoBcm: np.ndarray, p_edge: np.ndarray = np.zeros(3)) -> RigidTransform:
    """Body-fixed frame on the x edge through ``p_edge``: x along the edge, z toward the CoM."""
    d = p_BoBcm - p_edge
    z = np.array([0.0, d[1], d[2]])
    if np.linalg.norm(z) < 1e-9:
        raise PlantConfigError("the centre of mass lies on the pivot edge: no upright pose")
    z /= np.linalg.norm(z)
    x = np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), p_edge)


def _lying_angle(R_MB: RotationMatrix, n_B: np.ndarray) -> float:
    """Hinge angle at which the face with outward normal n_B points straight down."""
    n_M = R_MB.multiply(n_B)
    phi = np.arctan2(n_M[2], n_M[1])
    return float(np.angle(np.exp(1j * (-np.pi / 2 - phi))))


def edge_axle_frame(spec: RobotSpec) -> RigidTransform:
    """X_BM of the hinge's axle frame (x along the edge through O, z toward the centre of
    mass), from the plant's mass properties: what the hinge pivot and every edge
    controller use, without building a plant."""
    return _edge_frame(mass_properties(spec).p_BoBcm)


def _add_hinge(cube: CubePlant, damping: float) -> None:
    plant = cube.plant
    X_BM = edge_axle_frame(cube.robot)
    R_MB = X_BM.rotation().inverse()
    a = _lying_angle(R_MB, np.array([0.0, 0.0, -1.0]))  # face z = 0 down
    b = _lying_angle(R_MB, np.array([0.0, -1.0, 0.0]))  # face y = 0 down
    lower, upper = min(a, b), max(a, b)
    frame_M = plant.AddFrame(FixedOffsetFrame("edge_axle_M", cube.body.body_frame(), X_BM))
    joint = plant.AddJoint(
        RevoluteJoint("pivot_hinge", plant.world_frame(), frame_M, [1.0, 0.0, 0.0], damping)
    )
    joint.set_position_limits([lower], [upper])
    cube.pivot_joint = joint
    cube.X_BM = X_BM
    cube.lying_angles = (lower, upper)


def _add_ground(plant: MultibodyPlant, config: PlantConfig) -> None:
    friction = CoulombFriction(config.ground_static_friction, config.ground_dynamic_friction)
    # A half space (top at z = 0): sphere-half-space contact is AutoDiff-capable, so the
    # continuous plant can be linearized on the ground.
    plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform(), HalfSpace(), GROUND_NAME, friction
    )


def _register_ground_visual(plant: MultibodyPlant) -> None:
    plant.RegisterVisualGeometry(
        plant.world_body(),
        RigidTransform([0.0, 0.0, -0.005]),
        Box(1.0, 1.0, 0.01),
        GROUND_NAME + "_visual",
        np.array([0.55, 0.6, 0.55, 1.0]),
    )


# ------------------------------------------------------------------------- equilibria


@lru_cache(maxsize=None)
def _support_points_cached(urdf: str, urdf_text: str, body_name: str) -> Tuple[tuple, ...]:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    spec = RobotSpec(urdf=urdf, body=body_name, wheel_joints=[])  # urdf: an absolute path
    model = _parse_robot(plant, spec, weld_wheels=False)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    frame_id = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName(body_name, model).index())
    points = []
    for gid in inspector.GetGeometries(frame_id, Role.kProximity):
        shape = inspector.GetShape(gid)
        X_BG = inspector.GetPoseInFrame(gid)
        if isinstance(shape, Sphere):
            points.append((tuple(X_BG.translation()), shape.radius()))
        elif isinstance(shape, Box):
            h = np.array([shape.width(), shape.depth(), shape.height()]) / 2
            for sx in (-1, 1):
                for sy in (-1, 1):
                    for sz in (-1, 1):
                        points.append((tuple(X_BG.multiply(h * [sx, sy, sz])), 0.0))
    return tuple(points)


def support_points(cube: CubePlant) -> List[SupportPoint]:
    """The body's collision spheres (centre, radius) and box corners, in the body frame:
    the robot's URDF as Drake reads it (a SceneGraph of its own, cached on the URDF's
    path and text), so the same whether or not the plant has one."""
    path = cube.robot.urdf_path
    return [SupportPoint(np.array(p), r)
            for p, r in _support_points_cached(str(path), path.read_text(), cube.robot.body)]


def nearest_support(cube: CubePlant, p_B: np.ndarray) -> SupportPoint:
    points = support_points(cube)
    if not points:
        raise PlantConfigError(
            f"{cube.robot.name}: the body has no sphere or box collision geometry, so the "
            "free pivot has nothing to rest on"
        )
    return min(points, key=lambda s: np.linalg.norm(s.p_B - p_B))


def _rotation_taking(u: np.ndarray, v: np.ndarray) -> RotationMatrix:
    """The smallest rotation that takes direction u to v (``rotations.axis_angle_taking``)."""
    angle, axis = rotations.axis_angle_taking(u, v)
    return RotationMatrix(AngleAxis(angle, axis))


def equilibrium_pose(cube: CubePlant, name: str) -> RigidTransform:
    """X_WB, the body's pose in the world at the named equilibrium."""
    pivot = cube.config.pivot
    if name not in EQUILIBRIA[pivot]:
        raise PlantConfigError(
            f"equilibrium: {name!r} is not one of {', '.join(EQUILIBRIA[pivot])} "
            f"for pivot {pivot!r}"
        )
    com = mass_properties(cube.robot).p_BoBcm
    up = np.array([0.0, 0.0, 1.0])
    if pivot == "hinge":
        angle = {"lying": cube.lying_angles[0], "upright": 0.0, "edge": 0.0}[name]
        X_WM = RigidTransform(RotationMatrix.MakeXRotation(angle))
        return X_WM.multiply(cube.X_BM.inverse())
    if pivot == "ball":
        R = _rotation_taking(com, up if name == "corner" else -up)
        return RigidTransform(R, np.zeros(3))
    # free: rest on collision spheres (or box corners), centre of mass above the support.
    if name == "lying":
        s = nearest_support(cube, np.zeros(3))
        R = RotationMatrix()
    elif name == "corner":
        s = nearest_support(cube, np.zeros(3))
        R = _rotation_taking(com - s.p_B, up)
    else:  # edge along body x through the supports nearest O
        s = nearest_support(cube, np.zeros(3))
        R = _edge_frame(com, s.p_B).rotation().inverse()
    p = np.array([0.0, 0.0, s.radius]) - R.multiply(s.p_B)
    X_WB = RigidTransform(R, p)
    lowest = min(X_WB.multiply(q.p_B)[2] - q.radius for q in support_points(cube))
    if lowest < -1e-9:
        raise PlantConfigError(
            f"{cube.robot.name}: equilibrium {name!r} would sink a collision geometry "
            f"{-lowest * 1e3:.3f} mm into the ground; the free equilibria assume collision "
            "spheres tangent to the faces at the corners, as in the shipped URDFs"
        )
    return X_WB


def set_equilibrium(cube: CubePlant, plant_context, name: str) -> None:
    """Set the plant's state to the named equilibrium, all velocities zero."""
    X_WB = equilibrium_pose(cube, name)
    plant = cube.plant
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
    for joint in cube.wheel_joints:
        joint.set_angle(plant_context, 0.0)
    pivot = cube.config.pivot
    if pivot == "hinge":
        cube.pivot_joint.set_angle(plant_context, hinge_angle_of(cube, X_WB))
    elif pivot == "ball":
        cube.pivot_joint.set_angles(plant_context, RollPitchYaw(X_WB.rotation()).vector())
    else:
        plant.SetFreeBodyPose(plant_context, cube.body, X_WB)


def hinge_angle_of(cube: CubePlant, X_WB: RigidTransform) -> float:
    """The hinge angle that puts the body at X_WB (which must be reachable)."""
    R_WM = X_WB.rotation().multiply(cube.X_BM.rotation())
    m = R_WM.matrix()
    return float(np.arctan2(m[2, 1], m[1, 1]))


def equilibrium_state(cube: CubePlant, name: str) -> np.ndarray:
    """The plant's full state vector [q; v] at the named equilibrium."""
    context = cube.plant.CreateDefaultContext()
    set_equilibrium(cube, context, name)
    return cube.plant.GetPositionsAndVelocities(context).copy()
