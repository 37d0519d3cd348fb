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
    cpu: dict[str, list[tuple[float, int]]] = field(default_factory=dict)  # kind: (CPU seconds, requests)
    mixed: tuple[float, float, int] = (0.0, 0.0, 0)  # the mixed run: CPU seconds, wall seconds, requests

    def error(self, what: str) -> None:
        self.errors[what] = self.errors.get(what, 0) + 1


def pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


@contextlib.contextmanager
def service(data: Path, db_url: str | None, lease_seconds: float, heartbeat: float,
            extra: list[str], tree: Path = REPO) -> Iterator[tuple[str, str, subprocess.Popen[bytes]]]:
    """`tessera serve` of the checkout `tree` (its own .venv: an old tree measured in turns
    with this one), on a free port."""
    port = free_port()
    token_file = data / "token"
    python = tree / ".venv" / "bin" / "python" if tree != REPO else Path(PY)
    argv = [str(python), "-m", "tessera.service.cli", "--port", str(port), "--data-dir", str(data), "--workers", "0",
            "--token-file", str(token_file), "--lease-seconds", str(lease_seconds), "--heartbeat", str(heartbeat),
            *extra]
    if db_url:
        argv += ["--db-url", db_url]
    data.mkdir(parents=True, exist_ok=True)
    log = open(data / "serve.log", "ab")
    proc = subprocess.Popen(argv, cwd=tree, stdout=log, stderr=subprocess.STDOUT)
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


KINDS = ("register", "lease", "heartbeat", "complete")


async def simulate(url: str, worker_token: str, workers: int, seconds: float, task_seconds: float,
                   heartbeat: float, stats: Stats, pid: int, cpu_rounds: int, cpu_workers: int) -> float:
    """Run `workers` simulated workers for `seconds`; returns the registration wall time.

    Before the mixed run, the service's CPU per request of each kind is measured in
    phases where only that kind is in flight (`stats.cpu`): the registrations of all
    workers, then `cpu_rounds` times `cpu_workers` of them leasing a task, heartbeating it
    twice (the first moves its progress from 0 to 50 %, a progress event; the second stays
    in that percent) and completing it. The service's other work in a phase (its sweeper)
    is counted in: on a loaded machine keep `cpu_workers` small enough that a phase ends
    well within a lease, or expired leases are counted too."""
    limits = httpx.Limits(max_connections=min(workers, 1000), max_keepalive_connections=min(workers, 1000))
    async with httpx.AsyncClient(base_url=url, headers={"Authorization": f"Bearer {worker_token}"},
                                 limits=limits, timeout=httpx.Timeout(120.0)) as http:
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

        async def phase(kind: str, calls: list) -> list:
            cpu0 = cpu_seconds(pid)
            answers = await asyncio.gather(*calls)
            stats.cpu.setdefault(kind, []).append((cpu_seconds(pid) - cpu0, len(calls)))
            return answers

        async def register(i: int) -> str | None:
            r = await call("register", "/api/v1/workers/register", {"name": f"sim-{i}", "hostname": "load"},
                           stats.register)
            return r.json()["worker_id"] if r is not None and r.status_code == 200 else None

        start = time.perf_counter()
        ids = await phase("register", [register(i) for i in range(workers)])
        registration = time.perf_counter() - start
        ids = [w for w in ids if w]

        async def lease_one(worker_id: str) -> tuple[str, dict] | None:
            r = await call("lease", f"/api/v1/workers/{worker_id}/lease", {}, None)
            return (worker_id, r.json()) if r is not None and r.status_code == 200 else None

        for _ in range(cpu_rounds):
            offers = [o for o in await phase("lease", [lease_one(w) for w in ids[:cpu_workers]]) if o]
            for kind, progress in (("heartbeat (new percent)", 0.5), ("heartbeat (same percent)", 0.504)):
                await phase(kind, [
                    call("heartbeat", f"/api/v1/workers/{w}/tasks/{o['task_id']}/heartbeat",
                         {"lease_id": o["lease_id"], "progress": progress}, None) for w, o in offers])
            await phase("complete", [
                call("complete", f"/api/v1/workers/{w}/tasks/{o['task_id']}/complete",
                     {"lease_id": o["lease_id"], "render_seconds": 1.0}, None) for w, o in offers])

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

        cpu0, t0, requests0 = cpu_seconds(pid), time.perf_counter(), stats.requests
        await asyncio.gather(*(work(w) for w in ids))
        stats.mixed = (cpu_seconds(pid) - cpu0, time.perf_counter() - t0, stats.requests - requests0)
        return registration


def run(db: str, workers: int, args: argparse.Namespace, pg_url: str | None, tree: Path) -> dict[str, object]:
    with tempfile.TemporaryDirectory(prefix="farm-load-") as tmp:
        db_url = create_database(pg_url) if db == "postgresql" and pg_url else None
        with service(Path(tmp) / "data", db_url, args.lease_seconds, args.heartbeat, args.serve_arg, tree) as (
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
            label = f"{db}-{workers}-{tree.name}"
            with profiled(proc.pid, args.py_spy, label):
                registration = asyncio.run(simulate(url, worker_token, workers, args.seconds, args.task_seconds,
                                                    args.heartbeat, stats, proc.pid, args.cpu_rounds,
                                                    args.cpu_workers))
            with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {admin}"}, timeout=600) as api:
                metrics = api.get("/metrics").text
            expired = sum(float(line.split()[-1]) for line in metrics.splitlines()
                          if line.startswith("tessera_task_failures_total") and "lease-expired" in line)
    cpu, wall, requests = stats.mixed
    per_kind = {kind: round(1e3 * sum(c for c, _ in rows) / max(sum(n for _, n in rows), 1), 2)
                for kind, rows in stats.cpu.items()}
    return {
        "tree": str(tree), "db": db, "workers": workers, "queued": args.queued, "load": os.getloadavg()[0],
        "register_all_s": round(registration, 2), "register_p99_ms": round(pct(stats.register, 0.99) * 1e3, 1),
        "cpu_ms": per_kind,
        "heartbeat_p50_ms": round(pct(stats.heartbeat, 0.5) * 1e3, 1),
        "heartbeat_p99_ms": round(pct(stats.heartbeat, 0.99) * 1e3, 1),
        "heartbeat_max_ms": round(max(stats.heartbeat, default=float("nan")) * 1e3, 1),
        "lease_p50_ms": round(pct(stats.lease, 0.5) * 1e3, 1), "lease_p99_ms": round(pct(stats.lease, 0.99) * 1e3, 1),
        "heartbeats": len(stats.heartbeat), "leases": len(stats.lease),
        "requests_per_s": round(requests / max(wall, 1e-9), 1), "service_cpu_per_s": round(cpu / max(wall, 1e-9), 2),
        "service_cpu_ms_per_request": round(1e3 * cpu / max(requests, 1), 2),
        "leases_lost": stats.lost, "leases_expired": int(expired), "errors": stats.errors,
    }


def describe(row: dict[str, object]) -> str:
    cpu = ", ".join(f"{kind} {ms} ms" for kind, ms in row["cpu_ms"].items())  # type: ignore[union-attr]
    return (f"{row['db']:10} {row['workers']:5} workers, {row['queued']} queued, {Path(str(row['tree'])).name} "
            f"(load {row['load']:.1f}): service CPU a request: {cpu}; register all {row['register_all_s']} s "
            f"(p99 {row['register_p99_ms']} ms); mixed run: heartbeat p50 {row['heartbeat_p50_ms']} ms p99 "
            f"{row['heartbeat_p99_ms']} ms max {row['heartbeat_max_ms']} ms ({row['heartbeats']}); "
            f"lease p50 {row['lease_p50_ms']} ms p99 {row['lease_p99_ms']} ms ({row['leases']}); "
            f"{row['requests_per_s']} req/s, service CPU {row['service_cpu_per_s']} cores "
            f"({row['service_cpu_ms_per_request']} ms a request); "
            f"leases lost {row['leases_lost']}, expired {row['leases_expired']}; errors {row['errors'] or 'none'}")


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.farm_load", description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, nargs="+", default=[200, 1000])
    p.add_argument("--db", nargs="+", choices=["sqlite", "postgresql"], default=["sqlite", "postgresql"])
    p.add_argument("--queued", type=int, default=20_000, help="tasks queued before the workers start")
    p.add_argument("--seconds", type=float, default=40.0, help="how long the workers run (the mixed run)")
    p.add_argument("--task-seconds", type=float, default=15.0, help="how long a simulated task takes")
    p.add_argument("--heartbeat", type=float, default=5.0)
    p.add_argument("--lease-seconds", type=float, default=30.0)
    p.add_argument("--cpu-rounds", type=int, default=2,
                   help="rounds of lease / heartbeat / complete, each kind alone, before the "
                        "mixed run: the service's CPU per request of each kind")
    p.add_argument("--cpu-workers", type=int, default=100, help="how many workers take part in those rounds")
    p.add_argument("--tree", type=Path, action="append",
                   help="the checkout whose `tessera serve` is measured (its .venv); several are measured in "
                        "turns (e.g. a worktree of main against this one); default: this checkout")
    p.add_argument("--turns", type=int, default=1, help="how many times each tree is measured, in turns")
    p.add_argument("--serve-arg", action="append", default=[], help="more `tessera serve` options")
    p.add_argument("--json", action="store_true", help="one JSON line per configuration")
    p.add_argument("--py-spy", type=Path, metavar="FOLDER",
                   help="profile the service with py-spy (pip install py-spy) while the workers run")
    args = p.parse_args(argv)
    trees = [t.resolve() for t in args.tree] if args.tree else [REPO]
    with contextlib.ExitStack() as stack:
        pg_url = stack.enter_context(postgres_server()) if "postgresql" in args.db else None
        for db in args.db:
            for n in args.workers:
                for _turn in range(args.turns):
                    for tree in trees:
                        row = run(db, n, args, pg_url, tree)
                        print(json.dumps(row) if args.json else describe(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
