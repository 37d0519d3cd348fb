"""Tessera is one installable distribution: a wheel built from this checkout gives a working
`tessera` outside the checkout, and the project imports itself only as `tessera.*`."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FOLDERS = ("renderer", "farm", "service")  # the import packages tessera.renderer, ...


def _python_files() -> list[Path]:
    roots = [REPO / name for name in (*FOLDERS, "tests", "bench", "scripts")]
    return sorted(f for root in roots for f in root.rglob("*.py"))


def test_project_modules_are_imported_as_tessera() -> None:
    """A bare `import renderer` would find another distribution's module, or nothing."""
    bare = []
    for path in _python_files():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            bare += [f"{path.relative_to(REPO)}:{node.lineno}: {n}" for n in names if n.split(".")[0] in FOLDERS]
    assert not bare, "import these through tessera.:\n" + "\n".join(bare)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel `pip wheel .` builds (the C++ core included: several minutes on 2 cores)."""
    out = tmp_path_factory.mktemp("wheel")
    env = dict(os.environ, CCACHE_BASEDIR=str(REPO))
    if Path("/usr/bin/cmake").exists():
        # Debian's cmake (make render installs it), not a version-manager shim that
        # scikit-build-core's short probe timeout can miss on a loaded machine.
        env.setdefault("CMAKE_EXECUTABLE", "/usr/bin/cmake")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-build-isolation", "--no-deps", "-w", str(out), str(REPO),
         "--config-settings=build-dir=" + str(out / "build")],
        capture_output=True, text=True, timeout=1500, env=env,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (built,) = out.glob("tessera-*.whl")
    return built


# Building the wheel compiles the core twice with LTO: minutes, more on a loaded machine.
@pytest.mark.slow
@pytest.mark.timeout(2400)
def test_wheel_holds_one_tessera_package_without_sources(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert top == {"tessera", wheel.name.split("-")[0] + "-" + wheel.name.split("-")[1] + ".dist-info"}
    for package in ("renderer", "farm", "service"):
        assert f"tessera/{package}/__init__.py" in names
    assert any(n.startswith("tessera/renderer/_core_avx512") and n.endswith(".so") for n in names)
    assert any(n.startswith("tessera/renderer/_core_baseline") and n.endswith(".so") for n in names)
    assert "tessera/schemas/tessera/plugInfo.json" in names
    for page in ("index.html", "dashboard.js", "dashboard.css"):
        assert f"tessera/service/dashboard/{page}" in names
    assert not [n for n in names if n.endswith((".cpp", ".h"))], "C++ sources belong to the sdist only"


@pytest.mark.slow
@pytest.mark.timeout(2400)
def test_installed_wheel_renders_outside_the_checkout(wheel: Path, tmp_path: Path) -> None:
    """Installed apart from the checkout (its dependencies from this venv), `tessera render`
    renders the example scene and `tessera --version` names the wheel's version."""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)],
                   check=True, capture_output=True, timeout=300)
    # Only the installed copy: the venv's own `tessera` links (to this checkout) come later
    # on sys.path, and the working folder is outside the checkout.
    env = dict(os.environ, PYTHONPATH=str(target))
    run = [sys.executable, "-c", "import sys; from tessera.renderer.cli.main import main; sys.exit(main())"]
    where = subprocess.run([sys.executable, "-c", "import tessera.renderer._core as c; print(c.__file__)"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, check=True)
    assert where.stdout.strip().startswith(str(target))
    version = subprocess.run([*run, "--version"], cwd=tmp_path, env=env, capture_output=True, text=True, check=True)
    assert version.stdout.strip() == "tessera " + wheel.name.split("-")[1]
    out = tmp_path / "frame.exr"
    proc = subprocess.run([*run, "render", str(REPO / "examples" / "cornell_box.usda"), "-o", str(out),
                           "-r", "32", "32", "--samples", "4", "-q"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert out.stat().st_size > 0
