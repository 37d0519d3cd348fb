"""Worker-facing operations below the HTTP layer."""

from sqlalchemy import select
from test_states import lease, make_job, make_worker

from farm import dispatch
from farm.db import LogChunk, Store


def test_a_tasks_log_is_capped(store: Store, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(dispatch, "MAX_TASK_LOG", 100)
    make_job(store)
    w = make_worker(store)
    task_id, _lease_id, _ = lease(store, w)
    for i in range(5):
        with store.session() as s:
            dispatch._append_log(s, task_id, w, [f"line {i} " + "x" * 30])
    with store.session() as s:
        text = "".join(c.text for c in s.scalars(select(LogChunk).where(LogChunk.task_id == task_id)))
    assert text.startswith("line 0") and text.endswith("[log truncated at 100 characters]")
    assert "line 4" not in text
