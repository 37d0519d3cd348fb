"""The one place farm errors become HTTP statuses."""

from __future__ import annotations

import logging
import re

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from tessera.farm import errors as e
from tessera.farm.manager.redact import redacted

log = logging.getLogger("tessera.service")

STATUS: list[tuple[type[e.FarmError], int]] = [
    (e.FrameRangeError, 422),
    (e.JobSpecError, 422),
    (e.LimitExceededError, 422),
    (e.NotFoundError, 404),
    (e.InvalidTransitionError, 409),
    (e.LeaseLostError, 409),
    (e.UnauthorizedError, 401),
    (e.ForbiddenError, 403),
    (e.BundleError, 422),
    (e.AssetOutsideRootsError, 422),
    (e.PayloadTooLargeError, 413),
    (e.OutputPathError, 422),
    (e.AssemblyError, 500),
]


def status_of(exc: e.FarmError) -> int:
    for kind, status in STATUS:
        if isinstance(exc, kind):
            return status
    return 400


def error_body(kind: str, message: str, detail: object | None = None) -> dict[str, object]:
    body: dict[str, object] = {"error": kind, "message": message}
    if detail is not None:
        body["detail"] = detail
    return body


def _methods_at(request: Request) -> set[str]:
    """The methods the OpenAPI document lists for the request's path; where a literal path
    and a template both match (`/jobs/upload`, `/jobs/{job_id}`), the literal one's."""
    app = request.app
    table = getattr(app.state, "allowed_methods", None)
    if table is None:
        table = sorted(((path.count("{"),
                         re.compile("^" + re.sub(r"\\{[^/]+?\\}", "[^/]+", re.escape(path)) + "$"),
                         {method.upper() for method in item})
                        for path, item in app.openapi().get("paths", {}).items()), key=lambda row: row[0])
        app.state.allowed_methods = table
    for _params, pattern, allowed in table:
        if pattern.match(request.url.path):
            return allowed
    return set()


def install(app: FastAPI) -> None:
    @app.exception_handler(e.FarmError)
    async def _farm_error(request: Request, exc: e.FarmError) -> JSONResponse:
        headers = {"WWW-Authenticate": "Bearer"} if isinstance(exc, e.UnauthorizedError) else None
        # No folder of the server in an answer: USD's parse errors, assembly and preview
        # errors name files under --data-dir (farm/manager/redact.py).
        clean = redacted(exc, request.app.state.config)
        return JSONResponse(error_body(type(exc).__name__, clean.message, clean.detail), status_code=status_of(exc),
                            headers=headers)

    @app.exception_handler(Exception)
    async def _internal_error(request: Request, exc: Exception) -> JSONResponse:
        # A bug: the traceback goes to the server's log, the client gets no detail of it.
        log.error("internal error on %s %s", request.method, request.url.path, exc_info=exc)
        return JSONResponse(error_body("InternalError", "internal error: the server's log has the details"),
                            status_code=500)
    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        # The router's own answers (no such route, method not allowed) in the same body.
        if exc.status_code == 400:  # a body FastAPI cannot decode (not UTF-8): malformed input, as documented
            return JSONResponse(error_body("ValidationError", f"invalid request: {exc.detail}",
                                           [{"field": "body", "message": str(exc.detail)}]), status_code=422)
        kind = {404: "NotFoundError", 405: "MethodNotAllowedError"}.get(exc.status_code, "HTTPError")
        headers = dict(exc.headers or {})
        if exc.status_code == 405:  # Starlette names only the first route of the path's methods
            headers["Allow"] = ", ".join(sorted(_methods_at(request)))
        return JSONResponse(error_body(kind, str(exc.detail)), status_code=exc.status_code, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(_request: Request, exc: RequestValidationError) -> JSONResponse:
        problems = []
        for err in exc.errors():
            where = ".".join(str(p) for p in err.get("loc", ()) if p != "body")
            problems.append({"field": where, "message": err.get("msg", "invalid")})
        summary = "; ".join(f"{p['field'] or 'body'}: {p['message']}" for p in problems[:5])
        return JSONResponse(error_body("ValidationError", f"invalid request: {summary}", problems), status_code=422)
