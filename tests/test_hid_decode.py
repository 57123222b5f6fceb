"""HID sensor input reports to Samples: units, signs, quaternion order, timing, framing, bad reports."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from firmware_protocol import hid_sensor as hs
from firmware_protocol.errors import DecodeError
from studio.dialects import make_decoder
from studio.dialects.hid import HidDecoder, parse_hex_reports, read_descriptor_file
from studio.samples import BoardInfo, Event, Sample

DATA = Path(__file__).parent / "data" / "hid"
G0 = 9.80665


def desc(name: str) -> bytes:
    return read_descriptor_file(DATA / name)


def amd_accel(x: int, y: int, z: int, state: int = 1, event: int = 3, motion: int = 0) -> bytes:
    return bytes([1, state, event]) + struct.pack("<iiiB", x, y, z, motion)


def amd_gyro(x: int, y: int, z: int) -> bytes:
    return bytes([2, 1, 3]) + struct.pack("<iii", x, y, z)


def amd_mag(x: int, y: int, z: int, accuracy: int = 2) -> bytes:
    return bytes([3, 1, 3]) + struct.pack("<iiii", x, y, z, accuracy)


def hub_accel(x: int, y: int, z: int) -> bytes:
    return bytes([1, 1, 3]) + struct.pack("<hhh", x, y, z)


def hub_gyro(x: int, y: int, z: int) -> bytes:
    return bytes([2]) + struct.pack("<hhh", x, y, z)


def hub_compass(heading: int, x: int, y: int, z: int, accuracy: int = 2) -> bytes:
    return bytes([3]) + struct.pack("<HhhhB", heading, x, y, z, accuracy)


def hub_tilt(x: int, y: int, z: int) -> bytes:
    return bytes([4]) + struct.pack("<hhh", x, y, z)


def hub_quat(a: int, b: int, c: int, d: int, accuracy: int = 3, pad: int = 0) -> bytes:
    return bytes([5]) + struct.pack("<hhhh", a, b, c, d) + bytes([(pad << 4) | accuracy])


def hub_baro(raw: int) -> bytes:
    return bytes([6]) + struct.pack("<I", raw)


def samples(items) -> list[Sample]:
    return [i for i in items if isinstance(i, Sample)]


def only_sample(items) -> Sample:
    (s,) = samples(items)
    return s


@pytest.fixture
def hub() -> HidDecoder:
    return HidDecoder(descriptor=desc("sensor_hub_win8.hex"))


# ------------------------------------------------------------------ decode_report (firmware_protocol)

def test_decode_report_values_and_scaling_amd_accel():
    view = hs.parse_descriptor(desc("amd_sfh_accel3.h"))
    (reading,) = hs.decode_report(view, amd_accel(12, -34, -100, state=1, event=3, motion=1))
    assert reading.kind == "accelerometer" and reading.report_id == 1
    assert [reading.get(u).raw for u in hs.ACCELERATION_XYZ] == [(12,), (-34,), (-100,)]
    assert reading.get(0x0453).scaled[0] == pytest.approx(0.12)
    assert reading.get(0x0455).scaled[0] == pytest.approx(-1.0)
    # arrays pick selector usages: state 1 = ready (0x0801), event 3 = data updated (0x0813)
    assert reading.get(hs.SENSOR_STATE).selected == (0x0801,)
    assert reading.get(hs.SENSOR_EVENT).selected == (0x0813,)
    assert reading.get(0x0451).raw == (1,)


def test_decode_report_sub_byte_fields_skip_padding():
    view = hs.parse_descriptor(desc("sensor_hub_win8.hex"))
    (reading,) = hs.decode_report(view, hub_quat(0, 0, 0, 10000, accuracy=2, pad=0xF))
    assert reading.get(0x0488).raw == (2,)
    assert reading.get(0) is None  # padding is not a value
    assert reading.get(hs.QUATERNION).raw == (0, 0, 0, 10000)


def test_longer_reports_are_accepted_shorter_are_truncated():
    view = hs.parse_descriptor(desc("amd_sfh_gyro3.h"))
    padded = amd_gyro(1, 2, 3) + bytes(20)  # Windows pads to the longest report
    assert isinstance(hs.decode_report(view, padded), list)
    short = hs.decode_report(view, amd_gyro(1, 2, 3)[:-1])
    assert isinstance(short, DecodeError) and short.code == "truncated"
    assert hs.decode_report(view, b"").code == "truncated"
    unknown = hs.decode_report(view, bytes([7]) + bytes(14))
    assert isinstance(unknown, DecodeError) and unknown.code == "unknown_report" and "2" in unknown.detail


def test_unit_conversion_table():
    assert hs.to_studio_units(0x0453, 0, 1.0) == (1.0, True)
    assert hs.to_studio_units(0x0453, hs.UNIT_M_PER_S2, G0) == (pytest.approx(1.0), True)
    assert hs.to_studio_units(0x0457, hs.UNIT_RAD_PER_S, math.pi) == (pytest.approx(180.0), True)
    assert hs.to_studio_units(0x0485, 0, 500.0) == (pytest.approx(50.0), True)  # 500 mG = 50 uT
    assert hs.to_studio_units(0x0485, hs.UNIT_GAUSS, 0.5) == (pytest.approx(50.0), True)
    assert hs.to_studio_units(0x0431, 0, 1.01325) == (pytest.approx(101325.0), True)  # bar
    assert hs.to_studio_units(0x0431, hs.UNIT_PASCAL, 900.0) == (900.0, True)
    assert hs.to_studio_units(0x0434, hs.UNIT_KELVIN, 300.0) == (pytest.approx(26.85), True)
    assert hs.to_studio_units(0x0453, hs.UNIT_DEGREES, 1.0) == (1.0, False)  # wrong unit: default, flagged


# ------------------------------------------------------------------ HidDecoder on the real AMD descriptors

def test_amd_accel_flat_is_plus_one_g_up():
    d = HidDecoder(descriptor=desc("amd_sfh_accel3.h"))
    items = d.feed_report(amd_accel(0, 0, -100), host_t_s=5.0)
    assert isinstance(items[0], BoardInfo) and items[0].dialect == "hid" and items[0].frame == "Win8"
    s = only_sample(items)
    assert s.accel_g == pytest.approx((0.0, 0.0, 1.0))
    assert s.t_s == 0.0 and s.host_t_s == 5.0
    assert s.gyro_dps is None and s.mag_ut is None


def test_accel_sign_option_keeps_device_sign():
    d = HidDecoder(descriptor=desc("amd_sfh_accel3.h"), accel_gravity_positive=False)
    s = only_sample(d.feed_report(amd_accel(25, 0, -100)))
    assert s.accel_g == pytest.approx((0.25, 0.0, -1.0))


def test_amd_gyro_and_compass_units():
    g = HidDecoder(descriptor=desc("amd_sfh_gyro3.h"))
    assert only_sample(g.feed_report(amd_gyro(1234, -50, 0))).gyro_dps == pytest.approx((12.34, -0.5, 0.0))
    m = HidDecoder(descriptor=desc("amd_sfh_comp3.h"))
    # exponent 10^-3 on the default milligauss: 250000 -> 250 mG -> 25 uT
    s = only_sample(m.feed_report(amd_mag(250000, -100000, 400000)))
    assert s.mag_ut == pytest.approx((25.0, -10.0, 40.0))


# ------------------------------------------------------------------ HidDecoder on the spec-built hub

def test_hub_explicit_units(hub):
    s = only_sample(hub.feed_report(hub_accel(0, 981, 0)))
    assert s.accel_g == pytest.approx((0.0, -9.81 / G0, 0.0))
    s = only_sample(hub.feed_report(hub_gyro(100, -250, 32000)))
    assert s.gyro_dps == pytest.approx((1.0, -2.5, 320.0))


def test_hub_compass_flux_and_heading(hub):
    items = hub.feed_report(hub_compass(900, 200, -50, -400))
    s = only_sample(items)
    assert s.mag_ut == pytest.approx((20.0, -5.0, -40.0))
    (heading,) = [i for i in items if isinstance(i, Event) and i.kind == "heading"]
    assert heading.fields["compass_deg"] == pytest.approx(90.0)
    assert heading.fields["reference"] == "compensated_magnetic"


def test_hub_inclinometer_is_an_angles_event(hub):
    items = hub.feed_report(hub_tilt(1000, -2000, 9000))
    assert samples(items) == []
    (angles,) = [i for i in items if isinstance(i, Event)]
    assert angles.kind == "angles"
    f = angles.fields
    assert (f["pitch_deg"], f["roll_deg"], f["yaw_deg"]) == pytest.approx((10.0, -20.0, 90.0))
    assert f["compass_deg"] == pytest.approx(270.0)  # Win8: compass = 360 - yaw
    assert angles.to_json()["kind"] == "angles"


def test_rotations_default_order_is_xyzw(hub):
    s = only_sample(hub.feed_report(hub_quat(0, 0, 7071, 7071)))
    h = math.sqrt(0.5)
    assert s.quat_wxyz == pytest.approx((h, 0.0, 0.0, h), abs=1e-6)
    s = only_sample(hub.feed_report(hub_quat(1000, 2000, 3000, 4000)))
    w, x, y, z = s.quat_wxyz
    assert math.isclose(w * w + x * x + y * y + z * z, 1.0, rel_tol=1e-9)
    assert (w, x, y, z) == pytest.approx(tuple(v / math.sqrt(30.0) for v in (4, 1, 2, 3)))


def test_rotations_wxyz_option():
    d = HidDecoder(descriptor=desc("sensor_hub_win8.hex"), quat_order="wxyz")
    s = only_sample(d.feed_report(hub_quat(1000, 2000, 3000, 4000)))
    assert s.quat_wxyz == pytest.approx(tuple(v / math.sqrt(30.0) for v in (1, 2, 3, 4)))
    with pytest.raises(ValueError):
        HidDecoder(descriptor=desc("sensor_hub_win8.hex"), quat_order="zyxw")


def test_zero_quaternion_is_a_counted_error(hub):
    items = hub.feed_report(hub_quat(0, 0, 0, 0))
    assert samples(items) == []
    assert [i.code for i in items if isinstance(i, DecodeError)] == ["degenerate"]
    assert hub.stats()["degenerate"] == 1 and hub.stats()["errors"] == 1


def test_barometer_bar_default_to_pascal(hub):
    s = only_sample(hub.feed_report(hub_baro(101325)))
    assert s.pressure_pa == pytest.approx(101325.0)


def test_hold_latest_combines_sensors_per_report(hub):
    hub.feed_report(hub_accel(0, 0, -981), host_t_s=0.0)
    s = only_sample(hub.feed_report(hub_gyro(100, 0, 0), host_t_s=0.01))
    assert s.gyro_dps == pytest.approx((1.0, 0.0, 0.0))
    assert s.accel_g == pytest.approx((0.0, 0.0, 9.81 / G0))
    s = only_sample(hub.feed_report(hub_compass(0, 1, 2, 3), host_t_s=0.02))
    assert s.accel_g is not None and s.gyro_dps is not None and s.mag_ut == pytest.approx((0.1, 0.2, 0.3))
    assert s.t_s == pytest.approx(0.02)
    # held values expire after hold_max_age_s (0.5 s) of stream time
    s = only_sample(hub.feed_report(hub_gyro(0, 0, 0), host_t_s=1.0))
    assert s.accel_g is None and s.mag_ut is None and s.gyro_dps == (0.0, 0.0, 0.0)


def test_hold_latest_off_gives_only_the_fresh_sensor():
    d = HidDecoder(descriptor=desc("sensor_hub_win8.hex"), hold_latest=False)
    d.feed_report(hub_accel(0, 0, -981))
    s = only_sample(d.feed_report(hub_gyro(100, 0, 0)))
    assert s.accel_g is None and s.gyro_dps is not None


def test_bad_reports_are_counted(hub):
    assert hub.feed_report(hub_accel(0, 0, 0)[:5])[-1].code == "truncated"
    assert hub.feed_report(bytes([42, 0, 0]))[-1].code == "unknown_report"
    assert hub.feed_report(b"")[-1].code == "truncated"
    st_ = hub.stats()
    assert (st_["errors"], st_["truncated"], st_["unknown_reports"], st_["reports"]) == (3, 2, 1, 3)
    assert only_sample(hub.feed_report(hub_accel(0, 0, 0))).accel_g == (0.0, 0.0, 0.0)


def test_no_descriptor_means_no_decoding():
    d = make_decoder("hid")
    (err,) = d.feed_report(hub_accel(0, 0, 0))
    assert err.code == "no_descriptor" and d.stats()["errors"] == 1


# ------------------------------------------------------------------ timestamps, nulls, odd units

def ts_accel_descriptor(null_state: bool = False, accel_unit: bytes = b"\x65\x00") -> bytes:
    """Accelerometer 3D with a 32-bit timestamp in milliseconds (second x 10^-3), no report IDs."""
    flags = 0x42 if null_state else 0x02
    return bytes([
        0x05, 0x20, 0x09, 0x73, 0xA1, 0x00,
        0x0A, 0x29, 0x05, 0x15, 0x00, 0x27, 0xFF, 0xFF, 0xFF, 0xFF, 0x75, 0x20, 0x95, 0x01,
        0x55, 0x0D, 0x66, 0x01, 0x10, 0x81, 0x02,
        0x55, 0x0E, *accel_unit,
        0x0A, 0x53, 0x04, 0x0A, 0x54, 0x04, 0x0A, 0x55, 0x04,
        0x16, 0x01, 0x80, 0x26, 0xFF, 0x7F, 0x75, 0x10, 0x95, 0x03, 0x81, flags,
        0xC0,
    ])


def test_timestamp_usage_gives_board_time_and_unwraps():
    d = HidDecoder(descriptor=ts_accel_descriptor())
    assert d.time_source == "timestamp"
    t0 = 0xFFFFFFF0
    a = only_sample(d.feed_report(struct.pack("<Ihhh", t0, 0, 0, -100), host_t_s=100.0))
    b = only_sample(d.feed_report(struct.pack("<Ihhh", (t0 + 20) & 0xFFFFFFFF, 0, 0, -100), host_t_s=100.5))
    assert a.t_s == 0.0
    assert b.t_s == pytest.approx(0.020)  # 20 ms of board time across the 32-bit wrap, not host time
    assert a.accel_g == pytest.approx((0.0, 0.0, 1.0))


def test_null_state_out_of_range_means_no_reading():
    d = HidDecoder(descriptor=ts_accel_descriptor(null_state=True))
    items = d.feed_report(struct.pack("<Ihhh", 0, 0, 0, -32768))  # -32768 is below -32767: null
    assert samples(items) == []
    assert only_sample(d.feed_report(struct.pack("<Ihhh", 1, 0, 0, -32767))).accel_g[2] == pytest.approx(327.67)


def test_unknown_unit_is_counted_once_and_defaults_apply():
    d = HidDecoder(descriptor=ts_accel_descriptor(accel_unit=b"\x65\x14"))  # degrees on an accelerometer
    for t in range(3):
        s = only_sample(d.feed_report(struct.pack("<Ihhh", t, 0, 0, -100)))
        assert s.accel_g == pytest.approx((0.0, 0.0, 1.0))
    assert d.stats()["unknown_units"] == 3  # one per axis field, not per report


def test_host_time_without_timestamps(hub):
    assert hub.time_source == "host"
    a = only_sample(hub.feed_report(hub_gyro(0, 0, 0)))
    assert a.t_s is None  # no host time given, no board time: unknown


# ------------------------------------------------------------------ the byte-stream framing

def test_feed_stream_with_descriptor_frame_in_small_chunks():
    stream = hs.frame_descriptor(desc("amd_sfh_accel3.h"))
    for z in (-100, -90, -110):
        stream += hs.frame_report(amd_accel(0, 0, z))
    d = make_decoder("hid")
    items = []
    for i in range(0, len(stream), 3):
        items += d.feed(stream[i:i + 3], host_t_s=1.0)
    assert isinstance(items[0], BoardInfo)
    assert [s.accel_g[2] for s in samples(items)] == pytest.approx([1.0, 0.9, 1.1])
    assert d.stats()["bytes"] == len(stream) and d.stats()["errors"] == 0


def test_feed_resynchronises_after_garbage():
    d = HidDecoder(descriptor=desc("amd_sfh_gyro3.h"))
    stream = hs.frame_report(amd_gyro(100, 0, 0)) + b"\x00\x00\x99" + hs.frame_report(amd_gyro(200, 0, 0))
    items = d.feed(stream)
    assert [s.gyro_dps[0] for s in samples(items)] == pytest.approx([1.0, 2.0])
    assert any(isinstance(i, DecodeError) and i.code == "garbage" for i in items)
    assert d.stats()["garbage_bytes"] == 3


def test_descriptor_errors_are_reported_once():
    broken = desc("amd_sfh_gyro3.h")[:-1]  # the final End Collection is missing
    d = HidDecoder(descriptor=broken)
    first = d.feed_report(amd_gyro(1, 2, 3))
    assert [i.code for i in first if isinstance(i, DecodeError)] == ["unclosed_collection"]
    assert len(samples(first)) == 1
    again = d.feed_report(amd_gyro(1, 2, 3))
    assert not any(isinstance(i, DecodeError) for i in again)


# ------------------------------------------------------------------ text captures for `studio decode`

def test_parse_hex_reports_lines():
    text = "# capture\n02 01 03 64 00 00 00 00 00 00 00 00 00 00 00\n\n0x02,0x01,0x03," + "00," * 12 + "\nnot hex\n"
    reports = parse_hex_reports(text)
    assert reports[0] == amd_gyro(100, 0, 0)
    assert reports[1] == amd_gyro(0, 0, 0)
    assert isinstance(reports[2], DecodeError) and reports[2].offset == 5  # line number
    d = HidDecoder(descriptor=desc("amd_sfh_gyro3.h"))
    items = [i for r in reports for i in d.feed_report(r)]
    assert len(samples(items)) == 2 and d.stats()["errors"] == 1


def test_studio_decode_hid_end_to_end(tmp_path, capsys):
    import json

    from studio.cli import main

    reports = tmp_path / "capture.txt"
    reports.write_text("\n".join(r.hex(" ") for r in (hub_accel(0, 0, -981), hub_baro(101325), hub_quat(0, 0, 0, 10000))))
    assert main(["decode", str(reports), "--dialect", "hid", "--hid-descriptor",
                 str(DATA / "sensor_hub_win8.hex")]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    kinds = [x["kind"] for x in lines]
    assert kinds.count("sample") == 3 and kinds[-1] == "stats"
    last = [x for x in lines if x["kind"] == "sample"][-1]
    assert last["pressure_pa"] == pytest.approx(101325.0) and last["quat_wxyz"] == pytest.approx([1, 0, 0, 0])


# ------------------------------------------------------------------ feature reports

def test_report_interval_feature_on_amd_keeps_other_fields():
    view = hs.parse_descriptor(desc("amd_sfh_accel3.h"))
    sensor = view.sensors[0]
    current = bytes([1, 0, 1, 1, 1]) + struct.pack("<IHhh", 200, 5, 1000, -1000)
    new = hs.report_interval_feature(view, sensor, 20, current)
    assert new == bytes([1, 0, 1, 1, 1]) + struct.pack("<IHhh", 20, 5, 1000, -1000)
    assert len(new) == 15


def test_report_interval_in_milliseconds_unit_and_selectors():
    view = hs.parse_descriptor(desc("sensor_hub_win8.hex"))
    accel = view.sensors[0]
    updates = hs.feature_updates(accel, interval_ms=16, start_reporting=True)
    assert updates == {hs.REPORT_INTERVAL: pytest.approx(0.016), hs.REPORTING_STATE: 0x0841, hs.POWER_STATE: 0x0851}
    new = hs.build_feature_report(view, 1, bytes([1, 0, 4]) + struct.pack("<I", 100), updates)
    # reporting state index 1 (all events), power index 1 (D0), interval 16 counts of 1 ms
    assert new == bytes([1, 1, 1]) + struct.pack("<I", 16)
    assert hs.build_feature_report(view, 1, None, {hs.REPORT_INTERVAL: 0.05}) == bytes([1, 0, 0]) + struct.pack("<I", 50)


def test_feature_builder_errors_are_values():
    view = hs.parse_descriptor(desc("sensor_hub_win8.hex"))
    assert hs.build_feature_report(view, 1, None, {hs.REPORTING_STATE: 0x0899}).code == "range"
    assert hs.build_feature_report(view, 1, None, {0x0453: 1}).code == "no_field"
    assert hs.build_feature_report(view, 9, None, {}).code == "no_field"
    assert hs.build_feature_report(view, 1, bytes([1, 0]), {}).code == "truncated"
    assert hs.build_feature_report(view, 1, bytes([2, 0, 0, 0, 0, 0, 0]), {}).code == "length"
    assert hs.build_feature_report(view, 2, None, {hs.REPORT_INTERVAL: -5}).code == "range"
    assert hs.build_feature_report(view, 2, None, {hs.REPORT_INTERVAL: float("nan")}).code == "range"
    no_interval = hs.parse_descriptor(ts_accel_descriptor())
    assert hs.report_interval_feature(no_interval, no_interval.sensors[0], 10).code == "no_field"


# ------------------------------------------------------------------ fuzzing

@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=24))
def test_fuzz_reports_never_raise(report):
    d = HidDecoder(descriptor=desc("sensor_hub_win8.hex"))
    items = d.feed_report(report, host_t_s=0.0)
    for i in items:
        assert isinstance(i, (Sample, Event, BoardInfo, DecodeError))
        if isinstance(i, Sample) and i.quat_wxyz is not None:
            assert math.isclose(sum(c * c for c in i.quat_wxyz), 1.0, rel_tol=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(max_size=40), max_size=8))
def test_fuzz_stream_chunks_never_raise(chunks):
    d = HidDecoder(descriptor=desc("amd_sfh_comp3.h"))
    total = 0
    for c in chunks:
        d.feed(c)
        total += len(c)
    assert d.stats()["bytes"] == total
