"""The broadcast scene's websocket frames: each window encoded once for every tab, none sent that a tab shadows.

viser 1.1.1 (pinned in pyproject.toml) sends every tab its own copy of the broadcast buffer: one producer
coroutine per tab (`viser.infra._infra._message_producer`) takes the tab's next window of messages and
serialises it (`as_serializable_dict`, msgpack, zstd) for that tab alone. Every tab that keeps up takes
the same window, so sixty tabs serialised the viewers' pose sixty times a frame. And every control tab was
sent that pose at 40 Hz although its own client-scoped `/board` hides it: 400 of the ~3,000 websocket
frames a second of ten control tabs and fifty viewers, each ~0.1 ms of viser's loop.

`BroadcastWire.install(server)` puts a producer in viser's place that, for the server's broadcast buffer
only, sends the bytes already made for the same window (the same message objects, in order) when another
tab took it first, and sends a tab nothing for a window made only of the pose updates of nodes that tab
shadows (`shadowing`: the control tabs, once their own `/board` is built). Each tab's own buffer goes to
viser's producer unchanged. The frame layout is viser's (its `_message_producer` docstring): u64 length of
the msgpack, u64 length of its zstd, the zstd of `{"messages", "timestampSec", "binaryBufferLengths"}`, then
each binary array 8-byte aligned. One difference: a shared frame's `timestampSec` is when it was encoded,
the same for every tab (viser's page paces batches by it and sends a late one at once).

This reaches inside viser at named places: the module function `_message_producer` (looked up by viser's
connection handler each time a tab connects), its signature, and `_websock_server._broadcast_buffer`. When
viser is not the version this was written for or any of them differs, nothing is installed and each tab is
sent its own encoding of everything, as before (tests/test_web_rates.py checks the frames against viser's).
"""

from __future__ import annotations

import inspect
import logging
import time
from collections import OrderedDict
from typing import Callable

import msgspec
import viser
import zstandard

log = logging.getLogger(__name__)

VISER_VERSION = "1.1.1"
"""The viser whose producer this replaces (pyproject.toml pins it)."""
PRODUCER_PARAMETERS = ["websocket", "buffer", "client_id", "backlog_done_message"]
"""viser 1.1.1's `_message_producer(websocket, buffer, client_id, backlog_done_message=None)`."""
WIRE_ATTRIBUTE = "studio_broadcast_wire"
"""Set on the viser message buffer whose windows a BroadcastWire sends."""
RECENT_WINDOWS = 8
"""Encoded windows kept for the tabs that take the same window a little later (one frame's is enough when
every tab keeps up; a tab that fell behind takes a longer window of its own)."""
SHADOWED_UPDATES = ("SetOrientationMessage", "SetPositionMessage")
"""The broadcast messages a tab with its own node of the same name is not sent (a pose; nothing else)."""


class BroadcastWire:
    """Makes the broadcast buffer's frames: each distinct window encoded once, shadowed poses left out."""

    def __init__(self, shadowed_nodes: frozenset[str] = frozenset(), recent: int = RECENT_WINDOWS) -> None:
        self.shadowed_nodes = shadowed_nodes
        """Broadcast nodes that a shadowing tab draws from its own scene (their poses are not sent to it)."""
        self.shadowing: set[int] = set()
        """Client ids of the tabs that draw `shadowed_nodes` themselves (the app adds and removes them)."""
        self._zstd = zstandard.ZstdCompressor(level=1)  # viser's level
        self._recent: OrderedDict[tuple[int, ...], tuple[list, bytes]] = OrderedDict()
        self._keep = recent
        self.encoded = 0
        """Windows encoded so far."""
        self.served = 0
        """Frames handed out so far (each one tab's window): `served - encoded` encodings were saved."""
        self.spared = 0
        """Windows not sent at all so far (a shadowing tab's, of shadowed poses only)."""
        self.on_backlog: Callable[[int], None] | None = None
        """Called on viser's loop with a tab's client id once the broadcast backlog (everything the broadcast
        buffer held when the tab connected) has been written to its websocket."""

    def frame(self, window: list, client_id: int) -> bytes | None:
        """The websocket frame carrying `window` (viser Message objects, in order) to `client_id`; None when
        that tab is to be sent nothing of it."""
        if client_id in self.shadowing and all(self._shadowed(m) for m in window):
            self.spared += 1
            return None
        # The window's messages are kept alive with its bytes, so their ids cannot be reused meanwhile.
        key = tuple(map(id, window))
        self.served += 1
        known = self._recent.get(key)
        if known is not None:
            return known[1]
        data = encode_window(window, self._zstd)
        self.encoded += 1
        self._recent[key] = (window, data)
        if len(self._recent) > self._keep:
            self._recent.popitem(last=False)
        return data

    def _shadowed(self, message) -> bool:
        return type(message).__name__ in SHADOWED_UPDATES and getattr(message, "name", None) in self.shadowed_nodes

    def install(self, server: viser.ViserServer) -> bool:
        """Sends `server`'s broadcast windows through this wire from now on; False (and nothing changed) when this
        viser's internals are not the ones known here."""
        infra = _viser_infra()
        buffer = getattr(getattr(server, "_websock_server", None), "_broadcast_buffer", None)
        current = getattr(infra, "_message_producer", None)
        original = getattr(current, "studio_original", current)
        try:
            parameters = list(inspect.signature(original).parameters) if original is not None else None
        except (TypeError, ValueError):
            parameters = None
        if viser.__version__ != VISER_VERSION or buffer is None or not hasattr(buffer, "window_generator") \
                or parameters != PRODUCER_PARAMETERS or not inspect.iscoroutinefunction(original):
            log.info("viser %s is not the one web.broadcast_wire knows: each tab's broadcast is encoded on its own",
                     viser.__version__)
            return False
        if current is original:  # once per process; every other buffer still goes to viser's own producer
            infra._message_producer = _wire_producer(original)
        setattr(buffer, WIRE_ATTRIBUTE, self)
        return True


def encode_window(window: list, zstd: zstandard.ZstdCompressor) -> bytes:
    """viser's frame for `window`: u64 len(msgpack) | u64 len(zstd) | zstd(msgpack) | 8-byte-aligned arrays."""
    arrays: list[memoryview] = []  # each message moves its numpy arrays here, leaving placeholders
    messages = tuple(message.as_serializable_dict(arrays) for message in window)
    inner = msgspec.msgpack.encode({"messages": messages, "timestampSec": time.perf_counter(),
                                    "binaryBufferLengths": tuple(a.nbytes for a in arrays)})
    packed = zstd.compress(inner)
    parts: list[bytes | memoryview] = [len(inner).to_bytes(8, "little"), len(packed).to_bytes(8, "little"), packed]
    offset = 16 + len(packed)
    for array in arrays:
        padding = -offset % 8
        parts.append(bytes(padding))
        parts.append(array)
        offset += padding + array.nbytes
    return b"".join(parts)


def _viser_infra():
    from viser.infra import _infra

    return _infra


def _wire_producer(original):
    async def producer(websocket, buffer, client_id, backlog_done_message=None) -> None:
        wire = getattr(buffer, WIRE_ATTRIBUTE, None)
        if wire is None:  # a tab's own buffer
            return await original(websocket, buffer, client_id, backlog_done_message)
        windows = buffer.window_generator(client_id, backlog_done_message=backlog_done_message)
        try:
            while not buffer.done:
                try:
                    window = await windows.__anext__()
                except StopAsyncIteration:
                    break
                data = wire.frame(window, client_id)
                if data is not None:
                    await websocket.send(data)
                if backlog_done_message is not None and wire.on_backlog is not None \
                        and any(m is backlog_done_message for m in window):
                    wire.on_backlog(client_id)
        finally:
            await windows.aclose()  # as viser's: its cursor and flush waiter go now, not at a later collection

    producer.studio_original = original  # type: ignore[attr-defined]
    return producer
