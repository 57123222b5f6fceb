"""The native dialect in the device layer: scales, axis maps, unwrapped time, seq gaps, Hello-less start,
events, and a round trip through the simulator's native firmware including calibration write -> echo."""

from __future__ import annotations

import dataclasses
import math
import struct

import pytest

from firmware_protocol.errors import DecodeError
from firmware_protocol.native import codec, spec
from firmware_protocol.native.packets import Ack, CalEcho, Hello, Log, Orientation, Pressure, RawImu, Temperature
from studio.dialects import make_decoder
from studio.dialects.native import (
    DEFAULT_SCALES,
    NativeDecoder,
    cal_echo_matches,
    encode_cal_write,
    encode_command,
)
from studio.samples import BoardInfo, Event, Sample
from studio.simulator.board import BoardParams, SimBoard
from studio.simulator.emulate_native import NativeEmulator
from studio.simulator.reading import SensorScales

REQUIRED_STATS = {
    "bytes", "messages", "errors", "frames", "crc_errors", "oversize", "cobs_errors", "resyncs",
    "seq_gaps", "unknown_ids", "samples_before_hello",
}


def hello(**overrides) -> Hello:
    base = Hello(
        protocol_version=spec.PROTOCOL_VERSION,
        schema_hash=spec.schema_hash(),
        board_id=77,
        board_name="test-board",
        firmware_version="9.9",
        sensors=0x07,
        sample_rate_hz=200.0,
        accel_counts_per_g=4096.0,
        gyro_counts_per_dps=32.8,
        mag_counts_per_ut=6.0,
    )
    return dataclasses.replace(base, **overrides)


def raw(seq: int, t_us: int, accel=(0, 0, 4096), gyro=(328, 0, -328), mag=(120, -60, 300)) -> RawImu:
    return RawImu(seq, t_us, accel, gyro, mag)


def feed(decoder: NativeDecoder, *packets, host_t_s=None):
    return decoder.feed(b"".join(codec.encode(p) for p in packets), host_t_s)


def samples(items):
    return [i for i in items if isinstance(i, Sample)]


def test_make_decoder_gives_the_native_decoder():
    d = make_decoder("native")
    assert isinstance(d, NativeDecoder) and d.dialect == "native"


def test_hello_becomes_board_info_and_its_scales_apply():
    d = NativeDecoder()
    out = feed(d, hello(), raw(0, 1000), host_t_s=12.5)
    info, sample = out
    assert isinstance(info, BoardInfo)
    assert (info.dialect, info.name, info.board_id, info.firmware, info.rate_hz) == ("native", "test-board", 77, "9.9", 200.0)
    assert info.sensors == ("accel", "gyro", "mag") and info.frame is None
    assert info.extra["accel_counts_per_g"] == 4096.0 and info.extra["schema_compatible"] is True
    assert info.extra["schema_hash"] == spec.schema_hash() and info.extra["protocol_version"] == spec.PROTOCOL_VERSION
    g32 = 328 / struct.unpack("<f", struct.pack("<f", 32.8))[0]  # the scale travels as binary32
    assert sample.accel_g == (0.0, 0.0, 1.0)
    assert sample.gyro_dps == (g32, 0.0, -g32)
    assert sample.mag_ut == (20.0, -10.0, 50.0)
    assert sample.t_s == 0.0 and sample.seq == 0 and sample.host_t_s == 12.5
    assert d.stats()["samples_before_hello"] == 0


def test_axis_maps_turn_sent_axes_into_board_axes():
    d = NativeDecoder()
    ned = (2, 1, -3)
    feed(d, hello(accel_axes=ned, gyro_axes=ned, mag_axes=(1, 2, -3)))
    s = samples(feed(d, raw(0, 0, accel=(100, 200, -4096), gyro=(328, 656, 984), mag=(6, 12, 18))))[0]
    assert s.accel_g == (200 / 4096, 100 / 4096, 1.0)
    assert s.gyro_dps[0] == pytest.approx(20.0, rel=1e-6) and s.gyro_dps[2] == pytest.approx(-30.0, rel=1e-6)
    assert s.mag_ut == (1.0, 2.0, -3.0)


def test_an_invalid_axis_map_is_an_error_and_identity_is_kept():
    d = NativeDecoder()
    out = feed(d, hello(mag_axes=(1, 1, 3)))
    assert isinstance(out[0], BoardInfo)
    assert [o.code for o in out[1:]] == ["value"]
    s = samples(feed(d, raw(0, 0, mag=(6, 12, 18))))[0]
    assert s.mag_ut == (1.0, 2.0, 3.0)
    assert d.stats()["errors"] == 1


def test_unusable_scales_fall_back_to_the_defaults_with_an_error():
    d = NativeDecoder()
    out = feed(d, hello(accel_counts_per_g=0.0, mag_counts_per_ut=float("nan")))
    assert sum(isinstance(o, DecodeError) for o in out) == 2
    s = samples(feed(d, raw(0, 0, accel=(0, 0, 8192), mag=(10, 0, 0))))[0]
    assert s.accel_g == (0.0, 0.0, 1.0) and s.mag_ut == (1.0, 0.0, 0.0)


def test_sensors_absent_from_hello_are_none():
    d = NativeDecoder()
    feed(d, hello(sensors=0x01))
    s = samples(feed(d, raw(0, 0)))[0]
    assert s.accel_g is not None and s.gyro_dps is None and s.mag_ut is None


def test_board_time_unwraps_across_the_32_bit_microsecond_wrap():
    d = NativeDecoder()
    start = 2**32 - 25_000
    packets = [raw(i, (start + 10_000 * i) % 2**32) for i in range(6)]
    ts = [s.t_s for s in samples(feed(d, hello(), *packets))]
    assert ts == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05], abs=1e-9)
    assert d.stats()["clock_wraps"] == 1


def test_sequence_gaps_are_counted_and_the_16_bit_wrap_is_not_a_gap():
    d = NativeDecoder()
    seqs = [65533, 65534, 65535, 0, 1, 4, 5, 9]
    feed(d, hello(), *[raw(s, i * 5000) for i, s in enumerate(seqs)])
    st = d.stats()
    assert st["seq_gaps"] == 2 + 3 and st["seq_gap_events"] == 2


def test_samples_before_any_hello_use_documented_defaults_and_are_counted():
    d = NativeDecoder()
    early = samples(feed(d, raw(0, 0, accel=(0, 0, 8192), gyro=(16, 0, 0), mag=(10, 20, 30))))[0]
    assert early.accel_g == (0.0, 0.0, 1.0) and early.gyro_dps == (1.0, 0.0, 0.0) and early.mag_ut == (1.0, 2.0, 3.0)
    scales = SensorScales()
    assert (DEFAULT_SCALES.accel_counts_per_g, DEFAULT_SCALES.gyro_counts_per_dps, DEFAULT_SCALES.mag_counts_per_ut) == (
        scales.accel_counts_per_g, scales.gyro_counts_per_dps, scales.mag_counts_per_ut,
    )
    late = samples(feed(d, hello(), raw(1, 10_000, accel=(0, 0, 8192))))[0]
    assert late.accel_g == (0.0, 0.0, 2.0)
    assert d.stats()["samples_before_hello"] == 1 and d.stats()["samples"] == 2


def test_repeated_identical_hellos_give_one_board_info_and_a_change_gives_another():
    d = NativeDecoder()
    out = feed(d, hello(), hello(), hello(), hello(sample_rate_hz=100.0))
    infos = [o for o in out if isinstance(o, BoardInfo)]
    assert [i.rate_hz for i in infos] == [200.0, 100.0]
    assert d.stats()["hellos"] == 4


def test_schema_check_flags_a_foreign_table_and_cannot_judge_a_newer_board():
    d = NativeDecoder()
    foreign = feed(d, hello(schema_hash=spec.schema_hash() ^ 1))[0]
    newer = feed(d, hello(protocol_version=spec.PROTOCOL_VERSION + 1, schema_hash=123))[0]
    assert foreign.extra["schema_compatible"] is False and newer.extra["schema_compatible"] is None


ENV_HELLO = hello(pressure_counts_per_pa=4.0, temperature_counts_per_c=2.0, temperature_offset_c=20.0, fusion_frame=1)


def test_pressure_and_temperature_sent_before_their_raw_imu_merge_into_its_sample_in_any_chunking():
    stream = b"".join(
        codec.encode(p)
        for p in (ENV_HELLO, Pressure(3, 990, 405_300), Temperature(3, 995, 11), raw(3, 1000), raw(4, 6000))
    )
    whole = NativeDecoder().feed(stream)
    d = NativeDecoder()
    bytewise = [item for i in range(len(stream)) for item in d.feed(stream[i : i + 1])]
    assert whole == bytewise
    merged, plain = samples(whole)
    assert merged.seq == 3 and merged.pressure_pa == 101_325.0 and merged.temperature_c == 25.5
    assert merged.accel_g == (0.0, 0.0, 1.0)
    assert merged.t_s == pytest.approx(10e-6)  # the RawImu's own time (the clock started at the Pressure)
    assert plain.pressure_pa is None and plain.temperature_c is None
    assert d.stats()["merged"] == 1


def test_pressure_without_a_matching_raw_imu_is_a_sample_of_its_own_in_arrival_order():
    d = NativeDecoder()
    out = feed(d, ENV_HELLO, raw(3, 1000), Pressure(3, 1000, 405_300), Temperature(3, 1000, 11), Pressure(9, 2000, 400_000), raw(4, 6000))
    s_raw, s_env, s_lone, s_next = samples(out)
    assert s_env.seq == 3 and s_env.pressure_pa == 101_325.0 and s_env.temperature_c == 25.5 and s_env.accel_g is None
    assert s_lone.seq == 9 and s_lone.pressure_pa == 100_000.0 and s_lone.temperature_c is None
    assert s_next.seq == 4 and s_next.pressure_pa is None


def test_orientation_is_a_normalised_sample_of_its_own():
    d = NativeDecoder()
    out = feed(d, ENV_HELLO, Orientation(3, 1000, (2.0, 0.0, 0.0, 2.0), 1, 8))
    assert out[0].frame == "NED"
    (s_q,) = samples(out)
    assert s_q.quat_wxyz == pytest.approx((math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)))
    assert s_q.accel_g is None and s_q.seq == 3


def test_a_zero_quaternion_is_an_error_not_a_sample():
    d = NativeDecoder()
    out = feed(d, Orientation(0, 0, (0.0, 0.0, 0.0, 0.0), 1), Orientation(1, 1, (float("nan"), 0.0, 0.0, 1.0), 1))
    assert [o.code for o in out] == ["value", "value"]


def test_log_ack_and_cal_echo_become_events():
    d = NativeDecoder()
    out = feed(
        d,
        Log(2, "low battery"),
        Ack(5, 0x10, 1, 0),
        Ack(6, 0x11, 0, 4),
        CalEcho(6, 0, (1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.5), 48.0, 3),
    )
    assert all(isinstance(o, Event) for o in out)
    log, ack_cmd, ack_cal, echo = out
    assert log.to_json() == {"kind": "log", "t_s": None, "level": "warning", "text": "low battery"}
    assert ack_cmd.fields == {"token": 5, "acked": "Command", "op": "SEND_HELLO", "status": "OK", "ok": True}
    assert ack_cal.fields["acked"] == "CalWrite" and ack_cal.fields["status"] == "FAILED" and not ack_cal.fields["ok"]
    assert echo.kind == "cal_echo" and echo.fields["sensor"] == "mag" and echo.fields["unit"] == "uT"
    assert echo.fields["matrix"] == [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.5]]
    assert echo.fields["persistent"] and echo.fields["active"]


def test_stats_carry_the_framing_and_device_counters():
    d = NativeDecoder()
    good = codec.encode(raw(0, 0))
    bad = bytearray(good)
    assert bad[-3] != 0x40  # the flip must not create a delimiter
    bad[-3] ^= 0x40
    d.feed(good + bytes(bad) + good + b"\x11" * 300 + b"\x00" + good)
    st = d.stats()
    assert REQUIRED_STATS <= set(st)
    assert st["frames"] == 3 and st["crc_errors"] + st["cobs_errors"] == 1 and st["oversize"] == 1
    assert st["resyncs"] == 2 and st["errors"] == 2 and st["bytes"] == 4 * len(good) + 301


def test_host_bound_packets_on_the_board_stream_are_counted_and_skipped():
    d = NativeDecoder()
    assert d.feed(encode_command("ping") + encode_cal_write("mag", (0, 0, 0), [[1, 0, 0], [0, 1, 0], [0, 0, 1]])) == []
    assert d.stats()["host_packets"] == 2


def test_command_builders_reject_bad_input():
    with pytest.raises(KeyError):
        encode_command("launch")
    with pytest.raises(ValueError):
        encode_command(99)
    with pytest.raises(ValueError):
        encode_cal_write("mag", (0, 0, float("inf")), [1, 0, 0, 0, 1, 0, 0, 0, 1])
    with pytest.raises(ValueError):
        encode_cal_write("mag", (0, 0, 0), [1, 0, 0, 0, 1])


# ---------------------------------------------------------------- the simulator's native firmware


def _sim(n: int, **params):
    board = SimBoard(BoardParams(profile="tumble", seed=4, **params))
    emulator = NativeEmulator()
    stream = emulator.hello(board.params.name, board.params.rate_hz, board.sensor_params.scales)
    readings = board.readings(n)
    for r in readings:
        stream += emulator.encode(r)
    return board, emulator, readings, stream


def test_simulator_round_trip_recovers_the_readings_exactly_in_any_chunking():
    board, _, readings, stream = _sim(300)
    d = NativeDecoder()
    out = []
    for i in range(0, len(stream), 37):
        out += d.feed(stream[i : i + 37])
    info = out[0]
    assert isinstance(info, BoardInfo) and info.name == board.params.name and info.rate_hz == board.params.rate_hz
    imu = [s for s in samples(out) if s.accel_g is not None]
    assert len(imu) == len(readings)
    for s, r in zip(imu, readings):
        assert s.seq == r.seq and s.accel_g == r.accel_g and s.gyro_dps == r.gyro_dps and s.mag_ut == r.mag_ut
        assert s.t_s == pytest.approx((r.t_us - readings[0].t_us) * 1e-6, abs=1e-9)
    assert len(samples(out)) == len(readings)  # pressure and temperature merged into each reading's sample
    assert [s.pressure_pa for s in imu] == [r.pressure_pa for r in readings]
    assert [s.temperature_c for s in imu] == [r.temperature_c for r in readings]
    st = d.stats()
    assert st["errors"] == 0 and st["seq_gaps"] == 0 and st["samples_before_hello"] == 0


def test_late_attach_learns_the_scales_from_the_next_hello():
    board, emulator, _, _ = _sim(0)
    scales = dataclasses.replace(board.sensor_params.scales, accel_counts_per_g=2048.0)
    stream = b""
    for r in board.readings(250):
        if r.seq % 100 == 0:
            stream += emulator.hello("late", 100.0, scales)
        stream += emulator.encode(r)
    d = NativeDecoder()
    out = d.feed(stream[1000:])
    assert isinstance(out[0], DecodeError) and out[0].code == "garbage"
    assert d.stats()["samples_before_hello"] > 0
    after = out[[i for i, o in enumerate(out) if isinstance(o, BoardInfo)][0] + 1 :]
    first = next(s for s in samples(after) if s.accel_g is not None)
    assert max(abs(c) for c in first.accel_g) < 16.0  # counts / 2048, not counts / 8192


def test_calibration_write_is_acknowledged_echoed_and_can_be_read_back():
    emulator = NativeEmulator()
    d = NativeDecoder()
    hard_iron_ut = (12.3, -45.6, 7.8)
    soft_iron_inv = [[1.02, 0.01, 0.0], [0.01, 0.97, -0.02], [0.0, -0.02, 1.01]]
    reply = emulator.on_host_bytes(encode_cal_write("mag", hard_iron_ut, soft_iron_inv, 48.5, token=21))
    ack, echo = d.feed(reply)
    assert ack.kind == "ack" and ack.fields["token"] == 21 and ack.fields["ok"]
    assert echo.kind == "cal_echo" and echo.fields["token"] == 21
    assert cal_echo_matches(echo, hard_iron_ut, soft_iron_inv, 48.5)
    assert not cal_echo_matches(echo, hard_iron_ut, soft_iron_inv, 48.6)
    ack2, echo2 = d.feed(emulator.on_host_bytes(encode_command("GET_CAL", "mag", token=22)))
    assert ack2.fields["op"] == "GET_CAL" and cal_echo_matches(echo2, hard_iron_ut, soft_iron_inv, 48.5)
    _, cleared = d.feed(emulator.on_host_bytes(encode_command("CLEAR_CAL", 0, token=23)))
    assert cleared.fields["offset"] == [0.0, 0.0, 0.0]


def test_emulator_answers_commands_it_cannot_honour_honestly():
    board, emulator, _, _ = _sim(0)
    d = NativeDecoder()
    out = d.feed(emulator.on_host_bytes(encode_command("SET_RATE_HZ", 400, token=1) + encode_command("GET_CAL", 7, token=2)))
    assert [o.fields["status"] for o in out] == ["UNSUPPORTED", "BAD_ARG"]
    out = d.feed(emulator.on_host_bytes(encode_command("SEND_HELLO", token=3)))
    assert isinstance(out[0], BoardInfo) and out[1].fields["ok"]
    d.feed(emulator.on_host_bytes(encode_command("STOP_STREAM")))
    assert emulator.encode(board.step()) == b""
    d.feed(emulator.on_host_bytes(encode_command("START_STREAM")))
    assert samples(d.feed(emulator.encode(board.step())))
