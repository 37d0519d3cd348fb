"""The worker agent: pulls tasks over HTTP, renders them in a warm subprocess, reports.

A worker holds no database credentials; it needs the server URL and a worker token.
One render at a time per agent (run several agents to use several cores per machine, or
let one render use all threads). A task's heartbeat thread renews its lease and carries
progress and log lines; a 409 (lease lost: cancelled, expired, reassigned) or a lease
that ran out while the server was unreachable stops the render at once, so there is
never a second live copy of a task.

Reporting overlaps rendering: as a task's last render is about to end (by its progress)
the agent leases its next task, starts rendering it as soon as the render has ended, and
the reporter thread meanwhile uploads the finished task's outputs and completes it (one
request: the server stores every output, then completes the task). The finished task keeps its lease (and its
heartbeat) until the server has stored every output and accepted the completion, so a
task still counts as done only once its outputs are stored; a lease lost meanwhile makes
the server refuse the upload or the completion, and the agent drops that task.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import shutil
import socket
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import httpx

from tessera.farm.client import ApiError, FarmClient
from tessera.farm.errors import (
    BundleError,
    FarmError,
    LeaseLostError,
    RenderCancelledError,
    RenderCrashError,
    RenderError,
    SceneRenderError,
    StageRenderError,
)
from tessera.farm.job.bundles import BundleLimits, materialize, sha256_file
from tessera.farm.job.outputs import inside, product_output_name
from tessera.farm.worker.render_runner import RenderRunner

log = logging.getLogger("tessera.worker")
T = TypeVar("T")

# The next task is leased when the last render of a task has about this long left (by
# its progress so far), so the lease's round trip does not keep the core waiting; a task
# leased this early waits at most this long for its worker.
LEASE_AHEAD_SECONDS = 0.05

# Limits a worker applies to bundles it downloads: the server checked them on upload,
# these only keep a compromised server from filling a worker's disk.
WORKER_BUNDLE_LIMITS = BundleLimits(max_bytes=64 * 1024**3, max_files=200_000, max_ratio=1000.0)


@dataclass
class AgentConfig:
    server: str
    token: str
    name: str = field(default_factory=socket.gethostname)
    pools: list[str] = field(default_factory=lambda: ["default"])
    tags: list[str] = field(default_factory=list)
    cache_dir: Path = field(default_factory=lambda: Path.home() / ".cache" / "tessera-worker")
    render_command: list[str] | None = None
    grace_seconds: float = 10.0
    poll_interval: float = 1.0
    long_poll: float = 5.0  # seconds an idle lease request waits on the server for work
    memory_limit_mb: int | None = None
    threads: int | None = None
    max_tasks: int | None = None  # stop after this many tasks (tests, drain)
    spare: bool = True  # keep a warmed-up spare render subprocess while idle (farm/worker/render_runner.py)


class _Interrupted(BaseException):
    """Raised by the signal handler into an idle long-poll (not an Exception: nothing on
    the way may swallow it)."""


class _TaskLog:
    """Log lines of the running task, drained into each heartbeat. Every line passes
    `scrub` on its way in: the task log is read by the job's owner, and names no folder of
    the render node (docs/security.md)."""

    def __init__(self) -> None:
        self._lines: list[str] = []
        self._lock = threading.Lock()
        self.scrub: Callable[[str], str] = lambda text: text

    def __call__(self, line: str) -> None:
        line = self.scrub(line)
        with self._lock:
            self._lines.append(line)

    def drain(self) -> list[str]:
        with self._lock:
            lines, self._lines = self._lines, []
            return lines


@dataclass
class _Held:
    """A task this worker holds a lease on: rendering it, or reporting it."""

    offer: dict[str, Any]
    expires: float  # local monotonic clock: the server's clock is not the worker's
    progress: float = 0.0
    progress_at: float | None = None  # the stall clock runs while rendering only
    rendering: bool = True
    lost: bool = False
    stalled: bool = False
    done: threading.Event = field(default_factory=threading.Event)  # reported (or given up)


class _Reporter:
    """One thread that runs report calls (uploads, then the completion) in order, so a
    finished task's reporting overlaps the next task's render."""

    def __init__(self) -> None:
        self._queue: queue.Queue[Callable[[], None] | None] = queue.Queue()
        self._thread = threading.Thread(target=self._loop, name="tessera-reporter", daemon=True)
        self._thread.start()

    def submit(self, call: Callable[[], None]) -> None:
        self._queue.put(call)

    def drain(self) -> None:
        """Wait until everything submitted so far is reported."""
        self._queue.join()

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=60)

    def _loop(self) -> None:
        while True:
            call = self._queue.get()
            try:
                if call is None:
                    return
                call()
            except Exception:  # each call handles its own errors; this is a bug
                log.exception("reporting a task failed")
            finally:
                self._queue.task_done()


class WorkerAgent:
    def __init__(self, config: AgentConfig) -> None:
        self.config = config
        self.client = FarmClient(config.server, config.token)
        self.worker_id: str | None = None
        self.heartbeat_interval = 5.0
        self._stop = threading.Event()
        self._log = _TaskLog()
        # The renderer's prepared textures live in the worker's cache (the render child
        # may write there and nowhere else but its scratch folder: docs/security.md).
        env = dict(os.environ)
        env.setdefault("TESSERA_TEXTURE_CACHE", str(config.cache_dir / "textures"))
        self.runner = RenderRunner(self._log, command=config.render_command, grace_seconds=config.grace_seconds,
                                   memory_limit_mb=config.memory_limit_mb, spare=config.spare, env=env)
        self._warm_job: str | None = None
        # A spare started during a job's last task takes one core for about 0.5 s: worth
        # it when the render has other cores; where single-threaded workers share a
        # machine, each on its core, it would slow a neighbour's render instead.
        self._spare_ahead = (config.threads or os.cpu_count() or 1) > 1
        self._in_long_poll = False
        self._reporter = _Reporter()
        self._lease_ahead = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tessera-lease")
        self.tasks_done = 0

    # -- lifecycle ------------------------------------------------------------------

    def shutdown(self) -> None:
        """Stop after handing back the current task. Called from the signal handler: when
        the main thread is waiting in an idle long-poll, that wait is interrupted too (a
        task leased in that instant comes back through its lease's expiry)."""
        self._stop.set()
        self.runner.cancel("worker shutting down")
        if self._in_long_poll:
            raise _Interrupted()

    def register(self) -> None:
        reply = self._retrying(lambda: self.client.register(self.config.name, socket.gethostname(),
                                                            self.config.pools, self.config.tags))
        self.worker_id = reply["worker_id"]
        self.heartbeat_interval = float(reply["heartbeat_interval"])
        log.info("registered as worker %s with %s", self.worker_id, self.config.server)

    def run(self) -> int:
        self.register()
        offer: dict[str, Any] | None = None
        try:
            while not self._stop.is_set():
                if self.config.max_tasks is not None and self.tasks_done >= self.config.max_tasks:
                    break
                if offer is None:
                    # Idle: finish reporting first (a job's max_workers slot frees only when
                    # its task completes), and have a render subprocess started, its
                    # renderer imported, before work arrives.
                    self._reporter.drain()
                    self.runner.prestart()
                    warm = self._warm_job if self.runner.warm_key else None
                    asked = time.monotonic()
                    try:
                        self._in_long_poll = True
                        offer = self._retrying(lambda w=warm: self.client.lease(self.worker_id or "", w,
                                                                           wait=self.config.long_poll))
                    except _Interrupted:
                        break
                    finally:
                        self._in_long_poll = False
                    if offer is None and time.monotonic() - asked < self.config.long_poll / 2:
                        # Answered at once (a server without long-polls): poll instead.
                        self._stop.wait(self.config.poll_interval)
                    if offer is None:
                        continue
                if self._stop.is_set():
                    break  # asked to stop while the lease request waited: hand the task back
                offer = self.run_task(offer)  # the next task, leased when the render ended
                self.tasks_done += 1
        finally:
            self._reporter.drain()  # finished renders are still completed
            self._reporter.close()
            self._lease_ahead.shutdown(wait=True)
            if offer is not None and self._stop.is_set() and self.worker_id:
                held = offer
                self._report(lambda: self.client.release(self.worker_id or "", held["task_id"], held["lease_id"],
                                                         ["[worker] shutting down before starting the task"]))
            self.runner.close()
            try:
                if self.worker_id:
                    self.client.sign_off(self.worker_id)
            except (FarmError, httpx.HTTPError):
                pass
            self.client.close()
        return 0

    def _retrying(self, call: Callable[[], T]) -> T:
        """Retry a call while the server is unreachable (it may be restarting); with
        several replicas (`--server A,B`), try the next one first, then wait."""
        delay = 0.5
        tries = 0
        while True:
            used = self.client.server
            try:
                return call()
            except (httpx.TransportError, ApiError) as exc:
                # Unreachable, or a 5xx (its database restarting): wait it out. A 4xx is
                # an answer, not an outage, and goes to the caller.
                if self._stop.is_set() or (isinstance(exc, ApiError) and exc.status < 500):
                    raise
                tries += 1
                other = self.client.fail_over(used, exc)  # another replica of the farm, if it has them
                if other is not None and tries % len(self.client.servers):
                    continue
                log.warning("server unavailable (%s); retrying in %.1f s", exc, delay)
                time.sleep(delay)
                delay = min(delay * 2, 10.0)

    # -- one task -------------------------------------------------------------------

    def _stage_for(self, offer: dict[str, Any]) -> str:
        bundle = offer.get("bundle")
        if not bundle:
            return str(offer["stage"])
        home = self.config.cache_dir / "bundles" / bundle["hash"]
        tree = home / "tree"
        if not tree.is_dir():
            archive = home / "archive"
            self.client.download(f"/bundles/{bundle['hash']}", archive)
            got = sha256_file(archive)
            if got != bundle["hash"]:
                archive.unlink(missing_ok=True)
                raise BundleError(f"downloaded bundle hashes to {got}, expected {bundle['hash']}")
            materialize(archive, bundle["filename"], tree, WORKER_BUNDLE_LIMITS)
        stage = (tree / offer["stage"]).resolve()
        if not stage.is_relative_to(tree.resolve()):
            raise BundleError(f"stage {offer['stage']!r} is outside its bundle")
        return str(stage)

    def _asset_roots(self, offer: dict[str, Any], stage: str) -> list[str]:
        """The folders the job's render may read: its bundle (here, in the cache) and the
        farm's shared roots as the lease names them. A server that names none (older than
        the roots in the lease) leaves the bundle, or the stage's own folder."""
        shared = [str(r) for r in offer.get("shared_roots") or []]
        if offer.get("bundle"):
            return [str(self.config.cache_dir / "bundles" / offer["bundle"]["hash"] / "tree")] + shared
        return shared or [os.path.dirname(stage)]

    def _scrubber(self, offer: dict[str, Any], workdir: Path) -> Callable[[str], str]:
        """Replaces the render node's folders in a task's log and messages by names: the
        bundle's folder by `<bundle>`, the job's scratch folder by `<work>`, the cache by
        `<worker-cache>` (the longest first; real and given spellings)."""
        names: dict[str, str] = {}
        places = [(workdir, "<work>"), (self.config.cache_dir, "<worker-cache>")]
        if offer.get("bundle"):
            places.insert(0, (self.config.cache_dir / "bundles" / offer["bundle"]["hash"] / "tree", "<bundle>"))
        for folder, name in places:
            for spelling in (str(folder), os.path.abspath(folder), os.path.realpath(folder)):
                names.setdefault(spelling.rstrip("/"), name)
        order = sorted(names, key=len, reverse=True)

        def scrub(text: str) -> str:
            for folder in order:
                if folder in text:
                    text = text.replace(folder, names[folder])
            return text

        return scrub

    def _wants_more(self) -> bool:
        limit = self.config.max_tasks
        return not self._stop.is_set() and (limit is None or self.tasks_done + 1 < limit)

    def run_task(self, offer: dict[str, Any]) -> dict[str, Any] | None:
        """Render one task and hand its report to the reporter thread; returns the next
        task, leased as the render was ending."""
        task_id, lease_id, job_id = offer["task_id"], offer["lease_id"], offer["job_id"]
        wid = self.worker_id or ""
        payload = offer["payload"]
        frames = [int(f) for f in offer["frames"]]
        held = _Held(offer=offer, expires=time.monotonic() + float(offer["lease_seconds"]))
        stall = float(offer.get("stall_timeout") or 0)
        self._log.drain()
        self._log(f"[worker {self.config.name}] task {task_id} ({offer['job_name']}) lease {lease_id}")

        def beat() -> None:
            interval = float(offer.get("heartbeat_interval") or self.heartbeat_interval)
            while not held.done.wait(min(interval, stall / 4) if stall else interval):
                since = held.progress_at
                if stall and since is not None and time.time() - since > stall:
                    held.stalled = True  # no progress: a hung render holds a machine for nothing
                    self.runner.cancel(f"no progress for {stall:g} s")
                    return
                try:
                    # A heartbeat must not outlive the lease it renews: short timeout. While
                    # the task is being reported the log belongs to the next task's render.
                    sent = time.monotonic()
                    used = self.client.server
                    self.client.heartbeat(wid, task_id, lease_id, held.progress,
                                          self._log.drain() if held.rendering else [],
                                          timeout=max(1.0, float(offer["lease_seconds"]) / 3))
                    held.expires = sent + float(offer["lease_seconds"])
                except LeaseLostError as exc:
                    self._lose(held, f"lease lost: {exc.message}")
                    return
                except (httpx.HTTPError, FarmError) as exc:
                    # Unreachable server: keep going while the lease would still be valid
                    # (the next beat goes to another replica, if there are several); past
                    # its expiry the server has requeued the task.
                    if isinstance(exc, httpx.TransportError):
                        self.client.fail_over(used, exc)
                    if time.monotonic() > held.expires:
                        self._lose(held, f"lease expired while the server was unreachable ({exc})")
                        return

        beater = threading.Thread(target=beat, name=f"heartbeat-{task_id}", daemon=True)
        beater.start()
        started = time.perf_counter()
        outbox = self.config.cache_dir / "outbox" / task_id  # outputs waiting for upload
        handed_over = False
        ahead: Future[dict[str, Any] | None] | None = None  # the next task's lease, in flight
        try:
            stage = self._stage_for(offer)
            overrides = dict(offer.get("overrides") or {})
            # A pass's samples and seed go with each render, so all passes of a job share
            # one warm scene.
            pass_samples = int(payload["samples"]) if payload.get("kind") == "samples" else None
            pass_seed = int(payload["seed"]) if payload.get("kind") == "samples" else None
            if self.config.threads:
                overrides["threads"] = self.config.threads
            workdir = self.config.cache_dir / "work" / job_id
            self._log.scrub = self._scrubber(offer, workdir)
            key = json.dumps([job_id, stage, overrides], sort_keys=True)
            warm = self.runner.open(key, stage, overrides, str(workdir), roots=self._asset_roots(offer, stage))
            self._warm_job = job_id
            if not warm and self.runner.confinement:
                self._log(f"[worker] render subprocess {self.runner.confinement}")
            if offer.get("last_queued") and self._spare_ahead:
                # The job's last queued task: have the next job's subprocess import and
                # warm up beside this render rather than after it.
                self.runner.prestart()
            self._log(f"[worker] scene {'warm' if warm else 'loaded'} for job {job_id}")
            tile = payload.get("tile") if payload.get("kind") == "tile" else None
            # The frame's first tile: probe the frame's tile costs before rendering it.
            on_tile_costs = (partial(self._send_tile_costs, held, frames[0])
                             if tile is not None and offer.get("probe_tile_costs") else None)
            render_seconds = 0.0  # inside the renderer only: the farm's overhead is the rest
            warm_job = job_id

            def progress(fraction: float, i: int) -> None:
                nonlocal ahead
                held.progress = (i + fraction) / len(frames)
                held.progress_at = time.time()
                if ahead is None and i == len(frames) - 1 and fraction > 0 and self._wants_more():
                    elapsed = time.perf_counter() - render_started
                    if elapsed * (1.0 - fraction) / fraction <= LEASE_AHEAD_SECONDS:
                        # The next task's lease, asked for while the last render finishes.
                        ahead = self._lease_ahead.submit(
                            self._retrying, lambda: self.client.lease(wid, warm_job))

            shared = bool(offer.get("output_dir"))  # frames go to shared storage, one by one
            uploads: list[Callable[[], None]] = []  # shared: the frame just rendered
            outputs: list[tuple[int, int, str | None, Path]] = []  # otherwise: all, in one report
            for i, frame in enumerate(frames):
                for upload in uploads:  # the previous frame's, while this one renders
                    self._reporter.submit(upload)
                uploads = []
                held.progress_at = time.time()
                render_started = time.perf_counter()
                result = self.runner.render(frame, tile, progress=lambda f, i=i: progress(f, i),
                                            samples=pass_samples, seed=pass_seed,
                                            on_tile_costs=on_tile_costs)
                held.progress_at = None
                render_seconds += result.seconds
                stats = result.stats
                self._log(f"[render] frame {frame}{f' tile {tile[2]}' if tile else ''}: {result.seconds:.3f} s"
                          + "".join(f", {k} {stats[k]:.3g}" if isinstance(stats[k], float) else f", {k} {stats[k]}"
                                    for k in ("samples", "nan_count", "sync_seconds") if k in stats))
                for warning in stats.get("warnings") or []:
                    self._log(f"[render] warning: {warning}")
                for error in stats.get("errors") or []:
                    self._log(f"[render] skipped (partial render): {error}")
                if held.lost:
                    raise RenderCancelledError("lease lost")
                # Out of the render's way (the next tile of this frame reuses the path),
                # then uploaded by the reporter while the next frame or task renders.
                outbox.mkdir(parents=True, exist_ok=True)
                for product, path in enumerate(result.outputs):
                    hint = self.runner.products[product] if product < len(self.runner.products) else None
                    waiting = outbox / f"{frame}.{product}.exr"
                    os.replace(_child_output(path, workdir), waiting)
                    if shared:
                        uploads.append(lambda f=frame, n=product, h=hint, p=waiting: self._upload(held, f, n, h, p))
                    else:
                        outputs.append((frame, product, hint, waiting))
                held.progress = (i + 1) / len(frames)
            held.rendering = False
            lines = self._log.drain()
            lines.append(f"[worker] task rendered in {time.perf_counter() - started:.3f} s, "
                         f"{render_seconds:.3f} s of it in the renderer")
            # The next task first (asked for as the render was ending, or now: the core
            # does not wait for this task's report), then the report, which overlaps the
            # next render.
            following = None
            try:
                if ahead is not None:
                    following, ahead = ahead.result(), None
                elif self._wants_more():
                    following = self._retrying(lambda: self.client.lease(
                        wid, self._warm_job if self.runner.warm_key else None))
            finally:
                for upload in uploads:
                    self._reporter.submit(upload)
                self._reporter.submit(lambda: self._complete(held, render_seconds, lines, outbox, outputs))
                handed_over = True
            return following
        except RenderCancelledError as exc:
            self._warm_job = None
            if held.stalled:
                self._fail(wid, task_id, lease_id, "timeout", f"the render made no progress for {stall:g} s")
            elif held.lost:
                log.info("task %s stopped: %s", task_id, exc.message)
            elif self._stop.is_set():
                self._report(lambda: self.client.release(wid, task_id, lease_id, self._log.drain()))
            else:
                self._fail(wid, task_id, lease_id, "cancelled", exc.message)
        except RenderCrashError as exc:
            self._warm_job = None
            self._fail(wid, task_id, lease_id, "crash", exc.message)
        except SceneRenderError as exc:  # the stage's own error: final, on any worker
            # for every task of the job (the whole job fails), or for this frame only
            reason = "stage" if isinstance(exc, StageRenderError) else "scene"
            self._fail(wid, task_id, lease_id, reason, exc.message)
        except (RenderError, BundleError) as exc:
            self._fail(wid, task_id, lease_id, "error", exc.message)
        except LeaseLostError as exc:
            self.runner.cancel("lease lost")
            log.info("task %s: lease lost: %s", task_id, exc.message)
        except Exception as exc:  # a bug or an I/O error here must not end the worker
            log.exception("task %s failed in the worker", task_id)
            if not handed_over:
                self._fail(wid, task_id, lease_id, "error", f"worker error: {exc!r}")
        finally:
            held.rendering = False
            if not handed_over:  # failed, stopped or lost: nothing of it is reported any more
                held.lost = True
                held.done.set()
                self._reporter.submit(lambda: self._finish(held, outbox))
        if ahead is not None:
            try:  # leased already: run it next rather than leave its lease to expire
                return ahead.result()
            except Exception:
                log.exception("leasing the next task failed")
        return None

    def _send_tile_costs(self, held: _Held, frame: int, costs: list[float], seconds: float) -> None:
        """Send a probe's tile costs while the tile renders, on the thread that leases
        ahead: they reach the server before this worker's next lease asks for a tile."""
        offer = held.offer
        self._log(f"[worker] probed the cost of {len(costs)} tiles of frame {frame} in {seconds * 1000:.1f} ms")

        def send() -> None:
            if held.lost:
                return
            try:
                self.client.tile_costs(self.worker_id or "", offer["task_id"], offer["lease_id"], frame, costs)
            except LeaseLostError:
                pass  # the tile is stopped by its heartbeat; its frame keeps index order
            except (FarmError, httpx.HTTPError) as exc:  # only an ordering hint: the tile goes on
                log.warning("could not send the tile costs of task %s: %s", offer["task_id"], exc)

        self._lease_ahead.submit(send)

    def _lose(self, held: _Held, reason: str) -> None:
        """The server no longer counts this worker's copy of the task: stop it."""
        held.lost = True
        if held.rendering:
            self.runner.cancel(reason)

    def _finish(self, held: _Held, outbox: Path) -> None:
        held.done.set()  # ends its heartbeat
        shutil.rmtree(outbox, ignore_errors=True)

    def _upload(self, held: _Held, frame: int, product: int, hint: str | None, path: Path) -> None:
        """Put one frame of a rendered task on shared storage and tell the server
        (reporter thread); a failure here fails the task, and its later reports are
        skipped."""
        offer = held.offer
        if held.lost or held.done.is_set():
            return
        try:
            if offer.get("output_dir"):
                self._write_shared(offer, self.worker_id or "", frame, product, hint, path)
            else:
                # Retried while the server is unreachable (a restart): uploads replace.
                self._retrying(lambda: self.client.upload_output(self.worker_id or "", offer["task_id"],
                                                                 offer["lease_id"], frame, product, hint, path))
        except LeaseLostError as exc:
            held.lost = True
            log.info("task %s: lease lost during its upload: %s", offer["task_id"], exc.message)
        except Exception as exc:
            log.exception("task %s: upload failed", offer["task_id"])
            held.lost = True  # nothing more is reported for it
            self._fail(self.worker_id or "", offer["task_id"], offer["lease_id"], "error",
                       f"worker error while uploading frame {frame}: {exc!r}")
        finally:
            path.unlink(missing_ok=True)

    def _complete(self, held: _Held, render_seconds: float, lines: list[str], outbox: Path,
                  outputs: list[tuple[int, int, str | None, Path]]) -> None:
        """Upload a rendered task's outputs and complete it, in one request (reporter
        thread; shared-storage frames were written by `_upload` before)."""
        offer = held.offer
        wid, task_id, lease_id = self.worker_id or "", offer["task_id"], offer["lease_id"]
        try:
            if held.lost:
                return
            # Retried while the server is unreachable (a restart): stored outputs are replaced.
            self._retrying(lambda: self.client.report(wid, task_id, lease_id, render_seconds, lines, outputs))
        except LeaseLostError as exc:
            log.info("task %s: lease lost before its completion: %s", task_id, exc.message)
        except (FarmError, OSError) as exc:
            log.warning("could not report task %s: %s", task_id, exc)
            self._fail(wid, task_id, lease_id, "error", f"worker error while reporting the task: {exc}")
        finally:
            self._finish(held, outbox)

    def _write_shared(self, offer: dict[str, Any], wid: str, frame: int, product: int, hint: str | None,
                      path: Path) -> None:
        """Put a finished frame into the job's output_dir on shared storage, then tell the
        server; a temporary name and a rename keep readers from seeing half a file."""
        name = product_output_name(offer.get("output_names"), product, hint, frame)
        target = inside(Path(offer["output_dir"]), name)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{target.name}.{offer['lease_id']}.partial")
        shutil.copyfile(path, tmp)
        os.replace(tmp, target)
        size, digest = target.stat().st_size, sha256_file(target)
        self._retrying(lambda: self.client.shared_output(wid, offer["task_id"], offer["lease_id"], frame, product,
                                                         hint, size, digest))

    def _fail(self, wid: str, task_id: str, lease_id: str, reason: str, message: str) -> None:
        message = self._log.scrub(message)
        self._report(lambda: self.client.fail(wid, task_id, lease_id, reason, message, self._log.drain()))

    def _report(self, call: Callable[[], object]) -> None:
        try:
            self._retrying(call)
        except LeaseLostError:
            pass  # the server already moved on (expired or cancelled)
        except FarmError as exc:
            log.warning("could not report task result: %s", exc.message)
        except httpx.HTTPError as exc:  # unreachable while stopping: its lease runs out on the server
            log.warning("could not report task result: %s", exc)


def _child_output(path: str, workdir: Path) -> Path:
    """A file the render subprocess says it wrote: only a regular file (not a link) in the
    job's scratch folder is taken. The child parses untrusted USD; it must not make the
    worker move and upload another file of the node."""
    candidate = Path(path)
    if (candidate.is_symlink() or not candidate.is_file()
            or not candidate.resolve().parent.is_relative_to(workdir.resolve())):
        raise RenderError("the render subprocess reported an output outside its scratch folder")
    return candidate


def default_name() -> str:
    return f"{socket.gethostname()}-{os.getpid()}"
