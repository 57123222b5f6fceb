"""The device layer: a transport plus a dialect decoder, giving timestamped samples and events.

`Device.poll()` reads what the transport has and returns decoded values (Sample, BoardInfo,
Event, DecodeError). It has no threads and no timing policy: the pipeline calls it in a loop.
A decoder that raises (a bug, not bad bytes: those are values already) costs only the chunk it was
fed: the device returns a DecodeError for it, starts a fresh decoder and keeps the transport open.
A replayed recording's container damage (stretches its reader skipped) is returned and counted the same way.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any, Callable, Iterator

from firmware_protocol.errors import DecodeError
from studio.dialects import make_decoder
from studio.dialects.base import Decoder, DecodedItem
from studio.transports import open_transport
from studio.transports.base import Transport

log = logging.getLogger(__name__)

DECODER_FAULT = "decoder_fault"
"""The DecodeError code of a chunk the decoder raised on (the decoder was restarted after it)."""

RECORDING_DAMAGE = "recording_damage"
"""The DecodeError code of a damaged stretch a recording's reader skipped (a replay's container damage)."""

RawTap = Callable[[float, bytes], None]
"""Called with (host monotonic time in s, chunk) for every chunk read: the recorder's tap."""


SAMPLE_OPTIONS: dict[str, Any] = {"board_axes": True, "blank_unused": True, "uni_samples": True}
"""Decoder options for feeding calibration and fusion: NXP values turned back into board axes (the
firmware sends its frame's device axes), unused sensors sent as zeros made None, and MotionCal `Uni:`
lines used when a stream has no `Raw:` lines. `studio decode` leaves them off to show the wire as is."""


def decoder_for(dialect: str | None, transport: Transport | None = None, for_samples: bool = True,
                **options: Any) -> Decoder:
    """The decoder for an explicit dialect, the transport's known dialect, or auto-detection."""
    name = dialect if dialect not in (None, "auto") else (transport.dialect_hint if transport else None)
    if for_samples:
        options = {**SAMPLE_OPTIONS, **options}
    if name in (None, "auto"):
        from studio.dialects.auto import AutoDecoder

        return AutoDecoder(**options)
    return make_decoder(name, ignore_unknown=True, **options)


class Device:
    """One board: reads chunks, taps them to listeners, decodes them.

    decoder_factory: makes a fresh decoder for this link, used after the decoder raised (and by
      `reset_decoder`). Without one, a failed decoder's `reset()` is called when it has one.
    """

    def __init__(self, transport: Transport, decoder: Decoder,
                 decoder_factory: Callable[[], Decoder] | None = None) -> None:
        self.transport = transport
        self.decoder = decoder
        self.decoder_factory = decoder_factory
        self.taps: list[RawTap] = []
        self.bytes_read = 0
        self.decoder_faults = 0
        """Chunks the decoder raised on (each one also counted in stats()["errors"])."""
        self._retired = {"bytes": 0, "messages": 0, "errors": 0}
        """Counters of the decoders replaced so far, so stats() never goes backwards."""
        self._report = getattr(transport, "read_report", None)
        """A replay's `ReadReport`: its damage is errors like the decoder's, as `studio decode` counts them."""
        self._damage_due = list(_damage_errors(self._report))
        """The damage not yet returned by `poll`: it comes first, once a page watches (a replay waiting for
        one holds it, so the page that starts the replay hears of it)."""
        self._damage_noticed = False

    @classmethod
    def open(cls, url: str, dialect: str | None = None) -> "Device":
        transport = open_transport(url)
        try:
            return cls(transport, decoder_for(dialect, transport), lambda: decoder_for(dialect, transport))
        except Exception:
            transport.close()
            raise

    @property
    def url(self) -> str:
        return self.transport.info.url

    @property
    def dialect(self) -> str:
        return getattr(self.decoder, "dialect", "auto")

    @property
    def inner_decoder(self) -> Decoder:
        """The dialect's own decoder (the auto-detector's delegate once it has decided)."""
        return getattr(self.decoder, "delegate", None) or self.decoder

    def dialect_name(self) -> str:
        """The dialect actually spoken: the auto-detected one once detection has decided."""
        chosen = getattr(self.decoder, "chosen", None)
        if chosen is not None and getattr(chosen, "dialect", None):
            return chosen.dialect
        return self.dialect

    def take_damage_notice(self) -> str | None:
        """What the page should say of the damaged recording being replayed: once, after `poll` returned its
        damage (None then, and for an intact recording or a board)."""
        report = self._report
        if report is None or not report.damaged_records or self._damage_due or self._damage_noticed:
            return None
        self._damage_noticed = True
        return (f"This recording is damaged: {report.damaged_records} damaged stretches ({report.damaged_bytes} "
                "bytes) were skipped; they are counted in the errors.")

    def poll(self, timeout_s: float = 0.05, max_bytes: int = 65536) -> list[DecodedItem]:
        """Decodes whatever arrives within `timeout_s`; raises TransportClosed when the link is gone.

        The first poll of a damaged recording's replay returns its damage (a DecodeError per stretch skipped)
        instead of reading.
        """
        if self._damage_due and not getattr(self.transport, "waiting_for_page", False):
            due, self._damage_due = self._damage_due, []
            return due
        chunk = self.transport.read(max_bytes, timeout_s)
        if not chunk:
            return []
        host_t_s = time.monotonic()
        self.bytes_read += len(chunk)
        for tap in self.taps:
            tap(host_t_s, chunk)
        try:
            return self.decoder.feed(chunk, host_t_s)
        except Exception as exc:  # a decoder bug: lose this chunk, not the link
            return [self._decoder_failed(exc, len(chunk))]

    def _decoder_failed(self, exc: Exception, chunk_bytes: int) -> DecodeError:
        self.decoder_faults += 1
        # The first traceback is what a bug report needs; the same bug on every chunk must not flood the log.
        if self.decoder_faults == 1:
            log.exception("the %s decoder failed; restarting it", self.dialect)
        elif self.decoder_faults & (self.decoder_faults - 1) == 0:
            log.warning("the %s decoder has failed %d times (%s: %s)", self.dialect, self.decoder_faults,
                        type(exc).__name__, exc)
        dialect = self.dialect
        self.reset_decoder()
        self._retired["errors"] += 1
        return DecodeError(DECODER_FAULT, f"the {dialect} decoder failed on {chunk_bytes} bytes "
                                          f"({type(exc).__name__}: {exc}) and was restarted",
                           self.bytes_read - chunk_bytes)

    def reset_decoder(self) -> None:
        """Starts decoding afresh from the next bytes: a new decoder from the factory (or `reset()`)."""
        if self.decoder_factory is None:
            if hasattr(self.decoder, "reset"):
                self.decoder.reset()
            return
        try:
            old = self.decoder.stats()
        except Exception:  # a broken decoder may not even count: its counters are lost
            old = {}
        for key in self._retired:
            value = old.get(key, 0)
            self._retired[key] += value if isinstance(value, int) else 0
        self.decoder = self.decoder_factory()

    def write(self, data: bytes) -> None:
        self.transport.write(data)

    def stats(self) -> dict[str, Any]:
        """The decoder's counters, plus those of the decoders it replaced, and `decoder_faults`."""
        stats = dict(self.decoder.stats())
        for key, retired in self._retired.items():
            stats[key] = stats.get(key, 0) + retired
        stats["decoder_faults"] = self.decoder_faults
        if self._report is not None:
            stats["errors"] = stats.get("errors", 0) + self._report.damaged_records
            stats["damaged_records"] = self._report.damaged_records
            stats["damaged_bytes"] = self._report.damaged_bytes
        return stats

    def close(self) -> None:
        self.transport.close()


def _damage_errors(report) -> Iterator[DecodeError]:
    """A DecodeError per damaged stretch of a recording's `ReadReport` (none without one)."""
    if report is None:
        return
    for offset in report.damaged_at:
        yield DecodeError(RECORDING_DAMAGE, f"the recording is damaged: a stretch at byte {offset} was skipped "
                                            f"({report.damaged_bytes} damaged bytes in {report.damaged_records} "
                                            "stretches in all)", offset)


def decode_bytes_stream(chunks: Iterator[tuple[float | None, bytes]], dialect: str | None) -> Iterator[DecodedItem]:
    """Decodes (host time, chunk) pairs with one decoder, flushing it at the end of the stream."""
    decoder = decoder_for(dialect)
    for host_t_s, chunk in chunks:
        yield from decoder.feed(chunk, host_t_s)
    if hasattr(decoder, "flush"):
        yield from decoder.flush()


def decode_file(path: str | Path, dialect: str | None = None) -> list[DecodedItem]:
    """Every value in a recording or a plain raw-byte file."""
    from studio.recording import iter_file_chunks

    return list(decode_bytes_stream(iter_file_chunks(Path(path)), dialect))
