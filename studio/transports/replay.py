"""replay:// — a recording's byte stream, with its original pacing or as fast as it is read.

URL: replay://PATH?speed=1 (real time; 2 = twice as fast) or speed=max. A relative PATH is
relative to the working directory (replay://session.sfr, replay:///abs/path.sfr). The end of the
recording closes the transport (TransportClosed), as an unplugged board would; `loop=1` starts
over instead, and `hold=1` pauses there. `wait=page` starts paused at 0 until the pipeline says a page
connected (nobody misses the beginning, nor a damaged recording's notice); with `paused=1` too it stays paused
there until Play (`studio replay` and a recording opened from the Replay tab: `replay_url`). A seek plays the SEEK_LEAD_S
before its position at once, paused or not, so that fusion has settled on the moment sought at once
(not "No pose yet" until Play); the chart begins at the position sought (`in_lead_in`). What the recording reader skipped as damage is `read_report`.
"""

from __future__ import annotations

import bisect
import time
from pathlib import Path

from studio.markers import Marker, marker_text, recording_note
from studio.recording import DATA, MARK, ReadReport, iter_records, read_header
from studio.transports import split_url
from studio.transports.base import EndOfStream, TransportClosed, TransportError, TransportInfo

SEEK_LEAD_S = 1.0
"""Recording time played at once before a seek's position, s: the estimators settle on the moment sought
and the charts show the second before it (default 1)."""


class ReplayTransport:
    """Plays the data records of a recording; `header` is the recording's header."""

    def __init__(self, url: str) -> None:
        location, query = split_url(url)
        self.path = Path(location)
        if not self.path.exists():
            raise TransportError(f"replay://: {self.path} does not exist")
        speed = query.get("speed", "1")
        try:
            self.speed: float | None = None if speed == "max" else float(speed)
        except ValueError:
            raise TransportError(f"replay://: speed must be a number or 'max', not {speed!r}") from None
        if self.speed is not None and self.speed <= 0:
            raise TransportError("replay://: speed must be positive")
        self.loop = _flag(query, "loop")
        self.hold = _flag(query, "hold")
        """At the end, pause there (so the page can seek back) instead of ending the stream."""
        try:
            self.header = read_header(self.path)
            report: list = []
            records = [r for r in iter_records(self.path, report) if r.kind in (DATA, MARK)]
        except ValueError as exc:
            raise TransportError(f"replay://: {exc}") from None
        self.read_report: ReadReport = report[0]
        """The recording reader's damage: what `studio decode` counts, the device layer reports as errors."""
        self._records = [r for r in records if r.kind == DATA]
        self.markers = _markers(records, self._records[0].host_t_s if self._records else 0.0)
        """The user's markers, on this replay's timeline (s from the first data record)."""
        self.note = recording_note(self.header)
        self.dialect_hint = self.header.get("dialect") or _dialect_from_marks(records)
        self.info = TransportInfo(url=url, kind="replay", description=f"Replay of {self.path.name}",
                                  extra=recorded_board(self.header, records))
        self._index = 0
        self._lead_until = 0
        """Records before this index are played at once, paused or not (a seek's lead-in)."""
        self._start: float | None = None
        self._pending = b""
        self._closed = False
        self.waiting_for_page = query.get("wait", "") == "page"
        """Paused at 0 until `page_connected()`; any play, pause or seek ends the wait too."""
        self._until_play = _flag(query, "paused")
        """`paused=1`: paused at 0 until Play (`pause(False)`), a page connecting or not."""
        self.paused = self.waiting_for_page or self._until_play
        """Nothing is played but a seek's lead-in."""

    @property
    def duration_s(self) -> float:
        return self._records[-1].host_t_s - self._records[0].host_t_s if self._records else 0.0

    @property
    def _shown_index(self) -> int:
        # during a seek's lead-in the position is the one sought, not the lead-in's
        return max(self._index, self._lead_until)

    @property
    def position(self) -> float:
        """Fraction of the data records played (0..1)."""
        return self._shown_index / len(self._records) if self._records else 1.0

    def set_speed(self, speed: float | None) -> None:
        """Changes the pace from the current position on (None: as fast as possible)."""
        if speed is not None and speed <= 0:
            raise ValueError("speed must be positive")
        self.speed = speed
        self._start = None

    def pause(self, paused: bool) -> None:
        self.paused = paused
        self.waiting_for_page = False
        self._start = None  # resuming continues from here, not from where the clock would be

    @property
    def position_s(self) -> float:
        """Where the replay is, s from its first data record (during a seek's lead-in: the position sought)."""
        return self._time_at(self._shown_index)

    @property
    def in_lead_in(self) -> bool:
        """True while a seek's lead-in is played (what it decodes is fused, not charted)."""
        return self._index < self._lead_until

    @property
    def played_s(self) -> float:
        """The time of the data being played now, s (as `position_s`, but in a lead-in too): what the
        chart's time axis anchors on."""
        return self._time_at(self._index)

    def _time_at(self, index: int) -> float:
        if not self._records:
            return 0.0
        i = min(index, len(self._records) - 1)
        return self._records[i].host_t_s - self._records[0].host_t_s

    @property
    def at_end(self) -> bool:
        """True once every data record has been played."""
        return self._index >= len(self._records)

    def page_connected(self) -> None:
        """Starts a replay that waits for a page (`wait=page`), unless it waits for Play (`paused=1`): then it
        only ends the wait for a page (which holds a damaged recording's notice); otherwise changes nothing."""
        if self.waiting_for_page:
            self.pause(self._until_play)

    def seek(self, fraction: float) -> None:
        """Continues from `fraction` (0..1) of the recording; pacing restarts from there."""
        self._go_to(int(fraction * len(self._records)))

    def seek_s(self, at_s: float) -> None:
        """Continues from the first data record at or after `at_s` (s on the timeline of `position_s`)."""
        t0 = self._records[0].host_t_s if self._records else 0.0
        self._go_to(bisect.bisect_left(self._records, at_s + t0 - 1e-9, key=lambda r: r.host_t_s))

    def _go_to(self, index: int) -> None:
        index = max(0, min(len(self._records), index))
        self._lead_until = index
        if self._records:  # the end too: its last second is shown
            lead_from_s = self._records[min(index, len(self._records) - 1)].host_t_s - SEEK_LEAD_S
            index = bisect.bisect_left(self._records, lead_from_s, hi=index, key=lambda r: r.host_t_s)
        self._index = index
        self.waiting_for_page = False
        self._start = None
        self._pending = b""

    def _due(self, record) -> bool:
        if self.speed is None:
            return True
        t0 = self._records[0].host_t_s
        if self._start is None:
            self._start = time.monotonic() - (record.host_t_s - t0) / self.speed
        return time.monotonic() - self._start >= (record.host_t_s - t0) / self.speed

    def read(self, max_bytes: int = 4096, timeout_s: float = 0.1) -> bytes:
        if self._closed:
            raise TransportClosed("replay closed")
        deadline = time.monotonic() + timeout_s
        if self.paused and self._index >= self._lead_until:
            time.sleep(timeout_s)
            return b""
        while not self._pending:
            if self._index >= len(self._records):
                if self.loop and self._records:
                    self.seek(0.0)
                    continue
                if self.hold:
                    self.paused = True
                    return b""
                raise EndOfStream(f"end of recording {self.path.name}")
            record = self._records[self._index]
            if self._index < self._lead_until or self._due(record):  # a lead-in is not paced
                self._pending = record.payload
                self._index += 1
                break
            now = time.monotonic()
            if now >= deadline:
                return b""
            time.sleep(min(0.005, deadline - now))
        out, self._pending = self._pending[:max_bytes], self._pending[max_bytes:]
        return out

    def write(self, data: bytes) -> None:
        """A recording cannot take commands; they are dropped (the board is not there)."""

    def close(self) -> None:
        self._closed = True


def replay_url(path: Path, speed: str = "1", loop: bool = False) -> str:
    """The URL the studio opens a recording with (`studio replay`, the Replay tab): paused at 0 until Play;
    at the end it pauses there (so the page can seek back, or Play starts over) unless `loop`."""
    return f"replay://{path.resolve()}?speed={speed}&wait=page&paused=1" + ("&loop=1" if loop else "&hold=1")


def _flag(query: dict[str, str], name: str) -> bool:
    """A yes/no option of the URL's query (absent: no)."""
    return query.get(name, "0") in ("1", "true", "yes")


def recorded_board(header: dict, records=()) -> dict[str, str]:
    """The recorded board's calibration key, for `BoardInfo.identity` (empty when the recording cannot say):
    the header's `board_key` (a recording started from the page), else the first mark that names it (`studio
    record`, which starts before the board has said who it is: `RecordingListener.name_board`), else, for an
    older recording of the simulator, the key its `sim://` URL gives (profile and seed, as
    `studio.transports.sim` names it). records: the recording's records (its marks are looked at)."""
    for named in (header, *(board_mark(r) for r in records if r.kind == MARK)):
        key = named.get("board_key")
        if isinstance(key, str) and key:
            return {"recorded_board_key": key, "recorded_board_key_source": str(named.get("board_key_source") or "")}
    device = header.get("device")
    if isinstance(device, str) and device.startswith("sim://"):
        from studio.transports.sim import sim_link_extra

        extra = sim_link_extra(device)
        return extra or {}
    return {}


def board_mark(record) -> dict:
    """A mark record's board key fields ({"board_key", "board_key_source"}; empty for any other mark)."""
    try:
        info = record.json()
    except ValueError:  # a damaged mark names nothing
        return {}
    return info if isinstance(info, dict) and "board_key" in info else {}


def _markers(records, t0_s: float) -> tuple[Marker, ...]:
    """The user's markers among the recording's marks, numbered in order, timed from the first data record."""
    found = []
    for record in records:
        if record.kind != MARK:
            continue
        try:
            text = marker_text(record.json())
        except ValueError:  # a damaged mark is not worth failing the replay over
            continue
        if text is not None:
            found.append(Marker(len(found) + 1, max(0.0, record.host_t_s - t0_s), text))
    return tuple(found)


def _dialect_from_marks(records) -> str | None:
    """The dialect the recording session's device layer used, from its link marks (None: auto-detect)."""
    for record in records:
        if record.kind == MARK:
            dialect = record.json().get("link", {}).get("dialect")
            if dialect and dialect != "auto":
                return dialect
    return None
