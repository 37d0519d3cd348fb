"""A stage's own errors fail at once; transient failures are still retried.

Real `tessera serve`, real workers, the real renderer: a camera the stage lacks, a
settings value the renderer refuses, and a stage on shared storage that no longer opens
(swapped after its submission) hold for every task of the job: the first task to meet one
fails on its first attempt, though the job allows 3 retries, and the whole job fails with
it, the renderer's message as the job's, its other tasks cancelled unrun; no worker is
blocklisted. A setting refused at one frame only (a time sample) fails that frame's task
alone, and the other frames render. A render child killed mid-task (a transient failure)
is retried and the frame completes.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from farmtest import SCENES, FarmServer, real_renderer_problem


@pytest.fixture(scope="module", autouse=True)
def renderer_works() -> None:
    problem = real_renderer_problem()
    if problem:
        pytest.fail(problem)


@pytest.fixture
def real_farm(tmp_path: Path) -> Iterator[FarmServer]:
    shared = tmp_path / "shared"
    shared.mkdir()
    server = FarmServer(data_dir=tmp_path / "data", shared_roots=[shared], render_command=None,
                        lease_seconds=10.0).start()
    server.start_worker("w1", "--threads", "1")
    server.start_worker("w2", "--threads", "1")
    yield server
    server.close()


def _failures(farm: FarmServer) -> dict[str, int]:
    counts = {}
    for line in httpx.get(f"{farm.url}/metrics").text.splitlines():
        if line.startswith("tessera_task_failures_total{"):
            reason = line.split('reason="')[1].split('"')[0]
            counts[reason] = int(float(line.split()[-1]))
    return counts


def _assert_failed_at_once(farm: FarmServer, job_id: str, expected: str) -> None:
    done = farm.wait_job(job_id, timeout=120)
    assert done["state"] == "failed", done
    assert done["message"].startswith("every task would fail the same way: ") and expected in done["message"], done
    tasks = farm.tasks(job_id)
    failed = [t for t in tasks if t["state"] == "failed"]
    assert len(failed) == 1 and failed[0]["attempts"] == 1, tasks  # max_retries is 3
    assert failed[0]["last_error"].startswith("stage: ") and expected in failed[0]["last_error"], failed
    assert all(t["state"] == "cancelled" and t["attempts"] == 0 for t in tasks if t is not failed[0]), tasks
    for text in (done["message"], failed[0]["last_error"]):
        assert "Traceback" not in text and str(farm.data_dir) not in text, text


def test_a_missing_camera_and_a_bad_setting_fail_at_once_without_retries(real_farm: FarmServer,
                                                                         tmp_path: Path) -> None:
    stage = SCENES / "sphere.usda"
    no_camera = real_farm.upload({"name": "no-camera", "frames": "1-6", "max_retries": 3,
                                  "overrides": {"camera": "/World/NoSuchCamera", "samples": 1}}, stage).json()
    bad_setting = tmp_path / "bad_setting.usda"
    bad_setting.write_text(stage.read_text().replace("int tessera:samples = 4", "int tessera:samples = 0"))
    bad = real_farm.upload({"name": "bad-setting", "frames": "1-3", "max_retries": 3}, bad_setting).json()
    _assert_failed_at_once(real_farm, no_camera["id"], "/World/NoSuchCamera: camera prim not found")
    _assert_failed_at_once(real_farm, bad["id"], "tessera:samples must be at least 1")
    assert _failures(real_farm).get("stage") == 2 and _failures(real_farm).get("scene") == 0  # one per job


def test_a_setting_refused_at_one_frame_fails_that_frame_only(real_farm: FarmServer, tmp_path: Path) -> None:
    stage = SCENES / "sphere.usda"
    one_frame = tmp_path / "one_bad_frame.usda"
    animated = "int tessera:samples = 4\n        int tessera:samples.timeSamples = {1: 4, 2: 0, 3: 4}"
    one_frame.write_text(stage.read_text().replace("int tessera:samples = 4", animated))
    assert "timeSamples = {1: 4, 2: 0" in one_frame.read_text()
    job = real_farm.upload({"name": "frame-2", "frames": "1-3", "max_retries": 3,
                            "overrides": {"resolution": [24, 16]}}, one_frame).json()
    done = real_farm.wait_job(job["id"], timeout=180)
    assert done["state"] == "failed" and done["message"] == "1 task(s) failed after their retries", done
    tasks = {t["frames"][0]: t for t in real_farm.tasks(job["id"])}
    assert tasks[1]["state"] == tasks[3]["state"] == "completed", tasks
    assert tasks[2]["state"] == "failed" and tasks[2]["attempts"] == 1, tasks  # final, not retried
    error = tasks[2]["last_error"]
    assert error.startswith("scene: ") and "tessera:samples must be at least 1" in error, error
    assert _failures(real_farm).get("scene") == 1 and _failures(real_farm).get("stage") == 0


def test_a_shared_stage_that_stops_opening_fails_at_once(real_farm: FarmServer) -> None:
    shared = real_farm.shared_roots[0]
    stage = shared / "shot.usda"
    stage.write_text((SCENES / "sphere.usda").read_text())
    with real_farm.api() as api:
        job = api.post("/api/v1/jobs", json={"name": "swapped", "stage": str(stage), "frames": "1-4",
                                             "max_retries": 3, "overrides": {"samples": 1}})
    assert job.status_code == 201, job.text
    stage.write_text("#usda 1.0\n(\n  this is not USD\n")  # after the submission's check
    _assert_failed_at_once(real_farm, job.json()["id"], "shot.usda")


def test_a_killed_render_child_is_retried_and_the_frame_completes(real_farm: FarmServer, tmp_path: Path) -> None:
    slow = tmp_path / "slow.usda"
    slow.write_text((SCENES / "sphere.usda").read_text().replace("int2 resolution = (48, 32)",
                                                                 "int2 resolution = (160, 120)")
                    .replace("int tessera:samples = 4", "int tessera:samples = 256"))
    job = real_farm.upload({"name": "killed", "frames": "1", "max_retries": 3}, slow).json()
    task = real_farm.wait_task(job["id"], lambda t: t["state"] == "active" and t["progress"] > 0.05, timeout=120)
    children = _render_children(real_farm)
    assert children, "no render child found"
    for pid in children:
        os.kill(pid, signal.SIGKILL)
    done = real_farm.wait_job(job["id"], timeout=180)
    assert done["state"] == "completed", done
    again = real_farm.tasks(job["id"])[0]
    assert again["id"] == task["id"] and again["attempts"] == 1, again
    assert _failures(real_farm).get("crash") == 1


def _render_children(farm: FarmServer) -> list[int]:
    """The render children (tessera.farm.worker.render_child) busy rendering right now:
    the ones using CPU, of this farm's workers."""
    workers = {p.pid for p in farm.workers}
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().split(b"\0")
            stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if b"tessera.farm.worker.render_child" in cmdline and int(stat[1]) in workers:
            found.append((int(stat[11]) + int(stat[12]), int(entry.name)))
    if not found:
        return []
    time.sleep(0.5)
    busy = []
    for before, pid in found:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(stat[11]) + int(stat[12]) > before:
            busy.append(pid)
    return busy
