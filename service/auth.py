"""Bearer-token authentication as a FastAPI dependency (or the dashboard's session
cookie in its place: service/session_cookie.py)."""

from __future__ import annotations

from collections.abc import Callable

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from tessera.farm.store.db import Token
from tessera.farm.store.tokens import Role, authenticate, require
from tessera.service import session_cookie

# auto_error=False: a missing token reaches `authenticate`, which raises the farm's
# UnauthorizedError, so every auth failure has the same body and status.
_bearer = HTTPBearer(auto_error=False, description="Authorization: Bearer <token>")


def role(*roles: Role) -> Callable[..., Token]:
    """Dependency: the caller's token, whose role must grant one of `roles`
    (farm/store/tokens.py GRANTS: admin passes all, a wrangler passes as a submitter)."""

    def dependency(request: Request, credentials: HTTPAuthorizationCredentials | None = Depends(_bearer),
                   cookie: str | None = Depends(session_cookie.scheme)) -> Token:
        secret = session_cookie.secret(request, credentials.credentials if credentials else None, cookie)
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
