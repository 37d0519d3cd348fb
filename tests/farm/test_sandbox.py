"""The asset sandbox on the render node: the real render subprocess, real files, links
swapped in after the submission's check (docs/security.md, "What a render may read").

Each test starts the real render child (`python -m tessera.farm.worker.render_child`)
through the worker's RenderRunner with the job's roots, as the worker does.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from tessera.farm.errors import RenderError
from tessera.farm.manager.assets import check_stage, stop_checker
from tessera.farm.worker.confine import landlock_abi
from tessera.farm.worker.render_runner import RenderRunner, child_environment
from tessera.renderer import _core

CAMERA = """
def Camera "Cam"
{
    float focalLength = 35
    float horizontalAperture = 36
    float verticalAperture = 24
    float3 xformOp:translate = (0, 0, 6)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def DistantLight "Sun"
{
    float inputs:intensity = 2
}
"""
OVERRIDES = {"resolution": [16, 12], "samples": 1, "camera": "/Cam"}


def write_vdb(path: Path, value: float = 1.0) -> Path:
    _core.write_vdb(str(path), [("density", np.full((4, 4, 4), value, dtype=np.float32), 0.25, (-0.5, -0.5, -0.5))])
    return path


def write_png(path: Path, rgb: tuple[float, float, float]) -> Path:
    buf = oiio.ImageBuf(oiio.ImageSpec(4, 4, 3, oiio.UINT8))
    oiio.ImageBufAlgo.fill(buf, rgb)
    assert buf.write(str(path)), oiio.geterror()
    return path


def volume_stage(path: Path, file_path: str, *, typed: str = "string") -> Path:
    value = f'"{file_path}"' if typed == "string" else f"@{file_path}@"
    path.write_text(f"""#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 2
)
{CAMERA}
def Volume "Smoke"
{{
    rel field:density = </Smoke/Density>
    def OpenVDBAsset "Density"
    {{
        {typed} filePath = {value}
        token fieldName = "density"
    }}
}}
""")
    return path


@pytest.fixture
def runner():  # type: ignore[no-untyped-def]
    lines: list[str] = []
    r = RenderRunner(lines.append, grace_seconds=5.0, spare=False)
    r.lines = lines  # type: ignore[attr-defined]
    yield r
    r.close()


def job_folders(tmp_path: Path) -> tuple[Path, Path, Path]:
    root, outside, work = tmp_path / "project", tmp_path / "elsewhere", tmp_path / "work"
    root.mkdir()
    outside.mkdir()
    return root, outside, work


def test_a_vdb_named_by_a_string_file_path_outside_the_roots_is_not_read(tmp_path: Path, runner) -> None:  # type: ignore[no-untyped-def]
    """A `string filePath` escapes the submission's dependency check (USD does not see an
    asset path in it); the render child refuses it when it would open it, with the same
    message whether the file exists or not."""
    root, outside, work = job_folders(tmp_path)
    secret = write_vdb(outside / "secret.vdb")
    stage = volume_stage(root / "shot.usda", str(secret))
    check_stage(stage, [root])  # the submission's check lets it through: it sees no asset
    stop_checker()
    runner.open("job", str(stage), OVERRIDES, str(work), roots=[str(root)])
    with pytest.raises(RenderError, match="outside the job's asset roots") as existing:
        runner.render(1, None)
    missing_stage = volume_stage(root / "missing.usda", str(outside / "nothing-here.vdb"))
    runner.open("job2", str(missing_stage), OVERRIDES, str(work), roots=[str(root)])
    with pytest.raises(RenderError) as missing:
        runner.render(1, None)
    # No oracle: the two answers differ only by the name the stage itself wrote.
    assert str(existing.value).replace("secret.vdb", "X") == str(missing.value).replace("nothing-here.vdb", "X")
    assert not list(work.glob("*.exr"))


def test_a_vdb_swapped_for_a_link_between_frames_is_refused(tmp_path: Path, runner) -> None:  # type: ignore[no-untyped-def]
    """A sequence on shared storage, checked at submission: frame 2's file becomes a
    link to a file outside the roots while the job runs. Frame 1 renders, frame 2 is
    refused before the link is followed."""
    root, outside, work = job_folders(tmp_path)
    for frame in (1, 2):
        write_vdb(root / f"smoke.{frame:04d}.vdb")
    write_vdb(outside / "secret.vdb", value=5.0)
    stage = volume_stage(root / "shot.usda", "./smoke.####.vdb", typed="asset")
    check_stage(stage, [root])
    stop_checker()
    runner.open("job", str(stage), OVERRIDES, str(work), roots=[str(root)])
    assert Path(runner.render(1, None).outputs[0]).is_file()
    (root / "smoke.0002.vdb").unlink()
    (root / "smoke.0002.vdb").symlink_to(outside / "secret.vdb")
    with pytest.raises(RenderError, match="outside the job's asset roots") as refused:
        runner.render(2, None)
    assert "secret" not in str(refused.value)  # the link's target is not shown


def test_a_layer_swapped_for_a_link_after_submission_is_not_composed(tmp_path: Path, runner) -> None:  # type: ignore[no-untyped-def]
    root, outside, work = job_folders(tmp_path)
    (root / "layer.usda").write_text(f'#usda 1.0\n{CAMERA}\ndef Sphere "Ball"\n{{\n}}\n')
    (outside / "secret.usda").write_text('#usda 1.0\ndef Xform "SecretPrimName"\n{\n}\n')
    stage = root / "shot.usda"
    stage.write_text('#usda 1.0\n(\n    subLayers = [@./layer.usda@]\n)\n')
    check_stage(stage, [root])
    stop_checker()
    (root / "layer.usda").unlink()
    (root / "layer.usda").symlink_to(outside / "secret.usda")
    with pytest.raises(RenderError, match=r"layer @\./layer\.usda@ is outside the job's asset roots"):
        runner.open("job", str(stage), OVERRIDES, str(work), roots=[str(root)])
    assert not any("SecretPrimName" in line for line in runner.lines)


def test_a_texture_linked_outside_the_roots_is_not_read(tmp_path: Path, runner) -> None:  # type: ignore[no-untyped-def]
    root, outside, work = job_folders(tmp_path)
    write_png(outside / "secret.png", (1.0, 0.0, 0.0))
    (root / "tex.png").symlink_to(outside / "secret.png")
    stage = root / "shot.usda"
    stage.write_text(f"""#usda 1.0
{CAMERA}
def Sphere "Ball" ( prepend apiSchemas = ["MaterialBindingAPI"] )
{{
    rel material:binding = </Looks/Red>
}}
def Scope "Looks"
{{
    def Material "Red"
    {{
        token outputs:surface.connect = </Looks/Red/Surface.outputs:surface>
        def Shader "Surface"
        {{
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor.connect = </Looks/Red/Tex.outputs:rgb>
            token outputs:surface
        }}
        def Shader "Tex"
        {{
            uniform token info:id = "UsdUVTexture"
            asset inputs:file = @./tex.png@
            float3 outputs:rgb
        }}
    }}
}}
""")
    with pytest.raises(RenderError, match="texture of /Looks/Red/Tex is outside the job's asset roots"):
        runner.open("job", str(stage), OVERRIDES, str(work), roots=[str(root)])
        runner.render(1, None)
    assert not any("average color" in line for line in runner.lines)


def test_a_dome_texture_linked_outside_the_roots_is_not_read(tmp_path: Path, runner) -> None:  # type: ignore[no-untyped-def]
    root, outside, work = job_folders(tmp_path)
    write_png(outside / "sky.png", (1.0, 1.0, 1.0))
    (root / "sky.png").symlink_to(outside / "sky.png")
    stage = root / "shot.usda"
    stage.write_text(f"""#usda 1.0
{CAMERA}
def Sphere "Ball" {{ }}
def DomeLight "Sky"
{{
    asset inputs:texture:file = @./sky.png@
}}
""")
    with pytest.raises(RenderError, match="texture:file of /Sky is outside the job's asset roots"):
        runner.open("job", str(stage), OVERRIDES, str(work), roots=[str(root)])
        runner.render(1, None)


def test_a_stage_inside_its_roots_renders_in_the_confined_child(tmp_path: Path, runner) -> None:  # type: ignore[no-untyped-def]
    """Both walls up, the renderer still renders: the stage, a VDB beside it, the EXR in
    the scratch folder; the child says how it is confined."""
    root, _outside, work = job_folders(tmp_path)
    write_vdb(root / "smoke.vdb")
    stage = volume_stage(root / "shot.usda", "./smoke.vdb", typed="asset")
    runner.open("job", str(stage), OVERRIDES, str(work), roots=[str(root)])
    result = runner.render(1, None)
    assert Path(result.outputs[0]).parent == work and Path(result.outputs[0]).stat().st_size > 0
    if landlock_abi()[0]:
        assert runner.confinement.startswith("confined by Landlock"), runner.confinement
    else:
        assert runner.confinement.startswith("not confined by the OS"), runner.confinement
    assert str(tmp_path) not in runner.confinement


CONFINED_READER = """
import json, os, sys
from tessera.farm.worker.confine import confine
root, out, probes = sys.argv[1], sys.argv[2], sys.argv[3:]
done = confine([root], [out])
result = {"abi": done.abi}
for path in probes:
    try:
        with open(path) as f:
            f.read()
        result[path] = "read"
    except OSError as error:
        result[path] = error.errno
try:
    with open(os.path.join(out, "frame.exr"), "w") as f:
        f.write("x")
    result["write-out"] = "ok"
except OSError as error:
    result["write-out"] = error.errno
try:
    open(os.path.join(os.path.dirname(root), "escape.txt"), "w")
    result["write-elsewhere"] = "ok"
except OSError as error:
    result["write-elsewhere"] = error.errno
print(json.dumps(result))
"""


@pytest.mark.skipif(not landlock_abi()[0], reason=f"Landlock unavailable: {landlock_abi()[1]}")
def test_a_confined_child_cannot_read_outside_its_roots(tmp_path: Path) -> None:
    """The second wall on its own (the asset sandbox would refuse these paths first):
    once confined, a process reads its roots and nothing like /etc/hostname, its
    parent's environment or another job's bundle, and writes only its output folder."""
    root, outside, work = job_folders(tmp_path)
    work.mkdir()
    (root / "mine.txt").write_text("ok")
    (outside / "hostname").write_text("render-node-07\n")
    probes = [str(root / "mine.txt"), str(outside / "hostname"), "/etc/hostname", f"/proc/{os.getpid()}/environ"]
    done = subprocess.run([sys.executable, "-c", CONFINED_READER, str(root), str(work), *probes],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["abi"] >= 1
    assert result[str(root / "mine.txt")] == "read"
    for denied in probes[1:]:
        if os.path.exists(denied):
            assert result[denied] == 13, (denied, result)  # EACCES
    assert result["write-out"] == "ok" and result["write-elsewhere"] == 13
    assert not (tmp_path / "escape.txt").exists()


def test_the_render_child_environment_carries_no_secret() -> None:
    env = child_environment({"PATH": "/usr/bin", "TESSERA_TOKEN": "tsr_abc", "PGPASSWORD": "pw", "HOME": "/root",
                             "AWS_SECRET_ACCESS_KEY": "k", "MY_VAR": "has tsr_xyz inside", "OCIO": "/c.ocio"})
    assert env == {"PATH": "/usr/bin", "HOME": "/root", "OCIO": "/c.ocio"}


def test_check_readable_wants_the_path_inside_as_written_and_resolved(tmp_path: Path) -> None:
    from tessera.renderer import sandbox

    root, outside, _work = job_folders(tmp_path)
    (root / "in.png").write_bytes(b"x")
    (root / "link-out.png").symlink_to(outside / "secret.png")
    (outside / "link-in.png").symlink_to(root / "in.png")
    try:
        sandbox.configure(None)
        assert sandbox.check_readable("/etc/hostname") == "/etc/hostname"  # no roots: the CLI
        sandbox.configure([root])
        assert sandbox.check_readable(root / "in.png") == str((root / "in.png").resolve())
        assert sandbox.check_readable(root / "missing.png").endswith("missing.png")  # a missing file inside is fine
        assert sandbox.check_readable(f"{root}/pkg.usdz[tex/a.png]").endswith("pkg.usdz[tex/a.png]")
        for path in (outside / "secret.png", outside / "nothing", root / "link-out.png", outside / "link-in.png",
                     f"{root}/../elsewhere/secret.png", "/etc/hostname", f"{outside}/p.usdz[a.png]"):
            with pytest.raises(sandbox.AssetAccessError, match="outside the job's asset roots") as refused:
                sandbox.check_readable(path, what="texture")
            assert "secret" not in str(refused.value) or "secret" in str(path)  # a link's target is never shown
    finally:
        sandbox.configure(None)
