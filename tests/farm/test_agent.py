"""The worker agent rides out server outages instead of exiting, and reports a finished
task while the next one renders."""

import sys
import threading
from pathlib import Path
from typing import Any

import httpx
import pytest
from farmtest import write_fake_stage

from tessera.farm.errors import ForbiddenError
from tessera.farm.worker.agent import AgentConfig, WorkerAgent


def agent_with(responses: list[httpx.Response], tmp_path) -> tuple[WorkerAgent, list[str]]:  # type: ignore[no-untyped-def]
    seen: list[str] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request.url.path)
        return responses.pop(0)

    agent = WorkerAgent(AgentConfig(server="http://farm", token="t", cache_dir=tmp_path))
    agent.client.http = httpx.Client(base_url="http://farm", transport=httpx.MockTransport(handler))
    return agent, seen


def test_registration_waits_out_5xx_and_connection_errors(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr("tessera.farm.worker.agent.time.sleep", lambda _s: None)
    ok = httpx.Response(200, json={"worker_id": "w1", "heartbeat_interval": 2.0, "lease_seconds": 10.0})
    agent, seen = agent_with([httpx.Response(503, text="database restarting"),
                              httpx.Response(500, text="Internal Server Error"), ok], tmp_path)
    agent.register()
    assert agent.worker_id == "w1" and agent.heartbeat_interval == 2.0
    assert seen == ["/api/v1/workers/register"] * 3


def test_a_4xx_is_an_answer_not_an_outage(tmp_path) -> None:  # type: ignore[no-untyped-def]
    agent, _ = agent_with([httpx.Response(403, json={"error": "ForbiddenError", "message": "a submitter token"})],
                          tmp_path)
    with pytest.raises(ForbiddenError, match="submitter"):
        agent.register()


FAKE_RENDER = [sys.executable, str(Path(__file__).with_name("fake_render_child.py"))]


def _offer(task: str, stage: Path) -> dict:
    return {"task_id": task, "lease_id": f"lease-{task}", "job_id": "job", "job_name": "j", "frames": [1],
            "payload": {"kind": "frames"}, "stage": str(stage), "bundle": None, "overrides": {},
            "lease_seconds": 30.0, "heartbeat_interval": 5.0, "task_timeout": None, "stall_timeout": None,
            "output_dir": None, "output_names": None}


class _FakeFarm:
    """The worker endpoints, answered in-process; records every request in order."""

    def __init__(self, next_offer: dict | None, upload_status: int = 201) -> None:
        self.next_offer = next_offer
        self.upload_status = upload_status
        self.seen: list[tuple[str, str]] = []  # (what, task)
        self.reported: list[bytes] = []
        self.release_uploads = threading.Event()
        self.release_uploads.set()

    def __call__(self, request: httpx.Request) -> httpx.Response:
        parts = request.url.path.split("/")
        what = parts[-1] if parts[-1] in ("lease", "report", "heartbeat") else request.url.path
        task = parts[-2] if what in ("report", "heartbeat") else ""
        if what == "report":
            self.reported.append(request.read())
            self.release_uploads.wait(10)
        self.seen.append((what, task))
        if what == "lease":
            return httpx.Response(200, json=self.next_offer) if self.next_offer else httpx.Response(204)
        if what == "report":
            if self.upload_status == 409:
                return httpx.Response(409, json={"error": "LeaseLostError", "message": "the task was requeued"})
            return httpx.Response(200, json={})
        return httpx.Response(200, json={"lease_expires_at": 0.0})


def _agent(tmp_path: Path, farm: _FakeFarm, **config: Any) -> WorkerAgent:
    agent = WorkerAgent(AgentConfig(server="http://farm", token="t", cache_dir=tmp_path / "cache",
                                    render_command=FAKE_RENDER, **config))
    agent.client.http = httpx.Client(base_url="http://farm", transport=httpx.MockTransport(farm))
    agent.worker_id = "w1"
    return agent


def test_the_next_task_is_leased_before_the_finished_one_is_reported(tmp_path: Path) -> None:
    """The render of the next task does not wait for the upload; the report carries the
    completion with the task's outputs."""
    stage = write_fake_stage(tmp_path / "s.usda")
    farm = _FakeFarm(next_offer=_offer("t2", stage))
    farm.release_uploads.clear()  # uploads hang until the next task is in hand
    agent = _agent(tmp_path, farm)
    try:
        following = agent.run_task(_offer("t1", stage))
        assert following is not None and following["task_id"] == "t2"
        assert ("report", "t1") not in farm.seen  # still uploading
        farm.release_uploads.set()
        agent._reporter.drain()
        order = [s for s in farm.seen if s[0] != "heartbeat"]
        assert order == [("lease", ""), ("report", "t1")]
        (body,) = farm.reported
        assert b'"outputs": [{"frame": 1, "product": 0, "name": "beauty.exr"}]' in body
        assert body.count(b'name="output"') == 1 and b"lease-t1" in body
        assert not any((tmp_path / "cache" / "outbox").glob("*/*"))  # uploaded files are gone
    finally:
        agent._reporter.close()
        agent.runner.close()


def test_a_task_whose_lease_is_lost_during_its_report_is_dropped(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda")
    farm = _FakeFarm(next_offer=None, upload_status=409)
    agent = _agent(tmp_path, farm)
    try:
        assert agent.run_task(_offer("t1", stage)) is None
        agent._reporter.drain()
        assert [what for what, _ in farm.seen if what != "heartbeat"] == ["lease", "report"]  # no retry, no fail
        assert not any((tmp_path / "cache" / "outbox").glob("*/*"))
    finally:
        agent._reporter.close()
        agent.runner.close()


def test_a_next_task_leased_while_a_render_was_failing_is_run_not_dropped(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda", fail_frames=[1])
    farm = _FakeFarm(next_offer=_offer("t2", stage))
    agent = _agent(tmp_path, farm)
    try:
        following = agent.run_task(_offer("t1", stage))
        agent._reporter.drain()
        assert following is not None and following["task_id"] == "t2"  # its lease is not left to expire
        assert ("/api/v1/workers/w1/tasks/t1/fail", "") in farm.seen
        assert not any(what == "report" for what, _ in farm.seen)
    finally:
        agent._reporter.close()
        agent.runner.close()


@pytest.mark.parametrize(("threads", "spare_expected"), [(None, True), (4, True), (1, False)])
def test_a_jobs_last_queued_task_starts_the_next_jobs_spare_unless_the_worker_is_single_threaded(
        tmp_path: Path, monkeypatch, threads: int | None, spare_expected: bool) -> None:  # type: ignore[no-untyped-def]
    """A spare that imports beside the render of the job's last task is ready when the
    next job's task comes right after it. A single-threaded worker shares its machine
    with others, each on its core: a spare would take a neighbour's."""
    monkeypatch.setattr("tessera.farm.worker.agent.os.cpu_count", lambda: 8)
    stage = write_fake_stage(tmp_path / "s.usda")
    agent = _agent(tmp_path, _FakeFarm(next_offer=None), threads=threads)
    try:
        agent.run_task(_offer("t1", stage))  # not the last: no spare
        assert agent.runner.spare_pid is None
        agent.run_task({**_offer("t2", stage), "last_queued": True})
        assert (agent.runner.spare_pid is not None) == spare_expected
        assert agent.runner.pid is not None and agent.runner.pid != agent.runner.spare_pid  # the job's own stays
    finally:
        agent._reporter.close()
        agent.runner.close()
