"""Measure how long a SQLite database's write lock stays taken, from another process.

Run as `python sqlite_lock_probe.py DB OUT`: until OUT.stop appears, take and drop the
write lock (BEGIN IMMEDIATE; ROLLBACK) every few milliseconds and record how long each
attempt waited. The longest wait is (to within the probe's period) the longest time some
other connection held the lock. Writes `{"max_wait": s, "probes": n, "busy": n}` to OUT.
"""

from __future__ import annotations

import json
import sqlite3
import sys
import time
from pathlib import Path


def main(db: str, out: str) -> None:
    # No busy timeout: SQLite's own handler sleeps up to 100 ms between tries, which would
    # blur the measure; retry every 2 ms instead.
    conn = sqlite3.connect(db, timeout=0, isolation_level=None)
    stop = Path(out + ".stop")
    max_wait, probes, errors = 0.0, 0, 0
    Path(out + ".ready").write_text("1")
    while not stop.exists():
        start = time.perf_counter()
        while True:
            try:
                conn.execute("BEGIN IMMEDIATE")
                conn.execute("ROLLBACK")
                break
            except sqlite3.OperationalError:  # locked: someone holds the write lock
                errors += 1
                if stop.exists():
                    break
                time.sleep(0.002)
        max_wait = max(max_wait, time.perf_counter() - start)
        probes += 1
        time.sleep(0.002)
    Path(out).write_text(json.dumps({"max_wait": max_wait, "probes": probes, "busy": errors}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
