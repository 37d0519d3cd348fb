"""Print the project's runtime and test requirements from pyproject.toml, one per line.

The Makefile installs these into the development venv without building a wheel.
"""

import sys
import tomllib
from pathlib import Path

project = tomllib.loads(Path(__file__).resolve().parents[1].joinpath("pyproject.toml").read_text())[
    "project"
]
extras = sys.argv[1:] or ["test"]
requirements = list(project["dependencies"])
for extra in extras:
    requirements += project["optional-dependencies"][extra]
print("\n".join(requirements))
