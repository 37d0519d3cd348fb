"""Install the source tree into a venv as the `tessera` package, the way `pip install -e .`
would, minus the wheel build (the Makefile builds the C++ core with an incremental CMake).

The wheel maps the top-level folders into one import package (pyproject.toml,
[tool.scikit-build] wheel.packages): renderer/ is `tessera.renderer`, farm/ is
`tessera.farm`, service/ is `tessera.service`, schemas/ is `tessera.schemas`. Here the
same layout is made of symlinks in the venv's site-packages, with a dist-info that gives
`importlib.metadata` the version (from git tags, as the wheel's) and the console script.
Re-run on every `make`: the version moves with each commit.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# import package under tessera/ -> folder of the checkout (the same table as pyproject.toml)
PACKAGES = {"renderer": "renderer", "farm": "farm", "service": "service", "schemas": "schemas"}


def checkout_version() -> str:
    """The version setuptools-scm gives this checkout (what a wheel built here would say)."""
    try:
        from setuptools_scm import get_version

        return get_version(root=str(REPO), fallback_version="0.1.0")
    except (ImportError, LookupError, subprocess.CalledProcessError):
        return "0.1.0"


def install(venv: Path) -> None:
    purelib = Path(sysconfig.get_paths(vars={"base": str(venv), "platbase": str(venv)})["purelib"])
    purelib.mkdir(parents=True, exist_ok=True)
    (purelib / "tessera-dev.pth").unlink(missing_ok=True)  # the old layout put the checkout on sys.path

    package = purelib / "tessera"
    package.mkdir(exist_ok=True)
    for name, folder in PACKAGES.items():
        link = package / name
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(REPO / folder, target_is_directory=True)

    version = checkout_version()
    for old in purelib.glob("tessera-*.dist-info"):
        shutil.rmtree(old)
    dist_info = purelib / f"tessera-{version}.dist-info"
    dist_info.mkdir()
    (dist_info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: tessera\nVersion: {version}\n")
    (dist_info / "entry_points.txt").write_text("[console_scripts]\ntessera = tessera.renderer.cli.main:main\n")
    (dist_info / "INSTALLER").write_text("tessera-dev\n")
    (dist_info / "direct_url.json").write_text(f'{{"url": "{REPO.as_uri()}", "dir_info": {{"editable": true}}}}\n')

    script = venv / "bin" / "tessera"
    script.write_text(
        f"#!{venv / 'bin' / 'python'}\n"
        "import sys\n"
        "from tessera.renderer.cli.main import main\n"
        "sys.exit(main())\n"
    )
    script.chmod(0o755)


if __name__ == "__main__":
    install(Path(sys.argv[1]).resolve())
