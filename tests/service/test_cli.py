"""`tessera submit`, `tessera jobs` and `tessera serve`'s local pool, as a user runs them."""

import json
import os
import subprocess
import zipfile
from pathlib import Path

from farmtest import FAKE_RENDER, PYTHON, REPO, FarmServer, write_fake_stage


def tessera(
    farm: FarmServer, *args: str, token: str | None = None, timeout: float = 120,
) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, TESSERA_SERVER=farm.url, TESSERA_TOKEN=token if token is not None else farm.token)
    return subprocess.run([PYTHON, "-m", "tessera.renderer.cli.main", *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_submit_wait_list_show_log_and_download(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "shot.usda", fake_seconds=0.1)
    farm.start_worker("w1")
    done = tessera(farm, "submit", str(stage), "-f", "1-3", "--tiles", "2", "1", "-r", "16", "8",
                   "--priority", "70", "--wait")
    assert done.returncode == 0, done.stderr
    job_id = done.stdout.strip()
    listing = tessera(farm, "jobs", "list")
    assert job_id in listing.stdout and "completed" in listing.stdout and "100.0%" in listing.stdout
    show = tessera(farm, "jobs", "--json", "show", job_id)
    assert json.loads(show.stdout)["priority"] == 70
    tasks = tessera(farm, "jobs", "--json", "tasks", job_id)
    first = json.loads(tasks.stdout)[0]
    assert first["payload"]["tile"] == [2, 1, 0]
    log = tessera(farm, "jobs", "log", first["id"])
    assert "fake renderer opened" in log.stdout
    dest = tmp_path / "frames"
    got = tessera(farm, "jobs", "download", job_id, str(dest))
    assert got.returncode == 0 and sorted(p.name for p in dest.iterdir()) == [
        "beauty.0001.exr", "beauty.0002.exr", "beauty.0003.exr"]
    exported = json.loads(tessera(farm, "jobs", "export", job_id).stdout)
    template = tmp_path / "t.json"
    template.write_text(json.dumps(exported))
    again = tessera(farm, "submit", "--openjd", str(template), "-p", f"Stage={farm.shared_roots[0] / 'x.usda'}")
    assert again.returncode == 1 and "does not exist" in again.stderr  # the parameter was used
    workers = tessera(farm, "jobs", "workers")
    assert "w1" in workers.stdout


def test_submit_a_folder_as_a_zip_bundle_and_a_failing_job_exits_4(farm: FarmServer, tmp_path: Path) -> None:
    folder = tmp_path / "shot"
    folder.mkdir()
    write_fake_stage(folder / "main.usda", crash_frames=[1])
    (folder / "tex").mkdir()
    (folder / "tex" / "wood.txt").write_text("pretend texture")
    farm.start_worker("w1")
    result = tessera(farm, "submit", str(folder), "--stage-in-bundle", "main.usda", "--max-retries", "0", "--wait")
    assert result.returncode == 4, (result.stdout, result.stderr)
    assert "failed" in result.stderr
    job_id = result.stdout.strip()
    with farm.api() as api:
        bundle = api.get(f"/api/v1/jobs/{job_id}").json()["spec"]["bundle"]
    with zipfile.ZipFile(next((farm.data_dir / "bundles" / bundle).glob("*.zip"))) as zf:
        assert sorted(zf.namelist()) == ["main.usda", "tex/wood.txt"]


def test_cli_errors_have_exit_codes(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda")
    bad = tessera(farm, "submit", str(stage), "-f", "9-1")
    assert bad.returncode == 1 and "ends before it starts" in bad.stderr
    denied = tessera(farm, "submit", str(stage), token="tsr_wrong")
    assert denied.returncode == 1 and "unknown or revoked" in denied.stderr
    no_token = tessera(farm, "jobs", "list", token="")
    assert no_token.returncode == 2
    env = dict(os.environ, TESSERA_TOKEN="x")
    unreachable = subprocess.run([PYTHON, "-m", "tessera.renderer.cli.main", "jobs", "--server", "http://127.0.0.1:9",
                                  "list"], cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert unreachable.returncode == 3 and "cannot reach" in unreachable.stderr


def test_serve_runs_a_local_worker_pool(tmp_path: Path) -> None:
    farm = FarmServer(data_dir=tmp_path / "data", local_workers=2, render_command=FAKE_RENDER).start()
    try:
        stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=0.3)
        job = farm.upload({"name": "local", "frames": "1-4"}, stage).json()
        assert farm.wait_job(job["id"], timeout=90)["state"] == "completed"
        with farm.api() as api:
            names = {w["name"] for w in api.get("/api/v1/workers").json()}
        assert names == {"local-0", "local-1"}
        assert len({t["worker_id"] for t in farm.tasks(job["id"])}) == 2
    finally:
        farm.close()
    with open(tmp_path / "data" / "serve.log") as log:
        assert "admin token tsr_" in log.read()


def test_wrangler_commands_priority_rerender_and_drain(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(farm.shared_roots[0] / "s.usda", fake_seconds=0.1)
    job_id = tessera(farm, "submit", str(stage), "--shared", "-f", "1-2").stdout.strip()
    assert tessera(farm, "jobs", "priority", job_id, "90").stdout.strip() == f"{job_id} priority 90"
    worker = farm.start_worker("w1")
    assert farm.wait_job(job_id)["state"] == "completed"
    first = farm.tasks(job_id)[0]
    assert tessera(farm, "jobs", "retry-task", first["id"]).stdout.split()[1] == "queued"  # render frame 1 again
    assert farm.wait_job(job_id)["state"] == "completed"
    with farm.api() as api:
        (w,) = api.get("/api/v1/workers").json()
    assert "disabled" in tessera(farm, "jobs", "disable-worker", w["id"]).stdout
    second = tessera(farm, "submit", str(stage), "--shared", "-f", "3").stdout.strip()
    import time

    time.sleep(1.5)  # several idle lease polls of the drained worker
    assert farm.job(second)["state"] == "queued"
    assert "enabled" in tessera(farm, "jobs", "enable-worker", w["id"]).stdout
    assert farm.wait_job(second)["state"] == "completed"
    assert worker.poll() is None
