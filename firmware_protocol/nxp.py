"""The NXP Sensor Fusion Toolbox wire protocol: 0x7E/0x7D framing, packet types 1–8 (V4.22 and V7), commands.

Facts come from the research reference (nxp-sensor-fusion.md §1): the Windows Toolbox source
(`Form.cs`, V4.22) and the V7 `output_stream.c` / `DecodeCommandBytes.c`. All multi-byte fields are
little-endian. Byte offsets in comments count the opening 0x7E as byte [0] like NXP does; payloads
here are de-framed (no 0x7E at either end), so payload index = NXP offset − 1.

Decoders return frozen dataclasses with physical units already applied next to the raw counts.
Bad bytes never raise: they come back as `DecodeError` values and are counted.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Union

from firmware_protocol.errors import DecodeError

FLAG = 0x7E
ESCAPE = 0x7D
_ESC_FLAG = 0x5E  # 0x7D 0x5E = data 0x7E
_ESC_ESCAPE = 0x5D  # 0x7D 0x5D = data 0x7D

MAX_PACKET_BYTES = 256
"""The Toolbox's packet buffer: a frame that grows past it lost a delimiter and is dropped."""

# De-framed payload lengths (both 0x7E excluded) per packet type and generation [reference §6].
V4_LENGTHS = {1: 34, 2: 6, 3: 12, 4: 12, 5: 12, 6: 14, 7: 20}
V7_LENGTHS = {1: 34, 2: 6, 3: 12, 4: 12, 5: 12, 6: 16, 7: 46, 8: 45}

# Scale factors (physical unit per count).
# Scales as counts per unit; decoders divide (c / 10 is the correctly rounded value, c * 0.1 is not).
ACCEL_COUNTS_PER_G = 8192
MAG_COUNTS_PER_UT = 10
GYRO_COUNTS_PER_DPS = 20
QUAT_COUNTS_PER_UNIT = 30000
ANGLE_COUNTS_PER_DEG = 10
ALTITUDE_COUNTS_PER_M = 1000
TEMPERATURE_COUNTS_PER_C = 100

ALGORITHM_CODES = {0x1: "Q3", 0x2: "Q6MA", 0x3: "Q3G", 0x4: "Q6AG", 0x6: "Q3M", 0x8: "Q9"}
"""Low nibble of the type-1 flags byte → NXP quaternion type."""
ALGORITHM_FLAGS = {name: code for code, name in ALGORITHM_CODES.items()}
STUDIO_ALGORITHMS = {"Q3": "tilt", "Q3M": "compass2d", "Q3G": "gyro", "Q6MA": "ecompass", "Q6AG": "kalman6",
                     "Q9": "kalman9"}
"""NXP quaternion type → the studio's estimator name."""
FRAME_CODES = {0x00: "NED", 0x10: "Android", 0x20: "Win8"}
"""Bits 5:4 of the flags byte → coordinate system."""
FRAME_FLAGS = {name: code for code, name in FRAME_CODES.items()}

V4_BOARDS = {0: "Freescale Win8 sensor platform Rev 0.5", 1: "FRDM-KL25Z", 2: "FRDM-K20D50M", 3: "FXLC95000CL",
             4: "FRDM-KL26Z", 5: "FRDM-K64F", 6: "FRDM-KL16Z", 7: "FRDM-KL46Z", 8: "FRDM-KL46Z (standalone)"}
"""V4.22: the whole board byte is one enumeration."""
V7_BOARDS = {1: "FRDM-KL25Z", 2: "FRDM-K20D50M", 4: "FRDM-KL26Z", 5: "FRDM-K64F", 7: "FRDM-KL46Z", 9: "FRDM-K22F",
             11: "FRDM-KL05Z", 13: "FRDM-KL02Z", 14: "FRDM-KE02Z", 15: "FRDM-KE06Z", 16: "LPC54114"}
"""V5/V7: bits 4:0 of the board byte (16 = LPC54114 is from a V7 port; the V7 table is not fully verified)."""
SHIELDS = {0: "FRDM-FXS-MULTI-B", 1: "none", 2: "FRDM-STBC-AGM01", 3: "FRDM-STBC-AGM02", 4: "FRDM-STBC-AGMP03",
           5: "FRDM-STBC-AGM04"}
"""V5/V7: bits 7:5 of the board byte."""

MAGBUFF_V4 = (12, 24)
"""V4.22 magnetic buffer MAGBUFFSIZEX × MAGBUFFSIZEY (288 bins, type-6 IDs 10..297)."""
MAGBUFF_V7 = (14, 28)
"""V5/V7 magnetic buffer (392 bins, type-6 IDs 10..401)."""
MAG_ID_FIRST_BUFFER = 10


def generation_of_build(build: int) -> str:
    """The library generation a debug-packet build number belongs to: "V4.22", "V5" or "V7"."""
    if build < 500:
        return "V4.22"
    if build < 700:
        return "V5"
    return "V7"


# --------------------------------------------------------------------------------------------------
# Packet values (board → PC)


@dataclass(frozen=True, slots=True)
class MainPacket:
    """Type 1: sensors, the on-board quaternion, algorithm/frame flags and board id (34 bytes de-framed)."""

    packet_number: int
    timestamp_us: int
    accel_counts: tuple[int, int, int]
    mag_counts: tuple[int, int, int]
    gyro_counts: tuple[int, int, int]
    quat_counts: tuple[int, int, int, int]
    flags: int
    board_byte: int
    accel_g: tuple[float, float, float]
    """8192 counts = 1 g (V7 sends the precision-calibrated accelerometer; zeros when the algorithm does not use it)."""
    mag_ut: tuple[float, float, float]
    """Calibrated (hard/soft iron removed), 10 counts = 1 µT."""
    gyro_dps: tuple[float, float, float]
    """Raw rate, offset not removed, 20 counts = 1 °/s."""
    quat_wxyz: tuple[float, float, float, float]
    """The four transmitted components / 30000, not renormalised (q0 is the scalar)."""
    algorithm: str | None
    """Q3, Q3M, Q3G, Q6MA, Q6AG or Q9 from the low nibble of the flags (None: unknown code)."""
    frame: str | None
    """NED, Android or Win8 from bits 5:4 of the flags (None: the reserved code 11)."""
    board_id: int
    """Bits 4:0 of the board byte (V5/V7 MCU board code; equal to the V4.22 enumeration for its values)."""
    shield_id: int
    """Bits 7:5 of the board byte (V5/V7 shield code; meaningless for V4.22)."""

    type_id = 1


@dataclass(frozen=True, slots=True)
class DebugPacket:
    """Type 2: firmware build number and the selected algorithm's systick count ÷ 20 (6 bytes de-framed)."""

    packet_number: int
    firmware_build: int
    systick_div20: int

    type_id = 2

    @property
    def firmware_version(self) -> str:
        """The Toolbox's display: build / 100, e.g. "7.20"."""
        return f"{self.firmware_build / 100:.2f}"

    @property
    def systicks(self) -> int:
        return self.systick_div20 * 20


@dataclass(frozen=True, slots=True)
class AngularRatePacket:
    """Type 3: angular velocity (offset-corrected for Kalman, virtual gyro otherwise), 20 counts = 1 °/s."""

    packet_number: int
    timestamp_us: int
    omega_counts: tuple[int, int, int]
    omega_dps: tuple[float, float, float]

    type_id = 3


@dataclass(frozen=True, slots=True)
class AnglesPacket:
    """Type 4: roll, pitch and compass (not yaw), 10 counts = 1°."""

    packet_number: int
    timestamp_us: int
    angle_counts: tuple[int, int, int]
    roll_deg: float
    pitch_deg: float
    compass_deg: float

    type_id = 4


@dataclass(frozen=True, slots=True)
class AltitudePacket:
    """Type 5: altitude (int32 mm) and temperature (int16, 0.01 °C)."""

    packet_number: int
    timestamp_us: int
    altitude_mm: int
    temperature_centi_c: int
    altitude_m: float
    temperature_c: float

    type_id = 5


@dataclass(frozen=True, slots=True)
class MagPacket:
    """Type 6: one multiplexed magnetic-calibration variable (ID 0–9) or magnetic-buffer entry (ID ≥ 10).

    V7 (16 bytes de-framed) has a dedicated field-strength word and fit error in 0.01 %; V4.22 (14 bytes)
    has no field word (B is item 2 of ID 0) and fit error in 0.1 %.
    """

    packet_number: int
    layout: str
    """"V7" or "V4.22", from the length."""
    buffer_count: int
    """Number of active measurements in the magnetic buffer."""
    fit_error_counts: int
    fit_error_pct: float
    fit_error_saturated: bool
    """The board sent 32767: the fit error is at least `fit_error_pct`."""
    field_counts: int | None
    field_ut: float | None
    """V7 only: geomagnetic field strength B, 0.1 µT per count."""
    raw_id: int
    """The variable ID as sent (negated for an empty buffer bin)."""
    var_id: int
    """|raw_id|."""
    values: tuple[int, int, int]
    """The three int16 values, meaning per `var_id` (reference §1.4 type 6 table)."""

    type_id = 6

    @property
    def is_buffer_entry(self) -> bool:
        return self.var_id >= MAG_ID_FIRST_BUFFER

    @property
    def bin_valid(self) -> bool:
        """For buffer entries: False when the board sent the ID negated (empty bin)."""
        return self.raw_id >= 0

    def buffer_bin(self) -> tuple[int, int, int] | None:
        """(k, i, j) of a buffer entry: k = ID − 10, j = k // MAGBUFFSIZEX, i = k − j·MAGBUFFSIZEX."""
        if not self.is_buffer_entry:
            return None
        size_x, _ = MAGBUFF_V7 if self.layout == "V7" else MAGBUFF_V4
        k = self.var_id - MAG_ID_FIRST_BUFFER
        j = k // size_x
        return k, k - j * size_x, j


@dataclass(frozen=True, slots=True)
class KalmanV7Packet:
    """Type 7, V7 layout (46 bytes de-framed): Kalman errors, gyro offset, inclination, linear accel, displacement."""

    packet_number: int
    counts: tuple[int, ...]
    """The 22 int16 words as sent."""
    gravity_z_err: tuple[float, float, float]
    """Measurement error zErr[0..2] (gravity tilt, quaternion vector part), ×30000 on the wire."""
    gravity_q_err: tuple[float, float, float]
    """A-posteriori gravity tilt error qgErrPl, ×30000."""
    geomag_z_err: tuple[float, float, float]
    """zErr[3..5] (geomagnetic tilt), 0 for 6DOF, ×30000."""
    geomag_q_err: tuple[float, float, float]
    """A-posteriori geomagnetic tilt error qmErrPl, 0 for 6DOF, ×30000."""
    gyro_offset_dps: tuple[float, float, float]
    """Gyro offset estimate bPl, 0.001 °/s per count."""
    inclination_deg: float
    """Inclination δPl (9DOF only), 0.01° per count."""
    accel_global_g: tuple[float, float, float]
    """Linear acceleration in the global frame, 1/8192 g per count (clipped)."""
    displacement_m: tuple[float, float, float]
    """Integrated displacement (9DOF only), 0.01 m per count (clipped)."""

    type_id = 7
    layout = "V7"


@dataclass(frozen=True, slots=True)
class KalmanV4Packet:
    """Type 7, V4.22 layout (20 bytes de-framed): orientation error, gyro offset and its error."""

    packet_number: int
    counts: tuple[int, ...]
    orientation_error_deg: tuple[float, float, float]
    """ThErrPl, 0.001° per count."""
    gyro_offset_dps: tuple[float, float, float]
    """bPl, 0.001 °/s per count."""
    gyro_offset_error_dps: tuple[float, float, float]
    """bErrPl, 0.0001 °/s per count."""

    type_id = 7
    layout = "V4.22"


@dataclass(frozen=True, slots=True)
class AccelCalPacket:
    """Type 8 (V7 only): precision accelerometer calibration after a PAnn capture or at reset.

    The model is applied as `accel_cal = R0ᵀ · invW · (accel_raw − V)`.
    """

    packet_number: int
    location: int
    """Orientation 0–11 just measured; 12 = power-on/reset report (no measurement)."""
    counts: tuple[int, ...]
    """The 21 int16 words as sent."""
    stored_g: tuple[float, float, float] | None
    """The averaged measurement fGsStored[location] (×8192); None for the reset report."""
    offset_g: tuple[float, float, float]
    """Offset V, ×32768 on the wire."""
    inv_w: tuple[tuple[float, float, float], ...]
    """invW (symmetric): diagonal sent as (invW − 1)×10000, off-diagonals ×10000."""
    r0: tuple[tuple[float, float, float], ...]
    """Flat rotation R0, ×10000."""

    type_id = 8

    @property
    def measured(self) -> bool:
        return 0 <= self.location < 12


Packet = Union[MainPacket, DebugPacket, AngularRatePacket, AnglesPacket, AltitudePacket, MagPacket,
               KalmanV7Packet, KalmanV4Packet, AccelCalPacket]


# --------------------------------------------------------------------------------------------------
# Decoding de-framed payloads

_MAIN = struct.Struct("<BBI3h3h3h4hBB")
_DEBUG = struct.Struct("<BBHH")
_TRIPLE = struct.Struct("<BBI3h")
_ALT = struct.Struct("<BBIih")
_MAG_V7 = struct.Struct("<BB7h")
_MAG_V4 = struct.Struct("<BB6h")
_KAL_V7 = struct.Struct("<BB22h")
_KAL_V4 = struct.Struct("<BB9h")
_ACAL = struct.Struct("<BBb21h")


def _scaled(counts, counts_per_unit: float) -> tuple[float, ...]:
    return tuple(c / counts_per_unit for c in counts)


def _decode_main(p: bytes) -> MainPacket:
    f = _MAIN.unpack(p)
    acc, mag, gyr, q = f[3:6], f[6:9], f[9:12], f[12:16]
    flags, board = f[16], f[17]
    return MainPacket(
        packet_number=f[1], timestamp_us=f[2], accel_counts=acc, mag_counts=mag, gyro_counts=gyr,
        quat_counts=q, flags=flags, board_byte=board,
        accel_g=_scaled(acc, ACCEL_COUNTS_PER_G), mag_ut=_scaled(mag, MAG_COUNTS_PER_UT),
        gyro_dps=_scaled(gyr, GYRO_COUNTS_PER_DPS), quat_wxyz=_scaled(q, QUAT_COUNTS_PER_UNIT),
        algorithm=ALGORITHM_CODES.get(flags & 0x0F), frame=FRAME_CODES.get(flags & 0x30),
        board_id=board & 0x1F, shield_id=board >> 5)


def _decode_debug(p: bytes) -> DebugPacket:
    _, n, build, tick = _DEBUG.unpack(p)
    return DebugPacket(n, build, tick)


def _decode_rate(p: bytes) -> AngularRatePacket:
    _, n, ts, *w = _TRIPLE.unpack(p)
    return AngularRatePacket(n, ts, tuple(w), _scaled(w, GYRO_COUNTS_PER_DPS))


def _decode_angles(p: bytes) -> AnglesPacket:
    _, n, ts, r, pi, c = _TRIPLE.unpack(p)
    k = ANGLE_COUNTS_PER_DEG
    return AnglesPacket(n, ts, (r, pi, c), r / k, pi / k, c / k)


def _decode_altitude(p: bytes) -> AltitudePacket:
    _, n, ts, alt, temp = _ALT.unpack(p)
    return AltitudePacket(n, ts, alt, temp, alt / ALTITUDE_COUNTS_PER_M, temp / TEMPERATURE_COUNTS_PER_C)


def _decode_mag(p: bytes) -> MagPacket:
    if len(p) == V7_LENGTHS[6]:
        _, n, count, fit, b, raw_id, v1, v2, v3 = _MAG_V7.unpack(p)
        return MagPacket(n, "V7", count, fit, fit / 100, fit == 32767, b, b / 10, raw_id, abs(raw_id),
                         (v1, v2, v3))
    _, n, count, fit, raw_id, v1, v2, v3 = _MAG_V4.unpack(p)
    return MagPacket(n, "V4.22", count, fit, fit / 10, fit == 32767, None, None, raw_id, abs(raw_id),
                     (v1, v2, v3))


def _decode_kalman(p: bytes) -> KalmanV7Packet | KalmanV4Packet:
    if len(p) == V7_LENGTHS[7]:
        f = _KAL_V7.unpack(p)
        w = f[2:]
        q = QUAT_COUNTS_PER_UNIT
        return KalmanV7Packet(
            f[1], tuple(w), _scaled(w[0:3], q), _scaled(w[3:6], q), _scaled(w[6:9], q), _scaled(w[9:12], q),
            _scaled(w[12:15], 1000), w[15] / 100, _scaled(w[16:19], ACCEL_COUNTS_PER_G), _scaled(w[19:22], 100))
    f = _KAL_V4.unpack(p)
    w = f[2:]
    return KalmanV4Packet(f[1], tuple(w), _scaled(w[0:3], 1000), _scaled(w[3:6], 1000), _scaled(w[6:9], 10000))


def _decode_accel_cal(p: bytes) -> AccelCalPacket:
    f = _ACAL.unpack(p)
    n, loc, w = f[1], f[2], f[3:]
    stored = _scaled(w[0:3], 8192) if 0 <= loc < 12 else None
    offset = _scaled(w[3:6], 32768)
    d = [1.0 + c / 10000.0 for c in w[6:9]]
    xy, xz, yz = (c / 10000.0 for c in w[9:12])
    inv_w = ((d[0], xy, xz), (xy, d[1], yz), (xz, yz, d[2]))
    rd = [c / 10000.0 for c in w[12:15]]
    rxy, rxz, ryx, ryz, rzx, rzy = (c / 10000.0 for c in w[15:21])
    r0 = ((rd[0], rxy, rxz), (ryx, rd[1], ryz), (rzx, rzy, rd[2]))
    return AccelCalPacket(n, loc, tuple(w), stored, offset, inv_w, r0)


_DECODERS = {1: _decode_main, 2: _decode_debug, 3: _decode_rate, 4: _decode_angles, 5: _decode_altitude,
             6: _decode_mag, 7: _decode_kalman, 8: _decode_accel_cal}


def decode_packet(payload: bytes, offset: int | None = None) -> Packet | DecodeError:
    """One de-framed packet (no 0x7E at either end) → its value, or a DecodeError (never raises)."""
    if not payload:
        return DecodeError("truncated", "empty NXP packet", offset)
    ptype = payload[0]
    if ptype not in _DECODERS:
        return DecodeError("unknown_type", f"NXP packet type {ptype} is not one of 1–8 ({len(payload)} bytes)",
                           offset)
    allowed = {V4_LENGTHS.get(ptype), V7_LENGTHS.get(ptype)} - {None}
    if len(payload) not in allowed:
        want = " or ".join(str(n) for n in sorted(allowed))
        code = "truncated" if len(payload) < min(allowed) else "length"
        return DecodeError(code, f"NXP packet type {ptype} has {len(payload)} bytes de-framed, expected {want}",
                           offset)
    return _DECODERS[ptype](payload)


# --------------------------------------------------------------------------------------------------
# De-framing


class Deframer:
    """Splits a 0x7E-delimited, 0x7D-escaped byte stream into de-framed packet payloads.

    Follows the Windows Toolbox: bytes before the first 0x7E are skipped silently; a 0x7E with only
    the start byte buffered is a fresh start (back-to-back end/start `7E 7E`); 0x7D 0x5E / 0x7D 0x5D are
    un-escaped even when the pair is split across two reads; a 0x7D followed by anything else is kept
    as a literal 0x7D (the length check then rejects the packet); a packet that outgrows 256 bytes
    lost a delimiter and is dropped. One refinement: every 0x7E closes the current packet *and* may
    open the next, so bytes between packets form a candidate that is reported (once) as an error,
    and a single lost or spurious delimiter costs one packet rather than the two or three the
    Toolbox's strict start/end pairing loses.

    `feed(chunk)` returns `(payload, offset)` tuples and `DecodeError`s for oversize packets.
    """

    def __init__(self, max_packet_bytes: int = MAX_PACKET_BYTES) -> None:
        self.max_packet_bytes = max_packet_bytes
        self._buf = bytearray()
        self._synced = False
        self._escape = False
        self._overflow = False
        self._pos = 0
        self._start = 0
        self.bytes_in = 0
        self.skipped_before_sync = 0

    def feed(self, chunk: bytes) -> list[tuple[bytes, int] | DecodeError]:
        out: list[tuple[bytes, int] | DecodeError] = []
        self.bytes_in += len(chunk)
        buf = self._buf
        for b in chunk:
            pos = self._pos
            self._pos += 1
            if b == FLAG:
                if self._synced:
                    if self._escape:
                        buf.append(ESCAPE)  # Toolbox case 2c: a dangling 0x7D before the end flag is data
                        self._escape = False
                    if self._overflow:
                        self._overflow = False
                    elif buf:
                        out.append((bytes(buf), self._start))
                buf.clear()
                self._synced = True
                self._start = pos
                continue
            if not self._synced:
                self.skipped_before_sync += 1
                continue
            if self._overflow:
                continue
            if self._escape:
                self._escape = False
                if b == _ESC_FLAG:
                    buf.append(FLAG)
                elif b == _ESC_ESCAPE:
                    buf.append(ESCAPE)
                else:
                    buf.append(ESCAPE)
                    buf.append(b)
            elif b == ESCAPE:
                self._escape = True
            else:
                buf.append(b)
            if len(buf) >= self.max_packet_bytes:
                out.append(DecodeError("oversize", f"NXP packet longer than {self.max_packet_bytes} bytes: a 0x7E "
                                       "delimiter was lost", self._start))
                buf.clear()
                self._escape = False
                self._overflow = True
        return out

    @property
    def pending(self) -> int:
        """Bytes buffered in an unfinished packet."""
        return len(self._buf)


class Parser:
    """Deframer + `decode_packet`: `feed(chunk) -> list[Packet | DecodeError]`, with counters."""

    def __init__(self) -> None:
        self.deframer = Deframer()
        self.packets = 0
        self.errors = 0
        self.by_type: dict[int, int] = {}

    def feed(self, chunk: bytes) -> list[Packet | DecodeError]:
        out: list[Packet | DecodeError] = []
        for item in self.deframer.feed(chunk):
            if isinstance(item, DecodeError):
                self.errors += 1
                out.append(item)
                continue
            payload, offset = item
            msg = decode_packet(payload, offset)
            if isinstance(msg, DecodeError):
                self.errors += 1
            else:
                self.packets += 1
                self.by_type[msg.type_id] = self.by_type.get(msg.type_id, 0) + 1
            out.append(msg)
        return out


# --------------------------------------------------------------------------------------------------
# Encoding (the emulator and tests use these)


def escape(payload: bytes) -> bytes:
    """0x7E → 0x7D 0x5E and 0x7D → 0x7D 0x5D."""
    return payload.replace(b"\x7d", b"\x7d\x5d").replace(b"\x7e", b"\x7d\x5e")


def frame(payload: bytes) -> bytes:
    """Escapes `payload` and wraps it in 0x7E … 0x7E."""
    return b"\x7e" + escape(payload) + b"\x7e"


def clip_int16(x: float) -> int:
    """Truncates toward zero like a C (int16) cast of an in-range value, and clips to the int16 range."""
    if not math.isfinite(x):
        return 0
    return max(-32768, min(32767, int(x)))


def encode_main(packet_number: int, timestamp_us: int, accel_counts, mag_counts, gyro_counts, quat_counts,
                flags: int, board_byte: int) -> bytes:
    return frame(_MAIN.pack(1, packet_number & 0xFF, timestamp_us & 0xFFFFFFFF, *accel_counts, *mag_counts,
                            *gyro_counts, *quat_counts, flags & 0xFF, board_byte & 0xFF))


def encode_debug(packet_number: int, firmware_build: int, systick_div20: int) -> bytes:
    return frame(_DEBUG.pack(2, packet_number & 0xFF, firmware_build & 0xFFFF, systick_div20 & 0xFFFF))


def encode_angular_rate(packet_number: int, timestamp_us: int, omega_counts) -> bytes:
    return frame(_TRIPLE.pack(3, packet_number & 0xFF, timestamp_us & 0xFFFFFFFF, *omega_counts))


def encode_angles(packet_number: int, timestamp_us: int, roll_counts: int, pitch_counts: int,
                  compass_counts: int) -> bytes:
    return frame(_TRIPLE.pack(4, packet_number & 0xFF, timestamp_us & 0xFFFFFFFF, roll_counts, pitch_counts,
                              compass_counts))


def encode_altitude(packet_number: int, timestamp_us: int, altitude_mm: int, temperature_centi_c: int) -> bytes:
    return frame(_ALT.pack(5, packet_number & 0xFF, timestamp_us & 0xFFFFFFFF, altitude_mm, temperature_centi_c))


def encode_mag_v7(packet_number: int, buffer_count: int, fit_error_counts: int, field_counts: int, raw_id: int,
                  values) -> bytes:
    return frame(_MAG_V7.pack(6, packet_number & 0xFF, buffer_count, fit_error_counts, field_counts, raw_id,
                              *values))


def encode_mag_v4(packet_number: int, buffer_count: int, fit_error_counts: int, raw_id: int, values) -> bytes:
    return frame(_MAG_V4.pack(6, packet_number & 0xFF, buffer_count, fit_error_counts, raw_id, *values))


def encode_kalman_v7(packet_number: int, words) -> bytes:
    """`words`: the 22 int16 values in wire order (zErr[0..2], qgErrPl, zErr[3..5], qmErrPl, bPl, δPl, AccGl, DisGl)."""
    return frame(_KAL_V7.pack(7, packet_number & 0xFF, *words))


def encode_kalman_v4(packet_number: int, words) -> bytes:
    """`words`: the 9 int16 values in wire order (ThErrPl, bPl, bErrPl)."""
    return frame(_KAL_V4.pack(7, packet_number & 0xFF, *words))


def encode_accel_cal(packet_number: int, location: int, words) -> bytes:
    """`words`: the 21 int16 values in wire order (stored, V, invW diag − 1, invW off, R0 diag, R0 off)."""
    return frame(_ACAL.pack(8, packet_number & 0xFF, location, *words))


def flags_byte(algorithm: str, frame_name: str) -> int:
    """The type-1 flags byte for an NXP algorithm code and a frame name."""
    return ALGORITHM_FLAGS[algorithm] | FRAME_FLAGS[frame_name]


def board_byte(board_id: int, shield_id: int) -> int:
    """The V5/V7 board byte: shield in bits 7:5, board in bits 4:0."""
    return ((shield_id & 0x7) << 5) | (board_id & 0x1F)


# --------------------------------------------------------------------------------------------------
# Commands (PC → board): exactly four ASCII bytes, space-padded, no terminator


def _command_help() -> dict[str, str]:
    table = {
        "VG+": "angular velocity packet (type 3) on", "VG-": "angular velocity packet off",
        "DB+": "debug packet (type 2) on", "DB-": "debug packet off",
        "Q3": "select accelerometer tilt (Q3)", "Q3M": "select magnetometer 2D compass (Q3M)",
        "Q3G": "select gyro integration (Q3G)", "Q6MA": "select accel+mag eCompass (Q6MA)",
        "Q6AG": "select accel+gyro Kalman (Q6AG)", "Q9": "select 9-axis Kalman (Q9)",
        "RPC+": "roll/pitch/compass packet (type 4) on", "RPC-": "roll/pitch/compass packet off",
        "ALT+": "altitude/temperature packet (type 5) on", "ALT-": "altitude/temperature packet off",
        "RST": "soft reset of fusion, magnetic and accelerometer calibration",
        "RINS": "zero the 9DOF velocity and displacement integrators (V7)",
        "SVAC": "save all calibrations to flash (V7)", "SVMC": "save magnetic calibration (V7)",
        "SVYC": "save gyro offset (V7)", "SVGC": "save precision accelerometer calibration (V7)",
        "ERAC": "erase all calibrations from flash (V7)", "ERMC": "erase magnetic calibration (V7)",
        "ERYC": "erase gyro offset (V7)", "ERGC": "erase precision accelerometer calibration (V7)",
        "180X": "test: 180° step about X (V7)", "180Y": "test: 180° step about Y (V7)",
        "180Z": "test: 180° step about Z (V7)",
        "M90X": "test: −90° step about X (V7)", "P90X": "test: +90° step about X (V7)",
        "M90Y": "test: −90° step about Y (V7)", "P90Y": "test: +90° step about Y (V7)",
        "M90Z": "test: −90° step about Z (V7)", "P90Z": "test: +90° step about Z (V7)",
    }
    for i in range(12):
        table[f"PA{i:02d}"] = f"capture precision accelerometer orientation {i} (2 s average, V7)"
    return table


COMMAND_HELP: dict[str, str] = _command_help()
"""Command name → what it does."""
COMMANDS: dict[str, bytes] = {name: name.ljust(4).encode("ascii") for name in COMMAND_HELP}
"""Command name (unpadded, e.g. "Q3", "VG+") → the four bytes written to the board."""
ALGORITHM_COMMANDS = ("Q3", "Q3M", "Q3G", "Q6MA", "Q6AG", "Q9")
ON_CONNECT: tuple[str, ...] = ("RST", "VG+", "RPC+", "DB+", "ALT+")
"""What the Windows Toolbox sends, in order, whenever it opens a port or resets."""


def command_bytes(name: str) -> bytes:
    """The four bytes of command `name` (case-insensitive, padding optional); ValueError if unknown."""
    key = name.strip().upper()
    try:
        return COMMANDS[key]
    except KeyError:
        raise ValueError(f"unknown NXP command {name!r}") from None


def on_connect_bytes() -> bytes:
    """The Toolbox's on-connect sequence as one write: RST, VG+, RPC+, DB+, ALT+."""
    return b"".join(COMMANDS[c] for c in ON_CONNECT)


class CommandMatcher:
    """The board's side of the command channel: a 4-byte delay line compared after every byte.

    Commands need no alignment and no terminator; after a match the newest byte of the delay line
    is overwritten with '~' so that overlapping text cannot match twice [V7 DecodeCommandBytes.c].
    """

    def __init__(self) -> None:
        self._line = bytearray(b"~~~~")
        self._by_bytes = {v: k for k, v in COMMANDS.items()}

    def feed(self, data: bytes) -> list[str]:
        found: list[str] = []
        for b in data:
            del self._line[0]
            self._line.append(b)
            name = self._by_bytes.get(bytes(self._line))
            if name is not None:
                found.append(name)
                self._line[3] = ord("~")
        return found


# --------------------------------------------------------------------------------------------------
# Axes: type-1 sensor data is in the selected frame's device axes and accelerometer sign


def board_from_device(frame_name: str, accel, mag, gyro):
    """(accel_g, mag_ut, gyro_dps) in the studio's board axes (specific force, +1 g up) from a type-1 packet.

    The NXP firmware aligns its sensors to the coordinate system it was built for (reference §3.8):
    NED device axes are x = board y, y = board x, z = −board z with a gravity-positive accelerometer;
    Android uses the board axes with specific force; Win8 the board axes, gravity-positive.
    """
    if frame_name == "NED":
        return ((-accel[1], -accel[0], accel[2]), (mag[1], mag[0], -mag[2]), (gyro[1], gyro[0], -gyro[2]))
    if frame_name == "Win8":
        return ((-accel[0], -accel[1], -accel[2]), tuple(mag), tuple(gyro))
    return (tuple(accel), tuple(mag), tuple(gyro))


def device_from_board(frame_name: str, accel, mag, gyro):
    """What a board built for `frame_name` sends for board-axis readings (the mapping is its own inverse)."""
    return board_from_device(frame_name, accel, mag, gyro)
