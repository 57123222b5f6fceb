"""The notices a pipeline keeps for the page: what to tell the user once (a failed command, a file written)."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

NOTICES_KEPT = 20
"""Notices a snapshot carries (the newest)."""


@dataclass(frozen=True, slots=True)
class Notice:
    """Something the page should tell the user once: a command that failed, a file written, a fault."""

    id: int
    """Strictly increasing per pipeline, from 1: a page shows each notice newer than the last it showed."""
    level: str
    """"error", "warning" or "info"."""
    text: str
    """A plain sentence for people."""
    host_t_s: float
    """When it happened, host monotonic s."""


class Notices:
    """The newest NOTICES_KEPT notices, numbered; any thread adds and reads (it has its own lock)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: list[Notice] = []
        self._last_id = 0

    def notify(self, level: str, text: str) -> None:
        with self._lock:
            self._last_id += 1
            self._items.append(Notice(self._last_id, level, text, time.monotonic()))
            del self._items[:-NOTICES_KEPT]

    def items(self) -> tuple[Notice, ...]:
        """The notices kept, oldest first."""
        with self._lock:
            return tuple(self._items)
