"""Bounded work and input (issue 16): the farm's limits answer 422 with a message, and
every input a fuzzer found to give a 500 gets a 4xx instead, on SQLite and PostgreSQL."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from farmtest import FarmServer, create_database, write_fake_stage


@pytest.fixture(params=["sqlite", "postgresql"])
def any_farm(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[FarmServer]:
    db_url = create_database(request.getfixturevalue("pg_server")) if request.param == "postgresql" else None
    shared = tmp_path / "shared"
    shared.mkdir()
    server = FarmServer(data_dir=tmp_path / "data", db_url=db_url, shared_roots=[shared]).start()
    yield server
    server.close()


def test_inputs_that_gave_500s_get_4xx(any_farm: FarmServer) -> None:
    farm = any_farm
    stage = write_fake_stage(farm.shared_roots[0] / "s.usda")
    with farm.api() as admin:
        job = admin.post("/api/v1/jobs", json={"name": "a", "stage": str(stage), "frames": "1-2"}).json()
    with farm.api(farm.worker_token) as worker:
        me = worker.post("/api/v1/workers/register", json={"name": "w"}).json()["worker_id"]
        offer = worker.post(f"/api/v1/workers/{me}/lease", json={}).json()
        # Reports about a task that does not exist, with a log: IntegrityError (500) before.
        for verb, body in (("complete", {}), ("fail", {"message": "x"}), ("release", {})):
            r = worker.post(f"/api/v1/workers/{me}/tasks/nosuchtask/{verb}",
                            json={"lease_id": "0" * 16, "log": ["a line"], **body})
            assert r.status_code == 404 and r.json()["error"] == "NotFoundError", (verb, r.text)
        # A NUL in a log line is kept (replaced), not a 500 on PostgreSQL.
        beat = worker.post(f"/api/v1/workers/{me}/tasks/{offer['task_id']}/heartbeat",
                           json={"lease_id": offer["lease_id"], "log": ["before\x00after"]})
        assert beat.status_code == 200, beat.text
        # Frames beyond 32 bits and full-width digits.
        for frame in (2**31, 2**64, "１"):
            r = worker.put(f"/api/v1/workers/{me}/tasks/{offer['task_id']}/outputs",
                           params={"lease_id": offer["lease_id"], "frame": frame}, content=b"x")
            assert r.status_code == 422 and r.json()["error"] == "ValidationError", (frame, r.text)
    with farm.api() as admin:
        log = admin.get(f"/api/v1/tasks/{offer['task_id']}/log").json()["chunks"]
        assert any("before\ufffdafter" in c["text"] for c in log)
        # Offsets and ids above 2^63, and full-width digits, in every integer field.
        for path, params in ((f"/api/v1/jobs/{job['id']}/tasks", {"offset": 2**63}),
                             ("/api/v1/jobs", {"offset": 2**64}),
                             ("/api/v1/jobs", {"limit": "１０"}),
                             (f"/api/v1/tasks/{offer['task_id']}/log", {"after": 2**63}),
                             (f"/api/v1/jobs/{job['id']}/outputs/{2**63}", {}),
                             (f"/api/v1/jobs/{job['id']}/outputs/１", {})):
            r = admin.get(path, params=params)
            assert r.status_code == 422 and r.json()["error"] == "ValidationError", (path, params, r.text)
        # A NUL in a path, a name or a stage.
        for path in ("/api/v1/jobs/a%00b", "/api/v1/tasks/%00", "/api/v1/jobs?name=x%00"):
            r = admin.get(path)
            assert r.status_code == 422 and "NUL" in r.json()["message"], (path, r.text)
        for spec in ({"name": "a\x00", "stage": str(stage)}, {"name": "a", "stage": str(stage) + "\x00"},
                     {"name": "a", "stage": str(stage), "frames": "１-５"},
                     {"name": "a", "stage": str(stage), "frames": "1-99999999999"},
                     {"name": "a", "stage": str(stage), "priority": 2**64}):
            r = admin.post("/api/v1/jobs", json=spec)
            assert r.status_code == 422 and r.json()["error"] in ("ValidationError", "JobSpecError"), (spec, r.text)
        r = admin.post("/api/v1/jobs", content=b'{"name": "a", "stage": "%s", "task_timeout": 1e400}'
                       % str(stage).encode(), headers={"content-type": "application/json"})
        assert r.status_code == 422 and r.json()["error"] == "ValidationError", r.text
        r = admin.post("/api/v1/workers/register", json={"name": "w\x00"})
        assert r.status_code == 422 and "NUL" in r.json()["message"]
        assert admin.get("/api/v1/jobs").json()["total"] == 1


def test_the_farms_limits_refuse_big_jobs_with_a_message(tmp_path: Path) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    farm = FarmServer(data_dir=tmp_path / "data", shared_roots=[shared])
    stage = write_fake_stage(shared / "s.usda")
    base = {"name": "big", "stage": str(stage)}
    cases = [
        ({"frames": "1-101"}, "max_frames_per_job", "101 frames"),
        ({"frames": "1-20", "split": {"mode": "tiles", "tiles_x": 4, "tiles_y": 2}}, "max_tasks_per_job",
         "160 tasks"),
        ({"overrides": {"resolution": [4097, 100]}}, "max_resolution", "4097x100"),
        ({"overrides": {"samples": 5000}}, "max_samples", "5000 samples"),
        ({"frames": "1-2", "split": {"mode": "samples", "passes": [4000, 1000]}}, "max_samples", "5000 samples"),
    ]
    argv = ["--max-frames-per-job", "100", "--max-tasks-per-job", "150", "--max-resolution", "4096",
            "--max-samples", "4096", "--max-queued-tasks", "120"]
    farm.extra_args = argv
    farm.start()
    try:
        with farm.api() as api:
            for extra, limit, words in cases:
                r = api.post("/api/v1/jobs", json={**base, **extra})
                assert r.status_code == 422, (extra, r.text)
                body = r.json()
                assert body["error"] == "LimitExceededError" and body["detail"]["limit"] == limit, body
                assert words in body["message"] and f"--{limit.replace('_', '-')}" in body["message"], body
            upload = farm.upload({"name": "up", "frames": "1-101"}, stage)
            assert upload.status_code == 422 and upload.json()["detail"]["limit"] == "max_frames_per_job"
            assert api.post("/api/v1/jobs", json={**base, "frames": "1-100"}).status_code == 201
            full = api.post("/api/v1/jobs", json={**base, "frames": "1-21"})
            assert full.status_code == 422 and full.json()["detail"] == {
                "limit": "max_queued_tasks", "value": 121, "max": 120}, full.text
            assert api.get("/api/v1/jobs").json()["total"] == 1
    finally:
        farm.close()
