"""cubli-drake: simulate, control and analyse reaction-wheel cube robots on Drake.

The pieces a user starts from::

    from cubli_drake import load_robot, PlantConfig, add_cube_plant, linearize
"""

__version__ = "0.1.0"

from .robots import RobotSpec, RobotSpecError, load_robot  # noqa: E402,F401
from .plant import (  # noqa: E402,F401
    CubePlant,
    PlantConfig,
    PlantConfigError,
    add_cube_plant,
    build_cube_diagram,
    equilibrium_state,
    mass_properties,
    set_equilibrium,
)
from .analysis import Linearization, linearize  # noqa: E402,F401
