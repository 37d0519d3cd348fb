"""HTTP client of the farm API, used by the worker agent and the `submit`/`jobs` CLIs.

Error responses come back as the farm's own exception types (from the `error` field the
service puts in every error body), so callers handle LeaseLostError, not status codes.
"""

from __future__ import annotations

import json
import logging
import threading
from pathlib import Path
from typing import Any

import httpx

from tessera.farm import errors
from tessera.farm.worker.host_stats import HostStats

log = logging.getLogger("tessera.farm.client")

_BY_NAME: dict[str, type[errors.FarmError]] = {
    cls.__name__: cls for cls in vars(errors).values()
    if isinstance(cls, type) and issubclass(cls, errors.FarmError)
}
_BY_STATUS = {401: errors.UnauthorizedError, 403: errors.ForbiddenError, 404: errors.NotFoundError,
              409: errors.InvalidTransitionError, 413: errors.PayloadTooLargeError, 422: errors.JobSpecError}


class ApiError(errors.FarmError):
    """An error response the client has no specific type for."""

    def __init__(self, status: int, message: str, detail: object | None = None) -> None:
        super().__init__(message, detail=detail)
        self.status = status


class FarmClient:
    """`server` is a URL, or several replicas of one farm separated by commas (services
    on one PostgreSQL: any of them serves any request); `fail_over` moves to the next."""

    def __init__(self, server: str, token: str, *, timeout: float = 30.0) -> None:
        self.servers = [url.strip().rstrip("/") for url in server.split(",") if url.strip()] or [server]
        self.server = self.servers[0]
        self._switch = threading.Lock()
        self.http = httpx.Client(base_url=self.server, headers={"Authorization": f"Bearer {token}"},
                                 timeout=httpx.Timeout(timeout, connect=10.0))
        self.host_stats: HostStats | None = None  # made by a worker's first lease or heartbeat

    def fail_over(self, failed: str, reason: object = None) -> str | None:
        """Move on from `failed` (a replica that did not answer) to the next one, unless
        another thread did already; returns the replica now in use, or None if there is
        only one. Requests already under way finish where they are. The switch is logged
        here, once, whichever call (a lease, a heartbeat, a report) found the outage."""
        if len(self.servers) < 2:
            return None
        with self._switch:
            if self.server == failed:
                self.server = self.servers[(self.servers.index(failed) + 1) % len(self.servers)]
                self.http.base_url = httpx.URL(self.server)
                log.warning("server %s unavailable (%s); trying %s", failed, reason, self.server)
            return self.server

    def close(self) -> None:
        self.http.close()

    def __enter__(self) -> FarmClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check(self, response: httpx.Response) -> httpx.Response:
        if response.is_success:
            return response
        try:
            body = response.json()
        except (json.JSONDecodeError, ValueError):
            body = {"message": response.text or response.reason_phrase}
        message = str(body.get("message", response.reason_phrase))
        kind = _BY_NAME.get(str(body.get("error"))) or _BY_STATUS.get(response.status_code)
        if kind is None:
            raise ApiError(response.status_code, f"HTTP {response.status_code}: {message}", body.get("detail"))
        raise kind(message, detail=body.get("detail"))

    def get(self, path: str, **params: Any) -> Any:
        query = {k: v for k, v in params.items() if v is not None}
        return self._check(self.http.get(f"/api/v1{path}", params=query)).json()

    def post(self, path: str, body: Any = None, *, timeout: float | None = None, **params: Any) -> Any:
        extra = {"timeout": timeout} if timeout is not None else {}
        response = self._check(self.http.post(f"/api/v1{path}", json=body if body is not None else {},
                                              params={k: v for k, v in params.items() if v is not None}, **extra))
        return None if response.status_code == 204 or not response.content else response.json()

    def patch(self, path: str, body: Any) -> Any:
        return self._check(self.http.patch(f"/api/v1{path}", json=body)).json()

    def delete(self, path: str) -> Any:
        """None for 204 No Content, else the answer's JSON."""
        response = self._check(self.http.delete(f"/api/v1{path}"))
        return None if response.status_code == 204 or not response.content else response.json()

    # -- submitters ---------------------------------------------------------------------

    def job_tasks(self, job_id: str, page: int = 1000) -> list[dict[str, Any]]:
        """Every task of a job, a page at a time."""
        tasks: list[dict[str, Any]] = []
        while True:
            batch = self.get(f"/jobs/{job_id}/tasks", limit=page, offset=len(tasks))
            tasks += batch
            if len(batch) < page:
                return tasks

    def submit(self, spec: dict[str, Any]) -> dict[str, Any]:
        return self.post("/jobs", spec)

    def submit_upload(self, spec: dict[str, Any], path: Path) -> dict[str, Any]:
        with open(path, "rb") as f:
            response = self.http.post("/api/v1/jobs/upload", data={"spec": json.dumps(spec)},
                                      files={"file": (path.name, f, "application/octet-stream")}, timeout=None)
        return self._check(response).json()

    def download(self, path: str, target: Path) -> Path:
        with self.http.stream("GET", f"/api/v1{path}", timeout=None) as response:
            if not response.is_success:
                response.read()
                self._check(response)
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_name(target.name + ".partial")
            with open(tmp, "wb") as out:
                for chunk in response.iter_bytes(1 << 20):
                    out.write(chunk)
            tmp.replace(target)
        return target

    # -- workers ------------------------------------------------------------------------

    def register(self, name: str, hostname: str, pools: list[str], tags: list[str]) -> dict[str, Any]:
        return self.post("/workers/register", {"name": name, "hostname": hostname, "pools": pools, "tags": tags})

    def _with_host(self, body: dict[str, Any]) -> dict[str, Any]:
        """The machine's CPU and memory ride along when a report is due (every 30 s)."""
        if self.host_stats is None:
            self.host_stats = HostStats()
        host = self.host_stats.due()
        return {**body, "host": host} if host else body

    def lease(self, worker_id: str, warm_job_id: str | None, wait: float = 0.0) -> dict[str, Any] | None:
        return self.post(f"/workers/{worker_id}/lease", self._with_host({"warm_job_id": warm_job_id}),
                         wait=wait or None, timeout=wait + 30.0)

    def heartbeat(self, worker_id: str, task_id: str, lease_id: str, progress: float | None, log: list[str],
                  timeout: float | None = None) -> dict[str, Any]:
        return self.post(f"/workers/{worker_id}/tasks/{task_id}/heartbeat",
                         self._with_host({"lease_id": lease_id, "progress": progress, "log": log}), timeout=timeout)

    def upload_output(self, worker_id: str, task_id: str, lease_id: str, frame: int, product: int,
                      name: str | None, path: Path) -> dict[str, Any]:
        with open(path, "rb") as f:
            response = self.http.put(f"/api/v1/workers/{worker_id}/tasks/{task_id}/outputs",
                                     params={"lease_id": lease_id, "frame": frame, "product": product,
                                             **({"name": name} if name else {})},
                                     content=f, headers={"Content-Type": "application/octet-stream"}, timeout=None)
        return self._check(response).json()

    def shared_output(self, worker_id: str, task_id: str, lease_id: str, frame: int, product: int,
                      name: str | None, size: int, sha256: str) -> Any:
        return self.post(f"/workers/{worker_id}/tasks/{task_id}/shared-outputs",
                         {"lease_id": lease_id, "frame": frame, "product": product, "name": name,
                          "size": size, "sha256": sha256})

    def tile_costs(self, worker_id: str, task_id: str, lease_id: str, frame: int, costs: list[float]) -> Any:
        return self.post(f"/workers/{worker_id}/tasks/{task_id}/tile-costs",
                         {"lease_id": lease_id, "frame": frame, "costs": costs})

    def complete(self, worker_id: str, task_id: str, lease_id: str, render_seconds: float, log: list[str],
                 lease_next: bool = False, warm_job_id: str | None = None) -> Any:
        return self.post(f"/workers/{worker_id}/tasks/{task_id}/complete",
                         {"lease_id": lease_id, "render_seconds": render_seconds, "log": log,
                          "lease_next": lease_next, "warm_job_id": warm_job_id})

    def report(self, worker_id: str, task_id: str, lease_id: str, render_seconds: float, log: list[str],
               outputs: list[tuple[int, int, str | None, Path]]) -> Any:
        """Upload a task's outputs and complete it in one request."""
        body = {"lease_id": lease_id, "render_seconds": render_seconds, "log": log,
                "outputs": [{"frame": f, "product": p, "name": n} for f, p, n, _ in outputs]}
        opened = [open(path, "rb") for *_, path in outputs]
        try:
            response = self.http.post(
                f"/api/v1/workers/{worker_id}/tasks/{task_id}/report", data={"report": json.dumps(body)},
                files=[("output", (path.name, f, "application/octet-stream"))
                       for (*_, path), f in zip(outputs, opened, strict=True)],
                timeout=None)
        finally:
            for f in opened:
                f.close()
        return self._check(response).json()

    def fail(self, worker_id: str, task_id: str, lease_id: str, reason: str, message: str, log: list[str]) -> Any:
        return self.post(f"/workers/{worker_id}/tasks/{task_id}/fail",
                         {"lease_id": lease_id, "reason": reason, "message": message, "log": log})

    def release(self, worker_id: str, task_id: str, lease_id: str, log: list[str]) -> Any:
        return self.post(f"/workers/{worker_id}/tasks/{task_id}/release", {"lease_id": lease_id, "log": log})

    def sign_off(self, worker_id: str) -> None:
        self.post(f"/workers/{worker_id}/sign-off")
