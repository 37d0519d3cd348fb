"""Several `tessera serve` replicas on one PostgreSQL: who does what, by advisory locks.

- `exclusive`: one replica at a time through a transaction (the schema migration, the
  start-up's tokens); the lock is a transaction-level advisory lock, let go at commit.
- `Leadership`: a duty that must run in one replica at a time (the lease sweeper, the
  frame assembler). The leader holds a session-level advisory lock on a connection of
  its own; the others try to take it at every round. A leader that dies, even by
  kill -9, closes its connection, PostgreSQL lets the lock go, and the next replica to
  try takes the duty over within one round.

On SQLite there is one service process by construction (its store is a local file), so
both are no-ops and every duty is led.
"""

from __future__ import annotations

import hashlib
import logging
import threading
from typing import Any

from sqlalchemy import text
from sqlalchemy.engine import Connection, Engine

log = logging.getLogger("tessera.service")


def lock_key(name: str) -> int:
    """A stable signed 64-bit key for `name` (advisory locks are keyed by bigint)."""
    return int.from_bytes(hashlib.sha256(f"tessera:{name}".encode()).digest()[:8], "big", signed=True)


def exclusive(connection: Connection | Any, name: str) -> None:
    """Wait until no other transaction holds `name`, then hold it until this one ends.
    `connection` is a Connection or a Session in a transaction; no-op on SQLite."""
    dialect = connection.dialect if isinstance(connection, Connection) else connection.get_bind().dialect
    if dialect.name == "postgresql":
        connection.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": lock_key(name)})


class Leadership:
    """Whether this process runs `duty` now (see the module's doc)."""

    def __init__(self, engine: Engine, duty: str) -> None:
        self.engine = engine
        self.duty = duty
        self.key = lock_key(f"leader:{duty}")
        self._postgres = engine.dialect.name == "postgresql"
        self._connection: Connection | None = None
        self._lock = threading.Lock()

    @property
    def leading(self) -> bool:
        """As of the last `held()`."""
        return not self._postgres or self._connection is not None

    def held(self) -> bool:
        """Take the duty if it is free, keep it if this process has it: True if this
        process is the leader now. A lost database connection loses the lead."""
        if not self._postgres:
            return True
        with self._lock:
            try:
                if self._connection is not None:
                    self._connection.execute(text("SELECT 1"))  # still ours while the session lives
                    self._connection.commit()
                    return True
                connection = self.engine.connect()
                got = connection.execute(text("SELECT pg_try_advisory_lock(:key)"), {"key": self.key}).scalar()
                connection.commit()  # the session-level lock stays; no transaction is left open
                if not got:
                    connection.close()
                    return False
                self._connection = connection
                log.info("this replica now runs the %s", self.duty)
                return True
            except Exception:  # the database went away: whoever reconnects first leads
                log.warning("lost the %s's lead (database connection)", self.duty, exc_info=True)
                self._drop()
                return False

    def connection_pid(self) -> int | None:
        """The PostgreSQL backend holding the lead for this process (None: not leading)."""
        with self._lock:
            if self._connection is None:
                return None
            pid = self._connection.execute(text("SELECT pg_backend_pid()")).scalar()
            self._connection.commit()
            return int(pid) if pid is not None else None

    def release(self) -> None:
        with self._lock:
            if self._connection is not None:
                try:
                    self._connection.execute(text("SELECT pg_advisory_unlock(:key)"), {"key": self.key})
                    self._connection.commit()
                except Exception:
                    pass
            self._drop()

    def _drop(self) -> None:
        connection, self._connection = self._connection, None
        if connection is not None:
            try:
                connection.invalidate()  # never back into the pool with the lock on it
                connection.close()
            except Exception:
                pass
