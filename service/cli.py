"""`tessera serve`: the API, the store (SQLite by default) and a local worker pool.

Binds 127.0.0.1 unless told otherwise. Its admin token is the database's one
`serve-admin` token: the secret in `--token-file` is reused while it is a live admin
token; otherwise the serve-admin token is rotated (the previous secret stops working),
or created on the first start, and the new secret printed (the store keeps only its
hash). Runs `--workers N` worker agents on this machine (service/local_pool.py) with a
worker token of their own, revoked when the server stops and given a new secret at the
next start.
"""

from __future__ import annotations

import argparse
import logging
import os
import socket
import sys
import threading
from pathlib import Path

import uvicorn

from tessera.farm.manager.config import FarmConfig
from tessera.farm.store.db import Store
from tessera.farm.store.locks import exclusive
from tessera.farm.store.tokens import local_pool_token, revoke_token, serve_admin_token
from tessera.service.app import create_app
from tessera.service.local_pool import LocalPool

log = logging.getLogger("tessera.serve")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tessera serve", description="Run a Tessera farm server.")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8440)
    p.add_argument("--data-dir", type=Path, default=Path(os.environ.get("TESSERA_DATA", "tessera-data")))
    p.add_argument("--db-url",
                   help="SQLAlchemy URL, e.g. postgresql+psycopg://farm@db/tessera (default: SQLite in --data-dir)")
    p.add_argument("--store-dir", type=Path,
                   help="bundles and job outputs (default: --data-dir); replicas of one farm on one PostgreSQL "
                        "name the same folder on shared storage (docs/farm.md)")
    p.add_argument("--shared-root", action="append", type=Path, default=[],
                   help="folder on shared storage that stages and their assets may come from (repeatable)")
    p.add_argument("--workers", type=int, default=1, help="local worker agents to run (0: none)")
    p.add_argument("--worker-threads", type=int, help="render threads per local worker")
    p.add_argument("--max-upload-mb", type=int, default=2048)
    p.add_argument("--lease-seconds", type=float, default=30.0)
    p.add_argument("--heartbeat", type=float, default=5.0, help="seconds between worker heartbeats")
    limits = p.add_argument_group("limits", "bounded work: a bigger submission gets 422 (docs/farm.md)")
    defaults = FarmConfig(data_dir=Path("."))
    limits.add_argument("--max-tasks-per-job", type=int, default=defaults.max_tasks_per_job)
    limits.add_argument("--max-queued-tasks", type=int, default=defaults.max_queued_tasks,
                        help="queued tasks over the whole farm")
    limits.add_argument("--max-frames-per-job", type=int, default=defaults.max_frames_per_job)
    limits.add_argument("--max-resolution", type=int, default=defaults.max_resolution,
                        help="pixels on either side of a resolution override")
    limits.add_argument("--max-samples", type=int, default=defaults.max_samples,
                        help="samples per pixel (override, or a sample-pass job's passes together)")
    p.add_argument("--token-file", type=Path,
                   help="keep the admin token here (mode 600): reused at the next start while it is valid")
    p.add_argument("--no-admin-token", action="store_true", help="do not create an admin token")
    return p


def _read_token_file(path: Path | None) -> str | None:
    """The secret in `--token-file`, if it is a private file of ours (not readable by
    others: a token file anyone could have written is not trusted)."""
    if path is None or not path.is_file():
        return None
    if path.stat().st_mode & 0o077:
        log.warning("%s is readable by others: not reusing it (its admin token is rotated)", path)
        return None
    return path.read_text().strip() or None


def _write_token_file(path: Path, secret: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.fchmod(fd, 0o600)  # an existing file keeps its mode through O_CREAT
    with os.fdopen(fd, "w") as f:
        f.write(secret + "\n")


class _Server(uvicorn.Server):
    """Stops the local workers (which hand their tasks back over HTTP) before the API."""

    pool: LocalPool | None = None

    def handle_exit(self, sig: int, frame: object) -> None:  # type: ignore[override]
        pool, self.pool = self.pool, None
        if pool is None:
            super().handle_exit(sig, frame)  # type: ignore[arg-type]
            return

        def drain() -> None:
            pool.stop()
            super(_Server, self).handle_exit(sig, frame)  # type: ignore[arg-type]

        threading.Thread(target=drain, daemon=True).start()


def main(argv: list[str]) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    config = FarmConfig(data_dir=args.data_dir, db_url=args.db_url, shared_roots=args.shared_root,
                        store_dir=args.store_dir,
                        lease_seconds=args.lease_seconds, heartbeat_interval=args.heartbeat,
                        max_upload_bytes=args.max_upload_mb * 1024 * 1024,
                        max_tasks_per_job=args.max_tasks_per_job, max_queued_tasks=args.max_queued_tasks,
                        max_frames_per_job=args.max_frames_per_job, max_resolution=args.max_resolution,
                        max_samples=args.max_samples)
    config.data_dir.mkdir(parents=True, exist_ok=True)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        log.warning("binding %s: the farm is reachable from other machines; use TLS in front of it", args.host)
    store = Store(config.database_url)
    store.upgrade()
    with store.session() as session:
        # Replicas starting together take turns here, and the token file is written before
        # the next one reads it: replicas sharing a --token-file share the admin token.
        exclusive(session, "start-up")
        admin_secret, how = None, ""
        if not args.no_admin_token:
            known = _read_token_file(args.token_file)
            admin_secret, how = serve_admin_token(session, known)
            if how != "reused" and args.token_file:
                _write_token_file(args.token_file, admin_secret)
        local = None
        if args.workers > 0:
            # One token per host and port: a pool that died with its serve (kill -9) loses
            # its secret now, and its workers' rows are this pool's again.
            local, local_secret = local_pool_token(session, f"local-pool {socket.gethostname()}:{args.port}")
    if how == "reused":
        print(f"tessera serve: admin token reused from {args.token_file}", flush=True)
    elif admin_secret:
        # A new secret for the serve-admin token: its previous secret no longer works.
        print(f"tessera serve: admin token {admin_secret} ({how})", flush=True)
    print(f"tessera serve: http://{args.host}:{args.port}/ "
          f"(data in {config.data_dir}, "
          + (f"store in {config.store_dir}, " if config.store_dir else "")
          + f"db {store.engine.url.render_as_string()})", flush=True)
    app = create_app(config, store)
    server = _Server(uvicorn.Config(app, host=args.host, port=args.port, log_level="warning", access_log=False,
                                    # A worker's connection lives from one heartbeat to the next:
                                    # uvicorn's default (5 s, the heartbeat's own interval) closed it
                                    # just as the next heartbeat was sent (a reconnect per request,
                                    # and a ReadError when the two crossed).
                                    timeout_keep_alive=max(75, int(3 * config.heartbeat_interval)),
                                    timeout_graceful_shutdown=5))
    pool = LocalPool(args.workers, f"http://127.0.0.1:{args.port}", local_secret, config.data_dir,
                     args.worker_threads) if local is not None else None
    if pool is not None:
        server.pool = pool
        pool.start()
    try:
        server.run()
    finally:
        if pool is not None:
            pool.stop()
        if local is not None:
            with store.session() as session:
                revoke_token(session, local.id)
        store.dispose()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
