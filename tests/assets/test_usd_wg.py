"""usd-wg's public assets (MaterialXTest, TextureFileFormatTests, AlphaBlendSortTest)
rendered by `tessera render` and compared with the screenshots they ship. The stages have
no lights (they are lit by --default-lights, documented in docs/cli.md) and the
screenshots come from usdview, usdrecord and Omniverse under their own lights: compare
colours after matching exposure, and structure. docs/public-assets.md explains each
difference kept."""

from __future__ import annotations

import numpy as np
from assetkit import (
    USD_WG,
    bounds,
    iou,
    luminance,
    needs_assets,
    read,
    render,
    resized,
    srgb_decode,
    srgb_encode,
    tile_means,
    to_linear_rec709,
)

pytestmark = needs_assets
MATERIALX = USD_WG / "MaterialXTest"
FORMATS = USD_WG / "TextureFileFormatTests"
ALPHA = USD_WG / "AlphaBlendSortTest"


def _chroma(rgb) -> np.ndarray:
    rgb = np.asarray(rgb, dtype=float)
    return rgb / rgb.max()


# -- TextureFileFormatTests ---------------------------------------------------------------

# Rows of the two blocks of all_files.usda, top to bottom (left column: opacity unused,
# right column: opacity from the file's alpha).
JPEG_ROWS = ["jpeg_rgb_8-bit", "jpeg_grayscale_8-bit", "jpeg_cmyk_8-bit"]
PNG_ROWS = ["png_rgb_32-bit", "png_rgb_16-bit", "png_rgb_8-bit", "png_grayscale_16-bit",
            "png_grayscale_8-bit"]


def test_every_texture_format_lands_on_its_card_with_usdrecords_colours(tmp_path, texture_cache):
    image, _ = render(FORMATS / "all_files.usda", tmp_path / "all.exr", texture_cache,
                      "-r", "274", "200", "--samples", "8", "--default-lights")
    ref = resized(FORMATS / "screenshots" / "all_files.png", 274, 200)
    ours_mask, theirs_mask = image[..., 3] > 0.5, ref[..., 3] > 0.5
    assert iou(ours_mask, theirs_mask) > 0.95
    linear, reference = to_linear_rec709(image), srgb_decode(ref[..., :3])
    tiles = {}
    for rows, columns in ((JPEG_ROWS, slice(0, 178)), (PNG_ROWS, slice(178, 274))):
        mask = np.zeros_like(ours_mask)
        mask[:, columns] = True
        box = bounds(mask & ours_mask & theirs_mask)
        ours, theirs = tile_means(linear, box, (2, len(rows)), 0.6), tile_means(reference, box, (2, len(rows)), 0.6)
        for r, name in enumerate(rows):
            for c, opacity in enumerate(("", "+opacity")):
                tiles[name + opacity] = (ours[r, c], theirs[r, c])
    # Exposure and a neutral offset (usdrecord's camera headlight adds a white specular
    # reflection to cards that face the camera; the default rig does not), fitted once over
    # every card but the "32-bit" ones: then each card's colour is usdrecord's.
    fitted = [k for k in tiles if not k.startswith("png_rgb_32-bit")]
    ours_all = np.concatenate([tiles[k][0] for k in fitted])
    theirs_all = np.concatenate([tiles[k][1] for k in fitted])
    (gain, offset), *_ = np.linalg.lstsq(np.stack([ours_all, np.ones_like(ours_all)], 1), theirs_all, rcond=None)

    def error(ours, theirs):
        return float(np.abs(srgb_encode(gain * ours + offset) - srgb_encode(theirs)).max())

    for name in fitted:
        assert error(*tiles[name]) < 0.06, (name, error(*tiles[name]), tiles[name])
    # Kept: the "32-bit" PNG (16 bits per channel, no ICC profile; its XMP says linear
    # Display P3) is read raw, as the spec's `auto` says; usdrecord decodes it as sRGB,
    # so against the 8-bit card it is much brighter here than there.
    for opacity in ("", "+opacity"):
        ours, theirs = tiles["png_rgb_32-bit" + opacity]
        ours_8, theirs_8 = tiles["png_rgb_8-bit" + opacity]
        assert error(ours, theirs) > 0.1
        assert luminance(ours) / luminance(ours_8) > 1.5 * luminance(theirs) / luminance(theirs_8)
    # Control: the cards matched against the rows upside down are far off.
    names = [n + o for n in PNG_ROWS[1:] for o in ("", "+opacity")]
    flipped = [n + o for n in PNG_ROWS[1:][::-1] for o in ("", "+opacity")]
    assert min(error(tiles[a][0], tiles[b][1]) for a, b in zip(names, flipped) if a[:8] != b[:8]) > 0.1


# -- MaterialXTest ------------------------------------------------------------------------

def _teapot_stage(tmp_path, variant: str):
    """basicTextured.usda with its teapot: the stage references ../_common/teapot.usda,
    which the snapshot lacks; the flattened stage beside it holds the same teapot."""
    text = (MATERIALX / "basicTextured.usda").read_text()
    text = text.replace("@./", f"@{MATERIALX}/")
    text = text.replace("@../_common/teapot.usda@", f"@{MATERIALX}/basicTextured_flatten.usda@</Teapot>")
    text = text.replace('string materialvariants = "BrassTiled"', f'string materialvariants = "{variant}"')
    path = tmp_path / f"teapot_{variant}.usda"
    path.write_text(text)
    return path


def _object_colour(image) -> np.ndarray:
    """The display colour of the brightest-but-not-highlight half of the object."""
    mask = image[..., 3] > 0.5
    pixels = srgb_encode(to_linear_rec709(image))[mask]
    lum = luminance(pixels)
    keep = (lum > np.percentile(lum, 30)) & (lum < np.percentile(lum, 90))
    return pixels[keep].mean(axis=0)


def test_a_mtlx_usdpreviewsurface_referenced_from_usd_renders_usdviews_blue(tmp_path, texture_cache):
    image, stderr = render(MATERIALX / "basic.usda", tmp_path / "basic.exr", texture_cache,
                           "-r", "120", "110", "--samples", "16", "--default-lights")
    assert "composition" not in stderr and "fallback" not in stderr, stderr
    shot = read(MATERIALX / "screenshots" / "basic.png")
    theirs = shot[300:380, 600:680, :3].reshape(-1, 3).mean(axis=0)  # the sphere, off its highlights
    ours = _object_colour(image)
    assert np.abs(_chroma(ours) - _chroma(theirs)).max() < 0.08, (ours, theirs)
    # Control: the displayColor fallback (grey) would be far from it.
    assert np.abs(_chroma((0.5, 0.5, 0.5)) - _chroma(theirs)).max() > 0.3


def test_the_plastic_variant_of_the_teapot_matches_its_screenshot(tmp_path, texture_cache):
    image, stderr = render(_teapot_stage(tmp_path, "Plastic"), tmp_path / "plastic.exr", texture_cache,
                           "-r", "130", "75", "--samples", "16", "--default-lights")
    assert "composition" not in stderr and "fallback" not in stderr, stderr
    shot = read(MATERIALX / "screenshots" / "basicTextured_plastic.png")
    theirs = shot[250:330, 350:450, :3].reshape(-1, 3).mean(axis=0)
    assert np.abs(_chroma(_object_colour(image)) - _chroma(theirs)).max() < 0.08


def test_the_brass_without_its_colour_texture_warns_naming_file_and_node(tmp_path, texture_cache):
    image, stderr = render(_teapot_stage(tmp_path, "BrassTiled"), tmp_path / "brass.exr", texture_cache,
                           "-r", "130", "75", "--samples", "8", "--default-lights")
    lines = [line for line in stderr.splitlines() if "brass_color.jpg" in line]
    assert len(lines) == 1, stderr
    assert "/MaterialX/Materials/Tiled_Brass/NG_brass1/image_color" in lines[0]
    assert "cannot be resolved" in lines[0] and "its default (0, 0, 0) is used" in lines[0]
    # Its roughness texture is there, named with the fileprefix repeated (written for
    # usdMtlx before 2022): read, with a warning naming the document and the input.
    lines = [line for line in stderr.splitlines() if "brass_roughness.jpg" in line]
    assert len(lines) == 1, stderr
    assert "standard_surface_brass_tiled.mtlx: input 'NG_brass1/image_roughness/file'" in lines[0]
    assert "./textures/brass_roughness.jpg is read" in lines[0]
    # The rest renders: the teapot is there, its coat coloured by image_color's default
    # (black, MaterialX's `default` of an unreadable image) over the white metal.
    mask = image[..., 3] > 0.5
    assert mask.mean() > 0.08
    assert luminance(to_linear_rec709(image)[mask]).mean() < 0.1


# -- AlphaBlendSortTest -------------------------------------------------------------------

TOP_CAMERA = """#usda 1.0
(
    subLayers = [@{stage}@]
    upAxis = "Y"
)
def Camera "top"
{{
    token projection = "orthographic"
    float horizontalAperture = 24
    float verticalAperture = 12
    double3 xformOp:translate = (0, 5, 0)
    float3 xformOp:rotateXYZ = (-90, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ"]
}}
"""


def _pixel(x: float, z: float) -> tuple[int, int]:
    """World (x, z) on the ground -> (row, column) of the 240 x 120 top view (2.4 x 1.2
    units: 100 pixels a unit, image up = world -z)."""
    return int(round(60 + 100 * z)), int(round(120 + 100 * x))


def test_blended_shadow_cards_are_transparent_where_their_texture_alpha_is_low(tmp_path, texture_cache):
    stage = tmp_path / "top.usda"
    stage.write_text(TOP_CAMERA.format(stage=ALPHA / "AlphaBlendSortTest.usda"))
    image, stderr = render(stage, tmp_path / "top.exr", texture_cache, "-c", "/top",
                           "-r", "240", "120", "--samples", "12", "--default-lights")
    lum = luminance(to_linear_rec709(image))

    def at(x, z, r=2):
        row, col = _pixel(x, z)
        return float(lum[row - r:row + r + 1, col - r:col + r + 1].mean()), \
            float(image[row - r:row + r + 1, col - r:col + r + 1, 3].mean())

    clear, clear_alpha = at(0.85, 0.4)       # the large card's corner: texture alpha 0
    shadow1, _ = at(-0.596, -0.044)          # Shadow1's centre: alpha 1 x 0.51
    shadow2, _ = at(0.618, -0.001)           # Shadow2's centre
    outside, outside_alpha = at(1.15, 0.5)   # no card
    # Kept: opacity without opacityThreshold is the spec's transparency (a dielectric in
    # proportion, docs/rendering.md), so the cards cover their pixels (alpha 1) and what
    # shows through a clear part is the refracted dome; glTF viewers blend instead.
    assert clear_alpha == 1.0 and outside_alpha == 0.0 and outside == 0.0
    # The blobs of the textures' alpha, where the cards put them: black diffuse where
    # opaque, far darker than the clear card.
    assert shadow1 < 0.5 * clear and shadow2 < 0.5 * clear, (clear, shadow1, shadow2)
