"""Checking that a stage reads files only inside its bundle or the shared roots.

Every layer (sublayers, references, payloads, in every variant) and every asset path
(textures, VDBs) is collected with `UsdUtils.ComputeAllDependencies`, resolved, and must
lie under an allowed root; an unresolved path that is absolute or climbs out with `..`
is refused too (a missing texture inside the bundle is the renderer's warning to give,
not a security matter). The check opens untrusted USD, so the service runs it in a
subprocess (`python -m farm.assets`): a parser crash costs a 4xx, not the service. Each
check gets a fresh process, started ahead of need (`prestart_checker`, and again after
each check) so that a submission does not wait for Python and USD to load; the process
reads one stage path on stdin, reports and exits.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path, PurePosixPath

from farm.errors import AssetOutsideRootsError, BundleError


def _outer_file(path: str) -> str:
    """`/b/x.usdz[tex/a.png]` -> `/b/x.usdz` (a file inside a package is as safe as it)."""
    return path.split("[", 1)[0] if "[" in path else path


def dependency_report(stage: str) -> dict[str, list[str]]:
    from pxr import Sdf, UsdUtils

    if Sdf.Layer.FindOrOpen(stage) is None:
        return {"error": [f"{stage} is not a readable USD layer"]}
    layers, assets, unresolved = UsdUtils.ComputeAllDependencies(stage)
    return {
        "layers": sorted({_outer_file(layer.realPath) for layer in layers if layer.realPath}),
        "assets": sorted({_outer_file(str(a)) for a in assets if str(a)}),
        "unresolved": sorted({str(u) for u in unresolved if str(u)}),
    }


def violations(report: dict[str, list[str]], stage: Path, roots: list[Path]) -> list[str]:
    resolved_roots = [r.resolve() for r in roots]

    def inside(p: str) -> bool:
        real = Path(os.path.realpath(p))
        return any(real.is_relative_to(r) for r in resolved_roots)

    bad = [p for p in report.get("layers", []) + report.get("assets", []) if not inside(p)]
    for path in report.get("unresolved", []):
        pure = PurePosixPath(path)
        if pure.is_absolute():
            if not inside(path):
                bad.append(path)
        elif ".." in pure.parts and not inside(str(stage.parent / path)):
            bad.append(path)
    return sorted(set(bad))


class _Checkers:
    """One-shot checker processes, each started (and its USD imported) before it is needed."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._spare: subprocess.Popen[str] | None = None

    @staticmethod
    def _spawn() -> subprocess.Popen[str]:
        return subprocess.Popen([sys.executable, "-m", "farm.assets"], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def prestart(self) -> None:
        with self._lock:
            if self._spare is None or self._spare.poll() is not None:
                self._spare = self._spawn()

    def take(self) -> subprocess.Popen[str]:
        with self._lock:
            proc, self._spare = self._spare, None
        return proc if proc is not None and proc.poll() is None else self._spawn()

    def stop(self) -> None:
        with self._lock:
            proc, self._spare = self._spare, None
        if proc is not None:
            proc.kill()
            proc.communicate()


_checkers = _Checkers()


def prestart_checker() -> None:
    """Start the next dependency checker now (the service does at start)."""
    _checkers.prestart()


def stop_checker() -> None:
    _checkers.stop()


def check_stage(stage: Path, roots: list[Path], timeout: float = 120.0) -> dict[str, list[str]]:
    """Raise AssetOutsideRootsError (or BundleError for unreadable USD) unless every file
    the stage depends on lies under one of `roots`."""
    stage = stage.resolve()
    if not any(stage.is_relative_to(r.resolve()) for r in roots):
        raise AssetOutsideRootsError(f"stage {stage} is outside the allowed roots",
                                     detail={"outside": [str(stage)]})
    proc = _checkers.take()
    try:
        stdout, stderr = proc.communicate(str(stage) + "\n", timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise BundleError(f"reading the dependencies of {stage.name} took longer than {timeout:g} s") from None
    finally:
        _checkers.prestart()  # the next submission's checker loads while this one is judged
    if proc.returncode != 0 or not stdout.strip():
        tail = stderr.strip().splitlines()[-3:]
        raise BundleError(f"{stage.name} could not be read as USD: {' '.join(tail) or f'exit {proc.returncode}'}")
    report = json.loads(stdout.strip().splitlines()[-1])
    if "error" in report:
        raise BundleError("; ".join(report["error"]))
    bad = violations(report, stage, roots)
    if bad:
        shown = ", ".join(bad[:5]) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
        raise AssetOutsideRootsError(
            f"stage {stage.name} references files outside its bundle and the shared roots: {shown}",
            detail={"outside": bad},
        )
    return report


if __name__ == "__main__":
    if len(sys.argv) > 1:
        path = sys.argv[1]
    else:  # started ahead of need: load USD, then wait for the stage path
        import pxr.Sdf
        import pxr.UsdUtils  # noqa: F401

        path = sys.stdin.readline().strip()
        if not path:
            sys.exit(0)  # the service went away before asking
    # USD prints diagnostics on stderr; only the last stdout line is the report.
    print(json.dumps(dependency_report(path)))
