"""What the web dashboard needs beyond the job and worker API: a login session, a job's
error summary, the frames rendered last, and the page's own files (service/dashboard/)."""

from __future__ import annotations

import secrets
import time
from pathlib import Path as FsPath
from typing import Annotated

from fastapi import APIRouter, Depends, Path, Query, Request, Response
from fastapi.responses import FileResponse, HTMLResponse

from tessera.farm.errors import NotFoundError
from tessera.farm.job.spec import FRAME_MAX, FRAME_MIN
from tessera.farm.manager.error_summary import job_errors
from tessera.farm.manager.progress import jobs_progress
from tessera.farm.state_machine.jobs import archive_job
from tessera.farm.state_machine.tasks import retry_task
from tessera.farm.store import overview, queries
from tessera.farm.store.db import Token
from tessera.farm.store.tokens import authenticate, require_job_owner
from tessera.service import auth, session_cookie
from tessera.service.models import (
    ErrorGroupOut,
    JobOut,
    RecentOutputOut,
    SessionIn,
    SessionOut,
    TaskOut,
    errors,
)

router = APIRouter(responses=errors(401, 403, 404, 422))
Submitter = Annotated[Token, Depends(auth.submitter)]
PAGE = FsPath(__file__).resolve().parents[1] / "dashboard"
ASSETS = {"dashboard.js": "text/javascript", "dashboard.css": "text/css"}
SESSION_MAX_AGE = 12 * 3600  # seconds; never beyond the token's own expiry


@router.post("/api/v1/session", response_model=SessionOut, tags=["session"])
def login(request: Request, response: Response, body: SessionIn) -> SessionOut:
    """Exchange a token for the dashboard's session: an HttpOnly, SameSite=Strict cookie
    that the page's script cannot read, and a CSRF cookie whose value every change made
    with the session must repeat in the `X-CSRF-Token` header. Worker tokens are refused."""
    with request.app.state.store.session() as session:
        token = authenticate(session, body.token)
    auth.require(token, auth.Role.submitter)
    max_age = SESSION_MAX_AGE
    if token.expires_at is not None:
        max_age = max(1, min(max_age, int(token.expires_at - time.time())))
    csrf = secrets.token_urlsafe(24)
    secure = request.url.scheme == "https"
    response.set_cookie(session_cookie.SESSION_COOKIE, body.token, max_age=max_age, httponly=True, samesite="strict",
                        secure=secure, path="/")
    response.set_cookie(session_cookie.CSRF_COOKIE, csrf, max_age=max_age, httponly=False, samesite="strict",
                        secure=secure, path="/")
    return SessionOut(name=token.name, role=token.role, expires_at=token.expires_at, csrf_token=csrf)


@router.get("/api/v1/session", response_model=SessionOut, tags=["session"])
def current_session(request: Request, token: Submitter) -> SessionOut:
    """Who the session (or bearer token) is; the page asks this when it loads."""
    return SessionOut(name=token.name, role=token.role, expires_at=token.expires_at,
                      csrf_token=request.cookies.get(session_cookie.CSRF_COOKIE, ""))


@router.delete("/api/v1/session", status_code=204, tags=["session"])
def logout(request: Request) -> Response:
    """End the session: both cookies are cleared (the token itself stays valid). With the
    session cookie it needs the CSRF header too: another site cannot sign a user out."""
    if request.cookies.get(session_cookie.SESSION_COOKIE):
        session_cookie.check_csrf(request)
    response = Response(status_code=204)
    response.delete_cookie(session_cookie.SESSION_COOKIE, path="/", httponly=True, samesite="strict")
    response.delete_cookie(session_cookie.CSRF_COOKIE, path="/", samesite="strict")
    return response


@router.get("/api/v1/jobs/{job_id}/errors", response_model=list[ErrorGroupOut], tags=["jobs"])
def job_error_summary(request: Request, job_id: str, _token: Submitter,
                      limit: Annotated[int, Query(ge=1, le=500)] = 50) -> list[ErrorGroupOut]:
    """The job's failed attempts grouped by reason and message, most frequent first."""
    with request.app.state.store.session() as session:
        queries.get_job(session, job_id)
        groups = job_errors(session, job_id, limit)
    return [ErrorGroupOut(reason=g.reason, message=g.message, count=g.count, tasks=len(g.tasks),
                          workers=sorted(g.workers), last_at=g.last_at, last_task_id=g.last_task_id)
            for g in groups]


@router.post("/api/v1/jobs/{job_id}/frames/{frame}/retry", response_model=TaskOut, tags=["jobs"],
             responses=errors(409))
def retry_frame(request: Request, job_id: str, frame: Annotated[int, Path(ge=FRAME_MIN, le=FRAME_MAX)],
                token: Submitter) -> TaskOut:
    """Render a frame again: requeue the task that rendered it (a tile or pass brings its
    whole frame, which is assembled anew; a chunk of frames is requeued whole)."""
    with request.app.state.store.session() as session:
        require_job_owner(session, token, job_id)
        task = retry_task(session, overview.task_of_frame(session, job_id, frame).id)
        out = TaskOut.of(task)
    request.app.state.work.notify()
    return out


@router.post("/api/v1/jobs/{job_id}/archive", response_model=JobOut, tags=["jobs"], responses=errors(409))
def archive(request: Request, job_id: str, token: Submitter) -> JobOut:
    """Archive a finished job: kept whole, but left out of job lists unless asked for."""
    return _archive(request, job_id, token, True)


@router.post("/api/v1/jobs/{job_id}/unarchive", response_model=JobOut, tags=["jobs"], responses=errors(409))
def unarchive(request: Request, job_id: str, token: Submitter) -> JobOut:
    return _archive(request, job_id, token, False)


def _archive(request: Request, job_id: str, token: Token, archived: bool) -> JobOut:
    with request.app.state.store.session() as session:
        require_job_owner(session, token, job_id)
        job = archive_job(session, job_id, archived)
        return JobOut.of(job, jobs_progress(session, [job])[job.id], overview.job_links(session, [job.id])[job.id])


@router.get("/api/v1/outputs/recent", response_model=list[RecentOutputOut], tags=["jobs"])
def recent_outputs(request: Request, _token: Submitter,
                   limit: Annotated[int, Query(ge=1, le=200)] = 24) -> list[RecentOutputOut]:
    """The frames finished last over the whole farm, newest first (the "last rendered" view)."""
    with request.app.state.store.session() as session:
        return [RecentOutputOut(id=o.id, job_id=o.job_id, job_name=name, frame=o.frame, name=o.name,
                                created_at=o.created_at) for o, name in overview.recent_outputs(session, limit)]


@router.get("/", response_class=HTMLResponse, include_in_schema=False)
def dashboard() -> HTMLResponse:
    return HTMLResponse((PAGE / "index.html").read_text(), headers=_PAGE_HEADERS)


@router.get("/dashboard/{asset}", include_in_schema=False)
def dashboard_asset(asset: str) -> FileResponse:
    if asset not in ASSETS:
        raise NotFoundError(f"no dashboard file {asset!r}")
    return FileResponse(PAGE / asset, media_type=ASSETS[asset], headers=_PAGE_HEADERS)


# The page runs only its own script and styles, and is never framed (clickjacking).
_PAGE_HEADERS = {"Content-Security-Policy": "default-src 'self'; img-src 'self' blob:; frame-ancestors 'none'",
                 "X-Frame-Options": "DENY", "Cache-Control": "no-cache"}
