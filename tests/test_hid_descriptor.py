"""HID report-descriptor parsing: real AMD SFH descriptors, a spec-built hub, hex text, malformed input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from firmware_protocol import hid_sensor as hs
from firmware_protocol.errors import DecodeError
from studio.dialects.hid import read_descriptor_file

DATA = Path(__file__).parent / "data" / "hid"


def load(name: str) -> bytes:
    return read_descriptor_file(DATA / name)


@pytest.fixture(scope="module")
def accel_view() -> hs.DescriptorView:
    return hs.parse_descriptor(load("amd_sfh_accel3.h"))


@pytest.fixture(scope="module")
def hub_view() -> hs.DescriptorView:
    return hs.parse_descriptor(load("sensor_hub_win8.hex"))


def inputs(sensor: hs.HidSensor) -> list[hs.HidField]:
    return [f for f in sensor.fields if f.type == "input"]


# ------------------------------------------------------------------ real descriptors (AMD SFH, Linux)

def test_amd_accel_parses_clean_with_one_accelerometer(accel_view):
    assert accel_view.errors == () and accel_view.warnings == ()
    assert accel_view.uses_report_ids
    (s,) = accel_view.sensors
    assert (s.kind, s.usage, s.report_id) == ("accelerometer", 0x73, 1)


@pytest.mark.parametrize("name, in_bytes, feat_bytes", [
    # the packed structs of Linux amd_sfh_hid_desc.h, report ID byte included
    ("amd_sfh_accel3.h", 16, 15),
    ("amd_sfh_gyro3.h", 15, 15),
    ("amd_sfh_comp3.h", 19, 21),
])
def test_amd_report_lengths_match_the_kernel_structs(name, in_bytes, feat_bytes):
    view = hs.parse_descriptor(load(name))
    (s,) = view.sensors
    assert view.report_bytes("input", s.report_id) + 1 == in_bytes
    assert view.report_bytes("feature", s.report_id) + 1 == feat_bytes


def test_amd_accel_input_fields(accel_view):
    fields = inputs(accel_view.sensors[0])
    got = [(f.usage, f.bit_offset, f.bit_size, f.count, f.unit, f.unit_exponent) for f in fields]
    assert got == [
        (0x0201, 0, 8, 1, 0, -2),  # sensor state (array); exponent is still the feature section's last one
        (0x0202, 8, 8, 1, 0, -2),
        (0x0453, 16, 32, 1, 0, -2),
        (0x0454, 48, 32, 1, 0, -2),
        (0x0455, 80, 32, 1, 0, -2),
        (0x0451, 112, 8, 1, 0, -2),
    ]
    state = fields[0]
    assert state.is_array and state.selectors == tuple(range(0x0800, 0x0807))


def test_logical_range_sign_handling_on_real_bytes(accel_view):
    s = accel_view.sensors[0]
    x = s.field_for(0x0453)
    z = s.field_for(0x0455)
    # 17 00 00 01 80 is signed; with a negative minimum the maximum FF FF FF FF is signed too (-1)
    assert (x.logical_min, x.logical_max) == (-2147418112, -1)
    assert (z.logical_min, z.logical_max) == (-2147418112, 0x7FFFFFFF)
    assert x.is_signed
    interval = s.field_for(hs.REPORT_INTERVAL, "feature")
    # minimum 0: FF FF FF FF is unsigned
    assert (interval.logical_min, interval.logical_max, interval.bit_size) == (0, 0xFFFFFFFF, 32)
    assert not interval.is_signed
    change = s.field_for(0x1452, "feature")
    assert (change.logical_max, change.unit_exponent) == (0xFFFF, -2)


def test_amd_compass_exponents():
    view = hs.parse_descriptor(load("amd_sfh_comp3.h"))
    s = view.sensors[0]
    assert s.kind == "compass" and s.report_id == 3
    assert [s.field_for(u).unit_exponent for u in hs.MAGNETIC_FLUX_XYZ] == [-3, -3, -3]
    assert s.field_for(0x2471, "feature").unit_exponent == -1


# ------------------------------------------------------------------ a hub built from the usage tables

def test_hub_has_six_sensors_with_their_kinds(hub_view):
    assert hub_view.errors == ()
    assert [(s.kind, s.usage, s.report_id) for s in hub_view.sensors] == [
        ("accelerometer", 0x73, 1), ("gyrometer", 0x76, 2), ("compass", 0x83, 3),
        ("inclinometer", 0x86, 4), ("orientation", 0x8A, 5), ("barometer", 0x31, 6),
    ]
    assert (hub_view.top_usage_page, hub_view.top_usage) == (0x20, 0x01)
    assert hub_view.is_sensor_device


def test_usage_range_expands_to_one_field_per_axis(hub_view):
    accel = hub_view.sensors[0]
    axes = [accel.field_for(u) for u in hs.ACCELERATION_XYZ]
    assert [(f.bit_offset, f.bit_size, f.count) for f in axes] == [(16, 16, 1), (32, 16, 1), (48, 16, 1)]
    assert {f.unit for f in axes} == {hs.UNIT_M_PER_S2} and {f.unit_exponent for f in axes} == {-2}


def test_push_pop_restores_globals(hub_view):
    gyro = hub_view.sensors[1]
    interval = gyro.field_for(hs.REPORT_INTERVAL, "feature")
    assert (interval.bit_size, interval.logical_max, interval.report_id) == (32, 0xFFFFFFFF, 2)
    x = gyro.field_for(0x0457)
    assert (x.unit, x.unit_exponent, x.report_id) == (hs.UNIT_DEG_PER_S, -2, 2)
    # the hub sets no range/size/count after the Pop: they are the accelerometer's, restored
    assert (x.bit_size, x.logical_min, x.logical_max) == (16, -32767, 32767)
    assert [f.bit_offset for f in inputs(gyro)] == [0, 16, 32]


def test_pop_restores_page_size_and_exponent():
    desc = WRAP + bytes([0x75, 0x08, 0x95, 0x01, 0x55, 0x0F,
                         0xA4, 0x05, 0x01, 0x75, 0x20, 0x55, 0x0C, 0xB4,  # Push, change, Pop
                         0x0A, 0x53, 0x04, 0x81, 0x02]) + END
    f = field_of(desc)
    assert (f.usage_page, f.bit_size, f.unit_exponent) == (0x20, 8, -1)


def test_sub_byte_fields_and_padding(hub_view):
    orient = hub_view.sensors[4]
    q = orient.field_for(hs.QUATERNION)
    assert (q.count, q.bit_size, q.unit_exponent, q.logical_min, q.logical_max) == (4, 16, -4, -10000, 10000)
    acc = orient.field_for(0x0488)
    pad = [f for f in orient.fields if f.is_padding]
    assert (acc.bit_offset, acc.bit_size) == (64, 4)
    assert len(pad) == 1 and (pad[0].usage, pad[0].bit_offset, pad[0].bit_size) == (0, 68, 4)
    assert hub_view.report_bytes("input", 5) == 9


def test_units_as_written_by_the_microsoft_macros(hub_view):
    compass = hub_view.sensors[2]
    heading = compass.field_for(0x0475)
    assert (heading.unit, heading.unit_exponent) == (hs.UNIT_DEGREES, -1)
    assert compass.field_for(0x0485).unit == 0  # no unit: milligauss by default
    interval = hub_view.sensors[0].field_for(hs.REPORT_INTERVAL, "feature")
    assert (interval.unit, interval.unit_exponent) == (hs.UNIT_SECOND, -3)


def test_json_contract_shape(hub_view):
    out = json.loads(json.dumps(hub_view.to_json()))
    assert set(out) >= {"sensors"}
    contract = {"type", "usage_page", "usage", "bit_offset", "bit_size", "count", "logical_min",
                "logical_max", "unit", "unit_exponent"}
    for s in out["sensors"]:
        assert {"kind", "usage", "report_id", "fields"} <= set(s)
        for f in s["fields"]:
            assert contract <= set(f)
            assert f["type"] in ("input", "feature", "output")
    baro = out["sensors"][5]
    p = [f for f in baro["fields"] if f["usage"] == 0x0431][0]
    assert (p["bit_offset"], p["bit_size"], p["unit_exponent"], p["logical_max"]) == (0, 32, -5, 0x7FFFFFFF)
    padding = [f for f in out["sensors"][4]["fields"] if f["usage"] == 0]
    assert len(padding) == 1


def test_hid_describe_command_json_and_text(capsys):
    from studio.cli import main

    assert main(["hid-describe", str(DATA / "amd_sfh_gyro3.h"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (s,) = out["sensors"]
    assert s["kind"] == "gyrometer" and s["usage"] == 0x76 and s["report_id"] == 2
    x = [f for f in s["fields"] if f["usage"] == 0x0457][0]
    assert (x["type"], x["bit_offset"], x["bit_size"], x["unit_exponent"]) == ("input", 16, 32, -2)

    assert main(["hid-describe", str(DATA / "sensor_hub_win8.hex")]) == 0
    text = capsys.readouterr().out
    assert "6 sensor(s)" in text and "inclinometer" in text and "0x0483" in text


def test_hid_describe_command_rejects_unusable_files(tmp_path, capsys):
    from studio.cli import main

    bad = tmp_path / "bad.txt"
    bad.write_text("05 20 zz 73\n")
    assert main(["hid-describe", str(bad)]) == 2
    assert "not hex" in capsys.readouterr().err
    assert main(["hid-describe", str(tmp_path / "missing.bin")]) == 2
    assert main(["hid-describe", "hid://zz:1"]) == 2


def test_hid_describe_lists_errors_of_a_damaged_descriptor(tmp_path, capsys):
    from studio.cli import main

    damaged = tmp_path / "cut.bin"
    damaged.write_bytes(load("amd_sfh_accel3.h")[:200])
    assert main(["hid-describe", str(damaged), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["sensors"][0]["kind"] == "accelerometer"
    assert "unclosed_collection" in {e["code"] for e in out["errors"]}


# ------------------------------------------------------------------ descriptor text formats

def test_binary_hex_and_c_array_files_agree(tmp_path):
    raw = load("amd_sfh_accel3.h")
    (tmp_path / "a.bin").write_bytes(raw)
    (tmp_path / "a.txt").write_text(" ".join(f"{b:02x}" for b in raw))
    (tmp_path / "b.txt").write_text(raw.hex())
    (tmp_path / "c.txt").write_text(", ".join(f"0x{b:02X}" for b in raw))
    for name in ("a.bin", "a.txt", "b.txt", "c.txt"):
        assert read_descriptor_file(tmp_path / name) == raw
    assert raw[:6] == bytes([0x05, 0x20, 0x09, 0x73, 0xA1, 0x00])
    # the C array mixes 0x.. and decimal ("0x75, 32"): 32 must be decimal
    assert bytes([0x75, 32]) in raw and bytes([0x75, 0x32]) not in raw


def test_binary_file_that_looks_like_nothing_printable(tmp_path):
    desc = bytes([0x05, 0x20, 0x09, 0x73, 0xA1, 0x00, 0xC0])
    (tmp_path / "d.bin").write_bytes(desc)
    assert read_descriptor_file(tmp_path / "d.bin") == desc


@pytest.mark.parametrize("text, expected", [
    ("05 20 09 73", bytes([5, 0x20, 9, 0x73])),
    ("05,20,09,73", bytes([5, 0x20, 9, 0x73])),
    ("0x05 0x20 // usage page\n0x09, 0x73 /* accel */", bytes([5, 0x20, 9, 0x73])),
    ("# comment\n05200973\n", bytes([5, 0x20, 9, 0x73])),
    ("static const u8 d[] = { 0x75, 8, 0x95, 3 };", bytes([0x75, 8, 0x95, 3])),
])
def test_parse_hex_bytes_forms(text, expected):
    assert hs.parse_hex_bytes(text) == expected


@pytest.mark.parametrize("text", ["05 2", "0x05, 0x1FF", "0x05, 0E", "05 zz", "{ 0x05, 0x20"])
def test_parse_hex_bytes_errors_are_values(text):
    result = hs.parse_hex_bytes(text)
    assert isinstance(result, DecodeError) and result.code == "syntax"


def test_read_descriptor_file_raises_value_error_for_bad_text(tmp_path):
    (tmp_path / "e.txt").write_text("")
    (tmp_path / "f.txt").write_text("hello world")
    with pytest.raises(ValueError):
        read_descriptor_file(tmp_path / "e.txt")
    with pytest.raises(ValueError, match="not hex"):
        read_descriptor_file(tmp_path / "f.txt")


# ------------------------------------------------------------------ item-level behaviour

def field_of(desc: bytes) -> hs.HidField:
    view = hs.parse_descriptor(desc)
    data = [f for f in view.fields if not f.is_padding]
    assert data, view
    return data[0]


WRAP = bytes([0x05, 0x20, 0x09, 0x73, 0xA1, 0x00])  # accel 3D physical collection
END = bytes([0xC0])


@pytest.mark.parametrize("items, lo, hi", [
    (bytes([0x15, 0x00, 0x26, 0xFF, 0xFF]), 0, 65535),
    (bytes([0x15, 0x80, 0x25, 0x7F]), -128, 127),
    (bytes([0x16, 0x01, 0x80, 0x26, 0xFF, 0x7F]), -32767, 32767),
    (bytes([0x15, 0xFF, 0x25, 0x7F]), -1, 127),
    (bytes([0x15, 0x00, 0x25, 0xFF]), 0, 255),
])
def test_logical_min_max_sign_rules(items, lo, hi):
    f = field_of(WRAP + items + bytes([0x75, 0x10, 0x95, 0x01, 0x0A, 0x53, 0x04, 0x81, 0x02]) + END)
    assert (f.logical_min, f.logical_max) == (lo, hi)


@pytest.mark.parametrize("exp_item, expected", [
    (bytes([0x55, 0x0E]), -2), (bytes([0x55, 0x0F]), -1), (bytes([0x55, 0x09]), -7),
    (bytes([0x55, 0x07]), 7), (bytes([0x55, 0x00]), 0), (bytes([0x55, 0xFE]), -2),
    (bytes([0x56, 0xFD, 0xFF]), -3),
])
def test_unit_exponent_nibble_and_signed_forms(exp_item, expected):
    f = field_of(WRAP + exp_item + bytes([0x75, 0x08, 0x95, 0x01, 0x0A, 0x53, 0x04, 0x81, 0x02]) + END)
    assert f.unit_exponent == expected


def test_extended_usage_carries_its_own_page():
    desc = WRAP + bytes([0x05, 0x01,  # global page switched to Generic Desktop
                         0x0B, 0x53, 0x04, 0x20, 0x00,  # extended usage 0x0020:0453
                         0x75, 0x08, 0x95, 0x01, 0x81, 0x02]) + END
    f = field_of(desc)
    assert (f.usage_page, f.usage) == (0x20, 0x0453)


def test_usage_page_resolved_at_the_main_item():
    desc = WRAP + bytes([0x05, 0x01, 0x0A, 0x53, 0x04, 0x05, 0x20, 0x75, 0x08, 0x95, 0x01, 0x81, 0x02]) + END
    assert field_of(desc).usage_page == 0x20


def test_last_usage_repeats_for_extra_counts():
    desc = WRAP + bytes([0x0A, 0x83, 0x04, 0x75, 0x10, 0x95, 0x04, 0x81, 0x02]) + END
    f = field_of(desc)
    assert (f.usage, f.count, f.bit_size) == (0x0483, 4, 16)


def test_no_report_ids():
    desc = WRAP + bytes([0x0A, 0x53, 0x04, 0x75, 0x08, 0x95, 0x01, 0x81, 0x02]) + END
    view = hs.parse_descriptor(desc)
    assert not view.uses_report_ids
    assert view.sensors[0].report_id is None and view.report_bytes("input", None) == 1


def test_long_items_are_skipped_with_a_warning():
    desc = WRAP + bytes([0xFE, 0x02, 0x10, 0xAA, 0xBB, 0x0A, 0x53, 0x04, 0x75, 0x08, 0x95, 0x01, 0x81, 0x02]) + END
    view = hs.parse_descriptor(desc)
    assert view.errors == () and any("long item" in w for w in view.warnings)
    assert view.sensors[0].field_for(0x0453) is not None


# ------------------------------------------------------------------ malformed descriptors

def codes(view: hs.DescriptorView) -> set[str]:
    return {e.code for e in view.errors}


def test_truncated_descriptor_keeps_what_was_parsed(accel_view):
    raw = load("amd_sfh_accel3.h")
    cut = raw[:-7]  # stops before the motion-state Input item and the End Collection
    view = hs.parse_descriptor(cut)
    assert "unclosed_collection" in codes(view)
    assert view.sensors[0].field_for(0x0455) is not None
    mid_item = raw[:raw.index(bytes([0x27, 0xFF, 0xFF, 0xFF, 0xFF])) + 2]
    view = hs.parse_descriptor(mid_item)
    assert "truncated" in codes(view)
    assert len(view.sensors) == 1 and view.sensors[0].field_for(0x0316, "feature") is not None


@pytest.mark.parametrize("desc, code", [
    (bytes([0xC0]), "unbalanced_collection"),
    (WRAP, "unclosed_collection"),
    (bytes([0xB4]), "pop_underflow"),
    (bytes([0x85, 0x00]), "bad_report_id"),
    (bytes([0x75, 0x00]), "bad_report_size"),
    (bytes([0x76, 0x01, 0x02]), "bad_report_size"),
    (bytes([0x96, 0xFF, 0xFF]), "bad_report_count"),
    (bytes([0x2A, 0x55, 0x04]), "usage_range"),
    (bytes([0x1A, 0x55, 0x04, 0x2A, 0x53, 0x04, 0x81, 0x02]), "usage_range"),
    (b"", "empty"),
    (bytes([0x0A, 0x53]), "truncated"),
    (WRAP + bytes([0x75, 0x08, 0x95, 0x01, 0x81, 0x02, 0x85, 0x01, 0x81, 0x02]) + END, "report_id_mixed"),
])
def test_malformed_descriptors_give_errors_not_exceptions(desc, code):
    view = hs.parse_descriptor(desc)
    assert code in codes(view)


def test_zero_count_items_carry_no_data():
    desc = WRAP + bytes([0x0A, 0x53, 0x04, 0x75, 0x08, 0x95, 0x00, 0x81, 0x02]) + END
    view = hs.parse_descriptor(desc)
    assert view.fields == () and any("no data" in w for w in view.warnings)


def test_push_depth_is_bounded():
    view = hs.parse_descriptor(bytes([0xA4]) * 40)
    assert "push_overflow" in codes(view)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_fuzz_random_bytes_never_raise(data):
    view = hs.parse_descriptor(data)
    assert isinstance(view, hs.DescriptorView)
    for f in view.fields:
        assert 0 < f.bit_size <= hs.MAX_REPORT_BITS_PER_FIELD and f.count > 0
    json.dumps(view.to_json())


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_fuzz_mutated_real_descriptor_then_decode(data):
    raw = bytearray(load("amd_sfh_comp3.h"))
    for _ in range(data.draw(st.integers(1, 6))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] = data.draw(st.integers(0, 255))
    view = hs.parse_descriptor(bytes(raw))
    report = data.draw(st.binary(max_size=40))
    result = hs.decode_report(view, report)
    assert isinstance(result, (list, DecodeError))


def test_usage_names_cover_modifiers():
    assert hs.usage_name(0x0453) == "acceleration x"
    assert hs.usage_name(0x2452) == "acceleration [max]"
    assert hs.usage_name(0) == "padding"
    assert hs.usage_name(0x0001, 0xFF00) == "vendor"
