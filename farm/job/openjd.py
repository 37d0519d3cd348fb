"""Open Job Description (2023-09) export and import of Tessera jobs.

Export writes a template that `openjd run` can execute on a machine with `tessera`:
one Render step whose task parameters are the frames (and the tile or the sample pass),
plus an Assemble step for tile and sample-pass jobs that runs `python -m farm.manager.assembly`.
Import accepts templates of that same shape (a step running `tessera render` with
Tessera's flags) and turns them back into a JobSpec; anything else is refused with a
message saying what was expected.
"""

from __future__ import annotations

import shlex
from typing import Any

from openjd.model import DecodeValidationError, decode_job_template

from tessera.farm.errors import JobSpecError
from tessera.farm.job.spec import JobSpec, SplitMode, job_frames
from tessera.renderer.frames import format_frame_range

SPEC_VERSION = "jobtemplate-2023-09"
DEFAULT_OUTPUT = "beauty.$F4.exr"


def _openjd_range(frames: list[int]) -> str:
    # OpenJD range expressions use `a-b:step`; ours also allow `x` (renderer/frames.py).
    return format_frame_range(frames).replace("x", ":")


def _render_args(spec: JobSpec) -> list[str]:
    o = spec.overrides
    args = ["render", "{{Param.Stage}}"]
    if o.settings_prim:
        args += ["-s", o.settings_prim]
    if o.camera:
        args += ["-c", o.camera]
    if o.resolution:
        args += ["-r", str(o.resolution[0]), str(o.resolution[1])]
    if o.samples and spec.split.mode is not SplitMode.samples:
        args += ["--samples", str(o.samples)]
    if o.seed is not None and spec.split.mode is not SplitMode.samples:
        args += ["--seed", str(o.seed)]
    return args


def export_template(spec: JobSpec, *, stage: str | None = None) -> dict[str, Any]:
    """A validated OpenJD job template equivalent to `spec`."""
    frames = spec.frame_list()
    output = (spec.outputs or [DEFAULT_OUTPUT])[0]
    stage = stage or spec.stage
    stage_param: dict[str, Any] = {"name": "Stage", "type": "PATH", "objectType": "FILE", "dataFlow": "IN",
                                   "description": f"the USD stage (on the farm: {stage})"}
    # OpenJD joins PATH defaults to the template's folder, so only a relative stage (a
    # bundle's) can be a default; an absolute one is given with `-p Stage=...`.
    if not stage.startswith("/"):
        stage_param["default"] = stage
    params: list[dict[str, Any]] = [
        stage_param,
        {"name": "OutputDir", "type": "PATH", "objectType": "DIRECTORY", "dataFlow": "OUT", "default": "./out"},
    ]
    task_params: list[dict[str, Any]] = []
    args = _render_args(spec)
    steps: list[dict[str, Any]] = []
    split = spec.split
    if split.mode is SplitMode.frames and split.chunk_size == 1:
        task_params.append({"name": "Frame", "type": "INT", "range": _openjd_range(frames)})
        args += ["-f", "{{Task.Param.Frame}}", "-o", "{{Param.OutputDir}}/" + output]
        combination = None
    elif split.mode is SplitMode.frames:
        chunks = [frames[i : i + split.chunk_size] for i in range(0, len(frames), split.chunk_size)]
        task_params.append({"name": "Frames", "type": "STRING", "range": [format_frame_range(c) for c in chunks]})
        args += ["--frame-range", "{{Task.Param.Frames}}", "-o", "{{Param.OutputDir}}/" + output]
        combination = None
    elif split.mode is SplitMode.tiles:
        count = split.tiles_x * split.tiles_y
        task_params += [{"name": "Frame", "type": "INT", "range": _openjd_range(frames)},
                        {"name": "Tile", "type": "INT", "range": f"0-{count - 1}"}]
        args += ["-f", "{{Task.Param.Frame}}", "--tile-count", str(split.tiles_x), str(split.tiles_y),
                 "--tile-index", "{{Task.Param.Tile}}",
                 # The renderer replaces <TILE> with the tile index (renderer.output).
                 "-o", "{{Param.OutputDir}}/parts/f{{Task.Param.Frame}}_p<TILE>.exr"]
        combination = "Frame * Tile"
    else:
        from tessera.farm.job.split import plan_tasks

        plans = [p for p in plan_tasks(spec) if p.frames == [frames[0]]]
        task_params += [
            {"name": "Frame", "type": "INT", "range": _openjd_range(frames)},
            {"name": "Pass", "type": "INT", "range": [p.payload["pass"] for p in plans]},
            {"name": "Samples", "type": "INT", "range": [p.payload["samples"] for p in plans]},
            {"name": "Seed", "type": "INT", "range": [p.payload["seed"] for p in plans]},
        ]
        args += ["-f", "{{Task.Param.Frame}}", "--samples", "{{Task.Param.Samples}}", "--seed", "{{Task.Param.Seed}}",
                 "-o", "{{Param.OutputDir}}/parts/f{{Task.Param.Frame}}_p{{Task.Param.Pass}}.exr"]
        combination = "Frame * (Pass, Samples, Seed)"
    space: dict[str, Any] = {"taskParameterDefinitions": task_params}
    if combination:
        space["combination"] = combination
    steps.append({"name": "Render", "parameterSpace": space,
                  "script": {"actions": {"onRun": {"command": "tessera", "args": args}}}})
    if split.mode in (SplitMode.tiles, SplitMode.samples):
        mode_args = (["tiles"] if split.mode is SplitMode.tiles
                     else ["passes", "--weights", ",".join(str(s) for s in split.passes or [])])
        steps.append({
            "name": "Assemble",
            "dependencies": [{"dependsOn": "Render"}],
            "parameterSpace": {"taskParameterDefinitions": [
                {"name": "Frame", "type": "INT", "range": _openjd_range(frames)}]},
            "script": {"actions": {"onRun": {"command": "python", "args": [
                "-m", "tessera.farm.manager.assembly", *mode_args, "--parts", "{{Param.OutputDir}}/parts",
                "--frame", "{{Task.Param.Frame}}", "--out", "{{Param.OutputDir}}/" + output]}}},
        })
    template = {"specificationVersion": SPEC_VERSION, "name": spec.name, "parameterDefinitions": params, "steps": steps}
    try:
        decode_job_template(template=template)
    except DecodeValidationError as exc:  # a bug here, not a user error
        raise AssertionError(f"exported OpenJD template is invalid: {exc}") from exc
    return template


def _values(definition: Any) -> list[Any]:
    rng = definition.range
    if isinstance(rng, list):
        return [v if isinstance(v, str) else int(v) for v in rng]
    return job_frames(str(rng))


def import_template(template: dict[str, Any], parameters: dict[str, str] | None = None) -> JobSpec:
    """A JobSpec from an OpenJD template of the shape `export_template` writes."""
    try:
        job_template = decode_job_template(template=template)
    except DecodeValidationError as exc:
        raise JobSpecError(f"not a valid OpenJD job template: {exc}") from None
    parameters = dict(parameters or {})
    defaults = {p.name: getattr(p, "default", None) for p in (job_template.parameterDefinitions or [])}
    render = next((s for s in job_template.steps
                   if s.script.actions.onRun.command == "tessera"
                   and (s.script.actions.onRun.args or [None])[0] == "render"),
                  None)
    if render is None:
        raise JobSpecError("the template has no step whose onRun is `tessera render ...`; Tessera imports only "
                           "templates of the shape it exports (see docs/job-spec.md)")
    args = [str(a) for a in render.script.actions.onRun.args or []]
    space = {d.name: d for d in (render.parameterSpace.taskParameterDefinitions if render.parameterSpace else [])}

    def param(value: str) -> str:
        for name in defaults:
            token = "{{Param." + name + "}}"
            if token in value:
                got = parameters.get(name, defaults[name])
                if got is None:
                    raise JobSpecError(f"job parameter {name} has no value and no default")
                value = value.replace(token, str(got))
        return value

    spec: dict[str, Any] = {"name": job_template.name, "overrides": {}, "split": {"mode": "frames"}}
    i = 1
    stage = None
    while i < len(args):
        arg = args[i]
        nxt = args[i + 1] if i + 1 < len(args) else None
        if arg in ("-f", "--frame-range"):
            if nxt == "{{Task.Param.Frame}}" and "Frame" in space:
                spec["frames"] = format_frame_range(_values(space["Frame"]))
            elif nxt == "{{Task.Param.Frames}}" and "Frames" in space:
                chunks = [job_frames(c) for c in _values(space["Frames"])]
                spec["frames"] = format_frame_range([f for c in chunks for f in c])
                spec["split"] = {"mode": "frames", "chunk_size": max(len(c) for c in chunks)}
            elif nxt and "{{" not in nxt:
                spec["frames"] = nxt
            else:
                raise JobSpecError(f"unsupported frame argument {nxt!r}")
            i += 2
        elif arg == "--tile-count":
            spec["split"] = {"mode": "tiles", "tiles_x": int(args[i + 1]), "tiles_y": int(args[i + 2])}
            i += 3
        elif arg == "--tile-index":
            i += 2
        elif arg == "--samples":
            if nxt == "{{Task.Param.Samples}}" and "Samples" in space:
                spec["split"] = {"mode": "samples", "passes": [int(v) for v in _values(space["Samples"])]}
            else:
                spec["overrides"]["samples"] = int(nxt or 0)
            i += 2
        elif arg == "--seed":
            if nxt == "{{Task.Param.Seed}}" and "Seed" in space:
                spec["overrides"]["seed"] = int(_values(space["Seed"])[0])
            else:
                spec["overrides"]["seed"] = int(nxt or 0)
            i += 2
        elif arg == "-s":
            spec["overrides"]["settings_prim"] = nxt
            i += 2
        elif arg == "-c":
            spec["overrides"]["camera"] = nxt
            i += 2
        elif arg == "-r":
            spec["overrides"]["resolution"] = [int(args[i + 1]), int(args[i + 2])]
            i += 3
        elif arg == "-o":
            name = (nxt or "").rsplit("/", 1)[-1]
            if "{{" not in name:
                spec["outputs"] = [name]
            i += 2
        elif stage is None and not arg.startswith("-"):
            stage = param(arg)
            i += 1
        else:
            raise JobSpecError(
                f"unsupported `tessera render` argument {arg!r} in the template (shlex: {shlex.join(args)})")
    if stage is None:
        raise JobSpecError("the render step names no stage")
    if spec["split"]["mode"] in ("tiles", "samples"):
        for step in job_template.steps:
            if step is not render and step.script.actions.onRun.args:
                tail = [str(a) for a in step.script.actions.onRun.args]
                if "--out" in tail:
                    name = tail[tail.index("--out") + 1].rsplit("/", 1)[-1]
                    if "{{" not in name:
                        spec["outputs"] = [name]
    spec["stage"] = stage
    try:
        return JobSpec.model_validate(spec)
    except Exception as exc:
        raise JobSpecError(f"the template does not describe a valid Tessera job: {exc}") from None
