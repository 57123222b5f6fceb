"""NativeParser: the deframer and the codec together, raw chunks in, packets and DecodeErrors out, with counters.

Every error is a value in the output list (with the stream offset of the damaged frame) and is
counted; a CRC-valid frame with an id this table does not know is an `unknown_type` error counted in
`unknown_ids` (a newer board may send packets an older studio does not know), and a payload that
breaks the versioning rules is a `length` error counted in `length_errors`.
"""

from __future__ import annotations

from typing import Any

from firmware_protocol.errors import DecodeError
from firmware_protocol.native.codec import CODEC, Codec
from firmware_protocol.native.framing import Deframer
from firmware_protocol.native.packets import Packet
from firmware_protocol.native.spec import MAX_ENCODED_LEN


class NativeParser:
    """Incremental parser of the native protocol. `feed(chunk)` never raises on bad bytes."""

    dialect = "native"

    def __init__(self, codec: Codec = CODEC, max_encoded_len: int = MAX_ENCODED_LEN) -> None:
        self.codec = codec
        self.deframer = Deframer(max_encoded_len)
        self.messages = 0
        self.errors = 0
        self.unknown_ids = 0
        self.length_errors = 0
        self._layouts = codec.layouts
        # Fast path per id: (unpack_from, build, fixed_len) of packets without a text tail.
        self._fast = {
            i: (lay.struct.unpack_from, lay.build, lay.fixed_len) for i, lay in codec.layouts.items() if not lay.has_tail
        }

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Packet | DecodeError]:
        """Packets and errors completed by `chunk`, in stream order."""
        out: list[Any] = []
        layouts = self._layouts
        fast = self._fast
        messages = 0
        for body in self.deframer.feed(chunk):
            if body.__class__ is DecodeError:
                out.append(body)
                self.errors += 1
                continue
            entry = fast.get(body[0])
            if entry is not None and len(body) > entry[2]:
                out.append(entry[1](entry[0](body, 1)))
                messages += 1
                continue
            layout = layouts.get(body[0])
            if layout is None:
                self.unknown_ids += 1
                self.errors += 1
                out.append(DecodeError("unknown_type", f"packet id 0x{body[0]:02X} is not in the table"))
                continue
            n = len(body) - 1
            packet = layout.decode(body, 1, n) if n <= layout.max_len or not layout.has_tail else None
            if packet is None:
                packet = DecodeError("length", f"{layout.spec.name} payload of {n} bytes is too long")
            if packet.__class__ is DecodeError:
                self.length_errors += 1
                self.errors += 1
            else:
                self.messages += 1
            out.append(packet)
        self.messages += messages
        return out

    def stats(self) -> dict[str, int]:
        """bytes, messages, errors, frames, crc_errors, cobs_errors, oversize, short_frames, partial_start,
        resyncs, dropped_bytes, unknown_ids, length_errors."""
        out: dict[str, int] = {"bytes": self.deframer.counters.bytes, "messages": self.messages, "errors": self.errors}
        out.update(self.deframer.counters.as_dict())
        out["unknown_ids"] = self.unknown_ids
        out["length_errors"] = self.length_errors
        return out

