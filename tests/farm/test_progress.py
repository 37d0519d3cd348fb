"""Progress roll-up and ETA from task states and timings."""

import pytest
from test_states import lease, make_job, make_worker

from tessera.farm.manager.progress import job_progress
from tessera.farm.state_machine.frames import frame_assembled
from tessera.farm.state_machine.tasks import complete_task, renew_lease
from tessera.farm.store.db import Job, Store


def test_progress_rolls_up_to_frames_and_job_with_an_eta(store: Store) -> None:
    job_id = make_job(store, frames="1-2", split={"mode": "tiles", "tiles_x": 2, "tiles_y": 1})
    w = make_worker(store)
    t0 = 1000.0
    for i in range(2):  # frame 1's two tiles, 10 s each
        task_id, lease_id, _ = lease(store, w, now=t0 + 10 * i)
        with store.session() as s:
            complete_task(s, task_id, w, lease_id, render_seconds=9.0, now=t0 + 10 * (i + 1))
    task_id, lease_id, _ = lease(store, w, now=t0 + 20)
    with store.session() as s:
        renew_lease(s, task_id, w, lease_id, progress=0.5, lease_seconds=30, now=t0 + 25)
        frame_assembled(s, job_id, 1, ok=True, now=t0 + 21)
    with store.session() as s:
        p = job_progress(s, s.get(Job, job_id), now=t0 + 25)
    assert p.percent == pytest.approx(100 * 2.5 / 4)
    assert p.tasks["completed"] == 2 and p.tasks["active"] == 1 and p.tasks["queued"] == 1
    assert p.frames == {1: 100.0, 2: 25.0}
    assert (p.frames_done, p.frames_total) == (1, 2)
    assert p.eta_seconds == pytest.approx(1.5 * 10.0 / 1)  # work left x mean task time / tasks running


def test_eta_before_any_task_finished_extrapolates_running_tasks(store: Store) -> None:
    job_id = make_job(store, frames="1-2")
    w = make_worker(store)
    task_id, lease_id, _ = lease(store, w, now=0.0)
    with store.session() as s:
        renew_lease(s, task_id, w, lease_id, progress=0.25, lease_seconds=30, now=5.0)
        p = job_progress(s, s.get(Job, job_id), now=5.0)
    assert p.eta_seconds == pytest.approx(1.75 / (0.25 / 5.0))  # 1.75 tasks left at 0.05 task/s


@pytest.mark.parametrize("spec", [
    {"frames": "1-7", "split": {"chunk_size": 3}},
    {"frames": "1-3"},
    {"frames": "1-2", "split": {"mode": "tiles", "tiles_x": 2, "tiles_y": 1}},
])
def test_the_grouped_summary_matches_the_detailed_roll_up(store: Store, spec: dict) -> None:
    from tessera.farm.manager.progress import jobs_progress

    job_id = make_job(store, **spec)
    w = make_worker(store)
    t0 = 1000.0
    for i in range(2):
        task_id, lease_id, _ = lease(store, w, now=t0 + 10 * i)
        with store.session() as s:
            complete_task(s, task_id, w, lease_id, render_seconds=9.0, now=t0 + 10 * (i + 1))
    if spec.get("split", {}).get("mode") == "tiles":
        with store.session() as s:
            frame_assembled(s, job_id, 1, ok=True, now=t0 + 21)
    got = lease(store, w, now=t0 + 20)
    if got:
        with store.session() as s:
            renew_lease(s, got[0], w, got[1], progress=0.4, lease_seconds=30, now=t0 + 24)
    with store.session() as s:
        job = s.get(Job, job_id)
        detailed = job_progress(s, job, now=t0 + 25)
        summary = jobs_progress(s, [job], now=t0 + 25)[job_id]
    assert summary.percent == pytest.approx(detailed.percent)
    assert summary.tasks == detailed.tasks
    assert (summary.frames_total, summary.frames_done) == (detailed.frames_total, detailed.frames_done)
    assert summary.eta_seconds == pytest.approx(detailed.eta_seconds)
