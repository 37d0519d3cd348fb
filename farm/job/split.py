"""Cutting a job into tasks (the split modes of the job spec).

A task's `payload` is what a worker needs to render it and nothing more: the frames, the
tile (tiles_x, tiles_y, index) of the renderer's tile mode, or the sample pass (samples,
seed, weight). Tiles and passes of one frame share a `frame_key` so the server knows when
a frame is complete and can be assembled.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from tessera.farm.job.spec import JobSpec, SplitMode

# Seeds of sample passes are derived from the job seed so that a re-run is reproducible
# and no two passes of a frame share a sample sequence.
PASS_SEED_STRIDE = 7919


@dataclass(frozen=True)
class TaskPlan:
    index: int
    name: str
    frames: list[int]
    payload: dict[str, Any] = field(default_factory=dict)
    frame_key: int | None = None  # set when this task is one part of a frame to assemble


def plan_tasks(spec: JobSpec) -> list[TaskPlan]:
    frames = spec.frame_list()
    split = spec.split
    plans: list[TaskPlan] = []
    if split.mode is SplitMode.frames:
        for start in range(0, len(frames), split.chunk_size):
            chunk = frames[start : start + split.chunk_size]
            name = f"frame {chunk[0]}" if len(chunk) == 1 else f"frames {chunk[0]}-{chunk[-1]}"
            plans.append(TaskPlan(len(plans), name, chunk, {"kind": "frames"}))
    elif split.mode is SplitMode.tiles:
        count = split.tiles_x * split.tiles_y
        for frame in frames:
            for tile in range(count):
                payload = {"kind": "tile", "tile": [split.tiles_x, split.tiles_y, tile]}
                plans.append(
                    TaskPlan(len(plans), f"frame {frame} tile {tile}", [frame], payload, frame)
                )
    else:
        passes = split.passes or []
        total = sum(passes)
        base_seed = spec.overrides.seed or 0
        for frame in frames:
            for number, samples in enumerate(passes):
                payload = {
                    "kind": "samples",
                    "pass": number,
                    "samples": samples,
                    "seed": base_seed + number * PASS_SEED_STRIDE,
                    "weight": samples / total,
                }
                plans.append(
                    TaskPlan(len(plans), f"frame {frame} pass {number}", [frame], payload, frame)
                )
    return plans
