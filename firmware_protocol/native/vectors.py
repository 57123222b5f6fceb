"""The golden vectors, derived from the table: CRC checks, COBS edge cases, and packets with their frames.

Three sources, as in mavlink's test generator:
1. values derived from each field's wire offset (`offset_value`), one vector per packet;
2. hand-picked edge cases: all-zero payloads, extreme counts, the t_us wrap, 16-byte names without NUL,
   Log frames whose bodies are runs of exactly 254, 255 and 258 non-zero bytes (the COBS block limits);
3. the CRC catalogue check ("123456789" -> 0x29B1).
Python (tests) and C (c/test_sfp.c) must both reproduce every frame byte for byte.
"""

from __future__ import annotations

import dataclasses
import struct
from typing import Any

from firmware_protocol.native.cobs import cobs_encode
from firmware_protocol.native.codec import CODEC
from firmware_protocol.native.crc import crc16
from firmware_protocol.native.packets import (
    Ack,
    CalEcho,
    CalWrite,
    Command,
    Hello,
    Log,
    Orientation,
    Pressure,
    RawImu,
    Temperature,
)
from firmware_protocol.native.spec import PACKETS, PROTOCOL_VERSION, FieldSpec, PacketSpec, schema_hash

_INT_RANGES = {
    "uint8_t": (0, 0xFF),
    "int8_t": (-0x80, 0x7F),
    "uint16_t": (0, 0xFFFF),
    "int16_t": (-0x8000, 0x7FFF),
    "uint32_t": (0, 0xFFFFFFFF),
    "int32_t": (-0x80000000, 0x7FFFFFFF),
}


def f32(x: float) -> float:
    """`x` rounded to the nearest binary32, as it will come back from the wire."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def offset_value(f: FieldSpec, offset: int) -> Any:
    """A deterministic test value for field `f` at wire `offset` (mavlink gen_test_value spirit)."""

    def one(o: int, j: int) -> Any:
        if f.ctype == "float":
            return (-1.0) ** j * (17.0 + 7.0 * o) / 4.0
        lo, hi = _INT_RANGES[f.ctype]
        span = hi - lo + 1
        return lo + (0x5A + 0x3B * o + 0x01010101 * (o % 5)) % span

    if f.ctype == "char":
        n = f.count // 2 if f.count else 20
        return "".join(chr(ord("A") + (offset + k) % 26) for k in range(n))
    if f.count == 1:
        return one(offset, 0)
    return tuple(one(offset + j * f.size // f.count, j) for j in range(f.count))


def offset_packet(spec: PacketSpec, cls: type) -> Any:
    kwargs, offset = {}, 0
    for f in spec.fields:
        kwargs[f.name] = offset_value(f, offset)
        offset += f.size
    return cls(**kwargs)


def _log_nonzero(text_len: int, level: int = 1) -> Log:
    """A Log of `text_len` characters whose body has no zero byte except the level (when it is 0).

    With level 1 the whole body (id, level, text, CRC) is one run of text_len + 4 non-zero bytes; with
    level 0 the run after the zero is text_len + 2 bytes.
    """
    for fill in range(ord("A"), ord("z") + 1):
        log = Log(level, chr(fill) * text_len)
        body = CODEC.encode_body(log)
        if 0 not in body[2:] and body[0] != 0:
            return log
    raise AssertionError("no fill character gives a CRC without zero bytes")


def _sim_hello() -> Hello:
    return Hello(
        protocol_version=PROTOCOL_VERSION,
        schema_hash=schema_hash(),
        board_id=0x5F10_0001,
        board_name="sim-board",
        firmware_version="studio-sim 1.0",
        sensors=0x1F,
        sample_rate_hz=100.0,
        accel_counts_per_g=8192.0,
        gyro_counts_per_dps=16.0,
        mag_counts_per_ut=10.0,
    )


def packet_cases() -> list[tuple[str, Any]]:
    """(name, packet) for every golden packet vector, in a stable order."""
    cases: list[tuple[str, Any]] = []
    for spec in PACKETS:
        cases.append((f"{spec.name} offset-derived values", offset_packet(spec, CODEC.layouts[spec.id].cls)))
    identity = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    hello = _sim_hello()
    cases += [
        ("Hello simulator defaults", hello),
        (
            "Hello NED-mounted board with on-board fusion",
            dataclasses.replace(
                hello,
                board_name="ABCDEFGHIJKLMNOP",
                firmware_version="v2.3.4-rc1+g1234",
                sensors=0x3F,
                accel_axes=(2, 1, -3),
                gyro_axes=(2, 1, -3),
                mag_axes=(-1, 2, -3),
                fusion_frame=1,
                temperature_offset_c=25.0,
            ),
        ),
        ("RawImu all-zero payload", RawImu(0, 0, (0, 0, 0), (0, 0, 0), (0, 0, 0))),
        ("RawImu extreme counts max", RawImu(0xFFFF, 0xFFFFFFFF, (32767,) * 3, (32767,) * 3, (32767,) * 3)),
        ("RawImu extreme counts min", RawImu(0, 0, (-32768,) * 3, (-32768,) * 3, (-32768,) * 3)),
        ("RawImu before t_us wrap", RawImu(65535, 0xFFFFFF9C, (0, 0, 8192), (-1, 1, 0), (250, -40, -480))),
        ("RawImu after t_us wrap", RawImu(0, 0x00002710, (1, -1, 8193), (0, 0, -1), (251, -41, -479))),
        ("RawImu all 0xFF bytes", RawImu(0xFFFF, 0xFFFFFFFF, (-1, -1, -1), (-1, -1, -1), (-1, -1, -1))),
        ("Pressure sea level", Pressure(7, 1_000_000, 405_300)),
        ("Pressure extremes", Pressure(0xFFFF, 0xFFFFFFFF, -0x80000000)),
        ("Temperature 25.5 C", Temperature(7, 1_000_000, 6528)),
        ("Orientation identity NED", Orientation(1, 1234, (1.0, 0.0, 0.0, 0.0), 1, 8)),
        ("Orientation negative components", Orientation(2, 5678, (f32(0.5), f32(-0.5), f32(0.5), f32(-0.5)), 2, 4)),
        ("Log empty text", Log(1, "")),
        ("Log UTF-8 text", Log(2, "mag field 48.2 \u00b5T, \u00b13 %")),
        ("Log body run of 254 non-zero bytes", _log_nonzero(250)),
        ("Log body run of 255 non-zero bytes", _log_nonzero(251)),
        ("Log longest payload (258-byte body)", _log_nonzero(254)),
        ("Log 254-byte run at the end after a zero", _log_nonzero(252, level=0)),
        ("Command PING", Command(1, 0)),
        ("Command SET_RATE_HZ 200", Command(0xBEEF, 4, 200)),
        ("Command negative arg", Command(0xFFFF, 6, -1)),
        ("CalWrite identity mag", CalWrite(42, 0, (0.0, 0.0, 0.0), identity, 50.0)),
        (
            "CalWrite hard and soft iron",
            CalWrite(43, 0, (f32(12.5), f32(-30.25), f32(7.75)), tuple(f32(v) for v in (1.02, 0.01, -0.02, 0.01, 0.98, 0.03, -0.02, 0.03, 1.0)), f32(48.3)),
        ),
        ("Ack OK", Ack(43, 0x11, 0, 0)),
        ("Ack unsupported op", Ack(7, 0x10, 9, 1)),
        ("CalEcho stored persistently", CalEcho(43, 0, (f32(12.5), f32(-30.25), f32(7.75)), identity, f32(48.3), 3)),
        ("CalEcho all-zero payload", CalEcho(0, 0, (0.0,) * 3, (0.0,) * 9, 0.0, 0)),
    ]
    return cases


def crc_cases() -> list[tuple[str, bytes]]:
    return [
        ("catalogue check", b"123456789"),
        ("empty", b""),
        ("single zero", b"\x00"),
        ("0xFF x 4", b"\xff" * 4),
    ]


def cobs_cases() -> list[tuple[str, bytes]]:
    nz = bytes((i % 255) + 1 for i in range(600))
    return [
        ("empty", b""),
        ("one zero", b"\x00"),
        ("two zeros", b"\x00\x00"),
        ("mixed", b"\x11\x22\x00\x33"),
        ("253 non-zero", nz[:253]),
        ("254 non-zero", nz[:254]),
        ("255 non-zero", nz[:255]),
        ("254 non-zero then zero", nz[:254] + b"\x00"),
        ("zero then 254 non-zero", b"\x00" + nz[:254]),
        ("508 non-zero", nz[:508]),
        ("258 zeros", b"\x00" * 258),
    ]


def jsonable(value: Any) -> Any:
    if isinstance(value, tuple):
        return [jsonable(v) for v in value]
    return value


def build_vectors() -> dict[str, Any]:
    """The content of vectors/vectors.json."""
    packets = []
    for name, packet in packet_cases():
        layout = CODEC.layout_of(packet)
        packets.append(
            {
                "name": name,
                "packet": layout.spec.name,
                "id": layout.id,
                "fields": {f.name: jsonable(getattr(packet, f.name)) for f in layout.spec.fields},
                "payload_hex": CODEC.encode_payload(packet).hex(),
                "frame_hex": CODEC.encode(packet).hex(),
            }
        )
    return {
        "generated_by": "firmware_protocol/native/gen.py from spec.py - do not edit",
        "protocol_version": PROTOCOL_VERSION,
        "schema_hash": schema_hash(),
        "crc16": [{"name": n, "data_hex": d.hex(), "crc": crc16(d)} for n, d in crc_cases()],
        "cobs": [{"name": n, "data_hex": d.hex(), "encoded_hex": cobs_encode(d).hex()} for n, d in cobs_cases()],
        "packets": packets,
    }
