"""Background duties of the service: the lease sweeper and the frame assembler.

Each runs in one replica at a time when several services share a PostgreSQL database
(farm/store/locks.py `Leadership`): every replica's loop ticks, and only the leader's
does the work; a replica that finds the lead free takes it over (its first round then
catches up: expired leases, frames whose parts came in meanwhile)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from tessera.farm.manager.assembler import assemble_ready
from tessera.farm.manager.config import FarmConfig
from tessera.farm.manager.scheduler import sweep
from tessera.farm.manager.submit import abandon_stale_submissions
from tessera.farm.store.db import Store
from tessera.farm.store.locks import Leadership

log = logging.getLogger("tessera.service")


class Background:
    def __init__(self, store: Store, config: FarmConfig, on_work: Callable[[], None] = lambda: None) -> None:
        self.store = store
        self.config = config
        self._on_work = on_work  # requeued tasks wake idle workers
        self._stop = threading.Event()
        self._assemble = threading.Event()
        self._threads: list[threading.Thread] = []
        self.sweeper = Leadership(store.engine, "sweeper")
        self.assembler = Leadership(store.engine, "assembler")

    def leads(self) -> list[str]:
        """The duties this replica runs now (as of their last round)."""
        return [lead.duty for lead in (self.sweeper, self.assembler) if lead.leading]

    def start(self) -> None:
        self._assemble.set()  # frames completed before a restart are assembled now
        for target, name in ((self._sweep_loop, "sweeper"), (self._assemble_loop, "assembler")):
            thread = threading.Thread(target=target, name=f"tessera-{name}", daemon=True)
            thread.start()
            self._threads.append(thread)

    def poke_assembler(self) -> None:
        self._assemble.set()

    def stop(self) -> None:
        self._stop.set()
        self._assemble.set()
        for thread in self._threads:
            thread.join(timeout=10)
        self.sweeper.release()  # the next replica takes over at its next round
        self.assembler.release()

    def _sweep_loop(self) -> None:
        while not self._stop.wait(self.config.sweep_interval):
            if not self.sweeper.held():
                continue
            try:
                with self.store.session() as session:
                    result = sweep(session, offline_after=self.config.offline_after,
                                   event_retention=self.config.event_retention)
                abandon_stale_submissions(self.store)
                if result.expired or result.timed_out:
                    log.info("sweep: %s", result)
                    self._assemble.set()
                    self._on_work()
            except Exception:  # the sweeper must survive a database hiccup
                log.exception("lease sweep failed")

    def _assemble_loop(self) -> None:
        while not self._stop.is_set():
            self._assemble.wait(5.0)
            self._assemble.clear()
            if self._stop.is_set():
                return
            if not self.assembler.held():
                continue
            try:
                assemble_ready(self.store, self.config)
            except Exception:
                log.exception("frame assembly pass failed")
