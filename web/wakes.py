"""One wake of viser's event loop for many tabs' messages: their buffers held while they are filled, then woken at once.

viser 1.1.1 (pinned in pyproject.toml) wakes its loop for every message pushed outside an atomic block
(`loop.call_soon_threadsafe`: a write to the loop's self-pipe, and the interpreter handed to the loop to
read it), again when an atomic block ends, and again for each `flush()`. A pose refresh of ten control tabs
and the viewers' broadcast scene, each pushed then flushed, woke it 22 times, 60 times a second: each
wake let viser's loop run before the next tab's pose was set, one tab at a time.

`Wakes.held(buffers)` opens an atomic block on each buffer (viser's `atomic_start`, so that no push wakes
the loop and no producer takes a half-made window), and on leaving closes them and makes one thread-safe
call that, on the loop, sets each buffer's message and flush events: every tab's window leaves at once,
now rather than at viser's next 1/60 s window. It reads four attributes of viser's `AsyncMessageBuffer`
(`buffer_lock`, `atomic_counter`, `message_event`, `flush_event`) and its `event_loop`; with another
viser, or a buffer without them, it falls back to viser's own `atomic()` and `flush()` per buffer.
"""

from __future__ import annotations

import contextlib
from typing import Iterator, Sequence

import viser

VISER_VERSION = "1.1.1"
"""The viser whose message buffer this knows (pyproject.toml pins it)."""
BUFFER_ATTRIBUTES = ("buffer_lock", "atomic_counter", "message_event", "flush_event", "event_loop",
                     "atomic_start", "atomic_end", "flush")


def known(buffer) -> bool:
    """Whether `buffer` is a viser message buffer whose wakes this module can hold."""
    return viser.__version__ == VISER_VERSION and all(hasattr(buffer, name) for name in BUFFER_ATTRIBUTES)


def client_buffer(client: viser.ClientHandle):
    """The message buffer of one tab (viser's `ClientHandle._websock_connection.get_message_buffer()`)."""
    return client._websock_connection.get_message_buffer()


def broadcast_buffer(server: viser.ViserServer):
    """The message buffer every tab is sent (the broadcast scene and GUI)."""
    return server._websock_server.get_message_buffer()


class Wakes:
    """Makes (and counts) the wakes of viser's loop that `held` blocks end with; one thread's (the refresh loop's)."""

    def __init__(self) -> None:
        self.wakes = 0
        """Thread-safe calls into viser's loop made so far (one per `held` block that had a buffer)."""
        self._pending: list | None = None
        """Buffers released inside a `together` block, woken when it ends (None outside one)."""

    @contextlib.contextmanager
    def together(self) -> Iterator[None]:
        """The `held` blocks inside wake the loop once, on leaving, for all their buffers: each buffer is released
        as its block ends (its producer may take its window at its next own turn), woken at the end."""
        outer = self._pending is None
        if outer:
            self._pending = []
        try:
            yield
        finally:
            if outer:
                pending, self._pending = self._pending, None
                self._wake(pending)

    def _wake(self, buffers: list) -> None:
        if not buffers:
            return
        self.wakes += 1
        try:
            buffers[0].event_loop.call_soon_threadsafe(_wake, buffers)
        except RuntimeError:
            pass  # the loop is closed (the server stopped): nobody is left to send to

    @contextlib.contextmanager
    def held(self, buffers: Sequence) -> Iterator[None]:
        """Messages pushed inside reach `buffers`' tabs together, after one wake of the loop on leaving."""
        mine = [b for b in buffers if known(b)]
        others = [b for b in buffers if not known(b)]
        with contextlib.ExitStack() as stack:
            for b in others:  # another viser: its own batching, then a flush each
                stack.callback(b.flush)
                stack.enter_context(_atomic(b))
            for b in mine:
                b.atomic_start()
            try:
                yield
            finally:
                for b in mine:
                    with b.buffer_lock:
                        b.atomic_counter -= 1
                if self._pending is not None:
                    self._pending.extend(mine)
                else:
                    self._wake(mine)


@contextlib.contextmanager
def _atomic(buffer) -> Iterator[None]:
    buffer.atomic_start()
    try:
        yield
    finally:
        buffer.atomic_end()


def _wake(buffers: Sequence) -> None:
    """On viser's loop: every held buffer's producers take their windows now."""
    for b in buffers:
        b.message_event.set()
        b.flush_event.set()
