"""`tessera serve --workers N`: worker agents on the server's machine, bound to its life.

The pool's workers must not outlive the serve that started them: a `kill -9` of serve
used to leave them running under PID 1, still rendering with a token nobody would
revoke, and the next start added a second pool beside them. Two walls (docs/farm.md):

- each worker asks the kernel for SIGTERM when its parent goes (PR_SET_PDEATHSIG, set
  between fork and exec; a parent already gone by then makes it exit at once);
- each worker holds the read end of a pipe whose only write end is in serve: end of file
  means serve is gone, whatever killed it, and the worker stops as on SIGTERM (it hands
  its task back if it can reach a server) and is forced out after a grace period
  (farm/cli/worker.py `watch_parent`).

The pool's token is one row per host and port (`local_pool_token`): every start gives it
a new secret (the dead pool's stops working), and since a worker is its name and token,
`local-0` after a restart is the same worker as before, not a duplicate; whatever the
dead pool's workers held is requeued when they register again.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

log = logging.getLogger("tessera.serve")

PARENT_FD_ENV = "TESSERA_PARENT_FD"  # the fd of the pipe whose end of file means serve is gone
PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:  # runs in the child between fork and exec
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass
    if os.getppid() != parent:  # serve died before the request took effect
        os._exit(1)


class LocalPool:
    """Worker agents on this machine, restarted if one dies, stopped with serve."""

    def __init__(self, count: int, server: str, token: str, data_dir: Path, threads: int | None) -> None:
        self.count, self.server, self.token = count, server, token
        self.cache = data_dir / "local-workers"
        self.threads = threads
        self.procs: list[subprocess.Popen[bytes] | None] = [None] * count
        self._stop = threading.Event()
        # Serve keeps the write end (not inherited: os.pipe is close-on-exec) and never
        # writes; the workers inherit the read end only.
        self._alive_r, self._alive_w = os.pipe()

    def _spawn(self, i: int) -> subprocess.Popen[bytes]:
        argv = [sys.executable, "-m", "tessera.farm.cli.worker", "--server", self.server, "--name", f"local-{i}",
                "--cache-dir", str(self.cache / str(i)), "--poll", "0.25"]
        if self.threads:
            argv += ["--threads", str(self.threads)]
        # The token is not on the command line: ps shows argv.
        env = dict(os.environ, TESSERA_TOKEN=self.token, **{PARENT_FD_ENV: str(self._alive_r)})
        parent = os.getpid()
        return subprocess.Popen(argv, env=env, pass_fds=(self._alive_r,),
                                preexec_fn=lambda: _die_with_parent(parent))

    def start(self) -> None:
        # PR_SET_PDEATHSIG fires when the thread that forked the child ends, not the
        # process: the supervisor thread spawns them and lives until stop().
        threading.Thread(target=self._supervise, name="tessera-local-pool", daemon=True).start()

    def _supervise(self) -> None:
        while not self._stop.is_set():
            for i, proc in enumerate(self.procs):
                if self._stop.is_set():
                    break
                if proc is None or proc.poll() is not None:
                    if proc is not None:
                        log.warning("local worker %d exited with %s; restarting", i, proc.returncode)
                    self.procs[i] = self._spawn(i)
            self._stop.wait(2.0)

    def stop(self) -> None:
        self._stop.set()
        for proc in self.procs:
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGTERM)  # hands its task back, then exits
        deadline = time.time() + 20
        for proc in self.procs:
            if proc is not None:
                try:
                    proc.wait(max(0.1, deadline - time.time()))
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        for fd in (self._alive_r, self._alive_w):
            try:
                os.close(fd)
            except OSError:
                pass
