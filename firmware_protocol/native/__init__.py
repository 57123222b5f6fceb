"""The studio's own wire protocol ("native"): COBS frames with a CRC-16, a packet table, a C encoder.

Public names:
- spec: PACKETS, PacketSpec, FieldSpec, ENUMS, PROTOCOL_VERSION, schema_hash(), MAX_* limits;
- packets: Hello, RawImu, Pressure, Temperature, Orientation, Log, Command, CalWrite, Ack, CalEcho;
- codec: encode(packet) -> frame bytes, decode_body(id + payload) -> packet | DecodeError, Codec;
- framing: Deframer (chunks -> bodies | errors, FrameCounters);
- parser: NativeParser (chunks -> packets | errors, stats()).
See firmware_protocol/README.md for the wire format and the versioning rules.
"""

from firmware_protocol.native.codec import CODEC as CODEC
from firmware_protocol.native.codec import Codec as Codec
from firmware_protocol.native.codec import decode_body as decode_body
from firmware_protocol.native.codec import encode as encode
from firmware_protocol.native.codec import encode_payload as encode_payload
from firmware_protocol.native.codec import frame_from_payload as frame_from_payload
from firmware_protocol.native.framing import Deframer as Deframer
from firmware_protocol.native.framing import FrameCounters as FrameCounters
from firmware_protocol.native.packets import Ack as Ack
from firmware_protocol.native.packets import CalEcho as CalEcho
from firmware_protocol.native.packets import CalWrite as CalWrite
from firmware_protocol.native.packets import Command as Command
from firmware_protocol.native.packets import Hello as Hello
from firmware_protocol.native.packets import Log as Log
from firmware_protocol.native.packets import Orientation as Orientation
from firmware_protocol.native.packets import Packet as Packet
from firmware_protocol.native.packets import Pressure as Pressure
from firmware_protocol.native.packets import RawImu as RawImu
from firmware_protocol.native.packets import Temperature as Temperature
from firmware_protocol.native.parser import NativeParser as NativeParser
from firmware_protocol.native.spec import ENUMS as ENUMS
from firmware_protocol.native.spec import MAX_FRAME_LEN as MAX_FRAME_LEN
from firmware_protocol.native.spec import MAX_PAYLOAD_LEN as MAX_PAYLOAD_LEN
from firmware_protocol.native.spec import PACKETS as PACKETS
from firmware_protocol.native.spec import PROTOCOL_VERSION as PROTOCOL_VERSION
from firmware_protocol.native.spec import FieldSpec as FieldSpec
from firmware_protocol.native.spec import PacketSpec as PacketSpec
from firmware_protocol.native.spec import enum_name as enum_name
from firmware_protocol.native.spec import enum_value as enum_value
from firmware_protocol.native.spec import schema_hash as schema_hash
