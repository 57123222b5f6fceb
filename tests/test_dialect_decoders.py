"""Emulator → decoder round trips in-process (NXP, MotionCal/Adafruit, auto-detection) and command handling."""

from __future__ import annotations

import importlib.util
import json
import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_protocol import motioncal as mc
from firmware_protocol import nxp
from firmware_protocol.errors import DecodeError
from studio.dialects import make_decoder
from studio.dialects.auto import AutoDecoder
from studio.dialects.motioncal import MotionCalDecoder
from studio.dialects.nxp import NxpDecoder
from studio.samples import BoardInfo, Event, Sample
from studio.simulator import BoardParams, SimBoard
from studio.simulator.emulate_motioncal import MotionCalBoardParams, MotionCalEmulator
from studio.simulator.emulate_nxp import NxpBoardParams, NxpEmulator


@pytest.fixture(scope="module")
def readings():
    return SimBoard(BoardParams(rate_hz=100, seed=5)).readings(1100)


def run_nxp(readings, params=NxpBoardParams(), commands: dict[int, bytes] | None = None, chunk=97, rate_hz=100.0,
            **dec):
    """Streams `readings` through an NxpEmulator (sending `commands` before reading index k) into a decoder."""
    emu = NxpEmulator(params)
    emu.hello("sim", rate_hz)
    dec_ = NxpDecoder(**dec)
    items: list = []
    wire = bytearray()
    for i, r in enumerate(readings):
        if commands and i in commands:
            emu.on_host_bytes(commands[i])
        wire += emu.encode(r)
        while len(wire) >= chunk:
            items += dec_.feed(bytes(wire[:chunk]))
            del wire[:chunk]
    items += dec_.feed(bytes(wire))
    return emu, dec_, items


def kinds(items, kind):
    return [i for i in items if i.to_json()["kind"] == kind]


def by_t_us(readings):
    return {r.t_us: r for r in readings}


# ------------------------------------------------------------------------------------------------
# NXP


def test_nxp_round_trip_samples(readings):
    _, dec, items = run_nxp(readings, board_axes=True)
    samples = [i for i in items if isinstance(i, Sample)]
    assert dec.stats()["errors"] == 0 and dec.stats()["bytes"] > 0
    assert 430 <= len(samples) <= 450  # 1100 readings at 100 Hz, throttled to 40 Hz
    t0 = readings[0].t_us
    lookup = by_t_us(readings)
    for s in samples[:40]:  # the first hard-iron fit comes after 40 packets
        r = lookup[t0 + round(s.t_s * 1e6)]  # t_s is the unwrapped µs timestamp since the first packet
        assert s.accel_g == pytest.approx(r.accel_g, abs=0.5 / 8192 + 1e-12)
        assert s.gyro_dps == pytest.approx(r.gyro_dps, abs=0.025 + 1e-12)
        assert s.mag_ut == pytest.approx(r.mag_ut, abs=0.05 + 1e-9)  # before the first fit V = 0, invW = I
    seqs = [s.seq for s in samples]
    assert all(0 <= q <= 255 for q in seqs) and len(set(seqs)) > 200
    assert dec.stats()["seq_gaps"] == 0


def test_nxp_literal_axes_are_the_ned_device_axes(readings):
    _, _, literal = run_nxp(readings[:40])
    _, _, board = run_nxp(readings[:40], board_axes=True)
    a = [i for i in literal if isinstance(i, Sample)][5]
    b = [i for i in board if isinstance(i, Sample)][5]
    assert a.accel_g == (-b.accel_g[1], -b.accel_g[0], b.accel_g[2])
    assert a.mag_ut == (b.mag_ut[1], b.mag_ut[0], -b.mag_ut[2])


def test_nxp_board_info_and_event_kinds(readings):
    _, dec, items = run_nxp(readings)
    infos = [i for i in items if isinstance(i, BoardInfo)]
    last = infos[-1].to_json()
    assert last["name"] == "FRDM-K64F" and last["board_id"] == 5 and last["shield_id"] == 2
    assert last["firmware_build"] == 720 and last["frame"] == "NED" and last["algorithm"] == "Q9"
    assert len(infos) <= 3  # only when something changes
    for kind in ("debug", "angular_rate", "angles", "altitude", "kalman", "accel_cal", "mag_buffer", "mag_cal"):
        assert kinds(items, kind), kind
    for item in items:
        json.dumps(item.to_json())
    alt = kinds(items, "altitude")[0].to_json()
    p0 = readings[0].pressure_pa  # the first packet carries the first reading
    assert alt["altitude_m"] == pytest.approx(44330.77 * (1 - (p0 / 101326) ** 0.1902632), abs=0.0006)
    assert alt["temperature_c"] == readings[0].temperature_c
    assert kinds(items, "accel_cal")[0].to_json()["location"] == 12


def test_nxp_mag_cal_and_buffer(readings):
    emu, dec, items = run_nxp(readings)
    cals = [i.to_json() for i in kinds(items, "mag_cal")]
    assert len(cals) == 2  # IDs 0..3 at the start, then again after the 402-packet cycle
    second = cals[1]
    # 11 s of slow tumbling covers part of the sphere only, so compare with a fit of all the data
    pts = np.array([r.mag_ut for r in readings])
    sol, *_ = np.linalg.lstsq(np.column_stack((2 * pts, np.ones(len(pts)))), (pts * pts).sum(1), rcond=None)
    assert second["hard_iron_ut"] == pytest.approx(sol[:3], abs=3.0)
    assert 20 < second["field_ut"] < 80
    assert len(second["soft_iron_inv"]) == 3 and all(len(r) == 3 for r in second["soft_iron_inv"])
    assert second["fit_error_pct"] < 10 and not second["fit_error_saturated"]
    counts = {r.mag_counts for r in readings}
    valid = [b.to_json() for b in kinds(items, "mag_buffer") if b.to_json()["valid"]]
    assert valid and all(tuple(b["counts"]) in counts for b in valid)
    assert all(b["mag_ut"] == [c / 10 for c in b["counts"]] for b in valid)


def test_nxp_algorithm_switch_and_packet_switches(readings):
    commands = {100: nxp.command_bytes("Q6MA") + nxp.command_bytes("VG-") + nxp.command_bytes("DB-"),
                200: nxp.command_bytes("RPC-") + nxp.command_bytes("ALT-"),
                300: nxp.on_connect_bytes()}
    emu, _, items = run_nxp(readings[:400], commands=commands)
    assert emu.commands_seen == ["Q6MA", "VG-", "DB-", "RPC-", "ALT-", *nxp.ON_CONNECT]

    def window(lo_s, hi_s):
        return [i for i in items if i.to_json().get("t_s") is not None and lo_s <= i.to_json()["t_s"] < hi_s]

    early, mid, late, after = window(0.1, 0.9), window(1.1, 1.9), window(2.1, 2.9), window(3.1, 3.9)
    assert {"debug", "angular_rate", "angles", "altitude", "kalman"} <= {i.to_json()["kind"] for i in early}
    mid_kinds = {i.to_json()["kind"] for i in mid}
    assert "kalman" not in mid_kinds and "angular_rate" not in mid_kinds and "debug" not in mid_kinds
    assert "angles" in mid_kinds and "altitude" in mid_kinds
    late_kinds = {i.to_json()["kind"] for i in late}
    assert "angles" not in late_kinds and "altitude" not in late_kinds and "sample" in late_kinds
    assert {"debug", "angular_rate", "angles", "altitude"} <= {i.to_json()["kind"] for i in after}
    algos = [i.to_json()["algorithm"] for i in items if isinstance(i, BoardInfo)]
    assert algos[0] == "Q9" and "Q6MA" in algos
    # RST (in the on-connect sequence) re-initialises: a new type-8 reset report, an emptied buffer
    resets = [e.to_json() for e in kinds(items, "accel_cal")]
    assert [r["location"] for r in resets] == [12, 12] and emu.resets == 1


def test_nxp_board_fusion_travels_as_quat(readings):
    from studio.fusion import make_estimator

    est = make_estimator("ecompass", "NED")
    _, _, items = run_nxp(readings[:60], params=NxpBoardParams(algorithm="Q6MA"))
    s = [i for i in items if isinstance(i, Sample)][3]
    assert s.quat_wxyz is not None and math.isclose(sum(c * c for c in s.quat_wxyz), 1.0, rel_tol=1e-12)
    t_us = readings[0].t_us + round(s.t_s * 1e6)
    k = next(i for i, r in enumerate(readings) if r.t_us == t_us)
    assert k > 3  # the 40 Hz throttle skipped readings
    o = None
    for x in readings[:k + 1]:
        o = est.update(Sample(t_s=x.t_s, accel_g=x.accel_g, gyro_dps=x.gyro_dps, mag_ut=x.mag_ut))
    assert s.quat_wxyz == pytest.approx(o.quat_wxyz, abs=2e-4)  # the board's own estimate, to int16 precision


def test_nxp_throttle_and_pa_capture():
    fast = SimBoard(BoardParams(rate_hz=200, seed=2, profile="still")).readings(800)
    emu, _, items = run_nxp(fast, commands={10: nxp.command_bytes("PA03")}, rate_hz=200.0)
    samples = [i for i in items if isinstance(i, Sample)]
    assert abs(len(samples) - 160) <= 1  # 4 s at ≤ 40 packets/s
    caps = [e.to_json() for e in kinds(items, "accel_cal") if e.to_json()["location"] == 3]
    assert len(caps) == 1 and caps[0]["measured"]
    mean_g = [sum(r.accel_g[k] for r in fast[10:411]) / 401 for k in range(3)]
    want = nxp.device_from_board("NED", mean_g, (0, 0, 0), (0, 0, 0))[0]
    assert caps[0]["stored_g"] == pytest.approx(want, abs=2e-3)
    slow = SimBoard(BoardParams(rate_hz=25, seed=2)).readings(50)
    _, _, items = run_nxp(slow, rate_hz=25.0)
    assert len([i for i in items if isinstance(i, Sample)]) == 50


def test_nxp_v422_stream_decodes_with_its_own_layouts():
    wire = (nxp.encode_main(0, 1000, (0, 0, 8192), (100, 0, -400), (20, 0, 0), (30000, 0, 0, 0), 0x18, 5)
            + nxp.encode_debug(1, 422, 7)
            + b"".join(nxp.encode_mag_v4(2 + i, 50, 123, i, v) for i, v in
                       enumerate([(0, 487, 652), (105, -230, 312), (1010, 990, 1000), (12, -3, 4)]))
            + nxp.encode_kalman_v4(6, [1, 2, 3, 1000, 0, -1000, 10, 20, 30]))
    dec = NxpDecoder()
    items = dec.feed(wire)
    info = [i for i in items if isinstance(i, BoardInfo)][-1]
    assert info.firmware_build == 422 and info.extra["generation"] == "V4.22"
    assert info.shield_id is None and info.name == "FRDM-K64F" and info.frame == "Android"
    [cal] = [i.to_json() for i in kinds(items, "mag_cal")]
    assert cal["field_ut"] == 48.7 and cal["inclination_deg"] == 65.2 and cal["fit_error_pct"] == 12.3
    assert cal["hard_iron_ut"] == [10.5, -23.0, 31.2]
    assert cal["soft_iron_inv"] == [[1.01, 0.012, -0.003], [0.012, 0.99, 0.004], [-0.003, 0.004, 1.0]]
    [k] = [i.to_json() for i in kinds(items, "kalman")]
    assert k["layout"] == "V4.22" and k["gyro_offset_dps"] == [1.0, 0.0, -1.0]
    assert dec.stats()["generation"] == "V4.22"


def test_nxp_decoder_counts_errors_and_flushes_truncation():
    dec = NxpDecoder()
    good = nxp.encode_debug(1, 720, 0)
    out = dec.feed(good + b"\x7e\x09\x01\x7e" + good + b"\x7e\x01\x02")
    assert sum(isinstance(i, DecodeError) for i in out) == 1
    assert dec.stats()["messages"] == 2 and dec.stats()["errors"] == 1
    [trunc] = dec.flush()
    assert trunc.code == "truncated" and dec.stats()["errors"] == 2


# ------------------------------------------------------------------------------------------------
# MotionCal / Adafruit


def run_mc(readings, firmware="nxpmotionsense", chunk=61, **dec):
    emu = MotionCalEmulator(MotionCalBoardParams(firmware=firmware))
    wire = b"".join(emu.encode(r) for r in readings)
    d = MotionCalDecoder(**dec)
    items = []
    for i in range(0, len(wire), chunk):
        items += d.feed(wire[i:i + chunk])
    return emu, d, items, wire


def test_motioncal_round_trip_raw(readings):
    _, dec, items, _ = run_mc(readings[:300], rate_hz=100.0)
    samples = [i for i in items if isinstance(i, Sample)]
    assert len(samples) == 300 and dec.stats()["errors"] == 0
    for s, r in zip(samples, readings):
        assert s.accel_g == r.accel_g and s.gyro_dps == r.gyro_dps and s.mag_ut == r.mag_ut  # same scales: exact
    assert [s.t_s for s in samples[:3]] == [0.0, 0.01, 0.02] and samples[0].seq is None
    _, _, untimed, _ = run_mc(readings[:5])
    assert all(i.t_s is None for i in untimed if isinstance(i, Sample))


def test_motioncal_periodic_echo_cadence(readings):
    _, _, items, wire = run_mc(readings[:300])
    lines = wire.split(b"\r\n")
    cal1 = [n for n, line in enumerate(lines) if line.startswith(b"Cal1:")]
    cal2 = [n for n, line in enumerate(lines) if line.startswith(b"Cal2:")]
    assert len(cal1) == 3 and len(cal2) == 3  # Cal1 at line 50, Cal2 at line 100 of every 100 lines
    echoes = [e.to_json() for e in kinds(items, "cal_echo")]
    assert echoes[0] == {"kind": "cal_echo", "t_s": None, "line": "Cal1", "values": [0.0] * 9 + [50.0]}
    assert echoes[1]["values"] == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]


@pytest.mark.parametrize("firmware", ["nxpmotionsense", "adafruit"])
def test_motioncal_calibration_written_and_confirmed(readings, firmware):
    emu = MotionCalEmulator(MotionCalBoardParams(firmware=firmware))
    dec = MotionCalDecoder()
    w = [[1.0213, 0.0121, -0.0052], [0.0121, 0.9811, 0.0033], [-0.0052, 0.0033, 0.9987]]
    sent = mc.round_like_echo(mc.make_calibration_packet((18.123, -27.456, 44.789), w, 49.321,
                                                         gyro_offset_dps=(0.5, 0, 0), firmware=firmware))
    dec.feed(emu.encode(readings[0]))
    assert emu.on_host_bytes(b"junk" + mc.encode_calibration_packet(sent)) == b""
    dec.expect(sent)
    items = dec.feed(emu.encode(readings[1]))
    echoes = [e.to_json() for e in kinds(items, "cal_echo")]
    assert [e["line"] for e in echoes] == ["Cal1", "Cal2"] and all(e["matches"] for e in echoes)
    [ok] = kinds(items, "cal_confirmed")
    assert ok.to_json()["hard_iron_ut"] == pytest.approx([18.123, -27.456, 44.789], abs=1e-5)
    assert dec.stats()["calibration_confirmed"]
    expected_gyro = 0.5 if firmware == "nxpmotionsense" else round(math.radians(0.5), 3)
    assert echoes[0]["values"][3] == pytest.approx(expected_gyro, abs=1e-6)
    assert emu.calibration.soft_iron_inv[0][1] == pytest.approx(0.0121, abs=1e-7)
    # a different calibration on the board does not confirm
    dec.expect(mc.make_calibration_packet((1.0, 2.0, 3.0), w, 50.0))
    items = dec.feed(emu.encode(readings[2]) * 0 + mc.format_cal1(sent.cal1_values()))
    assert kinds(items, "cal_echo")[0].to_json()["matches"] is False and not dec.confirmed


def test_adafruit_uni_lines_and_the_uni_rule(readings):
    _, _, items, wire = run_mc(readings[:20], firmware="adafruit")
    unis = kinds(items, "uni")
    samples = [i for i in items if isinstance(i, Sample)]
    assert len(unis) == 20 and len(samples) == 20
    u = unis[3].to_json()
    assert set(u) == {"kind", "t_s", "seq", "accel_g", "gyro_dps", "mag_ut", "pressure_pa", "temperature_c",
                      "quat_wxyz"}
    assert u["accel_g"] == pytest.approx(readings[3].accel_g, abs=0.006 / 9.8)  # printed with 2 decimals
    assert u["gyro_dps"] == pytest.approx(readings[3].gyro_dps, abs=math.degrees(0.00005) + 1e-9)
    # Adafruit's Raw: uses 9.8 m/s² per g and truncation: within 0.1 % + 1 count of the truth
    assert samples[3].accel_g == pytest.approx(readings[3].accel_g, rel=1e-3, abs=1.5 / 8192)
    # the device layer's rule: Uni: lines are samples only when the stream has no Raw: lines
    with_raw = MotionCalDecoder(uni_samples=True)
    assert len([i for i in with_raw.feed(wire) if isinstance(i, Sample)]) == 20
    uni_only = b"\r\n".join(line for line in wire.split(b"\r\n") if not line.startswith(b"Raw:"))
    d = MotionCalDecoder(uni_samples=True, rate_hz=50.0)
    got = [i for i in d.feed(uni_only) + d.flush() if isinstance(i, Sample)]
    assert len(got) == 20 and got[1].t_s == 0.02
    assert got[3].mag_ut == pytest.approx(readings[3].mag_ut, abs=0.006)


def test_motioncal_adafruit_ahrs_lines():
    d = MotionCalDecoder()
    items = d.feed(b"Orientation: 90.00, -5.50, 2.25\r\nQuaternion: 2.0, 0.0, 0.0, 0.0\r\n"
                   b"Calibration: 3, 3, 2, 1\r\nhello\r\nQuaternion: 0, 0, 0, 0\r\n")
    j = [i.to_json() for i in items]
    assert j[0] == {"kind": "angles", "t_s": None, "roll_deg": 2.25, "pitch_deg": -5.5, "compass_deg": 90.0}
    assert j[1]["kind"] == "sample" and j[1]["quat_wxyz"] == [1.0, 0.0, 0.0, 0.0] and j[1]["accel_g"] is None
    assert j[2] == {"kind": "calibration_status", "t_s": None, "system": 3, "gyro": 3, "accel": 2, "mag": 1}
    assert j[3] == {"kind": "log", "t_s": None, "text": "hello"}
    assert j[4]["kind"] == "error" and d.stats()["errors"] == 1


# ------------------------------------------------------------------------------------------------
# Auto-detection in front of the decoders


def test_auto_decoder_matches_the_direct_decoder(readings):
    _, _, direct, _ = run_mc(readings[:200])
    wire = run_mc(readings[:200])[3]
    auto = AutoDecoder()
    items = []
    for i in range(0, len(wire), 100):
        items += auto.feed(wire[i:i + 100], host_t_s=i / 1e4)
    items += auto.flush()
    assert [i.to_json() for i in items] == [i.to_json() for i in direct]
    assert auto.chosen.dialect == "motioncal" and auto.stats()["dialect"] == "motioncal"
    assert auto.stats()["bytes"] == len(wire) and auto.stats()["messages"] == 200 + 4


def test_auto_decoder_nxp_and_options(readings):
    emu = NxpEmulator()
    wire = b"".join(emu.encode(r) for r in readings[:100])
    auto = AutoDecoder(rate_hz=100.0, board_axes=True)  # each decoder gets only the options it accepts
    items = auto.feed(wire) + auto.flush()
    direct = NxpDecoder(board_axes=True).feed(wire)
    assert [i.to_json() for i in items] == [i.to_json() for i in direct]
    assert auto.stats()["dialect"] == "nxp" and auto.stats()["errors"] == 0


def test_auto_decoder_noise_then_a_board(readings):
    rng = random.Random(4)
    noise = bytes(rng.randrange(256) for _ in range(2100))
    wire = run_mc(readings[:100])[3]
    auto = AutoDecoder()
    items = auto.feed(noise) + auto.feed(wire) + auto.flush()
    errors = [i for i in items if isinstance(i, DecodeError)]
    assert errors[0].code == "undetected" and auto.stats()["undetected_windows"] == 1
    assert auto.chosen.dialect == "motioncal"
    assert len([i for i in items if isinstance(i, Sample)]) >= 95
    assert auto.stats()["errors"] >= 1


def test_auto_decoder_native_choice():
    import binascii

    body = bytes((0x10,)) + bytes(range(1, 30))
    body += binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "little")
    frame = bytes((len(body) + 1,)) + body + b"\x00"  # no zero inside: one COBS block
    auto = AutoDecoder()
    items = auto.feed(frame * 40) + auto.flush()
    assert auto.chosen.dialect == "native"
    if importlib.util.find_spec("studio.dialects.native") is None:
        assert [i.code for i in items] == ["unsupported"] and "native" in items[0].detail
    else:
        assert auto.delegate is not None and auto.delegate.dialect == "native"


def test_make_decoder_builds_these_dialects():
    assert isinstance(make_decoder("nxp"), NxpDecoder)
    assert isinstance(make_decoder("motioncal", rate_hz=50.0), MotionCalDecoder)


@settings(max_examples=80, deadline=None)
@given(st.binary(max_size=2500), st.sampled_from(["nxp", "motioncal", "auto"]), st.integers(1, 300))
def test_fuzz_decoders_never_raise(data, which, chunk):
    dec = AutoDecoder() if which == "auto" else make_decoder(which)
    out = []
    for i in range(0, len(data), chunk):
        out += dec.feed(data[i:i + chunk])
    out += dec.flush()
    stats = dec.stats()
    assert stats["bytes"] == len(data)
    assert stats["errors"] == sum(isinstance(i, DecodeError) for i in out)
    for item in out:
        assert isinstance(item, (Sample, BoardInfo, Event, DecodeError))
        json.dumps(item.to_json())
