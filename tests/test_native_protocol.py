"""The native protocol in Python: CRC, COBS, the table, golden vectors, versioning, and the deframer under abuse."""

from __future__ import annotations

import dataclasses
import json
import random
import struct
from dataclasses import dataclass
from typing import ClassVar

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_protocol.errors import DecodeError
from firmware_protocol.native import codec, gen, spec
from firmware_protocol.native.cobs import cobs_decode, cobs_encode, max_encoded_len
from firmware_protocol.native.codec import CODEC, Codec, body_from_payload, frame_from_payload
from firmware_protocol.native.crc import CRC16_CHECK, crc16, crc16_reference
from firmware_protocol.native.framing import Deframer
from firmware_protocol.native.packets import PACKET_CLASSES, Hello, Log, RawImu
from firmware_protocol.native.parser import NativeParser

VECTORS = json.loads((gen.ROOT / "vectors" / "vectors.json").read_text(encoding="utf-8"))
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def cobs_oracle(data: bytes) -> bytes:
    """COBS as the paper states it: append a zero, cut after each zero or 254 non-zeros, drop the final zero."""
    src = data + b"\x00"
    out = bytearray()
    i = 0
    while i < len(src):
        block = bytearray()
        while i < len(src) and src[i] != 0 and len(block) < 254:
            block.append(src[i])
            i += 1
        if len(block) < 254:
            i += 1  # the zero this block stands for
        out.append(len(block) + 1)
        out += block
    return bytes(out)


# ---------------------------------------------------------------- CRC


def test_crc_reproduces_the_catalogue_check_value():
    assert crc16(b"123456789") == CRC16_CHECK == 0x29B1
    assert crc16_reference(b"123456789") == 0x29B1


@given(st.binary(max_size=300))
def test_fast_crc_equals_the_bitwise_definition(data):
    assert crc16(data) == crc16_reference(data)


def test_crc_continues_across_pieces():
    assert crc16(b"6789", crc16(b"12345")) == 0x29B1


# ---------------------------------------------------------------- COBS


@given(st.binary(max_size=800))
def test_cobs_round_trips_without_zeros_and_within_its_bound(data):
    enc = cobs_encode(data)
    assert 0 not in enc
    assert len(enc) <= max_encoded_len(len(data))
    assert cobs_decode(enc) == data


@given(st.lists(st.sampled_from([b"\x00", b"\x01", b"\xff" * 253, b"\x07" * 254, b"\x09" * 255]), max_size=6))
def test_cobs_matches_the_paper_near_block_limits(pieces):
    data = b"".join(pieces)
    assert cobs_encode(data) == cobs_oracle(data)


def test_cobs_block_limits_are_encoded_canonically():
    nz = bytes(range(1, 255))
    assert cobs_encode(nz[:253]) == b"\xfe" + nz[:253]
    assert cobs_encode(nz) == b"\xff" + nz + b"\x01"
    assert cobs_encode(nz + b"\x05") == b"\xff" + nz + b"\x02\x05"
    assert cobs_decode(b"\xff" + nz) == nz  # the variant without the final 0x01 block is accepted too


@pytest.mark.parametrize("bad", [b"", b"\x00", b"\x05\x01\x02", b"\x03\x01\x00", b"\x02\x01\x04\x01"])
def test_cobs_decode_rejects_invalid_input(bad):
    assert cobs_decode(bad) is None


# ---------------------------------------------------------------- the table


def test_table_follows_its_own_rules():
    assert spec.check_table() == []


def test_packet_classes_match_the_table_field_by_field():
    for packet_spec, cls in zip(spec.PACKETS, PACKET_CLASSES):
        assert cls.ID == packet_spec.id
        assert [f.name for f in dataclasses.fields(cls)] == [f.name for f in packet_spec.fields]
        for f, df in zip(packet_spec.fields, dataclasses.fields(cls)):
            expected = dataclasses.MISSING if f.default is None else f.default
            assert df.default == expected, f"{cls.__name__}.{f.name}"


def test_frames_are_bounded():
    assert spec.MAX_FRAME_LEN == 261
    assert all(p.max_len <= spec.MAX_PAYLOAD_LEN for p in spec.PACKETS)


def test_schema_hash_of_version_1_is_pinned():
    """Changing any version-1 layout breaks every deployed board: it needs a new packet id instead."""
    assert spec.schema_hash(1) == 0xC43D5021


def test_schema_hash_ignores_docs_and_units_but_not_types():
    docs_changed = tuple(
        dataclasses.replace(p, doc="x", fields=tuple(dataclasses.replace(f, doc="y", unit="z") for f in p.fields))
        for p in spec.PACKETS
    )
    assert spec.schema_hash(1, docs_changed) == spec.schema_hash(1)
    raw = spec.PACKETS_BY_NAME["RawImu"]
    retyped = tuple(
        dataclasses.replace(p, fields=(dataclasses.replace(p.fields[0], ctype="uint32_t"),) + p.fields[1:]) if p is raw else p
        for p in spec.PACKETS
    )
    assert spec.schema_hash(1, retyped) != spec.schema_hash(1)


# A version-2 table in which RawImu gained a field, to exercise the versioning rules both ways.
@dataclass(frozen=True, slots=True)
class RawImuV2:
    ID: ClassVar[int] = 0x02
    seq: int
    t_us: int
    accel_counts: tuple
    gyro_counts: tuple
    mag_counts: tuple
    temperature_counts: int = -1


def _v2_codec() -> tuple[Codec, tuple[spec.PacketSpec, ...]]:
    raw = spec.PACKETS_BY_NAME["RawImu"]
    extra = spec.FieldSpec("temperature_counts", "int16_t", unit="counts", default=-1, since=2)
    raw2 = dataclasses.replace(raw, fields=raw.fields + (extra,))
    return Codec((raw2,), {0x02: RawImuV2}), tuple(raw2 if p is raw else p for p in spec.PACKETS)


def test_appended_field_keeps_the_old_hash_and_changes_the_new_one():
    _, table2 = _v2_codec()
    assert spec.schema_hash(1, table2) == spec.schema_hash(1)
    assert spec.schema_hash(2, table2) != spec.schema_hash(1, table2)


def test_old_decoder_reads_a_newer_board_and_new_decoder_reads_an_old_board():
    v2, _ = _v2_codec()
    new = RawImuV2(5, 123, (1, 2, 3), (4, 5, 6), (7, 8, 9), temperature_counts=6400)
    old_view = CODEC.decode_payload(0x02, v2.encode_payload(new))
    assert old_view == RawImu(5, 123, (1, 2, 3), (4, 5, 6), (7, 8, 9))
    old = RawImu(5, 123, (1, 2, 3), (4, 5, 6), (7, 8, 9))
    assert v2.decode_payload(0x02, CODEC.encode_payload(old)) == RawImuV2(5, 123, (1, 2, 3), (4, 5, 6), (7, 8, 9), -1)


def test_short_hello_takes_the_table_defaults():
    hello = Hello(1, spec.schema_hash(), 9, "b", "f", 7, 50.0, 4096.0, 32.0, 20.0, 8.0, 100.0, 21.0, (2, 1, -3), (2, 1, -3), (1, 2, 3), 1)
    payload = CODEC.encode_payload(hello)
    minimal = CODEC.decode_payload(0x01, payload[: spec.PACKETS_BY_NAME["Hello"].min_len])
    assert minimal == dataclasses.replace(
        hello, pressure_counts_per_pa=4.0, temperature_counts_per_c=256.0, temperature_offset_c=0.0,
        accel_axes=(1, 2, 3), gyro_axes=(1, 2, 3), mag_axes=(1, 2, 3), fusion_frame=0,
    )
    assert CODEC.decode_payload(0x01, payload[:70]) == dataclasses.replace(hello, mag_axes=(1, 2, 3), gyro_axes=(1, 2, 3), accel_axes=(1, 2, 3), fusion_frame=0)
    assert CODEC.decode_payload(0x01, payload + b"\x01\x02\x03") == hello


@pytest.mark.parametrize("length", [0, 10, 57, 59, 60, 71])
def test_payload_ending_inside_a_field_or_before_required_ones_is_a_length_error(length):
    hello = Hello(1, 2, 3, "b", "f", 7, 50.0, 4096.0, 32.0, 20.0)
    result = CODEC.decode_payload(0x01, CODEC.encode_payload(hello)[:length])
    assert isinstance(result, DecodeError) and result.code == "length"


def test_encoding_rejects_values_that_do_not_fit():
    with pytest.raises(ValueError):
        codec.encode(RawImu(70000, 0, (0, 0, 0), (0, 0, 0), (0, 0, 0)))
    with pytest.raises(ValueError):
        codec.encode(RawImu(0, 0, (0, 0, 40000), (0, 0, 0), (0, 0, 0)))
    with pytest.raises(ValueError):
        codec.encode(RawImu(0, 0, (0, 0, 0, 0), (0, 0), (0, 0, 0)))
    with pytest.raises(ValueError):
        codec.encode(RawImu(0, 2**32, (0, 0, 0), (0, 0, 0), (0, 0, 0)))


def test_long_text_is_truncated_to_the_payload_limit():
    log = CODEC.decode_body(CODEC.encode_body(Log(1, "x" * 400))[:-2])
    assert log == Log(1, "x" * 254)


# ---------------------------------------------------------------- golden vectors


def test_generated_files_are_fresh():
    """Fails when spec.py (or the vector cases) changed without `python -m firmware_protocol gen`."""
    assert gen.stale() == []


def _packet_from_vector(v):
    cls = CODEC.layouts[v["id"]].cls
    fields = {k: tuple(x) if isinstance(x, list) else x for k, x in v["fields"].items()}
    return cls(**fields)


@pytest.mark.parametrize("v", VECTORS["packets"], ids=lambda v: v["name"])
def test_python_reproduces_every_golden_frame(v):
    packet = _packet_from_vector(v)
    assert CODEC.encode_payload(packet).hex() == v["payload_hex"]
    assert CODEC.encode(packet).hex() == v["frame_hex"]
    assert NativeParser().feed(bytes.fromhex(v["frame_hex"])) == [packet]


def test_golden_crc_and_cobs_vectors():
    assert VECTORS["crc16"][0] == {"name": "catalogue check", "data_hex": b"123456789".hex(), "crc": 0x29B1}
    for v in VECTORS["crc16"]:
        assert crc16(bytes.fromhex(v["data_hex"])) == v["crc"]
    for v in VECTORS["cobs"]:
        assert cobs_encode(bytes.fromhex(v["data_hex"])).hex() == v["encoded_hex"]
        assert cobs_decode(bytes.fromhex(v["encoded_hex"])) == bytes.fromhex(v["data_hex"])


def _longest_nonzero_run(data: bytes) -> int:
    return max(len(r) for r in data.split(b"\x00"))


def test_golden_vectors_cover_the_edge_cases():
    bodies = [cobs_decode(bytes.fromhex(v["frame_hex"])[:-1]) for v in VECTORS["packets"]]
    runs = {_longest_nonzero_run(b) for b in bodies}
    assert {254, 255, 258} <= runs
    assert any(len(b) == spec.MAX_BODY_LEN for b in bodies)
    assert any(set(bytes.fromhex(v["payload_hex"])) == {0} for v in VECTORS["packets"])
    raw = [v["fields"] for v in VECTORS["packets"] if v["packet"] == "RawImu"]
    assert any(f["t_us"] == 0xFFFFFFFF for f in raw) and any(f["t_us"] < 100_000 and f["seq"] == 0 for f in raw)
    counts = {c for f in raw for c in f["accel_counts"] + f["gyro_counts"] + f["mag_counts"]}
    assert {32767, -32768} <= counts
    assert {v["packet"] for v in VECTORS["packets"]} == {p.name for p in spec.PACKETS}


# ---------------------------------------------------------------- round trips (strategies built from the table)


def _field_strategy(f: spec.FieldSpec):
    if f.ctype == "char":
        limit = f.count or 254
        text = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=limit)
        return text.filter(lambda s: len(s.encode("utf-8")) <= limit)
    if f.ctype == "float":
        one = st.floats(width=32, allow_nan=False)
    else:
        bits = spec.CTYPES[f.ctype][1] * 8
        lo, hi = (0, 2**bits - 1) if f.ctype.startswith("u") else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
        one = st.integers(lo, hi)
    return one if f.count == 1 else st.tuples(*[one] * f.count)


def _packet_strategy(p: spec.PacketSpec):
    cls = CODEC.layouts[p.id].cls
    return st.builds(cls, **{f.name: _field_strategy(f) for f in p.fields})


ANY_PACKET = st.one_of([_packet_strategy(p) for p in spec.PACKETS])


@FAST
@given(ANY_PACKET)
def test_every_packet_round_trips(packet):
    assert NativeParser().feed(CODEC.encode(packet)) == [packet]


@FAST
@given(st.lists(ANY_PACKET, min_size=1, max_size=12), st.lists(st.integers(1, 300), max_size=20))
def test_any_chunking_decodes_to_the_same_packets(packets, cuts):
    stream = b"".join(CODEC.encode(p) for p in packets)
    parser = NativeParser()
    out, pos = [], 0
    for size in cuts:
        out += parser.feed(stream[pos : pos + size])
        pos += size
    out += parser.feed(stream[pos:])
    assert out == packets
    s = parser.stats()
    assert s["frames"] == len(packets) and s["errors"] == 0 and s["bytes"] == len(stream)


@FAST
@given(
    st.lists(ANY_PACKET, min_size=2, max_size=8),
    st.data(),
    st.binary(min_size=1, max_size=40),
)
def test_injected_garbage_costs_at_most_the_frame_it_lands_in(packets, data, garbage):
    frames = [CODEC.encode(p) for p in packets]
    starts = [0]
    for f in frames:
        starts.append(starts[-1] + len(f))
    stream = b"".join(frames)
    at = data.draw(st.integers(0, len(stream)))
    damaged = next((i for i in range(len(frames)) if starts[i] <= at < starts[i + 1]), None)
    parser = NativeParser()
    chunk = data.draw(st.integers(1, 64))
    dirty = stream[:at] + garbage + stream[at:]
    out = []
    for i in range(0, len(dirty), chunk):
        out += parser.feed(dirty[i : i + chunk])
    good = [o for o in out if not isinstance(o, DecodeError)]
    survivors = [p for i, p in enumerate(packets) if i != damaged]
    it = iter(good)
    assert all(any(g == s for g in it) for s in survivors), "an undamaged frame was lost"
    if damaged is not None and packets[damaged] not in good:
        assert parser.stats()["errors"] >= 1


def _fuzz(parser: NativeParser, data: bytes, rng: random.Random) -> None:
    pos = 0
    while pos < len(data):
        size = rng.randint(1, 2048)
        for item in parser.feed(data[pos : pos + size]):
            assert isinstance(item, DecodeError) or item.__class__ in PACKET_CLASSES
        pos += size


def test_a_million_random_bytes_raise_nothing():
    rng = random.Random(1)
    parser = NativeParser()
    noise = rng.randbytes(1_000_000)
    # Sprinkle zeros so that short frames, not only oversize runs, get exercised.
    noise = bytes(b if rng.random() > 0.05 else 0 for b in noise)
    _fuzz(parser, noise, rng)
    s = parser.stats()
    assert s["bytes"] == 1_000_000
    assert s["errors"] > 1000
    assert s["crc_errors"] + s["cobs_errors"] + s["short_frames"] + s["oversize"] + s["partial_start"] + s["unknown_ids"] + s["length_errors"] == s["errors"]


def test_a_million_bytes_of_damaged_frames_raise_nothing_and_keep_most_frames():
    rng = random.Random(2)
    packets = [RawImu(i & 0xFFFF, i * 1000, (i % 30000, -(i % 30000), 8192), (1, 2, 3), (i % 400, 0, -i % 300)) for i in range(36000)]
    stream = bytearray(b"".join(CODEC.encode(p) for p in packets))
    assert len(stream) >= 1_000_000
    for _ in range(2000):  # about one bit error per 500 bytes
        stream[rng.randrange(len(stream))] ^= 1 << rng.randrange(8)
    parser = NativeParser()
    _fuzz(parser, bytes(stream), rng)
    s = parser.stats()
    assert s["messages"] > 30000
    assert s["crc_errors"] + s["cobs_errors"] > 1000
    assert s["resyncs"] > 1000


@FAST
@given(st.integers(0, 255), st.binary(max_size=255))
def test_frames_with_a_valid_crc_and_any_payload_decode_or_fail_cleanly(packet_id, payload):
    out = NativeParser().feed(frame_from_payload(packet_id, payload))
    assert len(out) == 1
    assert isinstance(out[0], DecodeError) or out[0].ID == packet_id


# ---------------------------------------------------------------- deframer behaviour


def test_oversize_run_is_reported_once_and_the_next_frame_survives():
    frame = CODEC.encode(RawImu(1, 2, (3, 4, 5), (6, 7, 8), (9, 10, 11)))
    parser = NativeParser()
    out = parser.feed(frame) + parser.feed(b"\x55" * 700) + parser.feed(b"\x55" * 300 + b"\x00") + parser.feed(frame)
    assert [type(o).__name__ for o in out] == ["RawImu", "DecodeError", "RawImu"]
    assert out[1].code == "oversize" and out[1].offset == len(frame)
    s = parser.stats()
    assert s["oversize"] == 1 and s["resyncs"] == 1 and s["dropped_bytes"] == 1001


def test_reader_attaching_mid_frame_reports_a_partial_start_not_a_crc_error():
    frames = b"".join(CODEC.encode(RawImu(i, i, (i, 0, 0), (0, 0, 0), (0, 0, 0))) for i in range(1, 4))
    parser = NativeParser()
    out = parser.feed(frames[7:])
    assert out[0].code == "garbage" and out[0].offset == 0
    assert [o.seq for o in out[1:]] == [2, 3]
    s = parser.stats()
    assert s["partial_start"] == 1 and s["crc_errors"] == 0 and s["cobs_errors"] == 0


def test_crc_error_offsets_point_at_the_damaged_frame():
    f = CODEC.encode(RawImu(1, 2, (3, 4, 5), (6, 7, 8), (9, 10, 11)))
    bad = bytearray(f)
    bad[5] ^= 0x40
    parser = NativeParser()
    out = parser.feed(f + bytes(bad) + f)
    assert isinstance(out[1], DecodeError) and out[1].code in ("crc", "cobs") and out[1].offset == len(f)
    assert out[0] == out[2]


def test_idle_delimiters_unknown_ids_and_short_frames_are_handled():
    parser = NativeParser()
    good = CODEC.encode(Log(1, "hi"))
    out = parser.feed(b"\x00\x00" + frame_from_payload(0xF3, b"vendor") + b"\x02\x01\x00" + good)
    assert [getattr(o, "code", None) for o in out] == ["unknown_type", "truncated", None]
    s = parser.stats()
    assert s["unknown_ids"] == 1 and s["short_frames"] == 1 and s["messages"] == 1


def test_deframer_returns_bodies_without_crc():
    body = body_from_payload(0x42, b"\x00\x01\x00")
    assert Deframer().feed(cobs_encode(body) + b"\x00") == [body[:-2]]


def test_float_fields_come_back_as_binary32():
    hello = Hello(1, 2, 3, "b", "f", 7, 0.1, 1.0, 1.0, 1.0)
    back = NativeParser().feed(codec.encode(hello))[0]
    assert back.sample_rate_hz == struct.unpack("<f", struct.pack("<f", 0.1))[0]
