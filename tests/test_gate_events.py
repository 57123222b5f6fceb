"""viser's message events are woken only on viser's loop: a push from another thread cannot corrupt their waiters."""

from __future__ import annotations

import asyncio
import threading

import viser
from websockets.sync.client import connect as ws_connect
from websockets.typing import Subprotocol

from tests.conftest import free_port
from tests.studio_harness import InProcessStudio
from tests.waiting import wait_until
from web.gate import LoopSafeEvent

SUBPROTOCOL = Subprotocol(f"viser-v{viser.__version__}")


def _loop_in_a_thread():
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    return loop, thread


def test_a_set_from_another_thread_leaves_the_waiters_to_the_loop():
    loop, thread = _loop_in_a_thread()
    try:
        event = LoopSafeEvent()
        waiting = asyncio.run_coroutine_threadsafe(event.wait(), loop)
        assert wait_until(lambda: len(event._waiters) == 1, timeout_s=10)
        event.set()  # what viser's push does from the studio's refresh thread
        assert not event.is_set() and not waiting.done() and len(event._waiters) == 1, \
            "no waiter is touched off the loop"
        loop.call_soon_threadsafe(event.set)  # what viser's push does next
        assert waiting.result(timeout=10) is True
        assert event.is_set()
    finally:
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)


def test_a_plain_asyncio_event_would_wake_its_waiter_from_the_wrong_thread():
    """The hazard the gate removes: asyncio.Event.set() off the loop walks and resolves the waiters there."""
    loop, thread = _loop_in_a_thread()
    try:
        event = asyncio.Event()
        waiting = asyncio.run_coroutine_threadsafe(event.wait(), loop)
        assert wait_until(lambda: len(event._waiters) == 1, timeout_s=10)
        event.set()
        assert event.is_set(), "set off the loop, with the loop's waiter resolved from this thread"
        loop.call_soon_threadsafe(lambda: None)
        assert waiting.result(timeout=10) is True
    finally:
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)


def test_the_studio_gives_the_broadcast_and_every_tab_buffer_the_loop_safe_event(tmp_path):
    port = free_port()
    studio = InProcessStudio(port, tmp_path)
    try:
        websock = studio.app.server._websock_server
        assert isinstance(websock._broadcast_buffer.message_event, LoopSafeEvent)
        with ws_connect(f"ws://127.0.0.1:{port}/", subprotocols=[SUBPROTOCOL], open_timeout=30) as ws:
            assert ws.recv(timeout=30)
            assert wait_until(lambda: len(websock._client_state_from_id) >= 1, timeout_s=30)
            states = list(websock._client_state_from_id.values())
            assert states and all(isinstance(s.message_buffer.message_event, LoopSafeEvent) for s in states)
            # the tab keeps receiving while the studio's threads push (its pose, charts and panel)
            for _ in range(5):
                assert ws.recv(timeout=30)
    finally:
        studio.close()
