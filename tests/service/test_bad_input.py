"""Bad input gets a clear 4xx with a message, and nothing is written."""

import io
import json
import zipfile
from pathlib import Path

import httpx
import pytest
from farmtest import FarmServer, write_fake_stage


def nothing_written(farm: FarmServer) -> None:
    with farm.api() as api:
        assert api.get("/api/v1/jobs").json()["total"] == 0
    bundles = farm.data_dir / "bundles"
    assert not bundles.exists() or not any(bundles.iterdir()), list(bundles.iterdir())
    assert not any(p.name.startswith("upload-") for p in farm.data_dir.iterdir())


def zip_bytes(entries: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    return buf.getvalue()


def post_upload(farm: FarmServer, spec: dict, name: str, data: bytes, token: str | None = None) -> httpx.Response:
    with farm.api(token) as api:
        return api.post("/api/v1/jobs/upload", data={"spec": json.dumps(spec)}, files={"file": (name, data)})


@pytest.mark.parametrize(("body", "status", "message"), [
    (b'{"name": "a", "stage": ', 422, "JSON"),
    (b'{"name": "a", "stage": "/x.usda", "prority": 3}', 422, "prority"),
    (b'{"name": "a", "stage": "/x.usda", "frames": "10-1"}', 422, "ends before it starts"),
    (b'{"name": "a", "stage": "/x.usda", "frames": "1-5x0"}', 422, "step"),
    (b'{"name": "a", "stage": "/x.usda", "outputs": ["../../etc/x.exr"]}', 422, "inside the job"),
    (b'{"name": "a", "stage": "/etc/passwd"}', 422, "outside the shared roots"),
    (b'{"name": "a", "stage": "relative.usda"}', 422, "absolute path"),
    (b'[1, 2]', 422, "invalid request"),
])
def test_bad_job_json_is_a_clear_4xx(farm: FarmServer, body: bytes, status: int, message: str) -> None:
    with farm.api() as api:
        response = api.post("/api/v1/jobs", content=body, headers={"Content-Type": "application/json"})
    assert response.status_code == status, response.text
    assert message.lower() in response.json()["message"].lower(), response.json()
    nothing_written(farm)


def test_bundles_with_dotdot_or_outside_references_are_refused(farm: FarmServer) -> None:
    spec = {"name": "evil", "frames": "1"}
    dotdot = post_upload(farm, {**spec, "stage": "s.usda"}, "b.zip",
                         zip_bytes({"s.usda": b"#usda 1.0\n", "../escape.txt": b"x"}))
    assert dotdot.status_code == 422 and "'..'" in dotdot.json()["message"]
    outside = post_upload(farm, {**spec, "stage": "s.usda"}, "s.usda",
                          b'#usda 1.0\n(\n    subLayers = [@/etc/passwd@]\n)\n')
    assert outside.status_code == 422 and "/etc/passwd" in outside.json()["message"]
    assert outside.json()["error"] == "AssetOutsideRootsError"
    other_job = post_upload(farm, {**spec, "stage": "s.usda"}, "b.zip", zip_bytes({
        "s.usda": b'#usda 1.0\ndef Xform "W" ( references = @../../other/tree/x.usda@ ) {}\n'}))
    assert other_job.status_code == 422 and "outside" in other_job.json()["message"]
    not_usd = post_upload(farm, spec, "notes.txt", b"hello")
    assert not_usd.status_code == 422 and "not a bundle" in not_usd.json()["message"]
    broken = post_upload(farm, spec, "s.usda", b"this is not usd at all")
    assert broken.status_code == 422 and "USD" in broken.json()["message"]
    bad_spec = post_upload(farm, {"name": "x", "frames": "z"}, "s.usda", b"#usda 1.0\n")
    assert bad_spec.status_code == 422 and "frames" in bad_spec.json()["message"]
    nothing_written(farm)
    assert not (farm.data_dir / "escape.txt").exists()


def test_uploads_over_the_size_limit_are_refused(tmp_path: Path) -> None:
    farm = FarmServer(data_dir=tmp_path / "data", max_upload_mb=1).start()
    try:
        big = b"#usda 1.0\n" + b"#" * (2 * 1024 * 1024)
        response = post_upload(farm, {"name": "big", "frames": "1"}, "big.usda", big)
        assert response.status_code == 413 and "larger than" in response.json()["message"]
        nothing_written(farm)
    finally:
        farm.close()


def test_missing_wrong_and_misused_tokens(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(farm.shared_roots[0] / "s.usda")
    body = {"name": "a", "stage": str(stage)}
    missing = httpx.post(f"{farm.url}/api/v1/jobs", json=body)
    assert missing.status_code == 401 and "missing bearer token" in missing.json()["message"]
    assert missing.headers["www-authenticate"] == "Bearer"
    wrong = httpx.post(f"{farm.url}/api/v1/jobs", json=body, headers={"Authorization": "Bearer tsr_nope"})
    assert wrong.status_code == 401 and "unknown" in wrong.json()["message"]
    with farm.api(farm.worker_token) as worker:
        submit = worker.post("/api/v1/jobs", json=body)
        assert submit.status_code == 403 and "worker token may not" in submit.json()["message"]
        assert worker.get("/api/v1/jobs").status_code == 403
        upload = post_upload(farm, body, "s.usda", stage.read_bytes(), token=farm.worker_token)
        assert upload.status_code == 403
    with farm.api() as admin:
        artist = admin.post("/api/v1/tokens", json={"name": "artist", "role": "submitter"}).json()["token"]
    with farm.api(artist) as api:
        assert api.post("/api/v1/workers/register", json={"name": "sneaky"}).status_code == 403
    nothing_written(farm)


def test_worker_endpoints_refuse_other_workers_and_bad_leases(farm: FarmServer) -> None:
    stage = write_fake_stage(farm.shared_roots[0] / "s.usda")
    with farm.api() as admin:
        job = admin.post("/api/v1/jobs", json={"name": "a", "stage": str(stage)}).json()
        other_token = admin.post("/api/v1/tokens", json={"name": "w2", "role": "worker"}).json()["token"]
    with farm.api(farm.worker_token) as w1, farm.api(other_token) as w2:
        me = w1.post("/api/v1/workers/register", json={"name": "w1"}).json()["worker_id"]
        offer = w1.post(f"/api/v1/workers/{me}/lease", json={}).json()
        hijack = w2.post(f"/api/v1/workers/{me}/lease", json={})
        assert hijack.status_code == 403 and "another token" in hijack.json()["message"]
        stale = w1.post(f"/api/v1/workers/{me}/tasks/{offer['task_id']}/heartbeat", json={"lease_id": "0" * 16})
        assert stale.status_code == 409 and stale.json()["error"] == "LeaseLostError"
        bad_frame = w1.put(f"/api/v1/workers/{me}/tasks/{offer['task_id']}/outputs",
                           params={"lease_id": offer["lease_id"], "frame": 99}, content=b"x")
        assert bad_frame.status_code == 403 and "frame 99" in bad_frame.json()["message"]
        evil_name = w1.put(f"/api/v1/workers/{me}/tasks/{offer['task_id']}/outputs",
                           params={"lease_id": offer["lease_id"], "frame": 1, "name": "../../../x.exr"}, content=b"x")
        assert evil_name.status_code == 201  # the name is only a hint: it is flattened into the job folder
        assert evil_name.json()["name"] == "outputs/x.0001.exr"
        url = f"/api/v1/workers/{me}/tasks/{offer['task_id']}/report"
        one = [{"frame": 1, "product": 0, "name": "b.exr"}]
        stale = w1.post(url, data={"report": json.dumps({"lease_id": "0" * 16, "outputs": one})},
                        files=[("output", ("b.exr", b"x"))])
        assert stale.status_code == 409 and stale.json()["error"] == "LeaseLostError"
        miscounted = w1.post(url, data={"report": json.dumps({"lease_id": offer["lease_id"], "outputs": one * 2})},
                             files=[("output", ("b.exr", b"x"))])
        assert miscounted.status_code == 422 and "2 outputs but carries 1" in miscounted.json()["message"]
    with farm.api() as admin:
        task = admin.get(f"/api/v1/tasks/{offer['task_id']}").json()
        assert task["state"] == "active" and task["job_id"] == job["id"]  # neither report completed it
    assert not (farm.data_dir / "x.exr").exists()
