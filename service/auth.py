"""Authentication as a FastAPI dependency: a bearer token, or the dashboard's session
cookie (service/session.py).

A request authenticated by the cookie that changes anything (any method but GET, HEAD,
OPTIONS) must also carry the `X-CSRF-Token` header equal to the `tessera_csrf` cookie
(double submit): another site can make the browser send the cookies, but it cannot read
them to set the header. The cookies are also `SameSite=Strict`. A bearer token needs no
such check: a browser never adds one by itself.
"""

from __future__ import annotations

import hmac
from collections.abc import Callable

from fastapi import Depends, Request
from fastapi.security import APIKeyCookie, HTTPAuthorizationCredentials, HTTPBearer

from tessera.farm.errors import ForbiddenError
from tessera.farm.store.db import Token
from tessera.farm.store.tokens import Role, authenticate, require

SESSION_COOKIE = "tessera_session"
CSRF_COOKIE = "tessera_csrf"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})

# auto_error=False: a missing token reaches `authenticate`, which raises the farm's
# UnauthorizedError, so every auth failure has the same body and status.
_bearer = HTTPBearer(auto_error=False, description="Authorization: Bearer <token>")
_cookie = APIKeyCookie(name=SESSION_COOKIE, auto_error=False,
                       description="the dashboard's session (POST /api/v1/session); changes also need the "
                                   "X-CSRF-Token header equal to the tessera_csrf cookie")


def check_csrf(request: Request) -> None:
    """403 unless a cookie-authenticated change carries the CSRF cookie's value."""
    if request.method in SAFE_METHODS:
        return
    cookie = request.cookies.get(CSRF_COOKIE, "")
    header = request.headers.get(CSRF_HEADER, "")
    if not cookie or not hmac.compare_digest(cookie, header):
        raise ForbiddenError(f"a change made with the session cookie needs the {CSRF_HEADER} header "
                             f"(the {CSRF_COOKIE} cookie's value)")


def role(*roles: Role) -> Callable[..., Token]:
    """Dependency: the caller's token, whose role must grant one of `roles`
    (farm/store/tokens.py GRANTS: admin passes all, a wrangler passes as a submitter)."""

    def dependency(request: Request, credentials: HTTPAuthorizationCredentials | None = Depends(_bearer),
                   session_cookie: str | None = Depends(_cookie)) -> Token:
        secret = credentials.credentials if credentials else None
        if secret is None and session_cookie:
            check_csrf(request)
            secret = session_cookie
        with request.app.state.store.session() as session:
            token = authenticate(session, secret)
        require(token, *roles)
        return token

    return dependency


any_token = role(*Role)  # any live token
submitter = role(Role.submitter)  # wranglers and admins too
wrangler = role(Role.wrangler)  # admins too
worker = role(Role.worker)
admin = role(Role.admin)
