"""Per-tile cost estimates: which lease asks for a probe, and recording what it measured.

Tiles of one frame can differ tenfold in cost (sky against a lit floor). Leased in index
order, the last costly tiles keep one worker busy while the others have nothing left;
leased costliest first (longest-processing-time-first), the cheap ones fill in at the
end. The estimates come from the frame's first leased tile: its worker has the scene
loaded and runs a cheap probe of the whole frame in its render subprocess
(renderer/tile_costs.py) before it renders the tile, and sends one relative cost per tile
while the tile renders. The scheduler orders a frame's queued tiles by them
(farm/manager/scheduler.py); a frame without estimates keeps index order. Frame jobs and sample
passes never probe.
"""

from __future__ import annotations

import math

from sqlalchemy import or_, select
from sqlalchemy.orm import Session

from tessera.farm.errors import ForbiddenError, JobSpecError
from tessera.farm.state_machine.states import TaskState
from tessera.farm.store.db import Task


def _tile_grid(task: Task) -> tuple[int, int, int] | None:
    payload = task.payload or {}
    if payload.get("kind") != "tile" or task.frame_key is None:
        return None
    tiles_x, tiles_y, index = (int(v) for v in payload["tile"])
    return tiles_x, tiles_y, index


def wants_probe(session: Session, task: Task) -> bool:
    """Whether the worker just given `task` should probe its frame's tile costs: it is a
    tile, the first of its frame to be leased, and the frame has no estimates yet. (A
    probe whose worker died before sending it is asked of the frame's next lease.)"""
    if task.cost_estimate is not None or _tile_grid(task) is None:
        return False  # the frame was probed (every lease after the first few asks no more)
    started_or_probed = select(Task.id).where(
        Task.job_id == task.job_id, Task.frame_key == task.frame_key, Task.id != task.id,
        or_(Task.state != TaskState.queued, Task.cost_estimate.is_not(None)))
    return not session.scalar(select(started_or_probed.exists()))


def record(session: Session, task: Task, frame: int, costs: list[float]) -> int:
    """Store a probe's costs (one per tile of the grid, in tile index order) on the
    tasks of `task`'s frame; returns how many tasks got one."""
    grid = _tile_grid(task)
    if grid is None or task.frame_key != frame:
        raise ForbiddenError(f"task {task.id} is not a tile of frame {frame}")
    tiles_x, tiles_y, _ = grid
    if len(costs) != tiles_x * tiles_y:
        raise JobSpecError(f"{len(costs)} tile costs for a {tiles_x}x{tiles_y} grid")
    if not all(math.isfinite(c) and c >= 0 for c in costs):
        raise JobSpecError("tile costs must be finite and not negative")
    tasks = session.scalars(select(Task).where(Task.job_id == task.job_id, Task.frame_key == frame))
    updated = 0
    for tile in tasks:
        tile_grid = _tile_grid(tile)
        if tile_grid is not None and tile_grid[:2] == (tiles_x, tiles_y):
            tile.cost_estimate = float(costs[tile_grid[2]])
            updated += 1
    return updated
