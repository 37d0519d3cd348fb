"""arnold-usd's MaterialX tests (1333, 1366, 1438, 1485) rendered by `tessera render` at
Arnold's 160x120 and compared with Arnold's references (ref/reference.tif, display-
referred 8-bit sRGB). docs/public-assets.md explains each difference kept.

Each comparison carries its own control: the same measure taken against a wrong answer
(the texture shifted or flipped, the other colour convention) must come out clearly
worse, so a test can tell right from wrong and not only "close to something"."""

from __future__ import annotations

import numpy as np
import pytest
from assetkit import (
    ARNOLD,
    arnold_stage,
    bounds,
    cell_means,
    iou,
    luminance,
    needs_assets,
    read,
    render,
    srgb_decode,
    srgb_encode,
    to_linear_rec709,
)

from tessera.renderer.color import ColorManager

pytestmark = needs_assets
SIZE = ("-r", "160", "120", "--samples", "16")


def _render(tmp_path, texture_cache, test):
    image, stderr = render(arnold_stage(tmp_path, test), tmp_path / f"{test}.exr", texture_cache, *SIZE)
    return image, stderr, read(ARNOLD / test / "ref" / "reference.tif")


def _cell_error(ours: np.ndarray, theirs: np.ndarray) -> float:
    return float(np.nanmean(np.abs(srgb_encode(ours) - srgb_encode(theirs))))


def _exposure(ours: np.ndarray, theirs: np.ndarray) -> float:
    return float(np.nanmedian(luminance(theirs) / np.maximum(luminance(ours), 1e-4)))


def test_1333_the_image_offset_places_the_uv_grid_where_arnold_does(tmp_path, texture_cache):
    image, stderr, ref = _render(tmp_path, texture_cache, "test_1333")
    assert "warning" not in stderr, stderr
    ours_mask = image[..., 3] > 0.5
    theirs_mask = luminance(ref) < 0.97  # Arnold's visible white dome around the plane
    assert iou(ours_mask, theirs_mask) > 0.95
    mask = ours_mask & theirs_mask
    box = bounds(theirs_mask)
    # The uv.jpg grid is 8 x 8 coloured tiles: one mean per tile.
    ours = cell_means(to_linear_rec709(image), mask, box, (8, 8))
    theirs = cell_means(srgb_decode(ref[..., :3]), mask, box, (8, 8))
    exposure = _exposure(ours, theirs)
    assert 0.9 < exposure < 1.1  # a white dome of 1 over a 0.8 base: the same light
    error = _cell_error(ours * exposure, theirs)
    assert error < 0.03, error
    # Without the add node's (0.25, 0) offset the grid sits two tiles over; flipped in v,
    # upside down: both are far from Arnold's image.
    for wrong in (np.roll(ours, 2, axis=1), np.roll(ours, -2, axis=1), ours[::-1]):
        assert _cell_error(wrong * exposure, theirs) > 8 * error


def test_1366_displacement_is_warned_and_the_chessboard_colours_match(tmp_path, texture_cache):
    image, stderr, ref = _render(tmp_path, texture_cache, "test_1366")
    assert "outputs:mtlx:displacement: displacement is not supported" in stderr
    ours_mask = image[..., 3] > 0.5
    theirs_mask = ref[..., 3] > 0.5
    # Kept: no displacement, so the sphere is Arnold's displaced one without its spikes.
    assert (ours_mask & theirs_mask).sum() > 0.97 * ours_mask.sum()
    assert theirs_mask.sum() > 1.5 * ours_mask.sum()
    # emission_color = (chessboard, 0.5, 1): cyan and pink squares. The share of the
    # sphere each colour covers and the colours themselves, in display terms.
    ours = srgb_encode(to_linear_rec709(image))[ours_mask]
    theirs = ref[..., :3][theirs_mask]
    for pixels in (ours, theirs):
        cyan = pixels[:, 0] < 0.9
        assert 0.2 < cyan.mean() < 0.8
    ours_pink, theirs_pink = ours[ours[:, 0] >= 0.9].mean(0), theirs[theirs[:, 0] >= 0.9].mean(0)
    assert np.abs(ours_pink - theirs_pink).max() < 0.1, (ours_pink, theirs_pink)
    assert ours[ours[:, 0] < 0.9, 2].mean() > 0.9 and theirs[theirs[:, 0] < 0.9, 2].mean() > 0.9


def test_1438_a_surface_of_pbr_nodes_matches_arnold_under_its_colour_convention(tmp_path, texture_cache):
    image, stderr, ref = _render(tmp_path, texture_cache, "test_1438")
    assert "warning" not in stderr, stderr  # ND_surface is rendered, not the fallback
    ours_mask, theirs_mask = image[..., 3] > 0.5, ref[..., 3] > 0.5
    assert iou(ours_mask, theirs_mask) > 0.97
    core = ours_mask & theirs_mask
    ours = to_linear_rec709(image)[core]  # emission + diffuse x 0.7 dome, as authored
    theirs = ref[..., :3][core].mean(0)
    # Arnold takes the authored numbers as ACEScg (its rendering space) and shows them
    # through an ACEScg -> sRGB display; Tessera takes them as linear Rec.709 (USD's rule
    # for colours without a colorSpace). The same numbers through Arnold's display:
    as_arnold = ColorManager().array_convert(np.ascontiguousarray(ours, np.float32),
                                             "lin_ap1_scene", "lin_rec709_scene")
    assert np.abs(srgb_encode(as_arnold).mean(0) - theirs).max() < 0.03
    # ... while the Rec.709 reading of the same pixels is visibly another colour.
    assert np.abs(srgb_encode(ours).mean(0) - theirs).max() > 0.15
    # The numbers themselves: 0.6201 red emission, 0.4622 blue x 0.7 dome (Lambert).
    np.testing.assert_allclose(ours.mean(0), [0.6201 + 0.0, 0.013 + 0.7 * 0.0074, 0.013 + 0.7 * 0.4622],
                               atol=0.015)


def test_1485_images_read_8_bit_files_as_srgb_and_honour_their_colour_space(tmp_path, texture_cache):
    image, stderr, ref = _render(tmp_path, texture_cache, "test_1485")
    # Cube1's primvars carry elementSize = their length (a Maya export): read anyway.
    assert "primvars:st has elementSize 14" in stderr
    # Cube2 is an implicit Cube: its authored st is not Tessera's (kept; warned).
    assert "/Cube2: primvars:st is authored" in stderr
    ours_mask, theirs_mask = image[..., 3] > 0.5, ref[..., 3] > 0.5
    assert iou(ours_mask, theirs_mask) > 0.97
    linear, reference = to_linear_rec709(image), srgb_decode(ref[..., :3])
    halves = {}
    for name, columns in (("Cube2 (ACES2065-1)", slice(0, 80)), ("Cube1 (auto)", slice(80, 160))):
        mask = np.zeros_like(ours_mask)
        mask[:, columns] = True
        mask &= ours_mask & theirs_mask
        halves[name] = (linear[mask].mean(0), reference[mask].mean(0))
        ours, theirs = halves[name]
        assert np.abs(srgb_encode(ours) - srgb_encode(theirs)).max() < 0.06, (name, ours, theirs)
    # The ACES2065-1 cube reads brighter and pinker than the sRGB one, in both renders.
    (aces_ours, aces_theirs), (auto_ours, auto_theirs) = halves.values()
    assert luminance(aces_ours) > 1.3 * luminance(auto_ours)
    assert luminance(aces_theirs) > 1.3 * luminance(auto_theirs)
    # Cube1's bricks (its own st): the pattern of light bricks and dark mortar, cell by
    # cell, correlates with Arnold's; flipped or shifted by a cell it does not.
    mask = ours_mask & theirs_mask
    mask[:, :80] = False
    box = bounds(mask)
    ours = luminance(cell_means(linear, mask, box, (8, 8)))
    theirs = luminance(cell_means(reference, mask, box, (8, 8)))
    right = _correlation(ours, theirs)
    assert right > 0.55, right
    for wrong in (ours[::-1], ours[:, ::-1], np.roll(ours, 1, axis=1)):
        assert _correlation(wrong, theirs) < right - 0.25


def _correlation(a: np.ndarray, b: np.ndarray) -> float:
    ok = ~np.isnan(a) & ~np.isnan(b)
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


@pytest.mark.parametrize("test", ["test_1333", "test_1485"])
def test_a_missing_common_folder_warns_naming_the_file_and_node(tmp_path, texture_cache, test):
    """Opened where the testsuite stores it (data/, without the runner's layout), the
    stage's ../common textures are missing: each image falls back with a warning."""
    _, stderr = render(ARNOLD / test / "data" / "test.usda", tmp_path / "x.exr", texture_cache,
                       "-r", "40", "30", "--samples", "1")
    assert "image1 input file: ../common/" in stderr and "cannot be resolved" in stderr
