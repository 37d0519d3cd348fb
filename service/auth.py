"""Bearer-token authentication as a FastAPI dependency (or the dashboard's session
cookie in its place: service/session_cookie.py), with a short-lived cache.

Every worker request (1,000 workers heartbeating every 5 s are 200 a second) used to open
a database session of its own for its token, in a threadpool hop ahead of the endpoint's
own: about a third of a heartbeat's CPU in the service. Verified tokens are now kept in
this process for `TOKEN_CACHE_SECONDS` by the secret's digest, so a heartbeat's token
check is a dictionary lookup on the event loop. Any token row this process inserts,
updates or deletes (create, rotate, revoke) empties the cache at once; a revocation or
rotation made by another replica of the farm takes effect here within
`TOKEN_CACHE_SECONDS` (docs/security.md). Expiry is checked at every request.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Awaitable, Callable

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import event
from starlette.concurrency import run_in_threadpool

from tessera.farm.errors import UnauthorizedError
from tessera.farm.store.db import Store, Token
from tessera.farm.store.tokens import Role, authenticate, digest, require
from tessera.service import session_cookie

# auto_error=False: a missing token reaches `authenticate`, which raises the farm's
# UnauthorizedError, so every auth failure has the same body and status.
_bearer = HTTPBearer(auto_error=False, description="Authorization: Bearer <token>")

TOKEN_CACHE_SECONDS = 10.0
_MAX_CACHED = 100_000  # distinct secrets; past it the cache starts afresh


class TokenCache:
    """Verified tokens by (store, digest of the secret) -> (token, when verified)."""

    def __init__(self) -> None:
        self._entries: dict[tuple[int, str], tuple[Token, float]] = {}
        self._lock = threading.Lock()
        self.generation = 0  # moves at every clear: a check begun before it is not kept

    def get(self, store: Store, key: str, now: float) -> Token | None:
        entry = self._entries.get((id(store), key))
        if entry is None or now - entry[1] > TOKEN_CACHE_SECONDS:
            return None
        return entry[0]

    def put(self, store: Store, key: str, token: Token, now: float, generation: int) -> None:
        with self._lock:
            if generation != self.generation:  # a token changed while this one was checked
                return
            if len(self._entries) >= _MAX_CACHED:
                self._entries.clear()
            self._entries[(id(store), key)] = (token, now)

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
            self.generation += 1


cache = TokenCache()


@event.listens_for(Token, "after_insert")
@event.listens_for(Token, "after_update")
@event.listens_for(Token, "after_delete")
def _token_changed(*_args: object) -> None:
    cache.clear()  # a rotation or a revocation in this process holds at once


def _verify(store: Store, secret: str | None) -> Token:
    with store.session() as session:
        return authenticate(session, secret)


def role(*roles: Role) -> Callable[..., Awaitable[Token]]:
    """Dependency: the caller's token, whose role must grant one of `roles`
    (farm/store/tokens.py GRANTS: admin passes all, a wrangler passes as a submitter)."""

    async def dependency(request: Request,
                         credentials: HTTPAuthorizationCredentials | None = Depends(_bearer),
                         cookie: str | None = Depends(session_cookie.scheme)) -> Token:
        secret = session_cookie.secret(request, credentials.credentials if credentials else None, cookie)
        store: Store = request.app.state.store
        now = time.time()
        key = digest(secret) if secret else ""
        token = cache.get(store, key, now) if secret else None
        if token is None:
            generation = cache.generation
            token = await run_in_threadpool(_verify, store, secret)
            cache.put(store, key, token, now, generation)
        elif not token.live(now):
            raise UnauthorizedError("expired token: ask for a new one or rotate it before it expires")
        require(token, *roles)
        return token

    return dependency


any_token = role(*Role)  # any live token
submitter = role(Role.submitter)  # wranglers and admins too
wrangler = role(Role.wrangler)  # admins too
worker = role(Role.worker)
admin = role(Role.admin)
