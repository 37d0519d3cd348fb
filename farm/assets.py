"""Checking that a stage reads files only inside its bundle or the shared roots.

Every layer (sublayers, references, payloads, in every variant) and every asset path
(textures, VDBs) is collected with `UsdUtils.ComputeAllDependencies`, resolved, and must
lie under an allowed root; an unresolved path that is absolute or climbs out with `..`
is refused too (a missing texture inside the bundle is the renderer's warning to give,
not a security matter). The check opens untrusted USD, so the service runs it in a
subprocess (`python -m farm.assets`): a parser crash costs a 4xx, not the service.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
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


def check_stage(stage: Path, roots: list[Path], timeout: float = 120.0) -> dict[str, list[str]]:
    """Raise AssetOutsideRootsError (or BundleError for unreadable USD) unless every file
    the stage depends on lies under one of `roots`."""
    stage = stage.resolve()
    if not any(stage.is_relative_to(r.resolve()) for r in roots):
        raise AssetOutsideRootsError(f"stage {stage} is outside the allowed roots",
                                     detail={"outside": [str(stage)]})
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "farm.assets", str(stage)],
            capture_output=True, text=True, timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        raise BundleError(f"reading the dependencies of {stage.name} took longer than {timeout:g} s") from None
    if proc.returncode != 0 or not proc.stdout.strip():
        tail = proc.stderr.strip().splitlines()[-3:]
        raise BundleError(f"{stage.name} could not be read as USD: {' '.join(tail) or f'exit {proc.returncode}'}")
    report = json.loads(proc.stdout.strip().splitlines()[-1])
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
    # USD prints diagnostics on stderr; only the last stdout line is the report.
    print(json.dumps(dependency_report(sys.argv[1])))
