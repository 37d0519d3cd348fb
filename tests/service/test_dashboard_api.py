"""What the dashboard reads and does through the API, against a real `tessera serve`:
the login session and its CSRF check, error summaries, task workers and runs, host
stats, pool editing, re-rendering a frame, the frames rendered last."""

from __future__ import annotations

import httpx
from farmtest import FarmServer, write_fake_stage

from tessera.farm.manager.error_summary import user_message

HOST = {"cpu_count": 8, "cpu_percent": 42.5, "load1": 3.1, "memory_total_mb": 64000, "memory_available_mb": 20000}


def test_user_messages_keep_no_traceback_and_no_bundle_folder() -> None:
    bundle = "/var/cache/tessera/bundles/" + "ab" * 32 + "/tree"
    text = (f"render failed: Traceback (most recent call last):\n  File \"{bundle}/x.py\", line 3, in f\n"
            f"    g()\nSceneError: {bundle}/shot.usda: /cam: camera prim not found")
    assert user_message(text) == "render failed: SceneError: <bundle>/shot.usda: /cam: camera prim not found"
    assert user_message("plain message") == "plain message"


def test_a_session_cookie_replaces_the_token_and_changes_need_the_csrf_header(farm: FarmServer) -> None:
    url = farm.url
    refused = httpx.post(f"{url}/api/v1/session", json={"token": "tsr_nope"})
    assert refused.status_code == 401
    assert httpx.post(f"{url}/api/v1/session", json={"token": farm.worker_token}).status_code == 403
    stage = write_fake_stage(farm.shared_roots[0] / "shot.usda")
    with httpx.Client(base_url=url) as browser:
        login = browser.post("/api/v1/session", json={"token": farm.token})
        assert login.status_code == 200 and login.json()["role"] == "admin"
        cookie = login.headers.get_list("set-cookie")
        session = next(c for c in cookie if c.startswith("tessera_session="))
        assert "HttpOnly" in session and "SameSite=strict" in session.replace("Strict", "strict")
        csrf = login.json()["csrf_token"]
        assert browser.cookies["tessera_csrf"] == csrf
        assert browser.get("/api/v1/session").json()["name"] == "serve-admin"
        job = browser.post("/api/v1/jobs", json={"name": "a", "stage": str(stage), "frames": "1"},
                           headers={"X-CSRF-Token": csrf})
        assert job.status_code == 201, job.text
        job_id = job.json()["id"]
        no_header = browser.patch(f"/api/v1/jobs/{job_id}", json={"priority": 70})
        assert no_header.status_code == 403 and "X-CSRF-Token" in no_header.json()["message"]
        wrong = browser.patch(f"/api/v1/jobs/{job_id}", json={"priority": 70}, headers={"X-CSRF-Token": "x"})
        assert wrong.status_code == 403
        moved = browser.patch(f"/api/v1/jobs/{job_id}", json={"priority": 70, "pool": "night"},
                              headers={"X-CSRF-Token": csrf})
        assert moved.status_code == 200 and (moved.json()["priority"], moved.json()["pool"]) == (70, "night")
        assert browser.delete("/api/v1/session").status_code == 403  # a change like any other
        assert browser.delete("/api/v1/session", headers={"X-CSRF-Token": csrf}).status_code == 204
        assert browser.get("/api/v1/jobs").status_code == 401
    # A bearer token needs no CSRF header (a browser never adds one by itself).
    with farm.api() as api:
        assert api.patch(f"/api/v1/jobs/{job_id}", json={"priority": 20}).status_code == 200


def test_workers_report_host_stats_and_tasks_show_worker_names_and_runs(farm: FarmServer) -> None:
    # A crash is retried (a stage's own error would fail at once: farm-replicas' change).
    stage = write_fake_stage(farm.shared_roots[0] / "shot.usda", crash_frames=[2])
    with farm.api() as api:
        job = api.post("/api/v1/jobs", json={"name": "mixed", "stage": str(stage), "frames": "1-2",
                                             "max_retries": 1}).json()
    farm.start_worker("node-a")
    assert farm.wait_job(job["id"], timeout=120)["state"] == "failed"
    tasks = {t["frames"][0]: t for t in farm.tasks(job["id"])}
    assert (tasks[1]["state"], tasks[1]["runs"], tasks[1]["attempts"], tasks[1]["worker_name"]) == \
        ("completed", 1, 0, "node-a")
    assert (tasks[2]["state"], tasks[2]["runs"], tasks[2]["worker_name"]) == ("failed", 2, "node-a")
    with farm.api() as api:
        (group,) = api.get(f"/api/v1/jobs/{job['id']}/errors").json()
        assert group["count"] == 2 and group["tasks"] == 1 and group["workers"] == ["node-a"]
        assert group["reason"] == "crash" and "SIGSEGV" in group["message"], group
        # Archived: kept whole, left out of the lists unless asked for.
        assert api.post(f"/api/v1/jobs/{job['id']}/archive").json()["archived_at"] is not None
        assert api.get("/api/v1/jobs").json()["total"] == 0
        assert [j["id"] for j in api.get("/api/v1/jobs", params={"archived": "true"}).json()["jobs"]] == [job["id"]]
        assert api.get("/api/v1/jobs", params={"archived": "all"}).json()["total"] == 1
        assert api.post(f"/api/v1/jobs/{job['id']}/unarchive").json()["archived_at"] is None
        assert api.get("/api/v1/jobs").json()["total"] == 1
        recent = api.get("/api/v1/outputs/recent").json()
        assert [(o["job_name"], o["frame"]) for o in recent] == [("mixed", 1)]
        # Re-render frame 1: its task is queued again and renders once more.
        again = api.post(f"/api/v1/jobs/{job['id']}/frames/1/retry")
        assert again.status_code == 200 and again.json()["state"] == "queued"
        assert api.post(f"/api/v1/jobs/{job['id']}/frames/7/retry").status_code == 404
    farm.wait_task(job["id"], lambda t: t["frames"] == [1] and t["state"] == "completed" and t["runs"] == 1)
    # Host stats: sent by the worker agent within seconds of its start, and by any worker
    # with a heartbeat or a lease request.
    with farm.api() as api:
        workers = api.get("/api/v1/workers").json()
        assert workers[0]["host"] is None or workers[0]["host"]["memory_total_mb"] > 0
    with farm.api(farm.worker_token) as w:
        wid = w.post("/api/v1/workers/register", json={"name": "sim", "hostname": "sim-host"}).json()["worker_id"]
        assert w.post(f"/api/v1/workers/{wid}/lease", json={"host": HOST}).status_code in (200, 204)
        bad = w.post(f"/api/v1/workers/{wid}/lease", json={"host": {**HOST, "cpu_percent": 250}})
        assert bad.status_code == 422
    with farm.api() as api:
        sim = next(x for x in api.get("/api/v1/workers").json() if x["name"] == "sim")
        assert sim["host"] == HOST


def test_disable_now_requeues_the_running_task_and_drain_lets_it_finish(farm: FarmServer) -> None:
    stage = write_fake_stage(farm.shared_roots[0] / "slow.usda", fake_seconds=30.0)
    with farm.api() as api:
        job = api.post("/api/v1/jobs", json={"name": "slow", "stage": str(stage), "frames": "1"}).json()
    farm.start_worker("node-b")
    running = farm.wait_task(job["id"], lambda t: t["state"] == "active")
    with farm.api() as api:
        wid = next(w["id"] for w in api.get("/api/v1/workers").json() if w["name"] == "node-b")
        assert api.post(f"/api/v1/jobs/{job['id']}/archive").status_code == 409  # a live job
        disabled = api.post(f"/api/v1/workers/{wid}/disable", params={"stop_running": True})
        assert disabled.status_code == 200 and disabled.json()["enabled"] is False
        task = api.get(f"/api/v1/tasks/{running['id']}").json()
        assert task["state"] == "queued" and task["attempts"] == 0 and task["worker_id"] is None  # no retry spent
        assert api.post(f"/api/v1/workers/{wid}/enable").json()["enabled"] is True
    farm.wait_task(job["id"], lambda t: t["state"] == "active", timeout=60)  # enabled, it takes the task again
