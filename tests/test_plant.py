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
