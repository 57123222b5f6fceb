"""Replaying a recording: the same decoded samples as live, and play/pause/speed/seek through the pipeline."""

from __future__ import annotations

import time

import pytest

from studio.device import Device, decode_file
from studio.pipeline import Command, Pipeline
from studio.recording import RecordingWriter
from studio.samples import Sample
from studio.transports.sim import SimTransport
from tests.waiting import wait_until


def _record(path, seconds=6.0, dialect="native"):
    sim = SimTransport(f"sim://?seed=7&dialect={dialect}&speed=max")
    writer = RecordingWriter(path, {"device": "sim://", "dialect": dialect})
    live = []
    from studio.device import decoder_for

    decoder = decoder_for(dialect)
    t = 0.0
    while sim.readings_sent < seconds * 100:
        chunk = sim.read(4096, 0.01)
        t += 0.01
        writer.write_data(t, chunk)
        live += [i for i in decoder.feed(chunk, t) if isinstance(i, Sample)]
    writer.close()
    return live


def _wait(predicate, timeout_s: float = 15.0) -> bool:
    return wait_until(predicate, timeout_s)


@pytest.mark.parametrize("dialect", ["native", "nxp", "motioncal"])
def test_replay_decodes_exactly_what_the_live_run_decoded(tmp_path, dialect):
    path = tmp_path / "s.sfr"
    live = _record(path, 3.0, dialect)
    replayed = [i for i in decode_file(path, dialect) if isinstance(i, Sample)]
    strip = lambda s: (s.t_s, s.seq, s.accel_g, s.gyro_dps, s.mag_ut, s.quat_wxyz)  # noqa: E731
    assert len(replayed) == len(live) > 50
    assert [strip(s) for s in replayed] == [strip(s) for s in live]

    through_transport = []
    device = Device.open(f"replay://{path}?speed=max", dialect)
    try:
        while True:
            through_transport += [i for i in device.poll(0.01) if isinstance(i, Sample)]
    except Exception:
        pass
    assert [strip(s) for s in through_transport] == [strip(s) for s in live]


def test_pause_speed_and_seek_drive_the_replay(tmp_path):
    path = tmp_path / "s.sfr"
    _record(path, 6.0)
    pipe = Pipeline(opener=lambda u, d: Device.open(u, d))
    pipe.start(f"replay://{path}?speed=1&hold=1")
    try:
        assert _wait(lambda: (pipe.snapshot().replay or {}).get("position_s", 0) > 0.5)
        pipe.post(Command("replay_pause"))
        assert _wait(lambda: pipe.snapshot().replay["paused"])
        held = pipe.snapshot().samples_total
        time.sleep(0.5)
        assert pipe.snapshot().samples_total - held < 10  # nothing more while paused
        pipe.post(Command("replay_seek", {"fraction": 0.9}))
        pipe.post(Command("replay_speed", {"speed": "max"}))
        pipe.post(Command("replay_play"))
        assert _wait(lambda: pipe.snapshot().replay["paused"] and pipe.snapshot().replay["fraction"] >= 0.99)
        pipe.post(Command("replay_seek", {"fraction": 2.0}))
        assert _wait(lambda: "between 0 and 1" in (pipe.snapshot().last_error or ""))
        pipe.post(Command("replay_seek", {"fraction": 0.0}))
        pipe.post(Command("replay_play"))
        assert _wait(lambda: pipe.snapshot().samples_total > held + 300)
    finally:
        pipe.stop()


def test_replay_commands_on_a_live_board_are_refused():
    pipe = Pipeline(opener=lambda u, d: Device.open(u, d))
    pipe.start("sim://?seed=1")
    try:
        assert _wait(lambda: pipe.snapshot().samples_total > 0)
        pipe.post(Command("replay_pause"))
        assert _wait(lambda: "not a recording" in (pipe.snapshot().last_error or ""))
        assert pipe.snapshot().replay is None
    finally:
        pipe.stop()
