import json

import pytest
from pydantic import ValidationError

from tessera.farm.job.spec import SCHEMA_PATH, JobSpec
from tessera.farm.job.split import plan_tasks


def test_unknown_fields_are_rejected() -> None:
    with pytest.raises(ValidationError, match="prority"):
        JobSpec.model_validate({"name": "a", "stage": "/s.usda", "prority": 5})


def test_bad_frame_range_is_a_validation_error() -> None:
    with pytest.raises(ValidationError, match="ends before it starts"):
        JobSpec(name="a", stage="/s.usda", frames="10-1")


@pytest.mark.parametrize("name", ["../x.exr", "/abs.exr", "a/../../b.exr", "a\\b.exr", "noext", "sp ace.exr"])
def test_output_names_cannot_escape_the_job_folder(name: str) -> None:
    with pytest.raises(ValidationError):
        JobSpec(name="a", stage="/s.usda", outputs=[name])


@pytest.mark.parametrize("split", [
    {"mode": "tiles", "tiles_x": 1, "tiles_y": 1},
    {"mode": "samples", "passes": [8]},
    {"mode": "frames", "passes": [8, 8]},
    {"mode": "tiles", "tiles_x": 2, "chunk_size": 3},
])
def test_inconsistent_split_modes_are_rejected(split: dict) -> None:
    with pytest.raises(ValidationError):
        JobSpec.model_validate({"name": "a", "stage": "/s.usda", "split": split})


def test_split_modes_plan_the_expected_tasks() -> None:
    chunks = plan_tasks(JobSpec(name="a", stage="/s", frames="1-10", split={"chunk_size": 4}))
    assert [t.frames for t in chunks] == [[1, 2, 3, 4], [5, 6, 7, 8], [9, 10]]
    tiles = plan_tasks(JobSpec(name="a", stage="/s", frames="1-2", split={"mode": "tiles", "tiles_x": 2, "tiles_y": 3}))
    assert len(tiles) == 12 and {t.frame_key for t in tiles} == {1, 2}
    assert [t.payload["tile"] for t in tiles[:6]] == [[2, 3, i] for i in range(6)]
    passes = plan_tasks(JobSpec(name="a", stage="/s", frames="3", split={"mode": "samples", "passes": [8, 8, 16]}))
    assert [t.payload["weight"] for t in passes] == [0.25, 0.25, 0.5]
    assert len({t.payload["seed"] for t in passes}) == 3


def test_published_json_schema_is_current() -> None:
    assert json.loads(SCHEMA_PATH.read_text()) == JobSpec.model_json_schema(), \
        "schemas/job.schema.json is stale: run python -m farm.job.spec"
