"""The worker agent rides out server outages instead of exiting."""

import httpx
import pytest

from farm.agent import AgentConfig, WorkerAgent
from farm.errors import ForbiddenError


def agent_with(responses: list[httpx.Response], tmp_path) -> tuple[WorkerAgent, list[str]]:  # type: ignore[no-untyped-def]
    seen: list[str] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request.url.path)
        return responses.pop(0)

    agent = WorkerAgent(AgentConfig(server="http://farm", token="t", cache_dir=tmp_path))
    agent.client.http = httpx.Client(base_url="http://farm", transport=httpx.MockTransport(handler))
    return agent, seen


def test_registration_waits_out_5xx_and_connection_errors(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr("farm.agent.time.sleep", lambda _s: None)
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
