"""Calibrations follow the board (#29 item 4): a recording names its board, its replay loads that board's
calibrations, and a board with none stored is offered a fitting calibration of another board by name."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from studio.calibration import store
from studio.calibration.magnetic import MagCalibration
from studio.calibration.other_board import fitting_calibration
from studio.device import Device
from studio.pipeline import Command, Pipeline, PipelineParams
from studio.recording import RecordingWriter, read_header
from studio.samples import BoardInfo
from studio.simulator.sensors import SensorModelParams
from studio.transports.replay import recorded_board
from studio.transports.sim import SimTransport
from tests.waiting import wait_until

SIM = SensorModelParams()
"""The simulator's default magnetometer errors: hard iron V and soft iron W (raw = W·m + V)."""


def _truth(hard_iron=SIM.hard_iron_ut, soft_iron=SIM.soft_iron) -> MagCalibration:
    """The calibration that undoes the simulator's errors exactly: invW scaled to unit determinant."""
    inv_w = np.linalg.inv(np.array(soft_iron))
    inv_w = inv_w / np.cbrt(np.linalg.det(inv_w))
    return MagCalibration(model=10, hard_iron_ut=tuple(hard_iron), soft_iron_inv=tuple(map(tuple, inv_w)),
                          field_ut=50.0, fit_error_pct=1.0, gaps_pct=10.0, variance_pct=1.0, wobble_pct=1.0,
                          points_used=500, created_utc="2026-12-01T00:00:00Z")


def _record(path, header: dict, seconds: float = 8.0) -> None:
    sim = SimTransport("sim://?seed=7&speed=max")
    writer = RecordingWriter(path, header)
    t = 0.0
    while sim.readings_sent < seconds * 100:
        t += 0.01
        writer.write_data(t, sim.read(4096, 0.01))
    writer.close()


def _pipe(cal_dir) -> Pipeline:
    return Pipeline(PipelineParams(calibration_dir=str(cal_dir)), opener=lambda u, d: Device.open(u, d))


def test_a_recording_names_its_board_and_its_replay_loads_that_boards_calibration(tmp_path):
    cal_dir, rec_dir = tmp_path / "cal", tmp_path / "rec"
    live = Pipeline(PipelineParams(calibration_dir=str(cal_dir), recordings_dir=str(rec_dir)),
                    opener=lambda u, d: Device.open(u, d))
    live.start("sim://?seed=4&profile=tumble")
    try:
        assert wait_until(lambda: live.snapshot().calibration.board_key is not None, 60)
        key = live.snapshot().calibration.board_key
        store.save_magnetic(key, _truth(), cal_dir)  # this board was calibrated before
        live.post(Command("record_start", {"name": "cal"}))
        assert wait_until(lambda: live.snapshot().recording_view is not None, 60)
        start = live.snapshot().samples_total
        assert wait_until(lambda: live.snapshot().samples_total > start + 100, 60)
        live.post(Command("record_stop"))
        assert wait_until(lambda: live.snapshot().recording is None, 60)
    finally:
        live.stop()
    path = next(rec_dir.glob("*.sfr"))
    header = read_header(path)
    assert header["board_key"] == key == "native-SimBoard-tumble-seed4"
    assert header["board_key_source"] == "simulator profile and seed"

    replay = _pipe(cal_dir)
    replay.start(f"replay://{path}?speed=max&hold=1")
    try:
        assert wait_until(lambda: replay.snapshot().calibration.board_key is not None, 60)
        cal = replay.snapshot().calibration
        assert cal.board_key == key and cal.board_key_source == "the recording's board"
        assert cal.magnetic is not None and cal.magnetic.hard_iron_ut == _truth().hard_iron_ut
    finally:
        replay.stop()


def test_an_older_recording_is_named_by_its_simulator_url_and_an_unnamed_one_by_nothing():
    info = BoardInfo(dialect="native", name="SimBoard", board_id=7)
    link = type("L", (), {"kind": "replay", "extra": recorded_board({"device": "sim://?seed=3&profile=still"})})()
    assert info.identity(link).key == "native-SimBoard-still-seed3"
    link.extra = recorded_board({"device": "sim://?seed=3&noise_seed=2"})
    assert info.identity(link).key == "native-SimBoard-tumble-seed3-noise2"
    assert recorded_board({"device": "serial:///dev/ttyUSB0"}) == {} == recorded_board({})
    assert recorded_board({"device": "sim://?seed=x"}) == {}  # a URL the simulator refuses names nothing


def _sphere_readings(n: int, seed: int = 0) -> np.ndarray:
    """Raw readings of a 50 µT field seen in `n` random orientations through the simulator's errors."""
    field = Rotation.random(n, random_state=seed).apply([50.0, 0.0, 0.0])
    rng = np.random.default_rng(seed)
    return field @ np.array(SIM.soft_iron).T + np.array(SIM.hard_iron_ut) + rng.normal(0, 0.1, (n, 3))


def test_the_stored_calibration_that_fits_is_offered_by_name_and_one_that_does_not_is_not(tmp_path):
    raw = _sphere_readings(400)
    store.save_magnetic("bench-board", _truth(), tmp_path)
    store.save_magnetic("other-board", _truth(hard_iron=(-40.0, 10.0, 5.0)), tmp_path)
    offer = fitting_calibration(raw, "new-board", tmp_path)
    assert offer is not None and offer.board_key == "bench-board"
    assert offer.spread_pct < 1.0 < 20.0 < offer.raw_spread_pct and offer.points == 400
    assert "bench-board" in offer.text()
    assert fitting_calibration(raw, "bench-board", tmp_path) is None  # its own is not "another board's"
    assert fitting_calibration(raw[:50], "new-board", tmp_path) is None  # too few readings to judge


def test_a_replayed_board_with_none_stored_is_offered_the_one_that_fits_and_can_use_it(tmp_path):
    path = tmp_path / "old.sfr"
    _record(path, {"device": "serial:///dev/ttyACM0", "dialect": "native"}, seconds=12.0)  # a recording that names no board
    store.save_magnetic("bench-board", _truth(), tmp_path / "cal")
    pipe = _pipe(tmp_path / "cal")
    pipe.start(f"replay://{path}?speed=4&hold=1")
    try:
        assert wait_until(lambda: pipe.snapshot().mag_other_fit is not None, 60)
        snap = pipe.snapshot()
        assert snap.mag_other_fit.board_key == "bench-board" and snap.calibration.magnetic is None
        pipe.post(Command("mag_use_other", {"name": "bench-board"}))
        assert wait_until(lambda: pipe.snapshot().calibration.magnetic is not None, 60)
        assert pipe.snapshot().calibration.magnetic.hard_iron_ut == _truth().hard_iron_ut
        assert pipe.snapshot().mag_other_fit is None
    finally:
        pipe.stop()


def test_studio_record_names_its_board_and_its_replay_loads_that_boards_calibration(tmp_path, capsys):
    """Issue 29, item 4: `studio record` wrote no board key, the page's recording did. It starts before the
    board has said who it is, so it names the board in a mark once the pipeline knows it."""
    from studio.analysis.provenance import read_provenance
    from studio.recording import DATA, MARK, iter_records
    from tests.test_faults_cli import run

    out = tmp_path / "cli.sfr"
    # a replay of a replay: the recorded board's key is not one its sim:// URL could give
    source = tmp_path / "source.sfr"
    _record(source, {"device": "serial:///dev/ttyACM0", "dialect": "native", "board_key": "bench-7",
                     "board_key_source": "board id"}, seconds=2.0)
    code, _, err = run(capsys, "record", f"replay://{source}?speed=max&hold=1", "-o", out, "--duration", "2")
    assert code == 0, err
    records = list(iter_records(out))
    named = [r.json() for r in records if r.kind == MARK and "board_key" in r.json()]
    assert named == [{"board_key": "bench-7", "board_key_source": "the recording's board"}], named
    data = b"".join(r.payload for r in records if r.kind == DATA)
    assert data == b"".join(r.payload for r in iter_records(source) if r.kind == DATA)  # every byte, from the first
    assert all("bench-7" not in m.text for m in read_provenance(out).markers)  # it names the board, marks nothing

    store.save_magnetic("bench-7", _truth(), tmp_path / "cal")
    replay = _pipe(tmp_path / "cal")
    replay.start(f"replay://{out}?speed=max&hold=1")
    try:
        assert wait_until(lambda: replay.snapshot().calibration.magnetic is not None, 60)
        cal = replay.snapshot().calibration
        assert cal.board_key == "bench-7" and cal.magnetic.hard_iron_ut == _truth().hard_iron_ut
    finally:
        replay.stop()
