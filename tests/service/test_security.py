"""The farm's security model against a real `tessera serve` and real workers
(docs/security.md): job ownership and the wrangler role, token expiry and rotation, the
serve-admin token, the last admin token, a render child without the worker's token,
no file-existence oracle and no server folder in answers, zip edge cases, chunked
uploads."""

from __future__ import annotations

import io
import json
import os
import stat
import sys
import time
import zipfile
from pathlib import Path

import httpx
from farmtest import FAKE_RENDER, FarmServer, write_fake_stage

TRACEBACK = "Traceback (most recent call last)"


def token(farm: FarmServer, name: str, role: str, **extra: object) -> dict:
    with farm.api() as admin:
        response = admin.post("/api/v1/tokens", json={"name": name, "role": role, **extra})
    assert response.status_code == 201, response.text
    return response.json()


def submit(farm: FarmServer, secret: str, name: str, **spec: object) -> dict:
    stage = write_fake_stage(farm.shared_roots[0] / f"{name}.usda")
    with farm.api(secret) as api:
        response = api.post("/api/v1/jobs", json={"name": name, "stage": str(stage), **spec})
    assert response.status_code == 201, response.text
    return response.json()


def test_a_submitter_changes_only_its_own_jobs_and_a_wrangler_any(farm: FarmServer) -> None:
    alice, bob = token(farm, "alice", "submitter")["token"], token(farm, "bob", "submitter")["token"]
    wrangler = token(farm, "night-wrangler", "wrangler")["token"]
    job = submit(farm, alice, "sh010", frames="1-2")
    jid = job["id"]
    assert job["submitted_by"] == "alice"
    with farm.api(bob) as api:
        assert api.get(f"/api/v1/jobs/{jid}").status_code == 200  # reading is open to every submitter
        task = api.get(f"/api/v1/jobs/{jid}/tasks").json()[0]
        for call in (lambda: api.post(f"/api/v1/jobs/{jid}/pause"), lambda: api.post(f"/api/v1/jobs/{jid}/cancel"),
                     lambda: api.patch(f"/api/v1/jobs/{jid}", json={"priority": 99}),
                     lambda: api.post(f"/api/v1/jobs/{jid}/retry"), lambda: api.delete(f"/api/v1/jobs/{jid}"),
                     lambda: api.post(f"/api/v1/tasks/{task['id']}/retry")):
            refused = call()
            assert refused.status_code == 403, refused.text
            assert "belongs to 'alice'" in refused.json()["message"]
        assert api.post("/api/v1/workers/any/disable").status_code == 403  # draining is a wrangler's
    assert farm.job(jid)["state"] == "queued" and farm.job(jid)["priority"] == job["priority"]
    with farm.api(alice) as api:
        assert api.post(f"/api/v1/jobs/{jid}/pause").json()["state"] == "paused"
    with farm.api(wrangler) as api:
        assert api.post(f"/api/v1/jobs/{jid}/resume").status_code == 200
        assert api.post(f"/api/v1/jobs/{jid}/cancel").json()["state"] == "cancelled"
        assert submit(farm, wrangler, "w")["submitted_by"] == "night-wrangler"
        assert api.get("/api/v1/tokens").status_code == 403  # tokens stay an admin's
    with farm.api(alice) as api:
        assert api.delete(f"/api/v1/jobs/{jid}").status_code == 204


def test_tokens_expire_and_rotate(farm: FarmServer) -> None:
    short = token(farm, "contractor", "submitter", expires_in=1.5)
    assert short["expires_at"] is not None
    with farm.api(short["token"]) as api:
        assert api.get("/api/v1/jobs").status_code == 200
        time.sleep(2.0)
        expired = api.get("/api/v1/jobs")
    assert expired.status_code == 401 and "expired" in expired.json()["message"]
    with farm.api() as admin:
        assert short["id"] not in {t["id"] for t in admin.get("/api/v1/tokens").json()}

    carol = token(farm, "carol", "submitter", expires_in=3600)
    with farm.api(carol["token"]) as api:
        me = api.get("/api/v1/tokens/self").json()
        assert me["id"] == carol["id"] and me["role"] == "submitter"
        rotated = api.post(f"/api/v1/tokens/{carol['id']}/rotate").json()  # a token may rotate itself
    with farm.api(rotated["token"]) as api:
        assert api.post(f"/api/v1/tokens/{short['id']}/rotate").status_code == 403  # not another one
    assert rotated["id"] == carol["id"] and rotated["token"] != carol["token"]
    assert 3590 < rotated["expires_at"] - rotated["rotated_at"] <= 3600  # the same lifetime again
    with farm.api(carol["token"]) as old, farm.api(rotated["token"]) as new:
        assert old.get("/api/v1/jobs").status_code == 401
        assert new.get("/api/v1/jobs").status_code == 200
    with farm.api() as admin:  # an admin rotates any token, with a new lifetime
        again = admin.post(f"/api/v1/tokens/{carol['id']}/rotate", json={"expires_in": 60}).json()
    assert again["expires_at"] - again["rotated_at"] <= 60
    job = submit(farm, again["token"], "kept")
    assert job["submitted_by"] == "carol"  # rotation keeps the owner: the name


def test_the_last_admin_token_cannot_be_revoked(farm: FarmServer) -> None:
    with farm.api() as admin:
        admins = [t for t in admin.get("/api/v1/tokens").json() if t["role"] == "admin"]
        assert [t["name"] for t in admins] == ["serve-admin"]
        refused = admin.delete(f"/api/v1/tokens/{admins[0]['id']}")
        assert refused.status_code == 409 and "last admin token" in refused.json()["message"]
        assert admin.get("/api/v1/tokens").status_code == 200  # still works
    second = token(farm, "ops", "admin")
    with farm.api(second["token"]) as ops:
        assert ops.delete(f"/api/v1/tokens/{admins[0]['id']}").status_code == 204
        assert ops.delete(f"/api/v1/tokens/{second['id']}").status_code == 409  # now it is the last one
    with farm.api() as revoked:
        assert revoked.get("/api/v1/jobs").status_code == 401


def test_serve_reuses_its_admin_token_or_rotates_it_and_never_piles_them_up(tmp_path: Path) -> None:
    farm = FarmServer(data_dir=tmp_path / "data").start()
    first = farm.token
    try:
        farm.stop()
        farm.start(keep_token_file=True)  # the file's secret is still a live admin token: reused
        assert farm.token == first
        assert "reused from" in (farm.data_dir / "serve.log").read_text()
        assert first not in (farm.data_dir / "serve.log").read_text().split("(created)")[1]  # not printed again
        farm.stop()
        farm.start()  # no token file: the serve-admin token gets a new secret
        assert farm.token != first
        assert httpx.get(f"{farm.url}/api/v1/jobs", headers={"Authorization": f"Bearer {first}"}).status_code == 401
        token_file = farm.data_dir / "admin-token"
        token_file.chmod(0o644)  # a file others could read is not trusted: rotated again
        before = farm.token
        farm.stop()
        farm.start(keep_token_file=True)
        assert farm.token != before and stat.S_IMODE(token_file.stat().st_mode) == 0o600
        assert (farm.data_dir / "serve.log").read_text().count("(rotated)") == 2
        with farm.api() as admin:
            admins = [t for t in admin.get("/api/v1/tokens").json() if t["role"] == "admin"]
        assert [t["name"] for t in admins] == ["serve-admin"] and admins[0]["expires_at"] is None
    finally:
        farm.close()


ENV_DUMP = """
import json, os, runpy, sys
with open(sys.argv[1], "a") as out:
    out.write(json.dumps({"env": dict(os.environ), "argv": sys.argv}) + "\\n")
sys.argv = [sys.argv[2]]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def test_the_render_child_never_sees_the_workers_token(farm: FarmServer, tmp_path: Path) -> None:
    script = tmp_path / "env_dump.py"
    script.write_text(ENV_DUMP)
    dump = tmp_path / "child-env.jsonl"
    fake = FAKE_RENDER.split()[-1]
    job = submit(farm, farm.token, "envcheck")
    farm.start_worker("w-env", render_command=f"{sys.executable} {script} {dump} {fake}")
    assert farm.wait_job(job["id"])["state"] == "completed"
    seen = [json.loads(line) for line in dump.read_text().splitlines()]
    assert seen, "the render child never started"
    for child in seen:
        assert "TESSERA_TOKEN" not in child["env"]
        everything = json.dumps(child)
        assert farm.worker_token not in everything and farm.token not in everything


def _zip(entries: list[tuple[str, bytes | str, bool]]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data, is_link in entries:
            info = zipfile.ZipInfo(name)
            if is_link:
                info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, data)
    return buf.getvalue()


def _nothing_written(farm: FarmServer) -> None:
    with farm.api() as api:
        assert api.get("/api/v1/jobs").json()["total"] == 0
    bundles = farm.data_dir / "bundles"
    assert not bundles.exists() or not any(bundles.iterdir()), list(bundles.iterdir())
    assert not any(p.name.startswith("upload-") for p in farm.data_dir.iterdir())


def test_zip_edge_cases_are_refused_with_422(farm: FarmServer) -> None:
    stage = ("s.usda", "#usda 1.0\n", False)
    cases = {
        "a loop of links": [stage, ("a", "b", True), ("b", "a", True)],
        "a link to itself": [stage, ("self", "self", True)],
        "a link then a file beneath it": [stage, ("sub/x.txt", "1", False), ("d", "sub", True),
                                          ("d/y.txt", "2", False)],
        "a file then a file beneath it": [stage, ("f", "1", False), ("f/y.txt", "2", False)],
    }
    for what, entries in cases.items():
        with farm.api() as api:
            response = api.post("/api/v1/jobs/upload", data={"spec": json.dumps({"name": "z", "stage": "s.usda"})},
                                files={"file": ("b.zip", _zip(entries))})
        assert response.status_code == 422, (what, response.text)
        body = response.json()
        assert body["error"] == "BundleError", (what, body)
        assert str(farm.data_dir) not in response.text, (what, body)
    _nothing_written(farm)


def test_a_chunked_upload_over_the_limit_gets_413(tmp_path: Path) -> None:
    farm = FarmServer(data_dir=tmp_path / "data", max_upload_mb=1).start()
    boundary = "tessera-boundary"

    def body():  # no Content-Length: httpx sends it chunked
        spec = json.dumps({"name": "big", "frames": "1"})
        yield (f'--{boundary}\r\nContent-Disposition: form-data; name="spec"\r\n\r\n{spec}\r\n--{boundary}\r\n'
               'Content-Disposition: form-data; name="file"; filename="big.usda"\r\n'
               "Content-Type: application/octet-stream\r\n\r\n#usda 1.0\n").encode()
        for _ in range(32):
            yield b"#" * 65536
        yield f"\r\n--{boundary}--\r\n".encode()

    try:
        with farm.api() as api:
            response = api.post("/api/v1/jobs/upload", content=body(),
                                headers={"Content-Type": f"multipart/form-data; boundary={boundary}"})
        assert response.request.headers.get("transfer-encoding") == "chunked"
        assert response.status_code == 413, response.text
        assert response.json()["error"] == "PayloadTooLargeError"
        _nothing_written(farm)
    finally:
        farm.close()


def test_api_errors_name_no_server_folder(farm: FarmServer) -> None:
    broken = b'#usda 1.0\ndef Xform "W"\n{\n    float x = \n}\n'
    outside = b'#usda 1.0\ndef Xform "W" ( references = @../../other/tree/x.usda@ )\n{\n}\n'
    for name, data in (("broken.usda", broken), ("outside.usda", outside)):
        with farm.api() as api:
            response = api.post("/api/v1/jobs/upload", data={"spec": json.dumps({"name": "p"})},
                                files={"file": (name, data)})
        assert response.status_code == 422, response.text
        for folder in {str(farm.data_dir), os.path.realpath(farm.data_dir)}:
            assert folder not in response.text, response.text
        assert TRACEBACK not in response.text
    assert "<bundle>" in response.text or "<data>" in response.text, response.text


def test_task_logs_are_no_file_existence_oracle(tmp_path: Path) -> None:
    """The real renderer on a real worker: a stage names a VDB outside the farm's roots by
    a string filePath (the submission's check cannot see it). The task fails with the
    same answer whether that file exists or not, and its log shows neither a traceback
    nor the worker's cache folder."""
    import numpy as np

    from tessera.renderer import _core

    shared, outside = tmp_path / "shared", tmp_path / "not-shared"
    shared.mkdir()
    outside.mkdir()
    _core.write_vdb(str(outside / "exists.vdb"), [("density", np.ones((2, 2, 2), np.float32), 0.5, (0, 0, 0))])
    farm = FarmServer(data_dir=tmp_path / "data", shared_roots=[shared], render_command=None).start()
    try:
        jobs = {}
        for name in ("exists", "missing"):
            stage = shared / f"{name}.usda"
            stage.write_text(f'#usda 1.0\ndef Volume "V"\n{{\n    rel field:density = </V/D>\n'
                             f'    def OpenVDBAsset "D"\n    {{\n        string filePath = "{outside / name}.vdb"\n'
                             f'    }}\n}}\n')
            with farm.api() as api:
                response = api.post("/api/v1/jobs", json={"name": name, "stage": str(stage), "max_retries": 0,
                                                          "overrides": {"resolution": [8, 6], "samples": 1}})
            assert response.status_code == 201, response.text  # the submission's check sees no asset
            jobs[name] = response.json()["id"]
        farm.start_worker("w-real", render_command=None)
        answers = {}
        for name, jid in jobs.items():
            assert farm.wait_job(jid, timeout=180)["state"] == "failed"
            task = farm.tasks(jid)[0]
            with farm.api() as api:
                log = "\n".join(c["text"] for c in api.get(f"/api/v1/tasks/{task['id']}/log").json()["chunks"])
            assert "outside the job's asset roots" in task["last_error"], task
            assert TRACEBACK not in log, log
            cache = farm.data_dir / "workers"
            assert str(cache) not in log and os.path.realpath(cache) not in log, log
            answers[name] = task["last_error"].replace(name, "X")
        assert answers["exists"] == answers["missing"], answers
    finally:
        farm.close()
