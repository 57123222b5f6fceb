"""The decoder interface shared by every dialect, and the board-clock unwrapper they all use."""

from __future__ import annotations

from typing import Any, Protocol

from firmware_protocol.errors import DecodeError
from studio.samples import BoardInfo, Event, Sample

DecodedItem = Sample | BoardInfo | Event | DecodeError


class Decoder(Protocol):
    """Raw chunks in, values out. Never raises on bad bytes; counts them instead."""

    dialect: str

    def feed(self, chunk: bytes, host_t_s: float | None = None) -> list[DecodedItem]:
        """Decode what `chunk` completes; `host_t_s` is when the chunk was read (stamped on samples)."""
        ...

    def stats(self) -> dict[str, Any]:
        """Counters: at least `bytes`, `messages`, `errors`; dialects add their own (crc_errors, seq_gaps...)."""
        ...


class BoardClock:
    """Unwraps a wrapping board counter into seconds since the first message.

    `tick_s` is the duration of one count (1e-6 for a microsecond timer); `wrap_bits` the counter
    width. A backwards step of more than half the range is taken as a wrap, a smaller one as a
    reordered or repeated timestamp (returned as is, and counted in `backwards`).
    """

    def __init__(self, tick_s: float, wrap_bits: int = 32) -> None:
        self.tick_s = tick_s
        self.modulus = 1 << wrap_bits
        self._first: int | None = None
        self._last: int | None = None
        self._offset_counts = 0
        self.wraps = 0
        self.backwards = 0

    def unwrap(self, counts: int) -> float:
        counts %= self.modulus
        if self._first is None:
            self._first = counts
        elif self._last is not None and counts < self._last:
            if self._last - counts > self.modulus // 2:
                self._offset_counts += self.modulus
                self.wraps += 1
            else:
                self.backwards += 1
        self._last = counts
        return (counts + self._offset_counts - self._first) * self.tick_s


class SeqCounter:
    """Counts gaps in a wrapping sequence number (`seq_gaps` = number of missing messages)."""

    def __init__(self, wrap_bits: int = 16) -> None:
        self.modulus = 1 << wrap_bits
        self._last: int | None = None
        self.seq_gaps = 0
        self.gap_events = 0

    def update(self, seq: int) -> int:
        """Registers `seq`; returns how many messages were missing before it (0 when in order)."""
        missing = 0
        if self._last is not None:
            step = (seq - self._last) % self.modulus
            if step == 0:
                missing = 0
            elif step < self.modulus // 2:
                missing = step - 1
        if missing:
            self.seq_gaps += missing
            self.gap_events += 1
        self._last = seq
        return missing
