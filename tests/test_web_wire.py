"""How the studio's messages reach viser's websockets (issue 29, item 1): the broadcast scene's frames are viser's own
bytes, made once for every tab, and none is sent of the poses a tab hides; many tabs' pushes wake viser's loop once."""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor
import struct

import numpy as np
from viser import _messages as viser_messages
from viser.infra import _infra
from viser.infra._async_message_buffer import AsyncMessageBuffer

from tests.browser import decode_viser_frame
from web import wakes as wakes_module
from web.broadcast_wire import BroadcastWire, _wire_producer
from web.wakes import Wakes


def _pose(name: str = "/board", w: float = 1.0) -> viser_messages.SetOrientationMessage:
    return viser_messages.SetOrientationMessage(name=name, wxyz=(w, 0.0, 0.0, 0.0))


def _points() -> viser_messages.SceneNodeUpdateMessage:
    return viser_messages.SceneNodeUpdateMessage(name="/mag/points",
                                                 updates={"points": np.arange(7, dtype=np.float32)})


class _Socket:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    async def send(self, data: bytes) -> None:
        self.sent.append(data)


def _send_through(producer, messages: list, client_id: int = 0, wire: BroadcastWire | None = None) -> list[bytes]:
    """The frames `producer` (viser's own or ours) sends one tab for `messages` pushed to a broadcast-like buffer."""
    async def run() -> list[bytes]:
        buffer = AsyncMessageBuffer(asyncio.get_running_loop(), persistent_messages=True)
        if wire is not None:
            buffer.studio_broadcast_wire = wire
        for message in messages:
            buffer.push(message)
        socket = _Socket()
        task = asyncio.create_task(producer(socket, buffer, client_id))
        await asyncio.sleep(0.1)  # one window, then its 1/60 s wait
        buffer.set_done()
        await asyncio.wait_for(task, 5)
        return socket.sent

    # on a loop of its own thread: a browser test before this one (playwright's sync API) may have left this
    # thread's event loop running, and asyncio.run refuses to start inside it
    with ThreadPoolExecutor(max_workers=1) as pool:
        return pool.submit(asyncio.run, run()).result(60)


def _arrays(frame: bytes, lengths: list[int]) -> list[bytes]:
    """The binary arrays after the zstd part, each at its 8-byte aligned offset (viser's layout)."""
    _, zstd_len = struct.unpack_from("<QQ", frame, 0)
    offset, out = 16 + zstd_len, []
    for n in lengths:
        offset += -offset % 8
        out.append(frame[offset:offset + n])
        offset += n
    return out


def test_a_broadcast_frame_is_the_one_viser_would_send():
    messages = [_pose(w=0.5), _points()]
    [theirs] = _send_through(_infra._message_producer.__dict__.get("studio_original", _infra._message_producer),
                             messages)
    [ours] = _send_through(_wire_producer(_infra._message_producer), messages, wire=BroadcastWire())
    _, their_messages = decode_viser_frame(theirs)
    _, our_messages = decode_viser_frame(ours)
    assert our_messages == their_messages and len(our_messages) == 2
    lengths = [np.arange(7, dtype=np.float32).nbytes]
    assert _arrays(ours, lengths) == _arrays(theirs, lengths) == [np.arange(7, dtype=np.float32).tobytes()]


def test_each_window_is_encoded_once_for_every_tab():
    wire = BroadcastWire()
    window = [_pose(), _points()]
    frames = [wire.frame(window, client_id) for client_id in range(60)]
    assert wire.encoded == 1 and wire.served == 60
    assert all(f is frames[0] for f in frames)
    wire.frame([_pose(w=0.9)], 0)  # another window: encoded anew
    assert wire.encoded == 2


def test_a_tab_is_sent_nothing_of_the_poses_it_hides_and_everything_else():
    wire = BroadcastWire(shadowed_nodes=frozenset({"/board"}))
    wire.shadowing.add(3)
    pose_only = [_pose()]
    assert wire.frame(pose_only, 3) is None and wire.spared == 1
    assert wire.frame(pose_only, 4) is not None  # a viewer: it watches this very pose
    assert wire.frame([_pose(), _points()], 3) is not None  # the sphere's points it does show
    assert wire.frame([_pose("/ghosts/Q9")], 3) is not None  # a node it has no own copy of
    # end to end through the producer: the hidden pose never reaches the socket
    assert _send_through(_wire_producer(_infra._message_producer), pose_only, client_id=3, wire=wire) == []


class _Loop:
    """Records thread-safe calls instead of running them (viser's loop is not running here)."""

    def __init__(self) -> None:
        self.calls: list = []

    def call_soon_threadsafe(self, callback, *args) -> None:
        self.calls.append((callback, args))


def _buffers(loop: _Loop, n: int) -> list[AsyncMessageBuffer]:
    return [AsyncMessageBuffer(loop, persistent_messages=False) for _ in range(n)]


def test_many_tabs_poses_wake_viser_s_loop_once_and_flush_every_tab():
    loop = _Loop()
    buffers = _buffers(loop, 11)
    for b in buffers:  # as viser does it: a wake per message
        b.push(_pose())
    assert len(loop.calls) == 11
    loop.calls.clear()
    wakes = Wakes()
    assert all(wakes_module.known(b) for b in buffers)
    with wakes.held(buffers):
        assert all(b.atomic_counter == 1 for b in buffers)  # no producer takes a half-made window
        for b in buffers:
            b.push(_pose(w=0.7))
    assert [b.atomic_counter for b in buffers] == [0] * 11
    assert len(loop.calls) == 1 and wakes.wakes == 1
    callback, args = loop.calls[0]
    for b in buffers:
        b.message_event.clear()
    callback(*args)
    assert all(b.message_event.is_set() and b.flush_event.is_set() for b in buffers)


def test_tabs_refreshed_together_are_released_in_turn_and_woken_once():
    loop = _Loop()
    buffers = _buffers(loop, 3)
    wakes = Wakes()
    with wakes.together():
        for b in buffers:
            with wakes.held([b]):
                b.push(_points())
            assert b.atomic_counter == 0  # released at once: its producer may take it at its own next turn
        assert loop.calls == []
    assert len(loop.calls) == 1 and list(loop.calls[0][1][0]) == buffers
    with wakes.together():
        pass  # nothing held: no wake
    assert len(loop.calls) == 1
