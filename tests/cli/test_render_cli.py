"""`tessera render` end to end: exit codes for each bad input, frame tokens, overrides,
tiles and farm progress lines."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from stagekit import bind, cornell_like, new_stage, quad, render_settings

from tessera.renderer.cli.main import main
from tessera.renderer.errors import ExitCode
from tessera.renderer.output import read_exr

REPO = Path(__file__).resolve().parents[2]


def _write(tmp_path, name="scene.usda", *, settings=True, camera=True, build=cornell_like):
    stage = new_stage(tmp_path / name)
    build(stage)
    if not camera:
        stage.RemovePrim("/Camera")
    if settings:
        render_settings(stage, resolution=(16, 12), samples=2,
                        camera_path="/Camera" if camera else None,
                        products=[("Beauty", "beauty.$F4.exr", [("color", "color", "color4f")])])
    stage.GetRootLayer().Save()
    return tmp_path / name


def run(capsys, *argv):
    code = main(["render", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


# -- bad input ----------------------------------------------------------------------------

def test_a_missing_file_exits_3(capsys, tmp_path):
    code, _, err = run(capsys, tmp_path / "nope.usda")
    assert code == ExitCode.BAD_USD == 3
    assert "nope.usda" in err and "no such file" in err


def test_a_file_that_is_not_usd_exits_3_without_a_traceback(tmp_path):
    bad = tmp_path / "notes.usda"
    bad.write_text("this is not a USD layer\n")
    other = tmp_path / "image.png"
    other.write_bytes(b"\x89PNG\r\n")
    for path in (bad, other):
        proc = subprocess.run([sys.executable, "-m", "tessera.renderer.cli.main", "render", str(path)],
                              capture_output=True, text=True, cwd=REPO)
        assert proc.returncode == 3, proc.stderr
        assert str(path) in proc.stderr
        assert "Traceback" not in proc.stderr


def test_a_missing_camera_path_exits_4_naming_file_and_prim(capsys, tmp_path):
    scene = _write(tmp_path)
    code, _, err = run(capsys, scene, "-c", "/World/NoCam", "-o", tmp_path / "x.exr")
    assert code == ExitCode.SCENE == 4
    assert str(scene) in err and "/World/NoCam" in err and "camera" in err
    assert not (tmp_path / "x.exr").exists()


def test_a_camera_path_to_a_non_camera_exits_4(capsys, tmp_path):
    scene = _write(tmp_path)
    code, _, err = run(capsys, scene, "-c", "/World/Ball")
    assert code == 4 and "not a Camera" in err


def test_a_missing_settings_prim_exits_4(capsys, tmp_path):
    scene = _write(tmp_path)
    code, _, err = run(capsys, scene, "-s", "/Render/Nope")
    assert code == 4 and "/Render/Nope" in err


def test_bad_usage_exits_2(capsys, tmp_path):
    scene = _write(tmp_path)
    assert run(capsys, scene, "--bogus")[0] == ExitCode.USAGE == 2
    assert run(capsys, scene, "--frame-range", "9-1")[0] == 2
    assert run(capsys, scene, "--tile-count", "2", "2")[0] == 2  # no --tile-index
    assert run(capsys, scene, "--tile-count", "2", "2", "--tile-index", "4")[0] == 2
    assert run(capsys, scene, "--samples", "0")[0] == 2
    assert run(capsys, scene, "-o", "a.exr,b.exr")[0] == 2  # two paths, one product


def test_an_unwritable_output_folder_exits_5(capsys, tmp_path):
    scene = _write(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = run(capsys, scene, "-o", blocker / "out.exr")
    assert code == ExitCode.OUTPUT == 5
    assert str(blocker / "out.exr") in err


def _nan_mesh(stage):
    cornell_like(stage)
    bad = quad(stage, "/World/Broken")
    bad.GetPointsAttr().Set([(0, 0, 0), (float("nan"), 1, 0), (1, 1, 0), (0, 1, 0)])


def test_a_mesh_with_nan_points_is_skipped_the_rest_renders_and_the_exit_is_6(capsys, tmp_path):
    scene = _write(tmp_path, build=_nan_mesh)
    out = tmp_path / "partial.exr"
    code, _, err = run(capsys, scene, "-o", out)
    assert code == ExitCode.PARTIAL == 6
    assert "/World/Broken" in err and str(scene) in err and "NaN" in err
    spec, pixels = read_exr(out)
    assert (spec.width, spec.height) == (16, 12) and np.isfinite(pixels).all()


def _unknown_shader(stage):
    cornell_like(stage)
    from tessera.renderer._usd import UsdShade

    material = UsdShade.Material.Define(stage, "/Looks/Custom")
    shader = UsdShade.Shader.Define(stage, "/Looks/Custom/S")
    shader.CreateIdAttr("MyStudioShader")
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    bind(stage.GetPrimAtPath("/World/Ball"), material)


def test_an_unknown_shader_renders_with_the_fallback_and_a_warning(capsys, tmp_path):
    scene = _write(tmp_path, build=_unknown_shader)
    code, _, err = run(capsys, scene, "-o", tmp_path / "out.exr")
    assert code == ExitCode.OK
    assert "warning" in err and "/World/Ball" in err and "MyStudioShader" in err


def test_a_stage_without_geometry_renders_with_a_warning(capsys, tmp_path):
    from tessera.renderer._usd import UsdLux

    scene = _write(tmp_path, build=lambda s: UsdLux.DomeLight.Define(s, "/Dome"), camera=False)
    code, _, err = run(capsys, scene, "-o", tmp_path / "out.exr")
    assert code == 0 and "no renderable geometry" in err
    spec, pixels = read_exr(tmp_path / "out.exr")
    # The dome (white of radiance 1, visible) fills the frame: white in the rendering space
    # too, and 1 is exact in half.
    names = list(spec.channelnames)
    np.testing.assert_array_equal(pixels[..., [names.index(c) for c in "RGB"]], 1.0)


def test_no_camera_uses_a_default_camera_framing_the_scene_with_a_warning(capsys, tmp_path):
    scene = _write(tmp_path, camera=False)
    code, _, err = run(capsys, scene, "-o", tmp_path / "out.exr")
    assert code == 0 and "default camera" in err
    spec, pixels = read_exr(tmp_path / "out.exr")
    alpha = pixels[..., list(spec.channelnames).index("A")]
    assert spec.getattribute("tessera:camera") == "(default camera)"
    # The whole scene is in view and framed: nothing touches the image border, and the
    # covered pixels are centered.
    assert alpha.sum() > 4
    assert alpha[0].max() == alpha[-1].max() == alpha[:, 0].max() == alpha[:, -1].max() == 0
    ys, xs = np.nonzero(alpha)
    assert abs(xs.mean() - 7.5) < 1.5 and abs(ys.mean() - 5.5) < 2.5


def test_interrupting_a_render_exits_130(capsys, tmp_path, monkeypatch):
    import tessera.renderer.cli.render as cli

    monkeypatch.setattr(cli._Progress, "__call__", lambda self, fraction: False)
    scene = _write(tmp_path)
    code, _, err = run(capsys, scene, "-o", tmp_path / "x.exr")
    assert code == ExitCode.INTERRUPTED == 130
    assert "cancelled" in err


# -- frames, outputs, overrides -----------------------------------------------------------

def test_frame_count_and_tokens_name_one_file_per_frame(capsys, tmp_path):
    scene = _write(tmp_path)
    code, _, err = run(capsys, scene, "-f", 3, "-n", 3, "-i", 2, "-o", tmp_path / "a.$F4.exr")
    assert code == 0
    assert sorted(p.name for p in tmp_path.glob("a.*.exr")) == ["a.0003.exr", "a.0005.exr", "a.0007.exr"]
    code, _, _ = run(capsys, scene, "--frame-range", "1-5x2", "-o", tmp_path / "b.<F3>.exr")
    assert sorted(p.name for p in tmp_path.glob("b.*.exr")) == ["b.001.exr", "b.003.exr", "b.005.exr"]
    code, _, _ = run(capsys, scene, "-f", 12, "-o", tmp_path / "c.%04d.exr")
    assert (tmp_path / "c.0012.exr").exists()


def test_the_product_name_from_the_stage_is_used_relative_to_the_working_folder(
        capsys, tmp_path, monkeypatch):
    scene = _write(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert run(capsys, scene, "-f", 2)[0] == 0
    assert (tmp_path / "beauty.0002.exr").exists()


def test_a_comma_list_overrides_several_products_in_order(capsys, tmp_path):
    stage = new_stage(tmp_path / "two.usda")
    cornell_like(stage)
    render_settings(stage, resolution=(8, 8), samples=1, products=[
        ("Color", "color.exr", [("color", "color", "color4h")]),
        ("Data", "data.exr", [("depth", "depth", "float"), ("N", "normal", "normal3f")])])
    stage.GetRootLayer().Save()
    code, _, _ = run(capsys, tmp_path / "two.usda", "-o",
                     f"{tmp_path}/c.$F4.exr,{tmp_path}/d.$F4.exr")
    assert code == 0
    color, _ = read_exr(tmp_path / "c.0001.exr")
    data, _ = read_exr(tmp_path / "d.0001.exr")
    assert set(color.channelnames) == {"R", "G", "B", "A"}
    assert set(data.channelnames) == {"Z", "N.X", "N.Y", "N.Z"}


def test_resolution_samples_and_seed_overrides_reach_the_file(capsys, tmp_path):
    scene = _write(tmp_path)
    out = tmp_path / "o.exr"
    assert run(capsys, scene, "-r", 20, 10, "--samples", 3, "--seed", 9, "-o", out,
               "--compression", "dwaa", "-j", 1, "--max-depth", 2)[0] == 0
    spec, _ = read_exr(out)
    assert spec.getattribute("compression").startswith("dwaa")
    assert spec.getattribute("tessera:maxDepth") == 2
    assert (spec.full_width, spec.full_height) == (20, 10)
    assert spec.getattribute("tessera:samples") == 3
    assert spec.getattribute("tessera:seed") == 9


def test_tile_render_writes_a_tile_with_the_full_display_window(capsys, tmp_path):
    scene = _write(tmp_path)
    code, _, err = run(capsys, scene, "-o", tmp_path / "t.exr", "--tile-count", 2, 3,
                       "--tile-index", 3)
    assert code == 0
    spec, _ = read_exr(tmp_path / "t_tile03.exr")
    # 16 x 12 in 2 x 3 tiles; tile 3 is column 1, row 1: x 8..16, y 4..8.
    assert (spec.x, spec.y, spec.width, spec.height) == (8, 4, 8, 4)
    assert (spec.full_width, spec.full_height) == (16, 12)


def test_alf_progress_lines_are_printed_and_end_at_100(capsys, tmp_path):
    scene = _write(tmp_path)
    code, out, _ = run(capsys, scene, "-n", 2, "--alf-progress", "-o", tmp_path / "a.$F4.exr")
    assert code == 0
    values = [int(line.split()[1].rstrip("%")) for line in out.splitlines()
              if line.startswith("ALF_PROGRESS")]
    assert values and values[-1] == 100
    assert values == sorted(values)
    assert any(v <= 50 for v in values)  # the first of two frames ends half way


def test_a_missing_reference_renders_the_rest_and_exits_6(capsys, tmp_path):
    def build(stage):
        cornell_like(stage)
        stage.DefinePrim("/World/Prop").GetReferences().AddReference(str(tmp_path / "gone.usda"))

    scene = _write(tmp_path, build=build)
    code, _, err = run(capsys, scene, "-o", tmp_path / "out.exr")
    assert code == ExitCode.PARTIAL
    assert "gone.usda" in err and "composition error" in err
    assert (tmp_path / "out.exr").exists()


def test_sigint_stops_a_render_with_exit_130(tmp_path):
    import signal
    import time

    scene = REPO / "examples" / "cornell_box.usda"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tessera.renderer.cli.main", "render", str(scene), "-r", "256", "256",
         "--samples", "4096", "-o", str(tmp_path / "x.exr"), "--alf-progress"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # Wait until the render is under way (the first progress line), then interrupt.
    line = proc.stdout.readline()
    assert line.startswith("ALF_PROGRESS"), line
    started = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert time.monotonic() - started < 60  # stopped early, not after the whole render
    assert not (tmp_path / "x.exr").exists()


def test_the_progress_bar_draws_on_a_terminal(capsys):
    from tessera.renderer.cli.render import _Progress

    bar = _Progress(bar=True, alf=False, label="frame 1 (1/1)")
    assert bar(0.5) is True
    bar.end()
    err = capsys.readouterr().err
    assert err.startswith("\rframe 1 (1/1) [") and " 50%" in err and err.endswith("\n")
    assert err.count("#") == 15


def test_several_frames_into_one_untokened_path_are_warned_about(capsys, tmp_path):
    scene = _write(tmp_path)
    code, _, err = run(capsys, scene, "-n", 2, "-o", tmp_path / "same.exr")
    assert code == 0 and "no frame token" in err


def test_a_non_exr_product_path_is_refused_before_rendering(capsys, tmp_path):
    scene = _write(tmp_path)
    code, _, err = run(capsys, scene, "-o", tmp_path / "beauty.png")
    assert code == ExitCode.OUTPUT and "OpenEXR" in err and "--preview" in err
    assert not (tmp_path / "beauty.png").exists()


def test_a_usda_syntax_error_is_reported_with_its_line_and_column(capsys, tmp_path):
    bad = tmp_path / "typo.usda"
    bad.write_text('#usda 1.0\ndef Xform "A" { float a = 1 float b = 2 }\n')
    code, _, err = run(capsys, bad)
    assert code == ExitCode.BAD_USD
    assert f"{bad}:2:" in err and "Expected }" in err


def test_preview_display_and_view_can_be_chosen(capsys, tmp_path):
    import OpenImageIO as oiio
    from previewkit import assert_preview_equals, un_tone_mapped

    scene = _write(tmp_path)
    code, _, err = run(capsys, scene, "-o", tmp_path / "o.exr", "--preview", tmp_path / "p.png",
                       "--view", "Un-tone-mapped")
    assert code == 0, err
    spec, exr = read_exr(tmp_path / "o.exr")  # float: the values the preview was made from
    names = list(spec.channelnames)
    acescg = np.stack([exr[..., names.index(c)] for c in "RGB"], axis=-1).astype(np.float64)
    assert acescg.max() > 0.1
    assert_preview_equals(oiio.ImageBuf(str(tmp_path / "p.png")).get_pixels(oiio.UINT8), un_tone_mapped(acescg))
    assert oiio.ImageBuf(str(tmp_path / "p.png")).spec().getattribute("tessera:view") == "Un-tone-mapped"
    code, _, err = run(capsys, scene, "--preview", tmp_path / "q.png", "--view", "Nope")
    assert code == ExitCode.USAGE and "Un-tone-mapped" in err


def test_the_showcase_example_renders_cleanly_and_its_second_frame_only_moves_the_block(
        capsys, tmp_path):
    from tessera.renderer.session import RenderOverrides, RenderSession

    scene = REPO / "examples" / "showcase.usda"
    code, _, err = run(capsys, scene, "-r", 48, 27, "--samples", 2, "-o",
                       f"{tmp_path}/b.$F4.exr,{tmp_path}/d.$F4.exr")
    assert code == 0 and "warning" not in err, err
    spec, _ = read_exr(tmp_path / "d.0001.exr")
    assert {"Z", "N.X", "P.X", "albedo.R", "primId", "instanceId"} <= set(spec.channelnames)
    with RenderSession(scene, RenderOverrides(resolution=(16, 9), samples=1, output_paths=[
            str(tmp_path / "s.$F4.exr"), str(tmp_path / "t.$F4.exr")])) as session:
        session.render_frame(1)
        second = session.render_frame(2)
    assert not second.stats.rebuilt
    assert (second.stats.instances_moved, second.stats.meshes_refit) == (1, 0)


def test_dry_run_prints_the_plan_and_writes_nothing(capsys, tmp_path):
    scene = _write(tmp_path)
    code, out, _ = run(capsys, scene, "--dry-run", "-f", 5, "-n", 2, "-o", tmp_path / "r.$F4.exr")
    assert code == 0
    assert "/Render/Beauty: 16x12" in out and "color: color (color) -> R,G,B,A float" in out
    assert f"frame 5: {tmp_path}/r.0005.exr" in out and f"frame 6: {tmp_path}/r.0006.exr" in out
    assert not list(tmp_path.glob("r.*.exr"))


def test_session_per_render_overrides_and_product_names(tmp_path):
    """The farm's warm sessions change samples/seed/output paths between renders, and list
    the products' names; other overrides need a new session."""
    from tessera.renderer.errors import UsageError
    from tessera.renderer.session import RenderSession

    stage = Path(__file__).resolve().parents[2] / "examples" / "cornell_box.usda"
    with RenderSession(stage) as session:
        names = session.product_names()
        assert names and all(isinstance(n, str) for n in names)
        session.set_overrides(samples=2, seed=3, output_paths=[str(tmp_path / "a.$F4.exr")])
        assert session.overrides.samples == 2 and session.overrides.seed == 3
        with pytest.raises(UsageError, match="camera"):
            session.set_overrides(camera="/Other")
        with pytest.raises(UsageError):
            session.set_overrides(samples=0)
        assert session.overrides.samples == 2  # the refused change left it as it was
