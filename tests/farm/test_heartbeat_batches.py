"""Heartbeats renewed in batches (farm/manager/heartbeats.py), on SQLite and PostgreSQL:
a batch settles exactly the heartbeats the one-at-a-time quick renewal settles."""

import threading
import time

from sqlalchemy import select
from test_states import lease, make_job, make_worker

from tessera.farm.manager.config import FarmConfig
from tessera.farm.manager.heartbeats import Beat, HeartbeatWriter
from tessera.farm.state_machine.workers import worker_offline
from tessera.farm.store.db import Event, LogChunk, Store, Task, Worker


def _writer(store: Store, tmp_path, delivered: list[list[Beat]] | None = None) -> HeartbeatWriter:  # type: ignore[no-untyped-def]
    return HeartbeatWriter(store, FarmConfig(data_dir=tmp_path, lease_seconds=30.0),
                           (delivered.append if delivered is not None else lambda _batch: None))


def test_a_batch_renews_each_held_lease_and_leaves_every_other_heartbeat_to_the_full_path(
        store: Store, tmp_path) -> None:  # type: ignore[no-untyped-def]
    make_job(store, frames="1-6")
    workers = [make_worker(store, name=f"w{i}") for i in range(6)]
    held = [lease(store, w) for w in workers]
    with store.session() as s:
        s.get(Task, held[3][0]).progress = 0.42  # a heartbeat at 0.42 stays within the percent
        worker_offline(s, s.get(Worker, workers[5]))  # an offline worker's heartbeat says so on the full path
    before = time.time()
    beats = [
        Beat(workers[0], "t", held[0][0], held[0][1], None, log=["frame 1 at 50%"]),  # renewed, log kept
        Beat(workers[1], "t", held[1][0], "0" * 16, None),  # not its lease
        Beat(workers[2], "other", held[2][0], held[2][1], None),  # another token's worker
        Beat(workers[3], "t", held[3][0], held[3][1], 0.425),  # same whole percent: renewed
        Beat(workers[4], "t", held[4][0], held[4][1], 0.5),  # 0 -> 50 %: renewed, with a progress event
        Beat(workers[5], "t", held[5][0], held[5][1], None),  # offline
        Beat(workers[0], "t", held[1][0], held[1][1], None),  # a task another worker holds
    ]
    events_before = _events(store)
    with store.session() as s:
        events_before_id = max(s.scalars(select(Event.id)).all())
        job_of_4 = s.get(Task, held[4][0]).job_id
    writer = _writer(store, tmp_path)
    writer.write(beats)
    assert [b.expires is not None for b in beats] == [True, False, False, True, True, False, False]
    assert beats[0].expires == beats[3].expires and beats[0].expires >= before + 30.0
    with store.session() as s:
        tasks = {t.id: t for t in s.scalars(select(Task))}
        assert tasks[held[0][0]].lease_expires_at == beats[0].expires
        assert tasks[held[3][0]].progress == 0.425
        for i in (1, 2, 5):  # untouched: the full path decides
            assert tasks[held[i][0]].lease_expires_at < beats[0].expires
        assert tasks[held[4][0]].progress == 0.5 and tasks[held[4][0]].lease_expires_at == beats[0].expires
        progress_events = [(e.kind, e.job_id, e.task_id, e.data) for e in s.scalars(select(Event).where(
            Event.id > events_before_id))]
        log = [c.text for c in s.scalars(select(LogChunk).where(LogChunk.task_id == held[0][0]))]
        assert s.get(Worker, workers[2]).last_seen_at < before  # another token's heartbeat touches nothing
    assert log == ["frame 1 at 50%"]
    # The one change worth an event: what renew_lease emits for it on the full path.
    assert progress_events == [("progress", job_of_4, held[4][0], {"progress": 0.5})]
    assert _events(store) == events_before + 1
    assert (writer.batches, writer.beats) == (1, len(beats))


def test_the_writer_answers_heartbeats_submitted_together_in_one_batch_after_the_commit(
        store: Store, tmp_path) -> None:  # type: ignore[no-untyped-def]
    make_job(store, frames="1-20")
    workers = [make_worker(store, name=f"w{i}") for i in range(20)]
    held = [lease(store, w) for w in workers]
    delivered: list[list[Beat]] = []
    done = threading.Event()
    writer = HeartbeatWriter(store, FarmConfig(data_dir=tmp_path, lease_seconds=30.0),
                             lambda batch: (delivered.append(batch), done.set()))
    writer.start()
    try:
        for w, (task_id, lease_id, _) in zip(workers, held, strict=True):
            writer.submit(Beat(w, "t", task_id, lease_id, None))  # well within one BATCH_WINDOW
        assert done.wait(30)
    finally:
        writer.stop()
    assert [len(b) for b in delivered] == [20]
    with store.session() as s:  # answered after the commit: a new session sees every renewal
        expiries = {s.get(Task, task_id).lease_expires_at for task_id, _, _ in held}
    assert expiries == {delivered[0][0].expires}


def _events(store: Store) -> int:
    with store.session() as s:
        return len(s.scalars(select(Event.id)).all())
