"""Open Job Description export (validated by openjd-model) and import of that shape."""

import pytest
from openjd.model import ParameterValue, ParameterValueType, create_job, decode_job_template

from tessera.farm.errors import JobSpecError
from tessera.farm.job.openjd import export_template, import_template
from tessera.farm.job.spec import JobSpec


@pytest.mark.parametrize("split", [
    {}, {"chunk_size": 3}, {"mode": "tiles", "tiles_x": 2, "tiles_y": 3}, {"mode": "samples", "passes": [8, 8, 16]},
])
def test_export_validates_and_imports_back_to_the_same_job(split: dict) -> None:
    spec = JobSpec(name="shot", stage="/show/sh010.usda", frames="1-10x2,20", split=split,
                   overrides={"camera": "/World/Cam", "resolution": (64, 32), "seed": 3}, outputs=["b.$F4.exr"])
    template = export_template(spec)
    decode_job_template(template=template)
    back = import_template(template, {"Stage": "/show/sh010.usda"})
    assert back.frame_list() == spec.frame_list()
    assert back.split == spec.split
    assert back.overrides == spec.overrides
    assert back.outputs == spec.outputs
    assert back.stage == spec.stage


def test_exported_tile_job_expands_to_one_openjd_task_per_tile_and_frame() -> None:
    spec = JobSpec(name="t", stage="/s.usda", frames="1-3", split={"mode": "tiles", "tiles_x": 2, "tiles_y": 2})
    template = decode_job_template(template=export_template(spec))
    job = create_job(job_template=template, job_parameter_values={
        "Stage": ParameterValue(type=ParameterValueType.PATH, value="/s.usda"),
        "OutputDir": ParameterValue(type=ParameterValueType.PATH, value="/tmp/out"),
    })
    render, assemble = job.steps
    assert len(list(render.parameterSpace.taskParameterDefinitions)) == 2
    assert assemble.dependencies[0].dependsOn == "Render"


def test_templates_of_another_shape_are_refused() -> None:
    other = {"specificationVersion": "jobtemplate-2023-09", "name": "x",
             "steps": [{"name": "S", "script": {"actions": {"onRun": {"command": "blender", "args": ["-b"]}}}}]}
    with pytest.raises(JobSpecError, match="tessera render"):
        import_template(other)
    with pytest.raises(JobSpecError, match="not a valid OpenJD"):
        import_template({"specificationVersion": "jobtemplate-2023-09", "name": "x", "steps": []})


def test_job_parameters_fill_the_stage() -> None:
    template = export_template(JobSpec(name="t", stage="/a.usda"))
    assert import_template(template, {"Stage": "/b.usda"}).stage == "/b.usda"
    with pytest.raises(JobSpecError, match="Stage has no value"):
        import_template(template)  # absolute paths cannot be OpenJD PATH defaults
    bundled = export_template(JobSpec(name="t", stage="shot/main.usda"))
    assert import_template(bundled).stage == "shot/main.usda"
