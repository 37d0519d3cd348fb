"""Request URLs the service refuses before routing: a NUL in the path or the query.

No id, name or path has one, and PostgreSQL cannot compare a text column with a string
that holds one (the query fails, which was a 500); so the request is a 422 with the
service's error body, like any other malformed input.
"""

from __future__ import annotations

import json
from typing import Any


class RefuseNul:
    """ASGI middleware: 422 for a NUL (raw or %00) in the request's path or query."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] == "http":
            query = scope.get("query_string", b"").lower()
            if "\x00" in scope.get("path", "") or b"%00" in query or b"\x00" in query \
                    or b"%00" in scope.get("raw_path", b"").lower():
                body = json.dumps({"error": "ValidationError", "message": "invalid request: the URL contains a "
                                   "NUL character", "detail": [{"field": "url", "message": "NUL character"}]}).encode()
                await send({"type": "http.response.start", "status": 422,
                            "headers": [(b"content-type", b"application/json"),
                                        (b"content-length", str(len(body)).encode())]})
                await send({"type": "http.response.body", "body": body})
                return
        await self.app(scope, receive, send)
