"""The heartbeat's fast path (service/fast_path.py) against a real `tessera serve`: the
common heartbeat is answered by the batch writer with the route's answer; every other
heartbeat reaches the route and gets its documented status and body."""

import httpx

from tessera.farm.client import FarmClient


def _metric(farm, name: str) -> float:  # type: ignore[no-untyped-def]
    for line in httpx.get(f"{farm.url}/metrics").text.splitlines():
        if line.startswith(name + " "):
            return float(line.split()[-1])
    raise AssertionError(f"no {name} in /metrics")


def test_common_heartbeats_are_batched_and_every_other_one_gets_the_routes_answer(farm, tmp_path) -> None:  # type: ignore[no-untyped-def]
    stage = tmp_path / "shared" / "s.usda"
    stage.write_text('#usda 1.0\ndef Xform "World" {}\n')
    farm.api().post("/api/v1/jobs", json={"name": "beats", "stage": str(stage), "frames": "1-2"}).raise_for_status()
    client = FarmClient(farm.url, farm.worker_token)
    worker = client.register("fast", "localhost", [], [])["worker_id"]
    offer = client.lease(worker, None)
    url = f"{farm.url}/api/v1/workers/{worker}/tasks/{offer['task_id']}/heartbeat"
    auth = {"Authorization": f"Bearer {farm.worker_token}"}
    with httpx.Client(headers=auth) as http:
        # The first heartbeat fills the token cache and moves the progress 0 -> 50 %: the route's.
        first = http.post(url, json={"lease_id": offer["lease_id"], "progress": 0.5})
        assert first.status_code == 200
        batched = _metric(farm, "tessera_heartbeats_batched_total")
        answers = [http.post(url, json={"lease_id": offer["lease_id"], "progress": 0.5, "log": ["line"]})
                   for _ in range(3)]
        assert [a.status_code for a in answers] == [200, 200, 200]
        assert [set(a.json()) for a in answers] == [{"lease_expires_at"}] * 3
        assert answers[-1].json()["lease_expires_at"] > first.json()["lease_expires_at"]
        assert _metric(farm, "tessera_heartbeats_batched_total") == batched + 3
        # Not the fast path's: unknown field, a progress out of range, a lease not held.
        unknown = http.post(url, json={"lease_id": offer["lease_id"], "colour": "red"})
        assert unknown.status_code == 422 and unknown.json()["error"] == "ValidationError"
        out_of_range = http.post(url, json={"lease_id": offer["lease_id"], "progress": 1.5})
        assert out_of_range.status_code == 422 and "progress" in out_of_range.json()["message"]
        lost = http.post(url, json={"lease_id": "0" * 16})
        assert lost.status_code == 409 and lost.json()["error"] == "LeaseLostError"
        stranger = http.post(url, json={"lease_id": offer["lease_id"]},
                             headers={"Authorization": "Bearer tsr_not-a-token"})
        assert stranger.status_code == 401 and stranger.json()["error"] == "UnauthorizedError"
    log = farm.api().get(f"/api/v1/tasks/{offer['task_id']}/log").text
    assert log.count("line") == 3  # the batched heartbeats' log lines are kept
    client.close()
