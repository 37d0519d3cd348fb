"""Job dependencies through real `tessera serve` processes and real workers (the fake render
child), on SQLite and on PostgreSQL, and across two replicas on one PostgreSQL: a chain
A -> B -> C renders in order, a failed or cancelled dependency ends its dependents with
a reason naming it, bad dependencies are refused with 422, a wrangler removes one."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from farmtest import PYTHON, REPO, FarmServer, create_database, write_fake_stage


@pytest.fixture(params=["sqlite", "postgresql"])
def farm_db(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[FarmServer]:
    shared = tmp_path / "shared"
    shared.mkdir()
    url = create_database(request.getfixturevalue("pg_server")) if request.param == "postgresql" else None
    server = FarmServer(data_dir=tmp_path / "data", db_url=url, shared_roots=[shared]).start()
    yield server
    server.close()


def tessera(farm: FarmServer, *args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, TESSERA_SERVER=farm.url, TESSERA_TOKEN=farm.token)
    return subprocess.run([PYTHON, "-m", "tessera.renderer.cli.main", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)


def submit_cli(farm: FarmServer, stage: Path, *args: str) -> str:
    done = tessera(farm, "submit", str(stage), *args)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def feed_until(farm: FarmServer, job_id: str, state: str) -> list[dict]:
    """The change feed from its start up to the event of `job_id` becoming `state`."""
    events = []
    with farm.api() as api, api.stream("GET", "/api/v1/events", params={"after": 0}) as stream:
        for line in stream.iter_lines():
            if line.startswith("data: "):
                events.append(json.loads(line[6:]))
                last = events[-1]
                if last["kind"] == "job" and last["job_id"] == job_id and last["data"]["state"] == state:
                    return events
    raise AssertionError(f"the feed ended before {job_id} was {state}")


def assert_ran_after(events: list[dict], later: str, earlier: str) -> None:
    """No task of `later` was leased before `earlier` completed: by the feed's order and by
    the server's clock at each event. (Not by the tasks' `started_at`: a lease reads the
    clock before it looks for work, so under load it may read it a few ms before the
    completion it then finds; 21 ms was seen at load 12.)"""
    done = next(e for e in events if e["kind"] == "job" and e["job_id"] == earlier
                and e["data"]["state"] == "completed")
    leases = [e for e in events if e["kind"] == "task" and e["job_id"] == later and e["data"]["state"] == "active"]
    assert leases, f"no lease of {later} in the feed"
    assert min(e["id"] for e in leases) > done["id"]
    assert min(e["at"] for e in leases) >= done["at"], (min(e["at"] for e in leases), done["at"])


def test_a_chain_renders_in_order(farm_db: FarmServer, tmp_path: Path) -> None:
    farm = farm_db
    stage = write_fake_stage(tmp_path / "shot.usda", fake_seconds=0.3)
    a = submit_cli(farm, stage, "--name", "a", "-f", "1-4")
    b = submit_cli(farm, stage, "--name", "b", "-f", "1-4", "--after", a)
    c = submit_cli(farm, stage, "--name", "c", "-f", "1-2", "--after", f"{b},{a}")
    assert [farm.job(j)["state"] for j in (a, b, c)] == ["queued", "waiting", "waiting"]
    shown = farm.job(c)
    assert sorted(d["id"] for d in shown["depends_on"]) == sorted([a, b]) and shown["dependents"] == []
    assert [d["id"] for d in farm.job(a)["dependents"]] == [b, c]
    with farm.api() as api:  # the state filter knows `waiting`
        waiting = api.get("/api/v1/jobs", params={"state": "waiting"}).raise_for_status().json()
    assert sorted(j["id"] for j in waiting["jobs"]) == sorted([b, c])
    farm.start_worker("w1")
    farm.start_worker("w2")
    assert farm.wait_job(c, timeout=180)["state"] == "completed"
    assert all(farm.job(j)["state"] == "completed" for j in (a, b))
    events = feed_until(farm, c, "completed")
    assert_ran_after(events, b, a)
    assert_ran_after(events, c, b)
    assert_ran_after(events, c, a)


def test_a_failed_or_cancelled_dependency_ends_its_dependents(farm_db: FarmServer, tmp_path: Path) -> None:
    farm = farm_db
    failing = write_fake_stage(tmp_path / "bad.usda", fail_frames=[2])
    good = write_fake_stage(tmp_path / "good.usda", fake_seconds=0.1)
    with farm.api() as api:
        def submit(stage: Path, **spec: object) -> str:
            with open(stage, "rb") as f:
                response = api.post("/api/v1/jobs/upload", data={"spec": json.dumps(spec)},
                                    files={"file": (stage.name, f)})
            assert response.status_code == 201, response.text
            return response.json()["id"]

        a = submit(failing, name="a", frames="1-3", max_retries=0)
        b = submit(good, name="b", frames="1-3", depends_on=[a])
        c = submit(good, name="c", depends_on=[b])
        held = submit(good, name="held", frames="1-2")
        d = submit(good, name="d", depends_on=[held])
        api.post(f"/api/v1/jobs/{held}/cancel").raise_for_status()
    assert farm.job(d)["state"] == "cancelled"
    assert farm.job(d)["message"] == f"dependency {held} (held) was cancelled"
    farm.start_worker("w1")
    assert farm.wait_job(a)["state"] == "failed"
    assert farm.wait_job(c)["state"] == "failed"
    assert farm.job(b)["message"] == f"dependency {a} (a) failed"
    assert farm.job(c)["message"] == f"dependency {b} (b) failed"
    assert {t["state"] for t in farm.tasks(b)} == {"cancelled"} and all(t["started_at"] is None
                                                                       for t in farm.tasks(b))
    with farm.api() as api:
        refused = api.post(f"/api/v1/jobs/{b}/retry")
    assert refused.status_code == 409 and f"depends on job {a} (a), which is failed" in refused.json()["message"]


def test_bad_dependencies_are_refused_and_a_wrangler_removes_one(farm: FarmServer, tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda")
    with farm.api() as api:
        def submit(**spec: object):  # type: ignore[no-untyped-def]
            with open(stage, "rb") as f:
                return api.post("/api/v1/jobs/upload", data={"spec": json.dumps({"frames": "1", **spec})},
                                files={"file": (stage.name, f)})

        unknown = submit(name="x", depends_on=["0123456789abcdef"])
        assert unknown.status_code == 422 and "names no job '0123456789abcdef'" in unknown.json()["message"]
        assert unknown.json()["error"] == "DependencyError"
        assert api.get("/api/v1/jobs").json()["total"] == 0  # nothing stored
        a = submit(name="a").json()["id"]
        b = submit(name="b", depends_on=[a]).json()["id"]
        self_dep = api.post(f"/api/v1/jobs/{a}/dependencies", json={"depends_on": [a]})
        assert self_dep.status_code == 422 and "cannot depend on itself" in self_dep.json()["message"]
        cycle = api.post(f"/api/v1/jobs/{a}/dependencies", json={"depends_on": [b]})
        assert cycle.status_code == 422, cycle.text
        assert f"cycle: {a} -> {b} -> {a}" in cycle.json()["message"]
        assert cycle.json()["detail"] == {"cycle": [a, b, a]}
        missing = api.delete(f"/api/v1/jobs/{b}/dependencies/{b}")
        assert missing.status_code == 404
        wrangler = api.post("/api/v1/tokens", json={"name": "wr", "role": "wrangler"}).json()["token"]
        submitter = api.post("/api/v1/tokens", json={"name": "other", "role": "submitter"}).json()["token"]
    with farm.api(submitter) as api:  # not the owner's, not a wrangler's
        assert api.delete(f"/api/v1/jobs/{b}/dependencies/{a}").status_code == 403
    with farm.api(wrangler) as api:
        removed = api.delete(f"/api/v1/jobs/{b}/dependencies/{a}")
    assert removed.status_code == 200, removed.text
    assert removed.json()["state"] == "queued" and removed.json()["depends_on"] == []
    assert "depends_on" not in removed.json()["spec"]
    # The same from the command line.
    depend = tessera(farm, "jobs", "depend", b, a)
    assert depend.returncode == 0 and depend.stdout.strip() == f"{b} waiting waits for: {a}", depend
    show = tessera(farm, "jobs", "show", b)
    assert f"waits for {a} (a, queued)" in show.stdout, show.stdout
    refused = tessera(farm, "jobs", "depend", a, b)
    assert refused.returncode == 1 and f"cycle: {a} -> {b} -> {a}" in refused.stderr, refused
    undepend = tessera(farm, "jobs", "undepend", b, a)
    assert undepend.returncode == 0 and undepend.stdout.strip() == f"{b} queued waits for: nothing", undepend


def test_a_chain_across_two_replicas_on_one_postgresql(tmp_path: Path, pg_server: str) -> None:
    """Each replica's workers complete tasks; whichever replica completes a dependency's
    last task releases its dependent in that transaction."""
    db_url, store = create_database(pg_server), tmp_path / "store"
    replica = {"db_url": db_url, "extra_args": ["--store-dir", str(store)]}
    one = FarmServer(data_dir=tmp_path / "one", **replica).start()
    two = FarmServer(data_dir=tmp_path / "two", worker_token=one.worker_token, **replica)
    two.data_dir.mkdir()
    shutil.copy2(one.data_dir / "admin-token", two.data_dir / "admin-token")
    try:
        two.start(keep_token_file=True)
        stage = write_fake_stage(tmp_path / "shot.usda", fake_seconds=0.2)
        a = submit_cli(one, stage, "--name", "a", "-f", "1-4")
        b = submit_cli(two, stage, "--name", "b", "-f", "1-4", "--after", a)
        c = submit_cli(one, stage, "--name", "c", "-f", "1-4", "--after", b)
        one.start_worker("w1")
        two.start_worker("w2")
        assert two.wait_job(c, timeout=180)["state"] == "completed"
        events = feed_until(one, c, "completed")
        assert_ran_after(events, b, a)
        assert_ran_after(events, c, b)
        workers = {t["worker_name"] for j in (a, b, c) for t in one.tasks(j)}
        assert workers == {"w1", "w2"}, workers  # both replicas' workers took part
    finally:
        two.close()
        one.close()
