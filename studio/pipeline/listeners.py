"""The pipeline's listeners: the `Listener` protocol and the set the reader thread delivers to."""

from __future__ import annotations

import logging
import threading
from typing import Any, Callable, Mapping

from firmware_protocol.errors import DecodeError
from studio.samples import BoardInfo, Event, Orientation, Sample
from studio.wording import reason

log = logging.getLogger(__name__)


class Listener:
    """Receives everything the reader thread sees. Methods run on the reader thread: keep them quick.

    A listener that raises is unsubscribed (and asked to stop); the page is told. Stopping is
    `request_stop()` (never blocks; called once the reader has delivered its last item) then
    `join(deadline)`; a listener that only has `stop()` is stopped in `join`.
    """

    label = ""
    """What it is, for people ("The recording"); empty: its class name is used."""

    def on_raw(self, host_t_s: float, chunk: bytes) -> None: ...

    def on_sample(self, sample: Sample, orientations: Mapping[str, Orientation]) -> None: ...

    def on_event(self, item: BoardInfo | Event | DecodeError) -> None: ...

    def request_stop(self) -> None:
        """Begins finishing (flushing, closing) without blocking."""

    def join(self, deadline_monotonic_s: float) -> bool:
        """Finishes by the deadline if it can; True when done. The default calls `stop()`."""
        self.stop()
        return True

    def stop(self) -> None: ...


def listener_label(listener: Any) -> str:
    return getattr(listener, "label", "") or f"The listener {type(listener).__name__}"


class ListenerSet:
    """The listeners subscribed, and those taken off that stopping must still finish.

    lock: the pipeline's lock, which guards the set (a recorder is added and taken off under it).
    on_failed(listener, exc): called after a listener that raised was taken off and asked to stop.
    """

    def __init__(self, lock: threading.Lock, on_failed: Callable[[Any, Exception], None]) -> None:
        self._lock = lock
        self._on_failed = on_failed
        self._current: tuple[Listener, ...] = ()
        """Replaced, never changed in place: the reader iterates it while other threads (un)subscribe."""
        self._retired: list[Listener] = []
        """Listeners taken off (failed, or a recording still closing) that `join_all` must still finish."""

    def add(self, listener: Any) -> None:
        """Subscribes `listener`; the caller holds the lock."""
        self._current = (*self._current, listener)

    def remove(self, listener: Any) -> None:
        """Unsubscribes `listener`; the caller holds the lock."""
        self._current = tuple(item for item in self._current if item is not listener)

    def retire(self, listener: Any) -> None:
        """Keeps `listener` for `join_all` to finish; the caller holds the lock."""
        self._retired.append(listener)

    def clear_retired(self) -> None:
        """Forgets the retired listeners once they ended; the caller holds the lock."""
        self._retired.clear()

    def subscribe(self, listener: Any) -> None:
        with self._lock:
            self.add(listener)

    def unsubscribe(self, listener: Any) -> None:
        with self._lock:
            self.remove(listener)

    def _everyone(self) -> list[Any]:
        with self._lock:
            return list(self._current) + self._retired

    def deliver(self, method: str, *args: Any) -> None:
        """Calls `method` on every listener subscribed (the reader thread only)."""
        for listener in self._current:
            try:
                getattr(listener, method)(*args)
            except Exception as exc:  # one broken listener must not take the reader (or the others) down
                self._failed(listener, exc)

    def _failed(self, listener: Any, exc: Exception) -> None:
        log.exception("%s failed and was unsubscribed", listener_label(listener))
        with self._lock:
            self.remove(listener)
            self.retire(listener)
        request = getattr(listener, "request_stop", None)
        if request is not None:
            try:
                request()
            except Exception:
                log.exception("%s could not be asked to stop", listener_label(listener))
        self._on_failed(listener, exc)

    def request_stop_all(self) -> None:
        for listener in self._everyone():
            request = getattr(listener, "request_stop", None)
            if request is None:
                continue
            try:
                request()
            except Exception:  # one listener failing to stop must not keep the others open
                log.exception("%s could not be asked to stop", listener_label(listener))

    def join_all(self, deadline_monotonic_s: float) -> bool:
        """Joins every listener (subscribed or retired) against the deadline; True when all ended."""
        done = True
        for listener in self._everyone():
            done = _join_listener(listener, deadline_monotonic_s) and done
        return done


def _join_listener(listener: Any, deadline_monotonic_s: float) -> bool:
    try:
        join = getattr(listener, "join", None)
        if join is not None:
            return bool(join(deadline_monotonic_s))
        listener.stop()  # a listener without the two-step protocol
        return True
    except Exception:
        log.exception("%s failed while stopping", listener_label(listener))
        return True


def failure_text(listener: Any, exc: Exception) -> str:
    """The notice for a listener that failed and was stopped."""
    return (f"{listener_label(listener)} failed and was stopped: {reason(exc, ())}. "
            "Streaming goes on without it.")
