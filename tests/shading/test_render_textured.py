"""End to end through the core: a texture that holds one colour renders the pixels of the
same colour given as a constant, and a public textured asset renders its texture."""

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from shadingkit import TEXTURE_FORMAT_TESTS, read_texels, write_image

from tessera.renderer import _core
from tessera.renderer.cli.render import texture_statistics
from tessera.renderer.session import RenderOverrides, RenderSession

SCENE = """#usda 1.0
(
    upAxis = "Y"
)
def Camera "Cam"
{
    double3 xformOp:translate = (0.5, 0.5, 2)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    float focalLength = 35
}
def DistantLight "Sun"
{
    float inputs:intensity = 3
    bool inputs:normalize = 1
}
def Material "M"
{
    token outputs:surface.connect = </M/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        float inputs:roughness = 0.6
        DIFFUSE
        token outputs:surface
    }
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @./constant.exr@
        token inputs:wrapS = "repeat"
        token inputs:wrapT = "repeat"
        float2 inputs:st.connect = </M/St.outputs:result>
        float3 outputs:rgb
    }
    def Shader "St"
    {
        uniform token info:id = "UsdPrimvarReader_float2"
        string inputs:varname = "st"
        float2 outputs:result
    }
}
def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding = </M>
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, -1, 0), (2, -1, 0), (2, 2, 0), (-1, 2, 0)]
    float2[] primvars:st = [(0, 0), (3, 0), (3, 3), (0, 3)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
}
"""


def _render(tmp_path: Path, name: str, diffuse: str) -> np.ndarray:
    stage = tmp_path / f"{name}.usda"
    stage.write_text(SCENE.replace("DIFFUSE", diffuse))
    out = tmp_path / f"{name}.exr"
    session = RenderSession(stage, RenderOverrides(resolution=(48, 32), samples=4,
                                                   output_paths=[str(out)]))
    try:
        result = session.render_frame(1.0)
    finally:
        session.close()
    assert not any("Tex" in w for w in result.stats.warnings), result.stats.warnings
    return read_texels(str(out))


def test_a_constant_texture_renders_the_pixels_of_the_constant_input(tmp_path):
    write_image(tmp_path / "constant.exr", np.full((8, 8, 3), 0.375, np.float32), oiio.FLOAT)
    textured = _render(tmp_path, "textured",
                       "color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>")
    constant = _render(tmp_path, "constant", "color3f inputs:diffuseColor = (0.375, 0.375, 0.375)")
    assert textured[..., :3].mean() > 0.1
    # The program path (a filtered lookup of a constant texture) and the constant path
    # agree to float rounding: measured, at most 2 ulp (2.6e-7 relative).
    np.testing.assert_allclose(textured, constant, rtol=1e-6, atol=0)


def test_texture_statistics_count_the_lookups(tmp_path):
    write_image(tmp_path / "constant.exr", np.full((8, 8, 3), 0.375, np.float32), oiio.FLOAT)
    before = _core.texture_stats()["lookups"]
    _render(tmp_path, "textured", "color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>")
    assert _core.texture_stats()["lookups"] > before
    assert "files opened" in texture_statistics() and "hit rate" in texture_statistics()


ASSETS = TEXTURE_FORMAT_TESTS


@pytest.mark.skipif(not ASSETS.is_dir(), reason="the shared public assets are not here")
def test_a_public_asset_renders_its_texture_not_a_flat_colour(tmp_path):
    # usd-wg's PNG 8-bit RGB card: a red-green-blue gradient with text. Its average colour
    # (what Tessera rendered before) has no pixel where red or blue dominates the other
    # that strongly; the magenta frame behind has red and blue alike.
    out = tmp_path / "card.exr"
    session = RenderSession(ASSETS / "png_rgb_8-bit.usda", RenderOverrides(
        resolution=(96, 72), samples=4, output_paths=[str(out)], default_lights=True))
    try:
        result = session.render_frame(1.0)
    finally:
        session.close()
    assert not [w for w in result.stats.warnings if "Looks" in w], result.stats.warnings
    rgb = read_texels(str(out))[..., :3]
    red = (rgb[..., 0] > 3 * rgb[..., 2]) & (rgb[..., 0] > 0.05)
    blue = (rgb[..., 2] > 3 * rgb[..., 0]) & (rgb[..., 2] > 0.05)
    assert red.sum() > 20 and blue.sum() > 20
    # Red on the left of the card, blue on the right, as in the file.
    assert np.nonzero(red)[1].mean() < np.nonzero(blue)[1].mean()
