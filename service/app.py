"""The FastAPI application: wiring of store, config, routes, errors and background work."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI

from tessera.farm.manager import assets
from tessera.farm.manager.config import FarmConfig
from tessera.farm.store.db import Store
from tessera.service import errors
from tessera.service.fast_path import AsyncHeartbeats, HeartbeatFastPath
from tessera.service.limits import BodyLimit
from tessera.service.routes import dashboard, jobs, ops, workers
from tessera.service.runtime import Background
from tessera.service.urls import RefuseNul
from tessera.service.wakeup import WorkSignal

API_VERSION = "1"


def create_app(config: FarmConfig, store: Store | None = None, *, background: bool = True) -> FastAPI:
    store = store or Store(config.database_url)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        config.data_dir.mkdir(parents=True, exist_ok=True)
        store.upgrade()
        app.state.work.bind(asyncio.get_running_loop())
        app.state.heartbeats.start(asyncio.get_running_loop())
        if background:
            app.state.background.start()
            assets.prestart_checker()  # the first submission's dependency check starts warm
        yield
        app.state.heartbeats.stop()
        if background:
            app.state.background.stop()
            assets.stop_checker()

    app = FastAPI(
        title="Tessera render farm",
        version=API_VERSION,
        description="Jobs, tasks, workers, outputs and events of a Tessera render farm. "
        "Authenticate with `Authorization: Bearer <token>`; roles: submitter, worker, admin.",
        lifespan=lifespan,
    )
    app.state.store = store
    app.state.config = config
    app.state.work = WorkSignal()
    app.state.background = Background(store, config, on_work=app.state.work.notify)
    app.state.heartbeats = AsyncHeartbeats(store, config)
    app.state.counters: dict[str, float] = {}  # type: ignore[misc]
    errors.install(app)
    app.include_router(jobs.router, prefix="/api/v1")
    app.include_router(workers.router, prefix="/api/v1")
    app.include_router(ops.router)
    app.include_router(dashboard.router)
    app.add_middleware(BodyLimit, upload_limit=config.max_upload_bytes)
    app.add_middleware(RefuseNul)
    app.add_middleware(HeartbeatFastPath)  # outermost: the common heartbeat skips the rest
    return app


def openapi_document(config: FarmConfig | None = None) -> dict[str, Any]:
    import tempfile
    from pathlib import Path

    config = config or FarmConfig(data_dir=Path(tempfile.gettempdir()) / "tessera-openapi")
    app = create_app(config, Store("sqlite://"), background=False)
    return app.openapi()
