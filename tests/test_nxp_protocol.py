"""NXP Toolbox protocol: golden bytes built from the reference tables with struct, framing rules, commands, fuzzing.

The golden frames are built here independently of firmware_protocol.nxp's encoders (own struct
formats, own escaping), with payload bytes equal to 0x7E and 0x7D so that escaping is exercised.
"""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_protocol import nxp
from firmware_protocol.errors import DecodeError


def esc(payload: bytes) -> bytes:
    out = bytearray()
    for b in payload:
        if b == 0x7E:
            out += b"\x7d\x5e"
        elif b == 0x7D:
            out += b"\x7d\x5d"
        else:
            out.append(b)
    return bytes(out)


def framed(payload: bytes) -> bytes:
    return b"\x7e" + esc(payload) + b"\x7e"


def decode_all(data: bytes, chunk: int | None = None) -> list:
    p = nxp.Parser()
    if chunk is None:
        return p.feed(data)
    out = []
    for i in range(0, len(data), chunk):
        out += p.feed(data[i:i + chunk])
    return out


# Type 1: packet number 0x7E, timestamp bytes 7D 7E 7D 7E, accel x = 0x7E7D, mag z = 0x7D7E.
MAIN_PAYLOAD = struct.pack("<BBI3h3h3h4hBB", 1, 0x7E, 0x7E7D7E7D, 0x7E7D, -8192, 1, -1, 10, 0x7D7E, 1, -20, 32767,
                           30000, -1, 0x7E7D, 15000, 0x18, (4 << 5) | 9)


def test_type1_golden_bytes_decode_to_the_lsb():
    data = framed(MAIN_PAYLOAD)
    assert data.count(b"\x7d\x5e") >= 3 and data.count(b"\x7d\x5d") >= 3  # escaping really exercised
    [p] = decode_all(data)
    assert isinstance(p, nxp.MainPacket)
    assert p.packet_number == 0x7E
    assert p.timestamp_us == 0x7E7D7E7D
    assert p.accel_counts == (0x7E7D, -8192, 1)
    assert p.accel_g == (0x7E7D / 8192, -1.0, 1 / 8192)
    assert p.mag_ut == (-0.1, 1.0, 0x7D7E / 10)
    assert p.gyro_dps == (0.05, -1.0, 32767 / 20)
    assert p.quat_wxyz == (1.0, -1 / 30000, 0x7E7D / 30000, 0.5)
    assert p.algorithm == "Q9" and p.frame == "Android"
    assert p.board_id == 9 and p.shield_id == 4


@pytest.mark.parametrize("code,name", [(0x1, "Q3"), (0x2, "Q6MA"), (0x3, "Q3G"), (0x4, "Q6AG"), (0x6, "Q3M"),
                                       (0x8, "Q9"), (0x5, None)])
@pytest.mark.parametrize("fbits,frame", [(0x00, "NED"), (0x10, "Android"), (0x20, "Win8"), (0x30, None)])
def test_type1_flags(code, name, fbits, frame):
    payload = struct.pack("<BBI3h3h3h4hBB", 1, 0, 0, *([0] * 9), 30000, 0, 0, 0, code | fbits, 0)
    [p] = decode_all(framed(payload))
    assert p.algorithm == name and p.frame == frame


def test_type2_debug():
    [p] = decode_all(framed(struct.pack("<BBHH", 2, 0x7D, 720, 0x7E7D)))
    assert isinstance(p, nxp.DebugPacket)
    assert (p.packet_number, p.firmware_build, p.systick_div20) == (0x7D, 720, 0x7E7D)
    assert p.firmware_version == "7.20" and p.systicks == 0x7E7D * 20


def test_type3_type4_type5():
    r = framed(struct.pack("<BBI3h", 3, 7, 0x7E, 0x7E, -20, 1))
    a = framed(struct.pack("<BBI3h", 4, 8, 0x7D, -1800, 450, 3599))
    h = framed(struct.pack("<BBIih", 5, 9, 1000, -0x7E7D7E, 2137))
    p3, p4, p5 = decode_all(r + a + h)
    assert p3.omega_dps == (0x7E / 20, -1.0, 0.05) and p3.timestamp_us == 0x7E
    assert (p4.roll_deg, p4.pitch_deg, p4.compass_deg) == (-180.0, 45.0, 359.9)
    assert p5.altitude_m == -0x7E7D7E / 1000 and p5.temperature_c == 21.37
    assert p5.altitude_mm == -0x7E7D7E


def test_type6_v7_and_v4_layouts():
    v7 = framed(struct.pack("<BB7h", 6, 1, 392, 0x7E7D, 0x1F7, 2, 1001, 0x7E, -999))
    v4 = framed(struct.pack("<BB6h", 6, 2, 288, 0x7D7E, 0, 0, 491, 675))
    p7, p4 = decode_all(v7 + v4)
    assert p7.layout == "V7" and p4.layout == "V4.22"
    assert p7.fit_error_pct == 0x7E7D / 100 and p7.field_ut == 0x1F7 / 10 and p7.var_id == 2
    assert p7.values == (1001, 0x7E, -999) and p7.buffer_count == 392
    assert p4.fit_error_pct == 0x7D7E / 10 and p4.field_ut is None and p4.values == (0, 491, 675)


def test_type6_buffer_entries_and_negated_empty_bins():
    full = framed(struct.pack("<BB7h", 6, 0, 10, 100, 500, 10 + 14 * 3 + 5, 0x7E, -0x7D, 300))
    empty = framed(struct.pack("<BB7h", 6, 0, 10, 100, 500, -(10 + 1), 0, 0, 0))
    v4 = framed(struct.pack("<BB6h", 6, 0, 10, 100, 10 + 12 * 2 + 1, 1, 2, 3))
    a, b, c = decode_all(full + empty + v4)
    assert a.is_buffer_entry and a.bin_valid and a.buffer_bin() == (14 * 3 + 5, 5, 3)
    assert b.is_buffer_entry and not b.bin_valid and b.var_id == 11 and b.raw_id == -11
    assert c.buffer_bin() == (25, 1, 2)  # V4.22: MAGBUFFSIZEX = 12


def test_type7_both_layouts():
    words = list(range(-11, 11))
    words[0], words[12], words[15], words[16] = 0x7E7D, 1500, 6400, -8192
    v7 = framed(struct.pack("<BB22h", 7, 3, *words))
    v4 = framed(struct.pack("<BB9h", 7, 4, 0x7D, 2000, -3, 1500, 0, -10, 7, 0, 10000))
    p7, p4 = decode_all(v7 + v4)
    assert isinstance(p7, nxp.KalmanV7Packet) and isinstance(p4, nxp.KalmanV4Packet)
    assert p7.gravity_z_err[0] == 0x7E7D / 30000
    assert p7.gyro_offset_dps[0] == 1.5 and p7.inclination_deg == 64.0 and p7.accel_global_g[0] == -1.0
    assert p7.displacement_m == (words[19] / 100, words[20] / 100, words[21] / 100)
    assert p4.orientation_error_deg == (0x7D / 1000, 2.0, -0.003)
    assert p4.gyro_offset_dps == (1.5, 0.0, -0.01) and p4.gyro_offset_error_dps == (0.0007, 0.0, 1.0)


def test_type8_precision_accel_cal():
    words = [0x7E7D, -8192, 4096, 327, -0x7D, 0, 100, -50, 0, 5, 0x7E, -7, 10000, 9999, 10000, 1, 2, 3, 4, 5, 6]
    [p] = decode_all(framed(struct.pack("<BBb21h", 8, 5, 3, *words)))
    assert p.location == 3 and p.measured
    assert p.stored_g == (0x7E7D / 8192, -1.0, 0.5)
    assert p.offset_g == (327 / 32768, -0x7D / 32768, 0.0)
    assert p.inv_w[0] == (1.01, 5 / 10000, 0x7E / 10000)
    assert p.inv_w[1][1] == 1 - 50 / 10000 and p.inv_w[2][1] == -7 / 10000 and p.inv_w[1][0] == p.inv_w[0][1]
    assert p.r0 == ((1.0, 1e-4, 2e-4), (3e-4, 0.9999, 4e-4), (5e-4, 6e-4, 1.0))
    [reset] = decode_all(framed(struct.pack("<BBb21h", 8, 6, 12, *([0] * 21))))
    assert reset.location == 12 and not reset.measured and reset.stored_g is None


def test_encoders_match_independent_golden_bytes():
    assert nxp.encode_main(0x7E, 0x7E7D7E7D, (0x7E7D, -8192, 1), (-1, 10, 0x7D7E), (1, -20, 32767),
                           (30000, -1, 0x7E7D, 15000), 0x18, (4 << 5) | 9) == framed(MAIN_PAYLOAD)
    assert nxp.encode_debug(0x7D, 720, 5) == framed(struct.pack("<BBHH", 2, 0x7D, 720, 5))
    assert nxp.encode_angular_rate(1, 2, (3, 4, 5)) == framed(struct.pack("<BBI3h", 3, 1, 2, 3, 4, 5))
    assert nxp.encode_angles(1, 2, 3, 4, 5) == framed(struct.pack("<BBI3h", 4, 1, 2, 3, 4, 5))
    assert nxp.encode_altitude(1, 2, -3, 4) == framed(struct.pack("<BBIih", 5, 1, 2, -3, 4))
    assert nxp.encode_mag_v7(1, 2, 3, 4, -5, (6, 7, 8)) == framed(struct.pack("<BB7h", 6, 1, 2, 3, 4, -5, 6, 7, 8))
    assert nxp.encode_mag_v4(1, 2, 3, 4, (6, 7, 8)) == framed(struct.pack("<BB6h", 6, 1, 2, 3, 4, 6, 7, 8))
    assert nxp.encode_kalman_v7(1, range(22)) == framed(struct.pack("<BB22h", 7, 1, *range(22)))
    assert nxp.encode_kalman_v4(1, range(9)) == framed(struct.pack("<BB9h", 7, 1, *range(9)))
    assert nxp.encode_accel_cal(1, 12, range(21)) == framed(struct.pack("<BBb21h", 8, 1, 12, *range(21)))
    assert nxp.flags_byte("Q6MA", "Win8") == 0x22 and nxp.board_byte(9, 4) == 0x89


def test_rotations_counts_truncate_like_a_c_cast():
    assert nxp.clip_int16(0.99999 * 30000) == 29999
    assert nxp.clip_int16(-0.5 * 3.0) == -1
    assert nxp.clip_int16(1e9) == 32767 and nxp.clip_int16(float("nan")) == 0


# ------------------------------------------------------------------------------------------------
# Framing rules


def test_back_to_back_delimiters_and_leading_junk():
    a, b = nxp.encode_debug(1, 720, 0), nxp.encode_debug(2, 720, 0)
    stream = b"\x01\x02\x7d" + a + b + b"\x7e\x7e" + a
    p = nxp.Parser()
    out = p.feed(stream)
    assert [m.packet_number for m in out] == [1, 2, 1]
    assert p.errors == 0 and p.deframer.skipped_before_sync == 3


def test_sync_on_an_end_flag_mid_stream():
    stream = nxp.encode_debug(1, 720, 0) + nxp.encode_debug(2, 720, 0)
    out = decode_all(stream[5:])  # starts inside packet 1: its end 0x7E is taken as a start
    assert [m.packet_number for m in out if not isinstance(m, DecodeError)] == [2]


@pytest.mark.parametrize("split", range(1, len(framed(MAIN_PAYLOAD))))
def test_escape_pair_split_across_reads(split):
    data = framed(MAIN_PAYLOAD)
    p = nxp.Parser()
    out = p.feed(data[:split]) + p.feed(data[split:])
    assert len(out) == 1 and out[0] == decode_all(data)[0]


def test_byte_by_byte_feed_equals_one_feed():
    stream = framed(MAIN_PAYLOAD) + nxp.encode_mag_v7(0x7D, 0x7E, 0x7D7E, 0x7E, 0x7D, (0x7E7E, 0x7D7D, 0x7E)) * 3
    assert decode_all(stream, chunk=1) == decode_all(stream)


def test_broken_packets_are_errors_and_neighbours_survive():
    good = nxp.encode_debug(9, 720, 1)
    truncated = framed(MAIN_PAYLOAD[:20])
    unknown = framed(b"\x09\x00\x01\x02")
    wrong_len = framed(struct.pack("<BB7h", 6, 0, 1, 2, 3, 4, 5, 6, 7) + b"\x00")
    bad_escape = framed(struct.pack("<BBHH", 2, 1, 720, 0)).replace(b"\x02\x01", b"\x02\x7d\x01", 1)
    p = nxp.Parser()
    out = p.feed(good + truncated + good + unknown + good + wrong_len + good + bad_escape + good)
    errors = [m for m in out if isinstance(m, DecodeError)]
    assert [e.code for e in errors] == ["truncated", "unknown_type", "length", "length"]
    assert sum(isinstance(m, nxp.DebugPacket) for m in out) == 5
    assert p.errors == 4 and p.packets == 5


def test_lost_delimiter_oversize_is_one_error():
    p = nxp.Parser()
    out = p.feed(b"\x7e" + bytes(range(1, 0x7D)) * 3 + b"\x7e" + nxp.encode_debug(3, 720, 0))
    assert [m.code for m in out if isinstance(m, DecodeError)] == ["oversize"]
    assert [m.packet_number for m in out if isinstance(m, nxp.DebugPacket)] == [3]


def test_decode_packet_never_raises_on_empty():
    assert isinstance(nxp.decode_packet(b""), DecodeError)


_frames = st.lists(st.sampled_from([
    framed(MAIN_PAYLOAD), nxp.encode_debug(0x7E, 720, 0x7D), nxp.encode_angles(1, 0x7E7D, -1, 2, 3),
    nxp.encode_mag_v7(1, 2, 3, 4, 5, (0x7E, 0x7D, 0)), nxp.encode_kalman_v4(0x7D, [0x7E] * 9),
    nxp.encode_accel_cal(2, 12, [0x7D7E] * 21), nxp.encode_altitude(1, 2, 3, 4)]), min_size=1, max_size=8)


@settings(max_examples=150, deadline=None)
@given(_frames, st.lists(st.binary(max_size=40), min_size=9, max_size=9), st.integers(1, 64))
def test_fuzz_garbage_between_frames_never_costs_a_frame(frames, garbage, chunk):
    stream = b"".join(g + f for g, f in zip(garbage, frames)) + garbage[-1]
    out = decode_all(stream, chunk)
    assert all(isinstance(m, (DecodeError, *nxp.Packet.__args__)) for m in out)
    want = [decode_all(f)[0] for f in frames]
    got = iter(m for m in out if not isinstance(m, DecodeError))
    assert all(any(w == g for g in got) for w in want)  # every frame, in order (a subsequence)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=600), st.integers(1, 50))
def test_fuzz_random_bytes_never_raise(data, chunk):
    p = nxp.Parser()
    out = []
    for i in range(0, len(data), chunk):
        out += p.feed(data[i:i + chunk])
    assert p.errors == sum(isinstance(m, DecodeError) for m in out)
    assert p.packets == len(out) - p.errors


# ------------------------------------------------------------------------------------------------
# Commands


def test_every_command_is_four_ascii_bytes():
    expected = {"VG+", "VG-", "DB+", "DB-", "Q3", "Q3M", "Q3G", "Q6MA", "Q6AG", "Q9", "RPC+", "RPC-", "ALT+", "ALT-",
                "RST", "RINS", "SVAC", "SVMC", "SVYC", "SVGC", "ERAC", "ERMC", "ERYC", "ERGC", "180X", "180Y", "180Z",
                "M90X", "P90X", "M90Y", "P90Y", "M90Z", "P90Z"} | {f"PA{i:02d}" for i in range(12)}
    assert set(nxp.COMMANDS) == expected
    for name, raw in nxp.COMMANDS.items():
        assert len(raw) == 4 and raw.decode("ascii").rstrip(" ") == name
    assert nxp.command_bytes("q3") == b"Q3  " and nxp.command_bytes("Q6MA") == b"Q6MA"
    assert nxp.command_bytes("RST ") == b"RST " and nxp.command_bytes("PA11") == b"PA11"
    with pytest.raises(ValueError):
        nxp.command_bytes("Q7")


def test_on_connect_sequence_is_the_toolbox_one():
    assert nxp.on_connect_bytes() == b"RST VG+ RPC+DB+ ALT+"


def test_command_matcher_needs_no_alignment_and_never_double_matches():
    m = nxp.CommandMatcher()
    assert m.feed(b"xxQ6") == [] and m.feed(b"AGzz") == ["Q6AG"]
    assert m.feed(nxp.on_connect_bytes()) == list(nxp.ON_CONNECT)
    m2 = nxp.CommandMatcher()
    # after "RST " matched, its trailing space is replaced by '~', so "ST  " etc. cannot re-match
    assert m2.feed(b"VG+ VG+ ") == ["VG+", "VG+"]
    assert m2.feed(b"Q3  Q3") == ["Q3"]
