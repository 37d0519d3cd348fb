"""Print the project's build, runtime and test requirements from pyproject.toml, one per
line. The Makefile installs these into the development venv without building a wheel
(the C++ core is built by CMake directly, so nanobind must be in the venv).
"""

import sys
import tomllib
from pathlib import Path

pyproject = tomllib.loads(Path(__file__).resolve().parents[1].joinpath("pyproject.toml").read_text())
project = pyproject["project"]
extras = sys.argv[1:] or ["test"]
requirements = list(pyproject["build-system"]["requires"]) + list(project["dependencies"])
for extra in extras:
    requirements += project["optional-dependencies"][extra]
print("\n".join(requirements))
