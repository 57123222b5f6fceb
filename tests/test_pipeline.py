"""The pipeline's reader thread: samples to snapshots, commands, listeners, and lost links."""

import time

import pytest

from firmware_protocol.errors import DecodeError
from studio.pipeline import CHART_COLUMNS, Command, Listener, Pipeline, PipelineParams
from studio.samples import BoardInfo, Sample
from studio.transports.base import TransportClosed, TransportError, TransportInfo
from tests.waiting import wait_until


class ScriptedDevice:
    """A device whose poll() plays a script of item lists; raises TransportClosed at the end."""

    def __init__(self, batches, close_at_end=True):
        self.batches = list(batches)
        self.close_at_end = close_at_end
        self.taps = []
        self.written = []
        self.closed = False
        self.transport = type("T", (), {"info": TransportInfo("test://", "test")})()

    dialect = "test"

    def poll(self, timeout_s=0.05, max_bytes=65536):
        if self.batches:
            batch = self.batches.pop(0)
            for tap in self.taps:
                tap(time.monotonic(), b"raw")
            return batch
        if self.close_at_end:
            raise TransportClosed("unplugged")
        time.sleep(timeout_s)
        return []

    def write(self, data):
        self.written.append(data)

    def stats(self):
        return {"bytes": 3, "messages": 1, "errors": 0}

    def close(self):
        self.closed = True


def _samples(n, t0=0.0):
    return [Sample(t0 + i * 0.01, accel_g=(0.0, 0.0, 1.0), mag_ut=(0.0, 20.0, -40.0), host_t_s=time.monotonic())
            for i in range(n)]


def _wait(predicate, timeout_s: float = 60.0) -> bool:
    return wait_until(predicate, timeout_s)


def test_samples_reach_the_snapshot_with_orientation_and_chart():
    device = ScriptedDevice([[BoardInfo("test", name="B1", rate_hz=100.0)], _samples(50)], close_at_end=False)
    pipe = Pipeline(opener=lambda url, dialect: device)
    pipe.start("test://")
    try:
        assert _wait(lambda: pipe.snapshot().samples_total == 50)
        snap = pipe.snapshot()
        assert snap.board.name == "B1"
        assert snap.status.startswith("streaming")
        o = snap.orientations["ecompass"]
        assert o.yaw_deg == pytest.approx(0.0, abs=1e-6)
        assert snap.chart.shape == (50, len(CHART_COLUMNS))
        assert not snap.chart.flags.writeable
        assert snap.rate_hz == pytest.approx(100.0, rel=0.01)
        assert snap.mag_raw_ut.shape == (50, 3)
    finally:
        pipe.stop()


def test_listeners_see_raw_chunks_samples_and_events():
    seen = {"raw": 0, "samples": 0, "events": []}

    class Recorder(Listener):
        def on_raw(self, host_t_s, chunk):
            seen["raw"] += len(chunk)

        def on_sample(self, sample, orientations):
            seen["samples"] += 1

        def on_event(self, item):
            seen["events"].append(item)

    err = DecodeError("crc", "bad CRC")
    device = ScriptedDevice([_samples(5), [err]], close_at_end=False)
    pipe = Pipeline(opener=lambda url, dialect: device)
    pipe.subscribe(Recorder())
    pipe.start("test://")
    try:
        assert _wait(lambda: seen["samples"] == 5 and seen["events"])
        assert seen["raw"] == 6
        assert pipe.snapshot().errors_total == 1
        assert pipe.snapshot().last_error == "bad CRC"
    finally:
        pipe.stop()


def test_commands_change_algorithm_and_frame_and_bad_ones_are_rejected():
    device = ScriptedDevice([_samples(5)], close_at_end=False)
    pipe = Pipeline(opener=lambda url, dialect: device)
    pipe.start("test://")
    try:
        pipe.post(Command("select_frame", {"frame": "nonsense"}))
        assert _wait(lambda: (pipe.snapshot().last_error or "").startswith("select_frame"))
        pipe.post(Command("write", {"data": b"RST "}))
        assert _wait(lambda: device.written == [b"RST "])
        pipe.post(Command("no_such_command"))
        assert _wait(lambda: "unknown command" in (pipe.snapshot().last_error or ""))
    finally:
        pipe.stop()


def test_a_lost_link_is_reopened_and_streaming_resumes():
    devices = [ScriptedDevice([_samples(10)]), ScriptedDevice([_samples(10, t0=5.0)], close_at_end=False)]
    opened = []

    def opener(url, dialect):
        opened.append(url)
        if len(opened) == 2:
            raise TransportError("port busy")  # the first retry fails, the next succeeds
        return devices.pop(0)

    pipe = Pipeline(PipelineParams(reconnect_initial_s=0.01), opener=opener)
    pipe.start("test://")
    try:
        assert _wait(lambda: pipe.snapshot().samples_total == 20)
        assert len(opened) == 3
    finally:
        pipe.stop()


def test_a_device_that_cannot_open_reports_why_in_the_status():
    def opener(url, dialect):
        raise TransportError("permission denied: add yourself to the dialout group")

    pipe = Pipeline(PipelineParams(reconnect_initial_s=0.01, reconnect_max_s=0.02), opener=opener)
    pipe.start("serial:///dev/ttyNOPE")
    try:
        assert _wait(lambda: "permission denied" in pipe.snapshot().status)
    finally:
        pipe.stop()


def test_live_magnetic_calibration_runs_on_the_reader_thread_and_is_applied(tmp_path):
    from studio.device import Device

    pipe = Pipeline(PipelineParams(calibration_dir=str(tmp_path)), opener=lambda url, d: Device.open(url, d))
    pipe.start("sim://?profile=tumble&seed=8&speed=20")
    try:
        assert _wait(lambda: pipe.snapshot().board is not None, 60)
        pipe.post(Command("mag_start"))
        assert _wait(lambda: (pipe.snapshot().calibration.progress.model or 0) >= 10, 60), pipe.snapshot().calibration
        snap = pipe.snapshot()
        truth = (22.0, -31.0, 45.0)  # the tumble profile's hard iron
        assert max(abs(a - b) for a, b in zip(snap.calibration.magnetic.hard_iron_ut, truth)) < 1.0
        assert snap.mag_points_ut.shape[1] == 3 and len(snap.mag_points_ut) > 100
        pipe.post(Command("mag_accept"))
        assert _wait(lambda: pipe.snapshot().calibration.locked)
        assert not list(tmp_path.glob("*.json")), "accepting keeps it in use; saving is a separate step"
        pipe.post(Command("mag_save"))
        assert _wait(lambda: pipe.snapshot().calibration.saved_to is not None)
        assert list(tmp_path.glob("*.json")), "save stores the calibration for this board"
        pipe.post(Command("mag_send"))
        assert _wait(lambda: pipe.snapshot().calibration.send.state == "confirmed", 60), pipe.snapshot().calibration.send
    finally:
        pipe.stop()


def test_a_stored_calibration_is_loaded_when_the_board_connects(tmp_path):
    from studio.calibration.magnetic import MagCalibration
    from studio.calibration.store import save_magnetic
    from studio.device import Device

    probe = Pipeline(PipelineParams(calibration_dir=str(tmp_path)), opener=lambda url, d: Device.open(url, d))
    probe.start("sim://?seed=1&speed=5")
    assert _wait(lambda: probe.snapshot().calibration.board_key is not None, 60)
    key = probe.snapshot().calibration.board_key  # the store's key (the link's sim profile and seed)
    assert probe.snapshot().calibration.board_key_source == "simulator profile and seed"
    probe.stop()
    save_magnetic(key, MagCalibration(model=4, hard_iron_ut=(1.0, 2.0, 3.0),
                                      soft_iron_inv=((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)), field_ut=48.0,
                                      fit_error_pct=2.0), str(tmp_path))
    pipe = Pipeline(PipelineParams(calibration_dir=str(tmp_path)), opener=lambda url, d: Device.open(url, d))
    pipe.start("sim://?seed=1&speed=5")
    try:
        assert _wait(lambda: pipe.snapshot().calibration.magnetic is not None, 60)
        assert pipe.snapshot().calibration.magnetic.hard_iron_ut == (1.0, 2.0, 3.0)
    finally:
        pipe.stop()


def test_recording_from_the_page_takes_a_plain_name_only(tmp_path):
    from studio.device import Device
    from studio.pipeline import recording_path
    from studio.recording import DATA, HEADER, MARK, iter_records

    for bad in ("../etc/passwd", "/tmp/x", "a/b", "..", ".hidden", "x" * 100):
        with pytest.raises(ValueError):
            recording_path(str(tmp_path), bad)
    pipe = Pipeline(PipelineParams(recordings_dir=str(tmp_path)), opener=lambda url, d: Device.open(url, d))
    pipe.start("sim://?seed=3")
    try:
        assert _wait(lambda: pipe.snapshot().samples_total > 5)
        pipe.post(Command("record_start", {"name": "../escape"}))
        assert _wait(lambda: "no folders" in (pipe.snapshot().last_error or ""))
        pipe.post(Command("record_start", {"name": "bench-1", "note": "first try"}))
        assert _wait(lambda: pipe.snapshot().recording is not None)
        time.sleep(0.5)
        pipe.post(Command("record_mark", {"text": "tapped the board"}))
        time.sleep(0.3)
        pipe.post(Command("record_stop"))
        assert _wait(lambda: pipe.snapshot().recording is None)
    finally:
        pipe.stop()
    records = list(iter_records(tmp_path / "bench-1.sfr"))
    assert records[0].kind == HEADER and records[0].json()["notes"] == "first try"
    assert "calibration" in records[0].json()
    assert sum(len(r.payload) for r in records if r.kind == DATA) > 100
    assert any(r.json().get("marker") == "tapped the board" for r in records if r.kind == MARK)


def test_link_statistics_report_throughput_jitter_and_reconnects():
    from studio.device import Device

    pipe = Pipeline(opener=lambda url, d: Device.open(url, d))
    pipe.start("sim://?seed=3&rate=200")
    try:
        assert _wait(lambda: pipe.snapshot().link.get("messages_per_s", 0) > 100, 60)
        link = pipe.snapshot().link
        assert 150 < link["messages_per_s"] < 700  # RawImu + Pressure + Temperature per sample, merged or not
        assert link["bytes_per_s"] > 2000
        assert 0.0 < link["period_std_ms"] < 1.0  # 20 µs jitter at 200 Hz
        assert link["reconnects"] == 0 and link["errors"] == 0
    finally:
        pipe.stop()


def test_a_boards_own_fusion_is_shown_beside_the_studios():
    q = (0.9238795, 0.0, 0.0, 0.3826834)  # 45° about z, as the board computed it
    samples = [Sample(i * 0.01, accel_g=(0.0, 0.0, 1.0), mag_ut=(0.0, 20.0, -40.0), quat_wxyz=q) for i in range(5)]
    device = ScriptedDevice([[BoardInfo("test", frame="Android")], samples], close_at_end=False)
    pipe = Pipeline(opener=lambda url, dialect: device)
    pipe.start("test://")
    try:
        assert _wait(lambda: "board" in pipe.snapshot().orientations)
        board = pipe.snapshot().orientations["board"]
        assert board.frame == "Android" and board.quat_wxyz == q
        assert board.yaw_deg == pytest.approx(315.0, abs=0.01)  # Android yaw turns the other way (NXP §3.8)
        pipe.post(Command("select_algorithm", {"name": "board"}))
        assert _wait(lambda: pipe.snapshot().algorithm == "board")
    finally:
        pipe.stop()


def test_ring_buffer_tail_and_view_agree_across_the_wrap():
    from studio.ring import RingBuffer

    ring = RingBuffer(5, 1)
    for i in range(8):
        ring.append([i])
    assert ring.view()[:, 0].tolist() == [3, 4, 5, 6, 7]
    assert ring.tail(2)[:, 0].tolist() == [6, 7]
    assert ring.tail(99)[:, 0].tolist() == [3, 4, 5, 6, 7]


def test_an_nxp_board_captures_accelerometer_poses_itself_and_reports_type_8(tmp_path):
    from studio.device import Device

    pipe = Pipeline(PipelineParams(calibration_dir=str(tmp_path)), opener=lambda url, d: Device.open(url, d))
    pipe.start("sim://?seed=4&dialect=nxp&profile=still")
    try:
        assert _wait(lambda: pipe.snapshot().board is not None and pipe.snapshot().dialect is not None, 60)
        pipe.post(Command("accel_board_capture"))
        assert _wait(lambda: "start the 12-position capture" in (pipe.snapshot().last_error or ""))
        pipe.post(Command("accel_start"))
        pipe.post(Command("accel_board_capture"))  # PA00: the board lies flat, face up
        assert _wait(lambda: (pipe.snapshot().calibration.board_accel_cal or {}).get("measured"), 60), \
            pipe.snapshot().calibration.board_accel_cal
        cal = pipe.snapshot().calibration
        assert cal.board_accel_cal["location"] == 0
        assert cal.guided.captured[0], "the board's averaged reading is the capture of pose 0"
    finally:
        pipe.stop()


def test_the_fusion_relocks_when_a_magnetic_calibration_comes_into_use(tmp_path):
    """A calibration loaded mid-stream (the board said who it is late) re-locks kalman9 to the new field."""
    from studio.calibration.magnetic import MagCalibration
    from studio.calibration.store import save_magnetic

    board = BoardInfo(dialect="test", name="late-board", board_id=7)
    hard_iron = (22.0, -31.0, 45.0)
    save_magnetic(board.key, MagCalibration(model=4, hard_iron_ut=hard_iron,
                                            soft_iron_inv=((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)), field_ut=44.7,
                                            fit_error_pct=1.0), str(tmp_path))

    def samples(n, t0):
        # still board; raw readings carry the hard iron, which the calibration removes
        return [Sample(t0 + i * 0.01, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, 0.0),
                       mag_ut=(hard_iron[0], 20.0 + hard_iron[1], -40.0 + hard_iron[2]), host_t_s=time.monotonic())
                for i in range(n)]

    batches = [samples(100, i) for i in range(3)] + [[board]] + [samples(100, 3 + i) for i in range(2)]
    pipe = Pipeline(PipelineParams(calibration_dir=str(tmp_path)),
                    opener=lambda url, d: ScriptedDevice(batches, close_at_end=False))
    pipe.start("test://")
    try:
        assert _wait(lambda: pipe.snapshot().samples_total >= 500, 60)
        snap = pipe.snapshot()
        assert snap.calibration.magnetic.hard_iron_ut == hard_iron
        k9 = snap.orientations["kalman9"]
        assert k9.kalman.orientation_locks == 1 and not k9.mag_status.disturbed
        assert k9.compass_deg == pytest.approx(0.0, abs=2.0) or k9.compass_deg == pytest.approx(360.0, abs=2.0)
    finally:
        pipe.stop()
