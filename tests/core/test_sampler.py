"""The Owen-scrambled Sobol sampler: every power-of-two prefix of a pixel's 2D points is a
(0, m, 2)-net, dimension pairs are decorrelated, and points depend only on
(pixel, sample index, frame, seed)."""

import numpy as np
import pytest

from tessera.renderer import _core as core


def _is_net(points: np.ndarray) -> bool:
    """(0, m, 2)-net in base 2: every elementary box of area 1/n holds exactly one point."""
    n = len(points)
    m = int(np.log2(n))
    for k in range(m + 1):
        cols, rows = 2**k, 2 ** (m - k)
        cells = np.floor(points[:, 0] * cols).astype(int) * rows + np.floor(points[:, 1] * rows).astype(int)
        if len(np.unique(cells)) != n:
            return False
    return True


@pytest.mark.parametrize("pixel", [(0, 0), (17, 3), (1023, 511)])
def test_power_of_two_prefixes_are_nets_in_every_dimension(pixel):
    pts = core.sampler_points(*pixel, 256, 1.0, 0, 6)
    for count in (4, 16, 64, 256):
        for dim in range(6):
            assert _is_net(pts[:count, dim]), (count, dim)


def test_points_depend_only_on_pixel_index_frame_and_seed():
    a = core.sampler_points(5, 9, 64, 3.0, 7, 4)
    b = core.sampler_points(5, 9, 64, 3.0, 7, 4)
    np.testing.assert_array_equal(a, b)
    # A prefix does not depend on how many samples were asked for.
    np.testing.assert_array_equal(core.sampler_points(5, 9, 16, 3.0, 7, 4), a[:16])
    for other in [core.sampler_points(6, 9, 64, 3.0, 7, 4), core.sampler_points(5, 9, 64, 4.0, 7, 4),
                  core.sampler_points(5, 9, 64, 3.0, 8, 4)]:
        assert not np.array_equal(other, a)


def test_per_pixel_seed_cache_draws_the_same_points():
    """The renderer draws through a per-pixel cache of dimension seeds, filled on first
    use; past its 64 dimensions it hashes directly. Both must give the uncached values."""
    plain = core.sampler_points(3, 11, 32, 2.0, 5, 80)
    cached = core.sampler_points(3, 11, 32, 2.0, 5, 80, cached=True)
    np.testing.assert_array_equal(cached, plain)


def test_dimension_pairs_and_pixels_are_decorrelated():
    """Across many pixels, the correlation between any two coordinates is only noise."""
    pts = np.concatenate([core.sampler_points(x, y, 16, 1.0, 0, 4) for x in range(32) for y in range(32)])
    flat = pts.reshape(len(pts), -1)  # 8 coordinates per sample
    corr = np.corrcoef(flat.T)
    off_diagonal = corr[~np.eye(len(corr), dtype=bool)]
    # 16384 samples: the standard error of a zero correlation is 1/sqrt(n) ~ 0.008.
    assert np.abs(off_diagonal).max() < 5 / np.sqrt(len(flat))
    assert np.all((pts >= 0) & (pts < 1))
