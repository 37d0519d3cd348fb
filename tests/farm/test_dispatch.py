"""Worker-facing operations below the HTTP layer."""

import hashlib
import io

import pytest
from sqlalchemy import select
from test_states import lease, make_job, make_worker

from tessera.farm.errors import LeaseLostError
from tessera.farm.manager import dispatch
from tessera.farm.state_machine.tasks import expire_lease
from tessera.farm.store.db import LogChunk, Output, Store, Task


def test_a_tasks_log_is_capped(store: Store, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(dispatch, "MAX_TASK_LOG", 100)
    make_job(store)
    w = make_worker(store)
    task_id, _lease_id, _ = lease(store, w)
    for i in range(5):
        with store.session() as s:
            dispatch.append_task_log(s, task_id, w, [f"line {i} " + "x" * 30])
    with store.session() as s:
        text = "".join(c.text for c in s.scalars(select(LogChunk).where(LogChunk.task_id == task_id)))
    assert text.startswith("line 0") and text.endswith("[log truncated at 100 characters]")
    assert "line 4" not in text


def _report_setup(store: Store, tmp_path):  # type: ignore[no-untyped-def]
    from tessera.farm.manager.config import FarmConfig

    config = FarmConfig(data_dir=tmp_path / "data")
    job_id = make_job(store, frames="1-2")
    worker = make_worker(store)
    task_id, lease_id, _ = lease(store, worker)
    with store.session() as s:
        frame = s.get(Task, task_id).frames[0]
    return config, job_id, worker, task_id, lease_id, frame


def test_a_report_stores_every_output_and_completes_the_task_together(store: Store, tmp_path) -> None:  # type: ignore[no-untyped-def]
    config, job_id, worker, task_id, lease_id, frame = _report_setup(store, tmp_path)
    bodies = [b"beauty" * 1000, b"depth" * 700]
    task = dispatch.report(store, config, worker_id=worker, token_id="t", task_id=task_id, lease_id=lease_id,
                           outputs=[(frame, p, f"p{p}.exr", io.BytesIO(b)) for p, b in enumerate(bodies)],
                           render_seconds=1.5, log=["rendered"], max_bytes=1 << 20)
    assert task.state == "completed" and task.render_seconds == 1.5
    with store.session() as s:
        rows = sorted(s.scalars(select(Output).where(Output.task_id == task_id)), key=lambda r: r.size)
        log = "".join(c.text for c in s.scalars(select(LogChunk).where(LogChunk.task_id == task_id)))
    assert [r.size for r in rows] == sorted(len(b) for b in bodies)
    for row in rows:
        data = (config.job_dir(job_id) / row.name).read_bytes()
        assert hashlib.sha256(data).hexdigest() == row.sha256 and row.kind == "frame"
    assert "rendered" in log
    assert not list(config.job_dir(job_id).rglob("*.upload"))  # no spool file left


def test_a_lease_lost_during_a_reports_upload_leaves_no_output_and_no_completion(store: Store, tmp_path) -> None:  # type: ignore[no-untyped-def]
    config, job_id, worker, task_id, lease_id, frame = _report_setup(store, tmp_path)

    class ExpiresMidway(io.BytesIO):
        """The server requeues the task (its lease expired) while the bytes arrive."""

        def read(self, size: int | None = -1) -> bytes:  # type: ignore[override]
            with store.session() as s:
                task = s.get(Task, task_id)
                if task.state == "active":
                    expire_lease(s, task)
            return super().read(size)

    first = (frame, 0, "a.exr", io.BytesIO(b"first output" * 100))
    with pytest.raises(LeaseLostError):
        dispatch.report(store, config, worker_id=worker, token_id="t", task_id=task_id, lease_id=lease_id,
                        outputs=[first, (frame, 1, "b.exr", ExpiresMidway(b"second" * 100))],
                        render_seconds=1.0, log=["lost copy"], max_bytes=1 << 20)
    with store.session() as s:
        assert s.get(Task, task_id).state == "queued"
        assert not list(s.scalars(select(Output).where(Output.job_id == job_id)))  # not even the first one
    assert not [p for p in config.job_dir(job_id).rglob("*") if p.is_file()]  # nor a file, nor a spool


def test_a_lease_says_when_no_other_task_of_its_job_is_queued(store: Store, tmp_path) -> None:  # type: ignore[no-untyped-def]
    from tessera.farm.manager.config import FarmConfig

    config = FarmConfig(data_dir=tmp_path / "data")
    make_job(store, frames="1-3")
    worker = make_worker(store)
    offers = [dispatch.lease(store, config, worker_id=worker, token_id="t", warm_job_id=None) for _ in range(3)]
    assert [o.last_queued for o in offers if o is not None] == [False, False, True]
