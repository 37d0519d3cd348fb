"""The dashboard's session: a cookie that stands in for the bearer token (service/auth.py
reads it when a request has no `Authorization` header; service/routes/dashboard.py sets
it at sign-in).

A request authenticated by the cookie that changes anything (any method but GET, HEAD,
OPTIONS) must also carry the `X-CSRF-Token` header equal to the `tessera_csrf` cookie
(double submit): another site can make the browser send the cookies, but it cannot read
them to set the header. The cookies are also `SameSite=Strict`. A bearer token needs no
such check: a browser never adds one by itself.
"""

from __future__ import annotations

import hmac

from fastapi import Request
from fastapi.security import APIKeyCookie

from tessera.farm.errors import ForbiddenError

SESSION_COOKIE = "tessera_session"
CSRF_COOKIE = "tessera_csrf"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})

scheme = APIKeyCookie(name=SESSION_COOKIE, auto_error=False,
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


def secret(request: Request, bearer: str | None, cookie: str | None) -> str | None:
    """The token secret a request authenticates with: its bearer token, else the session
    cookie's (CSRF-checked)."""
    if bearer is None and cookie:
        check_csrf(request)
        return cookie
    return bearer
