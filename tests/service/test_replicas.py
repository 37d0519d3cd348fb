"""Two `tessera serve` replicas on one PostgreSQL, with a shared store (docs/farm.md,
"Several replicas"): workers spread over both, one replica killed with SIGKILL mid-job.

The job completes on the other, every frame pixel-exact against a plain `tessera render`
of it: the killed replica's workers fail over (`--server A,B`), the survivor takes the
sweeper and the assembler over, and what the dead one had stored (bundle, parts,
assembled frames) is on the shared store for the survivor to use.
"""

from __future__ import annotations

import shutil
import signal
import subprocess
import time
from pathlib import Path

import httpx
import numpy as np
import OpenImageIO as oiio
import pytest
from farmtest import PYTHON, REPO, SCENES, FarmServer, create_database, real_renderer_problem

STAGE = SCENES / "sphere.usda"
RESOLUTION = ("96", "64")
SAMPLES = "32"


@pytest.fixture(scope="module", autouse=True)
def renderer_works() -> None:
    problem = real_renderer_problem()
    if problem:
        pytest.fail(problem)


def _pixels(path: Path) -> np.ndarray:
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    data = inp.read_image(0, 0, 0, inp.spec().nchannels, "double")
    inp.close()
    return data


def _bare(tmp: Path, frame: int) -> np.ndarray:
    out = tmp / f"bare.{frame:04d}.exr"
    subprocess.run([PYTHON, "-m", "tessera.renderer.cli.main", "render", str(STAGE), "-f", str(frame), "-o", str(out),
                    "-q", "-r", *RESOLUTION, "--samples", SAMPLES], cwd=REPO, check=True, timeout=300)
    return _pixels(out)


def _leads(farm: FarmServer) -> set[str]:
    return set(httpx.get(f"{farm.url}/healthz", timeout=10).json()["leads"].split())


def _wait_leads(farm: FarmServer, duties: set[str], timeout: float) -> set[str]:
    deadline = time.time() + timeout
    while time.time() < deadline and _leads(farm) != duties:
        time.sleep(0.2)
    return _leads(farm)


def test_two_replicas_on_one_postgresql_finish_a_job_when_one_is_killed(tmp_path: Path, pg_server: str) -> None:
    db_url, store = create_database(pg_server), tmp_path / "store"
    replica = {"db_url": db_url, "render_command": None, "lease_seconds": 8.0,
               "extra_args": ["--store-dir", str(store)]}
    a = FarmServer(data_dir=tmp_path / "a", **replica).start()
    b = FarmServer(data_dir=tmp_path / "b", worker_token=a.worker_token, **replica)
    b.data_dir.mkdir()
    shutil.copy2(a.data_dir / "admin-token", b.data_dir / "admin-token")  # one --token-file for both
    try:
        b.start(keep_token_file=True)
        assert b.token == a.token  # reused, not rotated under a's feet
        assert _wait_leads(a, {"sweeper", "assembler"}, 15) == {"sweeper", "assembler"}
        assert _leads(b) == set()  # one leader per duty

        spec = {"name": "replicas", "frames": "1-3", "split": {"mode": "tiles", "tiles_x": 2, "tiles_y": 2},
                "overrides": {"resolution": [int(v) for v in RESOLUTION], "samples": int(SAMPLES)}}
        job = b.upload(spec, STAGE).json()  # the bundle lands on the shared store
        a.start_worker("wa", "--server", f"{a.url},{b.url}", "--threads", "1")
        b.start_worker("wb", "--server", f"{b.url},{a.url}", "--threads", "1")
        b.wait_task(job["id"], lambda t: t["state"] == "completed", timeout=180)
        b.wait_task(job["id"], lambda t: t["state"] == "active", timeout=60)
        a.stop(signal.SIGKILL)  # the leader, mid-job, with its worker's requests in flight

        assert _wait_leads(b, {"sweeper", "assembler"}, 30) == {"sweeper", "assembler"}
        done = b.wait_job(job["id"], timeout=300)
        assert done["state"] == "completed", (done, b.tasks(job["id"]))
        tasks = b.tasks(job["id"])
        assert all(t["state"] == "completed" for t in tasks) and len(tasks) == 12
        assert len({t["worker_id"] for t in tasks}) == 2  # both workers rendered
        outputs = b.outputs(job["id"])
        assert sorted(o["frame"] for o in outputs) == [1, 2, 3]
        for output in outputs:  # stored on the shared store, whichever replica assembled it
            farm_pixels = _pixels(store / "jobs" / job["id"] / output["name"])
            assert np.array_equal(farm_pixels.view(np.uint64), _bare(tmp_path, output["frame"]).view(np.uint64))
        assert not (a.data_dir / "jobs").exists() and not (b.data_dir / "jobs").exists()
        assert f"trying {b.url}" in (a.data_dir / "worker-wa.log").read_text()  # a's worker moved to b
    finally:
        b.close()
        a.close()
