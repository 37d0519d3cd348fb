"""Helpers shared by the farm and service tests: a real PostgreSQL server started from
Debian's packages, fresh databases, a real `tessera serve` under uvicorn, real workers.

Everything started here is stopped by the fixture that started it.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]
PYTHON = sys.executable
PG_BIN = Path("/usr/lib/postgresql/15/bin")
FAKE_RENDER = f"{PYTHON} {REPO / 'tests' / 'farm' / 'fake_render_child.py'}"
SCENES = REPO / "tests" / "farm" / "scenes"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _as_postgres(argv: list[str], **kw) -> subprocess.CompletedProcess[str]:  # type: ignore[no-untyped-def]
    if os.geteuid() == 0:
        argv = ["runuser", "-u", "postgres", "--", *argv]
    return subprocess.run(argv, check=True, capture_output=True, text=True, **kw)


@contextlib.contextmanager
def postgres_server() -> Iterator[str]:
    """A throwaway PostgreSQL 15 cluster on a free port; yields a server URL (no db)."""
    if not (PG_BIN / "initdb").exists():
        raise RuntimeError(f"PostgreSQL not found in {PG_BIN}")
    root = Path(tempfile.mkdtemp(prefix="tessera-pg-"))
    data, sock = root / "data", root / "sock"
    sock.mkdir()
    if os.geteuid() == 0:
        shutil.chown(root, "postgres")
        shutil.chown(sock, "postgres")
    port = free_port()
    _as_postgres([str(PG_BIN / "initdb"), "-D", str(data), "-A", "trust", "-U", "postgres", "--no-sync"])
    _as_postgres([str(PG_BIN / "pg_ctl"), "-D", str(data), "-l", str(root / "log"), "-w", "-t", "60", "start",
                  "-o", f"-p {port} -k {sock} -c listen_addresses=127.0.0.1 -c fsync=off "
                        "-c synchronous_commit=off -c full_page_writes=off"])
    try:
        yield f"postgresql+psycopg://postgres@127.0.0.1:{port}"
    finally:
        _as_postgres([str(PG_BIN / "pg_ctl"), "-D", str(data), "-m", "fast", "-w", "stop"])
        shutil.rmtree(root, ignore_errors=True)


def create_database(server_url: str) -> str:
    import psycopg

    name = "t_" + uuid.uuid4().hex[:12]
    dsn = server_url.replace("postgresql+psycopg://", "postgresql://") + "/postgres"
    with psycopg.connect(dsn, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    return f"{server_url}/{name}"


def write_fake_stage(path: Path, **behaviour: object) -> Path:
    """A valid USD layer whose customLayerData drives tests/farm/fake_render_child.py."""
    lines = []
    for key, value in behaviour.items():
        if isinstance(value, bool):
            lines.append(f"        bool {key} = {int(value)}")
        elif isinstance(value, float):
            lines.append(f"        double {key} = {value}")
        elif isinstance(value, int):
            lines.append(f"        int {key} = {value}")
        elif isinstance(value, list):
            lines.append(f"        int[] {key} = [{', '.join(str(v) for v in value)}]")
        else:
            lines.append(f'        string {key} = "{value}"')
    body = "\n".join(lines)
    path.write_text(f'#usda 1.0\n(\n    customLayerData = {{\n{body}\n    }}\n)\n\ndef Xform "World" {{}}\n')
    return path


@dataclass
class FarmServer:
    """`tessera serve` in a subprocess, plus worker subprocesses the test controls."""

    data_dir: Path
    db_url: str | None = None
    shared_roots: list[Path] = field(default_factory=list)
    render_command: str | None = FAKE_RENDER
    local_workers: int = 0
    lease_seconds: float = 3.0
    heartbeat: float = 0.5
    max_upload_mb: int = 64
    port: int = field(default_factory=free_port)
    proc: subprocess.Popen[bytes] | None = None
    token: str = ""
    workers: list[subprocess.Popen[bytes]] = field(default_factory=list)
    worker_token: str = ""
    extra_args: list[str] = field(default_factory=list)  # more `tessera serve` options

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def env(self) -> dict[str, str]:
        env = dict(os.environ)
        if self.render_command:
            env["TESSERA_RENDER_COMMAND"] = self.render_command
        else:
            env.pop("TESSERA_RENDER_COMMAND", None)
        return env

    def start(self, *, keep_token_file: bool = False) -> FarmServer:
        """Start `tessera serve`; its admin token comes from --token-file (removed first,
        unless `keep_token_file`: then the server reuses the secret in it, if valid)."""
        token_file = self.data_dir / "admin-token"
        if not keep_token_file:
            token_file.unlink(missing_ok=True)
        argv = [PYTHON, "-m", "tessera.service.cli", "--port", str(self.port), "--data-dir", str(self.data_dir),
                "--workers", str(self.local_workers), "--token-file", str(token_file),
                "--lease-seconds", str(self.lease_seconds), "--heartbeat", str(self.heartbeat),
                "--max-upload-mb", str(self.max_upload_mb)]
        if self.db_url:
            argv += ["--db-url", self.db_url]
        for root in self.shared_roots:
            argv += ["--shared-root", str(root)]
        argv += self.extra_args
        self.data_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.data_dir / "serve.log", "ab")
        self.proc = subprocess.Popen(argv, cwd=REPO, env=self.env(), stdout=log, stderr=subprocess.STDOUT)
        deadline = time.time() + 60
        while time.time() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"tessera serve exited: {(self.data_dir / 'serve.log').read_text()[-3000:]}")
            try:
                if token_file.exists() and httpx.get(f"{self.url}/healthz", timeout=1).status_code == 200:
                    self.token = token_file.read_text().strip()
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        else:
            raise RuntimeError("tessera serve did not come up")
        if not self.worker_token:
            response = self.api().post("/api/v1/tokens", json={"name": "test-workers", "role": "worker"})
            self.worker_token = response.json()["token"]
        return self

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc = None

    def api(self, token: str | None = None) -> httpx.Client:
        return httpx.Client(base_url=self.url, headers={"Authorization": f"Bearer {token or self.token}"}, timeout=30)

    def start_worker(self, name: str, *extra: str, render_command: str | None = "default") -> subprocess.Popen[bytes]:
        command = self.render_command if render_command == "default" else render_command
        argv = [PYTHON, "-m", "tessera.farm.cli.worker", "--server", self.url, "--name", name,
                "--cache-dir", str(self.data_dir / "workers" / name), "--poll", "0.2", "--grace", "2", *extra]
        env = self.env()
        env["TESSERA_TOKEN"] = self.worker_token
        if command:
            env["TESSERA_RENDER_COMMAND"] = command
        log = open(self.data_dir / f"worker-{name}.log", "ab")
        proc = subprocess.Popen(argv, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
        self.workers.append(proc)
        return proc

    def stop_workers(self) -> None:
        for proc in self.workers:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.workers:
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.workers.clear()

    def close(self) -> None:
        self.stop_workers()
        self.stop()

    # -- conveniences -------------------------------------------------------------------

    def upload(self, spec: dict, path: Path, token: str | None = None) -> httpx.Response:
        with self.api(token) as api, open(path, "rb") as f:
            return api.post("/api/v1/jobs/upload", data={"spec": json.dumps(spec)}, files={"file": (path.name, f)})

    def job(self, job_id: str) -> dict:
        with self.api() as api:
            return api.get(f"/api/v1/jobs/{job_id}").raise_for_status().json()

    def tasks(self, job_id: str) -> list[dict]:
        with self.api() as api:
            tasks: list[dict] = []
            while True:  # a page at a time
                page = api.get(f"/api/v1/jobs/{job_id}/tasks",
                               params={"limit": 1000, "offset": len(tasks)}).raise_for_status().json()
                tasks += page
                if len(page) < 1000:
                    return tasks

    def wait_job(self, job_id: str, states: tuple[str, ...] = ("completed", "failed", "cancelled"),
                 timeout: float = 120.0) -> dict:
        deadline = time.time() + timeout
        while time.time() < deadline:
            job = self.job(job_id)
            if job["state"] in states:
                return job
            time.sleep(0.2)
        raise AssertionError(f"job {job_id} still {self.job(job_id)['state']} after {timeout} s: {self.tasks(job_id)}")

    def wait_task(self, job_id: str, predicate, timeout: float = 60.0) -> dict:  # type: ignore[no-untyped-def]
        deadline = time.time() + timeout
        while time.time() < deadline:
            for task in self.tasks(job_id):
                if predicate(task):
                    return task
            time.sleep(0.1)
        raise AssertionError(f"no task of {job_id} matched within {timeout} s: {self.tasks(job_id)}")

    def outputs(self, job_id: str) -> list[dict]:
        with self.api() as api:
            return api.get(f"/api/v1/jobs/{job_id}/outputs").raise_for_status().json()


def real_renderer_problem() -> str | None:
    """None if `tessera render` renders the test scene, else why not (the end-to-end
    tests then fail with that message before starting any farm)."""
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(
            [PYTHON, "-m", "tessera.renderer.cli.main", "render", str(SCENES / "sphere.usda"), "-f", "1",
             "-o", f"{tmp}/probe.exr", "-r", "8", "6", "--samples", "1", "-q"],
            cwd=REPO, capture_output=True, text=True, timeout=300,
        )
        if proc.returncode == 0 and Path(f"{tmp}/probe.exr").exists():
            return None
        output = (proc.stderr or proc.stdout).strip()[-600:]
        return f"the real renderer cannot render yet (exit {proc.returncode}): {output}"
