"""cubli-drake: simulate, control and analyse reaction-wheel cube robots on Drake.

The pieces a user starts from::

    from cubli_drake import load_scenario, build, run           # a scenario, its diagram, a run
    from cubli_drake import load_robot, PlantConfig, add_cube_plant, linearize

The package is layered, each layer importing only those below it: ``model`` (robot,
plant, rotations, linearization, reduced models) < ``laws`` (each discrete block once) <
``systems`` (LeafSystem and board adapters) < ``station`` (the hardware Diagram) <
``control`` (designs, controller and estimator kinds) < ``viz`` < ``scenario`` (schema,
builder, run) < ``analysis`` < ``experiments`` < ``cli``.
"""

__version__ = "0.1.0"

from .model.robot import RobotSpec, RobotSpecError, load_robot  # noqa: E402,F401
from .model.plant import (  # noqa: E402,F401
    CubePlant,
    PlantConfig,
    PlantConfigError,
    add_cube_plant,
    build_cube_diagram,
    equilibrium_state,
    mass_properties,
    set_equilibrium,
)
from .model.linear import Linearization, linearize  # noqa: E402,F401
from .scenario.schema import Scenario, ScenarioError, load_scenario  # noqa: E402,F401
from .scenario.builder import build  # noqa: E402,F401
from .scenario.run import run  # noqa: E402,F401
