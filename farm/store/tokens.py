"""Bearer tokens with roles, stored hashed.

A token is 32 random bytes (256 bits); the database keeps only its sha256. A slow
password hash adds nothing for secrets of that entropy (nobody can brute-force 2**256),
and a plain digest lets the lookup be an indexed equality on `digest`.
"""

from __future__ import annotations

import hashlib
import secrets
import time
from enum import Enum

from sqlalchemy import select
from sqlalchemy.orm import Session

from tessera.farm.errors import ForbiddenError, NotFoundError, UnauthorizedError
from tessera.farm.store.db import Token

PREFIX = "tsr_"


class Role(str, Enum):
    submitter = "submitter"  # submit and control jobs, read everything
    worker = "worker"  # the worker endpoints and bundle downloads only
    admin = "admin"  # everything, including tokens


def digest(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def create_token(session: Session, name: str, role: Role) -> tuple[Token, str]:
    """A new token; the secret is returned once and never stored."""
    secret = PREFIX + secrets.token_urlsafe(32)
    token = Token(id=secrets.token_hex(8), name=name, role=Role(role).value, digest=digest(secret),
                  created_at=time.time(), revoked_at=None)
    session.add(token)
    session.flush()
    return token, secret


def authenticate(session: Session, secret: str | None) -> Token:
    if not secret:
        raise UnauthorizedError("missing bearer token (Authorization: Bearer <token>)")
    token = session.scalars(select(Token).where(Token.digest == digest(secret))).one_or_none()
    if token is None or token.revoked_at is not None:
        raise UnauthorizedError("unknown or revoked token")
    return token


def require(token: Token, *roles: Role) -> None:
    if token.role == Role.admin.value or token.role in {r.value for r in roles}:
        return
    raise ForbiddenError(f"a {token.role} token may not do this (needs {' or '.join(r.value for r in roles)})")


def revoke_token(session: Session, token_id: str) -> Token:
    token = session.get(Token, token_id)
    if token is None:
        raise NotFoundError(f"no token {token_id!r}")
    token.revoked_at = token.revoked_at or time.time()
    return token
