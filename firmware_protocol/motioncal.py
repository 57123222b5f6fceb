"""The MotionCal / Adafruit text protocol and the 68-byte calibration packet (reference §2).

Lines: `Raw:` (9 integers at MotionCal's scales), `Uni:` (m/s², rad/s, µT), the `Cal1:`/`Cal2:`
calibration echoes, and the Adafruit AHRS `Orientation:`/`Quaternion:`/`Calibration:` lines. Lines end
with CR (what MotionCal requires); CRLF and bare LF are accepted too. Other printable lines are
returned as text; lines with control bytes or that outgrow `max_line_bytes` are errors.

The calibration packet: signature 0x75 0x54, 16 little-endian float32, CRC-16 (reflected polynomial
0xA001, initial 0xFFFF) over bytes 0–65, appended LSB first. The calibration model it carries is
applied as `mag_cal = invW · (mag_raw − V)`.

Unit difference, handled explicitly: the accelerometer and gyro offsets (floats 0–5) are in g and
°/s for NXPMotionSense firmware but m/s² and rad/s for Adafruit_Sensor_Calibration. MotionCal always
sends zeros there; the studio converts when it sends non-zero offsets (`FIRMWARE_UNITS`).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Union

from firmware_protocol.errors import DecodeError

# MotionCal's scales for Raw: lines [MC imuread.h].
RAW_ACCEL_COUNTS_PER_G = 8192
RAW_GYRO_COUNTS_PER_DPS = 16
RAW_MAG_COUNTS_PER_UT = 10

STANDARD_GRAVITY_MS2 = 9.80665
"""Adafruit_Sensor's SENSORS_GRAVITY_STANDARD, used to turn Uni: m/s² into g."""

MAX_LINE_BYTES = 256
"""Longest line accepted; longer ones are a lost terminator or binary noise (raise for chatty firmware)."""

PACKET_BYTES = 68
SIGNATURE = b"\x75\x54"
_FLOATS = struct.Struct("<16f")

FIRMWARE_UNITS = {
    "nxpmotionsense": {"accel": "g", "gyro": "dps"},
    "adafruit": {"accel": "m/s^2", "gyro": "rad/s"},
}
"""What floats 0–2 (accel offset) and 3–5 (gyro offset) mean for each firmware family."""


# --------------------------------------------------------------------------------------------------
# Line messages


@dataclass(frozen=True, slots=True)
class RawLine:
    """`Raw:ax,ay,az,gx,gy,gz,mx,my,mz` in MotionCal's counts (8192/g, 16 per °/s, 10 per µT)."""

    accel_counts: tuple[int, int, int]
    gyro_counts: tuple[int, int, int]
    mag_counts: tuple[int, int, int]
    accel_g: tuple[float, float, float]
    gyro_dps: tuple[float, float, float]
    mag_ut: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class UniLine:
    """`Uni:` with Adafruit unified units, converted: accel m/s² → g, gyro rad/s → °/s, mag µT."""

    accel_ms2: tuple[float, float, float]
    gyro_rads: tuple[float, float, float]
    accel_g: tuple[float, float, float]
    gyro_dps: tuple[float, float, float]
    mag_ut: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class CalLine:
    """`Cal1:` (accel offset ×3, gyro offset ×3, hard iron ×3 µT, B µT) or `Cal2:` (soft iron 3×3 row-major)."""

    line: str
    values: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class OrientationLine:
    """Adafruit AHRS `Orientation: heading, pitch, roll` (degrees)."""

    heading_deg: float
    pitch_deg: float
    roll_deg: float


@dataclass(frozen=True, slots=True)
class QuaternionLine:
    """Adafruit AHRS `Quaternion: w, x, y, z`."""

    quat_wxyz: tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class CalibrationStatusLine:
    """Adafruit BNO055 `Calibration: sys, gyro, accel, mag` (each 0–3)."""

    system: int
    gyro: int
    accel: int
    mag: int


@dataclass(frozen=True, slots=True)
class TextLine:
    """Any other printable line (sketch banners, prompts)."""

    text: str


Message = Union[RawLine, UniLine, CalLine, OrientationLine, QuaternionLine, CalibrationStatusLine, TextLine]

_CAL_COUNTS = {"Cal1": 10, "Cal2": 9}


def _numbers(text: str, count: int, kind: type) -> list | None:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != count:
        return None
    try:
        values = [kind(p) for p in parts]
    except ValueError:
        return None
    if kind is float and not all(math.isfinite(v) for v in values):
        return None
    return values


def parse_line(line: str, offset: int | None = None) -> Message | DecodeError | None:
    """One line without its terminator → a message, a DecodeError, or None for a blank line."""
    text = line.strip()
    if not text:
        return None
    key, sep, rest = text.partition(":")
    if not sep:
        return TextLine(text)
    key = key.strip()
    if key == "Raw":
        v = _numbers(rest, 9, int)
        if v is None:
            return DecodeError("syntax", f"Raw: needs 9 comma-separated integers: {text[:80]!r}", offset)
        if not all(-32768 <= c <= 32767 for c in v):
            return DecodeError("range", f"Raw: value outside int16: {text[:80]!r}", offset)
        a, g, m = tuple(v[0:3]), tuple(v[3:6]), tuple(v[6:9])
        return RawLine(a, g, m, tuple(c / RAW_ACCEL_COUNTS_PER_G for c in a),
                       tuple(c / RAW_GYRO_COUNTS_PER_DPS for c in g), tuple(c / RAW_MAG_COUNTS_PER_UT for c in m))
    if key == "Uni":
        v = _numbers(rest, 9, float)
        if v is None:
            return DecodeError("syntax", f"Uni: needs 9 comma-separated numbers: {text[:80]!r}", offset)
        a, g, m = tuple(v[0:3]), tuple(v[3:6]), tuple(v[6:9])
        return UniLine(a, g, tuple(c / STANDARD_GRAVITY_MS2 for c in a), tuple(math.degrees(c) for c in g), m)
    if key in _CAL_COUNTS:
        v = _numbers(rest, _CAL_COUNTS[key], float)
        if v is None:
            return DecodeError("syntax", f"{key}: needs {_CAL_COUNTS[key]} comma-separated numbers: {text[:80]!r}",
                               offset)
        return CalLine(key, tuple(v))
    if key == "Orientation":
        v = _numbers(rest, 3, float)
        if v is None:
            return DecodeError("syntax", f"Orientation: needs 3 numbers: {text[:80]!r}", offset)
        return OrientationLine(*v)
    if key == "Quaternion":
        v = _numbers(rest, 4, float)
        if v is None:
            return DecodeError("syntax", f"Quaternion: needs 4 numbers: {text[:80]!r}", offset)
        return QuaternionLine(tuple(v))
    if key == "Calibration":
        v = _numbers(rest, 4, int)
        if v is None:
            return TextLine(text)  # free text such as "Calibration saved" is common in sketches
        return CalibrationStatusLine(*v)
    return TextLine(text)


class LineParser:
    """Incremental line splitter + `parse_line`: `feed(chunk) -> list[Message | DecodeError]`.

    CR ends a line; LF ends one too (so CRLF gives one line and an ignored empty one). A line with
    bytes outside printable ASCII/tab is garbage; a line longer than `max_line_bytes` is dropped up
    to its terminator and reported once.
    """

    def __init__(self, max_line_bytes: int = MAX_LINE_BYTES) -> None:
        self.max_line_bytes = max_line_bytes
        self._buf = bytearray()
        self._overlong = False
        self._pos = 0
        self._start = 0
        self.lines = 0
        self.errors = 0
        self.bytes_in = 0

    def feed(self, chunk: bytes) -> list[Message | DecodeError]:
        out: list[Message | DecodeError] = []
        self.bytes_in += len(chunk)
        for b in chunk:
            pos = self._pos
            self._pos += 1
            if b in (0x0D, 0x0A):
                if self._overlong:
                    self._overlong = False
                elif self._buf:
                    msg = self._finish(bytes(self._buf), self._start)
                    if msg is not None:
                        out.append(msg)
                self._buf.clear()
                self._start = pos + 1
                continue
            if self._overlong:
                continue
            if not self._buf:
                self._start = pos
            self._buf.append(b)
            if len(self._buf) > self.max_line_bytes:
                self._buf.clear()
                self._overlong = True
                self.errors += 1
                out.append(DecodeError("oversize", f"text line longer than {self.max_line_bytes} bytes",
                                       self._start))
        return out

    def _finish(self, raw: bytes, offset: int) -> Message | DecodeError | None:
        if any((c < 0x20 and c != 0x09) or c > 0x7E for c in raw):
            self.errors += 1
            return DecodeError("garbage", f"{len(raw)}-byte line with non-text bytes", offset)
        msg = parse_line(raw.decode("ascii"), offset)
        if isinstance(msg, DecodeError):
            self.errors += 1
        elif msg is not None:
            self.lines += 1
        return msg


# --------------------------------------------------------------------------------------------------
# Formatting (the emulator and tests use these)


def format_raw(accel_counts, gyro_counts, mag_counts) -> bytes:
    """A Raw: line as NXPMotionSense prints it (CRLF, from Serial.println)."""
    values = [*accel_counts, *gyro_counts, *mag_counts]
    return ("Raw:" + ",".join(str(int(v)) for v in values) + "\r\n").encode("ascii")


def format_uni(accel_ms2, gyro_rads, mag_ut) -> bytes:
    """A Uni: line as Adafruit's calibration sketch prints it (2, 4 and 2 decimals)."""
    parts = [f"{v:.2f}" for v in accel_ms2] + [f"{v:.4f}" for v in gyro_rads] + [f"{v:.2f}" for v in mag_ut]
    return ("Uni:" + ",".join(parts) + "\r\n").encode("ascii")


def format_cal1(values) -> bytes:
    """Cal1: with 3 decimals (NXPMotionSense CalibrateSensors)."""
    return ("Cal1:" + ",".join(f"{v:.3f}" for v in values) + "\r\n").encode("ascii")


def format_cal2(values) -> bytes:
    """Cal2: with 4 decimals."""
    return ("Cal2:" + ",".join(f"{v:.4f}" for v in values) + "\r\n").encode("ascii")


# --------------------------------------------------------------------------------------------------
# The 68-byte calibration packet


def crc16_a001(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16 with the reflected polynomial 0xA001 (avr-libc `_crc16_update`), no final XOR."""
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


@dataclass(frozen=True, slots=True)
class CalibrationPacket:
    """The 16 floats of the MotionCal calibration packet, in the units of the firmware it is meant for.

    `accel_offset` and `gyro_offset` are in g and °/s for NXPMotionSense, m/s² and rad/s for Adafruit
    (see `FIRMWARE_UNITS`); the magnetic fields are µT for both.
    """

    accel_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hard_iron_ut: tuple[float, float, float] = (0.0, 0.0, 0.0)
    field_ut: float = 50.0
    soft_iron_diag: tuple[float, float, float] = (1.0, 1.0, 1.0)
    soft_iron_offdiag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """invW[0][1], invW[0][2], invW[1][2] (the matrix is symmetric)."""

    @property
    def floats(self) -> tuple[float, ...]:
        return (*self.accel_offset, *self.gyro_offset, *self.hard_iron_ut, self.field_ut, *self.soft_iron_diag,
                *self.soft_iron_offdiag)

    @property
    def soft_iron_inv(self) -> tuple[tuple[float, float, float], ...]:
        d, (xy, xz, yz) = self.soft_iron_diag, self.soft_iron_offdiag
        return ((d[0], xy, xz), (xy, d[1], yz), (xz, yz, d[2]))

    def cal1_values(self) -> tuple[float, ...]:
        """What the board echoes in Cal1: accel offset, gyro offset, hard iron, B."""
        return self.floats[:10]

    def cal2_values(self) -> tuple[float, ...]:
        """What the board echoes in Cal2: the symmetric soft-iron matrix, row-major."""
        return tuple(v for row in self.soft_iron_inv for v in row)

    def as_float32(self) -> CalibrationPacket:
        """The same calibration after a trip through float32 (what the board stores)."""
        return decode_calibration_packet(encode_calibration_packet(self))  # type: ignore[return-value]


def make_calibration_packet(hard_iron_ut, soft_iron_inv, field_ut: float, accel_offset_g=(0.0, 0.0, 0.0),
                            gyro_offset_dps=(0.0, 0.0, 0.0), firmware: str = "nxpmotionsense") -> CalibrationPacket:
    """A packet for `firmware` ("nxpmotionsense" or "adafruit") from studio units (µT, g, °/s).

    `soft_iron_inv` is a 3×3 matrix; only its upper triangle is sent (the packet assumes symmetry).
    """
    if firmware not in FIRMWARE_UNITS:
        raise ValueError(f"unknown firmware {firmware!r}; choose one of {', '.join(FIRMWARE_UNITS)}")
    if firmware == "adafruit":
        accel = tuple(v * STANDARD_GRAVITY_MS2 for v in accel_offset_g)
        gyro = tuple(math.radians(v) for v in gyro_offset_dps)
    else:
        accel, gyro = tuple(accel_offset_g), tuple(gyro_offset_dps)
    w = soft_iron_inv
    return CalibrationPacket(
        tuple(float(v) for v in accel), tuple(float(v) for v in gyro), tuple(float(v) for v in hard_iron_ut),
        float(field_ut), (float(w[0][0]), float(w[1][1]), float(w[2][2])),
        (float(w[0][1]), float(w[0][2]), float(w[1][2])))


def offsets_in_studio_units(packet: CalibrationPacket, firmware: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(accel offset in g, gyro offset in °/s) of a packet or echo meant for `firmware`."""
    if firmware == "adafruit":
        return (tuple(v / STANDARD_GRAVITY_MS2 for v in packet.accel_offset),
                tuple(math.degrees(v) for v in packet.gyro_offset))
    if firmware == "nxpmotionsense":
        return packet.accel_offset, packet.gyro_offset
    raise ValueError(f"unknown firmware {firmware!r}; choose one of {', '.join(FIRMWARE_UNITS)}")


def encode_calibration_packet(packet: CalibrationPacket) -> bytes:
    """The 68 bytes MotionCal's "Send Cal" writes."""
    body = SIGNATURE + _FLOATS.pack(*packet.floats)
    crc = crc16_a001(body)
    return body + bytes((crc & 0xFF, crc >> 8))


def decode_calibration_packet(data: bytes, offset: int | None = None) -> CalibrationPacket | DecodeError:
    """68 bytes → the packet, or a DecodeError for a wrong length, signature or CRC (never raises)."""
    if len(data) != PACKET_BYTES:
        return DecodeError("length", f"calibration packet has {len(data)} bytes, expected {PACKET_BYTES}", offset)
    if data[:2] != SIGNATURE:
        return DecodeError("garbage", "calibration packet does not start with 0x75 0x54", offset)
    if crc16_a001(data) != 0:
        return DecodeError("crc", "calibration packet CRC-16 (0xA001) mismatch", offset)
    f = _FLOATS.unpack(data[2:66])
    if not all(math.isfinite(v) for v in f):
        return DecodeError("range", "calibration packet carries NaN or infinity", offset)
    return CalibrationPacket(f[0:3], f[3:6], f[6:9], f[9], f[10:13], f[13:16])


class CalibrationReceiver:
    """The board's side: finds 68-byte packets in a byte stream like NXPMotionSense's receiveCalibration.

    Waits for 117 then 84, collects 68 bytes, checks the CRC; on failure looks for another 117,84
    pair inside the collected bytes (or a trailing 117) before discarding them.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.received = 0
        self.crc_errors = 0

    def feed(self, data: bytes) -> list[CalibrationPacket]:
        out: list[CalibrationPacket] = []
        buf = self._buf
        for b in data:
            if not buf and b != 0x75:
                continue
            if len(buf) == 1 and b != 0x54:
                buf.clear()
                if b == 0x75:
                    buf.append(b)
                continue
            buf.append(b)
            if len(buf) < PACKET_BYTES:
                continue
            packet = decode_calibration_packet(bytes(buf))
            if isinstance(packet, CalibrationPacket):
                out.append(packet)
                self.received += 1
                buf.clear()
                continue
            self.crc_errors += 1
            for i in range(2, PACKET_BYTES - 1):
                if buf[i] == 0x75 and buf[i + 1] == 0x54:
                    del buf[:i]
                    break
            else:
                last = buf[-1]
                buf.clear()
                if last == 0x75:
                    buf.append(last)
        return out


# --------------------------------------------------------------------------------------------------
# Confirming the board's echo


def float_ok(actual: float, expected: float) -> bool:
    """MotionCal's `is_float_ok`: |actual − expected| ≤ 0.0001 + 0.00003·|expected|."""
    return abs(actual - expected) <= 0.0001 + 0.00003 * abs(expected)


def echo_matches(expected: CalibrationPacket, line: str, values) -> bool:
    """True when a Cal1 or Cal2 echo carries `expected`'s numbers within MotionCal's tolerance."""
    want = expected.cal1_values() if line == "Cal1" else expected.cal2_values() if line == "Cal2" else None
    if want is None or len(values) != len(want):
        return False
    return all(float_ok(a, e) for a, e in zip(values, want))


def round_like_echo(packet: CalibrationPacket) -> CalibrationPacket:
    """`packet` rounded the way the echo prints it (Cal1 3 decimals, Cal2 4 decimals).

    MotionCal compares the echo with what it sent; an echo of a 3-decimal print can miss the tolerance
    for values that need more digits, so the studio sends values already rounded to what the board
    will print, and the confirmation then tests the link rather than the print format.
    """
    r3 = lambda v: round(v, 3)  # noqa: E731
    r4 = lambda v: round(v, 4)  # noqa: E731
    return CalibrationPacket(tuple(map(r3, packet.accel_offset)), tuple(map(r3, packet.gyro_offset)),
                             tuple(map(r3, packet.hard_iron_ut)), r3(packet.field_ut),
                             tuple(map(r4, packet.soft_iron_diag)), tuple(map(r4, packet.soft_iron_offdiag)))
