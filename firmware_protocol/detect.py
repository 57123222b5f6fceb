"""Dialect sniffing: which wire protocol (native, nxp, motioncal) a byte stream speaks, from its first bytes.

Each candidate is scored by decoding the bytes its own way and measuring how much of the stream
that explains: `valid` well-formed messages and `coverage`, the fraction of bytes (after the first
delimiter) that lie inside them. A real stream is explained almost completely by one dialect and
hardly at all by the others; noise is explained by none. `Detector` decides as soon as one
dialect is clearly ahead, and at the latest after `DetectParams.max_bytes` bytes or
`max_seconds` of stream time (time is the caller's: this layer has no clock).
"""

from __future__ import annotations

import binascii
from dataclasses import dataclass, field
from typing import Mapping

from firmware_protocol import motioncal, nxp

DIALECTS = ("native", "nxp", "motioncal")

_TEXT_KEYWORDS = (motioncal.RawLine, motioncal.UniLine, motioncal.CalLine, motioncal.OrientationLine,
                  motioncal.QuaternionLine, motioncal.CalibrationStatusLine)


@dataclass(frozen=True, slots=True)
class DetectParams:
    """When the detector decides."""

    max_bytes: int = 2048
    """Decide at the latest after this many bytes (default 2048). Raising it helps slow or sparse
    streams; lowering it decides sooner on guesswork."""
    max_seconds: float = 1.0
    """Decide at the latest this long after the first chunk, s (default 1, needs the caller's time)."""
    early_messages: int = 3
    """Valid messages the leader needs for an early decision (default 3). Lower decides faster, with
    more risk on noisy links."""
    early_coverage: float = 0.75
    """Fraction of bytes the leader must explain for an early decision (default 0.75)."""
    rescore_bytes: int = 64
    """Re-score only after this many new bytes (keeps one-byte feeds cheap)."""


@dataclass(frozen=True, slots=True)
class Score:
    """How well one dialect explains a buffer."""

    dialect: str
    valid: int
    """Well-formed messages found."""
    invalid: int
    """Delimited pieces that did not decode."""
    coverage: float
    """Fraction (0..1) of the bytes after the first delimiter that lie in valid messages."""

    @property
    def strength(self) -> float:
        """Coverage weighted by how many messages back it (saturates at 4 messages)."""
        return self.coverage * min(1.0, self.valid / 4.0)


@dataclass(frozen=True, slots=True)
class Detection:
    """The chosen dialect (None: nothing recognised), a confidence 0..1 and a plain-language reason."""

    dialect: str | None
    confidence: float
    reason: str
    bytes_examined: int = 0
    scores: Mapping[str, Score] = field(default_factory=dict)

    def to_json(self) -> dict:
        return {"kind": "detection", "dialect": self.dialect, "confidence": round(self.confidence, 3),
                "reason": self.reason, "bytes_examined": self.bytes_examined}


# --------------------------------------------------------------------------------------------------
# Scorers


def score_nxp(data: bytes) -> Score:
    """Segments between 0x7E delimiters, un-escaped and decoded with the NXP length tables."""
    flags = [i for i, b in enumerate(data) if b == nxp.FLAG]
    if len(flags) < 2:
        return Score("nxp", 0, 0, 0.0)
    valid = invalid = covered = 0
    for start, end in zip(flags, flags[1:]):
        if end == start + 1:
            continue  # back-to-back end/start
        raw = data[start + 1:end]
        payload = raw.replace(b"\x7d\x5e", b"\x7e").replace(b"\x7d\x5d", b"\x7d")
        if isinstance(nxp.decode_packet(payload), nxp.DecodeError):
            invalid += 1
        else:
            valid += 1
            covered += len(raw) + 2
    span = flags[-1] - flags[0] + 1
    return Score("nxp", valid, invalid, min(1.0, covered / span))


def _cobs_decode(enc: bytes) -> bytes | None:
    out = bytearray()
    i, n = 0, len(enc)
    while i < n:
        code = enc[i]
        end = i + code
        if code == 0 or end > n:
            return None
        out += enc[i + 1:end]
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def native_frame_ok(frame: bytes) -> bool:
    """True when `frame` (without its 0x00 delimiter) is COBS with an id+payload+CRC-16/CCITT-FALSE body.

    Implemented here, on purpose independent of firmware_protocol.native (written concurrently), from
    its published framing: COBS-encoded bodies contain no 0x00; the last two decoded bytes are
    `binascii.crc_hqx(id + payload, 0xFFFF)`, little-endian.
    """
    body = _cobs_decode(frame)
    if body is None or len(body) < 3:
        return False
    return binascii.crc_hqx(body[:-2], 0xFFFF) == int.from_bytes(body[-2:], "little")


def score_native(data: bytes) -> Score:
    """Segments between 0x00 delimiters checked for COBS and CRC (the first one may be a partial frame)."""
    zeros = [i for i, b in enumerate(data) if b == 0]
    if not zeros:
        return Score("native", 0, 0, 0.0)
    valid = invalid = covered = 0
    first = data[:zeros[0]]
    lead_ok = bool(first) and native_frame_ok(first)
    if lead_ok:
        valid += 1
        covered += len(first) + 1
    for start, end in zip(zeros, zeros[1:]):
        seg = data[start + 1:end]
        if not seg:
            continue
        if native_frame_ok(seg):
            valid += 1
            covered += len(seg) + 1
        else:
            invalid += 1
    span = zeros[-1] + 1 if lead_ok else zeros[-1] - zeros[0]
    return Score("native", valid, invalid, min(1.0, covered / span) if span > 0 else 0.0)


def score_motioncal(data: bytes) -> Score:
    """CR/LF-terminated lines recognised as Raw:/Uni:/Cal1:/Cal2:/Orientation:/Quaternion:/Calibration:."""
    ends = [i for i, b in enumerate(data) if b in (0x0D, 0x0A)]
    if not ends:
        return Score("motioncal", 0, 0, 0.0)
    valid = invalid = covered = 0
    starts = [0] + [e + 1 for e in ends[:-1]]
    lead_ok = False
    for n, (start, end) in enumerate(zip(starts, ends)):
        raw = data[start:end]
        if not raw:
            continue
        msg = None
        if all(0x20 <= c <= 0x7E or c == 0x09 for c in raw):
            msg = motioncal.parse_line(raw.decode("ascii"))
        if isinstance(msg, _TEXT_KEYWORDS):
            valid += 1
            covered += len(raw) + 1
            lead_ok = lead_ok or n == 0
        elif n > 0 and not isinstance(msg, motioncal.TextLine):
            invalid += 1
    span = ends[-1] + 1 if lead_ok else ends[-1] - ends[0]
    # Terminator bytes of CRLF pairs count as covered: they belong to the recognised lines.
    covered += sum(1 for a, b in zip(ends, ends[1:]) if b == a + 1)
    return Score("motioncal", valid, invalid, min(1.0, covered / span) if span > 0 else 0.0)


_SCORERS = {"native": score_native, "nxp": score_nxp, "motioncal": score_motioncal}


def score_all(data: bytes) -> dict[str, Score]:
    return {name: fn(data) for name, fn in _SCORERS.items()}


def _decide(scores: dict[str, Score], n_bytes: int, final: bool, params: DetectParams) -> Detection | None:
    ranked = sorted(scores.values(), key=lambda s: (s.strength, s.valid), reverse=True)
    best, runner = ranked[0], ranked[1]
    margin = best.strength - runner.strength
    clear = (best.valid >= params.early_messages and best.coverage >= params.early_coverage
             and runner.valid < 2)
    if not (clear or final):
        return None
    if best.valid == 0:
        return Detection(None, 0.0, f"no native frame, NXP packet or MotionCal line recognised in {n_bytes} bytes",
                         n_bytes, scores)
    confidence = max(0.0, min(1.0, best.strength * (0.5 + 0.5 * max(0.0, margin))))
    if best.strength > 0 and margin <= 0:
        confidence = min(confidence, 0.5)
    reason = (f"{best.valid} valid {best.dialect} message(s) explain {best.coverage:.0%} of {n_bytes} bytes"
              f"; next best {runner.dialect}: {runner.valid} message(s), {runner.coverage:.0%}")
    return Detection(best.dialect, confidence, reason, n_bytes, scores)


def detect(data: bytes, params: DetectParams = DetectParams()) -> Detection:
    """The dialect of `data` (a stream's first bytes); always decides, with dialect None for noise."""
    head = bytes(data[:params.max_bytes])
    decision = _decide(score_all(head), len(head), True, params)
    assert decision is not None
    return decision


class Detector:
    """Incremental detection: `feed(chunk, now_s)` returns None until it decides, then the Detection.

    It decides early once one dialect is clearly ahead, and at the latest when `max_bytes` have been
    seen or `max_seconds` have passed since the first chunk (`now_s` is any monotonic time in
    seconds, or None when unknown). After deciding it keeps returning the same Detection.
    """

    def __init__(self, params: DetectParams = DetectParams()) -> None:
        self.params = params
        self._buf = bytearray()
        self._first_t: float | None = None
        self._scored_at = 0
        self.decision: Detection | None = None

    @property
    def data(self) -> bytes:
        """The bytes examined so far (at most `max_bytes`)."""
        return bytes(self._buf)

    def feed(self, chunk: bytes, now_s: float | None = None) -> Detection | None:
        if self.decision is not None:
            return self.decision
        if now_s is not None and self._first_t is None:
            self._first_t = now_s
        room = self.params.max_bytes - len(self._buf)
        self._buf += chunk[:room]
        full = len(self._buf) >= self.params.max_bytes
        late = now_s is not None and self._first_t is not None and now_s - self._first_t >= self.params.max_seconds
        final = full or (late and len(self._buf) > 0)
        if not final and len(self._buf) - self._scored_at < self.params.rescore_bytes:
            return None
        self._scored_at = len(self._buf)
        data = bytes(self._buf)
        self.decision = _decide(score_all(data), len(data), final, self.params)
        return self.decision

    def finish(self) -> Detection:
        """Decide now on whatever has been seen (end of a file)."""
        if self.decision is None:
            data = bytes(self._buf)
            self.decision = _decide(score_all(data), len(data), True, self.params)
        assert self.decision is not None
        return self.decision
