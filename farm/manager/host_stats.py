"""A worker's host CPU and memory, kept on its row for the dashboard.

Workers send them about every 30 s with a heartbeat or a lease request (not with every
heartbeat: 1,000 workers heartbeat 200 times a second). Storing them is one UPDATE of
the worker's row, fenced by the worker's token like every worker call.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import update

from tessera.farm.store.db import Store, Worker


def record(store: Store, *, worker_id: str, token_id: str, host: dict[str, Any]) -> None:
    with store.session() as session:
        session.execute(update(Worker).where(Worker.id == worker_id, Worker.token_id == token_id)
                        .values(host=host))
