"""MotionCal/Adafruit text lines and the 68-byte calibration packet, against the reference (§2)."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_protocol import motioncal as mc
from firmware_protocol.errors import DecodeError


def parse(data: bytes, chunk: int | None = None) -> list:
    p = mc.LineParser()
    if chunk is None:
        return p.feed(data)
    out = []
    for i in range(0, len(data), chunk):
        out += p.feed(data[i:i + chunk])
    return out


@pytest.mark.parametrize("end", [b"\r", b"\r\n", b"\n"])
def test_raw_line_scales_to_the_lsb(end):
    [m] = parse(b"Raw:8192,-1,4096,16,-1,32767,10,-1,-32768" + end)
    assert isinstance(m, mc.RawLine)
    assert m.accel_counts == (8192, -1, 4096)
    assert m.accel_g == (1.0, -1 / 8192, 0.5)
    assert m.gyro_dps == (1.0, -0.0625, 32767 / 16)
    assert m.mag_ut == (1.0, -0.1, -3276.8)


def test_raw_line_errors():
    out = parse(b"Raw:1,2,3,4,5,6,7,8\rRaw:1,2,3,4,5,6,7,8,x\rRaw:1,2,3,4,5,6,7,8,99999\rRaw:0,0,0,0,0,0,0,0,0\r")
    assert [getattr(m, "code", None) for m in out] == ["syntax", "syntax", "range", None]


def test_uni_line_units():
    [m] = parse(b"Uni:9.81,-0.00,0.10,0.0175,-3.1416,0.0000,25.50,-3.00,40.25\r\n")
    assert isinstance(m, mc.UniLine)
    assert m.accel_g == pytest.approx((9.81 / 9.80665, 0.0, 0.1 / 9.80665), abs=1e-12)
    assert m.gyro_dps == pytest.approx((math.degrees(0.0175), math.degrees(-3.1416), 0.0), abs=1e-12)
    assert m.mag_ut == (25.5, -3.0, 40.25)


def test_cal_echo_lines():
    c1, c2 = parse(b"Cal1:0.000,0.000,0.000,0.000,0.000,0.000,12.345,-6.789,40.100,48.320\r\n"
                   b"Cal2:1.0012,0.0100,-0.0200,0.0100,0.9900,0.0030,-0.0200,0.0030,1.0100\r\n")
    assert c1 == mc.CalLine("Cal1", (0.0,) * 6 + (12.345, -6.789, 40.1, 48.32))
    assert c2.line == "Cal2" and len(c2.values) == 9 and c2.values[4] == 0.99
    [bad] = parse(b"Cal2:1,2,3\r")
    assert isinstance(bad, DecodeError) and bad.code == "syntax"


def test_adafruit_lines_and_free_text():
    o, q, c, t, s = parse(b"Orientation: 359.50, -2.25, 10.00\r\nQuaternion: 0.7071, 0.0000, 0.0000, 0.7071\r\n"
                          b"Calibration: 3, 2, 1, 0\r\nIMU ready\r\nCalibration saved\r\n")
    assert o == mc.OrientationLine(359.5, -2.25, 10.0)
    assert q == mc.QuaternionLine((0.7071, 0.0, 0.0, 0.7071))
    assert c == mc.CalibrationStatusLine(3, 2, 1, 0)
    assert t == mc.TextLine("IMU ready") and s == mc.TextLine("Calibration saved")


def test_overlong_line_is_one_error_and_next_line_survives():
    p = mc.LineParser(max_line_bytes=64)
    out = p.feed(b"Raw:" + b"1," * 500 + b"\r\nRaw:1,2,3,4,5,6,7,8,9\r\n")
    assert [type(m).__name__ for m in out] == ["DecodeError", "RawLine"]
    assert out[0].code == "oversize" and p.errors == 1


def test_binary_garbage_line_is_an_error():
    out = parse(b"\x00\x01\xff\x7e\r\nRaw:1,2,3,4,5,6,7,8,9\r")
    assert out[0].code == "garbage" and isinstance(out[1], mc.RawLine)


def test_format_helpers_round_trip():
    assert mc.format_raw((1, -2, 3), (4, 5, 6), (7, 8, -9)) == b"Raw:1,-2,3,4,5,6,7,8,-9\r\n"
    [m] = parse(mc.format_cal1(range(10)))
    assert m.values == tuple(float(v) for v in range(10))
    assert mc.format_cal2([1.23456] * 9).startswith(b"Cal2:1.2346,")
    assert mc.format_cal1([1.23456] * 10).startswith(b"Cal1:1.235,")


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=500), st.integers(1, 40))
def test_fuzz_random_bytes_never_raise_and_good_lines_survive(noise, chunk):
    good = b"Raw:1,2,3,4,5,6,7,8,9\r\n"
    out = parse(good + noise + b"\r\n" + good, chunk)
    raws = [m for m in out if isinstance(m, mc.RawLine)]
    assert raws[0].accel_counts == (1, 2, 3) and raws[-1].mag_counts == (7, 8, 9)


# ------------------------------------------------------------------------------------------------
# The 68-byte calibration packet


def crc_modbus(data: bytes) -> int:
    # An independent table-driven CRC-16/MODBUS (poly 0x8005 reflected = 0xA001, init 0xFFFF).
    table = []
    for n in range(256):
        c = n
        for _ in range(8):
            c = (c >> 1) ^ 0xA001 if c & 1 else c >> 1
        table.append(c)
    crc = 0xFFFF
    for b in data:
        crc = (crc >> 8) ^ table[(crc ^ b) & 0xFF]
    return crc


def test_crc_check_value():
    assert mc.crc16_a001(b"123456789") == 0x4B37 == crc_modbus(b"123456789")  # CRC-16/MODBUS check value


def test_packet_golden_bytes():
    floats = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 12.5, -3.25, 40.0, 48.0, 1.01, 0.99, 1.0, 0.02, -0.01, 0.005]
    body = bytes((117, 84)) + struct.pack("<16f", *floats)
    crc = crc_modbus(body)
    golden = body + bytes((crc & 0xFF, crc >> 8))
    packet = mc.make_calibration_packet((12.5, -3.25, 40.0), [[1.01, 0.02, -0.01], [0.02, 0.99, 0.005],
                                                              [-0.01, 0.005, 1.0]], 48.0)
    raw = mc.encode_calibration_packet(packet)
    assert raw == golden and len(raw) == 68
    assert mc.crc16_a001(raw) == 0  # how receivers check it
    back = mc.decode_calibration_packet(raw)
    assert back.hard_iron_ut == (12.5, -3.25, 40.0) and back.field_ut == 48.0
    assert back.soft_iron_inv[0][1] == back.soft_iron_inv[1][0] == pytest.approx(0.02, abs=1e-7)


def test_packet_rejects_damage():
    raw = mc.encode_calibration_packet(mc.CalibrationPacket())
    assert mc.decode_calibration_packet(raw[:67]).code == "length"
    assert mc.decode_calibration_packet(b"\x75\x55" + raw[2:]).code == "garbage"
    flipped = bytearray(raw)
    flipped[30] ^= 0x01
    assert mc.decode_calibration_packet(bytes(flipped)).code == "crc"
    nan_body = b"\x75\x54" + struct.pack("<16f", *([float("nan")] * 16))
    c = mc.crc16_a001(nan_body)
    assert mc.decode_calibration_packet(nan_body + bytes((c & 0xFF, c >> 8))).code == "range"


def test_receiver_resyncs_like_the_sketch():
    good = mc.encode_calibration_packet(mc.make_calibration_packet((1.0, 2.0, 3.0), [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                                                                   45.0))
    broken = bytearray(good)
    broken[40] ^= 0xFF
    r = mc.CalibrationReceiver()
    # junk, a 117 not followed by 84, a damaged packet, then a good one split in two writes
    got = r.feed(b"Raw:1\r\x75\x00" + bytes(broken) + good[:30]) + r.feed(good[30:])
    assert len(got) == 1 and got[0].hard_iron_ut == (1.0, 2.0, 3.0)
    assert r.crc_errors >= 1
    # a good packet hidden inside a damaged window is found by the 117,84 search
    r2 = mc.CalibrationReceiver()
    assert len(r2.feed(b"\x75\x54" + b"\x01" * 10 + good)) == 1


def test_unit_difference_between_firmwares():
    eye = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    nxpms = mc.make_calibration_packet((0, 0, 0), eye, 50, accel_offset_g=(0.01, 0, -0.02),
                                       gyro_offset_dps=(1.0, -2.0, 0.5), firmware="nxpmotionsense")
    ada = mc.make_calibration_packet((0, 0, 0), eye, 50, accel_offset_g=(0.01, 0, -0.02),
                                     gyro_offset_dps=(1.0, -2.0, 0.5), firmware="adafruit")
    assert nxpms.accel_offset == (0.01, 0.0, -0.02) and nxpms.gyro_offset == (1.0, -2.0, 0.5)
    assert ada.accel_offset == pytest.approx((0.0980665, 0.0, -0.196133))
    assert ada.gyro_offset == pytest.approx((math.radians(1.0), math.radians(-2.0), math.radians(0.5)))
    accel, gyro = mc.offsets_in_studio_units(ada, "adafruit")
    assert accel == pytest.approx((0.01, 0.0, -0.02)) and gyro == pytest.approx((1.0, -2.0, 0.5))
    with pytest.raises(ValueError):
        mc.make_calibration_packet((0, 0, 0), eye, 50, firmware="teensy")


def test_echo_tolerance_is_motioncals():
    assert mc.float_ok(40.0012, 40.0)  # 0.0001 + 0.0012 = 0.0013 allowed
    assert not mc.float_ok(40.0014, 40.0)
    assert mc.float_ok(0.0001, 0.0) and not mc.float_ok(0.00011, 0.0)


def test_echo_of_a_rounded_calibration_matches_and_an_unrounded_small_value_does_not():
    w = [[1.0123456, 0.0212345, 0.0], [0.0212345, 0.987654, 0.0], [0.0, 0.0, 1.0]]
    raw_packet = mc.make_calibration_packet((0.34567, -20.12345, 3.0), w, 47.65432).as_float32()
    echo1 = parse(mc.format_cal1(raw_packet.cal1_values()))[0]
    echo2 = parse(mc.format_cal2(raw_packet.cal2_values()))[0]
    assert not mc.echo_matches(raw_packet, "Cal1", echo1.values)  # 0.34567 prints 0.346: outside tolerance
    assert mc.echo_matches(raw_packet, "Cal2", echo2.values)
    sent = mc.round_like_echo(raw_packet).as_float32()
    echo1 = parse(mc.format_cal1(sent.cal1_values()))[0]
    assert mc.echo_matches(sent, "Cal1", echo1.values)
    assert not mc.echo_matches(sent, "Cal1", echo1.values[:-1])
    assert not mc.echo_matches(sent, "Cal3", echo1.values)
