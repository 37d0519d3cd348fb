"""The REST API against a real `tessera serve` under uvicorn (SQLite store)."""

import json
from pathlib import Path

import httpx
from farmtest import FarmServer, write_fake_stage

from tessera.service.openapi import PATH as OPENAPI_PATH
from tessera.service.openapi import render as render_openapi


def test_openapi_document_is_current() -> None:
    assert json.loads(OPENAPI_PATH.read_text()) == json.loads(render_openapi()), \
        "schemas/openapi.json is stale: run python -m tessera.service.openapi"


def test_health_metrics_and_dashboard_need_no_token(farm: FarmServer) -> None:
    assert httpx.get(f"{farm.url}/healthz").json() == {"status": "ok", "leads": "sweeper assembler"}
    metrics = httpx.get(f"{farm.url}/metrics").text
    assert 'tessera_jobs{state="queued"} 0' in metrics and "# TYPE tessera_tasks gauge" in metrics
    page = httpx.get(f"{farm.url}/")
    assert page.status_code == 200 and "Tessera farm" in page.text


def test_submit_list_filter_detail_and_control(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(farm.shared_roots[0] / "shot.usda")
    with farm.api() as api:
        a = api.post("/api/v1/jobs", json={"name": "alpha", "stage": str(stage), "frames": "1-4", "pool": "fx"})
        assert a.status_code == 201, a.text
        b = api.post("/api/v1/jobs", json={"name": "beta", "stage": str(stage), "frames": "1-2x1", "priority": 80})
        assert b.status_code == 201
        job_a, job_b = a.json(), b.json()
        assert job_a["state"] == "queued" and job_a["task_count"] == 4
        assert job_a["progress"]["percent"] == 0 and job_a["progress"]["frames_total"] == 4
        page = api.get("/api/v1/jobs").json()
        assert page["total"] == 2
        assert [j["name"] for j in api.get("/api/v1/jobs", params={"pool": "fx"}).json()["jobs"]] == ["alpha"]
        assert [j["name"] for j in api.get("/api/v1/jobs", params={"name": "bet"}).json()["jobs"]] == ["beta"]
        assert api.get("/api/v1/jobs", params={"state": ["completed"]}).json()["total"] == 0
        tasks = api.get(f"/api/v1/jobs/{job_a['id']}/tasks").json()
        assert [t["frames"] for t in tasks] == [[1], [2], [3], [4]]
        page_of_tasks = api.get(f"/api/v1/jobs/{job_a['id']}/tasks", params={"limit": 2, "offset": 1}).json()
        assert [t["frames"] for t in page_of_tasks] == [[2], [3]]
        assert api.get(f"/api/v1/jobs/{job_a['id']}/tasks", params={"limit": 0}).status_code == 422
        assert api.get(f"/api/v1/tasks/{tasks[0]['id']}").json()["state"] == "queued"
        assert api.post(f"/api/v1/jobs/{job_a['id']}/pause").json()["state"] == "paused"
        assert api.post(f"/api/v1/jobs/{job_a['id']}/pause").json()["state"] == "paused"
        assert api.post(f"/api/v1/jobs/{job_a['id']}/resume").json()["state"] == "queued"
        resumed_again = api.post(f"/api/v1/jobs/{job_a['id']}/resume")
        assert resumed_again.status_code == 409 and "not paused" in resumed_again.json()["message"]
        assert api.post(f"/api/v1/jobs/{job_b['id']}/cancel").json()["state"] == "cancelled"
        assert api.post(f"/api/v1/jobs/{job_b['id']}/retry").json()["state"] == "queued"
        assert api.get("/api/v1/jobs/nope").status_code == 404
        template = api.get(f"/api/v1/jobs/{job_a['id']}/openjd").json()
        assert template["specificationVersion"] == "jobtemplate-2023-09"
        again = api.post("/api/v1/jobs/openjd", json=template,
                         params={"priority": 10, "parameters": json.dumps({"Stage": str(stage)})})
        assert again.status_code == 201, again.text
        assert again.json()["task_count"] == 4 and again.json()["priority"] == 10
        live = api.delete(f"/api/v1/jobs/{job_a['id']}")
        assert live.status_code == 409 and "cancel it" in live.json()["message"]
        api.post(f"/api/v1/jobs/{job_a['id']}/cancel").raise_for_status()
        assert api.delete(f"/api/v1/jobs/{job_a['id']}").status_code == 204
        assert api.get(f"/api/v1/jobs/{job_a['id']}").status_code == 404
        assert api.get("/api/v1/jobs").json()["total"] == 2


def test_an_uploaded_tile_job_renders_assembles_and_streams_events(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "tiles.usda", fake_seconds=0.2)
    with farm.api() as api:
        response = farm.upload({"name": "tiles", "frames": "1-2",
                                "split": {"mode": "tiles", "tiles_x": 2, "tiles_y": 2},
                                "overrides": {"resolution": [20, 10]}}, stage)
        assert response.status_code == 201, response.text
        job = response.json()
        assert job["spec"]["bundle"] and job["spec"]["stage"] == "tiles.usda"
        farm.start_worker("w1")
        done = farm.wait_job(job["id"])
        assert done["state"] == "completed", done
        frames = api.get(f"/api/v1/jobs/{job['id']}/frames").json()
        assert frames == [{"frame": 1, "percent": 100.0, "assembly": "done"},
                          {"frame": 2, "percent": 100.0, "assembly": "done"}]
        cached = farm.data_dir / "workers" / "w1" / "bundles" / job["spec"]["bundle"]
        assert (cached / "tree" / "tiles.usda").read_bytes() == stage.read_bytes()  # by hash, in the cache
        assert done["progress"]["percent"] == 100 and done["progress"]["frames_done"] == 2
        outs = farm.outputs(job["id"])
        assert [o["name"] for o in outs] == ["outputs/beauty.0001.exr", "outputs/beauty.0002.exr"]
        exr = api.get(f"/api/v1/jobs/{job['id']}/outputs/{outs[0]['id']}")
        assert exr.status_code == 200 and exr.content[:4] == b"\x76\x2f\x31\x01"  # OpenEXR magic
        import hashlib

        assert hashlib.sha256(exr.content).hexdigest() == outs[0]["sha256"]
        png = api.get(f"/api/v1/jobs/{job['id']}/outputs/{outs[0]['id']}/preview")
        assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
        task = farm.tasks(job["id"])[0]
        log = api.get(f"/api/v1/tasks/{task['id']}/log").json()
        assert any("fake renderer opened" in c["text"] for c in log["chunks"])
        events = []
        with api.stream("GET", "/api/v1/events", params={"after": 0, "job_id": job["id"]}) as stream:
            for line in stream.iter_lines():
                if line.startswith("data: "):
                    events.append(json.loads(line[6:]))
                    if events[-1]["kind"] == "job" and events[-1]["data"]["state"] == "completed":
                        break
        kinds = {e["kind"] for e in events}
        assert {"job", "task", "frame"} <= kinds
        assert [e["id"] for e in events] == sorted(e["id"] for e in events)
        workers = api.get("/api/v1/workers").json()
        assert workers[0]["name"] == "w1" and workers[0]["warm_job_id"] == job["id"]
        metrics = httpx.get(f"{farm.url}/metrics").text
        assert 'tessera_tasks{state="completed"} 8' in metrics


def test_a_zip_bundle_without_a_stage_name_uses_its_only_top_level_stage(farm: FarmServer, tmp_path: Path) -> None:
    import zipfile

    bundle = tmp_path / "shot.zip"
    with zipfile.ZipFile(bundle, "w") as zf:
        zf.write(write_fake_stage(tmp_path / "main.usda"), "main.usda")
        zf.writestr("layers/anim.usda", "#usda 1.0\n")
    job = farm.upload({"name": "zip", "frames": "1"}, bundle)
    assert job.status_code == 201, job.text
    assert job.json()["spec"]["stage"] == "main.usda"
    with zipfile.ZipFile(bundle, "a") as zf:
        zf.writestr("other.usda", "#usda 1.0\n")
    ambiguous = farm.upload({"name": "zip", "frames": "1"}, bundle)
    assert ambiguous.status_code == 422 and "main.usda, other.usda" in ambiguous.json()["message"]


def test_a_chunked_frame_job_and_a_sample_pass_job_complete(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda")
    chunked = farm.upload({"name": "chunks", "frames": "1-5", "split": {"chunk_size": 2},
                           "outputs": ["img.$F4.exr"]}, stage).json()
    passes = farm.upload({"name": "passes", "frames": "7",
                          "split": {"mode": "samples", "passes": [2, 2, 4]}}, stage).json()
    farm.start_worker("w1")
    assert farm.wait_job(chunked["id"])["state"] == "completed"
    assert farm.wait_job(passes["id"])["state"] == "completed"
    assert [o["name"] for o in farm.outputs(chunked["id"])] == [f"outputs/img.000{i}.exr" for i in range(1, 6)]
    assert [o["name"] for o in farm.outputs(passes["id"])] == ["outputs/beauty.0007.exr"]


def test_tokens_roles_and_revocation(farm: FarmServer) -> None:
    with farm.api() as api:
        made = api.post("/api/v1/tokens", json={"name": "artist", "role": "submitter"}).json()
        assert made["token"].startswith("tsr_")
        listed = api.get("/api/v1/tokens").json()
        assert listed and all(t["token"] is None for t in listed)  # secrets are never shown again
    with farm.api(made["token"]) as artist:
        assert artist.get("/api/v1/jobs").status_code == 200
        assert artist.post("/api/v1/tokens", json={"name": "x", "role": "admin"}).status_code == 403
    with farm.api() as api:
        assert api.delete(f"/api/v1/tokens/{made['id']}").status_code == 204
    with farm.api(made["token"]) as artist:
        denied = artist.get("/api/v1/jobs")
        assert denied.status_code == 401 and "revoked" in denied.json()["message"]


def test_frames_can_be_written_straight_to_shared_storage(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda")
    renders = farm.shared_roots[0] / "renders" / "sh010"
    frames = farm.upload({"name": "shared", "frames": "1-3", "output_dir": str(renders),
                          "outputs": ["sh010.$F4.exr"]}, stage).json()
    tiles = farm.upload({"name": "shared-tiles", "frames": "5", "output_dir": str(renders),
                         "split": {"mode": "tiles", "tiles_x": 2, "tiles_y": 2}}, stage).json()
    farm.start_worker("w1")
    assert farm.wait_job(frames["id"])["state"] == "completed"
    assert farm.wait_job(tiles["id"])["state"] == "completed"
    assert sorted(p.name for p in renders.iterdir()) == ["beauty.0005.exr", "sh010.0001.exr", "sh010.0002.exr",
                                                          "sh010.0003.exr"]
    outs = farm.outputs(frames["id"])
    assert {o["location"] for o in outs} == {"shared"} and outs[0]["name"] == str(renders / "sh010.0001.exr")
    assert not (farm.data_dir / "jobs" / frames["id"] / "outputs").exists()  # nothing was uploaded
    with farm.api() as api:
        got = api.get(f"/api/v1/jobs/{frames['id']}/outputs/{outs[0]['id']}")
        assert got.status_code == 200 and got.content == (renders / "sh010.0001.exr").read_bytes()
        outside = api.post("/api/v1/jobs", json={"name": "x", "stage": str(farm.shared_roots[0] / "s.usda"),
                                                 "output_dir": "/tmp/elsewhere"})
    assert outside.status_code == 422 and "output_dir /tmp/elsewhere is outside" in outside.json()["message"]


def test_an_idle_worker_waiting_in_a_long_poll_starts_new_work_at_once(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda")
    farm.start_worker("idle", "--poll", "30")  # polling alone would take up to 30 s
    import time as _time

    _time.sleep(6.5)  # registered, one long-poll (5 s) ran out, waiting in the next
    job = farm.upload({"name": "prompt", "frames": "1"}, stage).json()
    done = farm.wait_job(job["id"], timeout=20)
    (task,) = farm.tasks(job["id"])
    assert done["state"] == "completed"
    assert task["started_at"] - done["created_at"] < 1.0


def test_a_usdz_package_is_accepted_and_rendered(farm: FarmServer, tmp_path: Path) -> None:
    from pxr import Sdf, UsdUtils

    folder = tmp_path / "pkg"
    folder.mkdir()
    (folder / "wood.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    layer = Sdf.Layer.CreateNew(str(folder / "main.usda"))
    layer.customLayerData = {"fake_seconds": 0.1}
    prim = Sdf.PrimSpec(layer, "World", Sdf.SpecifierDef, "Xform")
    Sdf.AttributeSpec(prim, "tex", Sdf.ValueTypeNames.Asset).default = Sdf.AssetPath("wood.png")
    layer.Save()
    package = tmp_path / "shot.usdz"
    assert UsdUtils.CreateNewUsdzPackage(str(folder / "main.usda"), str(package))
    job = farm.upload({"name": "usdz", "frames": "1-2"}, package)
    assert job.status_code == 201, job.text
    assert job.json()["spec"]["stage"] == "shot.usdz"
    farm.start_worker("w1")
    assert farm.wait_job(job.json()["id"])["state"] == "completed"
