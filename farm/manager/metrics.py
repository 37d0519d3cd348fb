"""Prometheus text exposition of the farm's state (format 0.0.4)."""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from tessera.farm.state_machine.states import JobState, TaskState
from tessera.farm.store.db import Job, Task, TaskFailure, Worker


def _line(name: str, value: float, **labels: str) -> str:
    if labels:
        inner = ",".join(f'{k}="{v}"' for k, v in sorted(labels.items()))
        return f"{name}{{{inner}}} {value:g}"
    return f"{name} {value:g}"


def render(session: Session, extra: dict[str, float] | None = None) -> str:
    out: list[str] = []
    jobs = dict(session.execute(select(Job.state, func.count()).group_by(Job.state)).all())
    out += ["# HELP tessera_jobs Jobs by state.", "# TYPE tessera_jobs gauge"]
    out += [_line("tessera_jobs", jobs.get(s, 0), state=s) for s in JobState.all]
    tasks = dict(session.execute(select(Task.state, func.count()).group_by(Task.state)).all())
    out += ["# HELP tessera_tasks Tasks by state.", "# TYPE tessera_tasks gauge"]
    out += [_line("tessera_tasks", tasks.get(s, 0), state=s) for s in TaskState.all]
    workers = dict(session.execute(select(Worker.state, func.count()).group_by(Worker.state)).all())
    out += ["# HELP tessera_workers Workers by state.", "# TYPE tessera_workers gauge"]
    out += [_line("tessera_workers", workers.get(s, 0), state=s) for s in ("idle", "busy", "offline")]
    total, count = session.execute(
        select(func.coalesce(func.sum(Task.render_seconds), 0.0), func.count(Task.render_seconds))
        .where(Task.state == TaskState.completed)
    ).one()
    out += ["# HELP tessera_task_render_seconds Render time of completed tasks.",
            "# TYPE tessera_task_render_seconds summary",
            _line("tessera_task_render_seconds_sum", float(total)),
            _line("tessera_task_render_seconds_count", int(count))]
    retries = session.scalar(select(func.coalesce(func.sum(Task.attempts), 0))) or 0
    out += ["# HELP tessera_task_failed_attempts Failed attempts over all tasks.",
            "# TYPE tessera_task_failed_attempts gauge", _line("tessera_task_failed_attempts", int(retries))]
    reasons = dict(session.execute(select(TaskFailure.reason, func.count()).group_by(TaskFailure.reason)).all())
    out += ["# HELP tessera_task_failures_total Failed attempts by reason "
            "(error, scene, stage, crash, timeout, lease-expired).",
            "# TYPE tessera_task_failures_total counter"]
    out += [_line("tessera_task_failures_total", reasons.get(r, 0), reason=r)
            for r in sorted({"error", "scene", "stage", "crash", "timeout", "lease-expired", "cancelled", *reasons})]
    queued = session.execute(
        select(Job.pool, func.count()).join(Task, Task.job_id == Job.id)
        .where(Task.state == TaskState.queued, Job.state.in_([JobState.queued, JobState.active])).group_by(Job.pool)
    ).all()
    out += ["# HELP tessera_pool_queued_tasks Tasks waiting for a worker, per pool.",
            "# TYPE tessera_pool_queued_tasks gauge"]
    out += [_line("tessera_pool_queued_tasks", n, pool=pool) for pool, n in sorted(queued)]
    for name, value in (extra or {}).items():
        out += [f"# TYPE {name} counter", _line(name, value)]
    return "\n".join(out) + "\n"
