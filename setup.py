"""Package discovery for setuptools; the project's metadata is in pyproject.toml.

Every package under ``cubli_drake/`` is found here, so a new subpackage needs no list to
be kept up to date. The robot models (``urdf/``) and the shipped scenarios
(``diagrams/``) stay at the top of the repository, where a checkout uses them. An
install puts them in the data packages ``cubli_drake.models`` and
``cubli_drake.diagrams``, which ``models_dir()`` and ``diagrams_dir()`` find.
"""

from setuptools import find_packages, setup

DATA_PACKAGES = {"cubli_drake.models": "urdf", "cubli_drake.diagrams": "diagrams"}

setup(
    packages=find_packages(include=["cubli_drake", "cubli_drake.*"]) + list(DATA_PACKAGES),
    package_dir=DATA_PACKAGES,
    package_data={"cubli_drake.models": ["*.urdf", "*.yaml", "package.xml"],
                  "cubli_drake.diagrams": ["*.yaml"]},
)
