"""The render step of a worker: one long-lived render subprocess, talked to over pipes.

The subprocess (farm/worker/render_child.py, or any command speaking the same protocol) keeps a
RenderSession of the current job open, so the stage and the core scene stay warm from
one task of a job to the next. A crash, an out-of-memory kill or a hang ends only that
subprocess: the error is raised to the worker, which records it against the task and
goes on with a fresh subprocess.

Protocol: JSON lines. The worker writes requests on the child's stdin:
    {"op": "open", "stage": path, "overrides": {...}, "workdir": path, "roots": [folder, ...]?}
    {"op": "render", "frame": F, "tile": [tx, ty, i] | null, "samples": n?, "seed": s?,
     "probe_tile_costs": true?}
and reads events on the child's stdout:
    {"event": "opened", "seconds": s, "products": [name, ...], "confinement": "..."?}
    {"event": "tile_costs", "frame": F, "costs": [c, ...], "seconds": s}
    {"event": "progress", "fraction": f}
    {"event": "done", "outputs": [path, ...], "seconds": s, "stats": {...}}
    {"event": "error", "kind": "...", "message": "...", "exit_code": n?}
    {"event": "debug", "text": "..."}          (a traceback: the worker's log, not the task's)
`roots` are the job's asset roots: the child reads nothing outside them (renderer/sandbox.py,
and Landlock where the kernel has it: farm/worker/confine.py), and says how in `confinement`.
The child's environment carries no secret of the worker (`child_environment`).
`probe_tile_costs` asks for a cheap estimate of every tile's cost of the frame before the
tile renders (renderer/tile_costs.py): one relative cost per tile, in index order. It is
optional both ways: a child that does not know it ignores it and sends no `tile_costs`.
`exit_code` is what `tessera render` would exit with for that failure (renderer/errors.py,
docs/cli.md): 2 (a bad render setting), 3 (the stage does not open) and 4 (the stage cannot
be rendered as asked: a missing camera, a file outside the job's roots) are the stage's own
errors, raised as SceneRenderError and never retried; any other failure may be transient.
Such an error in answer to `open` (the stage, its settings and camera at the default time,
before any frame), or a stage that does not open (3) at any point, holds for every task of
the job: StageRenderError, and the farm fails the whole job at once. One in answer to
`render` (a setting refused at that frame's time) is the task's own.
A command that exits instead of answering (a wrapper around `tessera render`) is judged
by its exit status the same way, 3 and 4 only: Python itself exits with 2 for a command
line it cannot run, which is the worker's fault, not the stage's.
Anything the child writes on stderr is forwarded line by line into the task's log.
Cancel: SIGTERM, then SIGKILL after the grace period.

An idle worker keeps a spare subprocess ahead of work (`prestart`), next to the one that
holds the last job's scene: the spare imports the renderer and, with
TESSERA_RENDER_WARM_UP=1 in its environment, renders a tiny built-in scene once
(renderer/warm_up.py) before it reads its first request. A new job's first task then waits
neither for Python and the renderer to load nor for the first-use costs inside them (USD
plugins, OCIO processors, GGX tables, the EXR writer): about 0.5 s. A child that does not
know the variable just ignores it.
"""

from __future__ import annotations

import json
import logging
import os
import resource
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from tessera.farm.errors import (
    RenderCancelledError,
    RenderCrashError,
    RenderError,
    SceneRenderError,
    StageRenderError,
)
from tessera.renderer.errors import ExitCode

DEFAULT_COMMAND = [sys.executable, "-m", "tessera.farm.worker.render_child"]
log = logging.getLogger("tessera.worker")


@dataclass
class RenderResult:
    outputs: list[str]
    seconds: float
    stats: dict[str, Any] = field(default_factory=dict)


# `tessera render` exit codes that say the stage itself is at fault: every worker would
# fail the same way, so such a failure is final (docs/farm.md, "Retries").
SCENE_EXIT_CODES = frozenset({ExitCode.USAGE, ExitCode.BAD_USD, ExitCode.SCENE})
_SCENE_EXITS = {ExitCode.USAGE: "a render setting is invalid", ExitCode.BAD_USD: "the stage does not open",
                ExitCode.SCENE: "the stage cannot be rendered as asked"}


def is_scene_failure(exit_code: object) -> bool:
    try:
        return int(exit_code) in SCENE_EXIT_CODES  # type: ignore[call-overload]
    except (TypeError, ValueError):
        return False


def describe_exit(returncode: int | None) -> str:
    if returncode is None:
        return "still running"
    if returncode < 0:
        name = signal.Signals(-returncode).name
        hint = " (killed: out of memory, or by an operator)" if -returncode == signal.SIGKILL else ""
        return f"died on {name}{hint}"
    return f"exited with status {returncode}"


# Environment variables a render child never gets: it parses untrusted USD, so it must
# not hold the worker's token or any other credential (docs/security.md). Matched on
# the upper-cased name.
SECRET_NAME_PARTS = ("TOKEN", "SECRET", "PASSWORD", "PASSWD", "CREDENTIAL", "API_KEY", "APIKEY", "PRIVATE_KEY",
                     "ACCESS_KEY", "AUTH", "COOKIE", "SESSION_KEY")
SECRET_NAMES = ("TESSERA_SERVER", "DATABASE_URL", "PGPASSFILE", "PGSERVICEFILE", "SSH_AUTH_SOCK", "NETRC",
                "AWS_PROFILE", "GOOGLE_APPLICATION_CREDENTIALS", "KUBECONFIG", "DOCKER_CONFIG")


def child_environment(environ: dict[str, str] | os._Environ[str]) -> dict[str, str]:
    """`environ` without anything that looks like a secret (SECRET_NAME_PARTS,
    SECRET_NAMES, and any value that looks like a Tessera token)."""
    kept = {}
    for name, value in environ.items():
        upper = name.upper()
        if upper in SECRET_NAMES or any(part in upper for part in SECRET_NAME_PARTS) or "tsr_" in value:
            continue
        kept[name] = value
    return kept


class RenderRunner:
    """One render subprocess at a time, reused while the job (the `key`) stays the same."""

    def __init__(
        self,
        log: Callable[[str], None],
        *,
        command: list[str] | None = None,
        grace_seconds: float = 10.0,
        memory_limit_mb: int | None = None,
        env: dict[str, str] | None = None,
        spare: bool = True,
    ) -> None:
        self.command = list(command or DEFAULT_COMMAND)
        self.grace_seconds = grace_seconds
        self.memory_limit_mb = memory_limit_mb
        self.env = env
        self.spare = spare  # False: no spare while a job's subprocess runs (memory-tight nodes)
        self._log = log
        self._proc: subprocess.Popen[str] | None = None  # the one holding the `_key` job's scene
        self._key: str | None = None
        self._spare: subprocess.Popen[str] | None = None  # started by prestart(), no scene yet
        self.products: list[str] = []
        self.confinement = ""  # how the current child is confined, as it said
        self._cancel_reason: str | None = None
        self._lock = threading.Lock()

    # -- lifecycle ------------------------------------------------------------------

    @property
    def warm_key(self) -> str | None:
        return self._key if self._alive() else None

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._alive() and self._proc is not None else None

    @property
    def spare_pid(self) -> int | None:
        return self._spare.pid if self._spare is not None and self._spare.poll() is None else None

    def _alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def _child_setup(self) -> None:  # runs in the child between fork and exec
        # If the worker dies (even by SIGKILL) the render must not live on as an orphan
        # that nobody can stop: ask the kernel to kill it with its parent.
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass
        if self.memory_limit_mb:
            size = self.memory_limit_mb * 1024 * 1024
            resource.setrlimit(resource.RLIMIT_AS, (size, size))

    def _start(self, *, warm_up: bool = False) -> subprocess.Popen[str]:
        env = child_environment(os.environ if self.env is None else self.env)
        env.setdefault("PYTHONUNBUFFERED", "1")
        if warm_up:
            env["TESSERA_RENDER_WARM_UP"] = "1"
        proc = subprocess.Popen(
            self.command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True, bufsize=1, env=env, preexec_fn=self._child_setup,
            start_new_session=True,  # a Ctrl-C on the worker's terminal is the worker's to handle
        )
        threading.Thread(target=self._pump_stderr, args=(proc,), daemon=True).start()
        return proc

    def _pump_stderr(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            self._log(line.rstrip("\n"))

    def prestart(self) -> None:
        """Have a spare subprocess running (and warming up) ahead of work, so that the next
        job's `open` need not start one. The current job's subprocess is kept: more tasks
        of that job may come. No-op while a spare is alive, and, without `spare`, while
        the current job's subprocess is (the next job then starts its own)."""
        if self.spare_pid is not None or (not self.spare and self._alive()):
            return
        self._spare = self._start(warm_up=True)  # a dead one was reaped by spare_pid's poll()

    def open(self, key: str, stage: str, overrides: dict[str, Any], workdir: str,
             roots: list[str] | None = None) -> bool:
        """Make sure a child has this job's scene open; True if it was already warm. With
        `roots` the child reads only inside them (the job's bundle and shared roots) and
        writes only `workdir`."""
        if self._alive() and self._key == key:
            return True
        # The previous job's subprocess exits in the background (it closes its session
        # first, about 50 ms): the new job need not wait for it.
        previous, self._proc, self._key = self._proc, None, None
        if previous is not None:
            threading.Thread(target=self._stop, args=(previous,), daemon=True).start()
        spare, self._spare = self._spare, None  # a dead spare is dropped (poll() reaped it)
        self._proc = spare if spare is not None and spare.poll() is None else self._start()
        self._cancel_reason = None
        request: dict[str, Any] = {"op": "open", "stage": stage, "overrides": overrides, "workdir": workdir}
        if roots is not None:
            request["roots"] = list(roots)
        self._send(request)
        try:
            reply = self._wait_for(("opened",), progress=None)
        except SceneRenderError as exc:  # before any frame: every task of the job would fail so
            raise StageRenderError(exc.message) from None
        self._key = key
        self.products = list(reply.get("products") or [])
        self.confinement = str(reply.get("confinement") or "")
        return False

    def render(self, frame: float, tile: list[int] | None, progress: Callable[[float], None] | None = None, *,
               samples: int | None = None, seed: int | None = None,
               on_tile_costs: Callable[[list[float], float], None] | None = None) -> RenderResult:
        """Render one frame (or tile); `samples`/`seed` override the open session's for
        this and later renders (sample passes). With `on_tile_costs` (a tile only) the child
        probes the cost of every tile of the frame first and the callback gets them (and the
        probe's seconds)."""
        if not self._alive():
            raise RenderCrashError("render subprocess is not running")
        request: dict[str, Any] = {"op": "render", "frame": frame, "tile": tile}
        if samples is not None:
            request["samples"] = samples
        if seed is not None:
            request["seed"] = seed
        if on_tile_costs is not None and tile is not None:
            request["probe_tile_costs"] = True
        self._send(request)
        reply = self._wait_for(("done",), progress=progress, on_tile_costs=on_tile_costs)
        return RenderResult(outputs=list(reply["outputs"]), seconds=float(reply.get("seconds", 0.0)),
                            stats=dict(reply.get("stats") or {}))

    def cancel(self, reason: str) -> None:
        """SIGTERM now, SIGKILL after the grace period; safe to call from any thread."""
        with self._lock:
            proc = self._proc
            if proc is None or proc.poll() is not None:
                return
            self._cancel_reason = reason
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                return
        threading.Thread(target=self._kill_after_grace, args=(proc,), daemon=True).start()

    def _kill_after_grace(self, proc: subprocess.Popen[str]) -> None:
        try:
            proc.wait(self.grace_seconds)
        except subprocess.TimeoutExpired:
            self._log(f"render subprocess ignored SIGTERM for {self.grace_seconds:g} s; killing it")
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def close(self) -> None:
        """Stop both the current subprocess and the spare."""
        current, spare = self._proc, self._spare
        self._proc, self._key, self._spare = None, None, None
        self._stop(current)
        self._stop(spare)

    def _stop(self, proc: subprocess.Popen[str] | None) -> None:
        if proc is None:
            return
        if proc.poll() is None:
            try:
                assert proc.stdin is not None
                proc.stdin.close()  # EOF: the child closes its session and exits
                proc.wait(2.0)
            except (subprocess.TimeoutExpired, BrokenPipeError, OSError):
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait()

    # -- protocol -------------------------------------------------------------------

    def _send(self, message: dict[str, Any]) -> None:
        assert self._proc is not None and self._proc.stdin is not None
        try:
            self._proc.stdin.write(json.dumps(message) + "\n")
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError):
            self._raise_dead()

    def _wait_for(self, events: tuple[str, ...], progress: Callable[[float], None] | None,
                  on_tile_costs: Callable[[list[float], float], None] | None = None) -> dict[str, Any]:
        assert self._proc is not None and self._proc.stdout is not None
        for line in self._proc.stdout:
            try:
                message = json.loads(line)
            except json.JSONDecodeError:
                self._log(line.rstrip("\n"))
                continue
            event = message.get("event")
            if event in events:
                return message
            if event == "progress":
                if progress is not None:
                    progress(float(message.get("fraction", 0.0)))
            elif event == "debug":  # a traceback: the worker's log, never the task's
                log.warning("render subprocess: %s", str(message.get("text", "")).rstrip())
            elif event == "tile_costs":
                if on_tile_costs is not None:
                    on_tile_costs([float(c) for c in message.get("costs") or []], float(message.get("seconds", 0.0)))
            elif event == "error":
                if message.get("kind") == "cancelled" and self._cancel_reason:
                    self._reap()
                    raise RenderCancelledError(f"render stopped: {self._cancel_reason}")
                text = f"{message.get('kind', 'error')}: {message.get('message', '')}"
                code = message.get("exit_code")
                if code == ExitCode.BAD_USD:  # the stage does not open: at no frame, for no task
                    raise StageRenderError(text)
                raise (SceneRenderError if is_scene_failure(code) else RenderError)(text)
            else:
                self._log(line.rstrip("\n"))
        self._raise_dead()
        raise AssertionError("unreachable")

    def _reap(self) -> None:
        proc, self._proc, self._key = self._proc, None, None
        if proc is not None:
            try:
                proc.wait(self.grace_seconds + 5)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()

    def _raise_dead(self) -> None:
        reason = self._cancel_reason
        proc = self._proc
        self._reap()
        code = proc.returncode if proc is not None else None
        if reason:
            raise RenderCancelledError(f"render stopped: {reason} ({describe_exit(code)})")
        if code == ExitCode.BAD_USD:
            raise StageRenderError(f"render subprocess {describe_exit(code)}: {_SCENE_EXITS[ExitCode(code)]}")
        if code == ExitCode.SCENE:
            raise SceneRenderError(f"render subprocess {describe_exit(code)}: {_SCENE_EXITS[ExitCode(code)]}")
        raise RenderCrashError(f"render subprocess {describe_exit(code)}")
