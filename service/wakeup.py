"""Waking long-polling lease requests when work may have appeared.

An idle worker's lease request waits on the server (up to `wait` seconds) instead of
polling; submissions, requeues and freed slots notify, from any thread. A request that
finds nothing captures the current event before it looks, so a notification racing its
look is not lost; a periodic re-check covers work no notification announced (another
service replica, a clock-driven change).
"""

from __future__ import annotations

import asyncio


class WorkSignal:
    def __init__(self) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None
        self._event: asyncio.Event | None = None

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._event = asyncio.Event()

    def current(self) -> asyncio.Event | None:
        return self._event

    def notify(self) -> None:
        """Safe from any thread; a no-op before the event loop runs."""
        if self._loop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._fire)

    def _fire(self) -> None:
        if self._event is not None:
            self._event.set()
        self._event = asyncio.Event()

    @staticmethod
    async def wait(event: asyncio.Event | None, timeout: float) -> None:
        if event is None:
            await asyncio.sleep(timeout)
            return
        try:
            await asyncio.wait_for(event.wait(), timeout)
        except TimeoutError:
            pass
