"""The incremental deframer: raw byte chunks in, checked frame bodies (id | payload) or DecodeErrors out.

Invariants:
- A frame ends at each 0x00. Between two delimiters lies one COBS-encoded body; an empty one is idle
  fill (a sender may emit extra 0x00s, e.g. at boot, to flush a half-sent frame) and is skipped.
- A body is accepted only when its COBS is valid, it holds at least id + CRC, and the CRC-16/CCITT-FALSE
  over id + payload matches the little-endian CRC at its end.
- Damage costs only the frame it lands in: every error drops bytes up to the next 0x00 and decoding
  resumes there (a resync). `resyncs` counts the times a good frame followed damage.
- Memory is bounded: bytes after the last delimiter are kept only up to MAX_ENCODED_LEN; a longer run is
  reported once as `oversize` and skipped until the next delimiter.
- The piece before the very first delimiter of a stream is usually the tail of a frame sent before the
  reader attached; when it does not decode it is reported as `garbage` and counted in `partial_start`,
  not as a CRC or COBS error, so that attaching mid-stream does not look like a bad link.
"""

from __future__ import annotations

import binascii
from dataclasses import asdict, dataclass

from firmware_protocol.errors import DecodeError
from firmware_protocol.native.cobs import cobs_decode
from firmware_protocol.native.spec import MAX_ENCODED_LEN


@dataclass(slots=True)
class FrameCounters:
    """Running totals of one deframer (mutable state; `as_dict()` gives a snapshot)."""

    bytes: int = 0
    """Bytes fed."""
    frames: int = 0
    """Frames whose COBS and CRC were good."""
    crc_errors: int = 0
    cobs_errors: int = 0
    oversize: int = 0
    """Runs longer than the longest legal frame."""
    short_frames: int = 0
    """Frames too short to hold an id and a CRC."""
    partial_start: int = 0
    """1 when the stream began inside a frame (the reader attached mid-frame)."""
    resyncs: int = 0
    """Times a good frame followed one or more damaged ones."""
    dropped_bytes: int = 0
    """Bytes (delimiters included) thrown away with damaged frames."""

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class Deframer:
    """Splits a byte stream into checked frame bodies. Never raises on bad bytes."""

    def __init__(self, max_encoded_len: int = MAX_ENCODED_LEN) -> None:
        self.max_encoded_len = max_encoded_len
        self.counters = FrameCounters()
        self._pending = b""
        self._pos = 0
        """Stream offset of the first byte of _pending."""
        self._discarding = False
        self._first = True
        self._damaged = False

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[bytes | DecodeError]:
        """The bodies (id | payload, CRC removed) and errors completed by `chunk`, in stream order."""
        c = self.counters
        c.bytes += len(chunk)
        data = self._pending + chunk if self._pending else bytes(chunk)
        parts = data.split(b"\x00")
        tail = parts.pop()
        out: list[bytes | DecodeError] = []
        pos = self._pos
        crc_hqx = binascii.crc_hqx
        max_len = self.max_encoded_len
        for part in parts:
            n = len(part)
            if self._discarding:
                self._discarding = False
                c.dropped_bytes += n + 1
            elif n == 0:
                pass
            elif 4 <= n < 255:
                # Short frames cannot hold a 0xFF code, so COBS decodes in place: each code byte
                # becomes the zero it stands for, and the first (phantom) one is dropped.
                b = bytearray(part)
                i = 0
                while i < n:
                    step = b[i]
                    b[i] = 0
                    i += step
                if i != n:
                    out.append(self._error("cobs", "invalid COBS encoding", pos, n))
                elif crc_hqx(b[1 : n - 2], 0xFFFF) != b[n - 2] | (b[n - 1] << 8):
                    out.append(self._error("crc", "CRC mismatch", pos, n))
                else:
                    c.frames += 1
                    if self._damaged:
                        self._damaged = False
                        c.resyncs += 1
                    out.append(bytes(b[1 : n - 2]))
            else:
                out.append(self._decode_slow(part, pos))
            self._first = False
            pos += n + 1
        if self._discarding:
            c.dropped_bytes += len(tail)
            pos += len(tail)
            self._pending = b""
        elif len(tail) > max_len:
            out.append(self._error("oversize", f"no delimiter within {max_len} bytes", pos, len(tail) - 1))
            pos += len(tail)
            self._pending = b""
            self._discarding = True
        else:
            self._pending = tail
        self._pos = pos
        return out

    def _decode_slow(self, part: bytes, pos: int) -> bytes | DecodeError:
        n = len(part)
        if n > self.max_encoded_len:
            return self._error("oversize", f"frame of {n} bytes exceeds {self.max_encoded_len}", pos, n)
        if n < 4:
            return self._error("truncated", f"frame of {n} bytes cannot hold an id and a CRC", pos, n)
        body = cobs_decode(part)
        if body is None:
            return self._error("cobs", "invalid COBS encoding", pos, n)
        if len(body) < 3:
            return self._error("truncated", "frame body cannot hold an id and a CRC", pos, n)
        if binascii.crc_hqx(body[:-2], 0xFFFF) != body[-2] | (body[-1] << 8):
            return self._error("crc", "CRC mismatch", pos, n)
        self.counters.frames += 1
        if self._damaged:
            self._damaged = False
            self.counters.resyncs += 1
        return body[:-2]

    def _error(self, code: str, detail: str, pos: int, n: int) -> DecodeError:
        c = self.counters
        c.dropped_bytes += n + 1
        self._damaged = True
        if self._first and code != "oversize":
            c.partial_start += 1
            return DecodeError("garbage", "partial frame before the first delimiter (attached mid-frame?)", pos)
        if code == "crc":
            c.crc_errors += 1
        elif code == "cobs":
            c.cobs_errors += 1
        elif code == "oversize":
            c.oversize += 1
        else:
            c.short_frames += 1
        return DecodeError(code, detail, pos)
