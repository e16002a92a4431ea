"""Robot specs and URDFs: bad input raises an error naming the field and the value."""

import re
import shutil
from pathlib import Path

import pytest

from cubli_drake.model.plant import (
    PlantConfig,
    PlantConfigError,
    build_cube_diagram,
    default_multibody_config,
    mass_properties,
)
from cubli_drake.model.robot import ROBOT_IDS, RobotSpecError, load_robot, models_dir


@pytest.mark.parametrize("robot", ROBOT_IDS)
def test_shipped_robots_load(robot):
    spec = load_robot(robot)
    assert spec.name == robot
    assert spec.urdf_path.exists()
    assert len(spec.wheel_joints) == (1 if robot == "cube1d" else 3)


def copy_robot(tmp_path, robot="cubli_usp"):
    """A user's own robot: the shipped files copied to a folder of theirs."""
    src = models_dir()
    for name in (f"{robot}.urdf", f"{robot}.yaml"):
        shutil.copy(src / name, tmp_path / name)
    return tmp_path / f"{robot}.urdf", tmp_path / f"{robot}.yaml"


def edit(path: Path, old: str, new: str, count: int = 1):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, count))


def test_user_robot_by_spec_or_urdf_path(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    edit(urdf, '<mass value="0.4"/>', '<mass value="0.5"/>')
    for handle in (str(spec), str(urdf)):
        assert mass_properties(load_robot(handle)).mass == pytest.approx(0.5 + 3 * 0.15)
    diagram, cube = build_cube_diagram(load_robot(str(urdf)), PlantConfig(pivot="ball"))
    assert cube.plant.num_actuators() == 3


def test_unknown_robot_id():
    with pytest.raises(RobotSpecError, match=r"unknown robot id 'cubli_nasa'.*cube1d"):
        load_robot("cubli_nasa")


def test_missing_urdf_path(tmp_path):
    with pytest.raises(RobotSpecError, match=r"does not exist"):
        load_robot(str(tmp_path / "nowhere.urdf"))


def test_urdf_without_spec(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    spec.unlink()
    with pytest.raises(RobotSpecError, match=r"has no spec beside it"):
        load_robot(str(urdf))


def test_urdf_that_does_not_parse(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    edit(urdf, "</robot>", "</robt>")
    with pytest.raises(RobotSpecError, match=r"does not parse"):
        load_robot(str(spec))


@pytest.mark.parametrize("value", ["0", "-0.2"])
def test_non_positive_mass(tmp_path, value):
    urdf, spec = copy_robot(tmp_path)
    edit(urdf, '<mass value="0.15"/>', f'<mass value="{value}"/>')
    with pytest.raises(RobotSpecError, match=rf"link 'wheel_1' mass {float(value)!r} must be positive"):
        load_robot(str(spec))


def test_non_physical_inertia_is_refused(tmp_path):
    """Paper 003 Table 1's wheel, as printed: I_xx 1.25e-4 > I_yy + I_zz = 8.0e-5."""
    urdf, spec = copy_robot(tmp_path)
    edit(urdf, 'iyy="6.28125e-05" izz="6.28125e-05"', 'iyy="4e-05" izz="4e-05"')
    with pytest.raises(RobotSpecError, match=r"link 'wheel_1'.*triangle inequality"):
        load_robot(str(spec))


def test_not_positive_definite_inertia(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    edit(urdf, 'ixx="0.002"', 'ixx="-0.002"')
    with pytest.raises(RobotSpecError, match=r"link 'body'.*not positive definite"):
        load_robot(str(spec))


def test_missing_wheel_joint(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    edit(spec, "wheel_joints: [wheel_1_joint,", "wheel_joints: [wheel_9_joint,")
    with pytest.raises(RobotSpecError, match=r"wheel joint 'wheel_9_joint' is missing"):
        load_robot(str(spec))


def test_missing_actuator(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    text = urdf.read_text()
    urdf.write_text(re.sub(r'<transmission type="SimpleTransmission" name="wheel_2_transmission">.*?</transmission>', "", text, flags=re.S))
    with pytest.raises(RobotSpecError, match=r"actuator 'wheel_2_motor' for joint 'wheel_2_joint' is missing"):
        load_robot(str(spec))


def test_zero_effort_limit_would_drop_the_actuator(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    edit(urdf, 'effort="0.5"', 'effort="0"')
    with pytest.raises(RobotSpecError, match=r"effort='0' must be positive"):
        load_robot(str(spec))


def test_typo_in_spec_key_names_the_key(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    edit(spec, "cube_side:", "cube_sid:")
    with pytest.raises(RobotSpecError, match=r"cube_sid"):
        load_robot(str(spec))


def test_negative_spec_value_names_field_and_value(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    edit(spec, "coulomb: 2.46e-3", "coulomb: -2.46e-3")
    with pytest.raises(RobotSpecError, match=r"wheel_friction.coulomb must be non-negative.*-0.00246"):
        load_robot(str(spec))


def test_imu_outside_the_body(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    edit(spec, "xyz: [0.075, 0.075, 0.145]", "xyz: [0.075, 0.075, 0.3]")
    with pytest.raises(RobotSpecError, match=r"imus\[0\] \(imu\)\.xyz \[0.075, 0.075, 0.3\] lies outside"):
        load_robot(str(spec))


def test_bad_motor_model(tmp_path):
    urdf, spec = copy_robot(tmp_path)
    edit(spec, "model: torque", "model: pwm")
    with pytest.raises(RobotSpecError, match=r"motor.model must be 'voltage' or 'torque', got 'pwm'"):
        load_robot(str(spec))


@pytest.mark.parametrize("config, pattern", [
    (PlantConfig(pivot="wall"), r"pivot: 'wall' is not one of hinge, ball, free"),
    (PlantConfig.of(time_step=-1e-3), r"multibody\.time_step: -0.001 must be >= 0"),
    (PlantConfig(ground_static_friction=-1.0), r"ground_static_friction: -1.0"),
    (PlantConfig(point_stiffness=0.0), r"point_stiffness: 0.0"),
], ids=["pivot", "time_step", "ground_static_friction", "point_stiffness"])
def test_bad_plant_config(config, pattern):
    with pytest.raises(PlantConfigError, match=pattern):
        build_cube_diagram(load_robot("cube1d"), config)


def test_bad_contact_approximation_is_named():
    multibody = default_multibody_config()
    multibody.discrete_contact_approximation = "bogus"
    with pytest.raises(PlantConfigError, match=r"bogus"):
        build_cube_diagram(load_robot("cube1d"), PlantConfig(multibody=multibody))


def test_load_robot_hands_out_a_fresh_copy_and_the_plant_takes_a_spec():
    """Changing a loaded spec changes nothing for the next caller; the plant and the
    mass properties take the loaded spec, not its name."""
    spec = load_robot("cubli_usp")
    spec.encoder.counts_per_rev = 4096
    spec.imus.clear()
    again = load_robot("cubli_usp")
    assert again.encoder.counts_per_rev == 48 and len(again.imus) == 1
    with pytest.raises(TypeError, match="RobotSpec is already loaded"):
        load_robot(again)
    with pytest.raises(TypeError, match=r"spec must be a RobotSpec.*'cubli_usp'"):
        build_cube_diagram("cubli_usp", PlantConfig(pivot="ball"))
