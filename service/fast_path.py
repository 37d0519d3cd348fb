"""The heartbeat's fast path: the common heartbeat answered ahead of FastAPI.

A heartbeat is most of a farm's requests (1,000 workers at a 5 s interval send 200 a
second), and through FastAPI most of its CPU was the framework's: the middleware stack,
routing, dependency solving, pydantic validation, a threadpool hop, the response model.
This ASGI middleware answers the heartbeat that is well-formed and ordinary, and passes
every other request, and every heartbeat it is not sure of, to the application
unchanged (its body replayed), so the route in service/routes/workers.py stays the
definition: the OpenAPI document, every error status and body, the token and cookie
checks, the host report, whatever the quick renewal does not settle.

Taken here only when all of these hold, else the route answers:
- `POST /api/v1/workers/{id}/tasks/{id}/heartbeat`, hex ids, no query, a JSON body of at
  most FAST_BODY_LIMIT bytes holding only `lease_id` (a lease id's form), `progress` (a
  number in [0, 1] or null) and `log` (strings);
- `Authorization: Bearer` with a token the auth cache verified less than
  TOKEN_CACHE_SECONDS ago (service/auth.py), live, of a role that may act as a worker;
- farm/manager/heartbeats.py renews the lease (then the answer is the route's: 200 and
  the new expiry, once committed).
"""

from __future__ import annotations

import asyncio
import json
import re
import time
from typing import Any

from tessera.farm.errors import ForbiddenError
from tessera.farm.manager.config import FarmConfig
from tessera.farm.manager.heartbeats import Beat, HeartbeatWriter
from tessera.farm.store.db import Store
from tessera.farm.store.tokens import Role, digest, require
from tessera.service import auth

HEARTBEAT = re.compile(r"/api/v1/workers/([0-9a-f]{1,32})/tasks/([0-9a-f]{1,32})/heartbeat")
LEASE_ID = re.compile(r"[0-9a-f]{1,32}")
FAST_BODY_LIMIT = 256 * 1024  # a heartbeat with a log chunk (dispatch.MAX_LOG_CHUNK) fits
_FIELDS = frozenset({"lease_id", "progress", "log"})


class AsyncHeartbeats:
    """The heartbeat writer seen from the event loop: submit a beat, await its answer."""

    def __init__(self, store: Store, config: FarmConfig) -> None:
        self._store, self._config = store, config
        self.writer: HeartbeatWriter | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self.writer = HeartbeatWriter(self._store, self._config, self._deliver)
        self.writer.start()

    def stop(self) -> None:
        if self.writer is not None:
            self.writer.stop()
            self.writer = None

    @property
    def running(self) -> bool:
        return self.writer is not None and self.writer.running

    def _deliver(self, batch: list[Beat]) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(_answer, batch)  # one wake-up of the loop per batch

    async def renew(self, beat: Beat) -> float | None:
        assert self.writer is not None and self._loop is not None
        beat.waiter = self._loop.create_future()
        self.writer.submit(beat)
        return await beat.waiter


def _answer(batch: list[Beat]) -> None:
    for beat in batch:
        if not beat.waiter.done():  # a client gone away cancelled its wait
            beat.waiter.set_result(beat.expires)


def _header(scope: dict[str, Any], name: bytes) -> bytes | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return value
    return None


def _beat(scope: dict[str, Any], worker_id: str, task_id: str, body: bytes) -> Beat | None:
    """The heartbeat this request is, if the fast path may take it."""
    if _header(scope, b"content-type") != b"application/json" or _header(scope, b"cookie") is not None:
        return None
    authorization = _header(scope, b"authorization")
    if authorization is None or not authorization.startswith(b"Bearer "):
        return None
    token = auth.cache.get(scope["app"].state.store, digest(authorization[7:].decode("latin-1")), time.time())
    if token is None or not token.live(time.time()):
        return None
    try:
        require(token, Role.worker)
        data = json.loads(body)
    except (ForbiddenError, ValueError):
        return None
    if type(data) is not dict or not data.keys() <= _FIELDS:
        return None
    lease_id, progress, lines = data.get("lease_id"), data.get("progress"), data.get("log", [])
    if type(lease_id) is not str or not LEASE_ID.fullmatch(lease_id):
        return None
    if progress is not None and not (type(progress) in (int, float) and 0.0 <= progress <= 1.0):
        return None
    if type(lines) is not list or len(lines) > 10_000 or any(type(line) is not str for line in lines):
        return None
    return Beat(worker_id=worker_id, token_id=token.id, task_id=task_id, lease_id=lease_id,
                progress=None if progress is None else float(progress), log=lines)


class HeartbeatFastPath:
    """ASGI middleware (see the module's doc)."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        match = None
        if scope["type"] == "http" and scope["method"] == "POST" and not scope.get("query_string"):
            match = HEARTBEAT.fullmatch(scope["path"])
        heartbeats: AsyncHeartbeats | None = getattr(scope["app"].state, "heartbeats", None) if match else None
        if match is None or heartbeats is None or not heartbeats.running:
            await self.app(scope, receive, send)
            return
        messages, body = [], b""
        while True:
            message = await receive()
            messages.append(message)
            if message["type"] != "http.request":
                break
            body += message.get("body", b"")
            if len(body) > FAST_BODY_LIMIT or not message.get("more_body", False):
                break
        beat = None
        if messages[-1]["type"] == "http.request" and not messages[-1].get("more_body", False):
            beat = _beat(scope, match[1], match[2], body)
        expires = await heartbeats.renew(beat) if beat is not None else None
        if expires is None:
            await self.app(scope, _replay(messages, receive), send)
            return
        answer = json.dumps({"lease_expires_at": expires}).encode()
        await send({"type": "http.response.start", "status": 200,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(answer)).encode())]})
        await send({"type": "http.response.body", "body": answer})


def _replay(messages: list[dict[str, Any]], receive: Any) -> Any:
    """`receive` for the application: the messages read here, then the rest."""
    pending = list(messages)

    async def replayed() -> dict[str, Any]:
        return pending.pop(0) if pending else await receive()

    return replayed
