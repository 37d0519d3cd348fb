"""Background duties of the service: the lease sweeper and the frame assembler."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from tessera.farm.manager.assembler import assemble_ready
from tessera.farm.manager.config import FarmConfig
from tessera.farm.manager.scheduler import sweep
from tessera.farm.manager.submit import abandon_stale_submissions
from tessera.farm.store.db import Store

log = logging.getLogger("tessera.service")


class Background:
    def __init__(self, store: Store, config: FarmConfig, on_work: Callable[[], None] = lambda: None) -> None:
        self.store = store
        self.config = config
        self._on_work = on_work  # requeued tasks wake idle workers
        self._stop = threading.Event()
        self._assemble = threading.Event()
        self._threads: list[threading.Thread] = []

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

    def _sweep_loop(self) -> None:
        while not self._stop.wait(self.config.sweep_interval):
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
            try:
                assemble_ready(self.store, self.config)
            except Exception:
                log.exception("frame assembly pass failed")
