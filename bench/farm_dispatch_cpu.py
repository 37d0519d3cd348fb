"""The farm's worker calls below HTTP: CPU per register, lease and complete, in process.

    .venv/bin/python -m bench.farm_dispatch_cpu [--workers 200] [--db-url URL]

On a fresh SQLite store in a temporary folder (or the empty database at `--db-url`), one
frame job of 4 x `--workers` tasks; each worker registers, then every worker leases a
task and completes it, twice. Prints the mean `time.thread_time` of each call of
farm.manager.dispatch: the database layer's CPU without FastAPI's, steadier than the
through-HTTP figures of bench/farm_load.py on a loaded machine. Run it with another
checkout's venv to compare trees (docs/farm.md, "Many workers"). Asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from tessera.farm.job.spec import JobSpec
from tessera.farm.manager import dispatch
from tessera.farm.manager.config import FarmConfig
from tessera.farm.state_machine.jobs import create_job
from tessera.farm.store.db import Store, sqlite_url


def measure(workers: int, url: str | None, folder: Path) -> dict[str, float]:
    config = FarmConfig(data_dir=folder)
    store = Store(url or sqlite_url(folder / "farm.db"))
    store.upgrade()
    with store.session() as s:
        create_job(s, JobSpec(name="cpu", stage="/s.usda", frames=f"1-{4 * workers}"), stage_path="/s.usda",
                   submitted_by="bench")
    cpu: dict[str, list[float]] = {"register": [], "lease": [], "complete": []}
    ids = []
    for i in range(workers):
        started = time.thread_time()
        worker = dispatch.register(store, token_id="t", name=f"w{i}", hostname="h", pools=[], tags=[])
        cpu["register"].append(time.thread_time() - started)
        ids.append(getattr(worker, "id", worker))  # an older tree returns the Worker row
    for _ in range(2):
        offers = []
        for worker_id in ids:
            started = time.thread_time()
            offer = dispatch.lease(store, config, worker_id=worker_id, token_id="t", warm_job_id=None)
            cpu["lease"].append(time.thread_time() - started)
            assert offer is not None
            offers.append((worker_id, offer))
        for worker_id, offer in offers:
            started = time.thread_time()
            dispatch.complete(store, worker_id=worker_id, token_id="t", task_id=offer.task_id,
                              lease_id=offer.lease_id, render_seconds=1.0, log=[])
            cpu["complete"].append(time.thread_time() - started)
    store.dispose()
    return {kind: statistics.mean(values) for kind, values in cpu.items()}


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.farm_dispatch_cpu", description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=200)
    p.add_argument("--db-url", help="an empty database (default: SQLite in a temporary folder)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="farm-cpu-") as tmp:
        cpu = measure(args.workers, args.db_url, Path(tmp))
    print(" ".join(f"{kind} {1e3 * seconds:.2f} ms" for kind, seconds in cpu.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
