"""Real renders through RenderSession, read back with OpenImageIO (needs the core)."""

import json

import numpy as np
import OpenImageIO as oiio
import pytest
from previewkit import assert_preview_equals, default_view, un_tone_mapped
from scipy import stats
from stagekit import bind, cornell_like, new_stage, preview_material, render_settings

from tessera.renderer.output import read_exr
from tessera.renderer.session import RenderOverrides, RenderSession


def _scene(tmp_path, **settings):
    stage = new_stage(tmp_path / "scene.usda")
    cornell_like(stage)
    render_settings(stage, resolution=(24, 16), samples=4, products=[
        ("Beauty", str(tmp_path / "beauty.$F4.exr"), [("color", "color", "color4h"),
                                                      ("depth", "depth", "float"),
                                                      ("N", "normal", "normal3f"),
                                                      ("P", "position", "point3f"),
                                                      ("primId", "primId", "int")])],
        **settings)
    stage.GetRootLayer().Save()
    return tmp_path / "scene.usda"


def test_a_render_writes_every_aov_with_camera_metadata(tmp_path):
    path = _scene(tmp_path)
    with RenderSession(path) as session:
        result = session.render_frame(1)
    [exr] = result.outputs
    assert exr == tmp_path / "beauty.0001.exr"
    spec, pixels = read_exr(exr)
    names = list(spec.channelnames)
    assert {"R", "G", "B", "A", "Z", "N.X", "P.Z", "primId"} <= set(names)
    assert (spec.width, spec.height, spec.full_width, spec.full_height) == (24, 16, 24, 16)
    # worldToCamera is the inverse of the camera's transform (at z = 5).
    w2c = np.array(spec.getattribute("worldToCamera")).reshape(4, 4)
    assert np.allclose(w2c[3, :3], [0, 0, -5])
    col = {n: pixels[..., i] for i, n in enumerate(names)}
    # The center pixel sees the ball (radius 0.5 at the origin) from z = 5: depth 4.5.
    center = col["Z"][8, 12]
    assert center == pytest.approx(4.5, abs=0.05)
    assert col["P.Z"][8, 12] == pytest.approx(0.5, abs=0.05)
    assert col["N.Z"][8, 12] == pytest.approx(1.0, abs=0.02)
    paths = json.loads(spec.getattribute("tessera:primPaths"))
    assert paths[int(col["primId"][8, 12])] == "/World/Ball"
    assert spec.getattribute("tessera:samples") == 4
    assert spec.getattribute("oiio:ColorSpace") == "lin_ap1_scene"
    assert spec.getattribute("software").startswith("Tessera")
    assert result.stats.nan_count == 0 and result.stats.errors == []


def test_tiles_assemble_bit_identically_into_the_full_frame(tmp_path):
    path = _scene(tmp_path)
    with RenderSession(path, RenderOverrides(output_paths=[str(tmp_path / "full.exr")])) as s:
        [full] = s.render_frame(1).outputs
        tiles = [s.render_frame(1, tile=(3, 2, i)).outputs[0] for i in range(6)]
    _, whole = read_exr(full)
    assembled = np.full_like(whole, np.nan)
    for tile in tiles:
        spec, px = read_exr(tile)
        assert (spec.full_width, spec.full_height) == (24, 16)
        assembled[spec.y:spec.y + spec.height, spec.x:spec.x + spec.width] = px
    assert tiles[5].name == "full_tile05.exr"
    assert np.array_equal(assembled.view(np.uint32), whole.view(np.uint32))


def test_data_window_ndc_sets_the_exr_data_window(tmp_path):
    from tessera.renderer._usd import Gf, Usd, UsdRender

    path = _scene(tmp_path)
    stage = Usd.Stage.Open(str(path))
    UsdRender.Settings(stage.GetPrimAtPath("/Render/Settings")).CreateDataWindowNDCAttr(
        Gf.Vec4f(0.25, 0.5, 1.0, 1.0))
    stage.GetRootLayer().Save()
    with RenderSession(path) as session:
        [exr] = session.render_frame(1).outputs
    spec, _ = read_exr(exr)
    assert (spec.x, spec.y, spec.width, spec.height) == (6, 0, 18, 8)
    assert (spec.full_width, spec.full_height) == (24, 16)


@pytest.mark.parametrize("view, display_transform", [
    (None, default_view), ("Un-tone-mapped", un_tone_mapped)], ids=["default", "un-tone-mapped"])
def test_preview_png_is_written_through_the_display_transform(tmp_path, monkeypatch, view, display_transform):
    monkeypatch.delenv("OCIO", raising=False)
    stage = new_stage(tmp_path / "scene.usda")
    cornell_like(stage)
    # Saturated colours: a neutral scene would look the same from any source space.
    bind(stage.GetPrimAtPath("/World/Ball"), preview_material(stage, "/Looks/Orange", diffuseColor=(0.9, 0.3, 0.02)))
    bind(stage.GetPrimAtPath("/World/Floor"), preview_material(stage, "/Looks/Blue", diffuseColor=(0.05, 0.3, 0.9)))
    # A float EXR holds the very values the preview was made from.
    render_settings(stage, resolution=(24, 16), samples=4,
                    products=[("Beauty", str(tmp_path / "beauty.exr"), [("color", "color", "color4f")])])
    stage.GetRootLayer().Save()
    overrides = RenderOverrides(preview=str(tmp_path / "p.$F4.png"), preview_view=view)
    with RenderSession(tmp_path / "scene.usda", overrides) as session:
        result = session.render_frame(3)
    assert result.preview == tmp_path / "p.0003.png"
    spec, exr = read_exr(result.outputs[0])
    assert spec.getattribute("oiio:ColorSpace") == "lin_ap1_scene"
    buf = oiio.ImageBuf(str(result.preview))
    assert buf.spec().getattribute("tessera:view") == (view or "ACES 2.0 - SDR 100 nits (Rec.709)")
    png = buf.get_pixels(oiio.UINT8)
    names = list(spec.channelnames)
    acescg = np.stack([exr[..., names.index(c)] for c in "RGB"], axis=-1).astype(np.float64)
    display = display_transform(acescg)
    assert np.ptp(display[..., 0] - display[..., 2]) > 0.2  # the colours are far from neutral
    assert_preview_equals(png, display)


def test_multi_frame_render_updates_only_what_moves(tmp_path):
    from tessera.renderer._usd import Gf, Usd, UsdGeom

    path = _scene(tmp_path)
    stage = Usd.Stage.Open(str(path))
    op = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Ball")).AddTranslateOp()
    op.Set(Gf.Vec3d(0, 0, 0), 1)
    op.Set(Gf.Vec3d(0, 0, 1), 2)
    stage.GetRootLayer().Save()
    with RenderSession(path) as session:
        first = session.render_frame(1)
        second = session.render_frame(2)
    assert first.stats.rebuilt and not second.stats.rebuilt
    assert second.stats.instances_moved == 1 and second.stats.meshes_refit == 0
    _, a = read_exr(first.outputs[0])
    spec, b = read_exr(second.outputs[0])
    z = list(spec.channelnames).index("Z")
    # The ball came 1 unit closer to the camera.
    assert a[8, 12, z] - b[8, 12, z] == pytest.approx(1.0, abs=0.05)


def test_overscan_extends_the_data_window_and_keeps_every_pixels_view(tmp_path):
    from tessera.renderer._usd import Gf, UsdGeom

    # A card covering the lower-left quadrant of the view: its corner sits on the image
    # center, at a pixel corner. Any misregistration of the overscanned image shows as a
    # shifted coverage edge.
    stage = new_stage(tmp_path / "corner.usda")
    card = UsdGeom.Mesh.Define(stage, "/Card")
    card.CreatePointsAttr([(-50, -50, 0), (0, -50, 0), (0, 0, 0), (-50, 0, 0)])
    card.CreateFaceVertexCountsAttr([4])
    card.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    UsdGeom.Camera.Define(stage, "/Camera").AddTranslateOp().Set(Gf.Vec3d(0, 0, 5))
    settings = render_settings(stage, resolution=(24, 16), samples=64, products=[
        ("P", str(tmp_path / "plain.exr"), [("color", "color", "color4f")])])
    stage.GetRootLayer().Save()
    with RenderSession(tmp_path / "corner.usda") as s:
        [plain] = s.render_frame(1).outputs
    # A quarter of the width more on the left, an eighth of the height more at the top.
    settings.CreateDataWindowNDCAttr(Gf.Vec4f(-0.25, 0.0, 1.0, 1.125))
    stage.GetRootLayer().Save()
    with RenderSession(tmp_path / "corner.usda",
                       RenderOverrides(output_paths=[str(tmp_path / "over.exr")])) as s:
        [over] = s.render_frame(1).outputs
        tiles = [s.render_frame(1, tile=(2, 2, i)).outputs[0] for i in range(4)]
    spec, big = read_exr(over)
    assert (spec.x, spec.y, spec.width, spec.height) == (-6, -2, 30, 18)
    assert (spec.full_width, spec.full_height) == (24, 16)
    pspec, small = read_exr(plain)
    a = list(spec.channelnames).index("A")
    inner = big[2:, 6:, a]
    # The card's edges fall at column 12 and row 8 in both renders.
    for image in (small[..., a], inner):
        assert image[12:, :10].min() > 0.97 and image[:6, :].max() < 0.03
        assert image[:, 14:].max() < 0.03
    # A display pixel draws the same 64 sample positions in both renders, and its camera
    # rays differ only by the float rounding of the offset aperture: only a sample grazing
    # the card's edge can change sides, so the coverages differ by a sample or two. A shift
    # of the image by a tenth of a pixel moves about a tenth of an edge pixel's samples
    # (4 of 64 where tried; the old bound of 0.15 let it pass).
    assert np.abs(inner - small[..., a]).max() <= 2 / 64
    # The overscan border continues the card to the left of the display window.
    assert big[12:, :6, a].min() > 0.97
    # Tiles of an overscanned data window still assemble bit for bit.
    assembled = np.full_like(big, np.nan)
    for tile in tiles:
        t_spec, px = read_exr(tile)
        assembled[t_spec.y + 2:t_spec.y + 2 + t_spec.height,
                  t_spec.x + 6:t_spec.x + 6 + t_spec.width] = px
    assert np.array_equal(assembled.view(np.uint32), big.view(np.uint32))


def test_products_with_their_own_resolution_render_separately(tmp_path):
    from tessera.renderer._usd import Gf, UsdRender

    stage = new_stage(tmp_path / "two.usda")
    cornell_like(stage)
    render_settings(stage, resolution=(16, 8), samples=1, products=[
        ("A", str(tmp_path / "a.exr"), [("color", "color", "color4f")]),
        ("B", str(tmp_path / "b.exr"), [("depth", "depth", "float")])])
    UsdRender.Product(stage.GetPrimAtPath("/Render/B")).CreateResolutionAttr(Gf.Vec2i(8, 4))
    stage.GetRootLayer().Save()
    with RenderSession(tmp_path / "two.usda") as session:
        a, b = session.render_frame(1).outputs
    a_spec, b_spec = read_exr(a)[0], read_exr(b)[0]
    assert (a_spec.full_width, a_spec.full_height, a_spec.width, a_spec.height) == (16, 8, 16, 8)
    assert (b_spec.full_width, b_spec.full_height, b_spec.width, b_spec.height) == (8, 4, 8, 4)
    assert list(a_spec.channelnames) == ["R", "G", "B", "A"] and list(b_spec.channelnames) == ["Z"]


def test_non_square_pixels_squeeze_the_image_by_the_pixel_aspect_ratio(tmp_path):
    from tessera.renderer._usd import Gf, UsdGeom

    samples = 64

    def ball_coverage(pixel_aspect):
        stage = new_stage(tmp_path / f"pa{pixel_aspect}.usda")
        UsdGeom.Sphere.Define(stage, "/Ball").CreateRadiusAttr(1.0)
        cam = UsdGeom.Camera.Define(stage, "/Camera")
        cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
        cam.CreateHorizontalApertureAttr(20.0)
        cam.CreateVerticalApertureAttr(20.0)
        # A box filter one pixel wide: the filters of all pixels add up to one everywhere,
        # so a row's alpha sums to the length of the ball's chord over that row.
        settings = render_settings(stage, resolution=(64, 32), samples=samples, pixelFilter="box",
                                   pixelFilterWidth=1.0, products=[
                                       ("P", str(tmp_path / f"pa{pixel_aspect}.exr"), [("color", "color", "color4f")])])
        settings.CreatePixelAspectRatioAttr(pixel_aspect)
        stage.GetRootLayer().Save()
        with RenderSession(tmp_path / f"pa{pixel_aspect}.usda") as session:
            [exr] = session.render_frame(1).outputs
        spec, px = read_exr(exr)
        assert spec.getattribute("PixelAspectRatio") == pytest.approx(pixel_aspect)
        return px[..., list(spec.channelnames).index("A")].astype(np.float64)

    square, wide = ball_coverage(1.0), ball_coverage(2.0)
    assert square.sum() > 150  # the ball covers some 200 pixels
    # Pixels twice as wide as tall: every row of the ball covers half as many pixels, and
    # the rows are the same. A pixel's alpha is the fraction of its samples that hit the
    # (opaque) ball: binomial, with the variance alpha (1 - alpha) / (n - 1) as estimated
    # from the pixel itself (an upper bound: the pixel's samples are stratified). The rows'
    # squared z-scores sum to at most a chi-square with one degree of freedom per row;
    # one-sided at significance 1e-5.
    diff = wide.sum(axis=1) - square.sum(axis=1) / 2
    variance = ((wide * (1 - wide)).sum(axis=1) + (square * (1 - square)).sum(axis=1) / 4) / (samples - 1)
    seen = variance > 0
    assert np.all(diff[~seen] == 0), diff
    chi2 = float((diff[seen] ** 2 / variance[seen]).sum())
    assert stats.chi2.sf(chi2, seen.sum()) > 1e-5, (chi2, seen.sum(), diff)


def test_the_farms_tile_assembly_reproduces_the_full_frame_bit_for_bit(tmp_path):
    """Contract with farm/manager/assembly.py: tiles written by the session and pasted by the farm
    equal the whole frame, channel by channel, bit by bit."""
    from pathlib import Path

    from tessera.farm.manager import assembly

    path = _scene(tmp_path)
    with RenderSession(path, RenderOverrides(output_paths=[str(tmp_path / "whole.exr")])) as s:
        [whole] = s.render_frame(1).outputs
        tiles = [s.render_frame(1, tile=(2, 3, i)).outputs[0] for i in range(6)]
    out = Path(tmp_path / "assembled.exr")
    assembly.assemble_tiles(tiles, out)
    a_spec, a = read_exr(whole)
    b_spec, b = read_exr(out)
    assert list(a_spec.channelnames) == list(b_spec.channelnames)
    assert (b_spec.x, b_spec.y, b_spec.width, b_spec.height) == (0, 0, 24, 16)
    assert np.array_equal(a.view(np.uint32), b.view(np.uint32))
