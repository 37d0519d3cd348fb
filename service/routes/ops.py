"""/healthz and /metrics (the dashboard page is service/routes/dashboard.py)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import PlainTextResponse
from sqlalchemy import text

from tessera.farm.manager import metrics

router = APIRouter(tags=["ops"])


@router.get("/healthz")
def healthz(request: Request) -> dict[str, str]:
    """Liveness and database reachability (no token: for load balancers). `leads`: the
    background duties this replica runs (sweeper, assembler; one replica each when
    several share a database)."""
    with request.app.state.store.session() as session:
        session.execute(text("SELECT 1"))
    return {"status": "ok", "leads": " ".join(request.app.state.background.leads())}


@router.get("/metrics", response_class=PlainTextResponse)
def prometheus(request: Request) -> PlainTextResponse:
    """Prometheus text format; counts only, no job names (no token, like most exporters:
    restrict it at the network if that matters)."""
    writer = request.app.state.heartbeats.writer
    extra = {} if writer is None else {"tessera_heartbeat_batches_total": writer.batches,
                                       "tessera_heartbeats_batched_total": writer.beats,
                                       "tessera_heartbeat_writer_cpu_seconds_total": writer.cpu_seconds}
    with request.app.state.store.session() as session:
        body = metrics.render(session, extra)
    return PlainTextResponse(body, media_type="text/plain; version=0.0.4")

