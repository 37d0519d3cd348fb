"""The dashboard's frame previews are the renderer's own previews (renderer/output.py):
the same pixels as `tessera render --preview` writes for the same render."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from tessera.farm.manager.assembly import write_preview

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "cornell_box.usda"


def _png(path: Path) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    return buf.get_pixels(oiio.UINT8).astype(np.int16)


def _render(tmp_path: Path) -> tuple[Path, Path]:
    exr, png = tmp_path / "frame.exr", tmp_path / "cli.png"
    subprocess.run([sys.executable, "-m", "tessera.renderer.cli.main", "render", str(EXAMPLE), "-r", "48", "48",
                    "--samples", "4", "-j", "1", "-o", str(exr), "--preview", str(png), "-q"],
                   check=True, timeout=300)
    return exr, png


def test_farm_preview_matches_the_cli_preview_of_the_same_exr(tmp_path: Path) -> None:
    # The example's EXR mixes half color (color4h) with float depth, normals and
    # positions: the old preview copied channels out of that buffer (green noise) and
    # converted "linear" to sRGB instead of the file's ACEScg through the OCIO view.
    exr, cli_png = _render(tmp_path)
    farm_png = tmp_path / "farm.png"
    write_preview(exr, farm_png)
    cli, farm = _png(cli_png), _png(farm_png)
    assert cli.shape == farm.shape == (48, 48, 3)
    # The CLI quantises the float render; the farm reads the color4h file. A half has an
    # 11-bit significand (relative error <= 2^-11), which moves an 8-bit display value by
    # at most one level after the view transform, and only where it sits on a rounding edge.
    difference = np.abs(cli - farm)
    assert difference.max() <= 1
    assert (difference > 0).mean() < 0.05
    assert farm.mean() > 5  # not black


def test_large_frame_previews_are_box_filtered_in_scene_linear(tmp_path: Path) -> None:
    exr, cli_png = _render(tmp_path)
    small = tmp_path / "small.png"
    write_preview(exr, small, max_size=24)
    assert _png(small).shape == (24, 24, 3)
    # Box-filtering the linear frame then viewing it is close to the view of the full
    # preview averaged (the view is smooth over a 2x2 block of a noisy render, not linear).
    full = _png(cli_png).astype(float).reshape(24, 2, 24, 2, 3).mean(axis=(1, 3))
    assert np.abs(_png(small) - full).mean() < 12


def test_the_color_space_comes_from_the_file_and_survives_a_config_the_server_lacks() -> None:
    from tessera.renderer.output import exr_color_manager

    spec = oiio.ImageSpec(4, 4, 4, oiio.TypeHalf)
    spec.attribute("tessera:ocioConfig", "ocio://cg-config-latest")
    spec.attribute("tessera:colorSpace", "Linear Rec.709 (sRGB)")
    assert exr_color_manager(spec).rendering_space == "Linear Rec.709 (sRGB)"
    # A studio config path that exists only on the render nodes: the config in use, with
    # the file's interop ID.
    spec.attribute("tessera:ocioConfig", "/studio/nowhere/config.ocio")
    spec.attribute("tessera:colorSpace", "studio_linear")
    spec.attribute("oiio:ColorSpace", "lin_ap1_scene")
    assert exr_color_manager(spec).rendering_space == "ACEScg"
