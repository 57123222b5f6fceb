"""Packets to payload bytes and back, with layouts built from the spec table (little-endian, packed).

`encode(packet)` gives a complete frame, `encode_payload(packet)` the payload alone, and
`decode_body(id + payload)` a packet or a DecodeError. Decoding follows the versioning rules of spec.py:
a longer payload decodes with its unknown tail ignored; a shorter one that stops on a field boundary
after the required fields gets the table's defaults; anything else is a `length` error.

Like `dataclasses` and `namedtuple`, a small constructor per packet is compiled from the table at import,
so the hot path is one `Struct.unpack_from` and one constructor call. Encoding raises ValueError for
values that do not fit their field (a caller's mistake); decoding never raises.
"""

from __future__ import annotations

import dataclasses
import struct
from typing import Any, Callable

from firmware_protocol.errors import DecodeError
from firmware_protocol.native.cobs import cobs_encode
from firmware_protocol.native.crc import crc16
from firmware_protocol.native.packets import CLASSES_BY_ID, Packet
from firmware_protocol.native.spec import CTYPES, MAX_PAYLOAD_LEN, PACKETS, FieldSpec, PacketSpec


def _cstr(raw: bytes) -> str:
    """A NUL-terminated or NUL-padded UTF-8 byte string as text (bad bytes become U+FFFD)."""
    return raw.split(b"\x00", 1)[0].decode("utf-8", "replace")


def _check_len(values: Any, count: int, name: str) -> Any:
    if len(values) != count:
        raise ValueError(f"{name} needs {count} values, got {len(values)}")
    return values


class Layout:
    """The wire layout of one packet: a struct for its fixed fields plus compiled build/flatten functions."""

    def __init__(self, spec: PacketSpec, cls: type) -> None:
        names = [f.name for f in spec.fields]
        cls_names = [f.name for f in dataclasses.fields(cls)]
        if names != cls_names:
            raise ValueError(f"{cls.__name__} fields {cls_names} do not match the table {names}")
        self.spec = spec
        self.cls = cls
        self.id = spec.id
        self.fixed_fields = tuple(f for f in spec.fields if not f.is_tail)
        self.has_tail = spec.has_tail
        self.fixed_len = spec.fixed_len
        self.min_len = spec.min_len
        self.max_len = spec.max_len
        self.struct = struct.Struct("<" + "".join(_fmt(f) for f in self.fixed_fields))
        self.build: Callable[..., Any] = self._compile_build()
        self.flatten: Callable[[Any], tuple] = self._compile_flatten()

    def _compile_build(self) -> Callable[..., Any]:
        args, i = [], 0
        for f in self.fixed_fields:
            if f.ctype == "char":
                args.append(f"_cstr(v[{i}])")
                i += 1
            elif f.count == 1:
                args.append(f"v[{i}]")
                i += 1
            else:
                args.append(f"v[{i}:{i + f.count}]")
                i += f.count
        if self.has_tail:
            args.append("_cstr(tail)")
        src = f"def build(v, tail=b''):\n    return cls({', '.join(args)})\n"
        env: dict[str, Any] = {"cls": self.cls, "_cstr": _cstr}
        exec(src, env)  # noqa: S102 - source built from the table above, as dataclasses does
        return env["build"]

    def _compile_flatten(self) -> Callable[[Any], tuple]:
        items = []
        for f in self.fixed_fields:
            if f.ctype == "char":
                items.append(f"p.{f.name}.encode('utf-8')")
            elif f.count == 1:
                items.append(f"p.{f.name}")
            else:
                items.append(f"*_check_len(p.{f.name}, {f.count}, {f.name!r})")
        src = f"def flatten(p):\n    return ({', '.join(items)}{',' if len(items) == 1 else ''})\n"
        env: dict[str, Any] = {"_check_len": _check_len}
        exec(src, env)  # noqa: S102
        return env["flatten"]

    def encode_payload(self, packet: Any) -> bytes:
        try:
            payload = self.struct.pack(*self.flatten(packet))
        except (struct.error, OverflowError, TypeError, AttributeError) as exc:
            raise ValueError(f"{self.spec.name}: {exc}") from None
        if self.has_tail:
            tail_field = self.spec.fields[-1]
            text = getattr(packet, tail_field.name)
            if not isinstance(text, str):
                raise ValueError(f"{self.spec.name}.{tail_field.name} must be str")
            payload += text.encode("utf-8")[: MAX_PAYLOAD_LEN - self.fixed_len]
        return payload

    def decode(self, buf: Any, start: int, length: int) -> Any:
        """The packet in buf[start:start+length], or a DecodeError; never raises."""
        if length >= self.fixed_len:
            values = self.struct.unpack_from(buf, start)
            if self.has_tail:
                return self.build(values, bytes(buf[start + self.fixed_len : start + length]))
            return self.build(values)
        return self._decode_short(bytes(buf[start : start + length]))

    def _decode_short(self, payload: bytes) -> Any:
        length = len(payload)
        if length < self.min_len:
            return DecodeError(
                "length", f"{self.spec.name} payload of {length} bytes is shorter than its {self.min_len} required bytes"
            )
        kwargs: dict[str, Any] = {}
        offset = 0
        for f in self.fixed_fields:
            if offset + f.size > length:
                if offset != length:
                    return DecodeError(
                        "length", f"{self.spec.name} payload of {length} bytes ends inside field {f.name}"
                    )
                kwargs[f.name] = f.default
                continue
            value = struct.unpack_from("<" + _fmt(f), payload, offset)
            if f.ctype == "char":
                kwargs[f.name] = _cstr(value[0])
            else:
                kwargs[f.name] = value[0] if f.count == 1 else value
            offset += f.size
        return self.cls(**kwargs)


def _fmt(f: FieldSpec) -> str:
    letter = CTYPES[f.ctype][0]
    if f.ctype == "char":
        return f"{f.count}s"
    return letter if f.count == 1 else f"{f.count}{letter}"


class Codec:
    """Encoder and decoder for one packet table (the default table unless a test passes another)."""

    def __init__(self, packets: tuple[PacketSpec, ...] = PACKETS, classes: dict[int, type] | None = None) -> None:
        classes = CLASSES_BY_ID if classes is None else classes
        self.layouts: dict[int, Layout] = {p.id: Layout(p, classes[p.id]) for p in packets}
        self._by_class: dict[type, Layout] = {lay.cls: lay for lay in self.layouts.values()}

    def layout_of(self, packet: Any) -> Layout:
        try:
            return self._by_class[type(packet)]
        except KeyError:
            raise ValueError(f"{type(packet).__name__} is not a packet of this table") from None

    def encode_payload(self, packet: Any) -> bytes:
        """The payload bytes of `packet` (no id, no CRC)."""
        return self.layout_of(packet).encode_payload(packet)

    def encode_body(self, packet: Any) -> bytes:
        """id | payload | crc16 LE: the bytes that COBS then encodes."""
        layout = self.layout_of(packet)
        return body_from_payload(layout.id, layout.encode_payload(packet))

    def encode(self, packet: Any) -> bytes:
        """The complete frame of `packet`: COBS(body) followed by the 0x00 delimiter."""
        return cobs_encode(self.encode_body(packet)) + b"\x00"

    def decode_payload(self, packet_id: int, payload: bytes | bytearray | memoryview) -> Any:
        """The packet of `packet_id` carried by `payload`, or a DecodeError."""
        layout = self.layouts.get(packet_id)
        if layout is None:
            return DecodeError("unknown_type", f"packet id 0x{packet_id:02X} is not in the table")
        return layout.decode(payload, 0, len(payload))

    def decode_body(self, body: bytes | bytearray | memoryview) -> Any:
        """Decode id | payload (CRC already checked and removed)."""
        if len(body) < 1:
            return DecodeError("truncated", "empty frame body")
        return self.decode_payload(body[0], memoryview(body)[1:])


def body_from_payload(packet_id: int, payload: bytes) -> bytes:
    """id | payload | crc16 LE for a raw payload (used for hand-made edge cases and tests)."""
    if len(payload) > MAX_PAYLOAD_LEN:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_LEN}")
    head = bytes((packet_id,)) + payload
    crc = crc16(head)
    return head + bytes((crc & 0xFF, crc >> 8))


def frame_from_payload(packet_id: int, payload: bytes) -> bytes:
    """The complete frame for a raw payload."""
    return cobs_encode(body_from_payload(packet_id, payload)) + b"\x00"


CODEC = Codec()
"""The codec of the studio's table."""


def encode(packet: Packet) -> bytes:
    """The complete frame of `packet` (COBS + 0x00) with the default table."""
    return CODEC.encode(packet)


def encode_payload(packet: Packet) -> bytes:
    return CODEC.encode_payload(packet)


def decode_body(body: bytes | bytearray | memoryview) -> Packet | DecodeError:
    """Decode id | payload with the default table."""
    return CODEC.decode_body(body)
