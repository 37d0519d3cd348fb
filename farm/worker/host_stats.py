"""The render node's CPU and memory, read from /proc for the dashboard (Linux; elsewhere
nothing is sent). Cheap: two small files, and only when a report is due."""

from __future__ import annotations

import os
import threading
import time
from typing import Any

REPORT_EVERY = 30.0  # seconds between reports (heartbeats come every 5 s)
FIRST_REPORT_AFTER = 3.0


class HostStats:
    """`due()` gives the stats to send once every REPORT_EVERY seconds, else None."""

    def __init__(self, every: float = REPORT_EVERY) -> None:
        self.every = every
        self._last_report: float | None = None
        self._last_cpu: tuple[int, int] | None = None
        self._lock = threading.Lock()  # the heartbeat thread and the lease loop both ask

    @staticmethod
    def _cpu_times() -> tuple[int, int] | None:
        """(busy, total) jiffies of all CPUs since boot (/proc/stat's first line)."""
        try:
            with open("/proc/stat") as f:
                fields = [int(v) for v in f.readline().split()[1:]]
        except (OSError, ValueError):
            return None
        idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle + iowait
        return sum(fields) - idle, sum(fields)

    @staticmethod
    def _memory_mb() -> tuple[int, int] | None:
        values: dict[str, int] = {}
        try:
            with open("/proc/meminfo") as f:
                for line in f:
                    key, _, rest = line.partition(":")
                    if key in ("MemTotal", "MemAvailable"):
                        values[key] = int(rest.split()[0]) // 1024
        except (OSError, ValueError):
            return None
        if len(values) < 2:
            return None
        return values["MemTotal"], values["MemAvailable"]

    def sample(self) -> dict[str, Any] | None:
        cpu, memory = self._cpu_times(), self._memory_mb()
        if cpu is None or memory is None:
            return None
        percent = 0.0
        if self._last_cpu is not None and cpu[1] > self._last_cpu[1]:
            percent = 100.0 * (cpu[0] - self._last_cpu[0]) / (cpu[1] - self._last_cpu[1])
        self._last_cpu = cpu
        return {"cpu_count": os.cpu_count() or 0, "cpu_percent": round(min(max(percent, 0.0), 100.0), 1),
                "load1": round(os.getloadavg()[0], 2), "memory_total_mb": memory[0],
                "memory_available_mb": memory[1]}

    def due(self) -> dict[str, Any] | None:
        with self._lock:
            now = time.monotonic()
            if self._last_report is None:
                # The first call only reads the CPU counters that the next one's busy share
                # is measured from; the first report follows a few seconds later.
                self._last_cpu = self._cpu_times()
                self._last_report = now - self.every + FIRST_REPORT_AFTER
                return None
            if now - self._last_report < self.every:
                return None
            self._last_report = now
            return self.sample()
