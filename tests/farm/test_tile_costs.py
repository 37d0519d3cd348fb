"""Tiles of a frame are leased costliest first once a worker's probe has estimated them:
the probe ranks costly tiles above cheap ones, leaves the tiles' pixels unchanged, and the
scheduler (on SQLite and PostgreSQL) and a real server and worker act on its estimates."""

import time
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from farmtest import SCENES, FarmServer, write_fake_stage
from test_states import make_job, make_worker

from tessera.farm.manager import dispatch
from tessera.farm.manager.config import FarmConfig
from tessera.farm.state_machine.tasks import complete_task
from tessera.farm.store.db import Store, Task
from tessera.renderer.session import RenderOverrides, RenderSession
from tessera.renderer.tile_costs import probe_tile_costs

HORIZON = SCENES / "horizon.usda"  # top half empty sky, bottom half lit floor
GRID = (2, 4)  # tiles 0-3 see sky, 4-7 floor


def _session(tmp_path: Path, name: str) -> RenderSession:
    # A frame of about a second: the probe may spend ~1 % of that, enough for its two passes.
    return RenderSession(HORIZON, RenderOverrides(threads=1, resolution=(192, 144), samples=64,
                                                  output_paths=[str(tmp_path / f"{name}.$F4.exr")]))


def test_the_probe_ranks_costly_tiles_above_cheap_ones(tmp_path: Path) -> None:
    session = _session(tmp_path, "probe")
    estimates = probe_tile_costs(session, 1.0, GRID).costs  # on a fresh session, as a worker's first tile does
    started = time.thread_time()
    probe_tile_costs(session, 1.0, GRID)
    probe_cpu = time.thread_time() - started  # without the scene's first sync and first rays
    session.render_frame(1.0, tile=(*GRID, 0))  # the first render's one-off costs (EXR writer) apart
    real = []  # what each tile really costs (one thread: the CPU time of this thread)
    for index in range(GRID[0] * GRID[1]):
        started = time.thread_time()
        session.render_frame(1.0, tile=(*GRID, index))
        real.append(time.thread_time() - started)
    sky, floor = slice(0, 4), slice(4, 8)
    assert min(real[floor]) > 2 * max(real[sky]), real  # the scene is as uneven as it means to be
    assert min(estimates[floor]) > max(estimates[sky]), (estimates, real)
    assert probe_cpu < 0.2 * sum(real), (probe_cpu, sum(real))  # cheap next to what it orders


def test_a_tile_rendered_after_the_probe_is_bit_identical(tmp_path: Path) -> None:
    probed = _session(tmp_path, "probed")
    probe_tile_costs(probed, 1.0, GRID)
    (after_probe,) = probed.render_frame(1.0, tile=(*GRID, 5)).outputs
    (plain,) = _session(tmp_path, "plain").render_frame(1.0, tile=(*GRID, 5)).outputs

    def pixels(path: Path) -> np.ndarray:
        image = oiio.ImageInput.open(str(path))
        data = image.read_image(0, 0, 0, image.spec().nchannels, "float")
        image.close()
        return data

    assert np.array_equal(pixels(after_probe).view(np.uint32), pixels(plain).view(np.uint32))


def test_a_frames_tiles_are_leased_costliest_first_once_estimated(store: Store, tmp_path: Path) -> None:
    make_job(store, name="tiles", frames="1-2", split={"mode": "tiles", "tiles_x": 2, "tiles_y": 2})
    a, b = make_worker(store, "a"), make_worker(store, "b")
    config = FarmConfig(data_dir=tmp_path)

    def offer(worker: str) -> dispatch.LeaseOffer | None:
        return dispatch.lease(store, config, worker_id=worker, token_id="t", warm_job_id=None)

    first, second = offer(a), offer(b)
    assert first and second and [first.payload["tile"][2], second.payload["tile"][2]] == [0, 1]  # index order
    assert (first.probe_tile_costs, second.probe_tile_costs) == (True, False)  # the frame's first tile probes
    assert dispatch.record_tile_costs(store, worker_id=a, token_id="t", task_id=first.task_id,
                                      lease_id=first.lease_id, frame=1, costs=[1.0, 5.0, 3.0, 9.0]) == 4
    order = []
    while (got := offer(a)) is not None:
        order.append((got.frames[0], got.payload["tile"][2], got.probe_tile_costs))
        with store.session() as s:
            complete_task(s, got.task_id, a, got.lease_id, render_seconds=0.1)
    # Frame 1's queued tiles costliest first (3 before 2); frame 2, not probed yet, in index
    # order after it, its first tile asked to probe.
    assert order == [(1, 3, False), (1, 2, False), (2, 0, True), (2, 1, False), (2, 2, False), (2, 3, False)]
    with store.session() as s:
        assert s.get(Task, first.task_id).cost_estimate == 1.0


def test_a_worker_probes_the_first_tile_and_the_server_leases_the_rest_costliest_first(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "uneven.usda", fake_seconds=0.3, tile_costs=[1, 2, 9, 4, 3, 7])
    farm = FarmServer(data_dir=tmp_path / "data").start()
    try:
        job = farm.upload({"name": "uneven", "frames": "1", "split": {"mode": "tiles", "tiles_x": 3, "tiles_y": 2}},
                          stage).json()
        farm.start_worker("w1")
        assert farm.wait_job(job["id"])["state"] == "completed"
        tasks = sorted(farm.tasks(job["id"]), key=lambda t: t["started_at"])
        assert [t["cost_estimate"] for t in sorted(tasks, key=lambda t: t["index"])] == [1, 2, 9, 4, 3, 7]
        assert [t["index"] for t in tasks] == [0, 2, 5, 3, 4, 1]  # the probed tile, then costliest first
    finally:
        farm.close()
