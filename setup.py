"""Packaging: everything is in pyproject.toml except the package list.

The models (models/*.xml) and shipped scenarios (scenarios/*.yaml) stay at the top of the
checkout, where the README's commands name them, and are installed as package data of
``mambo_sim.models`` and ``mambo_sim.scenarios`` by mapping those packages onto the two
folders (no copy in the source tree); mambo_sim.resources finds them in either place.
"""

from setuptools import find_packages, setup

DATA_PACKAGES = {"mambo_sim.models": "models", "mambo_sim.scenarios": "scenarios"}

setup(
    packages=find_packages(include=["mambo_sim", "mambo_sim.*", "controllers", "controllers.*"])
    + list(DATA_PACKAGES),
    package_dir=DATA_PACKAGES,
    package_data={
        "mambo_sim": ["py.typed"],
        "mambo_sim.models": ["*.xml", "*.md", "*.png"],
        "mambo_sim.scenarios": ["*.yaml"],
    },
)
