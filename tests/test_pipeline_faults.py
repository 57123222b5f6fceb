"""The pipeline under failure: commands, decoders, listeners and disks that fail never stop the streaming.

Each failure must show as a notice in the snapshot while samples keep arriving; a reader thread that
dies anyway must say so; stopping is bounded. Files are real (tmp_path); only the disk filling up is
simulated, by a file object that refuses writes past a capacity, as a full disk does.
"""

from __future__ import annotations

import errno
import io
import logging
import time
from pathlib import Path

import pytest

from studio.calibration.magnetic import MagCalibration
from studio.calibration.store import save_magnetic
from studio.device import DECODER_FAULT, Device, decoder_for
from studio.pipeline import (MARKER_MAX_CHARS, NOTE_MAX_CHARS, NOTICES_KEPT, Command, Listener, Notice, Pipeline,
                             PipelineParams, stop_all)
from studio.recording import DATA, END, HEADER, MARK, iter_records
from studio.samples import BoardInfo, Sample
from studio.transports import open_transport
from studio.transports.base import TransportInfo
from tests.waiting import wait_until

SIM = "sim://?seed=3&speed=5"
"""A simulated board at five times real time: plenty of samples and bytes within a second."""
BOARD = BoardInfo("test", name="B1", rate_hz=100.0)


def _wait(predicate, timeout_s: float = 10.0) -> bool:
    return wait_until(predicate, timeout_s)


def _sim_pipeline(params: PipelineParams = PipelineParams(), **kwargs) -> Pipeline:
    return Pipeline(params, opener=lambda url, d: Device.open(url, d), **kwargs)


def _notice(pipe: Pipeline, level: str, *words: str) -> Notice | None:
    """The newest notice of `level` whose text has every one of `words`."""
    for n in reversed(pipe.snapshot().notices):
        if n.level == level and all(w in n.text for w in words):
            return n
    return None


def _streaming_goes_on(pipe: Pipeline, more: int = 20, timeout_s: float = 10.0) -> bool:
    before = pipe.snapshot().samples_total
    ok = _wait(lambda: pipe.snapshot().samples_total >= before + more, timeout_s)
    return ok and pipe.snapshot().reader_alive


class EndlessDevice:
    """A board that sends `first` once, then still samples for ever at 100 Hz board time (10x real time).

    `accel_g` can be changed by the test to put the board in another pose; `fail_with` makes poll raise.
    """

    dialect = "test"

    def __init__(self, first=(BOARD,), accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.5, -0.2, 0.1)):
        self.first = list(first)
        self.accel_g = accel_g
        self.gyro_dps = gyro_dps
        self.fail_with: BaseException | None = None
        self.taps = []
        self.t_s = 0.0
        self.transport = type("T", (), {"info": TransportInfo("test://", "test")})()

    def poll(self, timeout_s=0.05, max_bytes=65536):
        if self.fail_with is not None:
            raise self.fail_with
        time.sleep(0.01)
        for tap in self.taps:
            tap(time.monotonic(), b"raw")
        if self.first:
            items, self.first = self.first, []
            return items
        out = []
        for _ in range(10):
            out.append(Sample(self.t_s, accel_g=self.accel_g, gyro_dps=self.gyro_dps, mag_ut=(0.0, 20.0, -40.0),
                              host_t_s=time.monotonic()))
            self.t_s += 0.01
        return out

    def write(self, data):
        pass

    def dialect_name(self):
        return self.dialect

    def stats(self):
        return {"bytes": 0, "messages": 0, "errors": 0}

    def close(self):
        pass


class FullDisk(io.RawIOBase):
    """A real file that takes `capacity` bytes and then fails every write with ENOSPC, as a full disk does."""

    def __init__(self, path: Path, capacity: int) -> None:
        self._f = open(path, "xb", buffering=0)  # unbuffered: what was accepted is on disk
        self.capacity = capacity
        self.written = 0
        self.failures = 0

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        data = bytes(data)
        room = self.capacity - self.written
        if len(data) > room:
            if room > 0:
                self._f.write(data[:room])
                self.written += room
            self.failures += 1
            raise OSError(errno.ENOSPC, "No space left on device")
        self._f.write(data)
        self.written += len(data)
        return len(data)

    def close(self) -> None:
        self._f.close()
        super().close()


# --------------------------------------------------------------------------- commands that fail


def _stored_calibration(folder: Path, board: BoardInfo) -> None:
    save_magnetic(board.key, MagCalibration(model=4, hard_iron_ut=(1.0, 2.0, 3.0),
                                            soft_iron_inv=((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)), field_ut=48.0,
                                            fit_error_pct=2.0), str(folder))


def test_mag_save_under_a_regular_file_is_an_error_notice_and_streaming_goes_on(tmp_path, monkeypatch):
    good = tmp_path / "good"
    _stored_calibration(good, BOARD)
    monkeypatch.setenv("STUDIO_CAL_DIR", str(good))
    pipe = Pipeline(opener=lambda url, d: EndlessDevice())  # no calibration_dir: $STUDIO_CAL_DIR decides
    assert pipe.snapshot().reader_alive, "a pipeline never started has no dead reader"
    pipe.start("test://")
    try:
        assert _wait(lambda: pipe.snapshot().calibration.magnetic is not None)
        pipe.post(Command("mag_save"))
        assert _wait(lambda: _notice(pipe, "info", "Calibration saved to", str(good)))
        blocker = tmp_path / "not-a-folder"
        blocker.write_text("a regular file")
        monkeypatch.setenv("STUDIO_CAL_DIR", str(blocker / "cal"))
        pipe.post(Command("mag_save"))
        assert _wait(lambda: _notice(pipe, "error", "Could not save the calibration"))
        notice = _notice(pipe, "error", "Could not save the calibration")
        assert notice.text == f"Could not save the calibration: {blocker / 'cal'} is not a folder (NotADirectoryError)"
        assert (pipe.snapshot().last_error or "").startswith("mag_save: ")
        assert _streaming_goes_on(pipe)
        assert pipe.snapshot().status.startswith("streaming")
        assert blocker.read_text() == "a regular file"
    finally:
        pipe.stop()


def test_mag_save_into_a_store_that_is_a_file_says_it_is_not_a_folder(tmp_path):
    store = tmp_path / "cal"
    _stored_calibration(store, BOARD)
    pipe = Pipeline(PipelineParams(calibration_dir=str(store)), opener=lambda url, d: EndlessDevice())
    pipe.start("test://")
    try:
        assert _wait(lambda: pipe.snapshot().calibration.magnetic is not None)
        store.rename(tmp_path / "cal-moved")
        store.write_text("a regular file where the store was")
        pipe.post(Command("mag_save"))
        assert _wait(lambda: _notice(pipe, "error", "Could not save the calibration", f"{store} is not a folder"))
        assert _streaming_goes_on(pipe)
    finally:
        pipe.stop()


def test_gyro_offset_save_failure_is_an_error_notice_and_streaming_goes_on(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    pipe = Pipeline(PipelineParams(calibration_dir=str(blocker / "cal")), opener=lambda url, d: EndlessDevice())
    pipe.start("test://")
    try:
        pipe.post(Command("gyro_start"))
        assert _wait(lambda: pipe.snapshot().calibration.gyro_measured is not None, 60)
        pipe.post(Command("gyro_accept"))
        assert _wait(lambda: _notice(pipe, "error", "Could not save the gyro offset", "is not a folder"))
        assert _streaming_goes_on(pipe)
    finally:
        pipe.stop()


def _guided_captured(pipe: Pipeline, pose: int) -> bool:
    guided = pipe.snapshot().calibration.guided
    return guided is not None and guided.captured[pose]


def test_accelerometer_save_failure_is_an_error_notice_and_streaming_goes_on(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    device = EndlessDevice(gyro_dps=(0.0, 0.0, 0.0))
    pipe = Pipeline(PipelineParams(calibration_dir=str(blocker / "cal")), opener=lambda url, d: device)
    pipe.start("test://")
    try:
        pipe.post(Command("accel_start"))
        # the first four guided poses (flat, +X up, +Y up, upside down) give an accepted 4-element fit
        for i, up in enumerate([(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)]):
            device.accel_g = up
            assert _wait(lambda: _guided_captured(pipe, i), 60), pipe.snapshot().calibration.guided
        assert pipe.snapshot().calibration.guided.fit.accepted
        pipe.post(Command("accel_accept"))
        assert _wait(lambda: _notice(pipe, "error", "Could not save the accelerometer calibration", "is not a folder"))
        assert _streaming_goes_on(pipe)
    finally:
        pipe.stop()


def test_an_unexpected_command_failure_is_logged_once_with_its_traceback(tmp_path, caplog):
    pipe = Pipeline(opener=lambda url, d: EndlessDevice())
    pipe.start("test://")
    try:
        with caplog.at_level(logging.WARNING, logger="studio.pipeline"):
            pipe.post(Command("connect"))  # no "url": a KeyError, a bug in whoever posted it
            pipe.post(Command("select_frame", {"frame": "nonsense"}))  # a refusal
            assert _wait(lambda: _notice(pipe, "error", "Could not switch the frame", "unknown frame"))
        bug = _notice(pipe, "error", "Could not connect")
        assert bug is not None and "KeyError" in bug.text
        tracebacks = [r for r in caplog.records if r.exc_info and "connect" in r.getMessage()]
        assert len(tracebacks) == 1 and tracebacks[0].levelno == logging.ERROR
        refusals = [r for r in caplog.records if "select_frame" in r.getMessage()]
        assert len(refusals) == 1 and refusals[0].levelno == logging.WARNING and not refusals[0].exc_info
        assert _streaming_goes_on(pipe)
    finally:
        pipe.stop()


def test_notices_keep_the_last_twenty_with_strictly_increasing_ids():
    pipe = Pipeline(opener=lambda url, d: EndlessDevice())
    pipe.start("test://")
    try:
        for i in range(NOTICES_KEPT + 7):
            pipe.post(Command(f"no_such_command_{i}"))
        assert _wait(lambda: _notice(pipe, "error", f"no_such_command_{NOTICES_KEPT + 6}"))
        notices = pipe.snapshot().notices
        assert len(notices) == NOTICES_KEPT
        ids = [n.id for n in notices]
        assert ids == sorted(set(ids)) and ids[-1] == NOTICES_KEPT + 7
        assert all(isinstance(n.host_t_s, float) and n.level == "error" for n in notices)
        with pytest.raises(AttributeError):
            notices[0].text = "changed"  # frozen: a page may keep them
    finally:
        pipe.stop()


# --------------------------------------------------------------------------- recordings


def test_record_start_into_a_regular_file_is_an_error_notice_and_streaming_goes_on(tmp_path):
    blocker = tmp_path / "recordings"
    blocker.write_text("a regular file")
    pipe = _sim_pipeline(PipelineParams(recordings_dir=str(blocker)))
    pipe.start(SIM)
    try:
        assert _wait(lambda: pipe.snapshot().samples_total > 5)
        pipe.post(Command("record_start", {"name": "take-1"}))
        assert _wait(lambda: _notice(pipe, "error", "Could not start the recording"))
        assert _notice(pipe, "error").text == \
            f"Could not start the recording: {blocker} is not a folder (NotADirectoryError)"
        assert pipe.snapshot().recording is None
        assert _streaming_goes_on(pipe)
        assert blocker.read_text() == "a regular file"
    finally:
        pipe.stop()


def test_record_start_refusals_name_taken_and_permission_denied(tmp_path):
    def no_permission(path):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    (tmp_path / "taken.sfr").write_bytes(b"someone else's file")
    pipe = _sim_pipeline(PipelineParams(recordings_dir=str(tmp_path)), recording_opener=no_permission)
    pipe.start(SIM)
    try:
        pipe.post(Command("record_start", {"name": "taken"}))
        assert _wait(lambda: _notice(pipe, "error", "Could not start the recording", "exists"))
        pipe.post(Command("record_start", {"name": "fresh"}))
        assert _wait(lambda: _notice(pipe, "error", "Could not start the recording",
                                     f"permission denied for {tmp_path / 'fresh.sfr'} (PermissionError)"))
        assert pipe.snapshot().recording is None
        assert (tmp_path / "taken.sfr").read_bytes() == b"someone else's file"
        assert _streaming_goes_on(pipe)
    finally:
        pipe.stop()


def test_a_full_disk_stops_the_recording_keeps_what_was_written_and_streaming_goes_on(tmp_path):
    disks: list[FullDisk] = []

    def opener(path):
        disks.append(FullDisk(path, capacity=8000))
        return disks[-1]

    # reads of at most 1000 bytes: the 8000 the disk takes hold several records however seldom a loaded
    # machine's reader gets to read (each read is one record; unbounded, 2 reads filled it)
    pipe = _sim_pipeline(PipelineParams(recordings_dir=str(tmp_path), read_max_bytes=1000), recording_opener=opener)
    pipe.start(SIM)
    try:
        assert _wait(lambda: pipe.snapshot().samples_total > 5)
        pipe.post(Command("record_start", {"name": "full"}))
        path = tmp_path / "full.sfr"
        assert _wait(lambda: _notice(pipe, "info", f"Recording started to {path}"))
        assert _wait(lambda: _notice(pipe, "error", "Recording stopped: the disk is full"), 60)
        notice = _notice(pipe, "error", "Recording stopped")
        assert notice.text == f"Recording stopped: the disk is full; 8.0 kB recorded so far are kept in {path}"
        assert pipe.snapshot().recording is None
        assert disks[0].closed and disks[0].failures == 1, "the file is closed, and no more writes are tried"
        assert _streaming_goes_on(pipe)
        pipe.post(Command("record_mark", {"text": "too late"}))
        assert _wait(lambda: _notice(pipe, "error", "Could not add the marker", "not recording"))
    finally:
        pipe.stop()
    assert path.stat().st_size == 8000, "every byte the disk took is in the file"
    report: list = []
    records = list(iter_records(path, report))
    assert records[0].kind == HEADER and records[-1].kind == DATA
    assert sum(r.kind == DATA for r in records) > 5
    # only the record the disk cut short is lost: the intact ones run up to it
    assert not report[0].clean_end and report[0].damaged_at == (records[-1].end,)
    assert report[0].damaged_bytes == 8000 - records[-1].end
    from studio.device import decode_file

    assert sum(isinstance(item, Sample) for item in decode_file(path)) > 10, "what was written replays"


def test_a_stopped_recording_is_closed_cleanly_with_notices_for_start_mark_and_stop(tmp_path):
    pipe = _sim_pipeline(PipelineParams(recordings_dir=str(tmp_path)))
    pipe.start(SIM)
    try:
        pipe.post(Command("record_start", {"name": "clean", "note": "n" * NOTE_MAX_CHARS}))
        assert _wait(lambda: pipe.snapshot().recording is not None)
        time.sleep(0.3)
        marker = "m" * MARKER_MAX_CHARS
        pipe.post(Command("record_mark", {"text": marker}))
        assert _wait(lambda: _notice(pipe, "info", "Marker 1 added at"))
        text = _notice(pipe, "info", "Marker 1 added at").text
        assert text.endswith(f" s: {marker}")  # the marker is confirmed with its text
        at_s = float(text.split(" at ")[1].split(" s: ")[0])
        assert 0.2 < at_s < 5.0
        pipe.post(Command("record_stop"))
        assert _wait(lambda: _notice(pipe, "info", "Recording stopped"))
        path = tmp_path / "clean.sfr"
        assert _notice(pipe, "info", "Recording stopped").text == \
            f"Recording stopped: {path}, {path.stat().st_size} bytes"
        assert pipe.snapshot().recording is None
    finally:
        pipe.stop()
    report: list = []
    records = list(iter_records(path, report))
    assert report[0].clean_end and report[0].damaged_bytes == 0
    assert records[0].json()["notes"] == "n" * NOTE_MAX_CHARS
    assert [r.json()["marker"] for r in records if r.kind == MARK and "marker" in r.json()] == [marker]


def test_a_note_or_marker_over_the_limit_is_refused_with_the_limit_said(tmp_path):
    assert (NOTE_MAX_CHARS, MARKER_MAX_CHARS) == (2000, 200)
    pipe = _sim_pipeline(PipelineParams(recordings_dir=str(tmp_path)))
    pipe.start(SIM)
    try:
        pipe.post(Command("record_start", {"name": "long-note", "note": "n" * (NOTE_MAX_CHARS + 1)}))
        assert _wait(lambda: _notice(pipe, "error", "Could not start the recording", "2001 characters",
                                     f"the limit is {NOTE_MAX_CHARS}"))
        assert not (tmp_path / "long-note.sfr").exists()
        pipe.post(Command("record_start", {"name": "ok"}))
        assert _wait(lambda: pipe.snapshot().recording is not None)
        pipe.post(Command("record_mark", {"text": "m" * (MARKER_MAX_CHARS + 1)}))
        assert _wait(lambda: _notice(pipe, "error", "Could not add the marker", f"the limit is {MARKER_MAX_CHARS}"))
        pipe.post(Command("record_stop"))
        assert _wait(lambda: pipe.snapshot().recording is None)
    finally:
        pipe.stop()
    assert not [r for r in iter_records(tmp_path / "ok.sfr") if r.kind == MARK and "marker" in r.json()], \
        "a refused marker is not written cut short"


def test_a_slow_disk_does_not_hold_stop_past_its_deadline(tmp_path):
    class SlowDisk(io.RawIOBase):
        def __init__(self, path):
            self._f = open(path, "xb")
            self.slow = False

        def writable(self):
            return True

        def write(self, data):
            if self.slow:
                time.sleep(0.3)
            return self._f.write(bytes(data))

        def flush(self):
            self._f.flush()

        def close(self):
            self._f.close()
            super().close()

    disks = []

    def opener(path):
        disks.append(SlowDisk(path))
        return disks[-1]

    pipe = _sim_pipeline(PipelineParams(recordings_dir=str(tmp_path)), recording_opener=opener)
    pipe.start(SIM)
    pipe.post(Command("record_start", {"name": "slow"}))
    assert _wait(lambda: pipe.snapshot().recording is not None)
    disks[0].slow = True
    time.sleep(1.0)  # a backlog of chunks builds up behind the slow writes
    started = time.monotonic()
    assert pipe.stop(timeout_s=0.5) is False, "the recorder could not finish in 0.5 s"
    assert time.monotonic() - started < 0.9
    disks[0].slow = False
    assert _wait(lambda: disks[0].closed, 60), "the recorder still closes the file after the deadline"
    records = list(iter_records(tmp_path / "slow.sfr"))
    assert records[-1].kind == END


# --------------------------------------------------------------------------- decoders and listeners


class FaultyDecoder:
    """A real decoder that raises on its `fail_at`-th chunk, as a decoder bug does."""

    def __init__(self, inner, fail_at: int) -> None:
        self.inner = inner
        self.fail_at = fail_at
        self.fed = 0
        self.dialect = getattr(inner, "dialect", "auto")

    def feed(self, chunk, host_t_s=None):
        self.fed += 1
        if self.fed == self.fail_at:
            raise KeyError("a bug in the decoder")
        return self.inner.feed(chunk, host_t_s)

    def stats(self):
        return self.inner.stats()


def test_a_decoder_that_raises_costs_one_chunk_not_the_link():
    transport = open_transport(SIM)
    device = Device(transport, FaultyDecoder(decoder_for(None, transport), fail_at=3),
                    lambda: decoder_for(None, transport))
    items, byte_counts = [], []
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and sum(isinstance(i, Sample) for i in items) < 200:
            items += device.poll(0.05)
            byte_counts.append(device.stats()["bytes"])
    finally:
        device.close()
    faults = [i for i in items if getattr(i, "code", None) == DECODER_FAULT]
    assert len(faults) == 1 and "KeyError" in faults[0].detail
    after = items[items.index(faults[0]) + 1:]
    assert sum(isinstance(i, Sample) for i in after) >= 100, "decoding resynced on the following bytes"
    assert not isinstance(device.decoder, FaultyDecoder), "a fresh decoder took over"
    stats = device.stats()
    assert stats["decoder_faults"] == 1 and stats["errors"] >= 1
    assert byte_counts == sorted(byte_counts), "the link counters never go backwards"


def test_a_decoder_bug_in_the_pipeline_is_counted_not_a_reconnect():
    opened = []

    def opener(url, dialect):
        transport = open_transport(url)
        opened.append(transport)
        return Device(transport, FaultyDecoder(decoder_for(dialect, transport), fail_at=5),
                      lambda: decoder_for(dialect, transport))

    pipe = Pipeline(opener=opener)
    pipe.start(SIM)
    try:
        assert _wait(lambda: pipe.snapshot().errors_total >= 1)
        snap = pipe.snapshot()
        assert snap.link["decoder_faults"] == 1 and snap.link["reconnects"] == 0
        assert "KeyError" in (snap.last_error or "")
        assert _notice(pipe, "warning", "Decoding hit a bug")
        assert _streaming_goes_on(pipe, more=100)
        assert len(opened) == 1, "the transport stayed open"
        assert pipe.snapshot().link["reconnects"] == 0
        assert not any(e.kind == "link" and e.fields.get("state") == "lost" for e in pipe.snapshot().events)
    finally:
        pipe.stop()


@pytest.mark.parametrize("method", ["on_raw", "on_sample", "on_event"])
def test_a_listener_that_raises_is_unsubscribed_and_streaming_goes_on(method):
    calls = {"broken": 0, "healthy": 0, "stop_requested": 0}

    class Broken(Listener):
        label = "The test exporter"

        def request_stop(self):
            calls["stop_requested"] += 1

    def explode(self, *args):
        calls["broken"] += 1
        raise RuntimeError("exporter crashed")

    setattr(Broken, method, explode)

    class Healthy(Listener):
        def on_sample(self, sample, orientations):
            calls["healthy"] += 1

    pipe = _sim_pipeline()
    pipe.subscribe(Broken())
    pipe.subscribe(Healthy())
    pipe.start(SIM)
    try:
        assert _wait(lambda: _notice(pipe, "error", "The test exporter failed and was stopped"))
        assert _notice(pipe, "error", "The test exporter").text == \
            "The test exporter failed and was stopped: exporter crashed (RuntimeError). Streaming goes on without it."
        healthy_before = calls["healthy"]
        assert _streaming_goes_on(pipe)
        assert calls["healthy"] > healthy_before, "the other listeners still get every sample"
        assert calls["broken"] == 1, "the failed listener gets nothing more"
        assert calls["stop_requested"] == 1
    finally:
        pipe.stop()


# --------------------------------------------------------------------------- the reader thread itself


@pytest.mark.parametrize("fatal", [SystemExit(3), KeyboardInterrupt()])
def test_a_reader_thread_that_dies_says_so(fatal, tmp_path):
    device = EndlessDevice()
    stops = []

    class Watcher(Listener):
        def request_stop(self):
            stops.append(True)

    pipe = Pipeline(PipelineParams(recordings_dir=str(tmp_path)), opener=lambda url, d: device)
    pipe.subscribe(Watcher())
    pipe.start("test://")
    try:
        assert _wait(lambda: pipe.snapshot().samples_total > 10)
        pipe.post(Command("record_start", {"name": "dying"}))
        assert _wait(lambda: pipe.snapshot().recording is not None)
        assert pipe.snapshot().reader_alive
        device.fail_with = fatal
        assert _wait(lambda: not pipe.snapshot().reader_alive)
        snap = pipe.snapshot()
        assert snap.status.startswith("stopped: the reader failed: ")
        assert type(fatal).__name__ in snap.status
        assert _notice(pipe, "error", "The studio stopped reading")
        assert stops == [True], "the listeners are told to finish when the reader ends"
        total = snap.samples_total
        time.sleep(0.2)
        assert pipe.snapshot().samples_total == total
    finally:
        assert pipe.stop(timeout_s=2.0)
    records = list(iter_records(tmp_path / "dying.sfr"))
    assert records[-1].kind == END, "the recording was closed cleanly"


def test_twenty_pipelines_stop_within_three_seconds_and_a_recording_is_closed(tmp_path):
    pipes = [_sim_pipeline(PipelineParams(recordings_dir=str(tmp_path))) for _ in range(20)]
    for i, pipe in enumerate(pipes):
        pipe.start(f"sim://?seed={i}")
    try:
        assert _wait(lambda: all(p.snapshot().samples_total > 0 for p in pipes), 60)
        pipes[7].post(Command("record_start", {"name": "on-the-way-out"}))
        assert _wait(lambda: pipes[7].snapshot().recording is not None)
        time.sleep(1.0)
    finally:
        started = time.monotonic()
        stopped = stop_all(pipes, timeout_s=3.0)
        took_s = time.monotonic() - started
    assert stopped, "every reader and listener ended"
    assert took_s < 3.0, f"stop_all took {took_s:.2f} s"
    assert not any(p.snapshot().reader_alive for p in pipes)
    report: list = []
    records = list(iter_records(tmp_path / "on-the-way-out.sfr", report))
    assert report[0].clean_end and report[0].damaged_bytes == 0
    assert sum(r.kind == DATA for r in records) > 0
    from studio.device import decode_file

    assert sum(isinstance(item, Sample) for item in decode_file(tmp_path / "on-the-way-out.sfr")) > 10


def test_the_rerun_listener_stops_within_its_bound_even_when_rerun_stalls(tmp_path):
    from studio.export.rerun_live import RerunLiveListener

    listener = RerunLiveListener(tmp_path / "live.rrd", flush_s=10.0)
    listener.on_sample(Sample(0.0, accel_g=(0.0, 0.0, 1.0), host_t_s=time.monotonic()), {})
    real_flush = listener._rec.flush
    release = []

    def stalled_flush(**kwargs):
        _wait(lambda: release, 30)
        real_flush(**kwargs)

    listener._rec.flush = stalled_flush
    started = time.monotonic()
    listener.request_stop()
    assert time.monotonic() - started < 0.1, "request_stop never blocks"
    assert listener.join(time.monotonic() + 0.3) is False
    assert time.monotonic() - started < 0.6
    release.append(True)
    assert listener.join(time.monotonic() + 10) is True
    assert listener.samples_sent == 1
    assert (tmp_path / "live.rrd").stat().st_size > 0
