"""The service's CPU per worker request: what one farm service can carry.

    .venv/bin/python -m bench.service_requests [--tasks 200]

Starts `tessera serve` with no worker, on a SQLite store in a temporary folder, submits a
frame job of `--tasks` frames (a stage of the test suite's stand-in renderer: nothing
renders), and makes the calls a worker makes for each task itself: a lease, one
heartbeat, and a report carrying one 300 kB output. The service's CPU time for each call
comes from /proc (user + system, in clock ticks, so it is averaged over the tasks). The
same calls are then made below the HTTP layer, on `farm.manager.dispatch` directly in this
process against a fresh store, to show how much of each is FastAPI, the token check and
the parsing. Prints the mean per call and what that caps one service at. Asserts
nothing; a peer is not needed, the figures are for the farm's notes (docs/farm.md).
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "farm"))

from farmtest import FarmServer, write_fake_stage  # noqa: E402

from tessera.farm.client import FarmClient  # noqa: E402
from tessera.farm.job.spec import JobSpec  # noqa: E402
from tessera.farm.manager import dispatch  # noqa: E402
from tessera.farm.manager.config import FarmConfig  # noqa: E402
from tessera.farm.state_machine.jobs import create_job  # noqa: E402
from tessera.farm.state_machine.workers import register_worker  # noqa: E402
from tessera.farm.store.db import Store, sqlite_url  # noqa: E402

OUTPUT_BYTES = 300_000
WARM_UP_TASKS = 5  # not counted: the first calls compile SQL and fill caches
CALLS = ("lease", "heartbeat", "report")


def process_cpu(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def through_http(tasks: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        (folder / "shared").mkdir()
        stage = write_fake_stage(folder / "shared" / "shot.usda", fake_seconds=0.0)
        farm = FarmServer(data_dir=folder / "data", shared_roots=[folder / "shared"], lease_seconds=60)
        farm.start()
        try:
            assert farm.proc is not None
            pid = farm.proc.pid
            client = FarmClient(farm.url, farm.worker_token)
            worker = client.register("bench", "localhost", [], [])["worker_id"]
            job = farm.api().post("/api/v1/jobs", json={"name": "requests", "stage": str(stage),
                                                         "frames": f"1-{tasks}"}).json()
            output = folder / "output.exr"
            output.write_bytes(os.urandom(OUTPUT_BYTES))
            time.sleep(1.0)  # the service's start-up work is done
            cpu: dict[str, list[float]] = {name: [] for name in CALLS}

            def timed(name: str, call: Callable[[], object]) -> object:
                before = process_cpu(pid)
                result = call()
                time.sleep(0.02)  # let the service finish the request's tail (logging, events)
                cpu[name].append(process_cpu(pid) - before)
                return result

            for _ in range(tasks):
                offer = timed("lease", lambda: client.lease(worker, job["id"]))
                assert isinstance(offer, dict)
                task, lease, frame = offer["task_id"], offer["lease_id"], offer["frames"][0]
                timed("heartbeat", lambda t=task, le=lease: client.heartbeat(worker, t, le, 0.5, ["a log line"]))
                timed("report", lambda t=task, le=lease, f=frame: client.report(worker, t, le, 1.0, ["done"],
                                                                                [(f, 0, None, output)]))
            client.close()
        finally:
            farm.close()
    return {name: statistics.mean(values[WARM_UP_TASKS:]) for name, values in cpu.items()}


def below_http(tasks: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        config = FarmConfig(data_dir=folder)
        store = Store(sqlite_url(folder / "farm.db"))
        store.upgrade()
        with store.session() as session:
            job = create_job(session, JobSpec(name="requests", stage="/s.usda", frames=f"1-{tasks}"),
                             stage_path="/s.usda", submitted_by="bench")
            job_id = job.id
            worker = register_worker(session, name="bench", hostname="localhost", pools=[], tags=[],
                                     token_id="bench").id
        body = os.urandom(OUTPUT_BYTES)
        cpu: dict[str, list[float]] = {name: [] for name in CALLS}
        for _ in range(tasks):
            started = time.process_time()
            offer = dispatch.lease(store, config, worker_id=worker, token_id="bench", warm_job_id=job_id)
            assert offer is not None
            cpu["lease"].append(time.process_time() - started)
            started = time.process_time()
            dispatch.heartbeat(store, config, worker_id=worker, token_id="bench", task_id=offer.task_id,
                               lease_id=offer.lease_id, progress=0.5, log=["a log line"])
            cpu["heartbeat"].append(time.process_time() - started)
            started = time.process_time()
            dispatch.report(store, config, worker_id=worker, token_id="bench", task_id=offer.task_id,
                            lease_id=offer.lease_id, render_seconds=1.0, log=["done"],
                            outputs=[(offer.frames[0], 0, None, io.BytesIO(body))], max_bytes=1 << 30)
            cpu["report"].append(time.process_time() - started)
        store.dispose()
    return {name: statistics.mean(values[WARM_UP_TASKS:]) for name, values in cpu.items()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.service_requests")
    p.add_argument("--tasks", type=int, default=200)
    args = p.parse_args(argv)
    http = through_http(args.tasks)
    direct = below_http(args.tasks)
    print(f"service CPU per worker request, mean over {args.tasks - WARM_UP_TASKS} tasks (SQLite store)")
    print(f"  {'request':28s} {'through HTTP':>14s} {'farm.manager.dispatch alone':>20s}")
    for name in CALLS:
        label = f"report ({OUTPUT_BYTES // 1000} kB output)" if name == "report" else name
        print(f"  {label:28s} {http[name] * 1000:11.2f} ms {direct[name] * 1000:17.2f} ms")
    per_task = sum(http.values())
    print(f"  a task with one heartbeat: {per_task * 1000:.1f} ms of service CPU, so one service core "
          f"carries about {1 / per_task:.0f} such tasks a second")
    return 0


if __name__ == "__main__":
    sys.exit(main())
