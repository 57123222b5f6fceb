"""The Transport interface: a byte pipe to a board, selected by URL.

A transport moves bytes and nothing else: framing and decoding live in the dialect decoders.
Report-based links (HID) unwrap their reports so that callers always see a byte stream.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable


class TransportError(Exception):
    """A transport could not be opened or has failed; the message is meant for people."""


class TransportClosed(TransportError):
    """The link went away (cable unplugged, port closed, end of a replay)."""


class EndOfStream(TransportClosed):
    """A finite source (a replay) has delivered everything: nothing to reconnect to."""


@dataclass(frozen=True, slots=True)
class TransportInfo:
    """One entry of `studio ports`: a URL that `open_transport` accepts, and what it is."""

    url: str
    kind: str
    """serial, hid-sensor, hid-raw, sim or replay."""
    description: str = ""
    vid: int | None = None
    pid: int | None = None
    serial_number: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"url": self.url, "kind": self.kind, "description": self.description}
        if self.vid is not None:
            out["vid"] = self.vid
        if self.pid is not None:
            out["pid"] = self.pid
        if self.serial_number is not None:
            out["serial_number"] = self.serial_number
        return out


@runtime_checkable
class Transport(Protocol):
    """A byte pipe to one board.

    - `read(max_bytes, timeout_s)` returns what arrived, or b"" after `timeout_s` with nothing.
      It raises `TransportClosed` once the link is gone for good.
    - `write(data)` sends bytes to the board (commands, calibrations).
    - `close()` is idempotent.
    """

    info: TransportInfo
    dialect_hint: str | None
    """The dialect this transport is known to carry (sim, HID sensor), or None to auto-detect."""

    def read(self, max_bytes: int = 4096, timeout_s: float = 0.1) -> bytes: ...

    def write(self, data: bytes) -> None: ...

    def close(self) -> None: ...
