"""Request body size limits, enforced on the bytes received (a missing or lying
Content-Length does not get past it)."""

from __future__ import annotations

import json
from typing import Any

from tessera.farm.errors import PayloadTooLargeError

JSON_LIMIT = 4 * 1024 * 1024  # job specs, heartbeats, templates


class BodyLimit:
    """ASGI middleware: large bodies only on upload routes, up to the configured limit."""

    def __init__(self, app: Any, *, upload_limit: int, json_limit: int = JSON_LIMIT) -> None:
        self.app = app
        self.upload_limit = upload_limit
        self.json_limit = json_limit

    def limit_for(self, path: str) -> int:
        if path.endswith("/jobs/upload") or path.endswith("/outputs") or path.endswith("/report"):
            return self.upload_limit
        return self.json_limit

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.limit_for(scope.get("path", ""))
        for name, value in scope.get("headers", []):
            if name == b"content-length" and value.isdigit() and int(value) > limit:
                await _reject(send, limit)
                return
        received = 0
        rejected = False

        async def limited_receive() -> dict[str, Any]:
            nonlocal received, rejected
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    rejected = True
                    raise PayloadTooLargeError(f"request body larger than {limit} bytes")
            return message

        started = False

        async def guarded_send(message: dict[str, Any]) -> None:
            # Past the limit, whatever the app answers instead (FastAPI turns an error
            # while it parses a form into a 400) is dropped for the 413 below: a chunked
            # upload has no Content-Length to refuse it by up front.
            nonlocal started
            if rejected and not started:
                return
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except PayloadTooLargeError:
            if not rejected:
                raise
        if rejected and not started:
            await _reject(send, limit)


async def _reject(send: Any, limit: int) -> None:
    body = json.dumps({"error": "PayloadTooLargeError", "message": f"request body larger than {limit} bytes"}).encode()
    await send({"type": "http.response.start", "status": 413,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})
