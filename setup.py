"""Package layout for setuptools (the metadata is in pyproject.toml).

The templates and the example fixtures stay at the top of the repository, where the project's layout
puts them, and ship inside the package: `templates/` as `fixturegen.templates`, `fixtures/` as
`fixturegen.examples` (read with importlib.resources in fixturegen/resources.py).
"""

from setuptools import find_packages, setup

MAPPED = {"fixturegen.templates": "templates", "fixturegen.examples": "fixtures"}

setup(packages=find_packages(include=["fixturegen", "fixturegen.*"]) + sorted(MAPPED), package_dir=MAPPED)
