"""`tessera worker --server URL --token T`: join a farm as a worker."""

from __future__ import annotations

import argparse
import logging
import os
import shlex
import signal
import sys
import threading
from pathlib import Path

from tessera.farm.errors import FarmError
from tessera.farm.worker.agent import AgentConfig, WorkerAgent, default_name


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tessera worker", description="Render tasks of a Tessera farm.")
    p.add_argument("--server", required=True,
                   help="farm URL, e.g. http://farm:8440, or several replicas of one farm separated by commas "
                        "(tried in turn when one does not answer)")
    p.add_argument("--token", default=os.environ.get("TESSERA_TOKEN"), help="worker token (or $TESSERA_TOKEN)")
    p.add_argument("--name", default=default_name())
    p.add_argument("--pool", action="append", dest="pools", help="pool to take tasks from (repeatable)")
    p.add_argument("--tag", action="append", dest="tags", default=[], help="capability tag (repeatable)")
    p.add_argument("--cache-dir", type=Path, default=Path.home() / ".cache" / "tessera-worker")
    p.add_argument("--grace", type=float, default=10.0, help="seconds between SIGTERM and SIGKILL of a render")
    p.add_argument("--memory-limit-mb", type=int, help="address-space limit of the render subprocess")
    p.add_argument("--threads", type=int, help="render threads (default: all cores)")
    p.add_argument("--poll", type=float, default=1.0, help="seconds between lease requests when idle")
    p.add_argument("--max-tasks", type=int, help="exit after this many tasks")
    p.add_argument("--no-spare", dest="spare", action="store_false",
                   help="keep no spare render subprocess beside the last job's while idle (saves about 210 MB; "
                        "a new job's first task then waits about 0.5 s for its subprocess to start)")
    p.add_argument("--render-command", default=os.environ.get("TESSERA_RENDER_COMMAND"),
                   help="command of the render subprocess (default: python -m farm.worker.render_child)")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _no_dumps() -> None:
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(4, 0, 0, 0, 0)  # PR_SET_DUMPABLE 0
    except (OSError, AttributeError):
        pass


def watch_parent(fd: int, grace: float) -> None:
    """A worker of `tessera serve`'s local pool (service/local_pool.py) holds the read end
    of a pipe whose write end only serve has: end of file means serve is gone, even by
    kill -9. The worker then stops as on SIGTERM (it hands its task back if a server
    answers), and if that takes longer than `grace`, it exits regardless: a pool's worker
    never lives on without its serve."""

    def watch() -> None:
        try:
            while os.read(fd, 1):
                pass
        except OSError:
            pass
        logging.getLogger("tessera.worker").warning("the tessera serve that started this worker is gone; stopping")
        os.kill(os.getpid(), signal.SIGTERM)
        deadline = threading.Timer(grace, lambda: os._exit(3))
        deadline.daemon = True  # a clean exit before it does not wait for it
        deadline.start()

    threading.Thread(target=watch, name="tessera-parent-watch", daemon=True).start()


def main(argv: list[str]) -> int:
    args = parser().parse_args(argv)
    if not args.token:
        print("tessera worker: --token (or $TESSERA_TOKEN) is required", file=sys.stderr)
        return 2
    # The token lives in this process only: no child inherits it (the render child gets a
    # scrubbed environment anyway: farm/worker/render_runner.py), and a non-dumpable
    # process's /proc entries (environ, mem) are closed to other processes of its user.
    os.environ.pop("TESSERA_TOKEN", None)
    _no_dumps()
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("httpx").setLevel(logging.WARNING)  # one line per request drowns the task log
    agent = WorkerAgent(AgentConfig(
        server=args.server, token=args.token, name=args.name, pools=args.pools or ["default"], tags=args.tags,
        cache_dir=args.cache_dir, render_command=shlex.split(args.render_command) if args.render_command else None,
        grace_seconds=args.grace, poll_interval=args.poll, memory_limit_mb=args.memory_limit_mb,
        threads=args.threads, max_tasks=args.max_tasks, spare=args.spare,
    ))
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda _s, _f: agent.shutdown())
    parent_fd = os.environ.pop("TESSERA_PARENT_FD", None)  # set by a local pool (service/local_pool.py)
    if parent_fd is not None:
        watch_parent(int(parent_fd), grace=args.grace + 15.0)
    try:
        return agent.run()
    except FarmError as exc:
        print(f"tessera worker: {exc.message}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
