import pytest

from farm.errors import FrameRangeError
from farm.frames import format_frame_range, parse_frame_range


@pytest.mark.parametrize(("text", "frames"), [
    ("1", [1]),
    ("1-5", [1, 2, 3, 4, 5]),
    ("1-10x3", [1, 4, 7, 10]),
    ("1-9:4", [1, 5, 9]),
    ("1,5,9", [1, 5, 9]),
    ("10-12, 1-3", [1, 2, 3, 10, 11, 12]),
    ("-3--1", [-3, -2, -1]),
    ("5,5,1-2", [1, 2, 5]),
])
def test_frame_ranges_parse_to_sorted_unique_frames(text: str, frames: list[int]) -> None:
    assert parse_frame_range(text) == frames


@pytest.mark.parametrize("text", ["", "a", "1-", "5-1", "1-10x0", "1-10x-2", "1..5", "1-1000000", "1,,2"])
def test_bad_frame_ranges_raise_frame_range_error(text: str) -> None:
    with pytest.raises(FrameRangeError):
        parse_frame_range(text)


@pytest.mark.parametrize("frames", [[1], [1, 2, 3], [1, 3, 5, 6, 7, 20], [-2, 0, 2, 4], [1, 2, 4, 8, 16]])
def test_format_frame_range_round_trips(frames: list[int]) -> None:
    assert parse_frame_range(format_frame_range(frames)) == frames
