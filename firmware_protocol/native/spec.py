"""THE packet table of the native protocol: ids, fields, C types, units and docs. Everything else derives from it.

The Python codec builds its `struct` layouts from this table, `gen.py` renders the C header, the golden
vectors and the README tables from it, and `schema_hash()` fingerprints it for the Hello packet.

Wire frame (see firmware_protocol/README.md for the diagram):
    COBS( id u8 | payload | crc16 LE ) 0x00
where the CRC is CRC-16/CCITT-FALSE over id + payload. All multi-byte fields are little-endian, packed
with no padding, in table order. The payload is at most MAX_PAYLOAD_LEN bytes.

Versioning rules (the table may only evolve like this):
- Fields are only ever appended at the end of a packet. An appended field carries `since` (the
  PROTOCOL_VERSION that added it) and a `default`.
- Decoders accept longer payloads (newer boards) and ignore the tail they do not know.
- Decoders accept shorter payloads that stop on a field boundary after the last required field
  (`default is None`); the missing fields take their declared defaults.
- Changing a field's type, size or meaning, or removing one, requires a new packet id.
- A packet with a `char` tail (count 0: the rest of the payload) is closed: it can never grow.
- PROTOCOL_VERSION is bumped whenever a field or a packet is added.
"""

from __future__ import annotations

import binascii
from dataclasses import dataclass
from typing import Any

PROTOCOL_VERSION = 1
"""The table revision; bumped whenever a packet or a field is added."""

MAX_PAYLOAD_LEN = 255
"""Longest payload in bytes; a frame body is id (1) + payload + CRC (2)."""
MAX_BODY_LEN = 1 + MAX_PAYLOAD_LEN + 2
MAX_ENCODED_LEN = MAX_BODY_LEN + 1 + MAX_BODY_LEN // 254
"""Longest COBS encoding of a body (260), excluding the 0x00 delimiter."""
MAX_FRAME_LEN = MAX_ENCODED_LEN + 1
"""Longest frame on the wire, delimiter included (261)."""

CTYPES: dict[str, tuple[str, int]] = {
    "uint8_t": ("B", 1),
    "int8_t": ("b", 1),
    "uint16_t": ("H", 2),
    "int16_t": ("h", 2),
    "uint32_t": ("I", 4),
    "int32_t": ("i", 4),
    "float": ("f", 4),
    "char": ("s", 1),
}
"""C type -> (struct format letter, size in bytes). `float` is IEEE-754 binary32."""


@dataclass(frozen=True, slots=True)
class FieldSpec:
    """One field of a packet, as it travels on the wire."""

    name: str
    ctype: str
    """One of CTYPES."""
    count: int = 1
    """Array length; for `char` the string's byte length (NUL-padded), 0 for a tail taking the rest."""
    unit: str = ""
    doc: str = ""
    default: Any = None
    """Value used when a shorter (older) payload stops before this field; None marks a required field."""
    since: int = 1
    """The PROTOCOL_VERSION that added this field."""
    enum: str | None = None
    """Name of the ENUMS table giving this field's values (or bits)."""

    @property
    def size(self) -> int:
        """Bytes on the wire (0 for a char tail, whose length is the rest of the payload)."""
        return CTYPES[self.ctype][1] * self.count

    @property
    def is_tail(self) -> bool:
        return self.ctype == "char" and self.count == 0


@dataclass(frozen=True, slots=True)
class PacketSpec:
    """One packet: its id, direction and fields in wire order."""

    id: int
    name: str
    direction: str
    """"board->host" or "host->board"."""
    fields: tuple[FieldSpec, ...]
    doc: str
    since: int = 1

    @property
    def fixed_len(self) -> int:
        """Payload bytes of all fields but a char tail."""
        return sum(f.size for f in self.fields)

    @property
    def min_len(self) -> int:
        """Shortest acceptable payload: up to the end of the last required field."""
        end = 0
        offset = 0
        for f in self.fields:
            offset += f.size
            if f.default is None and not f.is_tail:
                end = offset
        return end

    @property
    def has_tail(self) -> bool:
        return bool(self.fields) and self.fields[-1].is_tail

    @property
    def max_len(self) -> int:
        return MAX_PAYLOAD_LEN if self.has_tail else self.fixed_len


@dataclass(frozen=True, slots=True)
class EnumValue:
    value: int
    name: str
    doc: str


# Values of the enumerated fields. Bit sets say so in their name.
ENUMS: dict[str, tuple[EnumValue, ...]] = {
    "SensorBits": (
        EnumValue(0x01, "ACCEL", "accelerometer present (RawImu accel_counts valid)"),
        EnumValue(0x02, "GYRO", "gyroscope present (RawImu gyro_counts valid)"),
        EnumValue(0x04, "MAG", "magnetometer present (RawImu mag_counts valid)"),
        EnumValue(0x08, "PRESSURE", "barometer present (Pressure packets)"),
        EnumValue(0x10, "TEMPERATURE", "temperature sensor present (Temperature packets)"),
        EnumValue(0x20, "ORIENTATION", "on-board fusion present (Orientation packets)"),
    ),
    "AxisCode": (
        EnumValue(1, "POS_X", "board axis = +sent x"),
        EnumValue(-1, "NEG_X", "board axis = -sent x"),
        EnumValue(2, "POS_Y", "board axis = +sent y"),
        EnumValue(-2, "NEG_Y", "board axis = -sent y"),
        EnumValue(3, "POS_Z", "board axis = +sent z"),
        EnumValue(-3, "NEG_Z", "board axis = -sent z"),
    ),
    "FusionFrame": (
        EnumValue(0, "NONE", "no on-board fusion / not stated"),
        EnumValue(1, "NED", "NXP Aerospace/NED: quaternion rotates device vectors into North-East-Down"),
        EnumValue(2, "ANDROID", "NXP Android: quaternion rotates device vectors into East-North-Up"),
        EnumValue(3, "WIN8", "NXP Windows 8: quaternion rotates device vectors into East-North-Up"),
    ),
    "Algorithm": (
        EnumValue(0, "OTHER", "unknown or vendor algorithm"),
        EnumValue(1, "TILT", "accelerometer tilt (NXP Q3)"),
        EnumValue(2, "ECOMPASS", "accelerometer + magnetometer eCompass (NXP Q6MA)"),
        EnumValue(3, "GYRO", "gyro integration only (NXP Q3G)"),
        EnumValue(4, "KALMAN6", "accelerometer + gyro Kalman (NXP Q6AG)"),
        EnumValue(6, "COMPASS2D", "magnetometer-only 2D compass (NXP Q3M)"),
        EnumValue(8, "KALMAN9", "9-axis Kalman (NXP Q9)"),
    ),
    "CommandOp": (
        EnumValue(0, "PING", "do nothing; the board answers with an Ack"),
        EnumValue(1, "SEND_HELLO", "send a Hello now (then the Ack)"),
        EnumValue(2, "START_STREAM", "start sending sensor packets"),
        EnumValue(3, "STOP_STREAM", "stop sending sensor packets (Hello, Ack, CalEcho and Log still flow)"),
        EnumValue(4, "SET_RATE_HZ", "set the sample rate to `arg` Hz (Ack BAD_ARG if unsupported)"),
        EnumValue(5, "GET_CAL", "send the CalEcho of calibration `arg` (a CalSensor)"),
        EnumValue(6, "CLEAR_CAL", "reset calibration `arg` (a CalSensor) to identity and echo it"),
    ),
    "AckStatus": (
        EnumValue(0, "OK", "done"),
        EnumValue(1, "UNSUPPORTED", "the board does not implement this op or packet"),
        EnumValue(2, "BAD_ARG", "the argument or calibration was rejected"),
        EnumValue(3, "BUSY", "try again later"),
        EnumValue(4, "FAILED", "tried and failed (e.g. flash write error)"),
    ),
    "CalSensor": (
        EnumValue(0, "MAG", "magnetometer: offset in uT (hard iron V), matrix = inverse soft iron invW"),
        EnumValue(1, "ACCEL", "accelerometer: offset in g, matrix = R0^T * invW"),
        EnumValue(2, "GYRO", "gyroscope: offset in deg/s (bias), matrix usually identity"),
    ),
    "CalFlags": (
        EnumValue(0x01, "PERSISTENT", "stored in non-volatile memory (survives a reset)"),
        EnumValue(0x02, "ACTIVE", "applied by the board's own fusion"),
    ),
    "LogLevel": (
        EnumValue(0, "DEBUG", "debug"),
        EnumValue(1, "INFO", "info"),
        EnumValue(2, "WARNING", "warning"),
        EnumValue(3, "ERROR", "error"),
    ),
}

_SEQ = FieldSpec("seq", "uint16_t", unit="count", doc="Sample counter of the RawImu stream; wraps at 65536.")
_SEQ_ASSOC = FieldSpec(
    "seq", "uint16_t", unit="count", doc="The RawImu seq of the same instant (association only; gaps are not counted)."
)
_T_US = FieldSpec("t_us", "uint32_t", unit="us", doc="Board clock at the measurement, microseconds; wraps at 2^32 (71.6 min).")
_TOKEN = FieldSpec("token", "uint16_t", doc="Chosen by the host, echoed in the Ack/CalEcho that answers (0 = unsolicited).")

_CAL_FIELDS = (
    FieldSpec("sensor", "uint8_t", enum="CalSensor", doc="Which calibration."),
    FieldSpec("offset", "float", 3, unit="uT | g | deg/s", doc="V, subtracted first, in the sensor's unit (see CalSensor)."),
    FieldSpec("matrix", "float", 9, unit="1", doc="Row-major 3x3 M applied after: calibrated = M * (raw - offset)."),
    FieldSpec("magnitude", "float", unit="uT | g | deg/s", doc="Expected |calibrated| (geomagnetic B for the mag, 1 g for the accel, 0 when meaningless)."),
)

PACKETS: tuple[PacketSpec, ...] = (
    PacketSpec(
        0x01,
        "Hello",
        "board->host",
        (
            FieldSpec("protocol_version", "uint8_t", doc="PROTOCOL_VERSION of the table the firmware was built from."),
            FieldSpec("schema_hash", "uint32_t", doc="schema_hash(protocol_version) of that table (CRC-32 of the layout)."),
            FieldSpec("board_id", "uint32_t", doc="Unique per board (e.g. a hash of the MCU unique id); keys stored calibrations."),
            FieldSpec("board_name", "char", 16, doc="Board model, UTF-8, NUL-padded."),
            FieldSpec("firmware_version", "char", 16, doc="Firmware version, UTF-8, NUL-padded."),
            FieldSpec("sensors", "uint8_t", enum="SensorBits", doc="Bit set of the sensors present."),
            FieldSpec("sample_rate_hz", "float", unit="Hz", doc="Nominal RawImu rate."),
            FieldSpec("accel_counts_per_g", "float", unit="counts/g", doc="Accelerometer scale: g = counts / this."),
            FieldSpec("gyro_counts_per_dps", "float", unit="counts/(deg/s)", doc="Gyroscope scale: deg/s = counts / this."),
            FieldSpec("mag_counts_per_ut", "float", unit="counts/uT", doc="Magnetometer scale: uT = counts / this."),
            FieldSpec("pressure_counts_per_pa", "float", unit="counts/Pa", default=4.0, doc="Barometer scale: Pa = counts / this."),
            FieldSpec("temperature_counts_per_c", "float", unit="counts/degC", default=256.0, doc="Temperature scale."),
            FieldSpec("temperature_offset_c", "float", unit="degC", default=0.0, doc="degC = counts / scale + this."),
            FieldSpec("accel_axes", "int8_t", 3, enum="AxisCode", default=(1, 2, 3), doc="Board x, y, z from the sent accel axes."),
            FieldSpec("gyro_axes", "int8_t", 3, enum="AxisCode", default=(1, 2, 3), doc="Board x, y, z from the sent gyro axes."),
            FieldSpec("mag_axes", "int8_t", 3, enum="AxisCode", default=(1, 2, 3), doc="Board x, y, z from the sent mag axes."),
            FieldSpec("fusion_frame", "uint8_t", enum="FusionFrame", default=0, doc="Frame of the on-board fusion, if any."),
        ),
        "Who the board is and how to read it. Sent at boot, on SEND_HELLO, and about once a second so that a "
        "reader attaching late learns the scales.",
    ),
    PacketSpec(
        0x02,
        "RawImu",
        "board->host",
        (
            _SEQ,
            _T_US,
            FieldSpec("accel_counts", "int16_t", 3, unit="counts", doc="Specific force (+1 g on the up axis at rest), raw."),
            FieldSpec("gyro_counts", "int16_t", 3, unit="counts", doc="Angular rate, right-handed about each axis, raw."),
            FieldSpec("mag_counts", "int16_t", 3, unit="counts", doc="Magnetic flux density, raw (uncalibrated)."),
        ),
        "One sample of the inertial sensors in counts; Hello gives the scales and axis maps.",
    ),
    PacketSpec(
        0x03,
        "Pressure",
        "board->host",
        (_SEQ_ASSOC, _T_US, FieldSpec("pressure_counts", "int32_t", unit="counts", doc="Absolute pressure, raw.")),
        "One barometer reading (usually at a lower rate than RawImu).",
    ),
    PacketSpec(
        0x04,
        "Temperature",
        "board->host",
        (_SEQ_ASSOC, _T_US, FieldSpec("temperature_counts", "int16_t", unit="counts", doc="Temperature, raw.")),
        "One temperature reading.",
    ),
    PacketSpec(
        0x05,
        "Orientation",
        "board->host",
        (
            _SEQ_ASSOC,
            _T_US,
            FieldSpec("quat_wxyz", "float", 4, unit="1", doc="w, x, y, z; rotates device vectors into the frame's global frame."),
            FieldSpec("frame", "uint8_t", enum="FusionFrame", doc="Convention of quat_wxyz."),
            FieldSpec("algorithm", "uint8_t", enum="Algorithm", default=0, doc="Which on-board algorithm produced it."),
        ),
        "An orientation fused on the board.",
    ),
    PacketSpec(
        0x0F,
        "Log",
        "board->host",
        (
            FieldSpec("level", "uint8_t", enum="LogLevel", doc="Severity."),
            FieldSpec("text", "char", 0, doc="UTF-8 text, the rest of the payload (at most 254 bytes), no NUL needed."),
        ),
        "A line of text for people.",
    ),
    PacketSpec(
        0x10,
        "Command",
        "host->board",
        (
            _TOKEN,
            FieldSpec("op", "uint8_t", enum="CommandOp", doc="What to do."),
            FieldSpec("arg", "int32_t", default=0, doc="Argument of op (see CommandOp)."),
        ),
        "A request from the studio; the board answers with an Ack carrying the same token.",
    ),
    PacketSpec(
        0x11,
        "CalWrite",
        "host->board",
        (_TOKEN,) + _CAL_FIELDS,
        "A calibration to store: calibrated = matrix * (raw_in_units - offset). The board answers with an Ack "
        "and a CalEcho of what it stored.",
    ),
    PacketSpec(
        0x20,
        "Ack",
        "board->host",
        (
            _TOKEN,
            FieldSpec("acked_id", "uint8_t", doc="Packet id answered (0x10 Command, 0x11 CalWrite)."),
            FieldSpec("op", "uint8_t", enum="CommandOp", doc="The Command's op (0 for CalWrite)."),
            FieldSpec("status", "uint8_t", enum="AckStatus", doc="Outcome."),
        ),
        "The answer to a Command or a CalWrite.",
    ),
    PacketSpec(
        0x21,
        "CalEcho",
        "board->host",
        (_TOKEN,)
        + _CAL_FIELDS
        + (FieldSpec("flags", "uint8_t", enum="CalFlags", default=0, doc="How it is stored."),),
        "The calibration the board holds, read back from where it stored it (after CalWrite, GET_CAL, CLEAR_CAL, "
        "or at boot).",
    ),
)

PACKETS_BY_ID: dict[int, PacketSpec] = {p.id: p for p in PACKETS}
PACKETS_BY_NAME: dict[str, PacketSpec] = {p.name: p for p in PACKETS}


def enum_value(enum: str, name: str) -> int:
    """The value of `name` in ENUMS[enum] (case-insensitive); raises KeyError when unknown."""
    for v in ENUMS[enum]:
        if v.name == name.upper():
            return v.value
    raise KeyError(f"{enum} has no value named {name!r}")


def enum_name(enum: str, value: int) -> str | None:
    """The name of `value` in ENUMS[enum], or None when the value is not listed."""
    for v in ENUMS[enum]:
        if v.value == value:
            return v.name
    return None


def schema_text(version: int = PROTOCOL_VERSION, packets: tuple[PacketSpec, ...] = PACKETS) -> str:
    """The canonical layout text that schema_hash() fingerprints: ids, names, C types and counts only.

    Units and docs are left out so that they can be improved without changing the hash; only packets
    and fields with `since <= version` are included, so a studio can check an older board exactly.
    """
    parts = []
    for p in sorted(packets, key=lambda p: p.id):
        if p.since > version:
            continue
        fields = ",".join(f"{f.ctype} {f.name}[{f.count}]" for f in p.fields if f.since <= version)
        parts.append(f"{p.id}:{p.name}({fields});")
    return "".join(parts)


def schema_hash(version: int = PROTOCOL_VERSION, packets: tuple[PacketSpec, ...] = PACKETS) -> int:
    """CRC-32 of schema_text(): the layout fingerprint a board sends in Hello (mavlink crc_extra spirit)."""
    return binascii.crc32(schema_text(version, packets).encode("ascii")) & 0xFFFFFFFF


def check_table(packets: tuple[PacketSpec, ...] = PACKETS) -> list[str]:
    """Problems in a table (empty when it follows the rules above); used by tests and `check`."""
    problems: list[str] = []
    ids = [p.id for p in packets]
    if len(set(ids)) != len(ids):
        problems.append("duplicate packet ids")
    for p in packets:
        if not 0 < p.id < 256:
            problems.append(f"{p.name}: id {p.id} out of 1..255")
        if p.direction not in ("board->host", "host->board"):
            problems.append(f"{p.name}: bad direction {p.direction!r}")
        if p.fixed_len > MAX_PAYLOAD_LEN:
            problems.append(f"{p.name}: payload {p.fixed_len} > {MAX_PAYLOAD_LEN}")
        names = [f.name for f in p.fields]
        if len(set(names)) != len(names):
            problems.append(f"{p.name}: duplicate field names")
        seen_default = False
        for i, f in enumerate(p.fields):
            if f.ctype not in CTYPES:
                problems.append(f"{p.name}.{f.name}: unknown ctype {f.ctype}")
            if f.is_tail and i != len(p.fields) - 1:
                problems.append(f"{p.name}.{f.name}: a char tail must be the last field")
            if f.count < 0 or (f.count == 0 and not f.is_tail):
                problems.append(f"{p.name}.{f.name}: bad count {f.count}")
            if f.default is not None:
                seen_default = True
            elif seen_default and not f.is_tail:
                problems.append(f"{p.name}.{f.name}: required field after a defaulted one")
            if f.since > p.since and f.default is None:
                problems.append(f"{p.name}.{f.name}: an appended field needs a default")
            if f.since > PROTOCOL_VERSION or p.since > PROTOCOL_VERSION:
                problems.append(f"{p.name}.{f.name}: since > PROTOCOL_VERSION")
            if f.enum is not None and f.enum not in ENUMS:
                problems.append(f"{p.name}.{f.name}: unknown enum {f.enum}")
    return problems
