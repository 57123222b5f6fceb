"""Session recordings: the raw byte stream with host timestamps, in independently checked records.

File layout (all integers little-endian):

    magic   b"SFSREC1\\n"                      8 bytes
    record  b"SR" | type u8 | length u32 | host_t_s f64 | payload | crc32 u32
    ...

The first record is the header (type H: JSON with device URL, dialect, software versions,
calibration, notes and, from the studio's pipeline, the board's calibration key `board_key` and
`board_key_source`; the writer adds the wall-clock start `started_utc` and the `host` name). Then
data records (type D: raw bytes exactly as read), marks (type M: JSON, e.g. {"gap": "link lost"}, a
user's marker, or {"board_key", "board_key_source"} from `studio record`, which starts before the board says
who it is) and a closing record (type E) on a clean stop.
Each record carries a CRC-32 over everything before it, so damage costs only that record: a
reader resynchronises on the next b"SR". A file killed mid-write replays up to its last flush.
"""

from __future__ import annotations

import json
import socket
import struct
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterator

MAGIC = b"SFSREC1\n"
RECORD_MARK = b"SR"
_HEAD = struct.Struct("<2sBId")
_CRC = struct.Struct("<I")
MAX_RECORD_BYTES = 1 << 20
"""No single read is larger than this; a longer length field means a damaged record."""

HEADER, DATA, MARK, END = b"H"[0], b"D"[0], b"M"[0], b"E"[0]
RAW_CHUNK_BYTES = 65536


@dataclass(frozen=True, slots=True)
class Record:
    kind: int
    """HEADER, DATA, MARK or END."""
    host_t_s: float
    """Host monotonic seconds since the recording started."""
    payload: bytes
    offset: int
    """Byte offset of the record in the file."""

    @property
    def end(self) -> int:
        """Byte offset just past this record: where the next one starts."""
        return self.offset + _HEAD.size + len(self.payload) + _CRC.size

    def json(self) -> dict[str, Any]:
        return json.loads(self.payload.decode("utf-8"))


@dataclass(frozen=True, slots=True)
class ReadReport:
    """How a recording read went: records read, bytes skipped as damage, and where reading stopped."""

    records: int
    damaged_bytes: int
    damaged_at: tuple[int, ...]
    end_offset: int
    clean_end: bool
    """True when the recording was closed properly (an END record was found last)."""

    @property
    def damaged_records(self) -> int:
        """Damaged stretches skipped: each is one or more records lost, or bytes that belong to no record."""
        return len(self.damaged_at)


def encode_record(kind: int, host_t_s: float, payload: bytes) -> bytes:
    head = _HEAD.pack(RECORD_MARK, kind, len(payload), host_t_s)
    return head + payload + _CRC.pack(zlib.crc32(payload, zlib.crc32(head)))


class RecordingWriter:
    """Writes one recording. Not thread-safe: the pipeline's writer thread owns it.

    opener: opens the file for writing (default: `open(path, "wb")`). The pipeline passes one that
      refuses to overwrite; tests pass one that fails like a full disk.
    Every write raises OSError as the file does; after one, `abort()` closes what was written so far,
    which replays up to the last complete record.
    """

    def __init__(self, path: str | Path, header: dict[str, Any],
                 opener: Callable[[Path], BinaryIO] | None = None) -> None:
        self.path = Path(path)
        self._f: BinaryIO = opener(self.path) if opener is not None else open(self.path, "wb")
        self._t0 = time.monotonic()
        self.bytes_recorded = 0
        """Raw stream bytes handed to the file (payloads only)."""
        self.bytes_written = 0
        """Everything handed to the file, framing included."""
        self.chunks = 0
        # where and when, for the report a lab files (`studio.analysis.provenance`); a caller's keys win
        header = {"format": "sensor-fusion-studio recording", "version": 1,
                  "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                  "host": socket.gethostname(), **header}
        try:
            self._write(MAGIC)
            self._write(encode_record(HEADER, 0.0, json.dumps(header, default=str).encode("utf-8")))
            self.flush()
        except BaseException:
            self.abort()
            raise

    def _write(self, data: bytes) -> None:
        self._f.write(data)
        self.bytes_written += len(data)

    def relative(self, host_t_s: float | None) -> float:
        return (host_t_s if host_t_s is not None else time.monotonic()) - self._t0

    def write_data(self, host_t_s: float | None, chunk: bytes) -> None:
        for i in range(0, len(chunk), MAX_RECORD_BYTES):
            self._write(encode_record(DATA, self.relative(host_t_s), chunk[i:i + MAX_RECORD_BYTES]))
        self.bytes_recorded += len(chunk)
        self.chunks += 1

    def write_mark(self, host_t_s: float | None, info: dict[str, Any]) -> None:
        self._write(encode_record(MARK, self.relative(host_t_s), json.dumps(info, default=str).encode("utf-8")))

    def flush(self) -> None:
        self._f.flush()

    @property
    def closed(self) -> bool:
        return self._f.closed

    def close(self) -> None:
        """Ends the recording cleanly (an END record); the file is closed even when that write fails."""
        if self._f.closed:
            return
        try:
            self._write(encode_record(END, self.relative(None), b"{}"))
            self._f.flush()
        finally:
            self._f.close()

    def abort(self) -> None:
        """Closes the file after a failed write, without an END record (the recording did not end cleanly).

        Whatever the file could not take is lost; an error while closing is dropped, as the write that
        failed has already said what went wrong.
        """
        if self._f.closed:
            return
        try:
            self._f.close()
        except OSError:
            pass


MAGIC_BYTES_MAY_DIFFER = 2
"""A start differing from MAGIC in at most this many bytes is a recording with a damaged magic (a raw
stream matching 6 of its 8 bytes by chance is not to be expected)."""
_FIRST_RECORD = RECORD_MARK + bytes([HEADER])
"""What follows the magic of every recording: the header record's start."""


def looks_like_recording(start: bytes) -> bool:
    """True when `start` (a file's first bytes, at least `len(MAGIC) + 3` of them where the file has them)
    begins a recording: the magic, or a damaged magic (a few bytes off, or followed by the header record)."""
    head = start[:len(MAGIC)]
    if head == MAGIC:
        return True
    if len(head) < len(MAGIC):
        return False
    differing = sum(a != b for a, b in zip(head, MAGIC))
    return differing <= MAGIC_BYTES_MAY_DIFFER or start[len(MAGIC):len(MAGIC) + len(_FIRST_RECORD)] == _FIRST_RECORD


def is_recording(path: str | Path) -> bool:
    """True when the file is a studio recording, its magic damaged or not (`iter_records` counts that damage)."""
    with open(path, "rb") as f:
        return looks_like_recording(f.read(len(MAGIC) + len(_FIRST_RECORD)))


def iter_records(path: str | Path, report: list | None = None) -> Iterator[Record]:
    """Every intact record of a recording; damaged stretches (a damaged magic included) are skipped.

    The `ReadReport` is appended to `report` when the iteration ends, or when it is closed early (then it
    covers the bytes read so far), so a reader that stops at a limit still knows the damage it went through.
    """
    data = Path(path).read_bytes()
    if not looks_like_recording(data[:len(MAGIC) + len(_FIRST_RECORD)]):
        raise ValueError(f"{path} is not a studio recording (no {MAGIC!r} at the start)")
    pos, n = len(MAGIC), 0
    damaged: list[int] = []
    damaged_bytes = 0
    if not data.startswith(MAGIC):  # a damaged magic is damage like any other: counted, and read past
        damaged.append(0)
        damaged_bytes += len(MAGIC)
    clean_end = False
    end = len(data)
    try:
        while pos < end:
            if pos + _HEAD.size + _CRC.size > end:
                damaged.append(pos)
                damaged_bytes += end - pos
                break
            mark, kind, length, host_t_s = _HEAD.unpack_from(data, pos)
            stop = pos + _HEAD.size + length
            ok = (mark == RECORD_MARK and length <= MAX_RECORD_BYTES and stop + _CRC.size <= end
                  and _CRC.unpack_from(data, stop)[0] == zlib.crc32(data[pos + _HEAD.size:stop],
                                                                     zlib.crc32(data[pos:pos + _HEAD.size])))
            if not ok:
                nxt = data.find(RECORD_MARK, pos + 1)
                nxt = end if nxt < 0 else nxt
                damaged.append(pos)
                damaged_bytes += nxt - pos
                pos = nxt
                continue
            record = Record(kind, host_t_s, data[pos + _HEAD.size:stop], pos)
            n += 1
            clean_end = kind == END
            pos = stop + _CRC.size
            yield record
    finally:
        if report is not None:
            report.append(ReadReport(n, damaged_bytes, tuple(damaged), pos, clean_end))


def read_header(path: str | Path) -> dict[str, Any]:
    for record in iter_records(path):
        if record.kind == HEADER:
            return record.json()
        break
    return {}


def iter_file_chunks(path: Path, report: list | None = None) -> Iterator[tuple[float | None, bytes]]:
    """(host time, raw chunk) pairs of a recording, or of a plain raw-byte file (host time None)."""
    if is_recording(path):
        records = iter_records(path, report)
        try:
            for record in records:
                if record.kind == DATA:
                    yield record.host_t_s, record.payload
        finally:
            records.close()  # a reader that stops early still gets its report, on any Python
        return
    with open(path, "rb") as f:
        while chunk := f.read(RAW_CHUNK_BYTES):
            yield None, chunk
