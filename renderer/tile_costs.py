"""A cheap estimate of what each tile of a frame costs to render.

The farm leases the tiles of a frame costliest first (longest-processing-time-first
scheduling), so that the cheap tiles fill in at the end and the workers finish together
instead of one of them rendering the last expensive tile alone.

The probe renders the frame at a reduced resolution with a few samples, one core call per
tile window, and takes each call's CPU time on the calling thread as that tile's cost: a
busy machine preempts the probe, which stretches wall time, but does not make one tile
look dearer than another. It costs about `BUDGET_SECONDS` of CPU whatever the frame's
resolution and sample count, and at most about `FRAME_SHARE` of the frame's own cost (a
first pass at one sample sizes the next two, or shows they are not worth it). The estimates
are relative: only their order and ratios mean anything. The probe renders with one
thread (a window of a few dozen pixels is too small to share) and changes nothing a
later render reads, so tiles rendered after it stay bit-identical to a one-process render.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from tessera.renderer import _core
from tessera.renderer._usd import Usd
from tessera.renderer.session import tile_window

if TYPE_CHECKING:
    from tessera.renderer.session import RenderSession

PROBE_PIXELS = 4096  # pixels of the reduced frame
MIN_TILE_PIXELS = 16  # at least this many per tile, for frames cut very finely
BUDGET_SECONDS = 0.03  # CPU time of the whole probe, about
FRAME_SHARE = 0.01  # of the frame's render cost as the first pass predicts it
MAX_SAMPLES = 16  # of the later passes (a trivially cheap scene needs no more precision)


@dataclass(frozen=True)
class TileCosts:
    costs: list[float]  # relative, one per tile in index order
    seconds: float  # wall time of the probe, without the scene's sync to the frame
    sync_seconds: float  # bringing the scene to the frame: what the tile's render would do anyway


def probe_tile_costs(session: RenderSession, frame: float, tiles: tuple[int, int], *,
                     budget_seconds: float = BUDGET_SECONDS) -> TileCosts:
    """Relative render cost of each tile (index order, as `render_frame`'s `tile`) of a
    `tiles` = (tiles_x, tiles_y) grid over the frame's data window."""
    tiles_x, tiles_y = tiles
    count = tiles_x * tiles_y
    time_code = Usd.TimeCode(float(frame))
    started = time.perf_counter()
    spec = session.render_spec(frame)
    session.delegate.update(time_code)  # what render_frame does first; a no-op for it after this
    # The first product's view: products seen through other views are rare, and what
    # makes a tile dear (what it sees) is mostly the same for all of them.
    view = session.resolve_view(spec.products[0].view, frame)
    sink = session.delegate.sink
    sink.set_camera(view.render_camera or view.camera)
    sink.commit()
    synced = time.perf_counter()

    width, height = view.render_size or (view.width, view.height)
    dx0, dy0, dx1, dy1 = view.data_window
    pixels = max(PROBE_PIXELS, MIN_TILE_PIXELS * count)
    scale = min(1.0, math.sqrt(pixels / ((dx1 - dx0) * (dy1 - dy0))))
    probe_w, probe_h = max(1, round(width * scale)), max(1, round(height * scale))
    left, top = view.pad
    windows = []
    for index in range(count):
        x0, y0, x1, y1 = tile_window(view.data_window, (tiles_x, tiles_y, index))
        px0 = min(int((x0 + left) * scale), probe_w - 1)
        py0 = min(int((y0 + top) * scale), probe_h - 1)
        px1 = max(px0 + 1, min(probe_w, math.ceil((x1 + left) * scale)))
        py1 = max(py0 + 1, min(probe_h, math.ceil((y1 + top) * scale)))
        windows.append((px0, py0, px1, py1))

    def settings_for(samples: int) -> _core.RenderSettings:
        return _core.RenderSettings(
            width=probe_w, height=probe_h, samples=samples, max_depth=spec.max_depth, seed=spec.seed,
            frame=float(frame), clamp_indirect=spec.clamp_indirect, roulette_depth=spec.roulette_depth,
            filter=spec.pixel_filter, filter_width=spec.pixel_filter_width, threads=1)

    def one_pass(samples: int) -> list[float]:
        settings = settings_for(samples)
        costs = []
        for window in windows:
            began = time.thread_time()  # a one-thread arena runs on this thread
            _core.render(sink.scene, settings, window=window, aovs=["color"])
            costs.append(time.thread_time() - began)
        return costs

    # Untimed, once over the whole reduced frame: a fresh scene's first rays pay one-off
    # costs (tens of ms) that would otherwise land on whichever tile met them first.
    _core.render(sink.scene, settings_for(1), window=(0, 0, probe_w, probe_h), aovs=["color"])
    first = one_pass(1)
    spent = sum(first)
    # The first pass costs about a sample of every probe pixel: the frame, scale^-2 times
    # the pixels at spec.samples, about spent * spec.samples / scale^2.
    budget = min(budget_seconds, FRAME_SHARE * spent * spec.samples / scale**2)
    if spent >= budget:  # one pass is all the probe may cost
        costs = first
    else:
        # Two passes as dear as the budget allows, and the cheaper of each tile's two
        # times: an interrupt or a page fault inflates one measurement, rarely both.
        samples = max(1, min(MAX_SAMPLES, int((budget - spent) / (2 * spent)))) if spent > 0 else MAX_SAMPLES
        again = first if samples == 1 else one_pass(samples)
        costs = [min(a, b) for a, b in zip(again, one_pass(samples), strict=True)]
    return TileCosts(costs, time.perf_counter() - synced, synced - started)
