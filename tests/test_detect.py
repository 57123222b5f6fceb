"""Dialect detection on each dialect (from the simulator's emulators and hand-built native frames) and on noise."""

from __future__ import annotations

import binascii
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_protocol import detect
from firmware_protocol.native.codec import frame_from_payload
from studio.simulator import BoardParams, SimBoard
from studio.simulator.emulate_motioncal import MotionCalBoardParams, MotionCalEmulator
from studio.simulator.emulate_nxp import NxpEmulator


def cobs(data: bytes) -> bytes:
    out, block = bytearray(), bytearray()
    for b in data:
        if b == 0:
            out += bytes((len(block) + 1,)) + block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:
                out += b"\xff" + block
                block.clear()
    out += bytes((len(block) + 1,)) + block
    return bytes(out)


def native_stream(n: int, seed: int = 0) -> bytes:
    rng = random.Random(seed)
    frames = []
    for i in range(n):
        body = bytes((0x10,)) + i.to_bytes(2, "little") + bytes(rng.randrange(256) for _ in range(24))
        crc = binascii.crc_hqx(body, 0xFFFF)
        frames.append(cobs(body + crc.to_bytes(2, "little")) + b"\x00")
    return b"".join(frames)


@pytest.fixture(scope="module")
def readings():
    return SimBoard(BoardParams(rate_hz=100, seed=3)).readings(400)


def nxp_stream(readings) -> bytes:
    e = NxpEmulator()
    e.hello("sim", 100.0)
    return b"".join(e.encode(r) for r in readings)


def mc_stream(readings, firmware="nxpmotionsense") -> bytes:
    e = MotionCalEmulator(MotionCalBoardParams(firmware=firmware))
    return b"".join(e.encode(r) for r in readings)


def test_detects_nxp(readings):
    d = detect.detect(nxp_stream(readings))
    assert d.dialect == "nxp" and d.confidence > 0.9
    assert "nxp" in d.reason


@pytest.mark.parametrize("firmware", ["nxpmotionsense", "adafruit"])
def test_detects_motioncal(readings, firmware):
    d = detect.detect(mc_stream(readings, firmware))
    assert d.dialect == "motioncal" and d.confidence > 0.9


def test_detects_native():
    d = detect.detect(native_stream(100))
    assert d.dialect == "native" and d.confidence > 0.9


def test_native_frames_from_the_native_codec_are_recognised():
    frame = frame_from_payload(0x10, bytes(range(20)))
    assert detect.native_frame_ok(frame[:-1])
    assert detect.detect(frame * 20).dialect == "native"


@pytest.mark.parametrize("seed", range(5))
def test_binary_noise_is_nothing(seed):
    rng = random.Random(seed)
    d = detect.detect(bytes(rng.randrange(256) for _ in range(2048)))
    assert d.dialect is None and d.confidence == 0.0


def test_text_noise_is_nothing():
    rng = random.Random(1)
    words = ["hello", "sensor", "ok", "value=3", "12,13", "Rawr", "x:1"]
    text = "\r\n".join(" ".join(rng.choice(words) for _ in range(5)) for _ in range(100)).encode()
    assert detect.detect(text).dialect is None


@pytest.mark.parametrize("which", ["nxp", "motioncal", "native"])
@pytest.mark.parametrize("start", [0, 7, 33])
def test_incremental_decides_within_2kb_even_mid_stream(readings, which, start):
    data = {"nxp": nxp_stream, "motioncal": mc_stream}.get(which, lambda r: native_stream(200))(readings)[start:]
    det = detect.Detector()
    decision, fed = None, 0
    for i in range(0, len(data), 50):
        decision = det.feed(data[i:i + 50])
        fed = i + 50
        if decision is not None:
            break
    assert decision is not None and decision.dialect == which
    assert fed <= 2048
    assert fed < 1024  # clear streams are decided early
    assert det.feed(b"more") is decision  # sticky


def test_decides_on_time_for_a_slow_stream(readings):
    det = detect.Detector()
    line = mc_stream(readings[:1])
    assert det.feed(line, now_s=0.0) is None
    d = det.feed(line, now_s=1.2)
    assert d is not None and d.dialect == "motioncal" and d.confidence < 0.9  # two lines: a weaker guess


def test_noise_decides_at_the_byte_limit():
    rng = random.Random(9)
    det = detect.Detector()
    out = [det.feed(bytes(rng.randrange(256) for _ in range(256))) for _ in range(8)]
    assert out[:7] == [None] * 7 and out[7] is not None and out[7].dialect is None


def test_finish_decides_on_a_short_file(readings):
    det = detect.Detector()
    assert det.feed(nxp_stream(readings)[:60]) is None
    assert det.finish().dialect == "nxp"


@settings(max_examples=60, deadline=None)
@given(st.binary(min_size=0, max_size=3000))
def test_fuzz_detect_never_raises(data):
    d = detect.detect(data)
    assert d.dialect in (None, *detect.DIALECTS) and 0.0 <= d.confidence <= 1.0
