"""`tessera submit`'s frame ranges and output tokens, against the table `tessera render`
is checked with (tests/frame_cases.py): what the CLI sends is what the server validates
(JobSpec) and names outputs with (product_output_name)."""

import pytest
from frame_cases import BAD_RANGES, FRACTIONAL_RANGES, RANGES, TOKENS
from pydantic import ValidationError

from tessera.farm.cli.submit import build_spec, parser
from tessera.farm.job.outputs import product_output_name
from tessera.farm.job.spec import JobSpec
from tessera.renderer.frames import format_frame_range, parse_whole_frame_range


def submitted(*argv: str) -> JobSpec:
    """The JobSpec the server builds from `tessera submit --shared /shots/s.usda ARGV`."""
    args = parser().parse_args(["--shared", "/shots/s.usda", *argv])
    return JobSpec.model_validate({**build_spec(args), "stage": args.stage})


@pytest.mark.parametrize(("text", "frames"), RANGES)
def test_submitted_frame_ranges_name_the_table_frames(text: str, frames: list[int]) -> None:
    assert submitted(f"--frames={text}").frame_list() == frames


@pytest.mark.parametrize("text", BAD_RANGES + [text for text, _ in FRACTIONAL_RANGES])
def test_bad_or_fractional_frame_ranges_are_refused_by_the_server(text: str) -> None:
    with pytest.raises(ValidationError, match="frames"):
        submitted(f"--frames={text}")


@pytest.mark.parametrize(("template", "frame", "expected"), TOKENS)
def test_submitted_output_names_expand_the_table_tokens(template: str, frame: int, expected: str) -> None:
    spec = submitted(f"--frames={frame}", "-o", template)
    assert product_output_name(spec.outputs, 0, None, frame) == expected


@pytest.mark.parametrize("frames", [[1], [1, 2, 3], [1, 3, 5, 6, 7, 20], [-2, 0, 2, 4], [1, 2, 4, 8, 16]])
def test_format_frame_range_round_trips(frames: list[int]) -> None:
    """OpenJD export writes frame lists with it (farm/job/openjd.py)."""
    assert parse_whole_frame_range(format_frame_range(frames)) == frames
