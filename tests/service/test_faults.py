"""Fault tests against real processes: kill -9 workers and the service, crashing tasks,
lost leases, cancel during a render.

These are about scheduling and process handling, so the render step is the
protocol-compatible stand-in (tests/farm/fake_render_child.py), whose output is
deterministic like the real renderer's; test_end_to_end.py renders for real.
"""

import json
import os
import signal
import time
from pathlib import Path

import httpx
import numpy as np
import OpenImageIO as oiio
import pytest
from farmtest import FarmServer, create_database, write_fake_stage


def pixels(path: Path) -> np.ndarray:
    inp = oiio.ImageInput.open(str(path))
    data = inp.read_image(0, 0, 0, inp.spec().nchannels, "double")
    inp.close()
    return data


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead for our purposes
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def pids(folder: Path) -> set[int]:
    return {int(p.stem) for p in folder.glob("*.pid")} if folder.exists() else set()


def frame_pixels(farm: FarmServer, job_id: str) -> dict[str, np.ndarray]:
    return {o["name"]: pixels(farm.data_dir / "jobs" / job_id / o["name"]) for o in farm.outputs(job_id)}


def log_text(farm: FarmServer, task_id: str) -> str:
    with farm.api() as api:
        return "\n".join(c["text"] for c in api.get(f"/api/v1/tasks/{task_id}/log").json()["chunks"])


def test_kill_9_of_a_worker_mid_task_requeues_and_the_output_matches(farm: FarmServer, tmp_path: Path) -> None:
    piddir = tmp_path / "pids"
    stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=1.5, pid_dir=str(piddir))
    spec = {"name": "k9", "frames": "1-2", "split": {"mode": "tiles", "tiles_x": 2, "tiles_y": 1},
            "overrides": {"resolution": [24, 12]}}
    job = farm.upload(spec, stage).json()
    victim = farm.start_worker("victim")
    farm.wait_task(job["id"], lambda t: t["state"] == "active" and t["progress"] > 0.2)
    victim_children = pids(piddir)
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    farm.start_worker("survivor")
    done = farm.wait_job(job["id"], timeout=90)
    assert done["state"] == "completed", done
    requeued = [t for t in farm.tasks(job["id"]) if "lease-expired" in log_text(farm, t["id"])]
    assert len(requeued) == 1
    deadline = time.time() + 5
    while any(alive(p) for p in victim_children) and time.time() < deadline:
        time.sleep(0.1)
    assert not any(alive(p) for p in victim_children), "the killed worker's render lived on"
    # The same job, undisturbed, gives the same pixels.
    clean = farm.upload({**spec, "name": "clean"}, stage).json()
    assert farm.wait_job(clean["id"])["state"] == "completed"
    disturbed, undisturbed = frame_pixels(farm, job["id"]), frame_pixels(farm, clean["id"])
    assert disturbed.keys() == undisturbed.keys() and len(disturbed) == 2
    for name in disturbed:
        assert np.array_equal(disturbed[name], undisturbed[name])


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_kill_and_restart_of_the_service_mid_job_loses_nothing(backend: str, tmp_path: Path,
                                                               request: pytest.FixtureRequest) -> None:
    db_url = create_database(request.getfixturevalue("pg_server")) if backend == "postgresql" else None
    farm = FarmServer(data_dir=tmp_path / "data", db_url=db_url).start()
    try:
        stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=0.6)
        job = farm.upload({"name": "restart", "frames": "1-8"}, stage).json()
        farm.start_worker("w1")
        farm.wait_task(job["id"], lambda t: t["index"] == 2 and t["state"] == "completed", timeout=60)
        with farm.api() as api:
            seen = [json.loads(line[6:])["id"] for line in _sse_lines(api, job["id"], 3)]
        farm.stop(signal.SIGKILL)
        time.sleep(1.0)
        farm.start()  # same data dir, database and port; the worker reconnects on its own
        done = farm.wait_job(job["id"], timeout=90)
        assert done["state"] == "completed", done
        assert [o["frame"] for o in farm.outputs(job["id"])] == list(range(1, 9))
        first_log = log_text(farm, farm.tasks(job["id"])[0]["id"])
        assert "fake renderer opened" in first_log  # logs written before the kill survived it
        with farm.api() as api:  # the event feed resumes after the last id a client saw
            resumed = [json.loads(line[6:]) for line in _sse_lines(api, job["id"], 3, after=seen[-1])]
        assert resumed[0]["id"] > seen[-1]
    finally:
        farm.close()


def _sse_lines(api, job_id: str, count: int, after: int = 0) -> list[str]:  # type: ignore[no-untyped-def]
    lines = []
    with api.stream("GET", "/api/v1/events", params={"job_id": job_id},
                    headers={"Last-Event-ID": str(after)}) as stream:
        for line in stream.iter_lines():
            if line.startswith("data: "):
                lines.append(line)
                if len(lines) == count:
                    break
    return lines


def test_a_task_that_always_crashes_fails_after_its_retries_and_the_rest_completes(
    farm: FarmServer, tmp_path: Path,
) -> None:
    stage = write_fake_stage(tmp_path / "s.usda", crash_frames=[3], fake_seconds=0.1)
    job = farm.upload({"name": "crashy", "frames": "1-5", "max_retries": 2}, stage).json()
    farm.start_worker("w1")
    farm.start_worker("w2")
    done = farm.wait_job(job["id"], timeout=90)
    assert done["state"] == "failed" and "1 task(s) failed" in done["message"]
    tasks = {t["frames"][0]: t for t in farm.tasks(job["id"])}
    assert tasks[3]["state"] == "failed" and tasks[3]["attempts"] == 3
    assert "SIGSEGV" in tasks[3]["last_error"]
    assert all(tasks[f]["state"] == "completed" for f in (1, 2, 4, 5))
    assert sorted(o["frame"] for o in farm.outputs(job["id"])) == [1, 2, 4, 5]
    metrics = httpx.get(f"{farm.url}/metrics").text
    assert 'tessera_task_failures_total{reason="crash"} 3' in metrics
    with farm.api() as api:  # the wrangler fixes the scene and requeues: it fails again, visibly
        assert api.post(f"/api/v1/tasks/{tasks[3]['id']}/retry").json()["state"] == "queued"


def test_a_worker_that_lost_its_lease_stops_its_copy(farm: FarmServer, tmp_path: Path) -> None:
    piddir = tmp_path / "pids"
    # The render outlasts the lease expiry and the fresh worker's start however slow the
    # machine: a stale copy that finished meanwhile is an idle warm subprocess, not a copy
    # still rendering, and would stay alive rightly.
    stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=20.0, pid_dir=str(piddir))
    job = farm.upload({"name": "lost", "frames": "1"}, stage).json()
    stale = farm.start_worker("stale")
    farm.wait_task(job["id"], lambda t: t["state"] == "active" and t["progress"] > 0.05)
    (stale_child,) = pids(piddir)
    os.kill(stale.pid, signal.SIGSTOP)  # a worker that hangs (or a network partition)
    try:
        farm.wait_task(job["id"], lambda t: t["state"] == "queued", timeout=30)
        farm.start_worker("fresh")
        farm.wait_task(job["id"], lambda t: t["state"] == "active", timeout=30)
    finally:
        os.kill(stale.pid, signal.SIGCONT)
    deadline = time.time() + 5  # heartbeat interval + grace, with margin
    while alive(stale_child) and time.time() < deadline:
        time.sleep(0.05)
    assert not alive(stale_child), "the stale worker kept rendering a task it no longer holds"
    done = farm.wait_job(job["id"], timeout=60)
    assert done["state"] == "completed"
    (task,) = farm.tasks(job["id"])
    with farm.api() as api:
        workers = {w["id"]: w["name"] for w in api.get("/api/v1/workers").json()}
    assert workers[task["worker_id"]] == "fresh"
    assert len(farm.outputs(job["id"])) == 1
    assert stale.poll() is None  # the stale worker itself goes on


def test_cancel_during_a_render_stops_the_subprocess_within_the_grace_period(farm: FarmServer, tmp_path: Path) -> None:
    for ignore_sigterm in (False, True):
        piddir = tmp_path / f"pids-{ignore_sigterm}"
        stage = write_fake_stage(tmp_path / f"s{ignore_sigterm}.usda", fake_seconds=60.0, pid_dir=str(piddir),
                                 ignore_sigterm=ignore_sigterm)
        job = farm.upload({"name": f"cancel-{ignore_sigterm}", "frames": "1-3"}, stage).json()
        if not farm.workers:
            farm.start_worker("w1")  # --grace 2
        farm.wait_task(job["id"], lambda t: t["state"] == "active" and t["progress"] > 0)
        child = max(pids(piddir))
        with farm.api() as api:
            assert api.post(f"/api/v1/jobs/{job['id']}/cancel").json()["state"] == "cancelled"
        start = time.monotonic()
        while alive(child) and time.monotonic() - start < 10:
            time.sleep(0.05)
        elapsed = time.monotonic() - start
        assert not alive(child)
        # Heartbeat (0.5 s) + SIGTERM; or + the 2 s grace and SIGKILL for a render ignoring it.
        assert elapsed < (3.5 if ignore_sigterm else 1.5), elapsed
        assert [t["state"] for t in farm.tasks(job["id"])] == ["cancelled"] * 3


def test_a_render_that_stops_making_progress_is_stopped_and_failed(farm: FarmServer, tmp_path: Path) -> None:
    piddir = tmp_path / "pids"
    stage = write_fake_stage(tmp_path / "s.usda", stall_frames=[2], fake_seconds=0.2, pid_dir=str(piddir))
    job = farm.upload({"name": "stall", "frames": "1-3", "stall_timeout": 1.0, "max_retries": 0}, stage).json()
    farm.start_worker("w1")
    done = farm.wait_job(job["id"], timeout=60)
    tasks = {t["frames"][0]: t for t in farm.tasks(job["id"])}
    assert done["state"] == "failed"
    assert tasks[2]["state"] == "failed" and "no progress for 1 s" in tasks[2]["last_error"]
    assert tasks[1]["state"] == tasks[3]["state"] == "completed"
    files = sorted(piddir.glob("*.pid"), key=lambda p: p.stat().st_mtime)
    assert len(files) == 2  # the hung render subprocess, then a fresh one for frame 3
    assert not alive(int(files[0].stem)) and alive(int(files[1].stem))


def test_a_task_past_its_timeout_is_failed_and_its_render_killed(farm: FarmServer, tmp_path: Path) -> None:
    piddir = tmp_path / "pids"
    stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=60.0, pid_dir=str(piddir))
    job = farm.upload({"name": "slow", "frames": "1", "task_timeout": 1.5, "max_retries": 0}, stage).json()
    farm.start_worker("w1")
    # Wait for the render subprocess, not for the task to be seen active: on a loaded
    # machine the 1.5 s can run out between two polls, and the task is failed already.
    deadline = time.time() + 60
    while not pids(piddir) and time.time() < deadline:
        time.sleep(0.05)
    (child,) = pids(piddir)
    done = farm.wait_job(job["id"], timeout=30)
    assert done["state"] == "failed"
    (task,) = farm.tasks(job["id"])
    assert task["last_error"].startswith("timeout: task ran longer than 1.5 s")
    deadline = time.time() + 5
    while alive(child) and time.time() < deadline:
        time.sleep(0.05)
    assert not alive(child)


def test_a_worker_cut_off_from_the_server_stops_its_render_when_its_lease_runs_out(farm: FarmServer,
                                                                                   tmp_path: Path) -> None:
    piddir = tmp_path / "pids"
    stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=60.0, pid_dir=str(piddir))
    job = farm.upload({"name": "partition", "frames": "1"}, stage).json()
    worker = farm.start_worker("w1")
    farm.wait_task(job["id"], lambda t: t["state"] == "active" and t["progress"] > 0)
    (child,) = pids(piddir)
    assert farm.proc is not None
    os.kill(farm.proc.pid, signal.SIGSTOP)  # the server stops answering (a network partition)
    try:
        start = time.monotonic()
        while alive(child) and time.monotonic() - start < 15:
            time.sleep(0.05)
        elapsed = time.monotonic() - start
    finally:
        os.kill(farm.proc.pid, signal.SIGCONT)
    assert not alive(child), "a worker that cannot renew its lease kept rendering"
    assert elapsed < farm.lease_seconds + 3.0  # the lease (3 s), a heartbeat timeout, the grace
    assert worker.poll() is None  # the worker itself waits for the server to come back
    farm.wait_task(job["id"], lambda t: t["state"] == "active" and t["attempts"] == 1, timeout=30)


def test_pause_with_stop_running_stops_the_render_and_requeues_the_task(farm: FarmServer, tmp_path: Path) -> None:
    piddir = tmp_path / "pids"
    stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=60.0, pid_dir=str(piddir))
    job = farm.upload({"name": "pause", "frames": "1", "max_retries": 0}, stage).json()
    farm.start_worker("w1")
    farm.wait_task(job["id"], lambda t: t["state"] == "active" and t["progress"] > 0)
    (child,) = pids(piddir)
    with farm.api() as api:
        assert api.post(f"/api/v1/jobs/{job['id']}/pause", params={"stop_running": True}).json()["state"] == "paused"
    start = time.monotonic()
    while alive(child) and time.monotonic() - start < 10:
        time.sleep(0.05)
    assert not alive(child) and time.monotonic() - start < 3.0
    (task,) = farm.tasks(job["id"])
    assert (task["state"], task["attempts"]) == ("queued", 0)
