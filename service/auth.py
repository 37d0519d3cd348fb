"""Bearer-token authentication as a FastAPI dependency."""

from __future__ import annotations

from collections.abc import Callable

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from tessera.farm.store.db import Token
from tessera.farm.store.tokens import Role, authenticate, require

# auto_error=False: a missing token reaches `authenticate`, which raises the farm's
# UnauthorizedError, so every auth failure has the same body and status.
_bearer = HTTPBearer(auto_error=False, description="Authorization: Bearer <token>")


def role(*roles: Role) -> Callable[..., Token]:
    """Dependency: the caller's token, which must carry one of `roles` (admin passes all)."""

    def dependency(request: Request, credentials: HTTPAuthorizationCredentials | None = Depends(_bearer)) -> Token:
        with request.app.state.store.session() as session:
            token = authenticate(session, credentials.credentials if credentials else None)
        require(token, *roles)
        return token

    return dependency


submitter = role(Role.submitter)
worker = role(Role.worker)
admin = role(Role.admin)
