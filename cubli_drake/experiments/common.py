"""What the experiments share: naming the robot in a Scenario."""

from ..model.robot import RobotSpec, load_robot


def scenario_robot(robot: "str | RobotSpec") -> str:
    """The ``Scenario.robot`` string for a robot id, a path, or a loaded ``RobotSpec``.

    A scenario names its robot by id or path and the builder loads it, so a RobotSpec is
    passed as the spec file it was loaded from; one changed in memory since would be
    silently replaced by the file's, so it is refused.
    """
    if not isinstance(robot, RobotSpec):
        return str(robot)
    if not robot.spec_path:
        raise ValueError(f"robot {robot.name!r}: a RobotSpec not loaded from a file (load_robot) "
                         "cannot be named in a scenario")
    if load_robot(robot.spec_path) != robot:
        raise ValueError(f"robot {robot.name!r}: this RobotSpec differs from its file "
                         f"{robot.spec_path!r}; a scenario loads the robot from the file, so "
                         "write the changed spec to a file and pass its path")
    return robot.spec_path
