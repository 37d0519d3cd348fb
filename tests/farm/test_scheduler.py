"""Which task a worker gets: priorities, then affinity, then age; pools and tags."""

import time

from test_states import lease, make_job, make_worker

from tessera.farm.state_machine import persistence
from tessera.farm.state_machine.tasks import complete_task
from tessera.farm.store.db import Store, Worker


def test_priority_then_age(store: Store) -> None:
    old = make_job(store, name="old", frames="1")
    time.sleep(0.01)
    new = make_job(store, name="new", frames="1")
    time.sleep(0.01)
    urgent = make_job(store, name="urgent", frames="1", priority=90)
    w = make_worker(store)
    order = []
    while (got := lease(store, w)) is not None:
        with store.session() as s:
            task = persistence.task(s, got[0])
            order.append(task.job_id)
            complete_task(s, got[0], w, got[1], render_seconds=0.1)
    assert order == [urgent, old, new]


def test_a_worker_prefers_the_job_it_has_warm(store: Store) -> None:
    first = make_job(store, name="first", frames="1-3")
    time.sleep(0.01)
    second = make_job(store, name="second", frames="1-3")
    cold, warm = make_worker(store, "cold"), make_worker(store, "warm")
    with store.session() as s:
        s.get(Worker, warm).warm_job_id = second  # what the worker reports it has loaded
    got_cold, got_warm = lease(store, cold), lease(store, warm)
    with store.session() as s:
        assert persistence.task(s, got_cold[0]).job_id == first  # without affinity: the older job
        assert persistence.task(s, got_warm[0]).job_id == second  # warm beats older


def test_pools_and_tags_filter_workers(store: Store) -> None:
    gpu = make_job(store, name="gpu", pool="fx", tags=["bigmem"])
    plain = make_worker(store, "plain")
    fx_small = make_worker(store, "fx-small", pools=["fx"])
    fx_big = make_worker(store, "fx-big", pools=["fx"], tags=["bigmem", "ssd"])
    assert lease(store, plain) is None
    assert lease(store, fx_small) is None
    got = lease(store, fx_big)
    assert got is not None
    with store.session() as s:
        assert persistence.task(s, got[0]).job_id == gpu


def test_max_workers_caps_a_jobs_running_tasks(store: Store) -> None:
    capped = make_job(store, name="license", frames="1-4", max_workers=1, priority=90)
    other = make_job(store, name="other", frames="1-4")
    a, b = make_worker(store, "a"), make_worker(store, "b")
    first = lease(store, a)
    second = lease(store, b)
    with store.session() as s:
        assert persistence.task(s, first[0]).job_id == capped
        assert persistence.task(s, second[0]).job_id == other  # the capped job is full
        complete_task(s, first[0], a, first[1], render_seconds=1.0)
    third = lease(store, a)
    with store.session() as s:
        assert persistence.task(s, third[0]).job_id == capped  # a slot freed up
