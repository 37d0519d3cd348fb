"""The job spec: what a user submits, as a pydantic model.

The JSON Schema of `JobSpec` is published as schemas/job.schema.json (see
`python -m farm.job.spec`); unknown fields are rejected so that a typo (`prority`) is a 422,
not a silently ignored setting.
"""

from __future__ import annotations

import json
import re
import sys
from enum import Enum
from pathlib import Path, PurePosixPath
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from tessera.farm.errors import FrameRangeError, OutputPathError
from tessera.renderer import frames as frame_grammar

SCHEMA_PATH = Path(__file__).resolve().parents[2] / "schemas" / "job.schema.json"

# allow_inf_nan: an infinite timeout is not a timeout, and a NaN cannot be sent back as JSON.
_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

# Frames are keyed by a 32-bit integer column in the store.
FRAME_MIN, FRAME_MAX = -(2**31), 2**31 - 1

# Output names may use the renderer's frame tokens ($F4, ${F4}, <F4>, %04d, $FF:
# renderer/frames.py), hence $ { } < > % beside the portable file name characters.
_SAFE_NAME_PART = re.compile(r"^[A-Za-z0-9_.\-${}<>%]+$")


class SplitMode(str, Enum):
    frames = "frames"  # one task per frame or per chunk of frames
    tiles = "tiles"  # each frame cut into tiles_x * tiles_y tasks, assembled on the server
    samples = "samples"  # each frame rendered as sample passes merged by weight


class Split(BaseModel):
    """How a job is cut into tasks."""

    model_config = _STRICT

    mode: SplitMode = SplitMode.frames
    chunk_size: Annotated[int, Field(ge=1, le=1000)] = Field(
        1, description="frames per task (mode=frames)"
    )
    tiles_x: Annotated[int, Field(ge=1, le=64)] = Field(1, description="columns (mode=tiles)")
    tiles_y: Annotated[int, Field(ge=1, le=64)] = Field(1, description="rows (mode=tiles)")
    passes: list[Annotated[int, Field(ge=1, le=1_000_000)]] | None = Field(
        None,
        description="samples of each pass (mode=samples); the passes are merged with "
        "weights proportional to their sample counts",
        max_length=256,
    )

    @model_validator(mode="after")
    def _consistent(self) -> Split:
        if self.mode is SplitMode.tiles and self.tiles_x * self.tiles_y < 2:
            raise ValueError("mode=tiles needs tiles_x * tiles_y >= 2")
        if self.mode is SplitMode.samples and (not self.passes or len(self.passes) < 2):
            raise ValueError("mode=samples needs a list of at least 2 pass sample counts")
        if self.mode is not SplitMode.samples and self.passes is not None:
            raise ValueError("passes is only meaningful with mode=samples")
        if self.mode is not SplitMode.frames and self.chunk_size != 1:
            raise ValueError("chunk_size is only meaningful with mode=frames")
        return self


class Overrides(BaseModel):
    """Render-settings overrides; the stage's UsdRender prims provide everything else."""

    model_config = _STRICT

    settings_prim: str | None = Field(None, description="RenderSettings prim path")
    camera: str | None = Field(None, description="camera prim path")
    resolution: tuple[Annotated[int, Field(ge=1, le=32768)], Annotated[int, Field(ge=1, le=32768)]] | None = None
    samples: Annotated[int, Field(ge=1, le=1_000_000)] | None = None
    seed: Annotated[int, Field(ge=0, lt=2**31)] | None = None

    @field_validator("settings_prim", "camera")
    @classmethod
    def _prim_path(cls, value: str | None) -> str | None:
        if value is not None and not value.startswith("/"):
            raise ValueError(f"prim path {value!r} must be absolute (start with /)")
        return value


def refuse_nul(value: object, where: str = "") -> None:
    """ValueError if a string anywhere in `value` holds a NUL: PostgreSQL cannot store one
    in a text column, and no path or name has one."""
    if isinstance(value, str):
        if "\x00" in value:
            raise ValueError(f"{where or 'a string'} contains a NUL character")
    elif isinstance(value, dict):
        for key, item in value.items():
            refuse_nul(key, f"{where}.{key}" if where else str(key))
            refuse_nul(item, f"{where}.{key}" if where else str(key))
    elif isinstance(value, (list, tuple)):
        for item in value:
            refuse_nul(item, where)


def check_output_name(name: str) -> str:
    """An output name relative to the job's output folder that cannot escape it."""
    if not name or "\\" in name or "\x00" in name:
        raise OutputPathError(f"bad output name {name!r}")
    path = PurePosixPath(name)
    if path.is_absolute() or any(part in ("..", ".", "") for part in name.split("/")):
        raise OutputPathError(f"output name {name!r} must stay inside the job's output folder")
    if not all(_SAFE_NAME_PART.match(part) for part in path.parts):
        raise OutputPathError(f"output name {name!r} has characters outside [A-Za-z0-9_.-]")
    if path.suffix.lower() != ".exr":
        raise OutputPathError(f"output name {name!r} must end in .exr")
    return name


def job_frames(text: str) -> list[int]:
    """The frames of a job's `frames` expression (renderer/frames.py's grammar, whole
    frames only), or the farm's FrameRangeError."""
    try:
        frames = frame_grammar.parse_whole_frame_range(text)
    except frame_grammar.FrameRangeError as exc:
        raise FrameRangeError(exc.message) from None
    if frames and (frames[0] < FRAME_MIN or frames[-1] > FRAME_MAX):
        raise FrameRangeError(f"frame range {text!r} has frames outside {FRAME_MIN}..{FRAME_MAX}")
    return frames


class JobSpec(BaseModel):
    """A render job. `stage` is a path on shared storage, or, for an uploaded bundle, the
    stage's path inside the bundle (the server fills `bundle`)."""

    model_config = _STRICT

    name: Annotated[str, Field(min_length=1, max_length=200)]
    stage: Annotated[str, Field(min_length=1, max_length=4096)]
    bundle: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")] | None = Field(
        None, description="sha256 of an uploaded bundle; set by the server on upload"
    )
    frames: str = Field("1", description="frame range: `1-100`, `1-100x2`, `1,5,9`")
    overrides: Overrides = Overrides()
    split: Split = Split()
    outputs: list[str] | None = Field(
        None,
        description="output file name per RenderProduct, relative to the job's output "
        "folder, with frame tokens ($F4, <F4>, %04d); default: the products' own file names",
        max_length=32,
    )
    stall_timeout: Annotated[float, Field(gt=0, le=7 * 24 * 3600)] | None = Field(
        None, description="seconds a render may go without progress before it is stopped and failed"
    )
    output_dir: Annotated[str, Field(max_length=4096)] | None = Field(
        None,
        description="absolute folder on shared storage (inside a shared root) where finished frames "
        "are written, by the workers directly for frame jobs and by the server's assembler for "
        "tile and sample-pass jobs; default: uploaded into the job's folder on the server",
    )
    priority: Annotated[int, Field(ge=0, le=100)] = 50
    max_retries: Annotated[int, Field(ge=0, le=100)] = 3
    task_timeout: Annotated[float, Field(gt=0, le=7 * 24 * 3600)] | None = Field(
        None, description="seconds a task may run before it is failed"
    )
    max_workers: Annotated[int, Field(ge=1, le=100_000)] | None = Field(
        None, description="at most this many tasks of the job run at once (licenses, storage bandwidth)"
    )
    pool: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.\-]{1,64}$")] = "default"
    tags: list[Annotated[str, Field(pattern=r"^[A-Za-z0-9_.\-:]{1,64}$")]] = Field(
        default_factory=list, description="a worker must carry every tag to take a task"
    )
    depends_on: list[Annotated[str, Field(pattern=r"^[A-Za-z0-9]{1,32}$")]] = Field(
        default_factory=list, max_length=100,
        description="ids of jobs that must complete first: the job is `waiting` until then, and fails (or is "
        "cancelled) if one of them fails (or is cancelled)",
    )
    kind: Literal["render"] = "render"

    @model_validator(mode="before")
    @classmethod
    def _no_nul(cls, data: object) -> object:
        refuse_nul(data)
        return data

    @field_validator("frames")
    @classmethod
    def _frames(cls, value: str) -> str:
        try:
            job_frames(value)
        except FrameRangeError as exc:
            raise ValueError(exc.message) from None
        return value

    @field_validator("outputs")
    @classmethod
    def _outputs(cls, value: list[str] | None) -> list[str] | None:
        if value is not None:
            for name in value:
                try:
                    check_output_name(name)
                except OutputPathError as exc:
                    raise ValueError(exc.message) from None
        return value

    @field_validator("output_dir")
    @classmethod
    def _output_dir(cls, value: str | None) -> str | None:
        if value is not None and (not value.startswith("/") or "\x00" in value):
            raise ValueError(f"output_dir {value!r} must be an absolute path")
        return value

    def frame_list(self) -> list[int]:
        return job_frames(self.frames)


def write_schema(path: Path = SCHEMA_PATH) -> str:
    text = json.dumps(JobSpec.model_json_schema(), indent=2, sort_keys=True) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


if __name__ == "__main__":
    write_schema(Path(sys.argv[1]) if len(sys.argv) > 1 else SCHEMA_PATH)
