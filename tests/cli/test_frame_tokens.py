"""husk-style frame tokens and frame ranges."""

import pytest

from renderer.errors import UsageError
from renderer.frames import expand_frame_tokens, frame_sequence, parse_frame_range


@pytest.mark.parametrize("template, frame, expected", [
    ("beauty.$F4.exr", 7, "beauty.0007.exr"),
    ("beauty.$F.exr", 7, "beauty.7.exr"),
    ("beauty.${F3}.exr", 42, "beauty.042.exr"),
    ("beauty.<F4>.exr", 12, "beauty.0012.exr"),
    ("beauty.<F>.exr", 12, "beauty.12.exr"),
    ("beauty.%04d.exr", 101, "beauty.0101.exr"),
    ("beauty.%d.exr", 101, "beauty.101.exr"),
    ("beauty.$FF.exr", 12.5, "beauty.12.5.exr"),
    ("beauty.$F4.exr", 12.5, "beauty.0012.exr"),  # $F is the integer frame
    ("beauty.$F4.exr", -3, "beauty.-0003.exr"),
    ("shot_$F4/beauty.$F4.exr", 3, "shot_0003/beauty.0003.exr"),
    ("no_tokens.exr", 3, "no_tokens.exr"),
])
def test_frame_tokens_expand(template, frame, expected):
    assert expand_frame_tokens(template, frame) == expected


def test_accumulated_float_increments_still_name_the_right_frame():
    frame = sum([0.1] * 30)  # 2.9999999999999996: frame 3, not 2
    assert expand_frame_tokens("$F4", frame) == "0003"
    assert expand_frame_tokens("$F4", 1 + 0.1 * 20) == "0003"


@pytest.mark.parametrize("text, frames", [
    ("5", [5.0]),
    ("1-5", [1.0, 2.0, 3.0, 4.0, 5.0]),
    ("1-10x3", [1.0, 4.0, 7.0, 10.0]),
    ("1-100x50", [1.0, 51.0]),
    ("10-12x0.5", [10.0, 10.5, 11.0, 11.5, 12.0]),
])
def test_frame_ranges(text, frames):
    assert parse_frame_range(text) == frames


@pytest.mark.parametrize("text", ["a-b", "5-1", "1-5x0", "", "1--5"])
def test_bad_frame_ranges_are_usage_errors(text):
    with pytest.raises(UsageError):
        parse_frame_range(text)


def test_frame_sequence_is_husks_start_count_increment():
    assert frame_sequence(10, 3, 5) == [10, 15, 20]
    with pytest.raises(UsageError):
        frame_sequence(1, 0)
