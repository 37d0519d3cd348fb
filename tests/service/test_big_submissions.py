"""A big submission must never starve heartbeats (issue 16): it is written in bounded
batches, so no write transaction holds SQLite's lock for more than a short, fixed time."""

from __future__ import annotations

import json
import subprocess
import threading
import time
from pathlib import Path

import httpx
from farmtest import PYTHON, FarmServer, write_fake_stage

PROBE = Path(__file__).with_name("sqlite_lock_probe.py")
BIG_JOB_FRAMES = 50_000


def test_a_big_submission_never_starves_heartbeats(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(farm.shared_roots[0] / "big.usda")
    with farm.api() as admin:
        small = admin.post("/api/v1/jobs", json={"name": "running", "stage": str(stage)}).json()
    beats: list[tuple[int, float]] = []
    stop = threading.Event()
    with farm.api(farm.worker_token) as worker:
        me = worker.post("/api/v1/workers/register", json={"name": "busy"}).json()["worker_id"]
        offer = worker.post(f"/api/v1/workers/{me}/lease", json={}).json()
        assert offer["job_id"] == small["id"]

        def heartbeat() -> None:
            url = f"/api/v1/workers/{me}/tasks/{offer['task_id']}/heartbeat"
            while not stop.is_set():
                start = time.perf_counter()
                try:
                    status = worker.post(url, json={"lease_id": offer["lease_id"], "progress": 0.5}).status_code
                except httpx.HTTPError:
                    status = 0  # timed out
                beats.append((status, time.perf_counter() - start))
                stop.wait(farm.heartbeat)

        out = tmp_path / "lock.json"
        probe = subprocess.Popen([PYTHON, str(PROBE), str(farm.data_dir / "tessera.db"), str(out)])
        beating = threading.Thread(target=heartbeat)
        try:
            deadline = time.time() + 30
            while not Path(f"{out}.ready").exists() and time.time() < deadline:
                time.sleep(0.05)
            beating.start()
            time.sleep(1.0)
            start = time.perf_counter()
            with farm.api() as admin:
                big = admin.post("/api/v1/jobs", json={"name": "big", "stage": str(stage),
                                                       "frames": f"1-{BIG_JOB_FRAMES}"}, timeout=600)
            submit_seconds = time.perf_counter() - start
            time.sleep(1.0)
        finally:
            stop.set()
            if beating.is_alive():
                beating.join()
            Path(f"{out}.stop").write_text("1")
            probe.wait(30)
        lock = json.loads(out.read_text())
    assert big.status_code == 201, big.text
    longest_beat = max(seconds for _, seconds in beats)
    print(f"\n{BIG_JOB_FRAMES} tasks submitted in {submit_seconds:.2f} s; longest SQLite write-lock hold "
          f"seen by a probe {lock['max_wait'] * 1000:.0f} ms ({lock['probes']} probes); {len(beats)} heartbeats, "
          f"longest {longest_beat * 1000:.0f} ms")
    assert big.json()["task_count"] == BIG_JOB_FRAMES
    assert all(status == 200 for status, _ in beats), beats
    assert longest_beat < farm.lease_seconds / 2, f"a heartbeat waited {longest_beat:.2f} s"
    assert lock["max_wait"] < 0.5, f"the write lock was held {lock['max_wait']:.2f} s at once"
    with farm.api() as admin:
        task = admin.get(f"/api/v1/tasks/{offer['task_id']}").json()
        assert task["state"] == "active" and task["attempts"] == 0, task
        assert admin.get(f"/api/v1/jobs/{big.json()['id']}/tasks", params={"limit": 1}).json()[0]["state"] == "queued"


def test_reading_a_big_job_is_cheap(farm: FarmServer) -> None:
    """GET /jobs/{id} is a summary from grouped queries; the task list comes in pages."""
    stage = write_fake_stage(farm.shared_roots[0] / "big.usda")
    with farm.api() as admin:
        job = admin.post("/api/v1/jobs", json={"name": "big", "stage": str(stage), "frames": "1-30000"},
                         timeout=600).json()
        start = time.perf_counter()
        again = admin.get(f"/api/v1/jobs/{job['id']}").json()
        seconds = time.perf_counter() - start
        page = admin.get(f"/api/v1/jobs/{job['id']}/tasks")
        later = admin.get(f"/api/v1/jobs/{job['id']}/tasks", params={"offset": 29_990, "state": ["queued"]})
    print(f"\nGET /jobs/{{id}} of a 30,000-task job: {seconds * 1000:.0f} ms; a page of tasks "
          f"{len(page.content) / 1e3:.0f} kB")
    assert again["progress"]["tasks"]["queued"] == 30_000 and again["progress"]["frames_total"] == 30_000
    assert len(page.json()) == 1000 and page.headers["X-Total-Count"] == "30000"
    assert [t["index"] for t in later.json()] == list(range(29_990, 30_000))
    assert seconds < 1.0
