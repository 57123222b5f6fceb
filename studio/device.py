"""The device layer: a transport plus a dialect decoder, giving timestamped samples and events.

`Device.poll()` reads what the transport has and returns decoded values (Sample, BoardInfo,
Event, DecodeError). It has no threads and no timing policy: the pipeline calls it in a loop.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Iterator

from studio.dialects import make_decoder
from studio.dialects.base import Decoder, DecodedItem
from studio.transports import open_transport
from studio.transports.base import Transport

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
    """One board: reads chunks, taps them to listeners, decodes them."""

    def __init__(self, transport: Transport, decoder: Decoder) -> None:
        self.transport = transport
        self.decoder = decoder
        self.taps: list[RawTap] = []
        self.bytes_read = 0

    @classmethod
    def open(cls, url: str, dialect: str | None = None) -> "Device":
        transport = open_transport(url)
        try:
            return cls(transport, decoder_for(dialect, transport))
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

    def poll(self, timeout_s: float = 0.05, max_bytes: int = 65536) -> list[DecodedItem]:
        """Decodes whatever arrives within `timeout_s`; raises TransportClosed when the link is gone."""
        chunk = self.transport.read(max_bytes, timeout_s)
        if not chunk:
            return []
        host_t_s = time.monotonic()
        self.bytes_read += len(chunk)
        for tap in self.taps:
            tap(host_t_s, chunk)
        return self.decoder.feed(chunk, host_t_s)

    def write(self, data: bytes) -> None:
        self.transport.write(data)

    def stats(self) -> dict[str, Any]:
        return dict(self.decoder.stats())

    def close(self) -> None:
        self.transport.close()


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
