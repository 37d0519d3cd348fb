"""Farm scaling and overhead: a 16-frame job and a 4x4-tile frame on 1 and 2 local
workers, against bare `tessera render` of the same work.

    .venv/bin/python -m bench.farm_scaling [--width 256 --height 192 --samples 64]

Every worker renders with one thread and the bare renders use `-j 1`, so "1 worker" and
"bare" do the same work on one core and "2 workers" can use two. Printed:
- wall time from submit to the job's completion, taken from the job's `finished_at` (the
  server runs on this machine, same clock), so the bench can poll the job slowly: polling
  it every 50 ms cost the service about a tenth of a core, taken from the renders being
  timed. The workers are registered and idle for `WORKER_SETTLE_SECONDS` first, as on a
  farm whose workers are up before the job: their spare render subprocesses have
  imported the renderer and warmed up;
- scaling: (1-worker time / 2-worker time) / 2, i.e. efficiency per added worker;
- overhead per task: (1-worker farm time - bare time) / tasks, also as a share of the
  bare render time per task. It includes scene loads, leases, heartbeats, uploads,
  assembly and the database; the bare time includes one scene load and its process's
  start (Python, the renderer's import and first-use costs, about 0.5 s), which the
  farm's warm workers do not pay, so it can come out negative;
- outside the renderer per task: the one-worker wall time less the tasks' own render
  time (their `render_seconds`), over the tasks: everything the farm adds, the first
  scene load, the tile-cost probe, submission and assembly included;
- steady-state overhead per task: the same without the first task (what a longer job pays
  per task; see `farm_run`);
- job after job: four one-frame jobs in a row on one worker, each task's time outside the
  renderer. From the second job on the worker's subprocess holds the previous job's
  scene, and the new job takes the warmed-up spare instead of starting a process.
Each configuration runs `--repeat` times, the configurations of a job taking turns, and
the fastest run counts: on a shared machine the slow runs measure the neighbours. As a
reference (not part of the farm's figures) it also times two bare renders of 8 frames
each at once: their scaling is what the machine gives a second process at the time, the
ceiling for the farm's. Asserts nothing; the issue's targets are overhead < 2 % per task
and scaling > 0.9.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx

from bench.common import wait_for_service

REPO = Path(__file__).resolve().parents[1]
STAGE = REPO / "tests" / "farm" / "scenes" / "sphere.usda"
PY = sys.executable
WORKER_SETTLE_SECONDS = 2.0
STEADY: dict[str, float] = {}  # job name -> steady-state farm overhead per task (s)
OUTSIDE: dict[str, float] = {}  # job name -> one-worker wall time not spent rendering, per task (s)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bare(args: list[str]) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([PY, "-m", "tessera.renderer.cli.main", "render", str(STAGE), "-q", "-j", "1",
                        "-o", f"{tmp}/bare.$F4.exr", *args], cwd=REPO, check=True)
        return time.perf_counter() - start


def bare_pair(args: list[str], halves: tuple[str, str]) -> float:
    """Wall time of two bare renders at once, each doing half of the frames: what the
    machine itself gives a second process (the ceiling of the farm's scaling on it)."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        procs = [subprocess.Popen([PY, "-m", "tessera.renderer.cli.main", "render", str(STAGE), "-q", "-j", "1",
                                   "-o", f"{tmp}/bare.$F4.exr", *args, "--frame-range", half], cwd=REPO)
                 for half in halves]
        for proc in procs:
            if proc.wait() != 0:
                raise RuntimeError("bare render failed")
        return time.perf_counter() - start


def bare_tiles(args: list[str], tiles: tuple[int, int]) -> float:
    """The same 16 tiles rendered by 16 bare `tessera render` processes (what a farm
    without warm workers would run)."""
    total = 0.0
    for index in range(tiles[0] * tiles[1]):
        total += bare([*args, "--tile-count", str(tiles[0]), str(tiles[1]), "--tile-index", str(index)])
    return total


@contextlib.contextmanager
def farm_service(workers: int, data: Path) -> Iterator[httpx.Client]:
    """`tessera serve` with `workers` local single-threaded workers, registered and idle
    for `WORKER_SETTLE_SECONDS`; yields an admin client."""
    port = free_port()
    token_file = data / "token"
    proc = subprocess.Popen(
        [PY, "-m", "tessera.service.cli", "--port", str(port), "--data-dir", str(data), "--workers", str(workers),
         "--worker-threads", "1", "--token-file", str(token_file), "--heartbeat", "1"],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        env={k: v for k, v in os.environ.items() if k != "TESSERA_RENDER_COMMAND"},
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_for_service(url, token_file, 60)
        api = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token_file.read_text().strip()}"},
                           timeout=60)
        while len([w for w in api.get("/api/v1/workers").json() if w["state"] == "idle"]) < workers:
            time.sleep(0.1)
        # As on a farm, the workers are up before the job comes: give their spare render
        # subprocesses the time to import and warm up (about 0.5 s), as they do while idle.
        time.sleep(WORKER_SETTLE_SECONDS)
        yield api
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run_job(api: httpx.Client, spec: dict) -> tuple[dict, list[dict], float]:
    """Upload the bench stage with `spec` and wait for the job: its final state, its
    tasks in lease order and its wall time from submission to `finished_at`."""
    start = time.time()
    with open(STAGE, "rb") as f:
        job = api.post("/api/v1/jobs/upload", data={"spec": json.dumps(spec)}, files={"file": (STAGE.name, f)})
    job.raise_for_status()
    job_id = job.json()["id"]
    while True:
        state = api.get(f"/api/v1/jobs/{job_id}").json()
        if state["state"] in ("completed", "failed", "cancelled"):
            break
        time.sleep(0.5)
    if state["state"] != "completed":
        raise RuntimeError(f"bench job {state['state']}: {state['message']}")
    tasks = sorted(api.get(f"/api/v1/jobs/{job_id}/tasks").json(), key=lambda t: t["started_at"])
    return state, tasks, (state.get("finished_at") or time.time()) - start


def farm_run(workers: int, spec: dict, data: Path) -> tuple[float, int]:
    with farm_service(workers, data) as api:
        state, tasks, wall = run_job(api, spec)
    if workers == 1:
        # From the task records: the gap between one task's end and the next one's
        # lease, plus each task's time outside the renderer (scene prep, uploads,
        # reporting). Immune to how busy the machine is while rendering. The sum
        # telescopes to (last finish - first finish - renders after the first), so
        # it stays right when a task's report overlaps the next render (the gap is
        # then negative).
        outside = [t["finished_at"] - t["started_at"] - t["render_seconds"] for t in tasks[1:]]
        gaps = [b["started_at"] - a["finished_at"] for a, b in zip(tasks, tasks[1:], strict=False)]
        steady = (sum(outside) + sum(gaps)) / max(len(outside), 1)
        STEADY[spec["name"]] = min(steady, STEADY.get(spec["name"], steady))
        # Everything but the renders, first task and per-job costs included: unlike
        # (farm - bare), not flattered by the bare render's own process start.
        outside_all = (wall - sum(t["render_seconds"] for t in tasks)) / len(tasks)
        OUTSIDE[spec["name"]] = min(outside_all, OUTSIDE.get(spec["name"], outside_all))
    return wall, state["task_count"]


def job_after_job(overrides: dict, jobs: int = 4) -> list[float]:
    """One worker renders `jobs` one-frame jobs one after another, idle for
    `WORKER_SETTLE_SECONDS` between them: each job's task's time outside the renderer
    (lease, scene load, report). From the second job on, the worker's warm subprocess
    holds another job's scene, so the new job takes the spare."""
    with tempfile.TemporaryDirectory() as d, farm_service(1, Path(d)) as api:
        outside = []
        for i in range(jobs):
            _, tasks, _ = run_job(api, {"name": f"bench-next-{i}", "frames": "1", "overrides": overrides})
            outside += [t["finished_at"] - t["started_at"] - t["render_seconds"] for t in tasks]
            time.sleep(WORKER_SETTLE_SECONDS)
        return outside


def report(title: str, bare_seconds: float, t1: float, t2: float, tasks: int, name: str, extra: str = "") -> None:
    per_task = (t1 - bare_seconds) / tasks
    render_per_task = bare_seconds / tasks
    steady, outside = STEADY[name], OUTSIDE[name]
    print(f"\n{title}")
    print(f"  bare tessera render (1 thread): {bare_seconds:8.2f} s{extra}")
    print(f"  farm, 1 worker:                 {t1:8.2f} s")
    print(f"  farm, 2 workers:                {t2:8.2f} s")
    print(f"  speed-up 1 -> 2 workers:        {t1 / t2:8.2f}x   scaling per added worker: {t1 / t2 / 2:.3f}")
    print(f"  overhead per task (1 worker):   {per_task * 1000:8.1f} ms = {100 * per_task / render_per_task:.1f} % "
          f"of {render_per_task:.2f} s render per task (against bare, which pays its own process start)")
    print(f"  outside the renderer per task:  {outside * 1000:8.1f} ms = {100 * outside / render_per_task:.1f} % "
          "(1 worker: wall time - the tasks' render time, per-job costs included)")
    print(f"  steady-state overhead per task: {steady * 1000:8.1f} ms = {100 * steady / render_per_task:.1f} % "
          "(task records: lease gap + time outside the renderer)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.farm_scaling")
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--height", type=int, default=192)
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--tile-samples", type=int, default=512)
    p.add_argument("--repeat", type=int, default=2,
                   help="runs of each configuration; the fastest counts (the machine may be shared)")
    args = p.parse_args(argv)

    def farm_once(workers: int, spec: dict) -> tuple[float, int]:
        with tempfile.TemporaryDirectory() as d:
            return farm_run(workers, spec, Path(d))

    def interleaved(measures: dict[str, Callable[[], float | tuple[float, int]]]) -> dict[str, float]:
        """The fastest of `--repeat` rounds of each measure, the measures taking turns
        within each round: this machine's speed drifts by 10-15 % over minutes, and runs
        of one configuration back to back would compare one minute with another."""
        runs: dict[str, list[float]] = {name: [] for name in measures}
        for _ in range(args.repeat):
            for name, measure in measures.items():
                value = measure()
                runs[name].append(value[0] if isinstance(value, tuple) else value)
        return {name: min(values) for name, values in runs.items()}

    res = ["-r", str(args.width), str(args.height)]
    print(f"stage {STAGE.relative_to(REPO)} at {args.width}x{args.height}; cores: {os.cpu_count()}")

    overrides = {"resolution": [args.width, args.height], "samples": args.samples}
    frames_spec = {"name": "bench-16-frames", "frames": "1-16", "overrides": overrides}
    frame_args = [*res, "--samples", str(args.samples)]
    best = interleaved({
        "bare": lambda: bare([*frame_args, "--frame-range", "1-16"]),
        "pair": lambda: bare_pair(frame_args, ("1-8", "9-16")),
        "farm1": lambda: farm_once(1, frames_spec),
        "farm2": lambda: farm_once(2, frames_spec),
    })
    report(f"16 frames, {args.samples} samples, one task per frame", best["bare"], best["farm1"], best["farm2"],
           16, "bench-16-frames")
    print(f"  reference, no farm: frames 1-8 and 9-16 as two bare renders at once: {best['pair']:.2f} s, "
          f"scaling {best['bare'] / best['pair'] / 2:.3f} (what this machine gives a second process now)")

    tile_overrides = {"resolution": [args.width, args.height], "samples": args.tile_samples}
    tiles_spec = {"name": "bench-4x4-tiles", "frames": "1", "split": {"mode": "tiles", "tiles_x": 4, "tiles_y": 4},
                  "overrides": tile_overrides}
    tile_args = [*res, "--samples", str(args.tile_samples), "-f", "1"]
    best = interleaved({
        "bare": lambda: bare(tile_args),
        "farm1": lambda: farm_once(1, tiles_spec),
        "farm2": lambda: farm_once(2, tiles_spec),
    })
    btiles = bare_tiles(tile_args, (4, 4))
    report(f"one frame as 4x4 tiles, {args.tile_samples} samples (assembled on the server)", best["bare"],
           best["farm1"], best["farm2"], 16, "bench-4x4-tiles",
           extra=f"   (16 bare tile processes: {btiles:.2f} s)")

    outside = job_after_job({"resolution": [args.width // 2, args.height // 2], "samples": 16})
    print("\njob after job: one worker, four one-frame jobs in a row")
    print("  outside the renderer, each job's task: " + ", ".join(f"{o * 1000:.0f} ms" for o in outside)
          + " (the first job's subprocess was started ahead of work; the next ones take the warm spare)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
