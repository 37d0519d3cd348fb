"""Bearer tokens with roles, stored hashed; who may act on which job.

A token is 32 random bytes (256 bits); the database keeps only its sha256. A slow
password hash adds nothing for secrets of that entropy (nobody can brute-force 2**256),
and a plain digest lets the lookup be an indexed equality on `digest`.

A token may expire (`expires_at`) and its secret may be rotated: the row (its id, name
and role) stays, a new secret replaces the old one, which stops working at once. A job
belongs to the name of the token that submitted it (`Job.submitted_by`), so a rotated
token keeps its jobs; give every person and machine a name of its own.
"""

from __future__ import annotations

import hashlib
import secrets
import time
from enum import Enum

from sqlalchemy import select
from sqlalchemy.orm import Session

from tessera.farm.errors import ForbiddenError, InvalidTransitionError, NotFoundError, UnauthorizedError
from tessera.farm.store.db import Job, Token

PREFIX = "tsr_"
SERVE_ADMIN = "serve-admin"  # the admin token `tessera serve` keeps (reused or rotated, never piled up)


class Role(str, Enum):
    submitter = "submitter"  # submit jobs and control its own; read everything
    wrangler = "wrangler"  # a submitter that may control every job, and drain workers
    worker = "worker"  # the worker endpoints and bundle downloads only
    admin = "admin"  # everything, including tokens


# What each role may act as.
GRANTS: dict[str, frozenset[str]] = {
    Role.submitter.value: frozenset({Role.submitter.value}),
    Role.wrangler.value: frozenset({Role.wrangler.value, Role.submitter.value}),
    Role.worker.value: frozenset({Role.worker.value}),
    Role.admin.value: frozenset(r.value for r in Role),
}


def digest(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def _new_secret() -> str:
    return PREFIX + secrets.token_urlsafe(32)


def create_token(session: Session, name: str, role: Role, *, expires_in: float | None = None) -> tuple[Token, str]:
    """A new token; the secret is returned once and never stored. `expires_in` seconds
    from now it stops working (None: never)."""
    secret = _new_secret()
    now = time.time()
    token = Token(id=secrets.token_hex(8), name=name, role=Role(role).value, digest=digest(secret),
                  created_at=now, revoked_at=None, expires_at=now + expires_in if expires_in else None)
    session.add(token)
    session.flush()
    return token, secret


def authenticate(session: Session, secret: str | None) -> Token:
    if not secret:
        raise UnauthorizedError("missing bearer token (Authorization: Bearer <token>)")
    token = session.scalars(select(Token).where(Token.digest == digest(secret))).one_or_none()
    if token is None or token.revoked_at is not None:
        raise UnauthorizedError("unknown or revoked token")
    if not token.live(time.time()):
        raise UnauthorizedError("expired token: ask for a new one or rotate it before it expires")
    return token


def require(token: Token, *roles: Role) -> None:
    granted = GRANTS.get(token.role, frozenset())
    if any(Role(r).value in granted for r in roles):
        return
    raise ForbiddenError(f"a {token.role} token may not do this (needs {' or '.join(r.value for r in roles)})")


def may_control_any_job(token: Token) -> bool:
    return Role.wrangler.value in GRANTS.get(token.role, frozenset())


def require_job_owner(session: Session, token: Token, job_id: str) -> None:
    """A submitter may change (pause, resume, cancel, retry, re-prioritise, delete) only
    the jobs it submitted; a wrangler or an admin may change any. An unknown job is left
    to the transition's own NotFoundError."""
    if may_control_any_job(token):
        return
    job = session.get(Job, job_id)
    if job is not None and job.submitted_by != token.name:
        raise ForbiddenError(f"job {job_id} belongs to {job.submitted_by!r}: a submitter may change only its own "
                             "jobs (a wrangler or an admin may change any)")


def rotate_token(session: Session, token_id: str, *, by: Token, expires_in: float | None = None) -> tuple[Token, str]:
    """A new secret for a token (the old one stops working now); an admin may rotate any
    token, any other token only itself. The new secret lives `expires_in` seconds, or as
    long as the token's previous secret was given (a token that never expired still
    does not)."""
    token = session.get(Token, token_id)
    if token is None:
        raise NotFoundError(f"no token {token_id!r}")
    if by.role != Role.admin.value and token.id != by.id:
        raise ForbiddenError("a token may rotate only itself (an admin may rotate any)")
    if token.revoked_at is not None:
        raise InvalidTransitionError(f"token {token_id} is revoked; create a new one")
    now = time.time()
    if expires_in is None and token.expires_at is not None:
        expires_in = token.expires_at - (token.rotated_at or token.created_at)
    secret = _new_secret()
    token.digest = digest(secret)
    token.rotated_at = now
    token.expires_at = now + expires_in if expires_in else None
    session.flush()
    return token, secret


def live_admins(session: Session, now: float | None = None) -> list[Token]:
    now = time.time() if now is None else now
    rows = session.scalars(select(Token).where(Token.role == Role.admin.value, Token.revoked_at.is_(None)))
    return [t for t in rows if t.live(now)]


def revoke_token(session: Session, token_id: str, *, allow_last_admin: bool = False) -> Token:
    """Revoke a token. The farm's last live admin token is refused (409): nobody could
    make or revoke tokens any more. Create another admin token first."""
    token = session.get(Token, token_id, with_for_update=True)
    if token is None:
        raise NotFoundError(f"no token {token_id!r}")
    if (not allow_last_admin and token.revoked_at is None and token.role == Role.admin.value
            and [t.id for t in live_admins(session)] == [token.id]):
        raise InvalidTransitionError(f"token {token_id} is the last admin token: create another admin token "
                                     "before revoking it")
    token.revoked_at = token.revoked_at or time.time()
    return token


def serve_admin_token(session: Session, known_secret: str | None) -> tuple[str, str]:
    """The admin token `tessera serve` starts with: (secret, "reused" | "rotated" |
    "created"). A secret from its token file that is still a live admin token is reused;
    otherwise the serve-admin token is rotated (its previous secret stops working), or
    made the first time. One such token per database, however often the server starts."""
    if known_secret:
        row = session.scalars(select(Token).where(Token.digest == digest(known_secret))).one_or_none()
        if row is not None and row.role == Role.admin.value and row.live(time.time()):
            return known_secret, "reused"
    rows = session.scalars(select(Token).where(Token.name == SERVE_ADMIN, Token.role == Role.admin.value,
                                               Token.revoked_at.is_(None))).all()
    if rows:
        keep = rows[0]
        _token, secret = rotate_token(session, keep.id, by=keep)
        return secret, "rotated"
    _token, secret = create_token(session, SERVE_ADMIN, Role.admin)
    return secret, "created"


LOCAL_POOL_PREFIX = "local-pool"


def local_pool_token(session: Session, name: str) -> tuple[Token, str]:
    """The worker token of `tessera serve`'s local pool called `name` (one per host and
    port), with a new secret: the previous pool's secret stops working, whether that
    serve stopped (its token was revoked) or was killed; the row stays, so the pool's
    workers stay the same workers (a worker is its name and token). Tokens of the older
    one-per-start kind (`local-pool-<pid>`), which a killed serve left live, are revoked."""
    now = time.time()
    for stale in session.scalars(select(Token).where(Token.name.like(f"{LOCAL_POOL_PREFIX}-%"),
                                                     Token.role == Role.worker.value, Token.revoked_at.is_(None))):
        stale.revoked_at = now
    row = session.scalars(select(Token).where(Token.name == name, Token.role == Role.worker.value)
                          .order_by(Token.created_at).limit(1).with_for_update()).one_or_none()
    if row is None:
        return create_token(session, name, Role.worker)
    secret = _new_secret()
    row.digest, row.revoked_at, row.rotated_at, row.expires_at = digest(secret), None, now, None
    session.flush()
    return row, secret
