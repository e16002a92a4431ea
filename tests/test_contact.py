"""The free pivot: hybrid contact with the ground (face, edge, corner, flight).  The drops
are Scenarios through the one builder and run function (cubli_drake.experiments.drop);
the rest probe the plant itself."""

import math

import numpy as np
import pytest
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.analysis import Simulator

from cubli_drake.experiments.drop import drop_scenario, random_orientation, simulate_drop
from cubli_drake.model import physics
from cubli_drake.model.plant import PlantConfig, build_cube_diagram, set_equilibrium, support_points
from cubli_drake.model.robot import load_robot
from cubli_drake.model.rotations import quat_to_rotation
from cubli_drake.scenario.builder import build

ROBOTS = ["cube1d", "cubli_usp", "cubli_eth"]


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_drop_from_30cm_comes_to_rest_on_a_face(robot, seed):
    r = simulate_drop(robot, height=0.30, seed=seed, duration=3.0)
    assert r.nan_free
    assert r.rest_face_angle_deg < 0.5, r.summary()
    assert r.final_speed < 1e-3, r.summary()
    # Energy never grows by more than 1 % (it only dissipates on impact).
    assert r.energy_max <= 1.01 * r.energy_initial
    assert r.energy_final < 0.5 * r.energy_initial
    # At rest the weight sinks far less than 1 mm.
    assert -r.lowest[-1] < 1e-3 * 0.1
    # Point contact is detected at the start of a step, so an impact can sink by up to
    # one step of travel, v h (2.4 mm at 2.43 m/s and 1 ms); see docs/architecture.md.
    v_impact = math.sqrt(2 * 9.81 * 0.30)
    assert r.max_penetration_mm < (v_impact * r.time_step + 1e-4) * 1e3


@pytest.mark.parametrize("robot", ROBOTS)
def test_drop_penetration_under_1mm_at_quarter_millisecond(robot):
    r = simulate_drop(robot, height=0.30, seed=0, duration=1.0,
                      config=PlantConfig.of("free", time_step=2.5e-4))
    assert r.nan_free
    assert r.max_penetration_mm < 1.0
    assert r.energy_max <= 1.01 * r.energy_initial


def test_drop_starts_at_rest_with_its_lowest_point_at_the_height():
    """The builder's drop pose (initial.orientation, initial.height): the given rotation,
    at rest, its lowest collision point exactly ``height`` above the floor."""
    q = random_orientation(4)
    sd = build(drop_scenario("cubli_usp", height=0.2, quaternion_wxyz=-2.0 * q), logs=("plant_state",))
    plant = sd.cube.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx, sd.initial_state)
    assert physics.lowest_point_height(sd.cube, ctx) == pytest.approx(0.2, abs=1e-12)
    np.testing.assert_allclose(physics.body_pose(sd.cube, ctx).rotation().matrix(), quat_to_rotation(q),
                               atol=1e-12)
    assert np.all(plant.GetVelocities(ctx) == 0.0)


def test_bad_drops_are_named():
    with pytest.raises(ValueError, match="needs the 'free' pivot"):
        drop_scenario("cube1d", config=PlantConfig.of("hinge"))
    with pytest.raises(ValueError, match="height: -0.1 must be a non-negative"):
        drop_scenario("cube1d", height=-0.1)
    with pytest.raises(ValueError, match="duration: 0.0 must be positive"):
        drop_scenario("cube1d", duration=0.0)


def _free_sim(robot, equilibrium, time_step=1e-3):
    diagram, cube = build_cube_diagram(load_robot(robot), PlantConfig.of("free", time_step=time_step))
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    diagram.get_input_port(0).FixValue(ctx, np.zeros(cube.plant.num_actuators()))
    pc = cube.plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, equilibrium)
    return sim, cube, pc


@pytest.mark.parametrize("robot", ROBOTS)
def test_lying_on_a_face_is_at_rest(robot):
    sim, cube, pc = _free_sim(robot, "lying")
    X0 = physics.body_pose(cube, pc)
    sim.AdvanceTo(1.0)
    X1 = physics.body_pose(cube, pc)
    assert np.linalg.norm(X1.translation() - X0.translation()) < 1e-4
    assert physics.face_down(cube, pc) == ("-z", pytest.approx(0.0, abs=1e-4))


@pytest.mark.parametrize("equilibrium", ["edge", "corner"])
def test_balance_points_are_equilibria_of_the_contact_plant(equilibrium):
    """Unstable, but balanced: untouched, the line from the support sphere to the centre
    of mass stays vertical (within 0.05 deg) for 0.3 s, while e^(8 t) amplifies any
    imbalance."""
    sim, cube, pc = _free_sim("cubli_usp", equilibrium)
    support = support_points(cube)
    s0 = min(support, key=lambda s: np.linalg.norm(s.p_B))  # the sphere at corner O

    def lean():
        X = physics.body_pose(cube, pc)
        com = cube.plant.CalcCenterOfMassPositionInWorld(pc, [cube.model])
        d = com - X.multiply(s0.p_B)
        if equilibrium == "edge":  # only the lean across the edge (world y-z plane)
            d[0] = 0.0
        return math.acos(d[2] / np.linalg.norm(d))

    assert lean() < 1e-9
    sim.AdvanceTo(0.3)
    assert lean() < math.radians(0.05)


def test_rocks_from_edge_onto_a_face():
    sim, cube, pc = _free_sim("cubli_usp", "edge")
    nudge = SpatialVelocity(w=[0.3, 0.0, 0.0], v=[0.0, 0.0, 0.0])
    cube.plant.SetFreeBodySpatialVelocity(pc, cube.body, nudge)
    sim.AdvanceTo(3.0)
    face, angle = physics.face_down(cube, pc)
    assert face in ("-y", "-z") and angle < math.radians(0.5)


def test_leaves_the_ground_and_lands():
    """A vertical launch at 1.5 m/s: ballistic flight (apex v^2 / 2g), then rest."""
    sim, cube, pc = _free_sim("cubli_eth", "lying")
    cube.plant.SetFreeBodySpatialVelocity(pc, cube.body, SpatialVelocity(w=[0, 0, 0], v=[0, 0, 1.5]))
    z0 = cube.plant.CalcCenterOfMassPositionInWorld(pc, [cube.model])[2]
    apex = 0.0
    for t in np.arange(0.01, 1.5, 0.01):
        sim.AdvanceTo(t)
        z = cube.plant.CalcCenterOfMassPositionInWorld(pc, [cube.model])[2]
        apex = max(apex, z - z0)
    assert apex == pytest.approx(1.5**2 / (2 * 9.81), rel=0.02)
    assert physics.lowest_point_height(cube, pc) > -1e-4
