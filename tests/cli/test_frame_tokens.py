"""`tessera render`'s frame ranges and output tokens, against the table `tessera submit`
is checked with (tests/frame_cases.py), through the command itself (--dry-run prints
each frame and the paths it would write)."""

import pytest
from frame_cases import BAD_RANGES, FRACTIONAL_RANGES, RANGES, TOKENS
from stagekit import camera, new_stage, quad, render_settings

from tessera.renderer.cli.main import main
from tessera.renderer.errors import ExitCode, UsageError
from tessera.renderer.frames import expand_frame_tokens, frame_sequence


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("frames") / "scene.usda"
    stage = new_stage(path)
    quad(stage, "/Floor")
    camera(stage)
    render_settings(stage, resolution=(8, 6), samples=1, camera_path="/Camera",
                    products=[("Beauty", "beauty.$F4.exr", [("color", "color", "color4f")])])
    stage.GetRootLayer().Save()
    return path


def planned(capsys, scene, *argv) -> tuple[int, dict[float, str]]:
    """`tessera render SCENE --dry-run ARGV`: its exit code and {frame: first path}."""
    code = main(["render", str(scene), "--dry-run", *map(str, argv)])
    plan = {}
    for line in capsys.readouterr().out.splitlines():
        if line.startswith("frame "):
            frame, paths = line[len("frame "):].split(": ", 1)
            plan[float(frame)] = paths.split(" ")[0]
    return code, plan


@pytest.mark.parametrize(("text", "frames"), RANGES + FRACTIONAL_RANGES)
def test_frame_ranges_render_the_table_frames(capsys, scene, text, frames):
    code, plan = planned(capsys, scene, f"--frame-range={text}")
    assert code == ExitCode.OK
    assert list(plan) == frames


@pytest.mark.parametrize("text", BAD_RANGES)
def test_bad_frame_ranges_are_usage_errors(capsys, scene, text):
    code, plan = planned(capsys, scene, f"--frame-range={text}")
    assert code == ExitCode.USAGE and plan == {}


@pytest.mark.parametrize(("template", "frame", "expected"), TOKENS + [
    ("beauty.$FF.exr", 12.5, "beauty.12.5.exr"),  # fractional frames: tessera render only
    ("beauty.$F4.exr", 12.5, "beauty.0012.exr"),  # $F is the integer frame
])
def test_output_paths_expand_the_table_tokens(capsys, scene, tmp_path, template, frame, expected):
    code, plan = planned(capsys, scene, f"--frame={frame}", "-o", tmp_path / template)
    assert code == ExitCode.OK
    assert plan == {frame: str(tmp_path / expected)}


def test_accumulated_float_increments_still_name_the_right_frame():
    frame = sum([0.1] * 30)  # 2.9999999999999996: frame 3, not 2
    assert expand_frame_tokens("$F4", frame) == "0003"
    assert expand_frame_tokens("$F4", 1 + 0.1 * 20) == "0003"


def test_frame_sequence_is_husks_start_count_increment():
    assert frame_sequence(10, 3, 5) == [10, 15, 20]
    with pytest.raises(UsageError):
        frame_sequence(1, 0)
