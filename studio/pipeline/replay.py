"""Replay control: pause, play, speed, seek and open a recording, on the reader thread, and the replay's state."""

from __future__ import annotations

from typing import Any, Callable

from studio.pipeline.command_table import (Connect, OpenReplay, PageConnected, PauseReplay, PlayReplay, ReplaySpeed,
                                           Seek)
from studio.session_list import recording_in
from studio.transports.replay import replay_url


def replay_state(transport, fused_to_end: bool) -> dict[str, Any] | None:
    """What `StudioSnapshot.replay` says about a recording being replayed (None: the source is no recording).
    fused_to_end: the reader fused all it read and had read to the end (`Reader.fused_to_end`): the transport
    is at its end as soon as it hands over its last bytes, before their samples are fused."""
    if not hasattr(transport, "seek"):
        return None
    return {"position_s": transport.position_s, "duration_s": transport.duration_s, "fraction": transport.position,
            "speed": transport.speed, "paused": transport.paused, "at_end": transport.at_end and fused_to_end,
            "waiting_for_page": transport.waiting_for_page, "file": transport.path.name, "note": transport.note,
            "markers": transport.markers}


class ReplayControl:
    """Runs the replay commands against the source the reader has open (a replay transport has `seek`).

    link: the reader (its `device`, `dialect_request`, `connect` and `restart_fusion`).
    recording_path(): the file being recorded to, or None (a replay cannot replace a recording's source).
    """

    def __init__(self, link: Any, recordings_dir: str, recording_path: Callable[[], Any],
                 notify: Callable[[str, str], None]) -> None:
        self._link = link
        self._recordings_dir = recordings_dir
        self._recording_path = recording_path
        self._notify = notify
        self.page_seen = False
        """A page has connected: a replay that waits for one (`wait=page`) plays as soon as it opens."""

    def opened(self, device: Any) -> None:
        """The reader opened `device`: a replay waiting for a page that came already plays."""
        if self.page_seen and hasattr(device.transport, "page_connected"):
            device.transport.page_connected()  # the page came before the replay was open

    def _transport(self):
        device = self._link.device
        return device.transport if device is not None else None

    def _replay(self):
        transport = self._transport()
        if transport is None or not hasattr(transport, "seek"):
            raise ValueError("the source is not a recording")
        return transport

    def page_connected(self, command: PageConnected) -> None:
        self.page_seen = True
        transport = self._transport()
        if transport is not None and hasattr(transport, "page_connected"):
            transport.page_connected()  # a live board has nothing to start: not an error

    def pause(self, command: PauseReplay) -> None:
        self._replay().pause(True)

    def play(self, command: PlayReplay) -> None:
        transport = self._replay()
        if transport.at_end:  # Play at the end plays it again, rather than nothing
            self._moved(lambda: transport.seek(0.0))
        transport.pause(False)

    def speed(self, command: ReplaySpeed) -> None:
        self._replay().set_speed(command.speed)

    def seek(self, command: Seek) -> None:
        transport = self._replay()
        if command.at_s is not None:
            at_s = command.at_s
            if not 0.0 <= at_s <= transport.duration_s:
                raise ValueError(f"seek time must be between 0 and {transport.duration_s:.1f} s")
            self._moved(lambda: transport.seek_s(at_s))
        else:
            fraction = command.fraction
            if not 0.0 <= fraction <= 1.0:
                raise ValueError("seek position must be between 0 and 1")
            self._moved(lambda: transport.seek(fraction))

    def _moved(self, move: Callable[[], None]) -> None:
        """Moves the replay; decoding, calibration and fusion run again from the raw bytes at the new position."""
        from studio.device import decoder_for

        device = self._link.device
        move()
        device.decoder = decoder_for(self._link.dialect_request, device.transport)
        self._link.restart_fusion()

    def open(self, command: OpenReplay) -> None:
        """Replays the named file of the recordings folder in place of the current source (checked: see session_list)."""
        path = recording_in(self._recordings_dir, command.file_name)
        recording = self._recording_path()
        if recording is not None:
            raise ValueError(f"recording to {recording}; stop the recording first")
        self._link.connect(Connect(replay_url(path)))  # paused at 0 until Play, as `studio replay`
        self._notify("info", f"Replaying {path.name}")
