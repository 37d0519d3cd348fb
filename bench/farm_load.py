"""Load generator for the farm service: simulated workers over real HTTP.

`python -m bench.farm_load --workers 200 1000 --db sqlite postgresql` starts a
`tessera serve --workers 0` per configuration (a throwaway PostgreSQL cluster for
`postgresql`, as the tests start one), queues `--queued` tasks, and runs N simulated
workers in one asyncio process (httpx): each registers, leases a task, heartbeats it
every `--heartbeat` seconds for `--task-seconds` (with jitter) and completes it, then
leases the next. Nothing renders: this measures the service's worker protocol alone.

Printed per configuration: registration (wall time for all N workers to register, and
p99 of one registration), p50/p99/max of heartbeat and lease latency, requests per
second, the service's CPU (from /proc: cores used, and milliseconds a request, which
moves less with the machine's other load than the latencies do), and leases lost (a
heartbeat or completion answered 409, and tasks the server expired). `--workers 200 1000
5000` adds the 5,000-worker run, slow on a small machine: the load generator itself then
needs a core.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from bench.common import wait_for_service

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "farm"))  # the tests' PostgreSQL helper

from farmtest import create_database, free_port, postgres_server  # noqa: E402

PY = sys.executable


@dataclass
class Stats:
    register: list[float] = field(default_factory=list)
    heartbeat: list[float] = field(default_factory=list)
    lease: list[float] = field(default_factory=list)
    complete: list[float] = field(default_factory=list)
    lost: int = 0
    errors: dict[str, int] = field(default_factory=dict)
    requests: int = 0

    def error(self, what: str) -> None:
        self.errors[what] = self.errors.get(what, 0) + 1


def pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


@contextlib.contextmanager
def service(data: Path, db_url: str | None, lease_seconds: float, heartbeat: float,
            extra: list[str]) -> Iterator[tuple[str, str, subprocess.Popen[bytes]]]:
    port = free_port()
    token_file = data / "token"
    argv = [PY, "-m", "tessera.service.cli", "--port", str(port), "--data-dir", str(data), "--workers", "0",
            "--token-file", str(token_file), "--lease-seconds", str(lease_seconds), "--heartbeat", str(heartbeat),
            *extra]
    if db_url:
        argv += ["--db-url", db_url]
    data.mkdir(parents=True, exist_ok=True)
    log = open(data / "serve.log", "ab")
    proc = subprocess.Popen(argv, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_for_service(url, token_file, 120)
        yield url, token_file.read_text().strip(), proc
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextlib.contextmanager
def profiled(pid: int, folder: Path | None, name: str) -> Iterator[None]:
    """py-spy samples the service while the workers run (not while the queue is filled):
    raw collapsed stacks in `folder`/`name`.txt, for flamegraph.pl or a line count."""
    if folder is None:
        yield
        return
    folder.mkdir(parents=True, exist_ok=True)
    spy = subprocess.Popen([str(Path(PY).parent / "py-spy"), "record", "--pid", str(pid), "--nonblocking",
                            "--rate", "100", "--format", "raw", "-o", str(folder / f"{name}.txt")],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        yield
    finally:
        spy.send_signal(signal.SIGINT)  # py-spy writes its file on SIGINT
        spy.wait(60)


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def simulate(url: str, worker_token: str, workers: int, seconds: float, task_seconds: float,
                   heartbeat: float, stats: Stats) -> float:
    """Run `workers` simulated workers for `seconds`; returns the registration wall time."""
    limits = httpx.Limits(max_connections=min(workers, 1000), max_keepalive_connections=min(workers, 1000))
    async with httpx.AsyncClient(base_url=url, headers={"Authorization": f"Bearer {worker_token}"},
                                 limits=limits, timeout=httpx.Timeout(60.0)) as http:
        async def call(kind: str, path: str, body: dict, samples: list[float] | None) -> httpx.Response | None:
            start = time.perf_counter()
            try:
                response = await http.post(path, json=body)
            except httpx.HTTPError as exc:
                stats.error(f"{kind}: {type(exc).__name__}")
                return None
            stats.requests += 1
            if samples is not None:
                samples.append(time.perf_counter() - start)
            if response.status_code >= 500:
                stats.error(f"{kind}: {response.status_code}")
            return response

        async def register(i: int) -> str | None:
            r = await call("register", "/api/v1/workers/register", {"name": f"sim-{i}", "hostname": "load"},
                           stats.register)
            return r.json()["worker_id"] if r is not None and r.status_code == 200 else None

        start = time.perf_counter()
        ids = await asyncio.gather(*(register(i) for i in range(workers)))
        registration = time.perf_counter() - start
        end = time.monotonic() + seconds

        async def work(worker_id: str) -> None:
            await asyncio.sleep(random.uniform(0, heartbeat))  # workers do not start in step
            while time.monotonic() < end:
                r = await call("lease", f"/api/v1/workers/{worker_id}/lease", {}, stats.lease)
                if r is None or r.status_code != 200:
                    await asyncio.sleep(1.0)
                    continue
                offer = r.json()
                base = f"/api/v1/workers/{worker_id}/tasks/{offer['task_id']}"
                finish = time.monotonic() + task_seconds * random.uniform(0.8, 1.2)
                lost = False
                while time.monotonic() < min(finish, end):
                    await asyncio.sleep(min(heartbeat, max(0.0, finish - time.monotonic())))
                    if time.monotonic() >= finish:
                        break
                    r = await call("heartbeat", f"{base}/heartbeat",
                                   {"lease_id": offer["lease_id"], "progress": 0.5}, stats.heartbeat)
                    if r is not None and r.status_code == 409:
                        stats.lost += 1
                        lost = True
                        break
                if lost or time.monotonic() >= end:
                    continue
                r = await call("complete", f"{base}/complete", {"lease_id": offer["lease_id"],
                                                                "render_seconds": task_seconds}, stats.complete)
                if r is not None and r.status_code == 409:
                    stats.lost += 1

        await asyncio.gather(*(work(w) for w in ids if w))
        return registration


def run(db: str, workers: int, args: argparse.Namespace, pg_url: str | None) -> dict[str, object]:
    with tempfile.TemporaryDirectory(prefix="farm-load-") as tmp:
        db_url = create_database(pg_url) if db == "postgresql" and pg_url else None
        with service(Path(tmp) / "data", db_url, args.lease_seconds, args.heartbeat, args.serve_arg) as (
                url, admin, proc):
            stage = Path(tmp) / "shared" / "s.usda"
            stage.parent.mkdir()
            stage.write_text('#usda 1.0\ndef Xform "World" {}\n')
            with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {admin}"}, timeout=600) as api:
                worker_token = api.post("/api/v1/tokens", json={"name": "load", "role": "worker"}).json()["token"]
            # Shared roots come from the command line; an upload needs none.
            queued = 0
            with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {admin}"}, timeout=600) as api:
                while queued < args.queued:
                    frames = min(100_000, args.queued - queued)
                    with open(stage, "rb") as f:
                        r = api.post("/api/v1/jobs/upload", files={"file": ("s.usda", f)},
                                     data={"spec": json.dumps({"name": "load", "frames": f"1-{frames}"})})
                    r.raise_for_status()
                    queued += frames
            stats = Stats()
            with profiled(proc.pid, args.py_spy, f"{db}-{workers}"):
                cpu0, t0 = cpu_seconds(proc.pid), time.perf_counter()
                registration = asyncio.run(simulate(url, worker_token, workers, args.seconds, args.task_seconds,
                                                    args.heartbeat, stats))
                cpu, wall = cpu_seconds(proc.pid) - cpu0, time.perf_counter() - t0
            with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {admin}"}, timeout=600) as api:
                metrics = api.get("/metrics").text
            expired = sum(float(line.split()[-1]) for line in metrics.splitlines()
                          if line.startswith("tessera_task_failures_total") and "lease-expired" in line)
    return {
        "db": db, "workers": workers, "queued": args.queued,
        "register_all_s": round(registration, 2), "register_p99_ms": round(pct(stats.register, 0.99) * 1e3, 1),
        "heartbeat_p50_ms": round(pct(stats.heartbeat, 0.5) * 1e3, 1),
        "heartbeat_p99_ms": round(pct(stats.heartbeat, 0.99) * 1e3, 1),
        "heartbeat_max_ms": round(max(stats.heartbeat, default=float("nan")) * 1e3, 1),
        "lease_p50_ms": round(pct(stats.lease, 0.5) * 1e3, 1), "lease_p99_ms": round(pct(stats.lease, 0.99) * 1e3, 1),
        "heartbeats": len(stats.heartbeat), "leases": len(stats.lease),
        "requests_per_s": round(stats.requests / wall, 1), "service_cpu_per_s": round(cpu / wall, 2),
        "service_cpu_ms_per_request": round(1e3 * cpu / max(stats.requests, 1), 2),
        "leases_lost": stats.lost, "leases_expired": int(expired), "errors": stats.errors,
    }


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.farm_load", description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, nargs="+", default=[200, 1000])
    p.add_argument("--db", nargs="+", choices=["sqlite", "postgresql"], default=["sqlite", "postgresql"])
    p.add_argument("--queued", type=int, default=20_000, help="tasks queued before the workers start")
    p.add_argument("--seconds", type=float, default=40.0, help="how long the workers run")
    p.add_argument("--task-seconds", type=float, default=15.0, help="how long a simulated task takes")
    p.add_argument("--heartbeat", type=float, default=5.0)
    p.add_argument("--lease-seconds", type=float, default=30.0)
    p.add_argument("--serve-arg", action="append", default=[], help="more `tessera serve` options")
    p.add_argument("--json", action="store_true", help="one JSON line per configuration")
    p.add_argument("--py-spy", type=Path, metavar="FOLDER",
                   help="profile the service with py-spy (pip install py-spy) while the workers run")
    args = p.parse_args(argv)
    with contextlib.ExitStack() as stack:
        pg_url = stack.enter_context(postgres_server()) if "postgresql" in args.db else None
        for db in args.db:
            for n in args.workers:
                row = run(db, n, args, pg_url)
                if args.json:
                    print(json.dumps(row), flush=True)
                else:
                    print(f"{db:10} {n:5} workers, {row['queued']} queued: register all {row['register_all_s']} s "
                          f"(p99 {row['register_p99_ms']} ms); heartbeat p50 {row['heartbeat_p50_ms']} ms p99 "
                          f"{row['heartbeat_p99_ms']} ms max {row['heartbeat_max_ms']} ms ({row['heartbeats']}); "
                          f"lease p50 {row['lease_p50_ms']} ms p99 {row['lease_p99_ms']} ms ({row['leases']}); "
                          f"{row['requests_per_s']} req/s, service CPU {row['service_cpu_per_s']} cores "
                          f"({row['service_cpu_ms_per_request']} ms a request); "
                          f"leases lost {row['leases_lost']}, expired {row['leases_expired']}; "
                          f"errors {row['errors'] or 'none'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
