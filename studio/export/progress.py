"""Progress bars for long exports: `rich.progress` on a terminal, nothing at all otherwise.

Exports report progress through a `Progress` object with `task(description, total)`; a task has
`advance(n)` and `done()`. `terminal_progress()` gives rich's bars on stderr when stderr is a TTY
(scripts and pipes see no escape codes) and a silent stand-in otherwise. rich is imported lazily so a
missing rich degrades to no bars, never to a failed export.
"""

from __future__ import annotations

import sys
from contextlib import contextmanager
from typing import Any, Iterator


class Task:
    """One bar. The silent base class ignores everything."""

    def advance(self, n: float = 1) -> None: ...

    def done(self) -> None: ...


class Progress:
    """The silent progress reporter (used when stderr is not a terminal, and in tests)."""

    def task(self, description: str, total: float | None) -> Task:
        return Task()


SILENT = Progress()


class _RichTask(Task):
    def __init__(self, bars: Any, task_id: Any, total: float | None) -> None:
        self._bars = bars
        self._id = task_id
        self._total = total

    def advance(self, n: float = 1) -> None:
        self._bars.advance(self._id, n)

    def done(self) -> None:
        if self._total is not None:
            self._bars.update(self._id, completed=self._total)
        else:
            self._bars.update(self._id, total=1, completed=1)


class _RichProgress(Progress):
    def __init__(self, bars: Any) -> None:
        self._bars = bars

    def task(self, description: str, total: float | None) -> Task:
        return _RichTask(self._bars, self._bars.add_task(description, total=total), total)


@contextmanager
def terminal_progress(enabled: bool | None = None) -> Iterator[Progress]:
    """Yields rich bars on stderr when `enabled` (default: stderr is a TTY), else the silent reporter."""
    if enabled is None:
        enabled = bool(getattr(sys.stderr, "isatty", lambda: False)())
    if not enabled:
        yield SILENT
        return
    try:
        from rich.console import Console
        from rich.progress import (BarColumn, Progress as RichProgress, TaskProgressColumn, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)
    except ImportError:  # rich comes with viser; without it, exports simply run without bars
        yield SILENT
        return
    bars = RichProgress(TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(), TimeElapsedColumn(),
                        TimeRemainingColumn(), console=Console(stderr=True), transient=False)
    with bars:
        yield _RichProgress(bars)
