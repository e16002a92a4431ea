"""The plant in each pivot mode: construction, equilibria, the hinge's floor."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from cubli_drake.model.plant import (
    PIVOTS,
    PlantConfig,
    PlantConfigError,
    build_cube_diagram,
    equilibrium_state,
    mass_properties,
    set_equilibrium,
)
from cubli_drake.model.robot import load_robot

ROBOTS = ["cube1d", "cubli_usp", "cubli_eth"]


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("pivot", PIVOTS)
@pytest.mark.parametrize("time_step", [0.0, 1e-3])
def test_builds_continuous_and_discrete(robot, pivot, time_step):
    diagram, cube = build_cube_diagram(load_robot(robot), PlantConfig.of(pivot, time_step=time_step))
    assert cube.plant.time_step() == time_step
    assert cube.plant.num_actuators() == cube.robot.num_wheels
    nq_pivot = {"hinge": 1, "ball": 3, "free": 7}[pivot]
    assert cube.plant.num_positions() == nq_pivot + cube.robot.num_wheels
    assert np.allclose(cube.plant.gravity_field().gravity_vector(), [0, 0, -9.81])


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("pivot, name", [
    ("hinge", "upright"), ("ball", "corner"), ("ball", "hanging"),
])
def test_named_equilibria_have_zero_residual_and_com_above_pivot(robot, pivot, name):
    diagram, cube = build_cube_diagram(load_robot(robot), PlantConfig.of(pivot, time_step=0.0))
    ctx = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(ctx, np.zeros(cube.plant.num_actuators()))
    pc = cube.plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, name)
    xdot = cube.plant.EvalTimeDerivatives(pc).CopyToVector()
    assert np.max(np.abs(xdot)) < 1e-12
    com = cube.plant.CalcCenterOfMassPositionInWorld(pc, [cube.model])
    r = np.linalg.norm(mass_properties(load_robot(robot)).p_BoBcm)
    if pivot == "ball":
        expected_z = r if name == "corner" else -r
        np.testing.assert_allclose(com, [0, 0, expected_z], atol=1e-12)
    else:  # the hinge axle is the world x axis
        assert abs(com[1]) < 1e-12 and com[2] > 0


def test_unknown_equilibrium_names_the_choices():
    _, cube = build_cube_diagram(load_robot("cube1d"), PlantConfig(pivot="hinge"))
    with pytest.raises(PlantConfigError, match=r"'corner' is not one of lying, upright, edge"):
        equilibrium_state(cube, "corner")


def test_hinge_lying_angles_are_the_faces():
    """A cube lies on a face 45 deg from upright (its diagonal to its face)."""
    for robot in ROBOTS:
        _, cube = build_cube_diagram(load_robot(robot), PlantConfig(pivot="hinge"))
        lower, upper = cube.lying_angles
        assert lower == pytest.approx(-math.pi / 4, abs=1e-9)
        assert upper == pytest.approx(math.pi / 4, abs=1e-9)


@pytest.mark.parametrize("start_deg", [5.0, -5.0])
def test_hinge_floor_is_the_joint_limit(start_deg):
    """Released off upright, cube1d falls and comes to rest on the floor at +-45 deg."""
    diagram, cube = build_cube_diagram(load_robot("cube1d"), PlantConfig.of("hinge", time_step=1e-3))
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    diagram.get_input_port(0).FixValue(ctx, [0.0])
    pc = cube.plant.GetMyMutableContextFromRoot(ctx)
    cube.pivot_joint.set_angle(pc, math.radians(start_deg))
    lowest = 0.0
    for t in np.arange(0.01, 3.0, 0.01):
        sim.AdvanceTo(t)
        lowest = min(lowest, -abs(cube.pivot_joint.get_angle(pc)))
    final = cube.pivot_joint.get_angle(pc)
    assert final == pytest.approx(math.copysign(math.pi / 4, start_deg), abs=1e-3)
    assert abs(cube.pivot_joint.get_angular_rate(pc)) < 1e-3
    # The limit holds: never more than 1e-4 rad past it (measured 2e-8).
    assert -lowest < math.pi / 4 + 1e-4


def test_weld_wheels_removes_wheel_dofs_and_keeps_mass():
    _, free = build_cube_diagram(load_robot("cubli_usp"), PlantConfig.of("ball", time_step=0.0))
    _, welded = build_cube_diagram(load_robot("cubli_usp"), PlantConfig.of("ball", time_step=0.0, weld_wheels=True))
    assert free.plant.num_positions() - welded.plant.num_positions() == 3
    assert welded.plant.num_actuators() == 0
    c1, c2 = free.plant.CreateDefaultContext(), welded.plant.CreateDefaultContext()
    assert welded.plant.CalcTotalMass(c2) == pytest.approx(free.plant.CalcTotalMass(c1))


def test_joint_damping_is_the_specs_friction():
    _, cube = build_cube_diagram(load_robot("cube1d"), PlantConfig(pivot="hinge"))
    assert cube.pivot_joint.default_damping() == pytest.approx(1.02e-3)  # C_P, paper 000 Table 1
    assert cube.wheel_joints[0].default_damping() == pytest.approx(0.6e-3)  # C_w
    _, bare = build_cube_diagram(load_robot("cube1d"), PlantConfig(pivot="hinge", joint_damping=False))
    assert bare.pivot_joint.default_damping() == 0.0


def test_plant_config_embeds_drakes_multibody_config():
    """PlantConfig.of sets Drake's MultibodyPlantConfig fields, and the plant is built
    from them; time_step is that config's, read-only on PlantConfig."""
    config = PlantConfig.of("ball", time_step=2e-3, use_sampled_output_ports=False)
    assert config.multibody.time_step == config.time_step == 2e-3
    assert config.multibody.use_sampled_output_ports is False
    # The defaults every plant starts from: a 1 ms SAP plant with point contact.
    default = PlantConfig().multibody
    assert (default.time_step, default.contact_model, default.discrete_contact_approximation,
            default.penetration_allowance) == (1e-3, "point", "sap", 1e-4)
    with pytest.raises(AttributeError):
        config.time_step = 0.0
    _, cube = build_cube_diagram(load_robot("cubli_usp"), config)
    assert cube.plant.time_step() == 2e-3
    assert cube.config is config


# ----------------------------------------------------------------- geometry (SceneGraph)


@pytest.mark.parametrize("pivot, scene_graph, has", [
    ("hinge", None, False), ("ball", None, False), ("free", None, True),
    ("hinge", True, True), ("ball", True, True), ("free", True, True),
    ("hinge", False, False), ("ball", False, False),
])
def test_a_scene_graph_only_where_the_run_needs_one(pivot, scene_graph, has):
    """By default (None, auto) only the free pivot, whose contact needs it, has a
    SceneGraph; without one the plant's scene_graph handle names the option."""
    diagram, cube = build_cube_diagram(load_robot("cubli_usp"),
                                       PlantConfig(pivot=pivot, scene_graph=scene_graph))
    names = [s.get_name() for s in diagram.GetSystems()]
    assert cube.has_scene_graph == has
    assert ("scene_graph" in names) == has and "plant" in names
    assert len(names) == (2 if has else 1)
    if not has:
        with pytest.raises(PlantConfigError, match=rf"scene_graph: {scene_graph} on pivot '{pivot}'"):
            cube.scene_graph  # noqa: B018
    else:
        assert cube.scene_graph.get_name() == "scene_graph"


def test_scene_graph_option_errors_name_the_field_and_value():
    with pytest.raises(PlantConfigError, match=r"scene_graph: 'sometimes' is not true, false or null"):
        PlantConfig(scene_graph="sometimes").validate()
    with pytest.raises(PlantConfigError, match=r"scene_graph: False on pivot 'free'.*contact"):
        build_cube_diagram(load_robot("cube1d"), PlantConfig(pivot="free", scene_graph=False))
    with pytest.raises(PlantConfigError, match=r"scene_graph: False, but a visualizer needs"):
        PlantConfig(scene_graph=False).for_visualizer()
    assert PlantConfig(pivot="hinge").for_visualizer().uses_scene_graph
    assert not PlantConfig(pivot="hinge").uses_scene_graph
    assert PlantConfig(pivot="free").uses_scene_graph


@pytest.mark.parametrize("robot, pivot", [("cube1d", "hinge"), ("cubli_usp", "ball")])
def test_the_physics_is_the_same_without_the_scene_graph(robot, pivot):
    """A hinge (lying on its joint limit, then rocking) or a ball plant runs bit for bit
    the same trajectory with and without a SceneGraph."""
    def trajectory(scene_graph):
        spec = load_robot(robot)
        diagram, cube = build_cube_diagram(spec, PlantConfig(pivot=pivot, scene_graph=scene_graph))
        sim = Simulator(diagram)
        ctx = sim.get_mutable_context()
        diagram.get_input_port(0).FixValue(ctx, np.full(cube.plant.num_actuators(), 0.3))
        pc = cube.plant.GetMyMutableContextFromRoot(ctx)
        set_equilibrium(cube, pc, "lying" if pivot == "hinge" else "corner")
        if pivot == "ball":
            cube.pivot_joint.set_angular_velocity(pc, [0.2, -0.1, 0.05])
        out = []
        for k in range(1, 31):
            sim.AdvanceTo(0.01 * k)
            out.append(cube.plant.GetPositionsAndVelocities(pc).copy())
        return np.array(out)

    a, b = trajectory(None), trajectory(True)
    assert np.array_equal(a, b)
    assert np.ptp(a[:, -1]) > 1.0  # the wheels did spin up


def test_support_points_are_the_urdfs_with_or_without_geometry():
    from cubli_drake.model.plant import support_points

    spec = load_robot("cubli_eth")
    _, hinge = build_cube_diagram(spec, PlantConfig(pivot="hinge"))
    _, free = build_cube_diagram(spec, PlantConfig(pivot="free"))
    a, b = support_points(hinge), support_points(free)
    assert not hinge.has_scene_graph and len(a) == 8
    # the free plant's own SceneGraph holds the same spheres
    inspector = free.scene_graph.model_inspector()
    frame = free.plant.GetBodyFrameIdOrThrow(free.body.index())
    from pydrake.geometry import Role
    mine = sorted(tuple(inspector.GetPoseInFrame(g).translation()) for g in
                  inspector.GetGeometries(frame, Role.kProximity))
    assert sorted(tuple(s.p_B) for s in a) == mine
    assert [(tuple(s.p_B), s.radius) for s in a] == [(tuple(s.p_B), s.radius) for s in b]
